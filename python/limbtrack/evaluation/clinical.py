"""Clinical joint angles: the ISB recommendations for the hip, ankle and spine (Wu et al.
2002, J Biomech 35:543-548) and for the shoulder, elbow and forearm (Wu et al. 2005, J Biomech
38:981-992), from a body's joint angles by forward kinematics.

ISB defines segment frames (X forward, Y up along the segment, Z to the right) and the
rotation sequences between them. A body's joint angles are converted through the frames of
its joints that the segments are rigid with, so the conversion is defined per body:
:data:`CHAINS` names, for each built-in body, the joint frame of every segment, and a model
whose joints are not one of theirs is refused (docs/opensim.md, "Clinical angles"). How
ISB's axes lie in those frames comes from the neutral posture q = 0, where every built-in
body stands upright, arms hanging with the palms towards the thighs, and each segment's
frame is the lab's: X forward, Y up and Z right as the model's ``[base] axes`` name them.

ISB's frames are the right side's. A left joint's rotation is mirrored through the sagittal
plane (Z to -Z) before it is decomposed, as if the left limb's frames had their Z pointing
laterally, so that each angle has the same clinical meaning and sign on both sides.

- Humerothoracic, Y-X-Y: ``thorax_from_humerus = Ry(plane) Rx(-elevation) Ry(axial)``: the
  ISB sequence with its second angle taken in [-180, 0] deg and its size reported as the
  elevation, so that the elevation is the angle between the humerus and the thorax's
  downward -Y, 0 hanging and 180 overhead; plane of elevation 0 is abduction (the humerus
  moving laterally), 90 forward flexion; axial rotation positive inward. At an elevation of
  0 or 180 deg the plane and the axial rotation turn about one axis; the plane is then 0.
- Elbow, Z-X-Y: ``humerus_from_forearm = Rz(flexion) Rx(carrying) Ry(pronation)``.
- Hip, Z-X-Y: ``pelvis_from_femur = Rz(flexion) Rx(adduction) Ry(internal rotation)``.
- Knee, Z-X-Y: ``femur_from_tibia = Rz(-flexion) Rx(adduction) Ry(internal rotation)``:
  flexion is positive (Grood and Suntay), a turn of the tibia backwards about the femur's Z.
- Ankle, Z-X-Y: ``tibia_from_foot = Rz(dorsiflexion) Rx(inversion) Ry(internal rotation)``.
- Trunk, Z-X-Y: ``pelvis_from_thorax = Rz(extension) Rx(lateral bending) Ry(axial rotation)``.
- Pelvis, Z-X-Y: ``lab_from_pelvis = Rz(tilt) Rx(obliquity) Ry(rotation)``.

The trunk and the pelvis have no side: their signs are the right-hand rule's about ISB's axes
(extension, bending to the right, turning to the left; posterior tilt, the right side
dropping, turning to the left).

Angles are in degrees. Standard deviations are propagated from the joint angles' by the
unscented transform.
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.body.lab import lab_axes
from limbtrack.body.orientation import frame_rotations
from limbtrack.io.formats import write_table
from limbtrack.io.formats.table import BLOCK_ROWS
from limbtrack.io.recording import STD_SUFFIX, Estimate, angles_of
from limbtrack.io.streams import PathOrFile

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["ARM5", "ARM5_LEFT", "CHAINS", "CONVENTIONS", "FULL_BODY", "ISB_ANGLES", "SEQUENCES",
           "UPPER_BODY", "ClinicalAngles", "IsbChain", "IsbJoint", "clinical_angles",
           "isb_angle_names", "isb_angles", "isb_chain", "save_angles"]

#: Conventions :func:`clinical_angles` knows.
CONVENTIONS = ("isb",)


def _zxy(r: np.ndarray) -> np.ndarray:
    """(a, b, c) of rotations ``r`` (..., 3, 3) = Rz(a) Rx(b) Ry(c), b in [-pi/2, pi/2]."""
    a = np.arctan2(-r[..., 0, 1], r[..., 1, 1])
    b = np.arctan2(r[..., 2, 1], np.hypot(r[..., 2, 0], r[..., 2, 2]))
    c = np.arctan2(-r[..., 2, 0], r[..., 2, 2])
    return np.stack([a, b, c], axis=-1)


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


#: Each ISB joint's angles, in their order, and how they come from the rotation of its distal
#: segment's frame in its proximal segment's, ``proximal_from_distal``. The elbow's carrying
#: angle is left out: every built-in elbow is a hinge square to the forearm, so it is 0.
SEQUENCES = {
    "shoulder": (("shoulder_plane_of_elevation", "shoulder_elevation",
                  "shoulder_axial_rotation"), _humerothoracic),
    "elbow": (("elbow_flexion", "forearm_pronation"), lambda r: _zxy(r)[..., [0, 2]]),
    "hip": (("hip_flexion", "hip_adduction", "hip_internal_rotation"), _zxy),
    "knee": (("knee_flexion", "knee_adduction", "knee_internal_rotation"),
             lambda r: _zxy(r) * np.array([-1.0, 1.0, 1.0])),
    "ankle": (("ankle_dorsiflexion", "ankle_inversion", "ankle_internal_rotation"), _zxy),
    "trunk": (("trunk_extension", "trunk_lateral_bending", "trunk_axial_rotation"), _zxy),
    "pelvis": (("pelvis_tilt", "pelvis_obliquity", "pelvis_rotation"), _zxy),
}

#: ``M r M`` for M = diag(1, 1, -1): a rotation seen in the mirror image through the sagittal
#: plane, elementwise.
_MIRROR = np.array([[1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])


@dataclass(frozen=True)
class IsbJoint:
    """One ISB joint of a body.

    Attributes:
        kind: its rotation sequence and angles, a key of :data:`SEQUENCES`.
        proximal, distal: the frames its two segments are rigid with: ``"base"`` (the lab
            for the pelvis, the thorax of a fixed arm) or a joint's name, the joint's frame
            after its rotation.
        prefix: put before its angles' names (``"l_"``, ``"r_"``, or ``""``).
        left: a left joint, whose rotation is mirrored.
    """

    kind: str
    proximal: str
    distal: str
    prefix: str = ""
    left: bool = False

    @property
    def names(self) -> list[str]:
        return [self.prefix + name for name in SEQUENCES[self.kind][0]]


def _arm(prefix: str, left: bool, thorax: str, humerus: str, forearm: str) -> tuple[IsbJoint, ...]:
    return (IsbJoint("shoulder", thorax, humerus, prefix, left),
            IsbJoint("elbow", humerus, forearm, prefix, left))


def _leg(prefix: str, left: bool, pelvis: str, femur: str, tibia: str,
         foot: str) -> tuple[IsbJoint, ...]:
    return (IsbJoint("hip", pelvis, femur, prefix, left),
            IsbJoint("knee", femur, tibia, prefix, left),
            IsbJoint("ankle", tibia, foot, prefix, left))


@dataclass(frozen=True)
class IsbChain:
    """Where the ISB segments are in a built-in body.

    Attributes:
        name: the built-in model (crates/limbtrack-core/models/) whose joints' frames
            ``joints`` names. A model matches when each of its joints has the same parent,
            ``alpha_deg`` and ``offset_deg`` as the built-in's, joint by joint, and its
            ``[base] axes`` are the built-in's: what sets the orientation of its frames at
            every posture and the subject's directions at q = 0 (lengths, sensors and names
            do not).
        joints: the ISB joints, in the order of their angles.
    """

    name: str
    joints: tuple[IsbJoint, ...]

    @property
    def names(self) -> list[str]:
        """The angles, in their order."""
        return [name for joint in self.joints for name in joint.names]

    def matches(self, model: Model) -> bool:
        ours, theirs = _joints(model.to_toml()).rotations, _builtin(self.name).rotations
        return len(ours) == len(theirs) and all(
            p == q and math.isclose(a, b, abs_tol=1e-9) and math.isclose(o, f, abs_tol=1e-9)
            for (p, a, o), (q, b, f) in zip(ours, theirs, strict=True)
        )


@dataclass(frozen=True)
class _Joints:
    """What the conversion reads of a model: its joints' names; each joint's parent's index
    (-1 for the base), ``alpha_deg`` and ``offset_deg``; its ``[base] axes`` (none if not
    declared)."""

    names: tuple[str, ...]
    rotations: tuple[tuple[int, float, float], ...]
    axes: tuple[str, ...]


@functools.lru_cache(maxsize=16)
def _joints(toml: str) -> _Joints:
    # Parsed once per model text: the conversion runs per block of a file, and parsing a
    # body's TOML would cost more than its kinematics.
    spec = tomllib.loads(toml)
    names = tuple(joint["name"] for joint in spec["joint"])
    rotations = []
    for k, joint in enumerate(spec["joint"]):
        parent = joint.get("parent", names[k - 1] if k else "base")
        rotations.append((names.index(parent) if parent in names else -1,
                          joint.get("alpha_deg", 0.0), joint.get("offset_deg", 0.0)))
    return _Joints(names, tuple(rotations), tuple(spec.get("base", {}).get("axes", ())))


@functools.cache
def _builtin(name: str) -> _Joints:
    return _joints(Model.builtin(name).to_toml())


#: arm5 (crates/limbtrack-core/models/arm5.toml): the base stands in for the thorax; the
#: humerus is rigid with frame q3, at the elbow, the forearm with frame q5, at the wrist.
ARM5 = IsbChain("arm5", _arm("", False, "base", "q3", "q5"))

#: arm5-left, arm5's mirror image: a left arm, its angles named as arm5's.
ARM5_LEFT = IsbChain("arm5-left", _arm("", True, "base", "q3", "q5"))

#: upper-body: the torso after its orientation joints is the thorax.
UPPER_BODY = IsbChain(
    "upper-body",
    _arm("l_", True, "t3", "lsh3", "lpro") + _arm("r_", False, "t3", "rsh3", "rpro"),
)

#: full-body: the pelvis is the frame after its orientation joints, the thorax the trunk's top
#: after the lumbar joints; the femur is rigid with the frame the knee turns in, the tibia
#: with the one the ankle turns in, the foot with the last.
FULL_BODY = IsbChain(
    "full-body",
    (IsbJoint("pelvis", "base", "p3"), IsbJoint("trunk", "p3", "lb3"))
    + _arm("l_", True, "lb3", "lsh3", "lpro") + _arm("r_", False, "lb3", "rsh3", "rpro")
    + _leg("l_", True, "p3", "lhip3", "lknee", "lank2")
    + _leg("r_", False, "p3", "rhip3", "rknee", "rank2"),
)

#: The bodies the ISB conversion knows.
CHAINS = (ARM5, ARM5_LEFT, UPPER_BODY, FULL_BODY)

#: arm5's angles (and arm5-left's), in their order; :func:`isb_angle_names` gives any body's.
ISB_ANGLES = tuple(ARM5.names)


def isb_chain(model: Model) -> IsbChain:
    """The entry of :data:`CHAINS` that ``model``'s joints are, or a ``ValueError`` saying
    what the conversion needs."""
    for chain in CHAINS:
        if chain.matches(model):
            axes, wanted = _joints(model.to_toml()).axes, _builtin(chain.name).axes
            if axes != wanted:
                said = list(axes) if axes else "not declared"
                raise ValueError(
                    f"model {model.name!r} has the joints of {chain.name}, whose ISB segments "
                    f"the conversion knows, but its [base] axes are {said}: the conversion "
                    f"takes the subject's directions from them; declare [base] axes = "
                    f"{list(wanted)} as {chain.name} does"
                )
            return chain
    known = ", ".join(c.name for c in CHAINS)
    raise ValueError(
        f"model {model.name!r}: no ISB conversion for its joints: the conversion is defined by "
        "which joint frames are the thorax, the humerus and the forearm (and the pelvis, "
        f"femur, tibia and foot), known for the joints of the built-in {known} (each joint's "
        "parent, alpha_deg and offset_deg; lengths, sensors and names may differ); give "
        "such a model (--model), or add the body's segments to limbtrack.evaluation.clinical.CHAINS"
    )


def isb_angle_names(model: Model) -> list[str]:
    """The names of ``model``'s ISB angles, in the order :func:`isb_angles` gives them."""
    return isb_chain(model).names


