"""The ISB angles of the bodies (upper-body, full-body) and of arm5-left against segment frames
built here from landmarks of a forward kinematics of the model's TOML text (tests/oracle.py's
4x4 matrices) and decomposed by scipy; their meaning, their sides and the command."""

import math
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

import oracle
from helpers import unit, wrap_deg
from limbtrack import Estimate, load_model, save_estimate, save_truth, simulate
from limbtrack.body.spec import model_from_spec, model_spec
from limbtrack.evaluation.clinical import (
    ISB_ANGLES,
    clinical_angles,
    isb_angle_names,
    isb_angles,
    isb_chain,
)
from test_cli import run

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

UP = -oracle.GRAVITY / np.linalg.norm(oracle.GRAVITY)
FORWARD = np.array([0.0, 1.0, 0.0])
RIGHT = np.cross(FORWARD, UP)
#: Which way is lateral: ISB's frames are the right side's, a left segment's is mirrored.
SIDES = {"l": -1.0, "r": 1.0}


class Body:
    """A model's frames by forward kinematics of its TOML text alone, and its landmarks:
    joint centres (frame origins), joint axes (the z of the frame a joint turns in) and
    markers stuck on a segment where the neutral posture (q = 0) puts them."""

    def __init__(self, name):
        self.model = load_model(name)
        self.spec = tomllib.loads(self.model.to_toml())
        assert self.spec["base"]["axes"] == ["down", "forward", "right"]
        self.neutral = self.poses(np.zeros(self.model.n_joints))

    def poses(self, q):
        out, previous = {"base": np.eye(4)}, "base"
        for joint, angle in zip(self.spec["joint"], q, strict=True):
            out[joint["name"]] = (
                out[joint.get("parent", previous)]
                @ oracle.rot_z(angle + math.radians(joint.get("offset_deg", 0.0)))
                @ oracle.trans_z(joint.get("d", 0.0)) @ oracle.trans_x(joint.get("a", 0.0))
                @ oracle.rot_x(math.radians(joint.get("alpha_deg", 0.0)))
            )
            previous = joint["name"]
        return out

    def parent(self, joint):
        names = [j["name"] for j in self.spec["joint"]]
        k = names.index(joint)
        return self.spec["joint"][k].get("parent", names[k - 1] if k else "base")

    def axis(self, poses, joint):
        return poses[self.parent(joint)][:3, 2]

    def lateral(self, poses, side, vector):
        """``vector(poses)``, turned to point to the side's side at q = 0."""
        return np.sign(vector(self.neutral) @ (SIDES[side] * RIGHT)) * vector(poses)

    def marker(self, poses, frame, offset):
        """The point rigid with ``frame`` that sits ``offset`` (base axes) from its origin at
        q = 0."""
        local = self.neutral[frame][:3, :3].T @ offset
        return poses[frame][:3, :3] @ local + poses[frame][:3, 3]


def _frame(y, z, side):
    """ISB axes as columns: Y along ``y``, Z lateral (``z`` made square to Y), X forward;
    right-handed on the right, the mirror image on the left."""
    y = unit(y)
    z = unit(z - (z @ y) * y)
    return np.column_stack([SIDES[side] * np.cross(y, z), y, z])


def _centre(poses, frame):
    return poses[frame][:3, 3]


def _arm(body, p, side, thorax_below):
    """Thorax, humerus and forearm of one side: the thorax from the shoulder centres and a
    point below them on the trunk, the humerus from the shoulder and elbow centres and the
    elbow's axis, the forearm from the elbow and wrist centres and, laterally, the axis of a
    wrist's flexion or a marker at the wrist."""
    s = side
    shoulder, elbow, wrist = (_centre(p, f"{s}sh1"), _centre(p, f"{s}el"), _centre(p, f"{s}pro"))
    shoulders = _centre(p, "rsh1") - _centre(p, "lsh1")
    top = (_centre(p, "rsh1") + _centre(p, "lsh1")) / 2
    thorax = _frame(top - thorax_below, SIDES[s] * shoulders, s)
    humerus = _frame(shoulder - elbow, body.lateral(p, s, lambda f: body.axis(f, f"{s}el")), s)
    if f"{s}wr" in body.model.joint_names:
        # The wrist flexes about the line between the styloids, forward at q = 0 (palms
        # towards the thighs); square to it and to the forearm is lateral there.
        lateral = body.lateral(p, s, lambda f: np.cross(
            body.axis(f, f"{s}wr"), _centre(f, f"{s}el") - _centre(f, f"{s}pro")))
    else:
        lateral = body.marker(p, f"{s}pro", 0.03 * SIDES[s] * RIGHT) - wrist
    forearm = _frame(elbow - wrist, lateral, s)
    return thorax, humerus, forearm


