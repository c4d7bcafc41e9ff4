"""The soak benchmark in short: its motion is the simulator's, and a streamed run keeps the
covariance positive definite and the error where it starts."""

import importlib.util
import sys
from pathlib import Path

import numpy as np

import limbtrack

spec = importlib.util.spec_from_file_location(
    "soak", Path(__file__).parent.parent / "benchmarks" / "soak.py"
)
soak = importlib.util.module_from_spec(spec)
# Its dataclasses look their module up by name.
sys.modules["soak"] = soak
spec.loader.exec_module(soak)


def test_the_soak_motion_is_the_simulators_paper_motion():
    model = limbtrack.load_model("arm5")
    _, truth = limbtrack.simulate(model, "paper", duration=5.0, gamma=0.7)
    q, dq, ddq = soak.paper_motion(truth.t, 0.7)
    assert np.allclose(np.hstack([q, dq, ddq]), truth.mean, rtol=0, atol=1e-12)


def test_a_short_soak_stays_positive_definite_and_accurate():
    result = soak.soak(hours=20 / 3600, chunk_s=2.0)
    assert result.samples == 2000 and result.checks == 10
    assert result.positive_definite
    assert len(result.hourly_error_deg) == 1 and result.hourly_error_deg[0] < 0.5
