import pytest

from limbtrack import TrackerParams


def test_to_dict_leaves_out_defaults():
    assert TrackerParams().to_dict() == {}
    params = TrackerParams(
        process_noise=(0.1, 0.2, 0.3, 0.4, 0.5), acc_noise=0.5, linearization_error=False,
        schedule=("forearm", "upperarm"), reapply="replace", init="state", x0=[0.0] * 15,
        init_std=(0.1, 0.2, 0.3), sensor_noise={"forearm": {"acc": 1.0}},
    )
    out = params.to_dict()
    assert out["process_noise"] == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert out["acc_noise"] == 0.5
    assert out["linearization_error"] is False
    assert out["schedule"] == ["forearm", "upperarm"]
    assert out["init_std"] == [0.1, 0.2, 0.3]
    assert out["sensor_noise"] == {"forearm": {"acc": 1.0}}
    assert out["x0"] == [0.0] * 15
    assert set(out) == {
        "process_noise", "acc_noise", "linearization_error", "schedule", "reapply", "init",
        "x0", "init_std", "sensor_noise",
    }


def test_from_dict_names_unknown_keys():
    assert TrackerParams.from_dict({"gyr_noise": 0.01}).gyr_noise == 0.01
    with pytest.raises(ValueError, match="'gyro_noise'"):
        TrackerParams.from_dict({"gyro_noise": 0.01})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gyr_noise": 0.0}, "gyr_noise must be a positive"),
        ({"process_noise": [0.1, -1.0]}, "process_noise"),
        ({"reapply": "twice"}, "reapply must be one of add, replace"),
        ({"init": "state"}, "needs x0"),
        ({"init_std": [0.1, 0.2]}, "three standard deviations"),
        ({"schedule": "forearm"}, "list of sensor names"),
        ({"sensor_noise": {"forearm": {"mag": float("nan")}}}, r"sensor_noise\['forearm'\]"),
    ],
)
def test_invalid_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TrackerParams(**kwargs)


def test_gyro_bias_states_reach_the_core():
    params = TrackerParams(gyr_bias_walk=1e-3, gyr_bias_std=0.02)
    assert params.to_dict() == {"gyr_bias_walk": 1e-3, "gyr_bias_std": 0.02}
    with pytest.raises(ValueError, match="gyr_bias_walk"):
        TrackerParams(gyr_bias_walk=-1e-3)
    with pytest.raises(ValueError, match="gyr_bias_std"):
        TrackerParams(gyr_bias_std=0.0)


def test_gyro_bias_states_are_on_by_default_and_zero_turns_them_off():
    import numpy as np

    import limbtrack
    from limbtrack._core import Tracker

    model = limbtrack.load_model("arm5")
    rec, _ = limbtrack.simulate(model, duration=1.0, seed=0)
    _, _, bias = Tracker(model, "ukf").run(rec.t, rec.z, bias=True)
    assert bias.shape == (len(rec.t), 6)  # 3 axes for each of the two gyroscopes
    assert np.isfinite(bias).all()
    _, _, none = Tracker(model, "ukf", {"gyr_bias_walk": 0.0}).run(rec.t, rec.z, bias=True)
    assert none.shape[1] == 0
    with pytest.raises(ValueError, match="gyr_bias_walk"):
        Tracker(model, "ukf", {"gyr_bias_walk": -1.0})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sensor_noise": {"forearm": {"magn": 0.5}}},
         r"sensor_noise\['forearm'\]: unknown channel 'magn'; channels are gyr, acc, mag"),
        ({"init": "zero", "x0": [0.0] * 15}, "x0 is the initial state of init='state'"),
        ({"init_std": [0.1, 0.0, 5.0]}, r"init_std \(dq\) must be a positive"),
    ],
)
def test_more_invalid_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TrackerParams(**kwargs)


def test_x0_alone_is_the_initial_state():
    assert TrackerParams(x0=[0.0] * 15).to_dict() == {"init": "state", "x0": [0.0] * 15}


def test_sensor_noise_is_checked_against_the_model():
    import limbtrack
    from limbtrack.body.spec import without_channels

    model = without_channels(limbtrack.load_model("arm5"), ["forearm_mag"])
    TrackerParams(sensor_noise={"forearm": {"acc": 1.0}}).check_model(model)
    with pytest.raises(ValueError, match="noise for forearm.mag: sensor 'forearm' of model "
                       "'arm5 without forearm_mag' has no 'mag' channel; it has gyr, acc"):
        TrackerParams(sensor_noise={"forearm": {"mag": 1.0}}).check_model(model)
    with pytest.raises(ValueError, match="noise for sensor 'hand': model .* has no such sensor"):
        TrackerParams(sensor_noise={"hand": {"mag": 1.0}}).check_model(model)
    # track() makes the same check: the core would ignore a channel it does not know.
    recording, _ = limbtrack.simulate(model, duration=0.2, seed=0)
    with pytest.raises(ValueError, match="noise for forearm.mag"):
        limbtrack.track(model, recording, params={"sensor_noise": {"forearm": {"mag": 1.0}}})
