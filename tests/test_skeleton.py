"""Skeleton adapters (axis conventions, left/right, errors), hand selection and the UTKinect reader."""

from __future__ import annotations

import numpy as np
import pytest

from ocular_skill.evaluation.datasets.utkinect import frame_index, read_action_labels, read_utkinect, sequence_name
from ocular_skill.perception.skeleton import (
    from_k4abt,
    from_kinect_v1,
    from_nite,
    from_tf_frames,
    hand_for_side,
    select_hand,
)
from ocular_skill.perception.skeleton_formats import (
    K4ABT_JOINTS,
    KINECT_V1_JOINTS,
    k4abt_confidence,
    parse_tf_joint_frame,
    tf_user_id,
)
from ocular_skill.types import Skeleton

# A person facing the camera 2 m away, described once in the OPTICAL frame (x right, y down, z forward): their
# own left side is on the camera's right (+x), the head is up (-y), the right hand is raised towards the camera.
PERSON = {
    "head": (0.0, -0.60, 2.0),
    "neck": (0.0, -0.40, 2.0),
    "torso": (0.0, -0.10, 2.0),
    "left_shoulder": (0.20, -0.40, 2.0),
    "left_elbow": (0.25, -0.15, 2.0),
    "left_wrist": (0.27, 0.05, 2.0),
    "left_hand": (0.28, 0.12, 2.0),
    "right_shoulder": (-0.20, -0.40, 2.0),
    "right_elbow": (-0.22, -0.40, 1.72),
    "right_wrist": (-0.22, -0.40, 1.48),
    "right_hand": (-0.22, -0.40, 1.40),
    "left_hip": (0.12, 0.10, 2.0),
    "left_knee": (0.13, 0.50, 2.0),
    "left_foot": (0.13, 0.90, 2.0),
    "right_hip": (-0.12, 0.10, 2.0),
    "right_knee": (-0.13, 0.50, 2.0),
    "right_foot": (-0.13, 0.90, 2.0),
}


def assert_person(sk: Skeleton, names=None, atol=1e-9) -> None:
    for name in names or PERSON:
        np.testing.assert_allclose(sk.joints[name], PERSON[name], atol=atol, err_msg=name)


# -- Kinect SDK v1 ---------------------------------------------------------------------------------------------

KINECT_FOR = {  # Kinect v1 joint -> canonical joint of PERSON it stands for
    "Spine": "torso",
    "ShoulderCenter": "neck",
    "Head": "head",
    "ShoulderLeft": "left_shoulder",
    "ElbowLeft": "left_elbow",
    "WristLeft": "left_wrist",
    "HandLeft": "left_hand",
    "ShoulderRight": "right_shoulder",
    "ElbowRight": "right_elbow",
    "WristRight": "right_wrist",
    "HandRight": "right_hand",
    "HipLeft": "left_hip",
    "KneeLeft": "left_knee",
    "FootLeft": "left_foot",
    "HipRight": "right_hip",
    "KneeRight": "right_knee",
    "FootRight": "right_foot",
}


def kinect_positions() -> np.ndarray:
    """PERSON in Kinect SDK skeleton space: x to the sensor's LEFT, y up, z forward; extra joints filled in."""
    p = np.zeros((20, 3))
    for i, name in enumerate(KINECT_V1_JOINTS):
        if name in KINECT_FOR:
            x, y, z = PERSON[KINECT_FOR[name]]
            p[i] = (-x, -y, z)
    p[KINECT_V1_JOINTS.index("HipCenter")] = (0.0, -0.08, 2.0)
    p[KINECT_V1_JOINTS.index("AnkleLeft")] = (-0.13, -0.85, 2.0)
    p[KINECT_V1_JOINTS.index("AnkleRight")] = (0.13, -0.85, 2.0)
    return p


def test_kinect_v1_axes_and_names():
    sk = from_kinect_v1(kinect_positions(), stamp=1.5, user_id=3)
    assert set(sk.joints) == set(PERSON)  # HipCenter and the ankles have no canonical joint
    assert_person(sk)
    assert sk.stamp == 1.5 and sk.user_id == 3
    assert sk.joints["left_shoulder"][0] > sk.joints["right_shoulder"][0]  # own left on the camera's right
    assert sk.joints["head"][1] < sk.joints["torso"][1]  # head up = smaller optical y


