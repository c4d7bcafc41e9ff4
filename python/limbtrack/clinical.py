"""Clinical joint angles: the ISB recommendation for the shoulder, elbow and forearm (Wu et al.
2005, J Biomech 38:981-992), from a chain's joint angles by forward kinematics.

ISB defines segment frames (X forward, Y up along the segment, Z to the right) and the
rotation sequences between them. A chain's joint angles are converted through the frames of
its joints that the segments are rigid with, so the conversion is defined per chain:
:data:`ARM5` says where arm5's segments are, and a model whose chain is not one of
:data:`CHAINS` is refused (docs/opensim.md, "Clinical angles").

- Humerothoracic, Y-X-Y: ``thorax_from_humerus = Ry(plane) Rx(-elevation) Ry(axial)``: the
  ISB sequence with its second angle taken in [-180, 0] deg and its size reported as the
  elevation, so that the elevation is the angle between the humerus and the thorax's
  downward -Y, 0 hanging and 180 overhead; plane of elevation 0 is abduction (the humerus
  moving to +Z), 90 forward flexion; axial rotation positive inward. At an elevation of 0
  or 180 deg the plane and the axial rotation turn about one axis; the plane is then 0.
- Elbow, Z-X-Y: ``humerus_from_forearm = Rz(flexion) Rx(carrying) Ry(pronation)``.

Angles are in degrees. Standard deviations are propagated from the joint angles' by the
unscented transform.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.formats import write_table
from limbtrack.formats.table import BLOCK_ROWS
from limbtrack.io import STD_SUFFIX, Estimate, PathOrFile, angles_of
from limbtrack.orientation import frame_rotations
from limbtrack.spec import model_spec

__all__ = ["ARM5", "CHAINS", "CONVENTIONS", "ISB_ANGLES", "ClinicalAngles", "IsbChain",
           "clinical_angles", "isb_angles", "isb_chain", "save_angles"]

#: Conventions :func:`clinical_angles` knows.
CONVENTIONS = ("isb",)

#: The angles of the ISB conversion, in their order.
ISB_ANGLES = ("shoulder_plane_of_elevation", "shoulder_elevation", "shoulder_axial_rotation",
              "elbow_flexion", "forearm_pronation")


def _axes(*columns: Sequence[float]) -> np.ndarray:
    return np.array(columns, dtype=np.float64).T


@dataclass(frozen=True)
class IsbChain:
    """Where the ISB segments are in a chain.

    Attributes:
        name: the chain's name, for messages.
        rotations: ``(alpha_deg, offset_deg)`` of each joint of the serial chain: what sets
            the orientation of its frames (lengths and sensors do not).
        thorax: the thorax's axes X, Y, Z as columns, in base coordinates: the base frame
            stands in for the thorax.
        humerus, forearm: the 0-based index of the joint whose frame the segment is rigid
            with, and the segment's axes X, Y, Z as columns in that frame's coordinates.
    """

    name: str
    rotations: tuple[tuple[float, float], ...]
    thorax: np.ndarray
    humerus: tuple[int, np.ndarray]
    forearm: tuple[int, np.ndarray]

    def matches(self, model: Model) -> bool:
        joints = model_spec(model)["joint"]
        if len(joints) != len(self.rotations):
            return False
        for k, (joint, (alpha, offset)) in enumerate(zip(joints, self.rotations, strict=True)):
            serial = joint.get("parent", "base" if k == 0 else joints[k - 1]["name"])
            if serial != ("base" if k == 0 else joints[k - 1]["name"]):
                return False
            if not (math.isclose(joint.get("alpha_deg", 0.0), alpha, abs_tol=1e-9)
                    and math.isclose(joint.get("offset_deg", 0.0), offset, abs_tol=1e-9)):
                return False
        return True


#: arm5 (crates/limbtrack-core/models/arm5.toml). Base: x down, y forward, z = x * y to the
#: right. The humerus is rigid with frame 3, at the elbow, whose y runs down the humerus and
#: whose z is the elbow's axis; the forearm with frame 5, at the wrist, whose z runs down the
#: forearm. At q = 0 (hanging, the N-pose) every segment's axes are the thorax's.
ARM5 = IsbChain(
    name="arm5",
    rotations=((90.0, 0.0), (90.0, 90.0), (90.0, 90.0), (-90.0, 0.0), (0.0, 0.0)),
    # X forward = y0, Y up = -x0 (against gravity), Z = X x Y = z0.
    thorax=_axes((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    # X = -x3, Y = -y3 (up the humerus), Z = z3 (the elbow's axis, flexion positive).
    humerus=(2, _axes((-1, 0, 0), (0, -1, 0), (0, 0, 1))),
    # X = -x5, Y = -z5 (up the forearm), Z = -y5.
    forearm=(4, _axes((-1, 0, 0), (0, 0, -1), (0, -1, 0))),
)

#: The chains the ISB conversion knows.
CHAINS = (ARM5,)


def isb_chain(model: Model) -> IsbChain:
    """The entry of :data:`CHAINS` that ``model``'s chain is, or a ``ValueError`` saying what
    the conversion needs."""
    for chain in CHAINS:
        if chain.matches(model):
            return chain
    known = "; ".join(
        f"{c.name}, a serial chain of joints with (alpha_deg, offset_deg) "
        + ", ".join(f"({a:g}, {o:g})" for a, o in c.rotations)
        for c in CHAINS
    )
    raise ValueError(
        f"model {model.name!r}: no ISB conversion for its chain: the conversion is defined by "
        f"which joint frames are the humerus and the forearm, known for {known}; give such "
        "a model (--model), or add the chain's segments to limbtrack.clinical.CHAINS"
    )


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - angle, 2 * np.pi)


def _humerothoracic(r: np.ndarray) -> np.ndarray:
    """(plane, elevation, axial) of rotations ``r`` (..., 3, 3) = Ry(a) Rx(b) Ry(c) with b in
    [0, pi], which is Ry(a - pi) Rx(-b) Ry(c + pi)."""
    sin_b = np.hypot(r[..., 0, 1], r[..., 2, 1])
    b = np.arctan2(sin_b, r[..., 1, 1])
    a = np.arctan2(r[..., 0, 1], r[..., 2, 1])
    c = np.arctan2(r[..., 1, 0], -r[..., 1, 2])
    # At b = 0 or pi, Ry(a) Rx(b) Ry(c) = Ry(a +- c) Rx(b): a = pi (plane 0) and c the rest,
    # from the first row of Ry(-pi) r = Rx(b) Ry(c).
    locked = sin_b < 1e-9
    if np.any(locked):
        a = np.where(locked, np.pi, a)
        c = np.where(locked, np.arctan2(-r[..., 0, 2], -r[..., 0, 0]), c)
    return np.stack([_wrap(a - np.pi), b, _wrap(c + np.pi)], axis=-1)


def _elbow(r: np.ndarray) -> np.ndarray:
    """(flexion, pronation) of rotations ``r`` = Rz(flexion) Rx(carrying) Ry(pronation)."""
    flexion = np.arctan2(-r[..., 0, 1], r[..., 1, 1])
    pronation = np.arctan2(-r[..., 2, 0], r[..., 2, 2])
    return np.stack([flexion, pronation], axis=-1)


def isb_angles(model: Model, q: np.ndarray) -> np.ndarray:
    """The :data:`ISB_ANGLES` [rad], (N, 5), at joint angles ``q`` [rad], (N, n) in the
    model's joint order."""
    chain = isb_chain(model)
    frames = frame_rotations(model, q)
    names = model.joint_names
    humerus = frames[names[chain.humerus[0]]] @ chain.humerus[1]
    forearm = frames[names[chain.forearm[0]]] @ chain.forearm[1]
    thorax_from_humerus = chain.thorax.T @ humerus
    humerus_from_forearm = np.swapaxes(humerus, -1, -2) @ forearm
    return np.concatenate(
        [_humerothoracic(thorax_from_humerus), _elbow(humerus_from_forearm)], axis=-1
    )


