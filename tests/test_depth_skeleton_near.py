"""The depth-only skeleton when the hand leaves the working range towards the camera: someone standing 1.1-1.4 m
away who stretches the arm to learn puts the hand nearer than ``skeleton.min_depth`` (0.8 m), where a Kinect still
measures. The hand is found where it is, or, when the arm's near part cannot be joined to the person, flagged as cut
with a weak confidence: never the arm's clipped end as a confident hand (which once gave RECOGNISE for LEARN)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ocular_skill.perception.depth_skeleton as depth_skeleton
from ocular_skill.config import GestureConfig, OcularConfig
from ocular_skill.perception.depth_near import join_arms
from ocular_skill.perception.gesture import GestureClassifier
from ocular_skill.sim.body import ref_joints
from ocular_skill.sim.shapes import Box
from tests.test_depth_skeleton import body, depth_of, find

TORSO_Z = float(ref_joints("right")["torso"][2])


def stretched(torso_z: float, holding: str | None = None):
    """Joints and primitives of the person with the torso ``torso_z`` from the camera, arm stretched to it."""
    return body("far", offset=(0.0, 0.0, torso_z - TORSO_Z), holding=holding)


def gesture_of(skeleton, frames: int = 10) -> str:
    """What the gesture classifier holds after ``frames`` frames of the same skeleton (30 fps)."""
    g = GestureClassifier(GestureConfig())
    state = None
    for i in range(frames):
        state = g.update(None if skeleton is None else dataclasses.replace(skeleton, stamp=i / 30))
    assert state is not None
    return state.held


@pytest.mark.parametrize("holding", [None, "red_box", "striped_can"])
@pytest.mark.parametrize("torso_z", [1.2, 1.3, 1.4])
def test_a_hand_stretched_nearer_than_the_working_range_is_found_where_it_is(torso_z, holding):
    j, prims = stretched(torso_z, holding)
    assert j["right_hand"][2] < 0.85  # the hand is at (or past) the near end of the range
    person = find(depth_of(prims))
    sk = person.skeleton
    assert sk is not None and person.weaknesses == (), person.reason
    hand = sk.get("right_hand", 0.5)
    assert hand is not None and np.linalg.norm(hand - j["right_hand"]) < 0.05, (hand, j["right_hand"], person.reason)
    assert sk.confidence["right_hand"] == 1.0 and "cut" not in person.reason
    assert np.linalg.norm(hand - sk.joints["torso"]) > GestureConfig().learn_enter
    assert gesture_of(sk) == "learn"


def test_a_hand_whose_near_part_is_left_out_is_cut_and_decides_no_gesture(monkeypatch):
    """When the arm's near part is not joined (here: the attach reach shortened so that it is not), the hand found
    is the arm's end at the range's edge: flagged, weak, with the reason, and no gesture is decided on it."""
    monkeypatch.setattr(depth_skeleton, "ATTACH_MAX_REACH", 0.4)
    _, prims = stretched(1.2)
    person = find(depth_of(prims))
    sk = person.skeleton
    assert sk is not None
    assert "right hand cut by the near end of the range (depth nearer than 0.8 m beside it)" in person.reason
    assert max(c for name, c in sk.confidence.items() if name.endswith(("_hand", "_elbow"))) \
        < OcularConfig().gesture.min_confidence
    assert person.weaknesses == ()  # the hand's weakness, not the person's: torso and head stay confident
    assert sk.confidence["torso"] == 1.0
    assert gesture_of(sk) == "none"


def test_clutter_nearer_than_the_range_and_further_than_an_arm_in_front_is_no_hand():
    """A small box at 0.7 m seen over the belly of someone 2 m away is more than an arm in front of them: not joined."""
    j, prims = body("low", offset=(0.0, 0.0, 2.0 - TORSO_Z))
    at = j["torso"] + (-0.1, 0.1, -0.1)
    person = find(depth_of(prims + [Box(at * 0.7 / at[2], (0.04, 0.04, 0.04), ((120, 90, 60),))]))
    sk = person.skeleton
    assert sk is not None, person.reason
    for side in ("left", "right"):
        hand = sk.joints.get(f"{side}_hand")
        assert hand is None or hand[2] > 1.5, (side, hand, person.reason)
    assert "cut" not in person.reason


def test_the_near_end_of_the_range_still_bounds_the_body():
    """Someone whose body is nearer than the range is still no person (only an arm may leave it)."""
    _, prims = stretched(0.65)
    person = find(depth_of(prims))
    assert person.skeleton is None and "nearer than 0.8 m (someone too close?)" in person.reason


def test_a_box_nearer_than_the_range_before_the_belly_of_someone_with_the_arms_down_is_no_hand():
    """A 12 cm box 0.62 m from the camera over the belly of someone 1.4 m away, both arms down: it touches the trunk
    in the image, but no arm from a shoulder can end there (0.9 m away, the chest seen behind the line to it), so it
    is not joined. Joined, it was a confidence-1.0 hand reaching 0.74 m: LEARN, learning the clutter."""
    _, prims = body("low", offset=(0.0, 0.0, 1.4 - TORSO_Z))
    box = Box(np.array([-0.12, 0.2, 0.62]), (0.06, 0.06, 0.03), ((120, 90, 60),))
    person = find(depth_of(prims + [box]))
    sk = person.skeleton
    assert sk is not None, person.reason
    for side in ("left", "right"):
        hand = sk.joints.get(f"{side}_hand")
        assert hand is None or hand[2] > 1.2 or sk.confidence[f"{side}_hand"] < GestureConfig().min_confidence, \
            (side, hand, person.reason)
    assert gesture_of(sk) == "none"


@pytest.mark.parametrize(("torso_z", "pose"), [(1.2, "far"), (1.6, "low")])
def test_a_desk_nearer_than_the_range_in_the_bottom_rows_does_not_move_the_torso(torso_z, pose):
    """Clutter at 0.75 m over the lower body (image rows 300 on) is small in square metres that near, touches the
    person and was joined: the torso band's depth was the clutter's ("person at 0.82 m"). Now the torso is the body's
    and a hand stretched past the clutter is still found where it is."""
    j, prims = body(pose, offset=(0.0, 0.0, torso_z - TORSO_Z), holding="red_box")
    d = depth_of(prims).astype(np.float32)
    d[300:, :] = np.minimum(d[300:, :], 0.75)
    person = find(d)
    sk = person.skeleton
    assert sk is not None, person.reason
    assert abs(sk.joints["torso"][2] - j["torso"][2]) < 0.05, (sk.joints["torso"], j["torso"], person.reason)
    if pose == "far":
        hand = sk.get("right_hand", 0.5)
        assert hand is not None and np.linalg.norm(hand - j["right_hand"]) < 0.05, (hand, person.reason)
        assert gesture_of(sk) == "learn"
    else:
        assert gesture_of(sk) == "none"


@pytest.mark.parametrize("target", [(0.30, -0.12, -0.50), (0.30, -0.30, -0.50)])
def test_a_bent_arm_stretched_forward_and_out_gives_the_hand_or_a_cut_never_a_confident_wrong_hand(target):
    """Forward and out to the side (person at 1.2 m), the near hand's region may fail the straight shoulder-to-hand
    line test (a bent arm sags behind that line): the hand is then flagged cut, weak, with no gesture decided on it,
    never its forearm at the range's edge as a confident hand (once 16 cm off at confidence 1.0, learning)."""
    j, prims = body("far", hand="right", offset=(0.0, 0.0, 1.2 - TORSO_Z), target=target, holding="red_box")
    person = find(depth_of(prims))
    sk = person.skeleton
    assert sk is not None
    hand = sk.joints.get("right_hand")
    assert hand is not None, person.reason
    if np.linalg.norm(hand - j["right_hand"]) >= 0.05:
        assert "right hand cut by the near end of the range" in person.reason, (hand, j["right_hand"], person.reason)
        assert sk.confidence["right_hand"] < OcularConfig().gesture.min_confidence
        assert gesture_of(sk) == "none"