def test_kinect_v1_is_a_rotation():
    p = kinect_positions()
    sk = from_kinect_v1(p, 0.0)
    a, b = p[KINECT_V1_JOINTS.index("ShoulderLeft")], p[KINECT_V1_JOINTS.index("HandRight")]
    d = np.linalg.norm(sk.joints["left_shoulder"] - sk.joints["right_hand"])
    np.testing.assert_allclose(d, np.linalg.norm(a - b))


def test_kinect_v1_confidence_and_untracked_joints():
    p = kinect_positions()
    p[KINECT_V1_JOINTS.index("HandLeft")] = 0.0  # the SDK's "not tracked" position
    conf = np.ones(20)
    conf[KINECT_V1_JOINTS.index("ElbowRight")] = 0.5
    sk = from_kinect_v1(p, 0.0, confidence=conf)
    assert "left_hand" not in sk.joints
    assert sk.confidence["right_elbow"] == 0.5
    assert sk.get("right_elbow", 0.6) is None


@pytest.mark.parametrize(
    ("positions", "message"),
    [
        (np.zeros((15, 3)), "Kinect v1 skeleton needs 20 joints as a (20, 3) array, got 15"),
        (np.zeros((20, 2)), "Kinect v1 skeleton joints need 3 coordinates"),
        (np.zeros(60), "Kinect v1 skeleton needs 20 joints"),
        ([["a", "b", "c"]] * 20, "numeric"),
    ],
)
def test_kinect_v1_bad_shapes(positions, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        from_kinect_v1(positions, 0.0)


def test_kinect_v1_bad_confidence_and_stamp():
    with pytest.raises(ValueError, match="confidence needs 20 values"):
        from_kinect_v1(kinect_positions(), 0.0, confidence=np.ones(19))
    with pytest.raises(ValueError, match=r"joint 3 has 2\.0"):
        from_kinect_v1(kinect_positions(), 0.0, confidence=[1, 1, 1, 2.0] + [1] * 16)
    with pytest.raises(ValueError, match="stamp must be finite"):
        from_kinect_v1(kinect_positions(), float("nan"))


# -- NITE ------------------------------------------------------------------------------------------------------

NITE_NAMES = [n for n in PERSON if not n.endswith("_wrist")]


def nite_joints(mirrored: bool, mm: bool) -> dict[str, tuple[float, float, float]]:
    """PERSON as NITE reports it: y up; mirrored x to the sensor's left and true names, else x right and swapped."""
    out = {}
    for name in NITE_NAMES:
        x, y, z = PERSON[name]
        if mirrored:
            label, xyz = name, (-x, -y, z)
        else:
            label = name.replace("left_", "RIGHT_").replace("right_", "left_").replace("RIGHT_", "right_")
            xyz = (x, -y, z)
        out[label] = tuple(v * (1000.0 if mm else 1.0) for v in xyz)
    return out


@pytest.mark.parametrize("mirrored", [True, False])
@pytest.mark.parametrize("mm", [True, False])
def test_nite_mirror_modes_describe_the_same_person(mirrored, mm):
    sk = from_nite(nite_joints(mirrored, mm), None, stamp=2.0, user_id=1, mirrored=mirrored)
    assert set(sk.joints) == set(NITE_NAMES)
    assert_person(sk, NITE_NAMES)


def test_nite_single_joint_conventions():
    # pi_tracker style: metres, Mirror on: NITE's left_hand with X = +0.3 is 0.3 m to the sensor's LEFT.
    m = from_nite({"left_hand": (0.3, 0.2, 2.0)}, {"left_hand": 0.5}, 0.0, mirrored=True)
    np.testing.assert_allclose(m.joints["left_hand"], (-0.3, -0.2, 2.0))
    assert m.confidence["left_hand"] == 0.5
    # Mirror off: X = +0.3 is to the sensor's right, and NITE's LEFT_HAND is the person's right hand.
    u = from_nite({"left_hand": (300.0, 200.0, 2000.0)}, {"left_hand": 1.0}, 0.0, mirrored=False, units="mm")
    assert set(u.joints) == {"right_hand"}
    np.testing.assert_allclose(u.joints["right_hand"], (0.3, -0.2, 2.0))
    assert u.confidence["right_hand"] == 1.0


def test_nite_errors():
    with pytest.raises(ValueError, match="unknown joint 'left_hnd' \\(did you mean 'left_hand'\\?\\)"):
        from_nite({"left_hnd": (0, 0, 2)}, None, 0.0)
    with pytest.raises(ValueError, match="confidence given for joint 'head' that has no position"):
        from_nite({"torso": (0, 0, 2)}, {"head": 1.0}, 0.0)
    with pytest.raises(ValueError, match="confidence of 'torso' must be in \\[0, 1\\]"):
        from_nite({"torso": (0, 0, 2)}, {"torso": 1.5}, 0.0)
    with pytest.raises(ValueError, match="joint 'torso' must be 3 numbers"):
        from_nite({"torso": (0, 2)}, None, 0.0)
    with pytest.raises(ValueError, match="neither metres"):
        from_nite({"torso": (0, 0, 50.0)}, None, 0.0)  # 50: 50 m or 5 cm, both impossible
    with pytest.raises(ValueError, match="non-empty mapping"):
        from_nite({}, None, 0.0)


# -- Azure Kinect ----------------------------------------------------------------------------------------------

K4ABT_FOR = {
    "SPINE_NAVEL": "torso",
    "NECK": "neck",
    "HEAD": "head",
    "SHOULDER_LEFT": "left_shoulder",
    "ELBOW_LEFT": "left_elbow",
    "WRIST_LEFT": "left_wrist",
    "HAND_LEFT": "left_hand",
    "SHOULDER_RIGHT": "right_shoulder",
    "ELBOW_RIGHT": "right_elbow",
    "WRIST_RIGHT": "right_wrist",
    "HAND_RIGHT": "right_hand",
    "HIP_LEFT": "left_hip",
    "KNEE_LEFT": "left_knee",
    "FOOT_LEFT": "left_foot",
    "HIP_RIGHT": "right_hip",
    "KNEE_RIGHT": "right_knee",
    "FOOT_RIGHT": "right_foot",
}


def k4abt_positions(convention: str) -> np.ndarray:
    p = np.full((32, 3), (0.01, -0.2, 2.0))  # joints with no canonical counterpart: somewhere on the body
    for name, canonical in K4ABT_FOR.items():
        p[K4ABT_JOINTS.index(name)] = PERSON[canonical]
    if convention == "ros_body":  # x forward, y left, z up
        p = np.stack([p[:, 2], -p[:, 0], -p[:, 1]], axis=1)
    return p


@pytest.mark.parametrize("frame", ["optical", "ros_body"])
def test_k4abt_frames(frame):
    sk = from_k4abt(k4abt_positions(frame), 3.0, body_id=7, frame=frame)
    assert set(sk.joints) == set(PERSON)
    assert_person(sk)
    assert sk.user_id == 7


def test_k4abt_confidence_and_errors():
    levels = np.full(32, 2)
    levels[K4ABT_JOINTS.index("HAND_LEFT")] = 1  # LOW: occluded, predicted
    sk = from_k4abt(k4abt_positions("optical"), 0.0, 1, confidence=k4abt_confidence(levels))
    assert sk.get("left_hand", 0.5) is None and sk.get("right_hand", 0.5) is not None
    with pytest.raises(ValueError, match="K4ABT skeleton needs 32 joints as a \\(32, 3\\) array, got 31"):
        from_k4abt(np.zeros((31, 3)), 0.0, 1)
    with pytest.raises(ValueError, match="millimetres"):
        from_k4abt(k4abt_positions("optical") * 1000.0, 0.0, 1)
    with pytest.raises(ValueError, match="frame must be 'optical' or 'ros_body'"):
        from_k4abt(k4abt_positions("optical"), 0.0, 1, frame="camera_base")
    with pytest.raises(ValueError, match=r"levels must be integers 0\.\.3"):
        k4abt_confidence(np.full(32, 4))


# -- TF frames -------------------------------------------------------------------------------------------------


def to_ros_body(xyz) -> tuple[float, float, float]:
    x, y, z = xyz
    return (z, -x, -y)


def test_tf_openni_frames_in_ros_body_parent():
    frames = {f"{name}_1": to_ros_body(PERSON[name]) for name in NITE_NAMES}
    frames["openni_depth_frame"] = (0.0, 0.0, 0.0)  # not a joint: ignored
    frames["left_hand"] = (9.0, 9.0, 9.0)  # openni_tracker's un-numbered default-user copy: ignored
    [sk] = from_tf_frames(frames, 4.0, parent_convention="ros_body")
    assert sk.user_id == 1 and sk.stamp == 4.0
    assert set(sk.joints) == set(NITE_NAMES)
    assert_person(sk, NITE_NAMES)


def test_tf_openni_old_release_swapped_names():
    frames = {"left_hand_2": to_ros_body(PERSON["right_hand"]), "torso_2": to_ros_body(PERSON["torso"])}
    [sk] = from_tf_frames(frames, 0.0, parent_convention="ros_body", swap_left_right=True)
    assert set(sk.joints) == {"right_hand", "torso"}
    assert_person(sk, ["right_hand", "torso"])


def test_tf_rep155_two_bodies_optical_parent():
    rep = {"head": "head", "torso": "torso", "l_shoulder": "left_shoulder", "l_elbow": "left_elbow"}
    rep |= {"l_wrist": "left_wrist", "r_wrist": "right_wrist", "l_ankle": "left_foot"}
    frames = {f"{link}_bd34a": PERSON[c] for link, c in rep.items()}
    frames |= {"/humans/torso_7": (0.5, 0.0, 3.0), "body_bd34a": (0, 0, 2), "l_y_shoulder_bd34a": (0, 0, 2)}
    skeletons = from_tf_frames(frames, 0.0, parent_convention="optical")
    assert [s.user_id for s in skeletons] == [7, tf_user_id("bd34a")]
    second = skeletons[1]
    assert set(second.joints) == {*rep.values(), "left_hand", "right_hand"}  # hands from the wrists
    np.testing.assert_allclose(second.joints["left_hand"], PERSON["left_wrist"])
    np.testing.assert_allclose(second.joints["left_foot"], PERSON["left_foot"])
    np.testing.assert_allclose(skeletons[0].joints["torso"], (0.5, 0.0, 3.0))
    assert tf_user_id("bd34a") == tf_user_id("bd34a") != tf_user_id("bd34b")


def test_tf_parse_and_errors():
    assert parse_tf_joint_frame("left_hand_12") == ("left_hand", "12")
    assert parse_tf_joint_frame("r_elbow_x9z") == ("right_elbow", "x9z")
    assert parse_tf_joint_frame("waist_x9z") is None and parse_tf_joint_frame("head") is None
    with pytest.raises(ValueError, match="parent_convention must be"):
        from_tf_frames({}, 0.0, parent_convention="camera")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="has joint 'torso' twice"):
        from_tf_frames({"torso_1": (0, 0, 2), "/torso_1": (0, 0, 2)}, 0.0, parent_convention="optical")
    with pytest.raises(ValueError, match="TF frame 'head_1' must be 3 numbers"):
        from_tf_frames({"head_1": (0, 0)}, 0.0, parent_convention="optical")
    assert from_tf_frames({"camera_link": (0, 0, 0)}, 0.0, parent_convention="optical") == []