def _unscented_std(model: Model, q: np.ndarray, q_std: np.ndarray) -> np.ndarray:
    """Standard deviations of :func:`isb_angles` for joint angles ``q`` with independent
    errors of standard deviations ``q_std``, by the scaled unscented transform with the
    core's default scaling (alpha 1, beta 2, kappa 0): 2n sigma points at
    ``q +- sqrt(n) q_std`` along each joint, weights 1 / (2n) each, the centre 0 in the mean
    and 2 in the covariance. Each output is differenced from the centre's value around the
    circle, so an angle near +-180 deg spreads as little as anywhere else."""
    n = q.shape[1]
    steps = np.sqrt(n) * q_std[:, None, :] * np.eye(n)
    points = np.concatenate([q[:, None, :], q[:, None, :] + steps, q[:, None, :] - steps], 1)
    angles = isb_angles(model, points.reshape(-1, n)).reshape(len(q), 2 * n + 1, -1)
    deviation = _wrap(angles - angles[:, :1])
    mean_weights = np.full(2 * n + 1, 0.5 / n)
    mean_weights[0] = 0.0
    cov_weights = mean_weights.copy()
    cov_weights[0] = 2.0
    mean = np.einsum("k,nkj->nj", mean_weights, deviation)
    spread = deviation - mean[:, None, :]
    return np.sqrt(np.einsum("k,nkj->nj", cov_weights, spread**2))


