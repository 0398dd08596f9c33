"""Each behaviour on its own: the wiring to its core, FAILURE with a reason on bad or missing input, no exception
out of a tick. The cores themselves (gesture, ROI, vote, ...) are tested in their own files."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from ocular_skill.behaviours.base import (
    NOT_SET_UP,
    STRICT_ENV,
    BehaviourFailure,
    OcularBehaviour,
    OcularContext,
    is_strict,
    set_strict,
    strict_mode,
)
from ocular_skill.behaviours.gesture import Gesture
from ocular_skill.behaviours.intake import FrameIntake
from ocular_skill.behaviours.publish import PublishedResult, PublishResult
from ocular_skill.behaviours.roi import Roi2D, Roi3D
from ocular_skill.behaviours.vote import Vote
from ocular_skill.config import GestureConfig, OcularConfig, RecognitionConfig, VoteConfig
from ocular_skill.perception.gesture import GestureState
from ocular_skill.perception.skeleton import HandSelection
from ocular_skill.perception.vote import Decision
from ocular_skill.sources import LatestFrameSource
from ocular_skill.tree import registry
from ocular_skill.types import UNKNOWN, CameraIntrinsics, Ranking, RGBDFrame, Skeleton
from tests.robust_scene import scene  # the same card-before-a-wall frame the robustness tests use

NS = "/bt"
K = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
OCULAR_TYPES = ("FrameIntake", "Gesture", "Roi3D", "Roi2D", "Descriptors2D", "Descriptors3D", "LearningCycle",
                "Recognise", "Vote", "PublishResult")


def has_perception() -> bool:
    try:
        import ocular_skill.perception.pipeline  # noqa: F401
    except ImportError:
        return False
    return True


needs_perception = pytest.mark.skipif(not has_perception(), reason="perception.pipeline does not import yet")


# --- synthetic input --------------------------------------------------------------------------------------------

TORSO = np.array([0.05, 0.1, 1.5])


def person(reach: float, stamp: float = 0.0, *, right_up: bool = True) -> Skeleton:
    """A person 1.5 m away facing the camera, the right hand ``reach`` m in front of the torso."""
    joints = {"torso": TORSO, "head": TORSO + (0.0, -0.5, 0.0), "neck": TORSO + (0.0, -0.3, 0.0)}
    for side, sx, r in (("right", -1.0, reach), ("left", 1.0, 0.1)):
        shoulder = TORSO + (sx * 0.18, -0.27, 0.0)
        hand = TORSO + (sx * 0.1, -0.15 if (side == "right") == right_up else 0.25, -r)
        joints[f"{side}_shoulder"], joints[f"{side}_hand"] = shoulder, hand
        joints[f"{side}_elbow"] = (shoulder + hand) / 2 + (0.0, 0.05, 0.0)
    return Skeleton(joints=joints, stamp=stamp, user_id=1)


def hand_of(skeleton: Skeleton, side: str = "right") -> HandSelection:
    return HandSelection(side, skeleton.joints[f"{side}_hand"], skeleton.joints[f"{side}_elbow"],  # type: ignore[arg-type]
                         skeleton.joints[f"{side}_shoulder"], skeleton.joints["torso"])


# --- plumbing ---------------------------------------------------------------------------------------------------


@pytest.fixture
def ctx(ocular_clock, ocular_store):
    return OcularContext(config=OcularConfig(), clock=ocular_clock, store=ocular_store,
                         source=LatestFrameSource(), namespace=NS)


class Board:
    """The test's view of the blackboard under the test namespace: write anything, read anything."""

    def __init__(self) -> None:
        self.client = py_trees.blackboard.Client(name="test", namespace=NS)

    def _register(self, key: str) -> None:
        if not self.client.is_registered(key):
            self.client.register_key(key, access=Access.WRITE)

    def put(self, **values) -> None:
        for key, value in values.items():
            self._register(key)
            self.client.set(key, value)

    def value(self, key: str):
        self._register(key)
        return self.client.get(key) if self.client.exists(key) else None


@pytest.fixture
def bb() -> Board:
    return Board()


def tick(node: py_trees.behaviour.Behaviour) -> Status:
    node.tick_once()
    return node.status


# --- every behaviour: bad input is a FAILURE with a reason, never an exception ------------------------------------


def test_the_ocular_types_are_registered():
    names = registry.names()
    assert set(OCULAR_TYPES) <= set(names), sorted(set(OCULAR_TYPES) - set(names))
    assert registry.load_errors() == {} or not has_perception()


class Garbage:
    """Stands for anything a broken producer could put on the blackboard."""

    held = "recognise"  # even a duck-typed look-alike must not be trusted
    stamp = 0.0
    valid = True

    def __repr__(self) -> str:
        return "<garbage>"