class _CountingLabels(np.ndarray):
    """A label grid counting its ``==`` comparisons (one full-grid pass each)."""

    comparisons = 0

    def __eq__(self, other):  # type: ignore[override]
        _CountingLabels.comparisons += 1
        return np.asarray(self) == other


def test_joining_near_regions_makes_no_full_grid_pass_per_candidate():
    """Near speckle touching the person is many candidate regions: each one's cells are gathered once (the cost of
    the arm test grows with the candidates' cells, not with grid x candidates, which broke the 30 Hz budget)."""
    rows, cols = 60, 80
    sel = np.zeros((rows, cols), bool)
    sel[10:50, 30:50] = True  # the person
    labels = np.zeros((rows, cols), np.int32)
    labels[sel] = 1
    n = 2
    for r in range(10, 50, 3):  # 2x2 near regions along both sides of the person, touching it
        for c in (27, 51):
            labels[r:r + 2, c:c + 2] = n
            n += 1
    candidates = np.ones(n, bool)
    candidates[:2] = False
    ry = (np.arange(rows) - rows / 2) / 100.0
    rx = (np.arange(cols) - cols / 2) / 100.0
    z = np.where(labels > 1, 0.6, np.where(sel, 1.2, np.nan)).astype(np.float32)
    x, y = (rx[None, :] * z).astype(np.float32), (ry[:, None] * z).astype(np.float32)
    shoulders = [np.array([0.18, -0.1, 1.2]), np.array([-0.18, -0.1, 1.2])]
    _CountingLabels.comparisons = 0
    join_arms(sel, labels.view(_CountingLabels), candidates, shoulders, (x, y, z), (rx, ry), 3, 2)
    assert _CountingLabels.comparisons <= 3, f"{_CountingLabels.comparisons} comparisons for {n - 2} candidates"
