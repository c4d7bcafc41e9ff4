"""Each sensor's rotation on its segment, calibrated from a recording's own motion.

Two stages. The first needs no tracking: a hinge lets the
segments on either side differ only by a turn about its axis, so the axis is seen in both
sensors' frames (:func:`~limbtrack.calibration.mounting.hinge_axes`, Seel et al.). Where the
model says where that axis lies in each segment, the sensor's rotation follows:

- a sensor on a segment between two hinges sees two axes, which fix its rotation whole
  (Wahba's problem);
- a sensor beside one hinge sees one axis, which fixes two of its three rotation angles; the
  turn about the axis (for the distal sensor, the hinge's zero) no motion shows, and is kept
  from the model;
- a sensor beside no hinge between two sensors keeps its rotation, and is said to.

Each axis's standard deviation comes from batch means: the axes fitted to consecutive
blocks of the recording scatter about the whole recording's as its own error does, whatever
the errors' correlation in time within a block. An axis the motion leaves undetermined
(a hinge never moved, a proximal segment turned about one axis only) scatters widely and is
not used.

The second takes the sensors the first did not reach, whatever joints lie between:
expectation maximization of the recording's fit over their rotations. The E step smooths
the recording with the model as it stands (any estimator, any tracker settings); the M step
turns each sensor so that the readings the smoothed motion predicts for its segment match
its own gyroscope's and accelerometer's best (a free base's smoothed acceleration added to
the predicted accelerometers), weighted by their noise (Wahba's problem per sensor, in
closed form). SQUAREM (Varadhan and Roland 2008) takes
EM's slow linear steps in a few extrapolated ones, Newton steps on the fixed point the rest.
What no motion shows (:func:`_unshown`, :meth:`_EM.unturned`) is kept from the model and
named. The rotations' covariance: V = (I - J)^-1 C (I - J)^-T, J the EM map's Jacobian at
its fixed point, C the M step's scatter by batch means; a sensor whose standard deviation
exceeds ``MAX_STD_DEG`` keeps the model's rotation. A pose held still sets what the motion
left open (:func:`_held_pose`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from limbtrack._core import Model, TrackingError
from limbtrack.body.orientation import frame_rotations, joint_axis, quat_from_matrix, quat_to_matrix
from limbtrack.body.spec import model_spec, with_sensor_rotation
from limbtrack.calibration.mounting import hinge_axes, hinge_information, wahba
from limbtrack.io.recording import BASE_COLUMNS

if TYPE_CHECKING:
    from limbtrack.tracking.params import TrackerParams

__all__ = ["AxisFit", "SensorChange", "ModelCalibration", "calibrate_model",
           "calibrate_recording", "summary", "BLOCKS",
           "MAX_AXIS_STD_DEG", "MAX_STD_DEG", "MAX_ROUNDS", "TOLERANCE_DEG"]

#: Consecutive parts of the recording whose fits give, by batch means, the stds of both stages.
BLOCKS = 8
#: An axis less certain than this [deg] is left unused: the motion does not determine it.
MAX_AXIS_STD_DEG = 5.0
#: A direction of a sensor's rotation less certain than this [deg] is kept: the motion does
#: not show it.
MAX_STD_DEG = 5.0
#: SQUAREM rounds at most (three smoothings each), and the step [deg] below which EM stops.
MAX_ROUNDS = 10
TOLERANCE_DEG = 0.01
#: Finite-difference step of the EM map's Jacobian [rad].
JACOBIAN_STEP = 2e-3
#: Newton steps to EM's fixed point, each one more smoothing.
NEWTON_STEPS = 3
#: Postures of the smoothed motion at which what no motion shows is found.
POSTURES = 200


@dataclass(frozen=True)
class AxisFit:
    """One hinge's axis as each of its two sensors sees it (unit vectors, sensor frames)."""

    joint: str
    proximal: str
    distal: str
    axis_proximal: np.ndarray
    axis_distal: np.ndarray
    #: Standard deviation of each axis's direction [deg] (batch means).
    std_deg: float

    @property
    def used(self) -> bool:
        return self.std_deg <= MAX_AXIS_STD_DEG


@dataclass(frozen=True)
class SensorChange:
    """How a sensor's rotation changed: the angle from the model's [deg], its standard
    deviation, and the hinges it came from (none: kept from the model)."""

    sensor: str
    turned_deg: float
    std_deg: float | None
    joints: tuple[str, ...]
    #: What the motion left open: "" (the whole rotation calibrated), "the turn about the
    #: axis of J" (one axis), or why the sensor was kept.
    open: str


@dataclass(frozen=True)
class ModelCalibration:
    model: Model
    axes: list[AxisFit]
    changes: list[SensorChange]


