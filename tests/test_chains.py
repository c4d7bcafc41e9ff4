import numpy as np
import pytest

from limbtrack import Model, TrackerParams, simulate, track
from limbtrack.body.chains import limbed_tree, serial_chain
from limbtrack.body.model import is_tree


@pytest.mark.parametrize(("n", "every", "frames"), [
    (1, 3, [1]),
    (3, 3, [3]),
    (7, 3, [3, 6, 7]),
    (6, 2, [2, 4, 6]),
    (4, 1, [1, 2, 3, 4]),
    (2, 5, [2]),
])
def test_sensors_on_every_kth_segment_and_the_last(n, every, frames):
    model = Model.from_toml(serial_chain(n, sensor_every=every))
    assert model.n_joints == n
    assert model.joint_names == [f"q{j}" for j in range(1, n + 1)]
    assert model.sensor_names == [f"s{j}" for j in frames]
    for j, sensor in zip(frames, model.sensor_names, strict=True):
        # A serial chain: a sensor on segment j moves with joints 1..j.
        assert model.depends_on(sensor) == list(range(j))
        assert model.channels(sensor) == ["gyr", "acc", "mag"]


def test_seeded_and_round_trips():
    text = serial_chain(6, 2, seed=3)
    assert serial_chain(6, 2, seed=3) == text
    assert serial_chain(6, 2, seed=4) != text
    model = Model.from_toml(text)
    assert Model.from_toml(model.to_toml()).to_toml() == model.to_toml()


def test_geometry_is_random_within_human_sizes():
    text = serial_chain(15, 3, seed=0)
    values = {key: [] for key in ("a", "d", "alpha_deg")}
    for line in text.splitlines():
        key, _, value = line.partition(" = ")
        if key in values:
            values[key].append(float(value))
    for key in ("a", "d"):
        assert len(values[key]) == 15
        assert all(0.05 <= v <= 0.30 for v in values[key])
        assert len(set(values[key])) == 15
    assert all(-180 <= v <= 180 for v in values["alpha_deg"])


@pytest.mark.parametrize("bad", [0, -2, 2.5, True, "3"])
def test_bad_sizes_are_refused(bad):
    with pytest.raises(ValueError, match="n_joints must be a positive integer"):
        serial_chain(bad)
    with pytest.raises(ValueError, match="sensor_every must be a positive integer"):
        serial_chain(4, sensor_every=bad)


@pytest.mark.parametrize("algorithm", ["ukf", "s2s1"])
def test_a_generated_chain_is_trackable(algorithm):
    model = Model.from_toml(serial_chain(4, sensor_every=2, seed=1))
    recording, truth = simulate(model, "random", duration=4.0, seed=2)
    params = TrackerParams(init="state", x0=truth.mean[0], init_std=[0.1, 1.0, 5.0])
    estimate = track(model, recording, algorithm, params)
    error = np.angle(np.exp(1j * (estimate.q - truth.q)))[100:]
    assert np.degrees(np.sqrt(np.mean(error**2))) < 0.5


@pytest.mark.parametrize("limbs", [1, 2, 6])
def test_a_limbed_tree_puts_each_limb_on_its_own_branch(limbs):
    model = Model.from_toml(limbed_tree(limbs))
    assert (model.n_joints, len(model.sensor_names)) == (3 + 5 * limbs, 1 + 2 * limbs)
    assert model.free_base and is_tree(model) == (limbs > 1)
    assert model.depends_on("root") == [0, 1, 2]
    for i in range(limbs):
        own = list(range(3 + 5 * i, 8 + 5 * i))
        assert model.depends_on(f"u{i + 1}") == [0, 1, 2, *own[:3]]
        assert model.depends_on(f"f{i + 1}") == [0, 1, 2, *own]
    with pytest.raises(ValueError, match="limbs must be a positive integer"):
        limbed_tree(0)
