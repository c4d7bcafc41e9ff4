"""The compiled core: kinematic models, measurement model, trackers and simulator.

Every function raises ``ValueError`` with a message on bad input. Arrays are float64; the
state of an n-joint model is ``q1..qn, dq1..dqn, ddq1..ddqn`` (rad, rad/s, rad/s^2), in the
order of :meth:`Model.state_columns`.
"""

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

_Array = npt.NDArray[np.float64]
_ArrayLike = npt.ArrayLike

class Model:
    """A kinematic chain (standard Denavit-Hartenberg) with IMUs rigidly attached to links."""

    @staticmethod
    def builtin(name: str) -> Model:
        """A builtin model such as ``"arm5"``; ``ValueError`` naming the known ones otherwise."""

    @staticmethod
    def builtin_names() -> list[str]:
        """Names of the builtin models."""

    @staticmethod
    def from_toml(text: str) -> Model:
        """A model from TOML text.

        A malformed model is a ``ValueError`` whose message starts with its position,
        ``"line 3, column 5: ..."``.
        """

    def to_toml(self) -> str:
        """The model as TOML text that :meth:`from_toml` reads back."""

    @property
    def mountings(self) -> dict[str, tuple[list[float], list[float]]]:
        """Where each sensor sits on its frame, in model order: ``{sensor: (position [x, y,
        z] m, rotation frame_from_sensor [w, x, y, z])}``, the rotation a unit quaternion
        (identity where the model file gives none)."""

    def with_mountings(self, mountings: dict[str, tuple[Sequence[float], Sequence[float]]]) -> Model:
        """The model with the named sensors mounted as ``mountings`` says (as
        :attr:`mountings` gives them), every other sensor and key of its document as it was;
        ``ValueError`` for an unknown sensor or a mounting the model file would refuse.
        ``to_toml()`` of it is the model file of sensors strapped on where they sit."""

    @property
    def name(self) -> str:
        """The model's name, e.g. ``"arm5"``."""

    @property
    def n_joints(self) -> int:
        """Number of joints n; the state has 3n entries."""

    @property
    def free_base(self) -> bool:
        """Whether the base translates (``[base] free = true`` in the model file)."""

    @property
    def unobserved_joints(self) -> list[str]:
        """Joints whose rates turn no sensor: no reading tells them apart but through lever
        arms, if at all."""

    @property
    def joint_names(self) -> list[str]:
        """Joint names in chain order, e.g. ``["q1", ..., "q5"]``."""

    @property
    def joint_labels(self) -> list[str]:
        """Human-readable joint descriptions, in chain order."""

    @property
    def opensim_coordinates(self) -> list[str]:
        """The OpenSim coordinate of each joint, in chain order, which names its column in a
        ``.mot`` file: the joint's ``opensim_coordinate`` key in the model file, or its name."""

    @property
    def sensor_names(self) -> list[str]:
        """Sensor names in model order, e.g. ``["upperarm", "forearm"]``."""

    def channels(self, sensor: str) -> list[str]:
        """Channels of a sensor: a subset of ``["gyr", "acc", "mag"]``, in that order."""

    def measurement_columns(self) -> list[str]:
        """Names of the measurement vector's entries, ``"<sensor>_<channel>_<axis>"``, ordered
        by sensor, then channel, then axis x, y, z."""

    def state_columns(self) -> list[str]:
        """Names of the state vector's entries: ``q1..qn, dq1..dqn, ddq1..ddqn``."""

    def depends_on(self, sensor: str) -> list[int]:
        """0-based indices of the joints whose motion moves the sensor."""

    def measure(self, q: _ArrayLike, dq: _ArrayLike, ddq: _ArrayLike) -> _Array:
        """Noise-free sensor readings: q, dq, ddq of shape (N, n) give (N, m) readings in
        :meth:`measurement_columns` order (gyr rad/s, acc m/s^2 specific force, mag unit-free
        field direction, each in the sensor's frame)."""

class TrackingError(ValueError):
    """A sample the tracker could not process (a non-finite value, time not increasing, a
    covariance no longer positive definite)."""

    #: 0-based index of the sample, counted from the tracker's first.
    sample: int

