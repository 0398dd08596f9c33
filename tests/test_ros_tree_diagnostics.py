"""``<node>: tree`` in /diagnostics: each behaviour's last status and feedback, the ticks it failed over the
period, and unexpected exceptions (a bug, turned into FAILURE in production) raising the level; the status
builder alone, the counters of ``OcularBehaviour.update``, the real tree under a ``RosSkill`` without a ROS graph,
and the lifecycle node publishing it. Loopback only; every wait bounded."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from py_trees.common import Status

from ocular_skill.behaviours.base import NOT_SET_UP, BehaviourFailure, OcularBehaviour, strict_mode

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402

from ocular_skill.ros.outgoing import MESSAGE_PART, BehaviourReport, tree_status  # noqa: E402

B = BehaviourReport


class Scripted(OcularBehaviour):
    """A behaviour whose next step does what ``self.next`` says: a Status, or an exception to raise."""

    next: Any = Status.SUCCESS

    def step(self) -> Status:
        if isinstance(self.next, BaseException):
            raise self.next
        return self.next


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


# -- OcularBehaviour's counters ----------------------------------------------------------------------------------
def test_update_counts_failures_and_tells_an_exception_from_an_expected_failure():
    b = Scripted(name="s")
    with strict_mode(False):
        b.next = ZeroDivisionError("division by zero")
        assert b.update() == Status.FAILURE
        assert (b.failures, b.exceptions) == (1, 1)
        assert b.last_exception == b.feedback_message == "ZeroDivisionError: division by zero"
        assert b.last_failure == b.last_exception
        b.next = BehaviourFailure("no depth in the box")  # expected: a failure, not an exception
        assert b.update() == Status.FAILURE and b.feedback_message == "no depth in the box"
        b.next = Status.FAILURE
        b.defer_feedback("only {} points in the 3D ROI", 3)
        b.update()
        b.next = Status.SUCCESS
        b.feedback_message = "fine"
        assert b.update() == Status.SUCCESS
        b.next = Status.RUNNING
        b.update()
    assert (b.failures, b.exceptions) == (3, 1)
    # kept after later ticks said otherwise
    assert b.last_exception == "ZeroDivisionError: division by zero"
    assert b.last_failure == "only 3 points in the 3D ROI" and b.feedback_message == "fine"


def test_strict_mode_raises_without_counting_an_exception_and_not_set_up_is_a_failure():
    b = Scripted(name="s")
    b.next = KeyError("x")
    with strict_mode(True), pytest.raises(KeyError):
        b.update()
    assert (b.failures, b.exceptions, b.last_exception) == (0, 0, "")

    class Heavy(Scripted):
        NEEDS_SETUP = True

    h = Heavy(name="h")
    assert h.update() == Status.FAILURE and h.feedback_message == NOT_SET_UP
    assert (h.failures, h.exceptions, h.last_failure) == (1, 0, NOT_SET_UP)


# -- the status builder ------------------------------------------------------------------------------------------
NOBODY_IN_VIEW = [  # the default tree's shape, a tick with no depth in the ROI box
    B("OcularRos", "FAILURE", ""), B("Ocular", "FAILURE", ""), B("Perceive", "SUCCESS", "failure is success"),
    B("Perception", "FAILURE", ""), B("FrameIntake", "SUCCESS", "", 0),
    B("Roi3D", "FAILURE", "no depth in the box", 30),
    B("Roi2D", "INVALID", "", 0), B("Act", "FAILURE", ""), B("LearningCycle", "FAILURE", "idle", 30),
    B("Recognition", "FAILURE", ""), B("Recognise", "FAILURE", "no ROI", 30), B("Vote", "INVALID", "", 0),
]
ROI3D, RECOGNISE = 5, 10


def test_plain_failures_are_ok_and_the_message_says_where_the_tick_stopped_and_what_failed_under_it():
    s = tree_status("ocular", NOBODY_IN_VIEW, 30, "active", tip=RECOGNISE, hidden=[ROI3D])
    assert s.name == "ocular: tree" and s.hardware_id == "ocular"
    assert s.level == DiagnosticStatus.OK  # FAILURE is the tree's control flow
    assert s.message == "FAILURE at Recognise: no ROI; also failed: Roi3D: no depth in the box"
    v = values(s)
    assert (v["ticks"], v["tip"], v["exceptions"]) == ("30", "Recognise", "0")
    assert v["Roi3D"] == "FAILURE: no depth in the box (failed 30 of 30 ticks)"
    assert v["LearningCycle"] == "FAILURE: idle (failed 30 of 30 ticks)"
    assert v["Perceive"] == "SUCCESS: failure is success" and v["Act"] == "FAILURE"  # py_trees' nodes: no count
    assert v["Roi2D"] == "INVALID (failed 0 of 30 ticks)"
    rows = list(NOBODY_IN_VIEW)  # a failure now and then says why, after later ticks said something else
    rows[ROI3D] = B("Roi3D", "SUCCESS", "5704 points -> 338", 1, failure="only 0 points in the 3D ROI (min 50)")
    assert values(tree_status("ocular", rows, 30, "active", tip=RECOGNISE))["Roi3D"] == (
        "SUCCESS: 5704 points -> 338 (failed 1 of 30 ticks, last: only 0 points in the 3D ROI (min 50))")
    assert [kv.key for kv in s.values][3:] == [b.name for b in NOBODY_IN_VIEW]  # tree order, root first
    # the tip's own failure is not repeated, and nothing hidden says nothing more
    assert tree_status("ocular", NOBODY_IN_VIEW, 30, "active", tip=ROI3D, hidden=[ROI3D]).message == (
        "FAILURE at Roi3D: no depth in the box")


def test_an_exception_warns_naming_the_behaviour_and_its_message_and_on_every_tick_is_an_error():
    rows = list(NOBODY_IN_VIEW)
    rows[ROI3D] = B("Roi3D", "FAILURE", "no depth in the box", 30, 4, "IndexError: index 3 is out of bounds")
    s = tree_status("ocular", rows, 30, "active", tip=RECOGNISE, hidden=[ROI3D])
    assert s.level == DiagnosticStatus.WARN
    assert s.message == "Roi3D raised in 4 of 30 ticks: IndexError: index 3 is out of bounds"
    v = values(s)
    assert v["exceptions"] == "4"
    assert v["Roi3D"] == ("FAILURE: no depth in the box (failed 30 of 30 ticks; 4 raised, last: "
                          "IndexError: index 3 is out of bounds)")
    msg = "ZeroDivisionError: division by zero"
    rows[RECOGNISE] = B("Recognise", "FAILURE", msg, 30, 30, msg)  # every tick of the period raised
    s = tree_status("ocular", rows, 30, "active", tip=RECOGNISE)
    assert s.level == DiagnosticStatus.ERROR
    assert s.message == f"Recognise raised in 30 of 30 ticks: {msg} (and 1 more behaviour raised)"
    assert values(s)["Recognise"] == f"FAILURE: {msg} (failed 30 of 30 ticks; 30 raised)"


def test_repeated_names_long_feedback_and_a_node_not_ticking():
    long = "a\nvery " + "long " * 100
    rows = [B("Root", "FAILURE", ""), B("tip", "SUCCESS", "", 0), B("Check", "SUCCESS", "ok", 0),
            B("Check", "FAILURE", long, 3)]
    s = tree_status("ocular", rows, 3, "active", tip=3)
    assert "\n" not in s.message and len(s.message) == len("FAILURE at Check #2: ") + MESSAGE_PART
    assert s.message.startswith("FAILURE at Check #2: a very long long") and s.message.endswith("...")
    v = values(s)
    assert v["tip"] == "Check #2" and v["tip #2"] == "SUCCESS (failed 0 of 3 ticks)"
    assert v["Check"] == "SUCCESS: ok (failed 0 of 3 ticks)" and v["Check #2"].startswith("FAILURE: a\nvery long")
    assert tree_status("ocular", rows, 0, "inactive", tip=3).message == "inactive: not ticking"
    fresh = [B("Root", "INVALID", "")]
    assert tree_status("ocular", fresh, 0, "active").message == "INVALID: not ticked yet"
    assert tree_status("ocular", [], 0, "active").message == "INVALID: not ticked yet"


# -- RosSkill over the real tree, without a ROS graph ------------------------------------------------------------
def test_ros_skill_reports_the_real_tree_per_period_and_an_exception_of_a_real_behaviour(tmp_path: Path):
    from ocular_skill.config import OcularConfig
    from ocular_skill.ros.skill import create_ros_subtree

    config = OcularConfig()
    config = dataclasses.replace(config, store=dataclasses.replace(config.store, directory=str(tmp_path)))
    skill = create_ros_subtree(config)
    skill.state = "active"
    for _ in range(3):
        skill.tick_once()
    s = skill.tree_status("ocular")
    v = values(s)
    assert s.level == DiagnosticStatus.OK and v["ticks"] == "3"
    assert v["FrameIntake"] == "FAILURE: no frame received yet (failed 3 of 3 ticks)"
    assert v["Recognise"] == f"FAILURE: {NOT_SET_UP} (failed 3 of 3 ticks)"  # not set up: no node
    assert s.message == f"FAILURE at Recognise: {NOT_SET_UP}; also failed: FrameIntake: no frame received yet"
    assert list(v)[3:6] == ["OcularRos", "Ocular", "Perceive"]

    intake: Any = next(b for b in skill.iterate() if b.name == "FrameIntake")
    intake.step = lambda: 1 / 0  # a programming error in a real behaviour
    with strict_mode(False):
        skill.tick_once()
        skill.tick_once()
    s = skill.tree_status("ocular")
    assert values(s)["ticks"] == "2"  # counted since the previous status
    assert values(s)["FrameIntake"] == "FAILURE: ZeroDivisionError: division by zero (failed 2 of 2 ticks; 2 raised)"
    assert s.level == DiagnosticStatus.ERROR
    assert s.message == "FrameIntake raised in 2 of 2 ticks: ZeroDivisionError: division by zero"
    s = skill.tree_status("ocular")  # nothing ticked since: nothing raised in this period
    assert s.level == DiagnosticStatus.OK and values(s)["ticks"] == "0"
    assert values(s)["FrameIntake"].endswith("(failed 0 of 0 ticks)")


# -- the lifecycle node ------------------------------------------------------------------------------------------
@pytest.mark.ros
def test_the_node_publishes_the_tree_status_with_a_failing_behaviours_feedback(tmp_path: Path):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from ros_support import DOMAIN_ID, Camera, session_frames, spin_until

    from ocular_skill.ros.node import OcularNode

    frames = session_frames()
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    executor = SingleThreadedExecutor(context=ctx)
    feeder = rclpy.create_node("ocular_tree_diag_feeder", context=ctx)
    executor.add_node(feeder)
    camera = Camera(feeder)
    got: list[DiagnosticStatus] = []

    def listen(msg: DiagnosticArray) -> None:
        got.extend(s for s in msg.status if s.name == "ocular: tree")

    feeder.create_subscription(DiagnosticArray, "/diagnostics", listen, 20)
    node = OcularNode(context=ctx, autostart=True, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("store.directory", value=str(tmp_path / "objects"))])
    executor.add_node(node)
    skill = node.skill
    assert skill is not None
    try:
        assert spin_until(executor, camera.matched, 10.0), "the node's subscriptions never matched the feeder"
        def ticked_past(n: int) -> Callable[[], bool]:
            return lambda: skill.ticks.ticks > n

        def feed(indices: range) -> None:
            for i in indices:
                n = skill.ticks.ticks
                camera.publish(frames(i))
                assert spin_until(executor, ticked_past(n), 2.0), f"no tick after frame {i}"

        feed(range(20, 30))  # 0.7-1.0 s: a body tracker's skeleton is not there yet, nobody teaching
        del got[:]
        assert spin_until(executor, lambda: bool(got), 3.0), "no 'ocular: tree' status in /diagnostics"
        s = got[-1]
        v = values(s)
        assert s.level == DiagnosticStatus.OK
        assert s.message == ("FAILURE at Recognise: held gesture is none, not recognise; "
                             "also failed: Gesture: no skeleton")
        assert v["tip"] == "Recognise" and v["exceptions"] == "0"
        assert v["Gesture"].startswith("FAILURE: no skeleton (failed ")
        assert v["LearningCycle"].startswith("FAILURE: idle (failed ")
        assert v["FrameIntake"].startswith("SUCCESS")

        gesture: Any = next(b for b in skill.iterate() if b.name == "Gesture")
        wrists: dict[str, Status] = {}
        gesture.step = lambda: wrists["wrist"]  # a programming error: production turns it into FAILURE
        with strict_mode(False):
            feed(range(30, 40))
            del got[:]
            assert spin_until(executor, lambda: bool(got), 3.0), "no 'ocular: tree' status in /diagnostics"
        s = got[-1]
        assert s.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR)  # ERROR when no tick before it counted
        assert s.message.startswith("Gesture raised in ") and s.message.endswith(" ticks: KeyError: 'wrist'")
        assert values(s)["Gesture"].startswith("FAILURE: KeyError: 'wrist' (failed ")
    finally:
        node.close()
        feeder.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