def _gyroscope(recording, sensor: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    name = f"{sensor}_gyr_x"
    if name not in recording.columns:
        raise ValueError(f"the recording has no gyroscope readings of sensor {sensor!r} "
                         f"(column {name})")
    i = recording.columns.index(name)
    return np.asarray(recording.z[:, i : i + 3], dtype=np.float64)


def _line_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between the lines of two unit vectors [deg]: an axis fits as well either way."""
    return math.degrees(math.acos(float(np.clip(abs(np.dot(a, b)), 0.0, 1.0))))


def _hinges(model: Model) -> list[tuple[str, str, str]]:
    """(joint, proximal sensor, distal sensor) for every joint with a sensor with a gyroscope
    rigid with the segment on each side: the gyroscopes then differ by that joint's rate
    alone."""
    spec = model_spec(model)
    names = [j["name"] for j in spec["joint"]]
    on: dict[str, str] = {}
    for sensor in spec["sensor"]:
        if "gyr" in model.channels(sensor["name"]):
            on.setdefault(sensor["frame"], sensor["name"])
    found = []
    for k, joint in enumerate(spec["joint"]):
        parent = joint.get("parent", names[k - 1] if k else "base")
        if joint["name"] in on and parent in on:
            found.append((joint["name"], on[parent], on[joint["name"]]))
    return found


def _fit(gyr_a: np.ndarray, gyr_b: np.ndarray, nominal_a: np.ndarray,
         start: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Both axes, signed as the model's axis seen through the nominal mounting (nominal_a)."""
    ja, jb = hinge_axes(gyr_a, gyr_b, start=start)
    if np.dot(ja, nominal_a) < 0:
        ja, jb = -ja, -jb
    return ja, jb


@dataclass(frozen=True)
class _Stage:
    """Per sensor: its rotation matrix frame_from_sensor, and for the sensors a stage turned,
    the joints it came from, the std [deg] and the axes (sensor frame) of the turns it left
    open."""

    rotations: dict[str, np.ndarray]
    turned: dict[str, tuple[tuple[str, ...], float, list[np.ndarray]]]


def _flexes_into_range(recording, joint: dict, proximal: str, distal: str,  # type: ignore[no-untyped-def]
                       ja: np.ndarray, jb: np.ndarray,
                       pose: tuple[np.ndarray, np.ndarray], angle: float) -> bool:
    """Whether the hinge, its axes signed as ``ja`` and ``jb``, bends into its range from
    the pose rather than out of it. An axis fits the gyroscopes as well either way; which
    way the joint turns is the sign. The accelerometers tell the angle the two segments
    turn against each other about the axis from where the pose held them: the turn from
    gravity's direction about ``ja`` in the proximal sensor to its direction about ``jb`` in
    the distal one, less that at the pose. A knee or an elbow, whose range lies on one side
    of the pose, then spends most of the recording inside it with the right sign and outside
    it with the other. Without a range, or where gravity lies along the axis at the pose,
    the signs stay as given."""
    if "range_deg" not in joint:
        return True
    _, held = pose
    turns = []
    for sensor, axis in ((proximal, ja), (distal, jb)):
        column = f"{sensor}_acc_x"
        if column not in recording.columns:
            return True
        i = recording.columns.index(column)
        acc = np.asarray(recording.z[:, i : i + 3], dtype=np.float64)
        rest = acc[held & np.all(np.isfinite(acc), axis=1)]
        if len(rest) == 0:
            return True
        g = rest.mean(axis=0)
        across = g - axis * (axis @ g)
        if np.linalg.norm(across) < 0.3 * np.linalg.norm(g):
            return True
        u = across / np.linalg.norm(across)
        turns.append(np.arctan2(acc @ np.cross(axis, u), acc @ u))
    bend = np.angle(np.exp(1j * (turns[0] - turns[1])))
    low, high = np.radians(joint["range_deg"])
    inside = [np.mean((angle + sign * bend >= low) & (angle + sign * bend <= high))
              for sign in (1.0, -1.0)]
    return bool(inside[0] >= inside[1])


def _hinge_stage(model: Model, recording,  # type: ignore[no-untyped-def]
                 pose: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[_Stage, list[AxisFit]]:
    zero = np.zeros(model.n_joints)
    joints = {j["name"]: j for j in model_spec(model)["joint"]}
    names = list(model.joint_names)
    mountings = model.mountings
    fits: list[AxisFit] = []
    seen: dict[str, list[tuple[np.ndarray, np.ndarray, float, str]]] = {}
    finite = np.all(np.isfinite(recording.z), axis=1)
    for joint, proximal, distal in _hinges(model):
        gyr_a, gyr_b = _gyroscope(recording, proximal), _gyroscope(recording, distal)
        rows = finite & np.all(np.isfinite(gyr_a), axis=1) & np.all(np.isfinite(gyr_b), axis=1)
        gyr_a, gyr_b = gyr_a[rows], gyr_b[rows]
        in_a = joint_axis(model, joint, proximal, zero)
        in_b = joint_axis(model, joint, distal, zero)
        nominal_a = quat_to_matrix(mountings[proximal][1]).T @ in_a
        if len(gyr_a) < 10 * BLOCKS:
            raise ValueError(f"{len(gyr_a)} samples with both gyroscopes of {proximal!r} and "
                             f"{distal!r}: calibrating needs {10 * BLOCKS} at least")
        ja, jb = _fit(gyr_a, gyr_b, nominal_a)
        # The nominal mounting signs the axes; a pose held, where the range tells, does.
        angle = 0.0 if pose is None else float(pose[0][names.index(joint)])
        if pose is not None and not _flexes_into_range(recording, joints[joint], proximal,
                                                       distal, ja, jb, pose, angle):
            ja, jb = -ja, -jb
        spread, information = [], []
        for block in np.array_split(np.arange(len(gyr_a)), BLOCKS):
            # From the whole recording's axes: a block's fit is to scatter about them, not
            # to find another basin of a shorter recording's cost.
            ba, bb = _fit(gyr_a[block], gyr_b[block], ja, start=(ja, jb))
            spread.append((_line_angle_deg(ba, ja) ** 2 + _line_angle_deg(bb, jb) ** 2) / 2)
            information.append(hinge_information(gyr_a[block], gyr_b[block], ja, jb))
        # Batch means: a block's axis scatters, in variance, as much more than the whole
        # recording's as it tells less (its information against the sum of the blocks'),
        # about it; (BLOCKS - 1) for the mean fitted from the same data. Blocks in which the
        # joint keeps still (a rest, the arms' turn in a whole-body recording) scatter
        # widely and tell the whole recording's axis next to nothing.
        weights = np.array(information)
        if not np.sum(weights) > 0:
            weights = np.ones(BLOCKS)
        std = math.sqrt(float(np.sum(weights * np.array(spread)) / np.sum(weights)) / (BLOCKS - 1))
        fit = AxisFit(joint, proximal, distal, ja, jb, std)
        fits.append(fit)
        if fit.used:
            seen.setdefault(proximal, []).append((ja, in_a, std, joint))
            seen.setdefault(distal, []).append((jb, in_b, std, joint))
    rotations = {s: quat_to_matrix(mountings[s][1]) for s in model.sensor_names}
    turned = {}
    for sensor, pairs in seen.items():
        joints = tuple(p[3] for p in pairs)
        std = math.sqrt(np.mean([p[2] ** 2 for p in pairs]))
        if len(pairs) >= 2:
            rotations[sensor] = quat_to_matrix(wahba(np.array([p[0] for p in pairs]),
                                                     np.array([p[1] for p in pairs])))
            left_open = []
        else:
            # The smallest turn that lays the axis the sensor sees onto the model's; the
            # turn about it is what the motion cannot show.
            frame_axis = pairs[0][1] / np.linalg.norm(pairs[0][1])
            seen_axis = rotations[sensor] @ pairs[0][0]
            rotations[sensor] = _smallest_turn(seen_axis, frame_axis) @ rotations[sensor]
            left_open = [pairs[0][0]]
        turned[sensor] = (joints, std, left_open)
    return _Stage(rotations, turned), fits


def _with_rotations(model: Model, rotations: dict[str, np.ndarray]) -> Model:
    for sensor, rotation in rotations.items():
        model = with_sensor_rotation(model, sensor, quat_from_matrix(rotation))
    return model


class _EM:
    """One EM step over the sensors' rotations, each a rotation vector (sensor frame) from
    the stage before's: smoothing with the model they give, then each sensor's Wahba."""

    def __init__(self, model: Model, recording, start: dict[str, np.ndarray],  # type: ignore[no-untyped-def]
                 free: list[str], algorithm: str | None, params: TrackerParams) -> None:
        self.model, self.recording, self.start = model, recording, start
        self.algorithm = algorithm
        self.params = replace(params, smooth=True, lag=None, em_iterations=None)
        #: The sensors EM turns, in the rotations' order; the others stay at `start`.
        self.sensors = free
        spec = model_spec(model)
        noise = spec["noise"]
        #: Per free sensor, its channels the M step uses: the recording's column, the
        #: model's (of the predicted readings) and the noise.
        self.rows: list[list[tuple[int, int, float]]] = []
        model_columns = model.measurement_columns()
        for sensor in free:
            entry = next(e for e in spec["sensor"] if e["name"] == sensor)
            own = {**noise, **entry.get("noise", {})}
            rows = []
            channels = model.channels(entry["name"])
            for channel in ("gyr", "acc"):
                if channel in channels:
                    name = f"{entry['name']}_{channel}_x"
                    rows.append((recording.columns.index(name), model_columns.index(name),
                                 float(own[channel])))
            self.rows.append(rows)
        self.finite = np.all(np.isfinite(recording.z), axis=1)
        #: The joint angles last smoothed (N, n).
        self.postures = np.zeros((0, model.n_joints))
        self._last: tuple[bytes, dict[str, np.ndarray], np.ndarray] | None = None

    def rotations(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Every sensor's rotation: the free ones turned by theta, the rest at the start."""
        turned = dict(self.start)
        for k, s in enumerate(self.sensors):
            turned[s] = self.start[s] @ Rotation.from_rotvec(theta[3 * k : 3 * k + 3]).as_matrix()
        return turned

    def _predicted(self, theta: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The rotations at theta, and the readings the motion smoothed with them predicts;
        the last theta's kept, since a smoothing is what the calibration's time goes to."""
        import warnings

        from limbtrack.tracking.pipeline import track

        key = theta.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1], self._last[2]
        current = self.rotations(theta)
        model = _with_rotations(self.model, current)
        with warnings.catch_warnings():
            # The notes of every smoothing but the user's own run would repeat each other.
            warnings.simplefilter("ignore")
            estimate = track(model, self.recording, self.algorithm, self.params, check=False)
        self.postures = estimate.q
        predicted = model.measure(estimate.q, estimate.dq, estimate.ddq)
        if estimate.base is not None:
            # A free base's acceleration, which the chain's own readings leave out, reaches
            # every accelerometer: R_s^T a_b, R_s the sensor's orientation.
            spec = model_spec(model)
            frames = frame_rotations(model, estimate.q)
            columns = model.measurement_columns()
            first = BASE_COLUMNS.index("ddbase_x")
            accel = estimate.base[:, first : first + 3]
            for entry in spec["sensor"]:
                name = f"{entry['name']}_acc_x"
                if name in columns:
                    i = columns.index(name)
                    seen = frames[entry["frame"]] @ current[entry["name"]]
                    predicted[:, i : i + 3] += np.einsum("kji,kj->ki", seen, accel)
        self._last = (key, current, predicted)
        return current, predicted

    def _wahba(self, current: dict[str, np.ndarray], predicted: np.ndarray,
               rows: np.ndarray) -> np.ndarray:
        """The M step on the samples `rows` (a boolean mask): each free sensor's turn from
        its start that best lays its readings onto those its segment's smoothed motion
        predicts, weighted by their noise."""
        out = np.empty(3 * len(self.sensors))
        for k, sensor in enumerate(self.sensors):
            seen, known = [], []
            for column, model_column, std in self.rows[k]:
                seen.append(self.recording.z[rows, column : column + 3] / std)
                known.append(predicted[rows, model_column : model_column + 3]
                             @ current[sensor].T / std)
            s_rows, f_rows = np.vstack(seen), np.vstack(known)
            u, _, vt = np.linalg.svd(f_rows.T @ s_rows)
            rotation = u @ np.diag([1.0, 1.0, np.linalg.det(u) * np.linalg.det(vt)]) @ vt
            turn = Rotation.from_matrix(self.start[sensor].T @ rotation)
            out[3 * k : 3 * k + 3] = turn.as_rotvec()
        return out

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        current, predicted = self._predicted(theta)
        return self._wahba(current, predicted, self.finite)

    def unturned(self) -> np.ndarray:
        """Directions (columns, the rotations' coordinates) about which no free sensor's
        gyroscope turned beyond its noise enough to tell a turn of MAX_STD_DEG: a turn delta
        changes a reading w by w x delta, so a gyroscope tells delta by sum [w]x^T [w]x over
        its noise squared, less what its noise alone gives (2 per reading and axis); a
        recording held still tells none, however the smoothing fits it."""
        found = []
        floor = 1.0 / math.radians(MAX_STD_DEG) ** 2
        for k, rows in enumerate(self.rows):
            column, _, std = rows[0]
            w = self.recording.z[self.finite, column : column + 3] / std
            information = np.sum(w * w) * np.eye(3) - w.T @ w - 2.0 * len(w) * np.eye(3)
            values, vectors = np.linalg.eigh(information)
            for value, vector in zip(values, vectors.T, strict=True):
                if value < floor:
                    column_vector = np.zeros(3 * len(self.sensors))
                    column_vector[3 * k : 3 * k + 3] = vector
                    found.append(column_vector)
        return np.array(found).T if found else np.zeros((3 * len(self.sensors), 0))

    def block_covariance(self, theta: np.ndarray) -> np.ndarray:
        """Covariance of the M step's result with the motion smoothed at theta, by batch
        means: its results on BLOCKS consecutive parts of the recording scatter about the
        whole recording's BLOCKS times as much, in variance, less one for the mean fitted
        from the same data."""
        current, predicted = self._predicted(theta)
        whole = self._wahba(current, predicted, self.finite)
        deviations = []
        for block in np.array_split(np.flatnonzero(self.finite), BLOCKS):
            rows = np.zeros(len(self.finite), dtype=bool)
            rows[block] = True
            deviations.append(self._wahba(current, predicted, rows) - whole)
        d = np.array(deviations)
        return d.T @ d / (BLOCKS * (BLOCKS - 1))


def _squarem(step: Callable[[np.ndarray], np.ndarray], theta: np.ndarray) -> np.ndarray:
    for _ in range(MAX_ROUNDS):
        first = step(theta)
        second = step(first)
        r, v = first - theta, second - 2 * first + theta
        if math.degrees(float(np.max(np.abs(r)))) < TOLERANCE_DEG:
            return second
        # SQUAREM's S3 step length, at least a plain EM step's.
        alpha = min(-float(np.linalg.norm(r)) / max(float(np.linalg.norm(v)), 1e-300), -1.0)
        try:
            theta = step(theta - 2 * alpha * r + alpha * alpha * v)
        except TrackingError:
            # An extrapolation can reach mountings whose smoothing diverges: the two plain
            # steps, which stay where the recording was tracked, stand instead.
            theta = second
    return theta


def _neighbours(model: Model, sensors: list[str]) -> list[set[int]]:
    """For each of `sensors`, the others whose segment is next to its own in the tree of
    the segments that carry them (the nearest one towards the base, those for which it is
    that, and those on its own segment)."""
    spec = model_spec(model)
    frame = {e["name"]: e["frame"] for e in spec["sensor"]}
    names = [j["name"] for j in spec["joint"]]

    def carried_above(sensor: str) -> str | None:
        # The nearest frame towards the base that carries one of `sensors`.
        carried = {frame[s] for s in sensors}
        for j in reversed(model.depends_on(sensor)):
            if names[j] != frame[sensor] and names[j] in carried:
                return names[j]
        return "base" if "base" in carried and frame[sensor] != "base" else None

    out: list[set[int]] = [set() for _ in sensors]
    for k, sensor in enumerate(sensors):
        above = carried_above(sensor)
        for m, other in enumerate(sensors):
            if m != k and (frame[other] == frame[sensor] or frame[other] == above):
                out[k].add(m)
                out[m].add(k)
    return out


def _colours(neighbours: list[set[int]]) -> list[int]:
    """A colour per sensor such that no sensor has two of one colour among itself and its
    neighbours (a distance-2 colouring, greedy)."""
    colours: list[int] = []
    for k in range(len(neighbours)):
        near = set(neighbours[k]) | {n2 for n in neighbours[k] for n2 in neighbours[n]}
        taken = {colours[m] for m in near if m < k}
        colours.append(next(c for c in range(len(neighbours) + 1) if c not in taken))
    return colours


def _jacobian(step: _EM, theta: np.ndarray) -> np.ndarray:
    """The EM map's Jacobian at theta, by forward differences. A sensor's EM step answers
    the turns of its own and of its neighbours' sensors (the smoothing couples segments
    through the joints between them), so sensors that share no neighbour are turned in one
    smoothing (Curtis, Powell and Reid 1974): one smoothing per colour and axis, not per
    sensor and axis."""
    fixed = step(theta)
    neighbours = _neighbours(step.model, step.sensors)
    colours = _colours(neighbours)
    jac = np.zeros((len(theta), len(theta)))
    for colour in sorted(set(colours)):
        turned = [k for k, c in enumerate(colours) if c == colour]
        for axis in range(3):
            moved = theta.copy()
            for k in turned:
                moved[3 * k + axis] += JACOBIAN_STEP
            response = (step(moved) - fixed) / JACOBIAN_STEP
            for k in turned:
                for m in {k} | neighbours[k]:
                    jac[3 * m : 3 * m + 3, 3 * k + axis] = response[3 * m : 3 * m + 3]
    return jac


def _unshown(model: Model, rotations: dict[str, np.ndarray], postures: np.ndarray,
             free: list[str]) -> np.ndarray:
    """Orthonormal directions (columns, the rotations' coordinates) that the motion cannot
    show: turns of sensors that a change of the joint angles takes up at every posture of
    `postures` (M, n), so that every sensor's orientation, and so every gyroscope reading,
    stays as it was. Turning sensor s by delta_s (its frame) and the joints by dq turns it,
    to first order, by M_s^T R_f^T sum_j dq_j z_j + delta_s, with z_j joint j's axis (the z
    of its parent frame) in the base frame for each joint j before s. The joints may change
    differently at each posture (a spherical joint takes up a constant turn of its segment
    by angles that vary with the posture), so at each the part of delta's effect outside
    what dq can do must vanish; what does at every posture is what no motion of these
    postures tells (a sensor after a spherical joint: all but its turn of the next joint's
    axis; the turn about the axis of the joint its segment ends). The sensors not `free`
    stay as they are; the directions are in the free sensors' coordinates."""
    spec = model_spec(model)
    names = [j["name"] for j in spec["joint"]]
    parents = [j.get("parent", names[k - 1] if k else "base") for k, j in enumerate(spec["joint"])]
    frames = frame_rotations(model, postures)
    sensors = list(model.sensor_names)
    n, m, d = len(names), len(postures), 3 * len(sensors)
    columns = np.concatenate([np.arange(3 * k, 3 * k + 3)
                              for k, s in enumerate(sensors) if s in free])
    joints = np.zeros((m, d, n))
    for k, sensor in enumerate(sensors):
        entry = next(e for e in spec["sensor"] if e["name"] == sensor)
        seen = frames[entry["frame"]] @ rotations[sensor]
        for j in model.depends_on(sensor):
            axis = frames[parents[j]][:, :, 2]
            joints[:, 3 * k : 3 * k + 3, j] = np.einsum("kji,kj->ki", seen, axis)
    outside = []
    for a in joints:
        u, singular, _ = np.linalg.svd(a, full_matrices=False)
        u = u[:, singular > 1e-9 * max(float(singular[0]), 1e-300)]
        outside.append((np.eye(d) - u @ u.T)[:, columns])
    # Each posture's rows project: a direction they all leave alone has singular value 0,
    # one that some show about sqrt(postures) or a share of it.
    _, singular, vt = np.linalg.svd(np.vstack(outside))
    return vt[singular < 1e-6 * math.sqrt(m)].T


def _open(*directions: np.ndarray) -> np.ndarray:
    """Orthonormal columns spanning all of `directions` (each a matrix of columns)."""
    stacked = np.hstack(directions)
    if stacked.shape[1] == 0:
        return stacked
    u, singular, _ = np.linalg.svd(stacked, full_matrices=False)
    return u[:, singular > 1e-6]


def _newton(step: _EM, theta: np.ndarray, jac: np.ndarray, shown: np.ndarray) -> np.ndarray:
    """Steps to EM's fixed point within the directions `shown` (orthonormal columns): EM's
    own step times (I - J)^-1, which EM's slow directions need."""
    reduced = shown.T @ (np.eye(len(theta)) - jac) @ shown
    previous = theta
    for _ in range(NEWTON_STEPS):
        # EM's own step is no measure of the distance left: along a direction where it
        # recovers a thousandth of the information, it is a thousandth of it.
        try:
            newton = shown @ np.linalg.solve(reduced, shown.T @ (step(theta) - theta))
        except TrackingError:
            # Mountings whose smoothing diverges: the last step went too far; keep the one
            # before it.
            return previous
        previous, theta = theta, theta + newton
        if math.degrees(float(np.max(np.abs(newton), initial=0.0))) < TOLERANCE_DEG:
            break
    return theta


def calibrate_model(model: Model, recording, algorithm: str | None = None,  # type: ignore[no-untyped-def]
                    params: TrackerParams | None = None,
                    pose: tuple[np.ndarray, np.ndarray] | None = None) -> ModelCalibration:
    """Every sensor's rotation on its segment that the recording's motion determines (see
    the module's description); the rest of ``model`` as it is. ``recording`` holds the
    model's columns (``load_recording``); ``algorithm`` and ``params`` are the tracker's, as
    :func:`limbtrack.track` takes them, for the second stage's smoothing. ``pose``: joint
    angles [rad] held still on the samples of a boolean mask, which sets the turns the
    motion leaves open (:func:`_held_pose`)."""
    from limbtrack.tracking.params import TrackerParams

    hinges, fits = _hinge_stage(model, recording, pose)
    # The hinges' own constraint, which no tracking biases, keeps what it calibrated; EM
    # takes the sensors it could not reach.
    free = [s for s in model.sensor_names
            if s not in hinges.turned and "gyr" in model.channels(s)]
    start = dict(hinges.rotations)
    if pose is not None:
        # The pose's tilt first: EM then starts nearer, sensors strapped on far off included.
        _held_pose(model, recording, pose, start,
                   {s: ((), None, [np.eye(3)[i] for i in range(3)]) for s in free})
    step = _EM(model, recording, start, free, algorithm,
               params if params is not None else TrackerParams())
    n = 3 * len(free)
    theta = np.zeros(n)
    cov = np.zeros((n, n))
    unshown = np.zeros((n, 0))
    if free:
        step(theta)
        postures = step.postures[:: max(1, len(step.postures) // POSTURES)]
        unshown = _open(_unshown(model, step.rotations(theta), postures, free), step.unturned())
    if unshown.shape[1] < n:
        theta = _squarem(step, theta)
        jac = _jacobian(step, theta)
        shown = np.linalg.svd(np.eye(n) - unshown @ unshown.T)[0][:, : n - unshown.shape[1]]
        theta = _newton(step, theta, jac, shown)
        # The rotations solve theta = F(theta), EM's map; the M step's scatter C (batch
        # means of its blocks: the smoothed motion's errors are correlated in time, which
        # the readings' white noise alone would not say) reaches them through the
        # fixed point's slope: V = (I - J)^-1 C (I - J)^-T, within what the motion shows.
        conditional = step.block_covariance(theta)
        slope = np.linalg.inv(shown.T @ (np.eye(n) - jac) @ shown)
        cov = shown @ slope @ (shown.T @ conditional @ shown) @ slope.T @ shown.T
    rotations = dict(start)
    if free:
        # What is open, seen from where EM ends: the joint axes there are what it found.
        unshown = _open(_unshown(model, step.rotations(theta), postures, free), step.unturned())
    for sensor, rotation in step.rotations(theta).items():
        if sensor not in free:
            continue
        axes = _sensor_axes(unshown, free.index(sensor))
        if len(axes) == 1:
            # EM's fixed points run along the turn about this axis; keep the stage before's
            # turn about it, with the axis where EM put it: the smallest turn from there
            # that lays the axis the sensor sees onto where EM's rotation puts it.
            before = start[sensor]
            rotation = _smallest_turn(before @ axes[0], rotation @ axes[0]) @ before
        elif len(axes) > 1:
            rotation = start[sensor]
        rotations[sensor] = rotation
    records = {}
    for sensor in model.sensor_names:
        if sensor in hinges.turned:
            records[sensor] = hinges.turned[sensor]
            continue
        if sensor not in free:
            # Without a gyroscope nothing here turns it.
            records[sensor] = ((), None, [np.eye(3)[i] for i in range(3)])
            continue
        k = free.index(sensor)
        rows = slice(3 * k, 3 * k + 3)
        axes = _sensor_axes(unshown, k)
        std = math.degrees(math.sqrt(max(float(np.trace(cov[rows, rows])), 0.0)))
        if len(axes) >= 3 or std > MAX_STD_DEG:
            # Not shown, or shown too poorly to turn the sensor by: as the stage before.
            rotations[sensor] = start[sensor]
            records[sensor] = ((), None, [np.eye(3)[i] for i in range(3)])
            continue
        records[sensor] = ((), std, axes)
    if pose is not None:
        records = _held_pose(model, recording, pose, rotations, records)
    changes = []
    for sensor, (joints, std, axes) in records.items():
        nominal = quat_to_matrix(model.mountings[sensor][1])
        cos_turn = (np.trace(rotations[sensor] @ nominal.T) - 1) / 2
        turned = math.degrees(math.acos(float(np.clip(cos_turn, -1, 1))))
        if std is None:
            left_open = "kept: the motion does not show its rotation"
        elif len(joints) == 1 and len(axes) == 1 and sensor in hinges.turned:
            left_open = f"the turn about the axis of {joints[0]}"
        else:
            left_open = ", ".join("the turn about [" + ", ".join(f"{v:+.2f}" for v in axis) + "]"
                                  for axis in axes)
        changes.append(SensorChange(sensor, turned, std, joints, left_open))
    return ModelCalibration(_with_rotations(model, rotations), fits, changes)


def _sensor_axes(unshown: np.ndarray, k: int) -> list[np.ndarray]:
    """Free sensor k's part of what the motion leaves open (`unshown`'s columns), as axes
    of its own frame."""
    hidden, singular, _ = np.linalg.svd(unshown[3 * k : 3 * k + 3], full_matrices=False)
    return [hidden[:, i] for i in range(len(singular)) if singular[i] > 0.5]


def _acc_noise(model: Model, sensor: str) -> float:
    spec = model_spec(model)
    entry = next(e for e in spec["sensor"] if e["name"] == sensor)
    return float({**spec["noise"], **entry.get("noise", {})}["acc"])


def _held_pose(model: Model, recording, pose: tuple[np.ndarray, np.ndarray],  # type: ignore[no-untyped-def]
               rotations: dict[str, np.ndarray],
               records: dict[str, tuple[tuple[str, ...], float | None, list[np.ndarray]]]
               ) -> dict[str, tuple[tuple[str, ...], float | None, list[np.ndarray]]]:
    """Turns each sensor about what the motion left open so that, held at the pose
    (``pose``: the joint angles [rad] and a boolean mask of the samples it is held for),
    its accelerometer reads up where the model's segment has it: about the one axis left
    open, the turn that lays gravity best (what is left open then is none); a sensor with
    more left open takes the smallest turn that lays gravity, and keeps the turn about the
    vertical open. The pose counts as held exactly: its own error goes into the zeros."""
    from limbtrack.calibration.mounting import _frame_up

    angles, held = pose
    out = dict(records)
    for sensor, (joints, std, axes) in records.items():
        column = f"{sensor}_acc_x"
        if not axes or column not in recording.columns:
            continue
        i = recording.columns.index(column)
        acc = recording.z[held, i : i + 3]
        acc = acc[np.all(np.isfinite(acc), axis=1)]
        if len(acc) == 0:
            continue
        rotation = rotations[sensor]
        seen = rotation @ (acc.mean(axis=0) / np.linalg.norm(acc.mean(axis=0)))
        # The held direction's own noise: the accelerometer's over gravity, averaged.
        noise = math.degrees(_acc_noise(model, sensor) / np.linalg.norm(acc.mean(axis=0))
                             / math.sqrt(len(acc)))
        up = _frame_up(model, sensor, angles)
        if len(axes) == 1:
            axis = rotation @ axes[0]
            flat = [v - axis * (axis @ v) for v in (seen, up)]
            if min(np.linalg.norm(v) for v in flat) < 0.1:
                continue  # gravity along the axis cannot tell a turn about it
            angle = math.atan2(float(axis @ np.cross(flat[0], flat[1])), float(flat[0] @ flat[1]))
            rotations[sensor] = Rotation.from_rotvec(axis * angle).as_matrix() @ rotation
            out[sensor] = (joints, math.hypot(std or 0.0, noise / np.linalg.norm(flat[0])), [])
        else:
            rotations[sensor] = _smallest_turn(seen, up) @ rotation
            vertical = rotations[sensor].T @ up
            out[sensor] = (joints, math.hypot(std or 0.0, noise), [vertical])
    return out


def _with_stds(model: Model, calibration: ModelCalibration) -> Model:
    """``model`` (its own keys and channels) with the calibrated rotations, and each turned
    sensor's std as its optional ``rotation_std_deg``."""
    from limbtrack.body.spec import model_from_spec

    spec = model_spec(model)
    rotations = calibration.model.mountings
    for change in calibration.changes:
        entry = next(e for e in spec["sensor"] if e["name"] == change.sensor)
        entry["rotation"] = [float(v) for v in rotations[change.sensor][1]]
        if change.std_deg is not None:
            entry["rotation_std_deg"] = float(change.std_deg)
    return model_from_spec(spec)


def summary(calibration: ModelCalibration) -> str:
    """The table a user reads: each sensor's turn from the model's, its std, the hinges the
    first stage used, and what the motion left open."""
    lines = ["sensor  turned [deg]  std [deg]  hinges  left open (sensor frame)"]
    for c in calibration.changes:
        std = f"{c.std_deg:.2f}" if c.std_deg is not None else "-"
        lines.append(f"{c.sensor}  {c.turned_deg:.2f}  {std}  {','.join(c.joints) or '-'}  "
                     f"{c.open or 'nothing'}")
    return "\n".join(lines)


def calibrate_recording(model: Model, tracked: Model, recording,  # type: ignore[no-untyped-def]
                        output: str | None = None, algorithm: str | None = None,
                        params: TrackerParams | None = None,
                        pose: tuple[np.ndarray, np.ndarray] | None = None) -> Model:
    """``model`` with the sensor rotations ``calibrate_model`` finds for ``tracked`` (the
    model less the channels left out, which ``recording`` is read for); the table
    (:func:`summary`) on standard error, and the model written to ``output`` when given.
    The model keeps every key and channel of its own."""
    import sys

    from limbtrack.io.streams import open_output

    calibration = calibrate_model(tracked, recording, algorithm, params, pose)
    print(summary(calibration), file=sys.stderr)
    calibrated = _with_stds(model, calibration)
    if output is not None:
        with open_output(output) as f:
            f.write(calibrated.to_toml())
    return calibrated


def _smallest_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation matrix of the smallest turn taking unit vector a onto unit vector b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # Opposite: a half turn about any axis perpendicular to a.
        p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        p /= np.linalg.norm(p)
        return 2 * np.outer(p, p) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx
