"""The node when the camera's stamps jump (issue 8, node items): one frame stamped an hour ahead fails the tick
naming why, and the frames after it (stamped an hour "back") are used again; a driver restarting its time base
likewise. In-process, sim time, loopback only, every wait bounded (the harness of ``test_ros_robust_inputs``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from test_ros_robust_inputs import RECOGNISE, Harness, Sessions  # noqa: E402

from ocular_skill.messages.pairing import SKIP_COLOR_BACKWARDS, SKIP_STAMPS_JUMPED  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.flaky(reruns=2)]

HOUR_NS = 3600 * 1_000_000_000


@pytest.fixture(scope="module")
def sessions() -> Sessions:
    return Sessions()


@pytest.fixture
def ros(tmp_path: Path) -> Iterator[Harness]:
    h = Harness(tmp_path)
    yield h
    h.close()


def feedback(node: Any) -> list[str]:
    return [b.feedback_message for b in node.tree.root.iterate() if b.feedback_message]


def test_a_frame_from_the_future_fails_the_tick_and_later_frames_are_used_again(ros: Harness, sessions: Sessions):
    node = ros.start()
    source = node.skill.source
    for i in RECOGNISE[:5]:
        ros.feed(sessions.get("full", i, ros.next_stamp()))
    future = sessions.get("full", RECOGNISE[5], ros.next_stamp() + HOUR_NS)
    frames = source.frames
    ros.camera.publish(future, clock=False)  # the node's clock stays on the camera's normal time base
    assert ros.spin(lambda: source.frames > frames, 3.0), source.stats["colour"].dropped
    for _ in range(3):
        n = ros.ticks()
        ros.camera.publish_clock(ros.next_stamp())
        assert ros.spin(lambda n=n: ros.ticks() > n, 2.0), "the node stopped ticking"
    assert any("in the future" in f for f in feedback(node)), feedback(node)
    before = source.frames
    for i in RECOGNISE[6:16]:
        ros.feed(sessions.get("full", i, ros.next_stamp()))
    assert source.frames >= before + 8, source.stats["colour"].dropped
    frame = ros.blackboard("frame")
    assert frame is not None and abs(frame.stamp - ros.stamp_ns / 1e9) < 1.0
    dropped = source.stats["colour"].dropped + source.stats["depth"].dropped
    assert dropped[SKIP_STAMPS_JUMPED] == 1 and not dropped[SKIP_COLOR_BACKWARDS], dropped
    assert any(SKIP_STAMPS_JUMPED in msg for _, msg, _ in
               (ros.diagnostics()[f"ocular: input {k}"] for k in ("colour", "depth"))), ros.diagnostics()
