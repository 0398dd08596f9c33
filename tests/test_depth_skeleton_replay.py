"""Skeleton sources through the tree every runner shares (FrameIntake's SkeletonSelector): the synthetic session with
its skeleton withheld learns in every learn interval and nowhere else; two people or a person partly out of frame
start no learning and say why; ``ocular replay`` / ``ocular demo --skeleton`` say which source ran."""

from __future__ import annotations

import contextlib
import io
import re

import numpy as np
import py_trees
import pytest

from ocular_skill.behaviours.intake import FrameIntake, skeleton_origins
from ocular_skill.cli import main
from ocular_skill.config import OcularConfig, SkeletonConfig
from ocular_skill.events import EventKind
from ocular_skill.session import SessionFrame, learning_matched
from ocular_skill.sources import LatestFrameSource, SkeletonSelector, with_skeleton_source
from ocular_skill.testing import replay
from ocular_skill.testing.sessions import small_session
from ocular_skill.types import Skeleton

TOLERANCE = 0.5  # seconds: a learning cycle starts this close to its learn interval's start (issue 9)


def withheld(frames):
    """The frames without the tracker's skeleton (what a camera without body tracking gives)."""
    return [SessionFrame(item.frame, None, item.truth) for item in frames]


def config_for(session, source: str) -> OcularConfig:
    return learning_matched(OcularConfig(skeleton=SkeletonConfig(source=source)), session.views,
                            session.view_interval)


def choices_while(session, frames, source: str):
    """Replay ``frames`` with ``source``; the result and every tick's SkeletonChoice."""
    seen = []

    def on_step(_info) -> None:
        seen.append(py_trees.blackboard.Blackboard.get("/ocular/skeleton_choice"))

    result = replay(frames, config=config_for(session, source), labels=list(session.object_names), on_step=on_step)
    return result, seen


def test_the_session_without_its_skeleton_learns_in_every_learn_interval_and_nowhere_else(ocular_session):
    result, choices = choices_while(ocular_session, withheld(ocular_session.frames()), "depth")
    learn = [iv for iv in ocular_session.intervals if iv.gesture == "learn"]
    started = [e.t for e in result.of_kind(EventKind.LEARN_STARTED)]
    assert learn and len(started) == len(learn)
    for iv, t in zip(learn, started, strict=True):
        assert abs(t - iv.start) <= TOLERANCE, (t, iv)
    for t in started:
        assert any(iv.start - TOLERANCE <= t < iv.end for iv in learn), t
    assert result.learned == ["red_box"] and not result.of_kind(EventKind.LEARN_ABORTED)
    # the skeleton came from depth on every frame the person held a gesture, and on all but a few others (the
    # arm swinging up may hide the head's outline for a frame)
    source, counts = skeleton_origins(result.tree)
    assert source == "depth" and set(counts) <= {"depth", "none"} and counts["none"] <= 0.01 * len(choices)
    held = [c for c, item in zip(choices, ocular_session.frames(), strict=True)
            if item.truth.gesture in ("learn", "recognise")]
    assert held and all(c.origin == "depth" and c.reason.startswith("from depth: person at") for c in held)
    # the recognition after learning works on the depth hand too: the box, shown again, is named
    shown = next(iv for iv in ocular_session.intervals
                 if iv.gesture == "recognise" and iv.object == "red_box" and iv.start > result.learned_at("red_box"))
    answer = result.first_answer("red_box", after=shown.start)
    assert answer is not None and answer.t - shown.start < 2.0
    # and the hand the views were cut around is the session's true hand, within 5 cm, on every captured frame
    stamps = np.array([item.frame.stamp for item in ocular_session.frames()])
    captured = result.of_kind(EventKind.VIEW_CAPTURED)
    assert len(captured) == ocular_session.views
    for event in captured:
        i = int(np.argmin(np.abs(stamps - event.data["stamp"])))
        hand = choices[i].skeleton.get("right_hand", 0.5)
        assert np.linalg.norm(hand - ocular_session.session.true_joints(i)["right_hand"]) < 0.05


def test_auto_takes_the_tracker_when_it_is_fresh_and_depth_when_it_is_not(ocular_session):
    frames = list(ocular_session.frames())[:60]  # the first 2 s: untracked for 1 s, then tracked
    selector = SkeletonSelector(SkeletonConfig(source="auto"), max_skeleton_age=0.5)
    origins = [selector.select(item.frame, item.skeleton).origin for item in frames]
    tracked = [item.skeleton is not None for item in frames]
    assert origins == ["tracker" if t else "depth" for t in tracked] and 0 < sum(tracked) < len(frames)
    stale = Skeleton(dict(frames[-1].skeleton.joints), stamp=frames[-1].frame.stamp - 0.8)
    choice = selector.select(frames[-1].frame, stale)
    assert choice.origin == "depth" and choice.reason.startswith("tracker skeleton dropped: 0.80 s older")
    assert selector.counts == {"tracker": sum(tracked), "depth": len(frames) - sum(tracked) + 1}
    # markers: a stale tracker skeleton is no skeleton (the intake's old rule), and depth is never searched
    markers = SkeletonSelector(SkeletonConfig(), max_skeleton_age=0.5)
    assert markers.finder is None and markers.select(frames[-1].frame, stale).skeleton is None
    # depth: the tracker's skeleton is ignored
    depth = SkeletonSelector(SkeletonConfig(source="depth"), max_skeleton_age=0.5).select(frames[-1].frame,
                                                                                            frames[-1].skeleton)
    assert depth.origin == "depth" and depth.skeleton is not frames[-1].skeleton