@pytest.mark.parametrize("type_name", OCULAR_TYPES)
@pytest.mark.parametrize("value", [None, Garbage(), 42, "text", np.zeros(3)], ids=["none", "obj", "int", "str", "arr"])
def test_every_behaviour_fails_with_a_reason_on_bad_input(type_name, value, ctx, bb):
    if type_name in ("Descriptors2D", "Descriptors3D", "LearningCycle", "Recognise") and not has_perception():
        pytest.skip("needs ocular_skill.perception.pipeline")
    ctx.source = type("BadSource", (), {"latest": lambda self: value})()
    node = registry.get(type_name).create(type_name, ctx)
    node.setup()
    bb.put(**{node.key_names[k]: value for k, access in node.KEYS.items()})
    ctx.clock.set(1.0)
    assert tick(node) == Status.FAILURE
    assert node.feedback_message
    assert tick(node) == Status.FAILURE  # and again: no state left broken


class Boom(OcularBehaviour):
    """A behaviour with a programming error in its step."""

    def step(self):
        raise ZeroDivisionError("bad frame")


def test_exceptions_inside_a_step_become_failure_in_production(ctx):
    with strict_mode(False):
        node = Boom(context=ctx)
        assert tick(node) == Status.FAILURE and node.feedback_message == "ZeroDivisionError: bad frame"


def test_an_exception_on_every_tick_logs_once_per_period_with_the_count(ctx, capsys, monkeypatch):
    """Production: a behaviour raising on every tick logged 30 lines a second; now the first, then one line per
    EXCEPTION_LOG_PERIOD saying how many were raised since (every one is still counted)."""
    import ocular_skill.behaviours.base as base

    now = [100.0]
    monkeypatch.setattr(base.time, "monotonic", lambda: now[0])
    with strict_mode(False):
        node = Boom(name="Roi2D", context=ctx)
        for _ in range(30):
            tick(node)
            now[0] += 1 / 30
        first = capsys.readouterr()
        now[0] += base.EXCEPTION_LOG_PERIOD
        tick(node)
        later = capsys.readouterr()
    lines = (first.out + first.err).count("ZeroDivisionError: bad frame")
    assert lines == 1 and node.exceptions == 31
    assert "Roi2D: ZeroDivisionError: bad frame (30 raised since the last such line)" in later.out + later.err


def test_strict_mode_re_raises_programming_errors_but_not_expected_failures(ctx, bb, monkeypatch):
    assert is_strict()  # the ocular_skill pytest plugin turns it on for the run (OCULAR_STRICT=1)
    with pytest.raises(ZeroDivisionError, match="bad frame"):
        tick(Boom(name="strict", context=ctx))

    class Picky(OcularBehaviour):
        KEYS = {"frame": "r"}

        def step(self):
            self.require("frame", RGBDFrame)
            return self.succeed()

    node = Picky(context=ctx)
    assert tick(node) == Status.FAILURE and node.feedback_message == "no frame"
    bb.put(frame=42)
    assert tick(node) == Status.FAILURE and node.feedback_message == "frame is an int, not an RGBDFrame"
    with strict_mode(False):
        monkeypatch.setenv(STRICT_ENV, "1")
        assert not is_strict()  # an explicit choice wins over the environment
    monkeypatch.setenv(STRICT_ENV, "0")
    set_strict(None)
    assert not is_strict()


def test_outputs_cleared_on_failure_are_none_after_every_kind_of_failed_tick(ctx, bb):
    """CLEARED_ON_FAILURE: a FAILURE, an exception (production and strict) and a tick before setup() leave None
    under the declared keys, never the last successful tick's value; other written keys keep theirs."""

    class Cutter(OcularBehaviour):
        NEEDS_SETUP = True
        KEYS = {"cut": "w", "count": "w", "how": "r"}
        CLEARED_ON_FAILURE = ("cut",)

        def step(self):
            self.write("count", 7)
            how = self.read("how")
            if how == "fail":
                return self.fail("no cut")
            if how == "raise":
                raise ZeroDivisionError("bad cut")
            if how == "interrupt":
                raise KeyboardInterrupt  # Ctrl-C mid-step
            if how == "require":
                self.require("how", int)
            self.write("cut", "the cut")
            return self.succeed()

    node = Cutter(context=ctx)
    bb.put(cut="stale")
    assert tick(node) == Status.FAILURE and node.feedback_message == NOT_SET_UP and bb.value("cut") is None
    node.setup()
    for how in ("fail", "require", "raise"):
        bb.put(how="ok")
        assert tick(node) == Status.SUCCESS and bb.value("cut") == "the cut"
        bb.put(how=how)
        with strict_mode(False):
            assert tick(node) == Status.FAILURE, how
        assert bb.value("cut") is None and bb.value("count") == 7, how
    bb.put(how="ok")
    tick(node)
    bb.put(how="raise")
    with pytest.raises(ZeroDivisionError):
        tick(node)  # strict: propagates, but clears first
    assert bb.value("cut") is None
    bb.put(how="ok")
    tick(node)
    bb.put(how="interrupt")
    with pytest.raises(KeyboardInterrupt):
        tick(node)  # Ctrl-C mid-step: gone too, and the cut with it
    assert bb.value("cut") is None


