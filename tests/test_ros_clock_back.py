"""The node when its clock jumps back (use_sim_time: a bag looped with ``--loop --clock``, a simulator reset): the
tick timer (an rclpy timer on the node's ROS clock) keeps firing on the new time base, the skill restarts its run
(a ``clock_jumped_back`` event, the log line; answers resume, a learning cycle at the jump aborts saying why), and a
topic that stops right at the jump is reported stalled ``ros.stall_timeout`` after it, not once the clock climbs
back past its last message (``test_ros_stats_clock_back``). In process, loopback only, every wait bounded (the
harness of ``test_ros_robust_inputs``; the skill's side with a plain clock: ``test_clock_jump_back``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from test_ros_robust_inputs import LEARN, RECOGNISE, WARN, Harness, Sessions  # noqa: E402

from ocular_skill.behaviours.base import OcularBehaviour  # noqa: E402
from ocular_skill.behaviours.timebase import CLOCK_JUMPED_BACK  # noqa: E402
from ocular_skill.store import ObjectStore  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.flaky(reruns=2)]

BEFORE_NS = 20_000_000_000
"""Where the first pass starts (the harness's stamps advance one camera period a frame)."""
AFTER_NS = 5_000_000_000
"""Where the clock and the camera's stamps start again: 15 s and more back."""


@pytest.fixture(scope="module")
def sessions() -> Sessions:
    return Sessions()


@pytest.fixture
def ros(tmp_path: Path) -> Iterator[Harness]:
    h = Harness(tmp_path)
    h.stamp_ns = BEFORE_NS
    yield h
    h.close()


def jump_back(ros: Harness, sessions: Sessions, i: int) -> None:
    """The loop: the next frame (and /clock) stamped from :data:`AFTER_NS`. rcl's timer restarts its period on a jump
    back (the next tick one period after the new time), so this frame may be ticked on only with the next clock."""
    ros.stamp_ns = AFTER_NS
    n = ros.ticks()
    ros.camera.publish(sessions.get("full", i, ros.next_stamp()))
    ros.spin(lambda: ros.ticks() > n, 0.5)


def events(ros: Harness, kind: str) -> list[dict]:
    return [e for e in ros.events if e["event"] == kind]


def exceptions(node) -> int:
    return sum(b.exceptions for b in node.tree.root.iterate() if isinstance(b, OcularBehaviour))


def test_the_node_ticks_on_after_the_clock_jumps_back_and_its_answers_resume(ros: Harness, sessions: Sessions,
                                                                             capfd):
    node = ros.start(**{"ros.stall_timeout": 0.5})
    for k in range(60):  # 2 s from 20 s: an answer every publish.period (no object learned: 'unknown')
        ros.feed(sessions.get("full", RECOGNISE[k % len(RECOGNISE)], ros.next_stamp()))
    answers_before = len(events(ros, "answer"))
    assert answers_before >= 3, ros.events
    jump_back(ros, sessions, RECOGNISE[0])
    ticks = ros.ticks()
    for k in range(1, 61):  # 2 s from 5 s: Harness.feed asserts a tick after every frame
        ros.feed(sessions.get("full", RECOGNISE[k % len(RECOGNISE)], ros.next_stamp()))
    assert ros.ticks() - ticks >= 60
    now = node.get_clock().now().nanoseconds / 1e9
    assert abs(now - (AFTER_NS / 1e9 + 61 / 30)) < 0.01, now
    (jumped,) = events(ros, CLOCK_JUMPED_BACK)
    assert jumped["back"] > 14.9 and abs(jumped["before"] - (BEFORE_NS / 1e9 + 2.0)) < 0.05, jumped
    assert AFTER_NS / 1e9 < jumped["now"] < AFTER_NS / 1e9 + 0.1, jumped
    after = [e for e in events(ros, "answer") if e["time"] < BEFORE_NS / 1e9]
    assert len(after) >= answers_before - 1, (answers_before, ros.events[-8:])  # as before, on the new base
    assert exceptions(node) == 0
    out = capfd.readouterr()
    assert "clock jumped back 1" in out.out + out.err, out
    for kind in ("colour", "depth", "skeleton"):  # every topic came on the new base: none stalled, no age < 0
        _, message, values = ros.diagnostics()[f"ocular: input {kind}"]
        assert "stalled" not in message and 0.0 <= float(values["age_s"]) < 0.5, (kind, message, values)


def test_a_topic_stopping_at_the_jump_is_reported_stalled_after_the_stall_timeout(ros: Harness, sessions: Sessions,
                                                                                  capfd):
    """The colour camera stops with the loop (depth, skeleton and /clock go on): stalled 0.5 s later, as without a
    jump. Before, the topic's last receipt (22 s) lay ahead of the clock (5 s): not stalled until 22.5 s."""
    node = ros.start(**{"ros.stall_timeout": 0.5})
    for k in range(60):
        ros.feed(sessions.get("full", RECOGNISE[k % len(RECOGNISE)], ros.next_stamp()))
    ros.stamp_ns = AFTER_NS
    for k in range(40):  # 1.3 s of the new pass without colour
        n = ros.ticks()
        ros.camera.publish(sessions.get("full", RECOGNISE[k % len(RECOGNISE)], ros.next_stamp()), color=False)
        assert ros.spin(lambda n=n: ros.ticks() > n, 2.0) or k == 0, "the node stopped ticking"
    ros.diagnostics()  # a check (the node has its own at 1 Hz): the first after the jump takes the old receipt as now
    for _ in range(20):  # 0.67 s more: past the stall timeout from that check
        n = ros.ticks()
        ros.camera.publish(sessions.get("full", RECOGNISE[0], ros.next_stamp()), color=False)
        assert ros.spin(lambda n=n: ros.ticks() > n, 2.0), "the node stopped ticking"
    diagnostics = ros.diagnostics()
    level, message, values = diagnostics["ocular: input colour"]
    assert level == WARN and message.startswith("stalled: no message for"), message
    assert 0.5 < float(values["age_s"]) < 3.0, values  # timed from the first check after the jump
    level, message, values = diagnostics["ocular: input depth"]
    assert "stalled" not in message and float(values["age_s"]) >= 0.0, (message, values)
    assert "/camera/color/image_raw: stalled" in capfd.readouterr().err
    assert exceptions(node) == 0


def test_a_learning_cycle_at_the_jump_aborts_saying_why_and_the_object_is_learned_again(ros: Harness,
                                                                                        sessions: Sessions):
    node = ros.start(**{"learning.views": 2})
    for i in LEARN:
        ros.feed(sessions.get("full", i, ros.next_stamp()))
        if events(ros, "view_captured"):
            break
    assert events(ros, "learn_started") and not events(ros, "learn_finished"), ros.events
    jump_back(ros, sessions, LEARN[0])
    ros.feed(sessions.get("full", LEARN[1], ros.next_stamp()))  # the first tick on the new base
    assert ros.spin(lambda: events(ros, "learn_aborted"), 2.0), ros.events
    (aborted,) = events(ros, "learn_aborted")
    assert aborted["reason"].startswith("clock jumped back") and aborted["views"] >= 1, aborted
    assert len(ObjectStore(ros.store_dir)) == 0  # nothing written
    for i in LEARN[2:]:  # the arm stretched again on the new base: a cycle of the new run
        ros.feed(sessions.get("full", i, ros.next_stamp()))
        if events(ros, "learn_finished"):
            break
    assert [e["name"] for e in events(ros, "learn_finished")] == ["object_1"], ros.events
    assert ObjectStore(ros.store_dir).names() == ["object_1"]
    assert all(v.stamp < BEFORE_NS / 1e9 for v in ObjectStore(ros.store_dir).get("object_1").views)
    assert exceptions(node) == 0
