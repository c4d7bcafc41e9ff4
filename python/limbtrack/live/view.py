"""The 3D view of an estimate with rerun (``pip install 'limbtrack[view]'``): the chain as
segments and the IMUs as frames over time, by forward kinematics of the joint angles.

What is drawn, on rerun's timeline ``t`` (the recording's time, s):

- ``world/base/<role>/chain``: one segment per joint, from its parent frame's origin to its
  own (the role is ``estimate`` or ``truth``); ``world/base/<role>/joints``: the origins.
  A free base's position (:attr:`~limbtrack.io.recording.Estimate.base`) carries all of it, and
  ``world/base/<role>/base_path``, static, is the line of the base's positions.
- ``world/base/<role>/<sensor>``: each IMU's frame (x red, y green, z blue).
- ``world/base/estimate/uncertainty/<sensor>``: the ellipsoid of two standard deviations of
  the IMU's position, the joint angles' standard deviations carried to it to first order,
  and a free base's position's added. An estimate file holds marginal standard deviations
  only, so the joints and the base axes are taken as independent there.
- ``world/base/estimate/<sensor>/acc`` and ``.../mag``: with a recording, its accelerometer
  (specific force, 1 cm per m/s^2) and magnetometer (10 cm for the model's field strength)
  readings as arrows in the estimated sensor frame: at rest the accelerometer's points up,
  and the magnetometer's keeps the field's direction in the world when the estimate is right.
- ``angles/<joint>/<role>``: the joint angle, degrees; for the estimate with the band of two
  standard deviations (three series: the angle, less and plus two standard deviations);
  ``std/<joint>``: the estimate's standard deviation, degrees.

``world`` is the ENU earth frame (z up); ``world/base`` holds the model's base frame turned
into it (:func:`limbtrack.body.orientation.earth_from_base`), its origin at the world's: where a
free base is on average.
"""

from __future__ import annotations

import contextlib
import os
import queue
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from limbtrack._core import Model
from limbtrack.body.orientation import (
    earth_from_base,
    frame_parents,
    frame_poses,
    quat_from_matrix,
    quat_to_matrix,
    rotate,
    sensor_poses,
    sensor_positions,
)
from limbtrack.body.spec import model_spec
from limbtrack.io.recording import Estimate, Recording
from limbtrack.io.streams import open_output, output_path

if TYPE_CHECKING:
    import rerun
    from matplotlib.figure import Figure

__all__ = [
    "ChainGeometry",
    "chain_geometry",
    "position_covariance",
    "entity_paths",
    "require_rerun",
    "write_view",
    "LiveView",
    "plot_chain",
]

#: rerun's application id of every limbtrack recording.
APPLICATION = "limbtrack"
#: Standard deviations spanned by the uncertainty ellipsoids and the angle bands.
SIGMAS = 2.0
#: Length of the drawn IMU axes, m.
AXIS_LENGTH = 0.06
#: Arrow length per unit of reading: m per m/s^2, and m per the model's field strength.
ACC_SCALE = 0.01
MAG_SCALE = 0.1
#: Colours (RGB) of the estimate and of the truth, in the 3D view and the plots.
COLORS = {"estimate": (31, 119, 180), "truth": (90, 90, 90)}
#: Step of the finite differences that carry joint angle uncertainty to positions, rad.
_STEP = 1e-6


def require_rerun() -> Any:
    """The ``rerun`` module, or a ``ValueError`` saying how to install it."""
    try:
        import rerun
    except ModuleNotFoundError:
        raise ValueError("the 3D view needs rerun: pip install 'limbtrack[view]'") from None
    return rerun


@dataclass
class ChainGeometry:
    """The chain drawn at each of N instants.

    Attributes:
        t: times, s, (N,).
        points: origins of the base frame and of each joint's frame, along the base axes from
            the base's mean position, m, (N, 1 + n, 3).
        segments: pairs of indices into ``points``: each joint's parent frame and its own.
        sensors: for each IMU, its origin (N, 3), m, and ``base_from_sensor`` quaternion
            (N, 4) [w, x, y, z].
    """

    t: np.ndarray
    points: np.ndarray
    segments: list[tuple[int, int]]
    sensors: dict[str, tuple[np.ndarray, np.ndarray]]