# -- hand selection --------------------------------------------------------------------------------------------


def test_select_hand_picks_the_higher_confident_hand():
    sk = Skeleton(joints=dict(PERSON))
    h = select_hand(sk, 0.5)
    assert h is not None and h.side == "right"  # raised: y -0.40 above the left hand's 0.12
    np.testing.assert_allclose(h.hand, PERSON["right_hand"])
    np.testing.assert_allclose(h.elbow, PERSON["right_elbow"])
    np.testing.assert_allclose(h.torso, PERSON["torso"])
    low = Skeleton(joints=dict(PERSON), confidence={"right_hand": 0.3, "left_elbow": 0.2})
    h = select_hand(low, 0.5)
    assert h is not None and h.side == "left" and h.elbow is None  # the higher hand is not confident
    gone = Skeleton(joints={**PERSON, "right_hand": (np.nan, 0.0, 2.0)})
    assert select_hand(gone, 0.5).side == "left"
    assert select_hand(Skeleton(joints={"torso": PERSON["torso"]}), 0.5) is None
    tie = Skeleton(joints={"left_hand": (0.2, 0.0, 2.0), "right_hand": (-0.2, 0.0, 2.0)})
    assert select_hand(tie, 0.5).side == "right"


def test_hand_for_side():
    sk = Skeleton(joints=dict(PERSON), confidence={"left_hand": 0.1})
    assert hand_for_side(sk, "left", 0.5) is None
    assert hand_for_side(sk, "left", 0.0).side == "left"
    with pytest.raises(ValueError, match="hand side must be 'left' or 'right'"):
        hand_for_side(sk, "up", 0.5)
    with pytest.raises(ValueError, match="min_confidence must be in"):
        select_hand(sk, 2.0)


