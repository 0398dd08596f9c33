"""What live pairing holds when a stream dies (images waiting for a partner span at most PENDING_SPAN of stamps,
and the source forgets them on unlisten), and images stamped exactly 0 (skipped, counted, live and in a bag)."""

from __future__ import annotations

import numpy as np
import pytest

from ocular_skill.messages.pairing import (
    PENDING_SPAN,
    SKIP_COLOR_WAITED,
    SKIP_ZERO_STAMP,
    STAMP_JUMP_BACK,
    StampPairer,
)
from ocular_skill.types import CameraIntrinsics

MS = 1_000_000
S = 1_000_000_000
EPOCH = 1_700_000_000 * S
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)


def stream(start_ns: int, n: int) -> list[int]:
    return [start_ns + i * 33 * MS for i in range(n)]


def test_a_dead_depth_stream_keeps_at_most_pending_span_of_colour():
    """The reviewer's case: 60 queued 1280x720 colour images (2 s, 160 MB) while depth never came."""
    details: list[str] = []
    p: StampPairer[int] = StampPairer(20 * MS, lambda r, k, s, d: details.append(d) if r == SKIP_COLOR_WAITED
                                      else None, max_pending=60, jump_back_ns=S, max_span_ns=round(PENDING_SPAN * S))
    for s in stream(10 * S, 200):
        assert p.add("colour", s, s) == []
        q = p.queues["colour"]
        assert q[-1][0] - q[0][0] <= PENDING_SPAN * S
    assert len(p.queues["colour"]) <= PENDING_SPAN * 30 + 1
    assert len(details) >= 200 - 16 and details[0].startswith("the newest colour stamped")


def test_a_depth_stream_arriving_late_within_the_span_still_pairs():
    p: StampPairer[int] = StampPairer(20 * MS, lambda *a: None, max_pending=60, max_span_ns=round(PENDING_SPAN * S))
    stamps = stream(10 * S, 60)
    got = []
    lag = 9  # depth arrives 9 frames (0.3 s) after its colour
    for i, s in enumerate(stamps + [stamps[-1] + 33 * MS * k for k in range(1, lag + 1)]):
        got += p.add("colour", s, s)
        if i >= lag:
            d = stamps[i - lag] + 2 * MS if i - lag < len(stamps) else None
            if d is not None:
                got += p.add("depth", d, d)
    assert len(got) >= 59


def _sync_frames(history: int | None, stamps: list[int]) -> tuple[list, object]:
    pytest.importorskip("sensor_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from ocular_skill.config import SyncConfig
    from ocular_skill.messages import FrameSync, camera_info_message, color_message, depth_message
    from ocular_skill.messages import python_message_class as f

    rng = np.random.default_rng(5)
    sync = FrameSync(SyncConfig(), history=history, jump_back=STAMP_JUMP_BACK if history else None)
    got = []
    for s in stamps:
        sync.add_camera_info(camera_info_message(f, K, s, "cam"))
        got += sync.add_image("depth", depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), s, "cam"))
        got += sync.add_image("colour", color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "cam"))
    got += sync.flush()
    return got, sync


@pytest.mark.ros
@pytest.mark.parametrize("history", [None, 60], ids=["bag", "live"])
def test_a_first_frame_stamped_zero_in_an_epoch_stream_is_skipped(history):
    """The bag reviewer's case: the first frame stamped 0 (a driver not yet synced) made the recording start at 0,
    every later time 1.7e9 s after it."""
    got, sync = _sync_frames(history, [0, *stream(EPOCH, 10)])
    assert got and all(g.stamp_ns >= EPOCH for g in got)
    assert sync.skipped[SKIP_ZERO_STAMP] == 2  # its colour and its depth  # type: ignore[attr-defined]


@pytest.mark.ros
@pytest.mark.parametrize("history", [None, 60], ids=["bag", "live"])
def test_a_time_base_starting_at_zero_keeps_its_first_frame(history):
    """A simulation or a synthetic bag starts at 0: that frame is no glitch (the image after it is 33 ms later)."""
    got, sync = _sync_frames(history, stream(0, 10))
    assert [g.stamp_ns for g in got] == stream(0, 10), sync.skipped  # type: ignore[attr-defined]


@pytest.mark.ros
@pytest.mark.parametrize("zeros", [1, 2, 3])
@pytest.mark.parametrize("history", [None, 60], ids=["bag", "live"])
def test_several_leading_frames_stamped_zero_in_an_epoch_stream_are_all_skipped(history, zeros):
    """A second image stamped 0 while one is held sent the held one to the pairer: the first frame was stamped 0."""
    got, sync = _sync_frames(history, [0] * zeros + stream(EPOCH, 10))
    assert [g.stamp_ns for g in got] == stream(EPOCH, 10)
    assert sync.skipped[SKIP_ZERO_STAMP] == 2 * zeros  # colour and depth of each  # type: ignore[attr-defined]