def _leg(body, p, side, pelvis):
    """Femur, tibia and foot of one side: from the hip, knee and ankle centres, the knee's and
    the ankle's axes, and markers on the heel and the toes."""
    s = side
    hip, knee, ankle = _centre(p, f"{s}hip1"), _centre(p, f"{s}hip3"), _centre(p, f"{s}knee")
    femur = _frame(hip - knee, body.lateral(p, s, lambda f: body.axis(f, f"{s}knee")), s)
    tibia = _frame(knee - ankle, body.lateral(p, s, lambda f: body.axis(f, f"{s}ank1")), s)
    heel = body.marker(p, f"{s}ank2", -0.05 * UP)
    toe = body.marker(p, f"{s}ank2", -0.05 * UP + 0.15 * FORWARD)
    foot = _frame(ankle - heel, SIDES[s] * np.cross(toe - heel, ankle - heel), s)
    mirrored = pelvis.copy()
    mirrored[:, 2] *= SIDES[s]
    return mirrored, femur, tibia, foot


def _expected(name, body, q):
    """The angles by name, from scipy's decomposition of the landmark frames, and the ones
    that the joints hold at 0 (the elbow's carrying angle)."""
    p = body.poses(q)
    out, zero = {}, []
    if name == "full-body":
        hips = _centre(p, "rhip1") - _centre(p, "lhip1")
        # A marker between the posterior iliac spines: behind the hip centres' mid-point.
        back = body.marker(p, "p3", -0.1 * FORWARD)
        pelvis = _frame(np.cross(hips, _centre(p, "p3") - back), hips, "r")
        below = _centre(p, "p3")
        lab = np.column_stack([FORWARD, UP, RIGHT])
        thorax = _frame(_centre(p, "lb3") - below, _centre(p, "rsh1") - _centre(p, "lsh1"), "r")
        pairs = [("", "pelvis", lab, pelvis), ("", "trunk", pelvis, thorax)]
    else:
        # A marker on the trunk 0.3 m below the shoulders' mid-point.
        below = body.marker(p, "t3", -0.3 * UP)
        pairs = []
    for s in "lr":
        thorax, humerus, forearm = _arm(body, p, s, below)
        pairs += [(f"{s}_", "shoulder", thorax, humerus), (f"{s}_", "elbow", humerus, forearm)]
    if name == "full-body":
        for s in "lr":
            pelvis_s, femur, tibia, foot = _leg(body, p, s, pelvis)
            pairs += [(f"{s}_", "hip", pelvis_s, femur), (f"{s}_", "knee", femur, tibia),
                      (f"{s}_", "ankle", tibia, foot)]
    for prefix, kind, proximal, distal in pairs:
        rotation = Rotation.from_matrix(proximal.T @ distal)
        if kind == "shoulder":
            a, b, c = rotation.as_euler("YXY", degrees=True)
            # Ry(a) Rx(b) Ry(c) with b >= 0 is Ry(a - 180) Rx(-b) Ry(c + 180).
            values = {"plane_of_elevation": wrap_deg(a - 180), "elevation": b,
                      "axial_rotation": wrap_deg(c + 180)}
            out.update({f"{prefix}shoulder_{k}": v for k, v in values.items()})
            continue
        a, b, c = rotation.as_euler("ZXY", degrees=True)
        if kind == "elbow":
            out[f"{prefix}elbow_flexion"], out[f"{prefix}forearm_pronation"] = a, c
            zero.append(b)
            continue
        names = {
            "pelvis": ("tilt", "obliquity", "rotation"),
            "trunk": ("extension", "lateral_bending", "axial_rotation"),
            "hip": ("flexion", "adduction", "internal_rotation"),
            "knee": ("flexion", "adduction", "internal_rotation"),
            "ankle": ("dorsiflexion", "inversion", "internal_rotation"),
        }[kind]
        # The knee's flexion turns the tibia backwards: negative about the femur's Z.
        values = (-a if kind == "knee" else a, b, c)
        out.update({f"{prefix}{kind}_{k}": v for k, v in zip(names, values, strict=True)})
    return out, zero


