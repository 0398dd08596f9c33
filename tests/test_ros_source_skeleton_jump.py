"""The node's live source when only the skeleton topic's stamps jump back (the body tracker restarted on a new time
base, the camera kept its own): its callbacks fed directly (a stand-in node for the clock and the log, no ROS
graph). /diagnostics' skeleton row says why no skeleton is associated any more; the warning is throttled."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")

from rclpy.serialization import serialize_message
from ros_support import StandInNode

from ocular_skill.types import JOINTS, CameraIntrinsics, Skeleton

pytestmark = pytest.mark.ros

MS = 1_000_000
S = 1_000_000_000
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)


def test_a_tracker_restarted_on_its_own_time_base_is_reported_in_the_skeleton_row():
    from ocular_skill.config import OcularConfig
    from ocular_skill.messages import (
        camera_info_message,
        color_message,
        depth_message,
        marker_array_message,
        python_message_class,
    )
    from ocular_skill.messages.pairing import SKIP_SKELETON_TIME_BASE
    from ocular_skill.ros.outgoing import topic_status
    from ocular_skill.ros.source import RosFrameSource

    f = python_message_class
    person = Skeleton(joints={n: np.array([0.01 * i, -0.02 * i, 1.5]) for i, n in enumerate(JOINTS)}, user_id=1)
    source = RosFrameSource(OcularConfig())
    node = StandInNode()
    source.node = node  # not attach(): no callback group, no subscriptions
    rng = np.random.default_rng(7)
    camera = [100 * S + i * 33 * MS for i in range(150)]  # 5 s
    tracker = camera[:60] + [5 * S + i * 33 * MS for i in range(90)]  # the tracker restarts after 2 s
    got = []
    for c, t in zip(camera, tracker, strict=True):
        node.now_ns = c
        source._on_camera_info(camera_info_message(f, K, c, "cam"))
        source._on_raw_markers(serialize_message(marker_array_message(f, [person], t, "cam")))
        source._on_depth(depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), c, "cam"))
        source._on_color(color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), c, "cam"))
        got.append(source.latest())  # the tree's tick: the skeleton arrays are decoded for the frame it takes
    assert all(sk is not None for _, sk in got[5:60]) and all(sk is None for _, sk in got[80:])
    st = source.stats["skeleton"]
    assert st.dropped[SKIP_SKELETON_TIME_BASE] >= 80, st.dropped
    status = topic_status("ocular", "skeleton", source.reports(camera[-1] * 1e-9)["skeleton"], "active")
    assert f"dropped (most: {SKIP_SKELETON_TIME_BASE})" in status.message, status.message
    said = [w for w in node.warnings if SKIP_SKELETON_TIME_BASE in w]
    assert said and said[0].startswith(f"{source.topics['skeleton']}: dropped: {SKIP_SKELETON_TIME_BASE}: stamped 5.")
    assert len(said) <= 1 + (camera[-1] - camera[60]) / S / source.ros.warn_period  # throttled
