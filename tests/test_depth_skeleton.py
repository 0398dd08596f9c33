"""The person and hand finder from depth alone (ocular_skill.perception.depth_skeleton): bodies ray-cast from the
synthetic session's body model, the session's own noisy frames, and real Kinect frames without a person."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ocular_skill.config import OcularConfig, SkeletonConfig, load_config
from ocular_skill.perception.depth_regions import count_heads
from ocular_skill.perception.depth_skeleton import DepthSkeletonFinder
from ocular_skill.sim.body import POSES, ref_joints, static_body, two_link
from ocular_skill.sim.objects import object_primitive
from ocular_skill.sim.render import Canvas
from ocular_skill.sim.session import KINECT, generate_session
from ocular_skill.sim.shapes import Box, Capsule, Sphere
from ocular_skill.types import CameraIntrinsics
from ocular_skill.yamlsupport import YamlError

HALF = CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
WALL = 3.4  # metres: behind the working range


def body(pose: str = "far", hand: str = "right", offset=(0.0, 0.0, 0.0), target=None, holding: str | None = None):
    """Joints and primitives of the session's person with the holding arm in ``pose`` (or at ``target``, metres
    from the torso, x towards the person's left)."""
    j = {k: v + np.asarray(offset, float) for k, v in ref_joints(hand).items()}
    sx = 1.0 if hand == "left" else -1.0
    rel, pole = POSES[pose] if target is None else (target, (0.3, 1.0, 0.0))
    mirror = np.array([sx, 1.0, 1.0])
    j[f"{hand}_elbow"], j[f"{hand}_wrist"], j[f"{hand}_hand"] = two_link(
        j[f"{hand}_shoulder"], j["torso"] + np.asarray(rel) * mirror, np.asarray(pole) * mirror)
    tip = j[f"{hand}_hand"] + 0.3 * (j[f"{hand}_hand"] - j[f"{hand}_wrist"])
    prims = static_body(j, hand) + [
        Sphere(j["head"], 0.095, (222, 170, 138)),
        Capsule(j[f"{hand}_shoulder"], j[f"{hand}_elbow"], 0.045, (46, 94, 122)),
        Capsule(j[f"{hand}_elbow"], j[f"{hand}_wrist"], 0.035, (222, 170, 138)),
        Capsule(j[f"{hand}_wrist"], tip, 0.026, (222, 170, 138)),
    ]
    if holding is not None:
        from ocular_skill.sim.objects import object_centre

        prims.append(object_primitive(holding, object_centre(holding, j[f"{hand}_hand"]), 0.3))
    return j, prims


def depth_of(prims, k: CameraIntrinsics = KINECT, wall: float = WALL) -> np.ndarray:
    canvas = Canvas(k)
    canvas.draw(prims)
    return np.where(np.isfinite(canvas.depth), canvas.depth, np.float32(wall)).astype(np.float32)


def find(depth, k: CameraIntrinsics = KINECT, **cfg):
    return DepthSkeletonFinder(SkeletonConfig(**cfg)).find(depth, k)


# --- one person ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [KINECT, HALF], ids=["640x480", "320x240"])
def test_an_arm_stretched_to_the_camera_is_a_confident_hand_at_learning_distance(k):
    j, prims = body("far", holding="red_box")
    person = find(depth_of(prims, k), k)
    sk = person.skeleton
    assert sk is not None and person.hands[0] == "right" and person.weaknesses == ()
    hand, torso = sk.get("right_hand", 0.5), sk.get("torso", 0.5)
    assert np.linalg.norm(hand - j["right_hand"]) < 0.05
    assert np.linalg.norm(torso - j["torso"]) < 0.05
    assert np.linalg.norm(hand - torso) > 0.5  # gesture.learn_enter
    assert sk.confidence["right_hand"] == 1.0
    elbow = sk.get("right_elbow", 0.5)
    true_dir = (j["right_elbow"] - j["right_hand"]) / np.linalg.norm(j["right_elbow"] - j["right_hand"])
    assert elbow is not None and (elbow - hand) @ true_dir / np.linalg.norm(elbow - hand) > np.cos(np.radians(40))
    assert "right hand reaching" in person.reason


