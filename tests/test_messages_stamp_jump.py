"""Live image streams whose stamps jump back (a restarted driver, a looped bag, frames after one stamped far in
the future): pairing restarts from the new time base instead of dropping every later frame as "went backwards"."""

from __future__ import annotations

import numpy as np
import pytest

from ocular_skill.messages.pairing import (
    SKIP_COLOR_BACKWARDS,
    SKIP_COLOR_UNPAIRED,
    SKIP_STAMPS_JUMPED,
    STAMP_JUMP_BACK,
    StampPairer,
)
from ocular_skill.types import CameraIntrinsics

MS = 1_000_000
S = 1_000_000_000
HOUR = 3600 * S


def pairer(jump_back_ns: int | None) -> tuple[StampPairer[int], list[tuple[str, str, int]]]:
    skips: list[tuple[str, str, int]] = []
    return StampPairer(10 * MS, lambda reason, stream, stamp, detail: skips.append((reason, stream, stamp)),
                       max_pending=60, jump_back_ns=jump_back_ns), skips


def feed(p: StampPairer[int], stamps: list[int]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for s in stamps:
        out += p.add("colour", s, s)
        out += p.add("depth", s + 2 * MS, s + 2 * MS)
    return out


def stream(start_ns: int, n: int) -> list[int]:
    return [start_ns + i * 33 * MS for i in range(n)]


def test_after_one_frame_stamped_an_hour_ahead_the_stream_pairs_again():
    p, skips = pairer(round(STAMP_JUMP_BACK * S))
    assert len(feed(p, stream(100 * S, 5))) == 4  # the last colour waits for a nearer depth
    feed(p, [100 * S + HOUR])
    got = feed(p, stream(101 * S, 10))
    assert len(got) >= 8 and all(c < 102 * S for c, _ in got[-8:])
    assert sum(r == SKIP_STAMPS_JUMPED for r, _, _ in skips) == 1  # once: both streams restart with it
    assert not any(r == SKIP_COLOR_BACKWARDS for r, _, _ in skips)


def test_a_looped_recording_pairs_on_its_second_pass_and_a_late_message_is_still_dropped():
    p, skips = pairer(round(STAMP_JUMP_BACK * S))
    first = feed(p, stream(10 * S, 60))
    second = feed(p, stream(10 * S, 60))  # the clock jumped back 2 s to the start
    assert len(first) == 59 and len(second) >= 58
    assert p.add("colour", 10 * S + 30 * 33 * MS, 0) == []  # 1 s back: late, not a new time base
    assert skips[-1][0] == SKIP_COLOR_BACKWARDS
    assert (SKIP_COLOR_UNPAIRED, "colour", 10 * S + 59 * 33 * MS) in skips  # the first pass's last, given up


def test_without_jump_back_a_bag_drops_every_frame_after_the_jump_as_before():
    p, skips = pairer(None)
    feed(p, stream(100 * S, 5) + [100 * S + HOUR])
    assert feed(p, stream(101 * S, 10)) == []
    assert sum(r == SKIP_COLOR_BACKWARDS for r, _, _ in skips) == 10


@pytest.mark.ros
def test_the_node_source_pairs_again_after_a_frame_from_the_future():
    pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")
    from ocular_skill.config import OcularConfig
    from ocular_skill.messages import camera_info_message, color_message, depth_message, python_message_class
    from ocular_skill.ros.source import RosFrameSource

    k = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)
    rng = np.random.default_rng(1)
    source = RosFrameSource(OcularConfig(), skeleton_source="depth")  # no node: callbacks fed directly
    f = python_message_class

    def frame(stamp_ns: int) -> None:
        source._on_camera_info(camera_info_message(f, k, stamp_ns, "cam"))
        source._on_depth(depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), stamp_ns, "cam"))
        source._on_color(color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), stamp_ns, "cam"))

    for s in stream(100 * S, 3) + [100 * S + HOUR] + stream(101 * S, 5):
        frame(s)
    synced = source._latest
    assert synced is not None and 101 * S < synced.stamp_ns < 102 * S
    assert [source.stats[s].dropped[SKIP_STAMPS_JUMPED] for s in ("colour", "depth")] == [0, 1]  # depth came first