class Tracker:
    """A recursive estimator of the joint state from sensor readings.

    Args:
        model: the kinematic model.
        algorithm: ``"ukf"``, ``"s2s1"``, ``"s2s1s2"``, ``"s2s1s2-replace"``, or
            ``"schedule"`` (then ``params["schedule"]`` lists the sensors in update order).
        params: optional settings, each defaulting in the core: ``process_noise``
            (white-jerk spectral density, rad^2/s^5, one float or one per joint),
            ``gyr_noise``, ``acc_noise``, ``mag_noise`` (noise std), ``sensor_noise``
            (``{sensor: {channel: std}}``), ``alpha``, ``beta``, ``kappa`` (unscented
            transform), ``linearization_error`` (bool), ``schedule`` (list of sensor names),
            ``reapply`` (``"add"`` or ``"replace"``), ``init`` (``"samples"``, ``"zero"`` or
            ``"state"``), ``init_window`` (s), ``x0`` (state in :meth:`Model.state_columns`
            order), ``init_std`` (``[q, dq, ddq]`` std), ``gate`` (chi-square pass
            probability per channel), ``gate_warmup`` (s), ``gate_modalities`` (default
            ``["acc", "mag"]``), ``gyr_bias_walk`` (rad/s/sqrt(s) of the gyroscope-bias
            states, default 1e-4; 0 leaves them out), ``gyr_bias_std`` (rad/s), ``latency``
            (s, estimates reported this far ahead), ``missing`` (``"error"`` or
            ``"skip"``), ``smooth`` (bool: every estimate from the whole recording),
            ``lag`` (s: every estimate from the readings up to this long after its
            sample), ``smooth_memory`` (MB kept of the moments with ``smooth``). An unknown
            key is a ``ValueError`` naming it. :class:`limbtrack.TrackerParams` documents
            each.
    """

    def __init__(
        self, model: Model, algorithm: str = "s2s1s2", params: dict[str, Any] | None = None
    ) -> None: ...
    def run(
        self,
        t: _ArrayLike,
        z: _ArrayLike,
        covariance: bool = False,
        rejected: bool = False,
        bias: bool = False,
        base: bool = False,
    ) -> tuple[_Array, ...]:
        """Process samples t (N,) with readings z (N, m), continuing from the current state.

    Arrays of other number types are converted; anything else is a ``TypeError`` naming the
    parameter. A sample the core refuses is a :class:`TrackingError`; the samples before it
    stay processed.

        Returns the state mean and marginal standard deviation after each sample, each
        (N, 3n); then, in this order and only when asked for: with ``covariance=True`` the
        full covariance after each sample, (N, 3n, 3n), rows and columns in the same order;
        with ``rejected=True`` the per-channel flags (N, m / 3), True where a channel's
        reading was left out (missing or gated); with ``bias=True`` the estimated gyroscope
        biases (N, 3b) of the b sensors with a bias state (``gyr_bias_walk``); with
        ``base=True`` the mean and the marginal standard deviation of a free base's state,
        each (N, 9), columns :data:`BASE_COLUMNS` ((N, 0) on a fixed base). Running
        consecutive chunks gives the same result as one call on all. The GIL is released
        while it runs.

        A smoothing tracker (``smooth`` or ``lag``) returns instead the rows that have become
        final, those of the samples not yet returned, in order: with ``lag``, the samples at
        least the lag before the last one processed; with ``smooth``, none (:meth:`finish`
        returns them). Rows made final before a refused sample come with the next call.
        """

    def finish(
        self, covariance: bool = False, rejected: bool = False, bias: bool = False,
        base: bool = False,
    ) -> tuple[_Array, ...]:
        """The rows of a smoothing tracker not yet returned by :meth:`run`, as it returns
        them: with ``lag``, from the readings up to the last sample; with ``smooth``, every
        sample's from the whole recording (the backward pass). The next :meth:`run` starts
        a new smoothing from the filter's state. A tracker that does not smooth refuses it.
        """

    def step(self, t: float, z: _ArrayLike) -> tuple[_Array, _Array]:
        """Process one sample (readings of shape (m,)); returns mean and std, each (3n,).
        The filter's estimate: a smoothing tracker refuses it."""

    @property
    def mean(self) -> _Array | None:
        """Current state mean, (3n,); None before the first sample."""

    @property
    def covariance(self) -> _Array | None:
        """Current state covariance, (3n, 3n); None before the first sample."""

    @property
    def time(self) -> float | None:
        """Time of the last sample processed; None before the first."""

    @property
    def gate_probability(self) -> float | None:
        """The probability with which the innovation gate passes a consistent reading of a
        modality it tests; None when it tests none."""

    @property
    def samples_seen(self) -> int:
        """Number of samples processed so far."""

    @property
    def free_base(self) -> bool:
        """Whether the base's translation is estimated (the model's ``[base] free``, or the
        parameter ``free_base``): then ``run(base=True)`` gives it."""

    def get_state(self) -> dict[str, Any]:
        """Everything the tracker carries from one sample to the next: ``samples_seen``,
        ``filter`` (None before the first sample, else ``mean``, ``covariance`` in the
        filter's own layout, ``time`` and ``start_time``) and ``fruitless`` (the last
        fruitless re-acquisition). Plain values and arrays, so it pickles. A tracker made
        with the same model, algorithm and params that is given it by :meth:`set_state`
        continues bit for bit as this one would; the tracker itself pickles the same way."""

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`get_state` of a tracker made alike; a state of another
        model or layout is a ``ValueError``."""

    @property
    def jerk_density(self) -> list[float]:
        """Per joint, the white-jerk density (rad^2/s^5) the tracker drives it with."""

    def jerk_density_estimate(self) -> list[float | None] | None:
        """Per joint, the white-jerk density (rad^2/s^5) that the last whole recording's
        smoothed trajectory makes most likely, given the densities it was tracked with (one
        M-step of expectation maximization); None before a whole recording is smoothed, and
        for a joint no step carried."""

    def take_reacquisitions(self) -> list[tuple[int, float, float, list[str]]]:
        """Re-acquisitions since the last call: (sample index, t, gap since the previous
        sample, joints re-fitted), where a pause or a dropout had left joints less certain
        than a fresh fit of the posture, which replaced them."""

    def left_out(self) -> list[tuple[str, int, int, int]]:
        """Readings left out of the updates since the tracker was made, per channel that
        lost any: (channel, missing, disturbed, gated); disturbed: a magnetometer read as
        a heading whose strength or dip its reference does not explain."""

def simulate(
    model: Model,
    scenario: str = "paper",
    duration: float = 60.0,
    rate_hz: float = 100.0,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    time_jitter: float = 0.0,
    base: bool = False,
    mountings: bool = False,
) -> tuple[Any, ...]:
    """Simulate a session; returns times t (N,), readings z (N, m) and the true state (N, 3n),
    then with ``base=True`` the base's true state (N, 9), columns :data:`BASE_COLUMNS`, (N, 0)
    without a ``base_motion``, then with ``mountings=True`` where each sensor sat, as
    :attr:`Model.mountings` gives them.

    ``scenario`` is ``"paper"``, ``"static"``, ``"functional"`` or ``"random"``. Options:
    ``gamma`` (paper motion speed, rad/s), ``bandwidth`` (random motion, Hz), ``pose``
    (joint angles of the static scenario, rad), ``gyr_noise``, ``acc_noise``, ``mag_noise``
    (noise std), ``gyr_bias`` (std of a random constant bias, or the bias itself as three
    values, rad/s), ``mag_soft_iron`` (3 x 3 matrix, rows first) and ``mag_hard_iron`` (3
    values, field unit): every magnetometer reads ``soft_iron @ m + hard_iron`` before noise,
    m the true field in its frame (identity and zero when left out). ``mounting_error``
    ``[angle, offset]`` (rad, m) turns each sensor by that angle about a random axis and moves
    it by that offset in a random direction off the model's mounting. ``time_jitter`` shifts
    each time stamp at random by up to that fraction of the step (< 0.5). The same arguments
    give the same result. The GIL is released while it runs.
    """

def estimate_jerk_density(
    model: Model,
    algorithm: str,
    params: dict[str, Any] | None,
    t: _ArrayLike,
    z: _ArrayLike,
    rounds: int,
    progress: Callable[[int], object] | None = None,
) -> list[float]:
    """Each joint's white-jerk density (rad^2/s^5) after ``rounds`` rounds of expectation
    maximization over the recording ``t`` (N,), ``z`` (N, m), each round's tracker made as
    ``Tracker(model, algorithm, params)`` with ``smooth`` set and, after the first round, the
    densities replaced (:func:`limbtrack.tracking.estimate_process_noise`). ``progress`` is
    called with the number of rounds done after each; an exception it raises, or Ctrl-C,
    stops the rounds. A sample the recording's smoothing refuses is a
    :class:`TrackingError`. The GIL is released while a round runs.
    """

#: Names accepted as ``Tracker(model, algorithm)``.
ALGORITHMS: list[str]
#: Names accepted as ``simulate(model, scenario)``.
SCENARIOS: list[str]
#: The columns of a free base's state: its position ``base_x, base_y, base_z`` along the base
#: axes, m, then ``dbase_x..`` (m/s) and ``ddbase_x..`` (m/s^2).
BASE_COLUMNS: list[str]
#: Length of the start whose readings ``init="samples"`` fits the initial posture to, s, when
#: ``init_window`` is not given.
DEFAULT_INIT_WINDOW: float
#: The most samples of that window the posture is fitted to (the first ones).
MAX_START_SAMPLES: int

def csv_rows(t: _Array, *blocks: _Array) -> bytes:
    """The CSV lines of ``t`` (N,) and the 2-D ``blocks`` (N, k) side by side, each double
    as the shortest text that reads back to it, laid out as pyarrow's CSV writer lays it out
    (``100`` for 100.0, ``1e-7``, ``1.5e+22``)."""
