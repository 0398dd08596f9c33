"""Diagnostics bookkeeping (tick rate, overruns, received vs expected) and the outgoing message builders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ocular_skill.ros.stats import Throttle, TickStats, TopicStats


def test_tick_stats_rate_p95_and_overruns():
    s = TickStats(target_hz=30.0)
    t = 100.0
    for i in range(60):  # 2 s at 30 Hz, every tenth tick 50 ms long
        s.record(t, 0.05 if i % 10 == 0 else 0.01)
        t += 1 / 30
    r = s.report(t)
    assert r.rate_hz == pytest.approx(30.0, abs=1.5)
    assert r.overruns == 6 and r.overruns_recent == 3 and r.ticks == 60
    assert r.p95_ms == pytest.approx(50.0, abs=1e-6) and r.max_ms == pytest.approx(50.0)
    assert s.report(t) == r  # reading does not reset anything
    assert s.report(t + 5).rate_hz == 0.0  # nothing ticked in the last second


def test_topic_stats_expected_from_stamps_counts_losses():
    st = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    rng = np.random.default_rng(0)
    stamps = [i / 30 for i in range(300) if rng.random() < 0.4 or i in (0, 299)]  # a lossy transport
    for k, s in enumerate(stamps):
        st.receive(s, now=k * 0.05)
    assert st.received == len(stamps)
    assert st.expected() == pytest.approx(300, abs=3)
    rep = st.report(now=len(stamps) * 0.05, since=0.0)
    assert rep.expected is not None and rep.received < 0.5 * rep.expected and not rep.stalled


def test_topic_stall_before_and_after_messages():
    st = TopicStats("/x", stall_timeout=1.0)
    assert not st.stalled(now=10.5, since=10.0) and st.stalled(now=11.5, since=10.0)
    st.receive(11.0, now=11.6)
    assert not st.stalled(now=12.0, since=10.0) and st.stalled(now=12.7, since=10.0)
    assert st.age(12.7) == pytest.approx(1.1)


def test_throttle_lets_one_through_per_period_and_key():
    th = Throttle(5.0)
    assert th.ready("a", 0.0) and not th.ready("a", 1.0) and th.ready("b", 1.0)
    assert th.ready("a", 5.0) and th.suppressed["a"] == 1


@pytest.mark.ros
def test_outgoing_payloads_and_markers():
    from std_msgs.msg import Header
    from visualization_msgs.msg import Marker

    from ocular_skill.perception.vote import CuePart, Decision
    from ocular_skill.ros import outgoing

    d = Decision("cup", 0.8, {"cup": 0.8, "box": 0.1},
                 {"orb": CuePart("orb", "cup", 0.7, 30, 0.43), "shape": CuePart("shape", "box", 0.5, 12, 0.29)},
                 42, "cup leads", 12.5)
    r = json.loads(outgoing.result_json(d, 12.5))
    assert r["label"] == "cup" and r["confidence"] == pytest.approx(0.8) and r["stamp"] == 12.5
    assert r["cues"]["orb"] == {"label": "cup", "score": 0.7, "frames": 30, "weight": 0.43}
    assert r["cues"]["shape"]["label"] == "box"
    e = json.loads(outgoing.event_json(3.0, "view_captured", {"name": "cup", "views": 2, "total": 5}))
    assert e["event"] == "view_captured" and e["text"] == "view 2 of 5 captured for 'cup'" and e["time"] == 3.0
    h = Header(frame_id="rgb_camera_link")
    m = outgoing.roi_markers(h, np.array([0.0, 0.0, 1.0]), np.array([0.2, 0.2, 1.1]), np.array([0.1, 0.1, 1.05]),
                             "cup 0.80", "named")
    box, text = m.markers
    assert box.type == Marker.CUBE and box.pose.position.z == pytest.approx(1.05) and box.scale.x == pytest.approx(0.2)
    assert text.type == Marker.TEXT_VIEW_FACING and text.text == "cup 0.80"
    assert text.pose.position.y == pytest.approx(0.1 - outgoing.TEXT_ABOVE_HAND)  # above the hand (optical -y)
    p = outgoing.centroid_point(h, np.array([[0, 0, 1], [0.2, 0, 1], [np.nan, 0, 0]], float))
    assert p is not None and (p.point.x, p.point.z) == (pytest.approx(0.1), pytest.approx(1.0))
    assert outgoing.centroid_point(h, np.zeros((0, 3))) is None
    img = outgoing.rgb8_image(h, np.full((4, 6, 3), 7, np.uint8))
    assert (img.width, img.height, img.step, len(img.data)) == (6, 4, 18, 72)


def test_tick_report_while_another_thread_records():
    """A host on a multi-threaded executor may tick (append) while the diagnostics timer reports: no "deque
    mutated during iteration". A 1 us GIL switch interval makes the race show within a second (6 errors/s
    measured before the snapshot)."""
    import sys
    import threading
    import time

    stats = TickStats(30.0)
    stop = threading.Event()

    def tick() -> None:
        t = 0.0
        while not stop.is_set():
            t += 0.001
            stats.record(t, 0.001)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    thread = threading.Thread(target=tick, daemon=True)
    errors = []
    try:
        thread.start()
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            try:
                stats.report(1e9)
            except RuntimeError as exc:
                errors.append(str(exc))
    finally:
        stop.set()
        thread.join(5.0)
        sys.setswitchinterval(interval)
    assert stats.ticks > 0 and errors == []


def test_expected_counts_survive_a_frame_stamped_ahead_and_a_restarted_time_base():
    """One frame stamped an hour ahead must not make every later report a 99 % loss, and a looped bag (stamps back
    to the start) must not stop the expected count growing."""
    st = TopicStats("/camera/color/image_raw", stall_timeout=1.0)
    stamps = [100 + i / 30 for i in range(60)] + [100 + 3600.0] + [102 + i / 30 for i in range(60)]
    stamps += [100 + i / 30 for i in range(60)]  # the clock jumped back to the start
    for k, s in enumerate(stamps):
        st.receive(s, now=k / 30)
    assert st.expected() == pytest.approx(len(stamps), abs=35)  # the hour counts as 1 s of frames, not 108000