def test_a_behaviour_built_without_the_registry_refuses_a_cleared_key_it_does_not_write(ctx):
    """Checked when the behaviour is built, not on its first failing tick (which would raise out of the tree)."""
    for cleared, message in ((("inp",), "names 'inp', which its KEYS do not declare written"),
                             (("nowhere",), "names 'nowhere'"), ("out", "must be a tuple of keys, got the string")):
        bad = type("Bad", (OcularBehaviour,), {"KEYS": {"inp": "r", "out": "w"}, "CLEARED_ON_FAILURE": cleared,
                                               "step": lambda self: self.fail("never")})
        with pytest.raises(ValueError, match=f"Bad.CLEARED_ON_FAILURE {message}"):
            bad(context=ctx)


def test_typed_reads_name_the_key_and_both_types(ctx, bb):
    class Reader(OcularBehaviour):
        KEYS = {"t": "r"}

        def step(self):
            return Status.SUCCESS

    node = Reader(context=ctx)
    assert node.read_as("t", float) is None  # never written
    bb.put(t=3)
    value = node.read_as("t", float)
    assert value == 3.0 and isinstance(value, float)  # an int where a float is asked for, as in typing
    for bad, message in ((True, "t is a bool, not a float"), ("3", "t is a str, not a float"),
                         (np.zeros(2), "t is an ndarray, not a float")):
        bb.put(t=bad)
        with pytest.raises(BehaviourFailure, match=f"^{message}$"):
            node.read_as("t", float)
    bb.put(t=None)
    with pytest.raises(BehaviourFailure, match=r"^no t$"):
        node.require("t", float)
    with pytest.raises(BehaviourFailure, match=r"^nothing yet$"):
        node.require("t", float, "nothing yet")


def test_state_is_reset_at_setup_and_setup_is_needed_where_declared(ctx):
    class Counter(OcularBehaviour):
        NEEDS_SETUP = True

        def prepare(self, **kwargs):
            self.prepared = getattr(self, "prepared", 0) + 1

        def reset(self):
            self.count = 0

        def step(self):
            self.count += 1
            return self.succeed(f"{self.count} (prepared {self.prepared}x)")

    node = Counter(context=ctx)
    assert node.count == 0 and not node.is_set_up
    assert tick(node) == Status.FAILURE and node.feedback_message == NOT_SET_UP and node.count == 0
    node.setup()
    assert tick(node) == Status.SUCCESS and tick(node) == Status.SUCCESS and node.count == 2
    node.setup()
    assert node.count == 0 and tick(node) == Status.SUCCESS and node.feedback_message == "1 (prepared 2x)"


# --- FrameIntake ----------------------------------------------------------------------------------------------------


def test_intake_copies_fresh_data_and_clears_it_on_failure(ctx, bb):
    node = FrameIntake(context=ctx)
    node.setup()
    assert tick(node) == Status.FAILURE and node.feedback_message == "no frame received yet"
    frame, skel = scene(hand_of(person(0.3)).hand, 1.0), person(0.3, 1.0)
    ctx.source.set(frame, skel)
    ctx.clock.set(1.2)
    assert tick(node) == Status.SUCCESS and bb.value("frame") is frame and bb.value("skeleton") is skel
    ctx.clock.set(1.6)
    assert tick(node) == Status.FAILURE and "stale: 0.60 s old" in node.feedback_message
    assert bb.value("frame") is None and bb.value("skeleton") is None
    ctx.source.set(dataclasses.replace(frame, stamp=1.6), "not a skeleton")
    assert tick(node) == Status.FAILURE and "not a Skeleton" in node.feedback_message
    with pytest.raises(RuntimeError, match="no frame source"):
        FrameIntake(name="nosrc", context=OcularContext(namespace="/other")).setup()


# --- Gesture --------------------------------------------------------------------------------------------------------


