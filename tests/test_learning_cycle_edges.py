"""The learning cycle in the whole skill at its edges (review r20): the arm brought in while a view is due, a tree
set up again mid-cycle, a label whose cycle aborts, the clock jumping back."""

from __future__ import annotations

import py_trees
import pytest

from ocular_skill import create_subtree
from ocular_skill.clock import ManualClock
from ocular_skill.config import IntakeConfig, LearningConfig, OcularConfig, VoteConfig
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from tests.robust_scene import person, scene

pytest.importorskip("ocular_skill.perception.pipeline", reason="perception (match2d/match3d) not available")

RATE = 30.0
LEARN, RECOGNISE = 0.7, 0.25  # the right hand's reach: arm stretched, arm in


class Skill:
    """The whole skill (create_subtree) on a ManualClock, ticked at 30 Hz with the robust scene's card."""

    def __init__(self, store_dir, views: int = 3, interval: float = 0.1, timeout: float = 5.0) -> None:
        self.config = OcularConfig(learning=LearningConfig(views=views, view_interval=interval, timeout=timeout),
                                   intake=IntakeConfig(max_age=0.5), vote=VoteConfig(calibration_background=False))
        self.clock, self.source, self.store = ManualClock(), LatestFrameSource(), ObjectStore(store_dir)
        self.root = create_subtree(config=self.config, store=self.store, clock=self.clock, source=self.source)
        py_trees.trees.setup(self.root)
        self.cycle = next(b for b in self.root.iterate() if b.name == "LearningCycle")
        self.t = 0.0

    def tick(self, reach: float | None, seed: int = 0, dt: float = 1 / RATE) -> None:
        """One tick at ``self.t`` (then ``dt`` later); ``reach`` None: the card alone, nobody tracked."""
        hand = person(reach or RECOGNISE, 0.0).joints["right_hand"]
        self.clock.set(self.t)
        skeleton = person(reach, self.t) if reach is not None else None
        self.source.set(scene(hand, self.t, seed=seed, noise=round(self.t * RATE) + 1), skeleton)
        self.root.tick_once()
        self.t += dt

    def events(self, kind: str) -> list[dict]:
        return [data for _, k, data in self.root.ocular_context.events if k == kind]

    def bb(self, key: str):
        return py_trees.blackboard.Blackboard.storage.get(f"/ocular/{key}")

    def set_bb(self, key: str, value) -> None:
        py_trees.blackboard.Blackboard.storage[f"/ocular/{key}"] = value

    def learn(self, seed: int = 0, ticks: int = 60) -> None:
        """The arm in, then stretched until a cycle ends (committed or aborted)."""
        for _ in range(10):
            self.tick(RECOGNISE, seed)
        ended = len(self.events("learn_finished")) + len(self.events("learn_aborted"))
        for _ in range(ticks):
            self.tick(LEARN, seed)
            if len(self.events("learn_finished")) + len(self.events("learn_aborted")) > ended:
                return


@pytest.fixture
def skill(tmp_path):
    made: list[Skill] = []

    def make(**kwargs) -> Skill:
        made.append(Skill(tmp_path / f"s{len(made)}", **kwargs))
        return made[-1]

    return make


@pytest.mark.parametrize("interval", [0.3, 1 / 3 + 0.01])
def test_arm_brought_in_while_views_are_due_gives_full_2d_of_each_views_own_frame(skill, interval):
    s = skill(views=4, interval=interval, timeout=10.0)
    while not s.events("view_captured"):  # the arm stretched until the first view
        s.tick(LEARN, seed=1)
    orb_frames = []
    for _ in range(90):  # then brought in (held RECOGNISE: Descriptors2D would interleave) until the cycle ends
        n = len(s.events("view_captured"))
        s.tick(RECOGNISE, seed=1)
        if len(s.events("view_captured")) > n:
            f2d = s.bb("features_2d")
            orb_frames.append((f2d.stamp, f2d.orb_frame, f2d.orb is not None))
        if s.events("learn_finished") or s.events("learn_aborted"):
            break
    assert s.cycle.exceptions == 0 and s.events("learn_aborted") == []
    assert [e["views"] for e in s.events("learn_finished")] == [4] and s.store.names() == ["object_1"]
    assert len(orb_frames) == 3 and all(stamp == orb and has for stamp, orb, has in orb_frames), orb_frames