@dataclass
class ClinicalAngles:
    """Clinical angles over time.

    Attributes:
        t: sample times [s], (N,).
        names: the angles' names, e.g. :data:`ISB_ANGLES`.
        angles: [deg], (N, len(names)), at the trajectory's joint angles.
        std: their standard deviations [deg], same shape, or None for a ground truth.
        source: where the trajectory came from.
    """

    t: np.ndarray
    names: list[str]
    angles: np.ndarray
    std: np.ndarray | None
    source: str | None = None


def clinical_angles(model: Model, trajectory: Estimate, convention: str = "isb") -> ClinicalAngles:
    """The clinical angles of an estimate or a ground truth of ``model``'s joints.

    An estimate's standard deviations are propagated from those of its joint angles, taken
    as independent (an estimate file keeps the marginal standard deviations, not the
    correlations between joints).
    """
    if convention not in CONVENTIONS:
        raise ValueError(
            f"unknown convention {convention!r}; conventions are {', '.join(CONVENTIONS)}"
        )
    isb_chain(model)
    whose = f"model {model.name!r}"
    q = angles_of(trajectory, model.joint_names, "trajectory", whose)
    q_std = None
    if trajectory.std is not None:
        # The std columns are laid out as the state's, the joint angles' first.
        q_std = trajectory.std[:, [trajectory.joint_names.index(j) for j in model.joint_names]]
    angles = np.empty((len(q), len(ISB_ANGLES)))
    spread = None if q_std is None else np.empty_like(angles)
    for start in range(0, len(q), BLOCK_ROWS):
        rows = slice(start, start + BLOCK_ROWS)
        angles[rows] = isb_angles(model, q[rows])
        if spread is not None and q_std is not None:
            spread[rows] = _unscented_std(model, q[rows], q_std[rows])
    return ClinicalAngles(
        trajectory.t, list(ISB_ANGLES), np.degrees(angles),
        None if spread is None else np.degrees(spread), trajectory.source,
    )


def save_angles(path_or_file: PathOrFile, angles: ClinicalAngles) -> None:
    """Write ``t``, the angles and, for an estimate's, one ``<angle>_std`` each (CSV;
    Parquet for a ``.parquet`` path)."""
    header = ["t", *angles.names]
    blocks = [angles.angles]
    if angles.std is not None:
        header += [name + STD_SUFFIX for name in angles.names]
        blocks.append(angles.std)
    write_table(path_or_file, header, angles.t, *blocks)