def test_gesture_holds_through_a_gap_and_writes_the_held_hand(ctx, bb):
    ctx.config = OcularConfig(gesture=GestureConfig(debounce_frames=3))
    node = Gesture(context=ctx)
    node.setup()
    statuses = []
    for i in range(3):
        bb.put(skeleton=person(0.7, i / 30))
        statuses.append(tick(node))
    assert statuses == [Status.FAILURE, Status.FAILURE, Status.SUCCESS]  # debounced from "none"
    state: GestureState = bb.value("gesture")
    assert state.held == "learn" and state.changed and bb.value("hand").side == "right"
    assert np.allclose(bb.value("hand").hand, person(0.7).joints["right_hand"])
    bb.put(skeleton=None)  # the tracker drops one frame: still learning, no hand this frame
    assert tick(node) == Status.SUCCESS and bb.value("hand") is None and bb.value("gesture").held == "learn"
    bb.put(skeleton=person(0.7, right_up=False))  # the left hand is now higher: the held (right) one stays
    assert tick(node) == Status.SUCCESS and bb.value("hand").side == "right"
    for _ in range(3):
        bb.put(skeleton=None)
        status = tick(node)
    assert status == Status.FAILURE and bb.value("gesture").held == "none" and "no skeleton" in node.feedback_message


def test_a_single_frame_spike_never_starts_a_learning_cycle(ctx, bb):
    if not has_perception():
        pytest.skip("needs ocular_skill.perception.pipeline")
    from ocular_skill.behaviours.learning import LearningCycle

    gesture, learning = Gesture(context=ctx), LearningCycle(context=ctx)
    gesture.setup()
    learning.setup()
    seen = []
    for i in range(40):
        spike = i in (10, 20, 21)  # single-frame (and two-frame) glitches of the hand towards the camera
        t = i / 30
        ctx.clock.set(t)
        bb.put(skeleton=person(0.75 if spike else 0.25, t))
        tick(gesture)
        seen.append(bb.value("gesture").held)
        assert tick(learning) == Status.FAILURE and learning.feedback_message == "idle"
    assert set(seen[10:]) == {"recognise"} and not [e for e in ctx.events if e[1] == "learn_started"]
    for i in range(40, 50):  # a real stretch (held for the debounce) does start one
        t = i / 30
        ctx.clock.set(t)
        bb.put(skeleton=person(0.75, t))
        tick(gesture)
        tick(learning)
    assert [e[2]["name"] for e in ctx.events if e[1] == "learn_started"] == ["object_1"]


# --- Roi3D / Roi2D --------------------------------------------------------------------------------------------------


def test_roi_behaviours_cut_the_box_and_crop_and_clear_them_on_failure(ctx, bb):
    r3, r2 = Roi3D(context=ctx), Roi2D(context=ctx)
    skel = person(0.3)
    hand = hand_of(skel)
    frame = scene(hand.hand, 2.0)
    bb.put(frame=frame, hand=hand)
    assert tick(r3) == Status.SUCCESS
    roi = bb.value("roi_3d")
    assert roi.valid and roi.stamp == 2.0 and not roi.has_crop and roi.n_points_raw > 100
    assert tick(r2) == Status.SUCCESS
    crop = bb.value("roi_2d")
    assert crop.has_crop and min(crop.crop.shape[:2]) >= ctx.config.roi.crop_min_side and crop.mask.any()
    assert np.array_equal(crop.points, roi.points)
    # the same frame through extract_roi gives the same ROI (the split is a pure refactoring)
    from ocular_skill.perception.roi import extract_roi

    whole = extract_roi(frame, hand.hand, hand.elbow, ctx.config.roi)
    assert np.array_equal(whole.points, crop.points) and np.array_equal(whole.mask, crop.mask)

    bb.put(hand=None)
    assert tick(r3) == Status.FAILURE and r3.feedback_message == "no hand this frame" and bb.value("roi_3d") is None
    assert tick(r2) == Status.FAILURE and bb.value("roi_2d") is None
    far = dataclasses.replace(hand, hand=np.array([5.0, 0.0, 1.0]))
    bb.put(hand=far)
    assert tick(r3) == Status.FAILURE and r3.feedback_message == "box outside image"
    bb.put(roi_3d=roi, frame=dataclasses.replace(frame, stamp=2.1))  # an ROI of another frame is not used
    assert tick(r2) == Status.FAILURE and "not this one" in r2.feedback_message and bb.value("roi_2d") is None


# --- Descriptors ----------------------------------------------------------------------------------------------------