def test_a_cycle_waits_for_orb_features_of_its_frame(skill):
    """LearningCycle alone guards too (a tree of the user's whose 2D step interleaves regardless)."""
    s = skill(views=2, interval=0.1, timeout=10.0)
    while not s.events("view_captured"):
        s.tick(LEARN)
    d2 = next(b for b in s.root.iterate() if b.name == "Descriptors2D")
    real = d2.step

    def interleaved():  # the features of this frame, ORB of none (a 3D slot's tick) or of the frame before
        status = real()
        f2d = s.bb("features_2d")
        if f2d is not None:
            py_trees.blackboard.Blackboard.storage["/ocular/features_2d"] = type(f2d)(
                None if round(s.t * RATE) % 2 else f2d.orb, f2d.colour, f2d.stamp, f2d.stamp - 1 / RATE)
        return status

    d2.step = interleaved  # type: ignore[method-assign]
    for _ in range(10):
        s.tick(LEARN)
    assert s.cycle.exceptions == 0 and len(s.events("view_captured")) == 1
    assert "waiting for ORB features of this frame" in s.cycle.feedback_message
    d2.step = real  # type: ignore[method-assign]
    for _ in range(30):
        s.tick(LEARN)
        if s.events("learn_finished"):
            break
    assert s.store.names() == ["object_1"], s.cycle.feedback_message


def test_an_exception_in_a_capturing_tick_costs_that_tick_not_the_cycle(skill, monkeypatch):
    from ocular_skill.behaviours import base

    s = skill(views=3, interval=0.1, timeout=10.0)
    while not s.events("view_captured"):
        s.tick(LEARN)
    real = type(s.cycle)._try_capture
    calls = {"n": 0}

    def flaky(self, now):
        calls["n"] += 1
        if calls["n"] <= 2:
            raise ZeroDivisionError("a bug")
        return real(self, now)

    monkeypatch.setattr(type(s.cycle), "_try_capture", flaky)
    with base.strict_mode(False):
        for _ in range(40):
            s.tick(LEARN)
            if s.events("learn_finished") or s.events("learn_aborted"):
                break
    assert s.cycle.exceptions == 2 and s.events("learn_aborted") == []
    assert [e["views"] for e in s.events("learn_finished")] == [3] and s.store.names() == ["object_1"]


def test_a_tree_set_up_again_mid_cycle_aborts_it_and_starts_afresh(skill):
    s = skill(views=4, interval=0.2, timeout=10.0)
    for _ in range(12):  # card 1: the cycle starts and takes 2 of 4 views, then the run ends
        s.tick(LEARN, seed=1)
    assert len(s.events("view_captured")) == 2 and s.cycle.core.capturing
    py_trees.trees.setup(s.root)  # a new run (testing.replay(tree=...), a host's re-setup)
    aborted = s.events("learn_aborted")
    assert [(e["name"], e["views"], e["reason"]) for e in aborted] == [
        ("object_1", 2, "the tree was set up again (a new run starts afresh)")]
    assert s.bb("learning") is None and not s.cycle.core.capturing
    s.t += 0.6
    first = s.t
    for _ in range(45):  # card 2, arm stretched from the run's first frame: a cycle of its own
        s.tick(LEARN, seed=2)
        if s.events("learn_finished"):
            break
    assert [e["name"] for e in s.events("learn_started")] == ["object_1", "object_1"]
    ((_, model),) = s.store.items()
    assert model.n_views == 4 and all(v.stamp >= first for v in model.views), [v.stamp for v in model.views]


def test_a_run_starting_with_the_arm_stretched_starts_a_cycle_after_a_re_setup(skill):
    s = skill(views=1, interval=0.1, timeout=5.0)
    for _ in range(30):  # the first held gesture is LEARN: one cycle, committed; the arm stays out
        s.tick(LEARN, seed=1)
    assert [e["name"] for e in s.events("learn_finished")] == ["object_1"]
    py_trees.trees.setup(s.root)
    for _ in range(30):  # as in a fresh tree: the run's first held gesture being LEARN starts a cycle
        s.tick(LEARN, seed=2)
    assert [e["name"] for e in s.events("learn_finished")] == ["object_1", "object_2"]


