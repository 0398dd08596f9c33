"""ROS message <-> core conversions, with no rclpy import: they work on any object with the messages' fields, so
``rosbags``' deserialised messages (the bag reader) and rclpy's messages (the ROS node) share them.

Modules: :mod:`~.names` (type and topic names, :class:`MessageError`), :mod:`~.stamps` (header stamps in ns),
:mod:`~.factory` (message classes by type name), :mod:`~.images` (Image <-> arrays), :mod:`~.camera_info`
(CameraInfo <-> intrinsics), :mod:`~.skeletons` (Azure Kinect MarkerArray, TF), :mod:`~.marker_cdr` (a
serialised MarkerArray's stamp without decoding it), :mod:`~.truth` (ground-truth JSON), :mod:`~.pairing`
(colour/depth pairing, CameraInfo and skeleton association: :class:`FrameSync`), :mod:`~.history` (the stamps
seen, :class:`StampHistory`), :mod:`~.registration` (whether depth is registered to colour).
"""

from ocular_skill.messages.camera_info import camera_info_message, intrinsics_from_camera_info, intrinsics_or_reason
from ocular_skill.messages.factory import header, python_message_class
from ocular_skill.messages.images import (
    COLOR_ENCODINGS,
    DEPTH_ENCODINGS,
    color_message,
    decode_color,
    decode_depth,
    depth_message,
    image_message,
)
from ocular_skill.messages.names import (
    CAMERA_INFO,
    IMAGE,
    MARKER_ARRAY,
    STRING,
    TF_MESSAGE,
    MessageError,
    MessageFactory,
    TopicNames,
)
from ocular_skill.messages.pairing import FrameSync, StampHistory, StampPairer, SyncedFrame
from ocular_skill.messages.skeletons import (
    CONFIDENCE_TEXT,
    MarkerBodies,
    marker_array_message,
    select_person,
    skeletons_from_markers,
    tf_message,
    transforms,
)
from ocular_skill.messages.stamps import header_ns, stamp_to_ns
from ocular_skill.messages.truth import truth_from_json, truth_json, truth_message

__all__ = [
    "CAMERA_INFO",
    "COLOR_ENCODINGS",
    "CONFIDENCE_TEXT",
    "DEPTH_ENCODINGS",
    "IMAGE",
    "MARKER_ARRAY",
    "STRING",
    "TF_MESSAGE",
    "FrameSync",
    "MarkerBodies",
    "MessageError",
    "MessageFactory",
    "StampHistory",
    "StampPairer",
    "SyncedFrame",
    "TopicNames",
    "camera_info_message",
    "color_message",
    "decode_color",
    "decode_depth",
    "depth_message",
    "header",
    "header_ns",
    "image_message",
    "intrinsics_from_camera_info",
    "intrinsics_or_reason",
    "marker_array_message",
    "python_message_class",
    "select_person",
    "skeletons_from_markers",
    "stamp_to_ns",
    "tf_message",
    "transforms",
    "truth_from_json",
    "truth_json",
    "truth_message",
]