def _postures(model, count, seed):
    """Random postures within the joints' ranges (the root's Euler joints within 60 deg),
    away from the shoulders' elevations of 0 and 180 deg, where the plane and the axial
    rotation are not separable, and from Z-X-Y's gimbal lock."""
    rng = np.random.default_rng(seed)
    spec = model_spec(model)
    ranges = np.radians([j.get("range_deg", [-60.0, 60.0]) for j in spec["joint"]])
    out = []
    while len(out) < count:
        q = rng.uniform(ranges[:, 0], ranges[:, 1])
        angles = dict(zip(isb_angle_names(model), np.degrees(isb_angles(model, q[None])[0]),
                          strict=True))
        elevations = [v for k, v in angles.items() if k.endswith("shoulder_elevation")]
        middles = [v for k, v in angles.items()
                   if k.endswith(("obliquity", "lateral_bending", "adduction", "inversion"))]
        if all(6 < e < 174 for e in elevations) and all(abs(m) < 80 for m in middles):
            out.append(q)
    return np.array(out)


@pytest.mark.parametrize("name", ["upper-body", "full-body"])
def test_isb_angles_match_scipy_on_landmark_frames(name):
    body = Body(name)
    postures = _postures(body.model, 100, seed=11)
    ours = np.degrees(isb_angles(body.model, postures))
    names = isb_angle_names(body.model)
    # full-body's knees are hinges, and its ankles turn about two axes only.
    held = [k for k, n in enumerate(names)
            if n.endswith(("knee_adduction", "knee_internal_rotation", "ankle_internal_rotation"))]
    assert len(held) == (0 if name == "upper-body" else 6)
    for q, row in zip(postures, ours, strict=True):
        expected, zero = _expected(name, body, q)
        assert sorted(expected) == sorted(names)
        np.testing.assert_allclose(
            wrap_deg(row - np.array([expected[n] for n in names])), 0.0, atol=1e-6)
        np.testing.assert_allclose(zero, 0.0, atol=1e-6)
        np.testing.assert_allclose(row[held], 0.0, atol=1e-9)


def test_the_angles_of_each_body_in_their_order():
    arm = list(ISB_ANGLES)
    assert isb_angle_names(load_model("arm5-left")) == arm
    assert isb_angle_names(load_model("upper-body")) == [f"{s}_{a}" for s in "lr" for a in arm]
    leg = ["hip_flexion", "hip_adduction", "hip_internal_rotation", "knee_flexion",
           "knee_adduction", "knee_internal_rotation", "ankle_dorsiflexion", "ankle_inversion",
           "ankle_internal_rotation"]
    assert isb_angle_names(load_model("full-body")) == [
        "pelvis_tilt", "pelvis_obliquity", "pelvis_rotation",
        "trunk_extension", "trunk_lateral_bending", "trunk_axial_rotation",
        *(f"{s}_{a}" for s in "lr" for a in arm), *(f"{s}_{a}" for s in "lr" for a in leg)]


def _angles_at(model, **degrees):
    q = np.zeros((1, model.n_joints))
    for joint, angle in degrees.items():
        q[0, model.joint_names.index(joint)] = math.radians(angle)
    return dict(zip(isb_angle_names(model), np.degrees(isb_angles(model, q)[0]), strict=True))


@pytest.mark.parametrize("name", ["arm5", "arm5-left", "upper-body", "full-body"])
def test_every_angle_is_0_at_the_neutral_posture(name):
    model = load_model(name)
    truth = Estimate(np.zeros(1), np.zeros((1, 3 * model.n_joints)), None, model.state_columns())
    angles = clinical_angles(model, truth).angles
    np.testing.assert_allclose(angles, 0.0, atol=1e-12)
    # Written as 0, not -0.
    assert not np.any(np.signbit(angles[angles == 0.0]))


