import pytest

from limbtrack import Model, load_model


def test_builtin_by_name():
    assert "arm5" in Model.builtin_names()
    model = load_model("arm5")
    assert model.name == "arm5"
    assert load_model(model) is model


def test_unknown_name_lists_the_builtins():
    with pytest.raises(ValueError, match=r"unknown model 'leg9'.*arm5"):
        load_model("leg9")
    with pytest.raises(ValueError, match="arm5"):
        Model.builtin("leg9")


def test_toml_file_round_trip(tmp_path):
    text = Model.builtin("arm5").to_toml()
    path = tmp_path / "arm.toml"
    path.write_text(text)
    model = load_model(path)
    assert model.to_toml() == text
    assert load_model(str(path)).measurement_columns() == model.measurement_columns()


def test_opensim_coordinates_name_the_joints_in_opensim(tmp_path):
    text = Model.builtin("arm5").to_toml()
    assert Model.builtin("arm5").opensim_coordinates == ["q1", "q2", "q3", "q4", "q5"]
    path = tmp_path / "arm.toml"
    named = 'name = "q4"\nopensim_coordinate = "arm_flex_r"\n'
    path.write_text(text.replace('name = "q4"\n', named))
    model = load_model(path)
    assert model.opensim_coordinates == ["q1", "q2", "q3", "arm_flex_r", "q5"]
    # Named in the state columns as before: the key names the .mot column only.
    assert model.joint_names == ["q1", "q2", "q3", "q4", "q5"]
    assert Model.from_toml(model.to_toml()).opensim_coordinates == model.opensim_coordinates
    path.write_text(text.replace('name = "q4"\n', 'name = "q4"\nopensim_coordinate = "time"\n'))
    with pytest.raises(ValueError, match=rf"{path}: joint 'q4': opensim_coordinate \"time\""):
        load_model(path)


def test_malformed_toml_names_the_file_and_position(tmp_path):
    path = tmp_path / "model.toml"
    path.write_text(Model.builtin("arm5").to_toml() + "\n[[[oops\n")
    with pytest.raises(ValueError) as info:
        load_model(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line "), message
    assert "column" in message


def test_missing_toml_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "absent.toml")


def test_without_channels_drops_exactly_the_named_ones():
    from limbtrack.body.spec import without_channel, without_channels

    arm5 = load_model("arm5")
    model = without_channels(arm5, ["forearm_mag", "upperarm_acc", "forearm_mag"])
    assert model.channels("upperarm") == ["gyr", "mag"]
    assert model.channels("forearm") == ["gyr", "acc"]
    assert model.name == "arm5 without forearm_mag, upperarm_acc"
    assert Model.from_toml(model.to_toml()).measurement_columns() == model.measurement_columns()
    # The joints are untouched: the same chain, fewer readings.
    assert model.state_columns() == arm5.state_columns()
    assert without_channel(arm5, "mag").measurement_columns() == without_channels(
        arm5, ["upperarm_mag", "forearm_mag"]).measurement_columns()


@pytest.mark.parametrize(
    "channels, match",
    [
        (["hand_mag"], "'hand_mag': model 'arm5' has no sensor 'hand'; its sensors are "
         "upperarm, forearm"),
        (["forearm_magn"], "'forearm_magn': sensor 'forearm' of model 'arm5' has no 'magn' "
         "channel; it has gyr, acc, mag"),
        (["forearm_gyr", "forearm_acc", "forearm_mag"], "would leave sensor 'forearm' of model "
         "'arm5' without readings"),
    ],
)
def test_without_channels_refuses_what_it_cannot_do(channels, match):
    from limbtrack.body.spec import without_channels

    with pytest.raises(ValueError, match=match):
        without_channels(load_model("arm5"), channels)