def chain_geometry(
    model: Model, t: np.ndarray, q: np.ndarray, base: np.ndarray | None = None
) -> ChainGeometry:
    """The chain at joint angles ``q`` (N, n), rad, by forward kinematics, carried by a free
    base's position ``base`` (N, 3), m, when given."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    frames = frame_poses(model, q)
    names = list(frames)
    segments = [(names.index(parent), names.index(joint))
                for joint, parent in frame_parents(model).items()]
    points = np.stack([origin for _, origin in frames.values()], axis=1)
    sensors = sensor_poses(model, q)
    if base is not None:
        shift = np.atleast_2d(np.asarray(base, dtype=np.float64))
        points = points + shift[:, None, :]
        sensors = {s: (position + shift, turn) for s, (position, turn) in sensors.items()}
    return ChainGeometry(np.asarray(t, dtype=np.float64), points, segments, sensors)


def position_covariance(model: Model, q: np.ndarray, q_std: np.ndarray) -> dict[str, np.ndarray]:
    """For each IMU, the covariance (N, 3, 3), m^2, of its position in the base frame at joint
    angles ``q`` (N, n) with independent errors of standard deviation ``q_std`` (N, n): J
    diag(std^2) J^T with J the position's Jacobian in q, by finite differences."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    q_std = np.atleast_2d(np.asarray(q_std, dtype=np.float64))
    here = sensor_positions(model, q)
    covariance = {s: np.zeros((len(q), 3, 3)) for s in here}
    for k in range(q.shape[1]):
        moved = q.copy()
        moved[:, k] += _STEP
        for s, position in sensor_positions(model, moved).items():
            column = (position - here[s]) / _STEP * q_std[:, k, None]
            covariance[s] += column[:, :, None] * column[:, None, :]
    return covariance


