"""Helpers of the ROS tests: a domain id per test process, synthetic frames as ROS messages, bounded spinning.

Loopback only (tests/conftest.py sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``); every wait has a deadline.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

DOMAIN_ID = 40 + os.getpid() % 20
"""ROS_DOMAIN_ID of this test process (40-59): parallel runs of the suite do not hear each other."""

FRAME_ID = "camera_color_optical_frame"


def ros_env() -> dict[str, str]:
    """The environment of a child process in this test's ROS domain (loopback discovery)."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` s pass; returns whether it held."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=step)
    return condition()


def raw_image(stamp_ns: int, pixels: np.ndarray, encoding: str, frame_id: str = FRAME_ID) -> Any:
    from sensor_msgs.msg import Image

    a = np.ascontiguousarray(pixels)
    msg = Image(height=a.shape[0], width=a.shape[1], encoding=encoding, is_bigendian=0, step=a.strides[0],
                data=a.tobytes())
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


@dataclass
class FrameMessages:
    """One synthetic frame as the four messages a camera and a body tracker publish."""

    stamp_ns: int
    color: Any
    depth: Any
    camera_info: Any
    markers: Any


def frame_messages(item: Any, stamp_ns: int | None = None) -> FrameMessages:
    """A :class:`~ocular_skill.replay.session.SessionFrame` as rgb8 + 16UC1 Images, CameraInfo and the Azure
    Kinect MarkerArray (the shared builders of :mod:`ocular_skill.messages`, image data passed as bytes)."""
    from ocular_skill.messages.camera_info import camera_info_message
    from ocular_skill.messages.factory import python_message_class
    from ocular_skill.messages.images import depth_pixels
    from ocular_skill.messages.skeletons import marker_array_message

    ns = round(item.frame.stamp * 1e9) if stamp_ns is None else stamp_ns
    skeletons = [item.skeleton] if item.skeleton is not None else []
    return FrameMessages(
        ns,
        raw_image(ns, item.frame.color, "rgb8"),
        raw_image(ns, depth_pixels(item.frame.depth, "16UC1"), "16UC1"),
        camera_info_message(python_message_class, item.frame.intrinsics, ns, FRAME_ID),
        marker_array_message(python_message_class, skeletons, ns, FRAME_ID),
    )


def clock_message(stamp_ns: int) -> Any:
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


class Camera:
    """A feeder node: publishes frames on the default topics (reliable) and ``/clock``; waits for matching."""

    def __init__(self, node: Any) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image
        from visualization_msgs.msg import MarkerArray

        from ocular_skill.config import RosConfig

        r, qos = RosConfig(), QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node = node
        self.color = node.create_publisher(Image, r.color_topic, qos)
        self.depth = node.create_publisher(Image, r.depth_topic, qos)
        self.info = node.create_publisher(CameraInfo, r.camera_info_topic, qos)
        self.markers = node.create_publisher(MarkerArray, r.skeleton_topic, qos)
        self.clock = node.create_publisher(Clock, "/clock", qos)

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in (self.color, self.depth, self.info, self.markers))

    def publish(self, m: FrameMessages, *, color: bool = True, clock: bool = True) -> None:
        self.info.publish(m.camera_info)  # first: a frame pairs with the newest CameraInfo at or before it
        if color:
            self.color.publish(m.color)
        self.depth.publish(m.depth)
        self.markers.publish(m.markers)
        if clock:
            self.clock.publish(clock_message(m.stamp_ns))

    def publish_clock(self, stamp_ns: int) -> None:
        self.clock.publish(clock_message(stamp_ns))
