"""Messages stamped on another time base than the node's clock (a bag played without ``--clock``, a node without
``use_sim_time``, a camera whose clock is not synced): the input topic's diagnostics and FrameIntake say so. Pure
functions (TopicStats, topic_status, the behaviour on a ManualClock), no ROS graph."""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.behaviours.intake import FrameIntake
from ocular_skill.clock import CLOCK_OFFSET
from ocular_skill.config import OcularConfig
from ocular_skill.messages.time_base import clock_offset_text
from ocular_skill.ros.stats import CLOCK_OFFSET_SUSTAINED, CLOCKLESS_MESSAGES, TopicStats
from ocular_skill.sources import LatestFrameSource
from ocular_skill.types import RGBDFrame
from tests.robust_scene import scene

WALL = 1_797_495_429.08  # the node's clock when a synthetic bag (stamps from 0 s) plays without --clock


def feed(st: TopicStats, stamps: list[float], nows: list[float]) -> None:
    for s, n in zip(stamps, nows, strict=True):
        st.receive(s, n)


def test_every_message_far_behind_the_clock_for_a_second_is_a_clock_offset():
    st = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    stamps = [10.0 + i / 30 for i in range(60)]
    feed(st, stamps[:20], [WALL + s for s in stamps[:20]])  # 0.63 s of them: not yet
    assert st.clock_offset() is None
    feed(st, stamps[20:], [WALL + s for s in stamps[20:]])
    assert st.clock_offset() == pytest.approx(WALL)
    assert st.report(WALL + 12.0, since=WALL).clock_offset == pytest.approx(WALL)
    st.receive(12.1, 12.13)  # the clock fixed (a bag restarted with --clock): the next message is on time
    assert st.clock_offset() is None


def test_stamps_ahead_of_the_clock_count_too():
    st = TopicStats("/camera/depth/image_raw", stall_timeout=1.0)
    feed(st, [100.0 + i / 30 for i in range(40)], [95.0 + i / 30 for i in range(40)])  # the camera 5 s ahead
    assert st.clock_offset() == pytest.approx(-5.0)


@pytest.mark.parametrize("latency", [0.0, 0.03, 0.4, 0.9])
def test_latency_below_a_second_is_no_offset(latency):
    st = TopicStats("/x", stall_timeout=1.0)
    feed(st, [10.0 + i / 30 for i in range(300)], [10.0 + i / 30 + latency for i in range(300)])
    assert st.clock_offset() is None


def test_a_backlog_delivered_late_one_stamp_far_ahead_and_a_camera_info_sent_once_are_no_offset():
    """An executor busy for 3 s delivers the queued messages at once (3 s late) and then fresh ones; one frame
    stamped an hour ahead (``test_ros_stamp_jump``); an on-change CameraInfo stamped a minute before: none of them
    is every message on another time base for a second."""
    st = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    stamps = [10.0 + i / 30 for i in range(10)]
    feed(st, stamps, [13.3 + i * 0.001 for i in range(10)])  # the backlog: 3 s late, within 10 ms
    feed(st, [13.3 + i / 30 for i in range(30)], [13.31 + i / 30 for i in range(30)])
    assert st.clock_offset() is None
    feed(st, [3614.3], [14.32])
    feed(st, [14.33 + i / 30 for i in range(30)], [14.34 + i / 30 for i in range(30)])
    assert st.clock_offset() is None
    info = TopicStats("/camera/color/camera_info", stall_timeout=1.0)
    info.receive(40.0, 100.0)
    assert info.report(150.0, since=90.0).clock_offset is None


def test_messages_without_a_stamp_neither_start_nor_end_an_offset():
    st = TopicStats("/body_tracking_data", stall_timeout=1.0)
    for i in range(60):
        st.receive(10.0 + i / 30, WALL + i / 30)
        st.receive(None, WALL + i / 30)  # an empty MarkerArray: no header
    assert st.clock_offset() == pytest.approx(WALL - 10.0)


def test_messages_without_a_stamp_do_not_stretch_one_late_message_into_a_second():
    """A stall delivers one body array 2 s late, then the person leaves: only empty arrays (no header) for 1.2 s.
    No second stamped message was off, so the 1 s rule is not met, however long the arrays stay empty."""
    st = TopicStats("/body_tracking_data", stall_timeout=1.0)
    st.receive(98.0, 100.0)
    for i in range(1, 37):
        st.receive(None, 100.0 + i / 30)
    assert st.clock_offset() is None and st.report(101.3, since=90.0).clock_offset is None
    st.receive(99.3, 101.3)  # a stamped one off again, 1.3 s after the first: the rule holds now
    assert st.clock_offset() == pytest.approx(2.0)
    zero = TopicStats("/body_tracking_data", stall_timeout=1.0)
    zero.receive(40.0, 0.0)  # one stamped array while the node's clock read 0, then /clock and only empty arrays
    for i in range(1, 37):
        zero.receive(None, 40.0 + i / 30)
    assert zero.clock_offset() is None


def test_a_node_clock_stuck_at_zero_counts_messages_instead_of_seconds():
    """use_sim_time without /clock: node time stays 0, so no second of node time ever passes."""
    st = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    feed(st, [40.0 + i / 30 for i in range(CLOCKLESS_MESSAGES - 1)], [0.0] * (CLOCKLESS_MESSAGES - 1))
    assert st.clock_offset() is None
    st.receive(41.5, 0.0)
    assert st.clock_offset() == pytest.approx(-41.5)
    report = st.report(0.0, since=0.0)
    assert report.clock_zero and report.clock_offset == pytest.approx(-41.5)
    text = clock_offset_text(report.clock_offset, report.clock_zero)
    assert text == ("messages stamped 41.5 s ahead of the node's clock (the node's clock is at 0: use_sim_time is "
                    "set but no /clock came; play the bag with --clock?)")
    feed(st, [42.0 + i / 30 for i in range(5)], [42.01 + i / 30 for i in range(5)])  # the first /clock came
    assert st.clock_offset() is None and not st.report(42.2, since=0.0).clock_zero


def test_the_text_says_which_way_how_far_and_what_to_check():
    behind = clock_offset_text(1_797_495_419.08)
    assert behind.startswith("messages stamped 1.8e9 s behind the node's clock")
    assert "use_sim_time" in behind and "/clock" in behind and "camera's clock" in behind
    assert clock_offset_text(-5.0).startswith("messages stamped 5.00 s ahead of the node's clock")
    assert clock_offset_text(40.87).startswith("messages stamped 40.9 s behind")
    assert clock_offset_text(3600.0).startswith("messages stamped 3600 s behind")
    assert CLOCK_OFFSET_SUSTAINED > 0 and CLOCK_OFFSET >= 0.9  # the 0.9 s latency above is no offset


def test_topic_status_warns_with_the_offset_and_stays_ok_without():
    pytest.importorskip("diagnostic_msgs")
    from diagnostic_msgs.msg import DiagnosticStatus

    from ocular_skill.ros.outgoing import topic_status

    st = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    stamps = [10.0 + i / 30 for i in range(60)]
    feed(st, stamps, [WALL + s for s in stamps])
    status = topic_status("ocular", "colour", st.report(WALL + 12.0, since=WALL), "active")
    assert status.level == DiagnosticStatus.WARN
    assert status.message.startswith("messages stamped 1.8e9 s behind the node's clock (use_sim_time"), status.message
    values = {kv.key: kv.value for kv in status.values}
    assert float(values["clock_offset_s"]) == pytest.approx(WALL, abs=1.0)
    ok = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    feed(ok, stamps, [s + 0.02 for s in stamps])
    status = topic_status("ocular", "colour", ok.report(12.0, since=10.0), "active")
    assert status.level == DiagnosticStatus.OK and status.message == "60 received", status.message
    assert {kv.key: kv.value for kv in status.values}["clock_offset_s"] == "n/a"


# -- FrameIntake ---------------------------------------------------------------------------------------------------
def _intake(clock) -> tuple[FrameIntake, LatestFrameSource]:
    source = LatestFrameSource()
    node = FrameIntake(context=OcularContext(config=OcularConfig(), clock=clock, source=source,
                                             namespace="/clock_offset"))
    node.setup()
    return node, source


def _frame(stamp: float, i: int) -> RGBDFrame:
    """A new frame (its own pixels: the same pixels under a new stamp would be a frozen camera)."""
    return scene(np.array([0.0, 0.0, 0.6]), stamp, noise=i + 1)


def _tick(node: FrameIntake) -> Status:
    node.tick_once()
    return node.status


def test_intake_says_the_clock_and_the_stamps_disagree_when_every_new_frame_is_far_too_old(ocular_clock):
    node, source = _intake(ocular_clock)
    ocular_clock.set(WALL)
    for i in range(5):  # new frames keep coming, each 1.8e9 s old
        source.set(_frame(10.0 + i / 30, i), None)
        ocular_clock.advance(1 / 30)
        assert _tick(node) == Status.FAILURE
    assert node.feedback_message.startswith("newest frame is stale: 1797495419.")
    assert node.feedback_message.endswith("(max 0.50 s): so is every new frame (use_sim_time with the bag's /clock? "
                                          "the camera's clock synced?)"), node.feedback_message


def test_intake_gives_no_clock_hint_for_a_camera_that_stopped_or_a_frame_late_once(ocular_clock):
    node, source = _intake(ocular_clock)
    source.set(_frame(10.0, 0), None)
    ocular_clock.set(10.02)
    assert _tick(node) == Status.SUCCESS
    ocular_clock.set(70.0)  # the camera stopped a minute ago: its last frame ages
    for _ in range(5):
        ocular_clock.advance(1 / 30)
        assert _tick(node) == Status.FAILURE
    assert "stale" in node.feedback_message and "use_sim_time" not in node.feedback_message
    source.set(_frame(68.0, 1), None)  # one frame 2 s late, then on time again
    assert _tick(node) == Status.FAILURE and "use_sim_time" not in node.feedback_message
    source.set(_frame(70.1, 2), None)
    assert _tick(node) == Status.SUCCESS