def _ellipsoids(covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half sizes (N, 3) of the ellipsoids of SIGMAS standard deviations and their rotations
    as rerun's [x, y, z, w] quaternions (N, 4)."""
    values, vectors = np.linalg.eigh(covariance)
    # eigh may return a reflection; a rotation needs a determinant of +1.
    vectors[:, :, 2] *= np.sign(np.linalg.det(vectors))[:, None]
    half_sizes = SIGMAS * np.sqrt(np.clip(values, 0.0, None))
    return half_sizes, _xyzw(quat_from_matrix(vectors))


def _xyzw(quaternion: np.ndarray) -> np.ndarray:
    return np.asarray(quaternion)[..., [1, 2, 3, 0]]


def entity_paths(model: Model, truth: bool = False, readings: bool = False) -> list[str]:
    """The entities that a view of an estimate of ``model`` (with the truth, with a
    recording's readings) holds data at over time."""
    roles = ["estimate", "truth"] if truth else ["estimate"]
    paths = []
    for role in roles:
        paths += [f"world/base/{role}/chain", f"world/base/{role}/joints"]
        paths += [f"world/base/{role}/{s}" for s in model.sensor_names]
        paths += [f"angles/{j}/{role}" for j in model.joint_names]
    paths += [f"world/base/estimate/uncertainty/{s}" for s in model.sensor_names]
    paths += [f"std/{j}" for j in model.joint_names]
    if readings:
        paths += [f"world/base/estimate/{s}/{c}" for s in model.sensor_names
                  for c in model.channels(s) if c in ("acc", "mag")]
    return paths


def _setup(rr: Any, rec: rerun.RecordingStream, model: Model, truth: bool) -> None:
    """What does not change over time: the frames, the IMU axes, the plots' styles."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/base", rr.Transform3D(quaternion=_xyzw(earth_from_base(model))), static=True)
    for role in ["estimate", "truth"] if truth else ["estimate"]:
        for s in model.sensor_names:
            rec.log(f"world/base/{role}/{s}", rr.TransformAxes3D(axis_length=AXIS_LENGTH),
                    static=True)
        for j in model.joint_names:
            names = [f"{j} {role}"]
            colors: list[tuple[int, ...]] = [COLORS[role]]
            if role == "estimate":
                names += [f"{j} {sign}{SIGMAS:g} std" for sign in ("-", "+")]
                colors += [(*COLORS["estimate"], 90)] * 2
            rec.log(f"angles/{j}/{role}", rr.SeriesLines(colors=colors, names=names),
                    static=True)
    for j in model.joint_names:
        rec.log(f"std/{j}", rr.SeriesLines(colors=[COLORS["estimate"]], names=[f"{j} std"]),
                static=True)


def _send_trajectory(rr: Any, rec: rerun.RecordingStream, model: Model,
                     trajectory: Estimate, role: str) -> None:
    """The chain, the IMUs, the angles and a free base's path of ``role``, from a
    trajectory and, for an estimate, its standard deviations."""
    n = model.n_joints
    t, q, std, base = trajectory.t, trajectory.q, trajectory.std, trajectory.base_position
    geometry = chain_geometry(model, t, q, base)
    times = [rr.TimeColumn("t", duration=geometry.t)]
    count = len(t)
    if base is not None:
        rec.log(f"world/base/{role}/base_path",
                rr.LineStrips3D([base], colors=[COLORS[role]]), static=True)
    strips = geometry.points[:, [list(pair) for pair in geometry.segments]]
    rec.send_columns(
        f"world/base/{role}/chain", indexes=times,
        columns=rr.LineStrips3D.columns(
            strips=strips.reshape(-1, 2, 3),
            colors=np.tile(COLORS[role], (count * len(geometry.segments), 1)),
        ).partition([len(geometry.segments)] * count),
    )
    points = geometry.points.shape[1]
    rec.send_columns(
        f"world/base/{role}/joints", indexes=times,
        columns=rr.Points3D.columns(
            positions=geometry.points.reshape(-1, 3),
            colors=np.tile(COLORS[role], (count * points, 1)),
        ).partition([points] * count),
    )
    for s, (position, quaternion) in geometry.sensors.items():
        rec.send_columns(
            f"world/base/{role}/{s}", indexes=times,
            columns=rr.Transform3D.columns(translation=position, quaternion=_xyzw(quaternion)),
        )
    degrees = np.degrees(q)
    if std is None:
        for k, j in enumerate(model.joint_names):
            rec.send_columns(f"angles/{j}/{role}", indexes=times,
                             columns=rr.Scalars.columns(scalars=degrees[:, k]))
        return
    q_std = std[:, :n]
    std_degrees = np.degrees(q_std)
    for k, j in enumerate(model.joint_names):
        band = SIGMAS * std_degrees[:, k]
        series = np.column_stack([degrees[:, k], degrees[:, k] - band, degrees[:, k] + band])
        rec.send_columns(f"angles/{j}/{role}", indexes=times,
                         columns=rr.Scalars.columns(scalars=series.reshape(-1)).partition(
                             [3] * count))
        rec.send_columns(f"std/{j}", indexes=times,
                         columns=rr.Scalars.columns(scalars=std_degrees[:, k]))
    for s, covariance in position_covariance(model, q, q_std).items():
        if trajectory.base_std is not None:
            covariance[:, range(3), range(3)] += trajectory.base_std[:, :3] ** 2
        finite = np.isfinite(covariance).all(axis=(1, 2))
        half_sizes, rotations = _ellipsoids(np.where(finite[:, None, None], covariance, 0.0))
        rec.send_columns(
            f"world/base/estimate/uncertainty/{s}",
            indexes=[rr.TimeColumn("t", duration=geometry.t[finite])],
            columns=rr.Ellipsoids3D.columns(
                centers=geometry.sensors[s][0][finite], half_sizes=half_sizes[finite],
                quaternions=rotations[finite],
                colors=np.tile((*COLORS["estimate"], 60), (int(finite.sum()), 1)),
            ),
        )


def _send_readings(rr: Any, rec: rerun.RecordingStream, model: Model,
                   recording: Recording) -> None:
    """The accelerometer and magnetometer readings as arrows in the estimated sensor frames."""
    field = float(np.linalg.norm(model_spec(model)["field"]))
    scale = {"acc": ACC_SCALE, "mag": MAG_SCALE / field if field > 0 else 0.0}
    for s in model.sensor_names:
        for c in model.channels(s):
            if c not in scale:
                continue
            k = recording.columns.index(f"{s}_{c}_x")
            vectors = recording.z[:, k : k + 3] * scale[c]
            # A gap in the readings (NaN) is a missing arrow, not an arrow to nowhere.
            keep = np.isfinite(vectors).all(axis=1)
            rec.send_columns(
                f"world/base/estimate/{s}/{c}",
                indexes=[rr.TimeColumn("t", duration=recording.t[keep])],
                columns=rr.Arrows3D.columns(vectors=vectors[keep]),
            )


def _recording_stream(rr: Any, model: Model) -> rerun.RecordingStream:
    rec = rr.RecordingStream(APPLICATION)
    rec.send_recording_name(f"limbtrack {model.name}")
    return rec


def write_view(
    model: Model,
    estimate: Estimate,
    save: str | os.PathLike[str] | None = None,
    truth: Estimate | None = None,
    recording: Recording | None = None,
) -> None:
    """Draw ``estimate`` (and ``truth`` beside it, and the readings of ``recording`` in its
    sensor frames) into a rerun recording: saved as ``save`` (a ``.rrd`` file, written whole
    or not at all), or without ``save`` shown in a rerun viewer spawned for it."""
    rr = require_rerun()
    _check_joints(model, estimate, "estimate")
    if truth is not None:
        _check_joints(model, truth, "truth")
    if recording is not None:
        recording = recording.select(list(model.measurement_columns()))
    rec = _recording_stream(rr, model)
    with _sink(rec, save):
        _setup(rr, rec, model, truth is not None)
        _send_trajectory(rr, rec, model, estimate, "estimate")
        if truth is not None:
            _send_trajectory(rr, rec, model, truth, "truth")
        if recording is not None:
            _send_readings(rr, rec, model, recording)


def _check_joints(model: Model, trajectory: Estimate, what: str) -> None:
    if trajectory.joint_names != list(model.joint_names):
        raise ValueError(
            f"{trajectory.source or what}: its joints {', '.join(trajectory.joint_names)} are "
            f"not model {model.name!r}'s ({', '.join(model.joint_names)}); give its model with "
            "--model"
        )


def _check_display() -> None:
    """Refuse to spawn a viewer that has no screen to open on (on Linux, no X11 or Wayland
    display): rerun would try for seconds, then fail."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ValueError(
            "no display for the rerun viewer (neither DISPLAY nor WAYLAND_DISPLAY is set); "
            "write the view to a file with --save FILE.rrd (for live: --view-save) and open it "
            "with 'rerun FILE.rrd' where there is a display"
        )