# -- UTKinect --------------------------------------------------------------------------------------------------


@pytest.mark.shared_data
def test_utkinect_real_geometry(shared_data):
    root = shared_data.path("utkinect")
    files = sorted(root.glob("joints_s*_e*.txt"))
    assert len(files) >= 10
    n = head_above = left_on_right = depth_ok = 0
    first_rows = [line for line in files[0].read_text().splitlines() if line.strip()]
    assert len(read_utkinect(files[0], duplicates="all")) == len(first_rows)
    for f in files:
        skeletons = read_utkinect(f)
        rows = [line for line in f.read_text().splitlines() if line.strip()]
        assert len(skeletons) == len({line.split()[0] for line in rows}) < len(rows)  # indices repeat in every file
        stamps = np.array([s.stamp for s in skeletons])
        assert np.all(np.diff(stamps) > 0)
        assert frame_index(skeletons[0]) == int(rows[0].split()[0])
        for s in skeletons:
            n += 1
            head_above += s.joints["head"][1] < s.joints["torso"][1]
            left_on_right += s.joints["left_shoulder"][0] > s.joints["right_shoulder"][0]
            depth_ok += 1.0 <= s.joints["torso"][2] <= 4.0
            assert set(s.joints) == set(PERSON)
    # Measured on the 16 files: 100 % (all but one row), 99.6 %, 99.97 % (the few misses are tracker glitches).
    assert head_above / n > 0.99
    assert left_on_right / n > 0.98  # facing the camera: own left shoulder on the camera's right
    assert depth_ok / n > 0.98