def test_a_hand_near_the_body_is_found_at_recognition_distance():
    j, prims = body("near", holding="striped_can")
    sk = find(depth_of(prims)).skeleton
    hand, torso = sk.get("right_hand", 0.5), sk.get("torso", 0.5)
    assert np.linalg.norm(hand - j["right_hand"]) < 0.05
    assert np.linalg.norm(hand - torso) < 0.4  # gesture.learn_leave


def test_arms_hanging_give_no_confident_hand():
    _, prims = body("low")
    person = find(depth_of(prims))
    sk = person.skeleton
    assert sk is not None and sk.get("torso", 0.5) is not None
    assert sk.get("right_hand", 0.5) is None and sk.get("left_hand", 0.5) is None


def test_the_left_hand_is_the_persons_left_and_an_arm_stretched_sideways_counts():
    j, prims = body("far", hand="left")
    sk = find(depth_of(prims)).skeleton
    assert np.linalg.norm(sk.get("left_hand", 0.5) - j["left_hand"]) < 0.05
    assert sk.get("right_hand", 0.5) is None
    j, prims = body(target=(0.62, -0.22, -0.05))  # the right arm held out to the side at shoulder height
    person = find(depth_of(prims))
    hand = person.skeleton.get("right_hand", 0.5)
    assert hand is not None and np.linalg.norm(hand - j["right_hand"]) < 0.06, person.reason


def test_a_hand_straight_in_front_of_the_torso_keeps_its_side():
    finder = DepthSkeletonFinder()
    _, prims = body("far", hand="left")
    assert finder.find(depth_of(prims), KINECT).hands == ("left",)
    j, prims = body(target=(0.0, -0.1, -0.55), hand="left")  # now dead ahead of the torso
    person = finder.find(depth_of(prims), KINECT)
    assert person.hands == ("left",) and abs(person.skeleton.joints["left_hand"][0] - j["torso"][0]) < 0.04


# --- weak or no evidence -------------------------------------------------------------------------------------------


def test_no_depth_in_range_or_no_depth_at_all_is_no_person():
    for depth in (np.zeros((480, 640), np.float32), np.full((480, 640), np.nan, np.float32),
                  np.full((480, 640), 5.0, np.float32)):
        person = find(depth)
        assert person.skeleton is None and person.reason.startswith("no person: no depth within 0.8-3 m")


def test_furniture_is_no_person_and_the_reason_says_why():
    cabinet = Box((0.1, 0.3, 2.0), (0.4, 0.5, 0.25), ((120, 90, 60),))
    lamp = [Box((0.0, 0.5, 2.2), (0.35, 0.25, 0.2), ((90, 90, 90),)), Sphere((0.0, 0.1, 2.2), 0.14, (200, 200, 200))]
    for prims in ([cabinet], lamp):  # a box; a ball on a box (a head with no neck)
        person = find(depth_of(prims))
        assert person.skeleton is None
        assert "no region within 0.8-3 m has a head above shoulders" in person.reason
        assert person.regions and not any(r.person for r in person.regions)


def test_someone_nearer_than_the_working_range_is_named_in_the_reason():
    _, prims = body("far", offset=(0.0, 0.0, -0.85))  # torso at 0.65 m
    person = find(depth_of(prims))
    assert person.skeleton is None and "nearer than 0.8 m (someone too close?)" in person.reason


def test_two_people_lower_every_confidence_below_what_the_gesture_needs():
    j, prims = body("far", holding="red_box")
    _, other = body("low", offset=(0.85, 0.0, 0.4))
    person = find(depth_of(prims + other))
    assert person.people == 2 and "2 people in range" in person.reason
    sk = person.skeleton
    assert np.linalg.norm(sk.joints["torso"] - j["torso"]) < 0.05  # the nearer one is the person
    assert max(sk.confidence.values()) <= 0.4 < OcularConfig().gesture.min_confidence