@contextlib.contextmanager
def _sink(rec: rerun.RecordingStream, save: str | os.PathLike[str] | None) -> Iterator[None]:
    """Where a recording stream goes: a ``.rrd`` file, written whole when the block ends
    without an exception, or a rerun viewer spawned for it."""
    if save is None:
        _check_display()
        rec.spawn()
        try:
            yield
        finally:
            try:
                rec.flush()
            except RuntimeError as e:  # the viewer did not start, or went away
                raise ValueError(f"the rerun viewer did not take the view ({e}); write it to "
                                 "a file with --save FILE.rrd and open that with rerun") from None
        return
    with output_path(save) as path:
        rec.save(path)
        try:
            yield
        finally:
            # The file is complete (its footer written) only once the stream lets go of it.
            rec.flush()
            rec.disconnect()


def plot_chain(
    model: Model,
    estimate: Estimate,
    path: str | os.PathLike[str],
    truth: Estimate | None = None,
    instants: int = 6,
) -> Figure:
    """A PNG of the chain at ``instants`` times spread over the estimate (matplotlib 3D, in
    the earth frame, z up): the same forward kinematics as the rerun view, the estimate in
    colour with its IMU axes and a square at its base, the truth in grey, each carried by a
    free base's position, whose whole path is a thin line. For documents, where no viewer runs."""
    from limbtrack.experiment.plots import _figure

    index = np.linspace(0, len(estimate) - 1, instants).round().astype(int)
    t = estimate.t[index]
    shown = [("estimate", estimate, index)]
    if truth is not None:
        shown.append(("truth", truth, np.clip(np.searchsorted(truth.t, t), 0, len(truth) - 1)))
    drawn = []
    paths = {}
    for role, trajectory, at in shown:
        base = trajectory.base_position
        drawn.append((role, chain_geometry(model, trajectory.t[at], trajectory.q[at],
                                           None if base is None else base[at])))
        if base is not None:
            paths[role] = base
    turn = earth_from_base(model)
    columns = min(instants, 3)
    rows = -(-instants // columns)
    figure = _figure(3.2 * columns, 3.2 * rows)
    # The chain's length and the base's path, to a tenth of a metre: every instant on the
    # same axes.
    reach = np.ceil(10 * max(float(np.abs(p).max()) for p in
                             [*(g.points for _, g in drawn), *paths.values()])) / 10
    for i in range(instants):
        ax = figure.add_subplot(rows, columns, i + 1, projection="3d")
        for role, line in paths.items():
            ax.plot(*rotate(turn, line).T, color=np.array(COLORS[role]) / 255, lw=0.6, ls=":")
        for role, geometry in drawn:
            points = rotate(turn, geometry.points[i])
            color = np.array(COLORS[role]) / 255
            for a, b in geometry.segments:
                ax.plot(*points[[a, b]].T, color=color, lw=3 if role == "estimate" else 1.5,
                        ls="-" if role == "estimate" else "--", marker="o", ms=3)
            if role != "estimate":
                continue
            # Open and larger than the joints' dots, which the depth sorting may draw over it.
            ax.plot(*points[:1].T, color="black", marker="s", ms=9, mfc="none", mew=1.5,
                    ls="none", label="base")
            for position, quaternion in geometry.sensors.values():
                origin = rotate(turn, position[i])
                axes = rotate(turn, quat_to_matrix(quaternion[i]).T) * AXIS_LENGTH
                for axis, c in zip(axes, ("tab:red", "tab:green", "tab:blue"), strict=True):
                    ax.plot(*np.stack([origin, origin + axis]).T, color=c, lw=1.5)
        # Inside the limits: the labels of +reach on one axis and -reach on the next would
        # meet at the box's corner.
        ticks = [-reach / 2, 0.0, reach / 2]
        ax.set(xlim=(-reach, reach), ylim=(-reach, reach), zlim=(-reach, reach),
               xticks=ticks, yticks=ticks, zticks=ticks)
        ax.set_xlabel("east, m", fontsize="x-small", labelpad=-8)
        ax.set_ylabel("north, m", fontsize="x-small", labelpad=-8)
        ax.set_zlabel("up, m", fontsize="x-small", labelpad=-8)
        ax.set_box_aspect((1, 1, 1))
        ax.set_title(f"t = {t[i]:.2f} s", fontsize="small")
        ax.tick_params(labelsize="xx-small", pad=-2)
    legend = "estimate (blue, IMU axes x/y/z red/green/blue, its base a black square)"
    if truth is not None:
        legend += ", truth (grey, dashed)"
    figure.suptitle(f"{estimate.source or 'estimate'}: {legend}", fontsize="small")
    with open_output(path, binary=True) as f:
        figure.savefig(f, format="png")
    return figure


class LiveView:
    """The view of estimates as they come (``limbtrack live --view``), a context manager: a
    rerun viewer spawned for them, or a ``.rrd`` file ``save`` written whole when the block
    ends. A thread of its own draws what has come every ``interval`` s, as one block:
    forward kinematics and rerun cost much the same for one sample as for many, and the
    tracking does not wait while a block is drawn (the core and liblsl let go of the
    interpreter while they work)."""

    def __init__(self, model: Model, save: str | os.PathLike[str] | None = None,
                 interval: float = 0.1) -> None:
        self.rr = require_rerun()
        self.model = model
        self.interval = interval
        self.save = save
        self.rec = _recording_stream(self.rr, model)
        self._queue: queue.SimpleQueue[tuple[float, np.ndarray, np.ndarray]] = (
            queue.SimpleQueue())
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._draw, name="limbtrack view", daemon=True)
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> LiveView:
        self._stack.enter_context(_sink(self.rec, self.save))
        _setup(self.rr, self.rec, self.model, truth=False)
        self._thread.start()
        return self

    def __exit__(self, kind: Any, value: Any, traceback: Any) -> None:
        self._stop.set()
        self._thread.join()
        if kind is None and self._error is not None:
            failure = self._failed()
            self._stack.__exit__(ValueError, failure, None)  # no partial file left
            raise failure
        self._stack.__exit__(kind, value, traceback)

    def _failed(self) -> ValueError:
        return ValueError(f"the 3D view stopped: {self._error}")

    def add(self, t: float, mean: np.ndarray, std: np.ndarray) -> None:
        """One estimate, drawn with the next block."""
        if self._error is not None:
            raise self._failed()
        self._queue.put((t, mean, std))

    def _draw(self) -> None:
        try:
            while not self._stop.wait(self.interval):
                self._send()
            self._send()
        except Exception as e:  # said by the next add, or on leaving
            self._error = e

    def _send(self) -> None:
        block = []
        while not self._queue.empty():
            block.append(self._queue.get())
        if block:
            t, mean, std = zip(*block, strict=True)
            estimate = Estimate(np.array(t), np.stack(mean), np.stack(std),
                                list(self.model.state_columns()))
            _send_trajectory(self.rr, self.rec, self.model, estimate, "estimate")