@needs_perception
@pytest.mark.parametrize("next_tick", [False, True], ids=["same_tick", "match_next_tick"])
def test_descriptors_2d_and_rate_limited_3d(ctx, bb, next_tick):
    from ocular_skill.behaviours.descriptors import Descriptors2D, Descriptors3D

    d2, d3 = Descriptors2D(context=ctx), Descriptors3D(context=ctx, match_next_tick=next_tick)
    assert d3.match_next_tick is next_tick
    d2.setup()
    d3.setup()
    skel = person(0.3)
    hand = hand_of(skel)
    r3, r2 = Roi3D(context=ctx), Roi2D(context=ctx)
    computed, handed = [], []
    for i in range(30):
        t = 1.0 + i / 30
        ctx.clock.set(t)
        bb.put(frame=scene(hand.hand, t), hand=hand)
        assert tick(r3) == Status.SUCCESS and tick(r2) == Status.SUCCESS
        assert tick(d2) == Status.SUCCESS
        f2 = bb.value("features_2d")
        assert f2.stamp == t and len(f2.orb) > 10 and f2.colour.sum() == pytest.approx(1.0, abs=1e-4)
        before = bb.value("features_3d")
        assert tick(d3) == Status.SUCCESS
        f3 = bb.value("features_3d")
        if "descriptors of" in d3.feedback_message:
            computed.append(t)
        if f3 is not None and f3 is not before:
            handed.append((t, f3.stamp))
            assert f3.shape.shape[0] > 0 and f3.kind == ctx.config.shape.descriptor
        elif f3 is not None:
            assert f3.stamp < t  # the previous features, their stamp says how old
    assert computed == pytest.approx([1.0 + i / 15 for i in range(15)], abs=1e-9)  # 15 Hz of 30 Hz: every other
    if next_tick:  # each tick's descriptors reach the blackboard on the next tick, with their own frame's stamp
        assert [s for _, s in handed] == pytest.approx(computed[:len(handed)]) and len(handed) == 15
        assert all(t == pytest.approx(s + 1 / 30) for t, s in handed)
    else:
        assert handed == [(t, t) for t in computed]
    slow = Descriptors3D(name="slow", context=ctx, rate_hz=5)
    assert slow.rate_hz == 5.0 and slow.match_next_tick is ctx.config.shape.match_next_tick
    with pytest.raises(ValueError, match="rate_hz"):
        Descriptors3D(name="bad", context=ctx, rate_hz=0)
    bb.put(roi_3d=None)
    assert tick(d3) == Status.FAILURE and bb.value("features_3d") is None


@needs_perception
def test_descriptors_3d_handed_over_next_tick_never_describe_on_a_hand_over_tick(ctx, bb):
    from ocular_skill.behaviours.descriptors import Descriptors3D

    d3 = Descriptors3D(context=ctx, rate_hz=30, match_next_tick=True)  # a slot on every tick
    d3.setup()
    hand = hand_of(person(0.3))
    r3 = Roi3D(context=ctx)
    log = []
    for i in range(8):
        t = 1.0 + i / 30
        ctx.clock.set(t)
        bb.put(frame=scene(hand.hand, t), hand=hand)
        assert tick(r3) == Status.SUCCESS and tick(d3) == Status.SUCCESS
        f3 = bb.value("features_3d")
        log.append(("computed" if "descriptors of" in d3.feedback_message else "handed", f3 and f3.stamp))
    # the ticks alternate: no tick both computes descriptors and hands the last ones over to matching
    assert [what for what, _ in log] == ["computed", "handed"] * 4
    assert [s for what, s in log if what == "handed"] == pytest.approx([1.0 + i / 15 for i in range(4)])
    # descriptors not yet handed over are dropped when the ROI fails or learning starts: no stale frame later
    ctx.clock.set(2.0)
    bb.put(frame=scene(hand.hand, 2.0), hand=hand)
    assert tick(r3) == Status.SUCCESS and tick(d3) == Status.SUCCESS and "next tick" in d3.feedback_message
    bb.put(roi_3d=None)
    assert tick(d3) == Status.FAILURE and bb.value("features_3d") is None
    ctx.clock.set(2.1)
    bb.put(frame=scene(hand.hand, 2.1), hand=hand)
    assert tick(r3) == Status.SUCCESS and tick(d3) == Status.SUCCESS
    assert "next tick" in d3.feedback_message and bb.value("features_3d") is None  # computed, not handed yet


RECOGNISE = GestureState("recognise", "recognise", "right", 0.2, 0.5, "", False)
LEARN = GestureState("learn", "learn", "right", 0.7, 0.5, "", False)