@pytest.mark.ros
def test_a_looped_stream_gets_its_camera_info_and_skeletons_on_the_second_pass():
    """The CameraInfo and skeleton histories are full of the first pass's stamps when the stamps jump back: they
    are forgotten, so the second pass's own are kept (a full history evicts the oldest by stamp: every new one)."""
    pytest.importorskip("sensor_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from ocular_skill.config import SyncConfig
    from ocular_skill.messages import FrameSync, camera_info_message, color_message, depth_message
    from ocular_skill.messages import python_message_class as f
    from ocular_skill.types import JOINTS, Skeleton

    k = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)
    rng = np.random.default_rng(2)
    sync = FrameSync(SyncConfig(), history=60, jump_back=STAMP_JUMP_BACK)
    person = Skeleton(joints={n: np.array([0.0, 0.0, 1.5]) for n in JOINTS}, confidence={n: 1.0 for n in JOINTS},
                      stamp=0.0, user_id=1)
    got = []
    for s in stream(10 * S, 90) + stream(10 * S, 90):  # 3 s, twice
        sync.add_camera_info(camera_info_message(f, k, s, "cam"))
        sync.add_skeleton(s, person)
        got += sync.add_image("depth", depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), s, "cam"))
        got += sync.add_image("colour", color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "cam"))
    assert len(got) >= 175, sync.skipped
    assert all(g.skeleton is not None for g in got[95:]), sync.skipped


@pytest.mark.ros
@pytest.mark.parametrize(("height", "width", "step", "data", "detail"), [
    (0, 0, 0, b"", "image is 0x0"),
    (2, 3, 8, bytes(16), "step 8 is less than width 3 x 3 bytes per pixel"),
    (2, 3, 9, bytes(17), "data is 17 bytes, step 9 x height 2 = 18"),
])
def test_a_bad_image_buffer_is_skipped_under_a_reason_that_fits_every_case(height, width, step, data, detail):
    """The reason /diagnostics counts (one key for every buffer problem) must not say "data length" when the
    size or the step is what is wrong; the detail says which."""
    pytest.importorskip("sensor_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from sensor_msgs.msg import Image

    from ocular_skill.messages import FrameSync
    from ocular_skill.messages.pairing import SKIP_COLOR_DATA

    skips: list[tuple[str, str]] = []
    sync = FrameSync(on_skip=lambda reason, stream, stamp, d: skips.append((reason, d)), history=4)
    assert sync.add_image("colour", Image(height=height, width=width, encoding="rgb8", step=step, data=data)) == []
    assert skips == [(SKIP_COLOR_DATA, detail)]
    assert "size" in SKIP_COLOR_DATA and "step" in SKIP_COLOR_DATA


@pytest.mark.ros
def test_a_frame_stamped_zero_keeps_a_camera_info_sent_once():
    """An on-change CameraInfo publisher sends it once; a glitch frame stamped 0 restarts the pairing, which keeps
    the camera's intrinsics for the frames after it."""
    pytest.importorskip("sensor_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from ocular_skill.config import SyncConfig
    from ocular_skill.messages import FrameSync, camera_info_message, color_message, depth_message
    from ocular_skill.messages import python_message_class as f

    k = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)
    rng = np.random.default_rng(3)
    sync = FrameSync(SyncConfig(), history=60, jump_back=STAMP_JUMP_BACK)
    sync.add_camera_info(camera_info_message(f, k, 10 * S, "cam"))
    got = []
    for s in stream(10 * S, 10) + [0] + stream(11 * S, 10):
        got += sync.add_image("depth", depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), s, "cam"))
        got += sync.add_image("colour", color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "cam"))
    assert sum(g.stamp_ns >= 11 * S for g in got) >= 9, sync.skipped
    assert all(g.frame.intrinsics == k for g in got)