@pytest.mark.shared_data
def test_utkinect_action_labels(shared_data):
    labels = read_action_labels(shared_data.path("utkinect", "actionLabel.txt"))
    assert len(labels) == 20
    assert labels["s01_e01"]["push"] == (1686, 1748)
    assert all("push" in actions for actions in labels.values())
    assert sum(len(a) for a in labels.values()) == 199  # 200 labels, one "carry: NaN NaN" left out
    assert sequence_name(shared_data.path("utkinect", "joints_s01_e02.txt")) == "s01_e02"


def test_utkinect_reader_errors(tmp_path):
    good = "10 " + " ".join(["0.1 0.2 2.0"] * 20)
    f = tmp_path / "joints_s01_e01.txt"
    f.write_text(good + "\n" + "12 " + " ".join(["0.1 0.2 2.0"] * 19) + "\n")
    with pytest.raises(ValueError, match=r"joints_s01_e01\.txt:2: expected a frame index and 60 numbers.*got 58"):
        read_utkinect(f)
    f.write_text(good + "\n" + good.replace("10 ", "4 ", 1) + "\n")
    with pytest.raises(ValueError, match=r":2: frame index 4 after 10"):
        read_utkinect(f)
    f.write_text(good.replace("0.2", "x", 1) + "\n")
    with pytest.raises(ValueError, match=r":1: joint coordinates must be numbers"):
        read_utkinect(f)
    f.write_text(good.replace("2.0", "nan", 1) + "\n")
    with pytest.raises(ValueError, match=r":1: joint HipCenter coordinate z is not finite"):
        read_utkinect(f)
    f.write_text("1.5 " + good[3:] + "\n")
    with pytest.raises(ValueError, match=r":1: frame index must be a non-negative integer"):
        read_utkinect(f)
    f.write_text(good + "\n" + good.replace("2.0", "3.0") + "\n")
    assert [s.joints["torso"][2] for s in read_utkinect(f)] == [3.0]
    assert [s.joints["torso"][2] for s in read_utkinect(f, duplicates="first")] == [2.0]
    with pytest.raises(ValueError, match="not a UTKinect joints file name"):
        sequence_name(tmp_path / "skeleton.txt")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("push: 1 2\n", ":1: action line before any sequence name"),
        ("s01_e01\npush: 1\n", ":2: expected 'action: start end'"),
        ("s01_e01\npush: 5 2\n", r":2: interval \[5, 2\] is empty"),
        ("s01_e01\npush: a b\n", ":2: start and end must be integers"),
        ("s01_e01\npush: 1 2\npush: 3 4\n", ":3: action 'push' appears twice in s01_e01"),
        ("s01_e01\ns01_e01\n", ":2: sequence s01_e01 appears twice"),
        ("hello world\n", ":1: expected a sequence name"),
        ("\n", "no sequences"),
    ],
)
def test_action_label_errors(tmp_path, text, message):
    f = tmp_path / "actionLabel.txt"
    f.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_action_labels(f)
