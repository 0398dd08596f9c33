"""ROS message type names, default topic names and the errors of the conversions (no ROS import)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"

MessageFactory = Callable[[str], Any]
"""Message type name (``sensor_msgs/msg/Image``) -> its class: ``typestore.types.__getitem__`` for ``rosbags``,
:func:`~ocular_skill.messages.factory.python_message_class` for rclpy's generated classes."""


class MessageError(ValueError):
    """A message that cannot be converted; ``str()`` is the reason, ``stamp_ns`` the stamp it concerns (if known)."""

    def __init__(self, reason: str, stamp_ns: int | None = None) -> None:
        super().__init__(reason)
        self.stamp_ns = stamp_ns


@dataclass(frozen=True)
class TopicNames:
    """Topic names; the defaults follow common ROS 2 camera drivers (RealSense/Orbbec-style names, Azure Kinect
    body tracking)."""

    color: str = "/camera/color/image_raw"
    depth: str = "/camera/depth/image_raw"
    camera_info: str = "/camera/color/camera_info"
    skeleton: str = "/body_tracking_data"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    truth: str = "/ocular/ground_truth"


DEFAULT_TOPICS = TopicNames()