def first_learning(**session_args):
    """The small session with ``session_args`` up to 1 s after its first learn interval, skeleton withheld."""
    session = small_session(**session_args)
    end = next(iv.end for iv in session.intervals if iv.gesture == "learn") + 1.0
    return session, [SessionFrame(session.frame(i).frame, None, session.truth(i))
                     for i in range(int(end * session.fps))]


@pytest.mark.parametrize(("session_args", "why"), [
    ({"bystander": (0.8, 0.0, 0.4)}, " people in range"),  # 2 (a false head on the cabinet behind may add one)
    ({"person_offset": (-0.85, 0.0, 0.0)}, "partly out of frame (touches the left border)"),
], ids=["two people", "partly out of frame"])
def test_weak_evidence_starts_no_learning_and_says_why(session_args, why):
    session, frames = first_learning(**session_args)
    result, choices = choices_while(session, frames, "depth")
    assert result.of_kind(EventKind.LEARN_STARTED) == [] and result.learned == []
    tracked = [c for c, item in zip(choices, frames, strict=True) if item.truth.gesture == "learn"]
    assert tracked and all(why in c.reason for c in tracked), {c.reason for c in tracked}
    assert {r.mode for r in result.timeline.records} <= {"none", "recognise"}


def test_a_tree_parameter_chooses_the_source(ocular_session):
    source = LatestFrameSource()
    from ocular_skill.behaviours.base import OcularContext
    from ocular_skill.clock import ManualClock

    item = next(iter(ocular_session.frames()))
    context = OcularContext(clock=ManualClock(item.frame.stamp), source=source, namespace="/param")
    intake = FrameIntake(context=context, skeleton_source="depth")
    assert intake.selector.source == "depth"
    source.set(item.frame, None)
    intake.tick_once()
    choice = py_trees.blackboard.Blackboard.get("/param/skeleton_choice")
    assert choice.origin == "depth" and intake.feedback_message.startswith("skeleton: from depth: person at")
    assert py_trees.blackboard.Blackboard.get("/param/skeleton") is choice.skeleton
    with pytest.raises(ValueError, match="skeleton_source"):
        FrameIntake(context=context, name="bad", skeleton_source="kinect")
    assert with_skeleton_source(OcularConfig(), None) == OcularConfig()
    assert with_skeleton_source(OcularConfig(), "auto").skeleton.source == "auto"


def test_ocular_replay_and_demo_take_skeleton_and_say_which_source_ran(tmp_path, monkeypatch, ocular_session):
    from ocular_skill.bag.writer import BagWriter

    frames = list(ocular_session.frames())[:45]
    bag = tmp_path / "short.mcap"
    with BagWriter(bag) as writer:
        for item in frames:
            writer.write(item)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["replay", str(bag), "--skeleton", "depth", "--quiet"]) == 0
    assert "Skeleton source depth: depth on 45 frames." in out.getvalue()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["replay", str(bag), "--quiet"]) == 0  # the default: the recorded tracker's
    assert "Skeleton source markers: none on 30 frames, tracker on 15 frames." in out.getvalue()

    class Short:  # the demo's session cut to its first 45 frames (the whole demo is a figure, not a unit test)
        def __init__(self, session):
            self.session = session

        def __getattr__(self, name):
            return getattr(self.session, name)

        def frames(self):
            return iter(frames)

    short = Short(small_session())
    monkeypatch.setattr("ocular_skill.sim.session.generate_session", lambda **kw: short)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["demo", "--skeleton", "depth", "--quiet", "--report", str(tmp_path / "r")]) == 0
    assert "Skeleton source depth: depth on 45 frames." in out.getvalue()


@pytest.mark.slow
def test_ocular_demo_with_the_skeleton_from_depth_recognises_the_session(tmp_path):
    """The issue's bar: ``ocular demo --skeleton depth`` (the whole default session, 3 objects x 5 views, the
    tracker's skeleton withheld) scores fused macro F1 >= 0.85, and says the skeleton came from depth. The one
    expensive test here (the default session is 1956 frames at 640x480: about a minute on one core)."""
    import json

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["demo", "--skeleton", "depth", "--quiet", "--report", str(tmp_path / "report")]) == 0
    text = out.getvalue()
    assert re.search(r"^Skeleton source depth: depth on 19\d\d frames", text, re.M), text
    evaluation = json.loads((tmp_path / "report" / "evaluation.json").read_text())
    assert [o["truth_object"] for o in evaluation["learning"]] == ["red_box", "striped_can", "blue_ball"]
    assert evaluation["systems"]["fused"]["macro_f1"] >= 0.85