def test_people_standing_together_count_as_several():
    prims = []
    for dx in (-0.55, 0.0, 0.55):  # shoulder to shoulder: one region, three heads
        prims += body("low", offset=(dx, 0.0, 0.3))[1]
    person = find(depth_of(prims))
    assert person.people >= 2 and "people in range" in person.reason
    assert max(person.skeleton.confidence.values()) < 0.5


def test_a_person_partly_out_of_the_frame_is_unconfident():
    _, prims = body("far", offset=(-0.95, 0.0, 0.0))
    person = find(depth_of(prims))
    assert person.skeleton is not None and "partly out of frame (touches the left border)" in person.reason
    assert max(person.skeleton.confidence.values()) < 0.5


def test_the_sensors_invalid_border_is_the_frames_edge():
    """Kinect depth has invalid columns at the left (~8 px): a region ending there touches the border."""
    _, prims = body("low", offset=(-0.6, 0.0, 0.0))  # the right arm hangs ~17 px from the image's left edge
    depth = depth_of(prims)
    assert "border" not in find(depth).reason
    depth[:, :40] = 0.0
    person = find(depth)
    assert "touches the left border" in person.reason and max(person.skeleton.confidence.values()) < 0.5


def test_bad_input_is_an_error_naming_the_sizes():
    with pytest.raises(ValueError, match="intrinsics are 640x480"):
        find(np.zeros((240, 320), np.float32))


def test_head_counting_on_masks():
    """The outline test alone: a head (0.2 m) on shoulders (0.45 m) with a neck, one cell = 2 cm."""
    person = np.zeros((40, 40), bool)
    person[0:10, 15:25] = True  # head
    person[10:13, 17:23] = True  # neck
    person[13:40, 8:32] = True  # shoulders and trunk
    assert count_heads(person, 0.02, 0.02) == 1
    assert count_heads(np.hstack([person, person]), 0.02, 0.02) == 2
    assert count_heads(np.ones((40, 40), bool), 0.02, 0.02) == 0  # a box
    no_neck = person.copy()
    no_neck[10:13, 15:25] = True
    assert count_heads(no_neck, 0.02, 0.02) == 0  # a ball on a box
    ragged = person & (np.random.default_rng(0).random(person.shape) < 0.7)
    assert count_heads(ragged, 0.02, 0.02) == 0  # sensor noise on clutter is no body


# --- the synthetic session (noisy Kinect-like frames) ---------------------------------------------------------------


def test_on_the_synthetic_session_the_depth_hand_is_within_a_few_centimetres_of_the_true_hand():
    session = generate_session(objects=1, views=2, view_interval=0.5)
    finder = DepthSkeletonFinder()
    errors = []
    for iv in session.intervals:
        if iv.gesture not in ("learn", "recognise"):
            continue
        for i in range(int(iv.start * session.fps) + 3, int(iv.end * session.fps) - 3, 12):
            item = session.frame(i)
            sk = finder.find(item.frame.depth, item.frame.intrinsics, item.frame.stamp).skeleton
            hand = sk.get("right_hand", 0.5)
            assert hand is not None, (i, iv)
            errors.append(np.linalg.norm(hand - session.true_joints(i)["right_hand"]))
            assert sk.stamp == item.frame.stamp
    assert len(errors) >= 40
    assert np.median(errors) < 0.03 and np.percentile(errors, 95) < 0.06


# --- configuration ---------------------------------------------------------------------------------------------------


