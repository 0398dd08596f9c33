"""The node's topic statistics when node time jumps back (use_sim_time: a bag looped with ``--loop --clock``, a
simulator reset): receipt times from before the jump count as the time of the jump, so a topic that stops at the
loop is stalled ``stall_timeout`` later, ages are never negative, and a run of messages stamped on another time base
is timed from the jump. Pure bookkeeping, no ROS graph (the node's side: ``test_ros_clock_back``)."""

from __future__ import annotations

import pytest

from ocular_skill.ros.stats import CLOCK_OFFSET_SUSTAINED, TopicStats


def test_a_topic_stopping_at_the_jump_is_stalled_stall_timeout_after_it():
    st = TopicStats("/camera/color/image_raw", stall_timeout=0.5)
    for k in range(30):  # 1 s of messages up to 22 s of node time
        st.receive(21.0 + k / 30, now=21.0 + k / 30)
    assert not st.stalled(now=21.1 + 29 / 30, since=20.0)
    # the bag loops: node time 5 s, and this topic sends nothing more
    assert st.age(5.0) == 0.0 and not st.stalled(now=5.0, since=20.0)
    assert st.stalled(now=5.6, since=20.0) and st.age(5.6) == pytest.approx(0.6)
    rep = st.report(now=5.7, since=20.0)
    assert rep.stalled and rep.age == pytest.approx(0.7)


def test_a_topic_on_the_new_base_is_not_stalled_and_its_age_is_never_negative():
    st = TopicStats("/camera/depth/image_raw", stall_timeout=0.5)
    st.receive(22.0, now=22.0)
    for k in range(20):  # the new pass: a message every frame, ages read between them
        now = 5.0 + k / 30
        assert st.age(now) is not None and 0.0 <= st.age(now) < 0.05, (now, st.age(now))
        st.receive(now, now=now)
        assert not st.stalled(now=now + 0.01, since=20.0)


def test_a_run_of_messages_on_another_time_base_is_timed_from_the_jump():
    """Stamps 100 s behind the node's clock, before and after the clock jumps back: the offset is reported once it
    lasted CLOCK_OFFSET_SUSTAINED s after the jump (before, not until the clock passed the run's old start)."""
    st = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    for k in range(15):  # 0.5 s far off, then the jump
        st.receive(-80.0 + k / 30, now=20.0 + k / 30)
    assert st.clock_offset() is None
    for k in range(round((CLOCK_OFFSET_SUSTAINED + 0.2) * 30)):
        st.receive(-95.0 + k / 30, now=5.0 + k / 30)
    assert st.clock_offset() == pytest.approx(100.0)


def test_the_source_counts_listening_from_the_jump():
    """A topic that never sent anything: stalled stall_timeout after the node started listening, or after the clock
    jumped back to before that."""
    pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")
    from ocular_skill.config import OcularConfig, RosConfig
    from ocular_skill.ros.source import RosFrameSource

    source = RosFrameSource(OcularConfig(ros=RosConfig(stall_timeout=0.5)), skeleton_source="markers")
    source.listening_since = 22.0  # (listen() on a node reads the node's clock)
    assert source.check_stalls(22.4) == []
    assert source.check_stalls(5.0) == []  # the clock jumped back
    assert source.check_stalls(5.6) == ["colour", "depth", "camera_info", "skeleton"]
    assert all(r.stalled for r in source.reports(5.6).values())
