"""The clock going back (a looped bag played with --clock, a simulator reset under use_sim_time): the skill takes
it as a new time base and its run starts afresh (ocular_skill.behaviours.timebase), instead of going quiet until
the clock climbs back past its schedules (review r20 #3)."""

from __future__ import annotations

import py_trees
import pytest

from ocular_skill import create_subtree
from ocular_skill.behaviours.timebase import CLOCK_JUMPED_BACK
from ocular_skill.clock import CLOCK_BACK_TOLERANCE
from ocular_skill.config import IntakeConfig, LearningConfig, OcularConfig, VoteConfig
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from tests.robust_scene import person, scene

pytest.importorskip("ocular_skill.perception.pipeline", reason="perception (match2d/match3d) not available")

RATE = 30.0
LEARN, RECOGNISE = 0.7, 0.25


class SimClock:
    """ROS time under use_sim_time: whatever /clock says, backwards too."""

    t = 0.0

    def now(self) -> float:
        return self.t


class Skill:
    def __init__(self, store_dir, views: int = 3, interval: float = 0.1, timeout: float = 5.0) -> None:
        config = OcularConfig(learning=LearningConfig(views=views, view_interval=interval, timeout=timeout),
                              intake=IntakeConfig(max_age=0.5), vote=VoteConfig(calibration_background=False))
        self.clock, self.source, self.store = SimClock(), LatestFrameSource(), ObjectStore(store_dir)
        self.published: list = []
        self.root = create_subtree(config=config, store=self.store, clock=self.clock, source=self.source,
                                   publish=self.published.append)
        py_trees.trees.setup(self.root)

    def run(self, t0: float, seconds: float, reach: float, seed: int = 1) -> dict:
        """Frames stamped t0, t0 + 1/30, ... on the clock; what came out of them."""
        published, shapes, last = len(self.published), 0, self.bb("prediction_shape")
        hand = person(reach, 0.0).joints["right_hand"]
        for i in range(round(seconds * RATE)):
            t = self.clock.t = t0 + i / RATE
            self.source.set(scene(hand, t, seed=seed, noise=round(t * 1000) + 7), person(reach, t))
            self.root.tick_once()
            shape = self.bb("prediction_shape")
            if shape is not None and shape is not last:
                shapes, last = shapes + 1, shape
        return {"answers": len(self.published) - published, "shapes": shapes}

    def events(self, kind: str) -> list[dict]:
        return [data for _, k, data in self.root.ocular_context.events if k == kind]

    def bb(self, key: str):
        return py_trees.blackboard.Blackboard.storage.get(f"/ocular/{key}")


@pytest.fixture
def skill(tmp_path):
    return lambda **kwargs: Skill(tmp_path / "objects", **kwargs)


def test_recognition_goes_on_at_its_rates_after_the_clock_jumps_back(skill):
    s = skill()
    s.run(0.0, 1.0, LEARN)  # learn the card
    assert s.store.names() == ["object_1"]
    before = s.run(1.0, 5.0, RECOGNISE)
    assert before["answers"] >= 8 and before["shapes"] >= 50, before
    after = s.run(0.0, 5.0, RECOGNISE)  # the bag loops: /clock back to 0, fresh frames stamped on it
    assert [round(e["back"], 2) for e in s.events(CLOCK_JUMPED_BACK)] == [5.97]
    # as many answers and 3D predictions as before, but for the gesture's debounce after the restart
    assert after["answers"] >= before["answers"] - 1 and after["shapes"] >= before["shapes"] - 3, (before, after)
    assert all(d.stamp is None or d.stamp < 5.0 for d in s.published[-after["answers"]:])


def test_a_learning_cycle_at_the_jump_aborts_saying_why_and_recognition_resumes(skill):
    s = skill(views=3, interval=1.0, timeout=10.0)
    py_trees.blackboard.Blackboard.storage["/ocular/pending_label"] = "cup"
    s.run(60.0, 1.2, LEARN)  # 2 of 3 views, then the simulator is reset
    assert len(s.events("view_captured")) == 2
    s.run(0.0, 0.1, LEARN)  # (the gesture restarts too: still debounced)
    (aborted,) = s.events("learn_aborted")
    assert aborted["name"] == "cup" and aborted["views"] == 2
    assert aborted["reason"].startswith("clock jumped back 61.17 s")
    assert s.bb("pending_label") == "cup"  # for the next cycle
    assert s.bb("learning").state == "aborted" and s.bb("learning").reason == aborted["reason"]
    s.run(0.1, 3.0, LEARN)  # the arm still stretched: a cycle of the new run, on the new time base
    assert [e["name"] for e in s.events("learn_started")] == ["cup", "cup"]
    assert [e["name"] for e in s.events("learn_finished")] == ["cup"] and s.store.names() == ["cup"]
    assert [round(v.stamp, 3) for v in s.store.get("cup").views] == [0.133, 1.133, 2.133]


def test_a_clock_going_back_within_the_tolerance_restarts_nothing(skill):
    s = skill()
    s.run(0.0, 1.0, LEARN)
    s.run(1.0, 2.0, RECOGNISE)
    answers = s.run(3.0 - CLOCK_BACK_TOLERANCE + 0.05, 2.0, RECOGNISE)["answers"]
    assert s.events(CLOCK_JUMPED_BACK) == [] and answers >= 3


def test_the_tree_builtins_timer_and_timeout_time_again_from_a_jump_back():
    """A Timer / Timeout entered before the clock went back times its duration from the jump, as the skill's run
    restarts there, not until the clock climbs back past the old finish time (final review r20 #2)."""
    from ocular_skill.tree.builtins import Timeout, Timer

    clock = SimClock()
    clock.t = 60.0
    timer = Timer("Pause", duration=2.0, clock=clock)
    child = Timer("Long", duration=100.0, clock=clock)
    timeout = Timeout("Limit", child=child, duration=2.0, clock=clock)
    for node in (timer, timeout):
        node.tick_once()
        assert node.status == py_trees.common.Status.RUNNING
    clock.t = 5.0  # the bag loops
    for node in (timer, timeout):
        node.tick_once()
        assert node.status == py_trees.common.Status.RUNNING, node.feedback_message
    clock.t = 6.9
    timer.tick_once()
    timeout.tick_once()
    assert timer.status == timeout.status == py_trees.common.Status.RUNNING
    clock.t = 7.0
    timer.tick_once()
    timeout.tick_once()
    assert timer.status == py_trees.common.Status.SUCCESS, timer.feedback_message
    assert timeout.status == py_trees.common.Status.FAILURE and "timed out" in timeout.feedback_message
    clock.t = 7.0 - CLOCK_BACK_TOLERANCE / 2  # a step back within the tolerance is the same time base
    timer.tick_once()  # entered afresh at 6.875: due at 8.875
    clock.t = 8.7
    timer.tick_once()
    assert timer.status == py_trees.common.Status.RUNNING
