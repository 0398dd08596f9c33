"""CameraInfo sent once (an on-change driver) on the node's live source, over a real ROS graph: a latched one sent
before the node subscribed is delivered, a volatile publisher appearing after the subscription still matches, and
the CameraInfo held is kept over a deactivate/activate (unlisten/listen). Every wait is bounded."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")

from ros_support import listener_node, spin_until

from ocular_skill.types import CameraIntrinsics

pytestmark = pytest.mark.ros

MS = 1_000_000
K = CameraIntrinsics(fx=50.0, fy=50.0, cx=32.0, cy=24.0, width=64, height=48)


class Rig:
    """A host node with a :class:`RosFrameSource` and a camera node in one executor."""

    def __init__(self, node: Any, executor: Any) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image

        from ocular_skill.config import OcularConfig
        from ocular_skill.ros.source import RosFrameSource

        self.config = OcularConfig()
        self.host, self.executor = node, executor
        self.cam = rclpy.create_node("ocular_test_camera_once", context=node.context)
        executor.add_node(self.cam)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        r = self.config.ros
        self.color = self.cam.create_publisher(Image, r.color_topic, qos)
        self.depth = self.cam.create_publisher(Image, r.depth_topic, qos)
        self.info: Any = None
        self.source = RosFrameSource(self.config, skeleton_source="depth")
        self.source.attach(node)
        self.stamp = 10_000 * MS
        self.rng = np.random.default_rng(0)

    def info_publisher(self, latched: bool) -> Any:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo

        durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=durability)
        self.info = self.cam.create_publisher(CameraInfo, self.config.ros.camera_info_topic, qos)
        return self.info

    def publish_info(self) -> None:
        from ocular_skill.messages import camera_info_message, python_message_class

        self.info.publish(camera_info_message(python_message_class, K, self.stamp, "cam"))

    def matched(self) -> bool:
        pubs = [self.color, self.depth] + ([self.info] if self.info is not None else [])
        return all(p.get_subscription_count() > 0 for p in pubs)

    def frames(self, n: int) -> bool:
        """Publish ``n`` frames; whether the source paired ``n`` more (bounded wait)."""
        from ocular_skill.messages import color_message, depth_message, python_message_class

        f = python_message_class
        before = self.source.frames
        for _ in range(n):
            self.stamp += 33 * MS
            self.color.publish(color_message(f, self.rng.integers(0, 255, (48, 64, 3), dtype=np.uint8),
                                             self.stamp, "cam"))
            self.depth.publish(depth_message(f, self.rng.uniform(0.5, 2, (48, 64)).astype(np.float32),
                                             self.stamp, "cam"))
            self.spin(lambda: False, 0.02)
        # pairing holds the newest colour until the next depth: n - 1 frames are certain
        return self.spin(lambda: self.source.frames - before >= n - 1, 5.0)

    def spin(self, condition: Any, timeout: float) -> bool:
        return spin_until(self.executor, condition, timeout)

    def close(self) -> None:
        self.source.detach()
        self.executor.remove_node(self.cam)
        self.cam.destroy_node()


@pytest.fixture
def rig() -> Iterator[Rig]:
    with listener_node("ocular_test_host_once") as (_ctx, node, executor):
        r = Rig(node, executor)
        try:
            yield r
        finally:
            r.close()


def test_a_latched_camera_info_sent_before_the_node_listened_is_received(rig):
    """The reviewer's case A: the driver latched its CameraInfo before the node activated; a volatile subscription
    never got it and every frame was dropped as 'no CameraInfo yet'."""
    rig.info_publisher(latched=True)
    rig.publish_info()
    rig.spin(lambda: False, 0.3)  # sent to nobody: only the publisher keeps it
    assert rig.spin(lambda: bool(rig.host.get_publishers_info_by_topic(rig.config.ros.camera_info_topic)), 5.0)
    rig.source.listen()
    assert rig.spin(rig.matched, 5.0)
    assert rig.spin(lambda: rig.source.stats["camera_info"].received == 1, 5.0)
    assert rig.frames(6), rig.source.stats["camera_info"].dropped


def test_a_volatile_publisher_appearing_after_the_subscription_is_heard(rig):
    """rclpy's BEST_AVAILABLE durability, with no publisher discovered yet, resolves to transient-local, which a
    volatile CameraInfo publisher (most drivers) never matches: the subscription must stay volatile then."""
    rig.source.listen()
    rig.info_publisher(latched=False)
    assert rig.spin(rig.matched, 5.0)
    rig.publish_info()
    assert rig.spin(lambda: rig.source.stats["camera_info"].received == 1, 5.0)
    assert rig.frames(6)


def test_a_latched_driver_up_after_the_node_is_heard_by_the_periodic_check(rig):
    """The node subscribed first (volatile); the latched driver came later and its one message went before the two
    matched: while no CameraInfo is held, check_stalls subscribes again transient-local and gets it."""
    rig.source.listen()
    rig.info_publisher(latched=True)
    rig.publish_info()  # most likely before the match: lost on a volatile subscription
    assert rig.spin(lambda: bool(rig.host.get_publishers_info_by_topic(rig.config.ros.camera_info_topic)), 5.0)
    rig.source.check_stalls(rig.source._now())
    assert rig.spin(lambda: rig.source.stats["camera_info"].received >= 1, 5.0)
    assert rig.frames(6)


def test_the_camera_info_held_is_kept_over_deactivate_and_activate(rig):
    """The reviewer's case C: CameraInfo sent once after listen(), then unlisten/listen (what on_deactivate /
    on_activate do): the frames after it still pair, and camera_info does not count as stalled."""
    rig.info_publisher(latched=False)
    rig.source.listen()
    assert rig.spin(rig.matched, 5.0)
    rig.publish_info()
    assert rig.spin(lambda: rig.source.stats["camera_info"].received == 1, 5.0)
    assert rig.frames(6)
    rig.source.unlisten()
    rig.source.listen()
    assert rig.spin(rig.matched, 5.0)
    assert rig.source.stats["camera_info"].received == 0 and rig.source.info_kept
    assert rig.frames(6), rig.source.stats["camera_info"].dropped
    now = rig.source._now() + 10 * rig.config.ros.stall_timeout
    assert "camera_info" not in rig.source.check_stalls(now)


def test_an_invalid_camera_info_kept_over_deactivate_does_not_hide_the_stall(rig):
    """Only a valid CameraInfo kept over unlisten/listen stops camera_info counting as stalled: a kept invalid one
    (its reason) serves no frame, so /diagnostics must still report the topic."""
    from ocular_skill.messages import camera_info_message, python_message_class

    rig.source.listen()
    bad = camera_info_message(python_message_class, K, rig.stamp, "cam")
    bad.k = [0.0] * 9  # focal lengths 0
    rig.source._on_camera_info(bad)
    assert isinstance(rig.source._sync.infos.values[-1], str)
    rig.source.unlisten()
    rig.source.listen()
    assert not rig.source.info_kept
    now = rig.source._now() + 10 * rig.config.ros.stall_timeout
    assert "camera_info" in rig.source.check_stalls(now)
