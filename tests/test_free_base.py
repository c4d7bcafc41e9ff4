"""A free base from the model file, the API and the command line: a carried chain tracked as
well as a still one, the model file's `[base]` table kept through edits, and clear errors."""

import re
from pathlib import Path

import pytest

from limbtrack import evaluate, load_model, save_recording, save_truth, simulate, track
from limbtrack._core import Model
from limbtrack.body.spec import without_channels
from limbtrack.cli import main

ARM5 = load_model("arm5")
FREE = Model.from_toml(ARM5.to_toml().replace("free = false", "free = true\nexcursion = 0.4"))
DOCS = Path(__file__).parent.parent / "docs" / "conventions.md"


@pytest.fixture(scope="module")
def carried(tmp_path_factory):
    """A recording of arm5 whose base is carried about, by some 0.3 m."""
    folder = tmp_path_factory.mktemp("carried")
    recording, truth = simulate(ARM5, "paper", duration=12.0, seed=2, base_motion=[0.3, 1.2])
    save_recording(folder / "rec.csv", recording)
    save_truth(folder / "truth.csv", truth)
    return folder, recording, truth


def test_the_model_files_free_base_is_the_default_and_a_setting_overrides_it(carried):
    _, recording, truth = carried
    errors = {
        label: evaluate(track(model, recording, "s2s1", params), truth, skip=5.0).rmse_deg.mean()
        for label, model, params in [
            ("fixed", ARM5, {}),
            ("model file", FREE, {}),
            ("setting", ARM5, {"free_base": True}),
            ("fixed by setting", FREE, {"free_base": False}),
        ]
    }
    assert errors["fixed"] > 3.0, errors
    assert errors["model file"] < 2.0 and errors["setting"] < 2.0, errors
    assert errors["fixed by setting"] > 3.0, errors


def test_the_command_line_frees_and_fixes_the_base(carried, tmp_path, capsys):
    folder, _, _ = carried
    rmse = {}
    for flag in ("--free-base", "--fixed-base"):
        out = tmp_path / f"{flag}.csv"
        assert main(["track", str(folder / "rec.csv"), flag, "--base-acceleration", "2",
                     "-o", str(out)] if flag == "--free-base" else
                    ["track", str(folder / "rec.csv"), flag, "-o", str(out)]) == 0
        capsys.readouterr()
        assert main(["evaluate", str(out), "--truth", str(folder / "truth.csv")]) == 0
        text = capsys.readouterr().out
        rmse[flag] = float(re.search(r"mean\s+([\d.]+)", text).group(1))
    assert rmse["--free-base"] < 2.0 < 3.0 < rmse["--fixed-base"], rmse


def test_sizing_a_fixed_base_is_a_clear_error(carried, capsys):
    folder, recording, _ = carried
    assert main(["track", str(folder / "rec.csv"), "--base-excursion", "0.5"]) == 2
    assert "--base-excursion and --base-acceleration size a free base: add --free-base" in (
        capsys.readouterr().err)
    with pytest.raises(ValueError, match="set free_base=True"):
        track(ARM5, recording, "ukf", {"base_acceleration": 2.0})
    with pytest.raises(ValueError, match="base_acceleration must be a positive"):
        track(FREE, recording, "ukf", {"base_acceleration": -1.0})


def test_base_keys_without_a_free_base_are_refused():
    with pytest.raises(ValueError, match=r"\[base\]: excursion and acceleration describe a free"):
        Model.from_toml(ARM5.to_toml().replace("free = false", "excursion = 0.4"))
    with pytest.raises(ValueError, match="base.excursion must be a positive number"):
        Model.from_toml(ARM5.to_toml().replace("free = false", "free = true\nexcursion = 0"))


def test_the_base_survives_the_models_edits():
    assert FREE.free_base and not ARM5.free_base
    assert Model.from_toml(FREE.to_toml()).free_base
    assert without_channels(FREE, ["forearm_mag"]).free_base


def test_the_documented_model_file_loads():
    block = re.search(r"```toml\n(.*?)```", DOCS.read_text(), re.S).group(1)
    model = Model.from_toml(block)
    assert model.free_base and model.joint_names == ["q1"]
