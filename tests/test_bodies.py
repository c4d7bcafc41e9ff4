"""The body models from the command line: listed, printed, simulated and tracked with the
defaults a new user meets; the tree default is the leaf-to-root sweep."""

import numpy as np

from limbtrack import Model, load_estimate, load_recording, load_truth
from limbtrack.body.model import default_algorithm, is_tree, load_model
from test_cli import run


def test_the_bodies_are_listed_and_printed():
    listed = run("models")
    assert listed.returncode == 0, listed.stderr
    lines = {line.split("\t")[0]: line for line in listed.stdout.splitlines()}
    assert "33 joints" in lines["full-body"] and "13 joints" in lines["upper-body"]
    assert lines["arm5"].startswith("arm5\t5 joints")
    shown = run("models", "show", "full-body")
    assert shown.returncode == 0, shown.stderr
    model = Model.from_toml(shown.stdout)
    assert (model.n_joints, len(model.sensor_names), model.free_base) == (33, 15, True)


def test_trees_default_to_the_leaf_to_root_sweep():
    assert is_tree(load_model("full-body")) and is_tree(load_model("upper-body"))
    assert not is_tree(load_model("arm5")) and not is_tree(load_model("segment3"))
    assert default_algorithm(load_model("full-body")) == "s2s1"
    assert default_algorithm(load_model("arm5")) == "s2s1s2"


def test_a_full_body_simulates_and_tracks_with_the_defaults(tmp_path):
    rec, truth, est = tmp_path / "rec.csv", tmp_path / "truth.csv", tmp_path / "est.csv"
    made = run("simulate", "--model", "full-body", "--scenario", "random", "--duration", 3,
               "--seed", 2, "-o", rec, "--truth", truth)
    assert made.returncode == 0, made.stderr
    tracked = run("track", rec, "--model", "full-body", "-o", est)
    assert tracked.returncode == 0, tracked.stderr
    model = load_model("full-body")
    estimate, true = load_estimate(est), load_truth(truth)
    q = slice(0, model.n_joints)
    late = estimate.t >= 1.0
    error = np.degrees(estimate.mean[late, q] - true.mean[late, q])
    # The same as s2s1 asked by name: the default on a tree.
    named = run("track", rec, "--model", "full-body", "--algorithm", "s2s1",
                "-o", tmp_path / "named.csv")
    assert named.returncode == 0, named.stderr
    assert np.array_equal(load_estimate(tmp_path / "named.csv").mean, estimate.mean)
    assert np.sqrt(np.mean(error**2)) < 3.0


def test_a_free_base_is_carried_about_unless_held_still(tmp_path):
    def accelerometers(*extra):
        path = tmp_path / f"rec{len(extra)}.csv"
        made = run("simulate", "--model", "upper-body", "--scenario", "functional",
                   "--duration", 2, "-o", path, *extra)
        assert made.returncode == 0, made.stderr
        recording = load_recording(path, load_model("upper-body"))
        columns = [i for i, c in enumerate(recording.columns) if "_acc_" in c]
        return recording.z[:, columns]

    carried, still = accelerometers(), accelerometers("--base-motion", "0")
    # Every accelerometer reads the base's acceleration, of the order of 1 m/s^2.
    assert np.abs(carried - still).max() > 0.5
    bad = run("simulate", "--model", "upper-body", "--base-motion", "0.2")
    assert bad.returncode == 2 and "M,HZ" in bad.stderr