def _segment_axes(model: Model, frames: set[str]) -> dict[str, np.ndarray]:
    """ISB's axes as columns in the coordinates of each of ``frames``: the lab's at q = 0."""
    lab = lab_axes(_joints(model.to_toml()).axes)
    neutral = frame_rotations(model, np.zeros((1, model.n_joints)))
    # The built-in bodies' frames at q = 0 are the base's axes permuted and signed (their
    # alpha_deg and offset_deg are multiples of 90); rounding drops cos(pi / 2)'s 6e-17,
    # which would otherwise reach every angle (+ 0.0 turns -0.0 into 0.0).
    return {f: np.round(neutral[f][0].T @ lab, 12) + 0.0 for f in frames}


def isb_angles(model: Model, q: np.ndarray) -> np.ndarray:
    """The angles of :func:`isb_angle_names` [rad], (N, k), at joint angles ``q`` [rad],
    (N, n) in the model's joint order."""
    chain = isb_chain(model)
    # The chain names the built-in's frames; a matching model's are its joints in that order.
    own = dict(zip(_builtin(chain.name).names, model.joint_names, strict=True))
    own["base"] = "base"
    segments = {f for joint in chain.joints for f in (joint.proximal, joint.distal)}
    axes = _segment_axes(model, {own[f] for f in segments})
    frames = frame_rotations(model, q)
    out = []
    for joint in chain.joints:
        proximal = frames[own[joint.proximal]] @ axes[own[joint.proximal]]
        distal = frames[own[joint.distal]] @ axes[own[joint.distal]]
        rotation = np.swapaxes(proximal, -1, -2) @ distal
        out.append(SEQUENCES[joint.kind][1](rotation * _MIRROR if joint.left else rotation))
    return np.concatenate(out, axis=-1)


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
        names: the angles' names, :func:`isb_angle_names`.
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
    names = isb_angle_names(model)
    whose = f"model {model.name!r}"
    q = angles_of(trajectory, model.joint_names, "trajectory", whose)
    q_std = None
    if trajectory.std is not None:
        # The std columns are laid out as the state's, the joint angles' first.
        q_std = trajectory.std[:, [trajectory.joint_names.index(j) for j in model.joint_names]]
    angles = np.empty((len(q), len(names)))
    spread = None if q_std is None else np.empty_like(angles)
    # A block's forward kinematics holds every frame of every point at once: with the sigma
    # points (2n + 1 per row), as many points as a block of angles has rows.
    block = BLOCK_ROWS if q_std is None else max(1, BLOCK_ROWS // (2 * q.shape[1] + 1))
    for start in range(0, len(q), block):
        rows = slice(start, start + block)
        angles[rows] = isb_angles(model, q[rows])
        if spread is not None and q_std is not None:
            spread[rows] = _unscented_std(model, q[rows], q_std[rows])
    # + 0.0: a zero negated (a knee's flexion at q = 0) would be written as -0.
    return ClinicalAngles(
        trajectory.t, names, np.degrees(angles) + 0.0,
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