def interleaved_ticks(ctx, bb, n: int, *, with_3d: bool = True, start: float = 1.0) -> list[dict]:
    """``n`` recognising ticks at 30 Hz of ROI -> Descriptors2D (-> Descriptors3D, handing over next tick): per
    tick the 2D features, the 3D features on the blackboard, whether 3D was computed, and the tick's ROI crop."""
    from ocular_skill.behaviours.descriptors import Descriptors2D, Descriptors3D

    d2, d3 = Descriptors2D(context=ctx), Descriptors3D(context=ctx, match_next_tick=True)
    bb.put(shape_due=99.0)  # a tree ticked before this one left its schedule on the (process-global) blackboard
    d2.setup()
    d3.setup()
    assert bb.value("shape_due") == -math.inf  # setup starts the schedule afresh: a slot due now
    if not with_3d:
        bb.put(shape_due=None)
    r3, r2 = Roi3D(context=ctx), Roi2D(context=ctx)
    hand = hand_of(person(0.3))
    log = []
    for i in range(n):
        t = start + i / 30
        ctx.clock.set(t)
        bb.put(frame=scene(hand.hand, t), hand=hand, gesture=RECOGNISE)
        assert tick(r3) == Status.SUCCESS and tick(r2) == Status.SUCCESS and tick(d2) == Status.SUCCESS
        computed = False
        if with_3d:
            assert tick(d3) == Status.SUCCESS
            computed = "descriptors of" in d3.feedback_message and "next tick" in d3.feedback_message
        log.append({"t": t, "f2": bb.value("features_2d"), "f3": bb.value("features_3d"), "computed": computed,
                    "roi": bb.value("roi_2d"), "d2": d2})
    return log


@needs_perception
def test_interleaving_computes_orb_with_3d_and_hands_both_over_on_the_next_tick(ctx, bb):
    from ocular_skill.perception.pipeline import describe_orb

    assert ctx.config.shape.interleave  # the default
    log = interleaved_ticks(ctx, bb, 8)
    assert [e["computed"] for e in log] == [True, False] * 4  # 3D at 15 Hz of 30: every other tick
    for before, e in itertools.pairwise(log):
        f2 = e["f2"]
        assert f2.stamp == e["t"] and f2.colour.sum() == pytest.approx(1.0, abs=1e-4)  # colour: every frame
        if e["computed"]:  # ORB is computed now, of this frame, and held: none on the blackboard
            assert f2.orb is None and f2.orb_frame == e["t"]
        else:  # the frame before's ORB and 3D descriptors both arrive now, for matching on this tick
            assert f2.orb is not None and f2.orb_stamp == before["t"] and f2.orb_frame == before["t"]
            assert e["f3"].stamp == before["t"]
            expected = describe_orb(before["roi"], ctx.config)
            assert np.array_equal(f2.orb.descriptors, expected.descriptors) and len(f2.orb) > 10
            assert np.array_equal(f2.orb.keypoints, expected.keypoints)
    assert log[0]["f2"].orb is None  # the first tick is a 3D slot too


@needs_perception
def test_interleaving_drops_held_orb_on_failure_or_learn_and_needs_3d_after_it(ctx, bb):
    log = interleaved_ticks(ctx, bb, 1)
    d2 = log[0]["d2"]
    assert log[0]["f2"].orb is None and "handed over next tick" in d2.feedback_message
    bb.put(roi_2d=None)  # the ROI fails on the next tick: the held ORB features go with it
    assert tick(d2) == Status.FAILURE and bb.value("features_2d") is None
    bb.put(roi_2d=log[0]["roi"], shape_due=math.inf)  # usable again, no 3D slot due: ORB of this frame, at once
    assert tick(d2) == Status.SUCCESS
    f2 = bb.value("features_2d")
    assert f2.orb is not None and f2.orb_stamp is None and f2.orb_frame == f2.stamp
    bb.put(shape_due=-math.inf)  # a slot: held again, then LEARN (no view possible) drops it
    assert tick(d2) == Status.SUCCESS and bb.value("features_2d").orb is None
    bb.put(gesture=LEARN, learning=None)
    ctx.clock.set(5.0)
    assert tick(d2) == Status.SUCCESS  # LEARN starts: a view is possible, ORB of this frame
    bb.put(gesture=RECOGNISE, shape_due=math.inf)
    assert tick(d2) == Status.SUCCESS and bb.value("features_2d").orb_stamp is None


@needs_perception
@pytest.mark.parametrize("setting", ["off", "no_3d"])
def test_without_interleaving_or_3d_every_tick_has_its_own_orb(ctx, bb, setting):
    if setting == "off":
        ctx.config = dataclasses.replace(ctx.config, shape=dataclasses.replace(ctx.config.shape, interleave=False))
    log = interleaved_ticks(ctx, bb, 4, with_3d=setting == "off", start=2.0)
    for e in log:
        assert e["f2"].orb is not None and e["f2"].orb_stamp is None and e["f2"].stamp == e["t"]


