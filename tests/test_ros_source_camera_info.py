"""A bad CameraInfo on the node's live source (its callbacks fed directly, no ROS graph): the message is counted
once in the camera_info topic's statistics, with the reason it is invalid, and the frames it makes unusable are
counted on the colour topic (they are frames lost, not more CameraInfo messages)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")

from ocular_skill.types import CameraIntrinsics

pytestmark = pytest.mark.ros

MS = 1_000_000
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)


def fx(value: float) -> Callable[[Any], None]:
    def mutate(msg: Any) -> None:
        k = list(msg.k)
        k[0] = value
        msg.k = k

    return mutate


def _source() -> tuple[Any, Callable[..., None]]:
    from ocular_skill.config import OcularConfig
    from ocular_skill.messages import camera_info_message, color_message, depth_message, python_message_class
    from ocular_skill.ros.source import RosFrameSource

    source = RosFrameSource(OcularConfig(), skeleton_source="depth")
    rng = np.random.default_rng(4)
    f = python_message_class

    def frame(stamp_ns: int, info: Callable[[Any], None] | None = None, send_info: bool = True) -> None:
        if send_info:
            msg = camera_info_message(f, K, stamp_ns, "cam")
            if info is not None:
                info(msg)
            source._on_camera_info(msg)
        source._on_depth(depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), stamp_ns, "cam"))
        source._on_color(color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), stamp_ns, "cam"))

    return source, frame


@pytest.mark.parametrize(("bad", "why"), [
    (fx(0.0), "focal lengths must be > 0"),
    (fx(-525.0), "focal lengths must be > 0"),
    (fx(math.nan), "k must be 9 finite numbers"),
    (fx(math.inf), "k must be 9 finite numbers"),
], ids=["fx=0", "fx<0", "fx=nan", "fx=inf"])
def test_a_bad_camera_info_counts_once_with_its_reason(bad, why):
    """The probe's fx=0 CameraInfo read '2 dropped' in /diagnostics: once on arrival ('CameraInfo invalid: <why>')
    and once more ('CameraInfo invalid') for the frame that would have used it."""
    from ocular_skill.messages.pairing import SKIP_BAD_CAMERA_INFO

    source, frame = _source()
    for i in range(5):
        frame(1000 * MS + 33 * i * MS)
    frame(1165 * MS, bad)
    for i in range(6, 12):
        frame(1000 * MS + 33 * i * MS)
    info = source.stats["camera_info"]
    assert info.received == 12 and sum(info.dropped.values()) == 1, info.dropped
    ((reason, _),) = info.dropped.items()
    assert reason.startswith(f"{SKIP_BAD_CAMERA_INFO}: ") and why in reason
    assert source.stats["colour"].dropped == {SKIP_BAD_CAMERA_INFO: 1}  # the one frame it spoilt
    assert source.frames >= 9


def test_a_bad_camera_info_sent_once_counts_once_however_many_frames_it_spoils():
    """An on-change publisher's one bad CameraInfo: '1 received, 1 dropped' on camera_info (not one drop per frame,
    more drops than messages), the frames lost on the colour topic, the node's diagnostics saying why."""
    from ocular_skill.messages.pairing import SKIP_BAD_CAMERA_INFO
    from ocular_skill.ros.outgoing import topic_status

    source, frame = _source()
    frame(1000 * MS, fx(0.0))
    for i in range(1, 11):
        frame(1000 * MS + 33 * i * MS, send_info=False)
    info = source.stats["camera_info"]
    assert (info.received, sum(info.dropped.values())) == (1, 1), info.dropped
    assert source.frames == 0 and source.stats["colour"].dropped[SKIP_BAD_CAMERA_INFO] >= 9
    status = topic_status("ocular", "camera_info", source.reports(2.0)["camera_info"], "active")
    assert "1 dropped (most: CameraInfo invalid: camera intrinsics: focal lengths must be > 0" in status.message


def test_a_camera_info_with_a_wrong_k_size_counts_once():
    """rclpy's CameraInfo has a fixed 9-element ``k``; a bag's message or a duck-typed one may not: same count."""
    from types import SimpleNamespace

    source, frame = _source()
    stamp = SimpleNamespace(sec=1, nanosec=0)
    source._on_camera_info(SimpleNamespace(header=SimpleNamespace(stamp=stamp), k=[60.0, 0.0, 31.5, 1.0], width=8,
                                           height=6))
    frame(1000 * MS + 10 * MS, send_info=False)
    frame(1000 * MS + 43 * MS, send_info=False)
    ((reason, n),) = source.stats["camera_info"].dropped.items()
    assert n == 1 and "k must be 9 finite numbers, got [60.0, 0.0, 31.5, 1.0]" in reason
