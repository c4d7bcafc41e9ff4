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