def test_the_skeleton_section_is_checked_and_loads_from_yaml(tmp_path):
    with pytest.raises(ValueError, match="min_depth < max_depth"):
        SkeletonConfig(min_depth=3.0, max_depth=1.0)
    with pytest.raises(ValueError, match=r"skeleton\.source must be"):
        SkeletonConfig(source="kinect")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="camera_up"):
        SkeletonConfig(camera_up=(0.0, 0.0, 0.0))
    path = tmp_path / "c.yaml"
    path.write_text("skeleton:\n  source: auto\n  max_depth: 2.5\n")
    cfg = load_config(path)
    assert cfg.skeleton.source == "auto" and cfg.skeleton.max_depth == 2.5
    path.write_text("skeleton:\n  source: depht\n")
    with pytest.raises(YamlError, match=r"c\.yaml:2:3: config\.skeleton\.source: expected one of .* got 'depht'"):
        load_config(path)


# --- real Kinect frames without a person -----------------------------------------------------------------------------


def _real_frames(shared_data):
    from ocular_skill.evaluation.datasets.realbag import load_pcl_frames

    root = shared_data.path("pcl").parent
    for _rgb, depth, k in load_pcl_frames(root):
        yield "pcl grabber", depth, k
    frames = shared_data.path("rgbd-frames")
    raw = cv2.imread(str(frames / "TUM_depth.png"), cv2.IMREAD_UNCHANGED)
    yield "TUM", raw.astype(np.float32) / 5000.0, KINECT  # TUM RGB-D: 5000 per metre
    raw = cv2.imread(str(frames / "NYU_depth.pgm"), cv2.IMREAD_UNCHANGED).byteswap().astype(np.float32)
    yield "NYU", np.where(raw < 1084, 351.3 / (1092.5 - raw), 0.0).astype(np.float32), KINECT  # raw Kinect disparity
    raw = cv2.imread(str(frames / "SUN_depth.png"), cv2.IMREAD_UNCHANGED).astype(np.uint32)
    yield "SUN", (((raw >> 3) | (raw << 13)) & 0xFFFF).astype(np.float32) / 1000.0, KINECT  # bits rotated by 3, mm


@pytest.mark.shared_data
def test_real_kinect_frames_without_a_person_give_no_skeleton_and_a_reason(shared_data):
    seen = []
    finder = DepthSkeletonFinder()
    for name, depth, k in _real_frames(shared_data):
        assert np.count_nonzero(depth > 0) > 0.5 * depth.size, name  # decoded to metres, mostly valid
        person = finder.find(depth, k)
        assert person.skeleton is None, (name, person.reason)
        assert person.reason.startswith("no person: "), name
        seen.append(name)
    assert seen == ["pcl grabber"] * 3 + ["TUM", "NYU", "SUN"]


def _pcd_depth(shared_data, name: str) -> np.ndarray:
    import open3d as o3d

    points = o3d.t.io.read_point_cloud(str(shared_data.path("pcl", name))).point.positions.numpy()
    return points[:, 2].reshape(480, 640).astype(np.float32)  # organised 640x480, fx = fy = 525


@pytest.mark.shared_data
def test_real_clouds_with_people(shared_data):
    """PCL's five_people.pcd: several people is no confident skeleton. person_depth_only.pcd: a person at 0.77 m,
    nearer than the working range (found when it is widened, with the torso below the image)."""
    person = DepthSkeletonFinder().find(_pcd_depth(shared_data, "five_people.pcd"), KINECT)
    assert person.people >= 2 and "people in range" in person.reason
    assert max(person.skeleton.confidence.values()) < 0.5
    close = _pcd_depth(shared_data, "person_depth_only.pcd")
    person = DepthSkeletonFinder().find(close, KINECT)
    assert person.skeleton is None and "someone too close?" in person.reason
    person = DepthSkeletonFinder(SkeletonConfig(min_depth=0.5)).find(close, KINECT)
    assert person.skeleton is not None and "torso below the image" in person.reason
    u, v = KINECT.project(person.skeleton.joints["head"][None])[0]
    assert 200 < u < 320 and 180 < v < 290  # the head is where it is in the image