@pytest.mark.parametrize(
    ("joints", "expected"),
    [
        # ISB's signs: flexion, adduction and internal rotation positive; the labels' abduction
        # and external rotation are negative.
        (dict(hip1=30), dict(hip_flexion=30)),
        (dict(hip2=20), dict(hip_adduction=-20)),
        (dict(hip3=20), dict(hip_internal_rotation=-20)),
        (dict(knee=40), dict(knee_flexion=40)),
        (dict(ank1=20), dict(ankle_dorsiflexion=-20)),
        (dict(ank2=15), dict(ankle_inversion=15)),
        # The forearm's 0 is the model's, palms towards the thighs: a supination of 90 deg
        # turns them forward, to ISB's anatomical position.
        (dict(el=40, pro=90), dict(elbow_flexion=40, forearm_pronation=-90)),
        (dict(sh2=40), dict(shoulder_elevation=40)),
        (dict(sh1=40), dict(shoulder_plane_of_elevation=90, shoulder_elevation=40,
                            shoulder_axial_rotation=-90)),
        (dict(sh3=40), dict(shoulder_axial_rotation=-40)),
    ],
)
def test_a_joint_means_the_same_on_both_sides(joints, expected):
    """A joint of one side moves its angles as on the other, and nothing else."""
    model = load_model("full-body")
    for side in "lr":
        angles = _angles_at(model, **{side + joint: v for joint, v in joints.items()})
        wanted = {f"{side}_{k}": v for k, v in expected.items()}
        for angle, value in angles.items():
            assert value == pytest.approx(wanted.get(angle, 0.0), abs=1e-9), angle


@pytest.mark.parametrize(
    ("joint", "angle", "landmark", "towards"),
    [
        # The trunk and the pelvis have no side: the right-hand rule about ISB's axes. The
        # joint's sign makes the angle positive (lb2's label bends left, lb3's turns right).
        (dict(lb1=20), "trunk_extension", "lb3", -FORWARD),
        (dict(lb2=-20), "trunk_lateral_bending", "lb3", RIGHT),
        (dict(lb3=-20), "trunk_axial_rotation", "rsh1", FORWARD),
        (dict(p1=20), "pelvis_tilt", "lb3", -FORWARD),
        (dict(p2=-20), "pelvis_obliquity", "rhip1", -UP),
        (dict(p3=-20), "pelvis_rotation", "rhip1", FORWARD),
    ],
)
def test_a_positive_trunk_or_pelvis_angle_moves_the_body_as_its_name_says(
        joint, angle, landmark, towards):
    """Extension and a posterior tilt take the cervicale back, bending to the right takes it
    right, a turn to the left takes the right shoulder forward, an obliquity drops the right
    hip, a rotation takes it forward."""
    body = Body("full-body")
    angles = _angles_at(body.model, **joint)
    for name, value in angles.items():
        assert value == pytest.approx(20.0 if name == angle else 0.0, abs=1e-9), name
    q = np.zeros(body.model.n_joints)
    for name, value in joint.items():
        q[body.model.joint_names.index(name)] = math.radians(value)
    moved = _centre(body.poses(q), landmark) - _centre(body.neutral, landmark)
    assert moved @ towards > 0.5 * np.linalg.norm(moved)


@pytest.mark.parametrize("name", ["upper-body", "full-body"])
def test_mirrored_postures_give_equal_angles(name):
    """Each left joint at its right twin's angle, the trunk and the root anywhere: each l_
    angle equals its r_ twin."""
    model = load_model(name)
    q = _postures(model, 50, seed=12)
    for k, joint in enumerate(model.joint_names):
        if joint.startswith("r"):
            q[:, k] = q[:, model.joint_names.index("l" + joint[1:])]
    angles = np.degrees(isb_angles(model, q))
    names = isb_angle_names(model)
    left = [n for n in names if n.startswith("l_")]
    assert len(left) == (5 if name == "upper-body" else 14)
    for n in left:
        np.testing.assert_allclose(angles[:, names.index(n)],
                                   angles[:, names.index("r" + n[1:])], atol=1e-9)


def test_arm5_left_gives_arm5s_angles_at_equal_joint_angles():
    right, left = load_model("arm5"), load_model("arm5-left")
    q = _postures(right, 50, seed=13)
    np.testing.assert_allclose(isb_angles(left, q), isb_angles(right, q), atol=1e-12)


def _estimate(model, q, q_std):
    mean = np.hstack([q, np.zeros_like(q), np.zeros_like(q)])
    std = np.hstack([q_std, np.ones_like(q), np.ones_like(q)])
    return Estimate(np.arange(len(q)) * 0.01, mean, std, model.state_columns())