@pytest.mark.ros
@pytest.mark.parametrize("history", [None, 60], ids=["bag", "live"])
def test_a_time_base_starting_at_zero_with_a_repeated_zero_keeps_one_frame_at_zero(history):
    got, sync = _sync_frames(history, [0, *stream(0, 10)])
    assert [g.stamp_ns for g in got] == stream(0, 10), sync.skipped  # type: ignore[attr-defined]
    assert not sync.skipped[SKIP_ZERO_STAMP]  # type: ignore[attr-defined]


@pytest.mark.ros
@pytest.mark.parametrize("history", [None, 60], ids=["bag", "live"])
def test_a_recording_of_only_frames_stamped_zero_keeps_one(history):
    got, sync = _sync_frames(history, [0, 0, 0])
    assert [g.stamp_ns for g in got] == [0] and not sync.skipped[SKIP_ZERO_STAMP]  # type: ignore[attr-defined]


@pytest.mark.ros
@pytest.mark.parametrize("history", [None, 60], ids=["bag", "live"])
def test_a_frame_stamped_zero_amid_an_epoch_stream_is_skipped(history):
    got, sync = _sync_frames(history, [*stream(EPOCH, 5), 0, *stream(EPOCH + S // 5, 5)])
    assert len(got) == 10 and all(g.stamp_ns >= EPOCH for g in got)
    assert sync.skipped[SKIP_ZERO_STAMP] == 2  # type: ignore[attr-defined]


@pytest.mark.ros
def test_unlisten_forgets_the_images_waiting_for_a_partner():
    pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")
    from ocular_skill.config import OcularConfig
    from ocular_skill.messages import color_message, python_message_class
    from ocular_skill.ros.source import RosFrameSource

    source = RosFrameSource(OcularConfig(), skeleton_source="depth")
    rng = np.random.default_rng(6)
    for s in stream(10 * S, 5):
        source._on_color(color_message(python_message_class, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "c"))
    assert len(source._sync.pairer.queues["colour"]) == 5
    source.unlisten()
    assert not any(source._sync.pairer.queues.values())
    assert not source.stats["colour"].dropped  # none given up yet (0.13 s of stamps)
    assert not any(source._sync._zero.values())


@pytest.mark.ros
def test_the_live_source_counts_colour_given_up_for_a_dead_depth_as_superseded():
    """The colour images given up are not colour drops (a WARN on a healthy topic): depth, silent, is the one
    /diagnostics reports, as stalled."""
    pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")
    from ocular_skill.config import OcularConfig
    from ocular_skill.messages import color_message, python_message_class
    from ocular_skill.ros.source import RosFrameSource

    source = RosFrameSource(OcularConfig(), skeleton_source="depth")
    rng = np.random.default_rng(7)
    for s in stream(10 * S, 60):  # 2 s of colour, no depth
        source._on_color(color_message(python_message_class, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "c"))
    colour = source.stats["colour"]
    assert not colour.dropped and colour.superseded >= 60 - 16
    assert len(source._sync.pairer.queues["colour"]) <= 16


def _lagging_source_frames(max_age: float | None, lag: int) -> int:
    """Frames the live source pairs from 120 colour images at 30 Hz whose depth comes ``lag`` frames later."""
    pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")
    from dataclasses import replace

    from ocular_skill.config import OcularConfig
    from ocular_skill.messages import camera_info_message, color_message, depth_message
    from ocular_skill.messages import python_message_class as f
    from ocular_skill.ros.source import RosFrameSource

    cfg = OcularConfig()
    if max_age is not None:
        cfg = replace(cfg, intake=replace(cfg.intake, max_age=max_age))
    source = RosFrameSource(cfg, skeleton_source="depth")
    rng = np.random.default_rng(8)
    stamps = stream(10 * S, 120)
    source._on_camera_info(camera_info_message(f, K, stamps[0], "c"))
    for i, s in enumerate(stamps):
        source._on_color(color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "c"))
        if i >= lag:
            d = stamps[i - lag] + 2 * MS
            source._on_depth(depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), d, "c"))
    return source.frames


@pytest.mark.ros
def test_a_depth_lag_within_intake_max_age_pairs_every_frame_live():
    """The reviewer's case: depth 0.6 s behind colour with intake.max_age raised to 1.0 s: such a frame is not stale
    to the tree, so the live source waits max(PENDING_SPAN, intake.max_age) for it (a fixed 0.5 s paired none)."""
    assert _lagging_source_frames(1.0, 18) == 120 - 18


@pytest.mark.ros
def test_by_default_the_live_source_waits_at_most_pending_span():
    assert _lagging_source_frames(None, 9) == 120 - 9  # 0.3 s late: paired
    assert _lagging_source_frames(None, 18) == 0  # 0.6 s > PENDING_SPAN (and > the default intake.max_age 0.5 s)