@needs_perception
def test_descriptor_behaviours_need_setup(ctx, bb):
    from ocular_skill.behaviours.descriptors import Descriptors2D

    node = Descriptors2D(context=ctx)
    assert tick(node) == Status.FAILURE and "setup()" in node.feedback_message


# --- Vote -----------------------------------------------------------------------------------------------------------


def stamped(cue: str, label: str, stamp: float) -> Ranking:
    from ocular_skill.behaviours.recognition import StampedRanking

    return StampedRanking(cue, label, ((label, 0.9),), stamp)


def test_vote_adds_each_prediction_once_and_resets_per_session(ctx, bb):
    ctx.config = OcularConfig(vote=VoteConfig(min_frames=3, fusion="labels"))  # confidence: label shares
    node = Vote(context=ctx)
    bb.put(session_start=0.0)
    assert tick(node) == Status.FAILURE and node.feedback_message == "no predictions yet"
    bb.put(prediction_orb=stamped("orb", "cup", 0.1), prediction_colour=stamped("colour", "cup", 0.1))
    assert tick(node) == Status.SUCCESS and tick(node) == Status.SUCCESS  # same predictions ticked twice
    assert len(node.vote) == 2 and bb.value("decision").is_unknown  # 2 < min_frames
    bb.put(prediction_shape=stamped("shape", "cup", 0.1))
    assert tick(node) == Status.SUCCESS
    decision: Decision = bb.value("decision")
    assert decision.label == "cup" and decision.confidence == pytest.approx(1.0) and decision.n_frames == 3
    bb.put(session_start=5.0, prediction_orb=None, prediction_colour=None, prediction_shape=None)
    assert tick(node) == Status.FAILURE and len(node.vote) == 0 and bb.value("decision") is None
    bb.put(prediction_orb=Ranking("orb", "cup"))  # a Ranking without a stamp cannot be taken once
    assert tick(node) == Status.FAILURE and "no stamp" in node.feedback_message


def test_vote_uses_texture_only_when_adaptive(ctx, bb):
    ctx.config = OcularConfig(vote=VoteConfig(min_frames=1, adaptive=True, min_margin=0.0, min_confidence=0.0))
    node = Vote(context=ctx)
    bb.put(session_start=0.0, texture={"cup": 0.0, "box": 500.0},
           prediction_orb=stamped("orb", "cup", 1.0), prediction_shape=stamped("shape", "box", 1.0))
    assert tick(node) == Status.SUCCESS
    # cup has no texture: ORB's vote for it weighs nothing, box wins on shape
    assert bb.value("decision").label == "box"
    ctx.config = OcularConfig(vote=VoteConfig(min_frames=1, adaptive=False, min_margin=0.0, min_confidence=0.0))
    plain = Vote(name="plain", context=ctx)
    assert tick(plain) == Status.SUCCESS and bb.value("decision").label == "cup"  # 0.6 vs 0.4


# --- PublishResult --------------------------------------------------------------------------------------------------


def decided(label: str, confidence: float) -> Decision:
    if label == UNKNOWN:
        return Decision.unknown("test")
    return Decision(label, confidence, {label: confidence}, {}, 10, "test", 0.0)


def test_publish_once_per_period_and_early_when_decisive(ctx, bb):
    ctx.config = OcularConfig(recognition=RecognitionConfig(publish_period=1.0, decisive_confidence=0.8))
    published = []
    ctx.publish = published.append
    node = PublishResult(context=ctx)
    node.setup()
    bb.put(session_start=10.0)
    ctx.clock.set(10.0)
    assert tick(node) == Status.FAILURE and node.feedback_message == "no decision yet"
    plan = {10.0: decided(UNKNOWN, 0.0), 10.3: decided("cup", 0.6), 10.5: decided("cup", 0.9),
            11.2: decided("cup", 0.95), 11.9: decided("box", 0.85), 12.5: decided("box", 0.5)}
    decision = None
    for i in range(int(10.0 * 30), int(14.0 * 30)):
        t = i / 30
        decision = plan.get(round(t, 1), decision) if round(t, 3) == round(t, 1) else decision
        ctx.clock.set(t)
        bb.put(decision=decision)
        assert tick(node) == Status.SUCCESS
    answers = [(round(t, 3), d["name"], d["trigger"]) for t, kind, d in ctx.events if kind == "answer"]
    assert answers == [
        (10.5, "cup", "early"),  # decisive before the first period ended
        (11.5, "cup", "period"),  # then once a period after the last answer
        (11.9, "box", "early"),  # a new decisive label at once
        (12.9, "box", "period"),
        (13.9, "box", "period"),
    ]
    assert [d.label for d in published] == [a[1] for a in answers]
    result: PublishedResult = bb.value("result")
    assert (result.label, result.trigger, round(result.time, 3)) == ("box", "period", 13.9)