def _walk_away(s: Skill) -> None:
    """The cycle starts and takes a view; then nobody is tracked until it times out."""
    for _ in range(10):
        s.tick(RECOGNISE)
    while not s.events("view_captured"):
        s.tick(LEARN)
    while not s.events("learn_aborted"):
        s.tick(None)


def test_a_label_taken_by_a_cycle_that_times_out_names_the_next_object(skill):
    s = skill(views=3, interval=0.5, timeout=2.0)
    s.set_bb("pending_label", "cup")
    _walk_away(s)
    assert [(e["name"], e["reason"]) for e in s.events("learn_aborted")] == [("cup", "timeout: 1/3 views in 2 s")]
    assert s.bb("pending_label") == "cup"  # given back
    s.learn()
    assert s.store.names() == ["cup"] and s.bb("pending_label") is None


def test_a_label_set_while_the_cycle_ran_is_not_overwritten_when_it_aborts(skill):
    s = skill(views=3, interval=0.5, timeout=2.0)
    s.set_bb("pending_label", "cup")
    for _ in range(10):
        s.tick(RECOGNISE)
    while not s.events("view_captured"):
        s.tick(LEARN)
    s.set_bb("pending_label", "mug")  # the operator renames the next object while this one is captured
    while not s.events("learn_aborted"):
        s.tick(None)
    assert s.bb("pending_label") == "mug"
    s.learn()
    assert s.store.names() == ["mug"]


def test_a_label_comes_back_after_a_failed_commit_and_a_stop_but_not_after_a_refusal(skill, monkeypatch):
    from ocular_skill.behaviours.learning import stop_with_reason

    s = skill(views=3, interval=0.1, timeout=5.0)
    s.set_bb("pending_label", "cup")

    def full(model):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(s.store, "commit", full)
        s.learn()
    assert s.events("learn_aborted")[-1]["reason"].startswith("commit failed: OSError")
    assert s.bb("pending_label") == "cup" and s.store.names() == []
    for _ in range(10):
        s.tick(RECOGNISE)
    while not s.cycle.core.capturing:
        s.tick(LEARN)
    assert s.bb("pending_label") is None
    stop_with_reason(s.root, "node deactivated")
    assert s.events("learn_aborted")[-1]["reason"] == "node deactivated" and s.bb("pending_label") == "cup"
    py_trees.trees.setup(s.root)  # and after a re-setup mid-cycle
    for _ in range(10):
        s.tick(RECOGNISE)
    while not s.cycle.core.capturing:
        s.tick(LEARN)
    assert s.bb("pending_label") is None
    py_trees.trees.setup(s.root)
    assert s.bb("pending_label") == "cup"
    s.set_bb("pending_label", "bad/name")  # refused at the start: dropped, not given back
    s.learn()
    assert "path separator" in s.events("learn_started")[-1]["warning"] and s.bb("pending_label") is None


def test_a_second_replay_names_its_object_with_its_own_label_not_the_aborted_cycles(skill):
    """Replaying a built tree again: the setup aborts the last run's cycle and gives its label back
    (LearningCycle.reset), but that label is the last recording's; the new replay's own label names its object
    (final review r20 #1)."""
    from ocular_skill.replay.driver import Replayer
    from ocular_skill.session import SessionFrame

    def frames(t0: float, seconds: float, seed: int):
        for i in range(round(seconds * RATE)):
            t = t0 + i / RATE
            reach = RECOGNISE if i < 10 else LEARN
            hand = person(reach, 0.0).joints["right_hand"]
            yield SessionFrame(scene(hand, t, seed=seed, noise=round(t * RATE) + 1), person(reach, t))

    s = skill(views=4, interval=0.2, timeout=10.0)
    Replayer(s.root, s.root.ocular_context, labels=["card A"]).run(frames(0.0, 0.8, seed=1))
    assert s.cycle.core.capturing  # the recording ended mid-cycle
    Replayer(s.root, s.root.ocular_context, labels=["card B"]).run(frames(2.0, 3.0, seed=2))
    assert [e["name"] for e in s.events("learn_finished")] == ["card B"]
    assert s.store.names() == ["card B"] and s.bb("pending_label") is None