def test_standard_deviations_are_exact_for_angles_linear_in_a_joint():
    """Each hinge's angle is its joint's (or minus it), at any posture: the elbow's flexion,
    the forearm's pronation, the knee's flexion, the ankle's dorsiflexion and inversion get
    their joints' standard deviations exactly, every other angle none."""
    model = load_model("full-body")
    q = _postures(model, 5, seed=14)
    linear = {"el": "elbow_flexion", "pro": "forearm_pronation", "knee": "knee_flexion",
              "ank1": "ankle_dorsiflexion", "ank2": "ankle_inversion"}
    q_std = np.zeros_like(q)
    for k, joint in enumerate(linear):
        for s in "lr":
            q_std[:, model.joint_names.index(s + joint)] = 0.01 * (k + 1)
    angles = clinical_angles(model, _estimate(model, q, q_std))
    for j, name in enumerate(angles.names):
        joint = next((f"{name[0]}{k}" for k, v in linear.items() if name[2:] == v), None)
        wanted = 0.0 if joint is None else np.degrees(q_std[:, model.joint_names.index(joint)])
        np.testing.assert_allclose(angles.std[:, j], wanted, rtol=1e-9, atol=1e-9)


def test_standard_deviations_agree_with_sampling():
    rng = np.random.default_rng(15)
    model = load_model("full-body")
    q = _postures(model, 1, seed=16)
    q_std = np.radians(rng.uniform(1.0, 3.0, q.shape))
    angles = clinical_angles(model, _estimate(model, q, q_std))
    samples = q + q_std * rng.standard_normal((20000, model.n_joints))
    sampled = np.degrees(isb_angles(model, samples))
    spread = np.std(wrap_deg(sampled - angles.angles[0]), axis=0)
    # The hinges' held angles spread by rounding alone.
    np.testing.assert_allclose(angles.std[0], spread, rtol=0.05, atol=1e-9)


def test_a_body_the_conversion_does_not_know_is_refused():
    spec = model_spec(load_model("full-body"))
    spec["joint"][24]["alpha_deg"] = 90.0
    spec["name"] = "bent"
    with pytest.raises(ValueError, match=r"model 'bent': no ISB conversion .*full-body"):
        isb_chain(model_from_spec(spec))
    spec = model_spec(load_model("upper-body"))
    del spec["base"]["axes"]
    spec["name"] = "unsaid"
    with pytest.raises(ValueError, match=r"model 'unsaid' has the joints of upper-body.*not "
                       r"declared.*\[base\] axes = \['down', 'forward', 'right'\]"):
        isb_chain(model_from_spec(spec))


def test_a_body_with_other_names_and_lengths_converts_alike():
    model = load_model("upper-body")
    spec = model_spec(model)
    renamed = {j["name"]: f"j{k}" for k, j in enumerate(spec["joint"])}
    for joint in spec["joint"]:
        joint["name"] = renamed[joint["name"]]
        if "parent" in joint:
            joint["parent"] = renamed.get(joint["parent"], joint["parent"])
        joint["d"] = 1.3 * joint.get("d", 0.0)
    for sensor in spec["sensor"]:
        sensor["frame"] = renamed[sensor["frame"]]
    spec["name"] = "my body"
    other = model_from_spec(spec)
    assert isb_chain(other).name == "upper-body"
    q = _postures(model, 20, seed=17)
    np.testing.assert_array_equal(isb_angles(other, q), isb_angles(model, q))


@pytest.mark.parametrize("name", ["upper-body", "full-body"])
def test_the_command_converts_a_bodys_truth_and_estimate(tmp_path, name):
    model = load_model(name)
    _, truth = simulate(model, "random", duration=0.5, seed=3)
    save_truth(str(tmp_path / "truth.csv"), truth)
    names = isb_angle_names(model)
    converted = run("angles", tmp_path / "truth.csv", "--model", name,
                    "-o", tmp_path / "truth.isb.csv")
    assert converted.returncode == 0, converted.stderr
    lines = (tmp_path / "truth.isb.csv").read_text().splitlines()
    assert lines[0] == ",".join(["t", *names])
    table = np.loadtxt(lines[1:], delimiter=",")
    np.testing.assert_allclose(table[:, 1:], np.degrees(isb_angles(model, truth.q)), atol=1e-9)
    q_std = np.full_like(truth.q, 0.01)
    save_estimate(str(tmp_path / "est.csv"), _estimate(model, truth.q, q_std))
    converted = run("angles", tmp_path / "est.csv", "--model", name,
                    "-o", tmp_path / "est.isb.parquet")
    assert converted.returncode == 0, converted.stderr
    table = pq.read_table(str(tmp_path / "est.isb.parquet"))
    assert table.column_names == ["t", *names, *(f"{n}_std" for n in names)]
    for s in "lr":
        np.testing.assert_allclose(table.column(f"{s}_elbow_flexion_std").to_numpy(),
                                   np.degrees(0.01), rtol=1e-9)