def test_publish_unknown_periodically_and_restart_with_a_new_session(ctx, bb):
    ctx.config = OcularConfig(recognition=RecognitionConfig(publish_period=1.0))
    node = PublishResult(context=ctx)
    bb.put(session_start=0.0, decision=decided(UNKNOWN, 0.0))
    times = []
    for i in range(0, 75):
        t = i / 30
        ctx.clock.set(t)
        if i == 45:
            bb.put(session_start=t, decision=decided("cup", 0.9))
        tick(node)
    for t, kind, d in ctx.events:
        if kind == "answer":
            times.append((round(t, 3), d["name"]))
    # unknown at 1.0 s; the new session at 1.5 s publishes its decisive answer at once
    assert times == [(1.0, UNKNOWN), (1.5, "cup")]
    assert all(isinstance(d["confidence"], float) for _, k, d in ctx.events if k == "answer")


def test_publish_rejects_an_impossible_schedule(ctx):
    for i, bad in enumerate(({"publish_period": 0.0}, {"decisive_confidence": 1.5})):
        with pytest.raises(ValueError, match="recognition"):  # from the config section or from the behaviour
            ctx.config = OcularConfig(recognition=RecognitionConfig(**bad))
            PublishResult(name=f"bad{i}", context=ctx)


def test_publish_hook_failure_is_retried(ctx, bb):
    calls = []

    def flaky(decision):
        calls.append(decision.label)
        if len(calls) == 1:
            raise ConnectionError("publisher down")

    ctx.publish = flaky
    node = PublishResult(context=ctx)
    bb.put(session_start=0.0, decision=decided("cup", 0.9))
    assert tick(node) == Status.FAILURE and "publisher down" in node.feedback_message
    assert tick(node) == Status.SUCCESS and calls == ["cup", "cup"]
    assert [d["name"] for _, k, d in ctx.events if k == "answer"] == ["cup"]


# --- Recognise ------------------------------------------------------------------------------------------------------


@needs_perception
def test_recognise_needs_the_recognise_gesture_and_fresh_features(ctx, bb):
    from ocular_skill.behaviours.recognition import Recognise

    node = Recognise(context=ctx)
    assert tick(node) == Status.FAILURE and "setup()" in node.feedback_message
    node.setup()
    learn, rec = LEARN, RECOGNISE
    bb.put(gesture=learn)
    assert tick(node) == Status.FAILURE and "held gesture is learn" in node.feedback_message
    frame = scene(hand_of(person(0.3)).hand, 3.0)
    bb.put(gesture=rec, frame=frame, features_2d=None)
    ctx.clock.set(3.0)
    assert tick(node) == Status.FAILURE and node.feedback_message == "no 2D descriptors for this frame"
    assert bb.value("session_start") == 3.0 and bb.value("texture") == {}
    with pytest.raises(ValueError, match="max_gap"):
        Recognise(name="bad", context=ctx, max_gap=-1.0)
    assert math.isfinite(node.params["max_gap"])


@needs_perception
def test_recognise_ranks_handed_over_orb_once_with_its_own_frames_stamp(ctx, bb):
    from ocular_skill.behaviours.recognition import Recognise
    from ocular_skill.perception.features2d import OrbFeatures
    from ocular_skill.perception.pipeline import Features2D

    node = Recognise(context=ctx)
    node.setup()
    rng = np.random.default_rng(0)
    orb = OrbFeatures(rng.random((40, 2), dtype=np.float32), rng.integers(0, 256, (40, 32), dtype=np.uint8))
    colour = np.full(128, 1 / 128, np.float32)
    hand = hand_of(person(0.3)).hand
    seen, ranked = [], []
    # (tick stamp, the ORB features' frame or None for none): the ORB of the frame before the session's first
    # frame is not used; the next arrives a tick late with its own frame's stamp; the same ORB frame is ranked once
    for t, orb_frame in ((3.0, 2.9), (3.1, None), (3.2, 3.1), (3.3, 3.1), (3.4, 3.4)):
        ctx.clock.set(t)
        f2d = Features2D(None if orb_frame is None else orb, colour, t, None if orb_frame == t else orb_frame)
        bb.put(gesture=RECOGNISE, frame=scene(hand, t), features_2d=f2d, features_3d=None)
        assert tick(node) == Status.SUCCESS
        p_orb, p_colour = bb.value("prediction_orb"), bb.value("prediction_colour")
        assert p_colour.stamp == t
        seen.append(None if p_orb is None else p_orb.stamp)
        ranked.append("orb " in node.feedback_message)
    assert seen == [None, None, 3.1, 3.1, 3.4] and ranked == [False, False, True, False, True]
