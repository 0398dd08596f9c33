"""Gesture defects from the bad-input probe (issue 8, items 7 and 8): losing the holding hand's joint for a moment
must not hand the gesture to the empty hand, and impossible joints are no evidence for any gesture."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import GestureConfig
from ocular_skill.perception.gesture import GestureClassifier, GestureState
from ocular_skill.types import Skeleton

RATE = 30.0


def person(t: float, right: float = 0.3, left: float = 0.1, *, right_hand: object = "ok",
           right_lower: bool = False) -> Skeleton:
    """A person 1.5 m away holding an object in the raised right hand ``right`` m in front of the torso; the empty
    left hand hangs lower (``right_lower`` swaps the heights). ``right_hand``: "ok", "nan" (tracker lost it) or an
    explicit position."""
    torso = np.array([0.0, 0.0, 1.5])
    joints = {"torso": torso, "head": torso + (0.0, -0.5, 0.0), "neck": torso + (0.0, -0.35, 0.0)}
    for side, reach, sx, dy in (("right", right, -1.0, -0.15), ("left", left, 1.0, 0.25)):
        if right_lower:
            dy = 0.25 if side == "right" else -0.15
        shoulder = torso + (sx * 0.18, -0.3, 0.0)
        hand = torso + (sx * 0.15, dy, -reach)
        joints[f"{side}_shoulder"], joints[f"{side}_hand"] = shoulder, hand
        joints[f"{side}_elbow"] = (shoulder + hand) / 2
    if isinstance(right_hand, str) and right_hand == "nan":
        joints["right_hand"] = np.full(3, np.nan)
    elif not isinstance(right_hand, str):
        joints["right_hand"] = np.asarray(right_hand, dtype=float)
    return Skeleton(joints=joints, stamp=t)


def run(clf: GestureClassifier, frames: list[Skeleton]) -> list[GestureState]:
    return [clf.update(f) for f in frames]


def frames(t0: float, seconds: float, **kw: object) -> list[Skeleton]:
    return [person(t0 + i / RATE, **kw) for i in range(round(seconds * RATE))]


# -- item 7: a short loss of the holding hand ------------------------------------------------------------------
@pytest.mark.parametrize("held", ["recognise", "learn"])
def test_a_short_loss_of_the_holding_hand_keeps_that_hand(held):
    clf = GestureClassifier(GestureConfig())
    reach = 0.3 if held == "recognise" else 0.7
    before = run(clf, frames(0.0, 1.0, right=reach))
    assert (before[-1].held, before[-1].side) == (held, "right")
    gap = run(clf, frames(1.0, 0.4, right=reach, right_hand="nan"))  # ~0.4 s of NaN on the holding hand
    assert all(s.held == held and s.side == "right" and s.mode == "none" for s in gap), gap[-1].reason
    after = run(clf, frames(1.4, 1.0, right=reach))
    assert all(s.held == held and s.side == "right" for s in after)
    assert all(s.mode == held for s in after)  # there is a hand to build the ROI around on every frame


def test_after_a_long_loss_the_holding_hand_wins_back():
    cfg = GestureConfig()
    clf = GestureClassifier(cfg)
    run(clf, frames(0.0, 1.0))
    lost = run(clf, frames(1.0, 2.0, right_hand="nan"))  # 2 s: longer than hand_loss_timeout
    assert lost[-1].held == "recognise" and lost[-1].side == "left"  # the only hand there is
    back = run(clf, frames(3.0, 1.0))  # the right hand is back, and it is the raised one
    sides = [s.side for s in back]
    assert sides[-1] == "right" and sides.index("right") <= cfg.debounce_frames
    assert "is back" in back[sides.index("right")].reason
    assert all(s.held == "recognise" for s in back)


def test_the_lost_hand_does_not_win_back_when_it_comes_back_lower():
    """The person moved the object to the other hand meanwhile: the hand that returns lower stays unused."""
    clf = GestureClassifier(GestureConfig())
    run(clf, frames(0.0, 1.0))
    run(clf, frames(1.0, 2.0, right_hand="nan"))
    back = run(clf, frames(3.0, 1.0, right_lower=True))
    assert all(s.side == "left" for s in back)


# -- item 8: impossible joints are no evidence --------------------------------------------------------------------
IMPOSSIBLE = {
    "behind_the_camera": (0.0, -0.1, -0.4),  # z = -0.4 m
    "5m_from_the_torso": (0.0, -0.1, 6.5),
    "arm_1.3m_long": (-0.18, -0.3 - 1.3, 1.5),  # straight up from the shoulder
}


@pytest.mark.parametrize("where", IMPOSSIBLE)
def test_impossible_hands_start_no_learning(where):
    clf = GestureClassifier(GestureConfig())
    run(clf, frames(0.0, 1.0))
    glitch = run(clf, frames(1.0, 0.3, right_hand=IMPOSSIBLE[where]))  # 9 frames, more than debounce_frames
    assert all(s.held == "recognise" and s.mode == "none" and "impossible" in s.reason for s in glitch)
    after = run(clf, frames(1.3, 0.5))
    assert all(s.held == "recognise" for s in after)
    # nor can they enter a gesture from nothing
    fresh = GestureClassifier(GestureConfig())
    assert all(s.held == "none" for s in run(fresh, frames(0.0, 1.0, right_hand=IMPOSSIBLE[where], left=0.1,
                                                             right_lower=True)[:3]))


def test_a_hand_jump_faster_than_a_hand_moves_is_rejected():
    clf = GestureClassifier(GestureConfig(debounce_frames=1))
    run(clf, frames(0.0, 0.5))
    jump = clf.update(person(0.5, right=0.9))  # 0.6 m further in 1/30 s: 18 m/s
    assert jump.mode == "none" and "jumped" in jump.reason and jump.held == "recognise"
    # the same reach arrived at at a human speed is a LEARN gesture
    slow = GestureClassifier(GestureConfig(debounce_frames=1))
    states = run(slow, [person(i / RATE, right=0.3 + 0.6 * min(1.0, i / 30)) for i in range(45)])
    assert states[-1].held == "learn"


def test_the_behaviour_writes_no_hand_for_an_impossible_one():
    import py_trees
    from py_trees.common import Access, Status

    from ocular_skill.behaviours.base import OcularContext
    from ocular_skill.behaviours.gesture import Gesture
    from ocular_skill.clock import ManualClock

    node = Gesture(context=OcularContext(clock=ManualClock(), namespace="/t"))
    node.setup()
    board = py_trees.blackboard.Client(name="test", namespace="/t")
    for key in ("skeleton", "hand", "gesture"):
        board.register_key(key, access=Access.WRITE)
    for sk in frames(0.0, 0.5) + frames(0.5, 0.3, right_hand=IMPOSSIBLE["5m_from_the_torso"]):
        board.set("skeleton", sk)
        node.tick_once()
    assert node.status == Status.SUCCESS and board.get("gesture").held == "recognise"  # still held...
    assert board.get("hand") is None  # ...but there is no hand this frame to build a ROI around


def test_config_refuses_impossible_limits():
    with pytest.raises(ValueError, match="max_reach"):
        GestureConfig(max_reach=0.55)  # below learn_enter x max_scale (0.6 m): LEARN could never be entered
    with pytest.raises(ValueError, match="hand_loss_timeout"):
        dataclasses.replace(GestureConfig(), hand_loss_timeout=float("nan"))
