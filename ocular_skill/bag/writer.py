"""rosbag2 writer (``rosbags``) for sessions that :class:`~ocular_skill.bag.reader.BagReader` and ROS 2 tools read.

The message contents are :mod:`ocular_skill.messages`' builders over the ROS 2 Jazzy typestore's classes.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

from ocular_skill.bag.common import DEFAULT_TOPICS, BagError, BagTopics, typestore
from ocular_skill.messages import camera_info, images, skeletons
from ocular_skill.messages.factory import header
from ocular_skill.messages.images import DEPTH_ENCODINGS
from ocular_skill.messages.names import CAMERA_INFO, IMAGE, MARKER_ARRAY, STRING, TF_MESSAGE
from ocular_skill.messages.stamps import fmt_ns, stamp_to_ns
from ocular_skill.messages.truth import truth_message
from ocular_skill.session import SessionFrame, Truth
from ocular_skill.types import CameraIntrinsics, Skeleton

SkeletonFormat = Literal["markers", "tf_openni", "tf_rep155"]
SKELETON_FORMATS: tuple[str, ...] = ("markers", "tf_openni", "tf_rep155")
Compression = Literal["none", "zstd"]


class BagWriter:
    """Write :class:`SessionFrame` s as a rosbag2 bag that :class:`~ocular_skill.bag.reader.BagReader` (and ROS 2
    tools) read back.

    Use as a context manager; :meth:`write` one frame at a time (stamps strictly increasing). Per frame: colour
    (``rgb8``/``bgr8``), depth (``16UC1`` mm / ``32FC1`` m), CameraInfo (every frame, as drivers do, or only on
    change), the skeleton (K4ABT markers on ``topics.skeleton``, an empty MarkerArray when nobody is tracked; or TF
    joint frames on ``topics.tf``, nothing when nobody is tracked), and the truth once any frame has one (JSON
    ``null`` for frames without). Every message's log time is its header stamp. The ``write_*`` methods write one
    message each, for hand-made bags (tests, tools). Connections are created on first use, so a bag only lists the
    topics it has. On an exception inside the ``with`` block the bag is still closed (readable up to that frame).

    ``compression="zstd"`` (MCAP chunks / sqlite3 messages, zstd level 3 in ``rosbags``' 1 MiB chunks; ros2 bag
    reads both) makes bags smaller at the price of CPU: ~3x smaller on real frames (0.5 instead of 1.5 MB per 640x480
    frame, benchmarks/bench_bag.py), only 1.43x on the noisy default synthetic session (3016 -> 2109 MB, 3.2x the
    writing CPU); reading decompresses every chunk once per pass. The default here is none; ``ocular synth``
    compresses by default.
    """

    def __init__(
        self,
        path: str | Path,
        topics: BagTopics = DEFAULT_TOPICS,
        *,
        storage: Literal["mcap", "sqlite3"] = "mcap",
        skeleton_format: SkeletonFormat = "markers",
        color_encoding: Literal["rgb8", "bgr8"] = "rgb8",
        depth_encoding: Literal["16UC1", "32FC1"] = "16UC1",
        camera_info: Literal["every_frame", "on_change"] = "every_frame",
        compression: Compression = "none",
        frame_id: str = "camera_color_optical_frame",
        custom_data: dict[str, str] | None = None,
    ) -> None:
        for name, value, options in (
            ("storage", storage, ("mcap", "sqlite3")),
            ("skeleton_format", skeleton_format, SKELETON_FORMATS),
            ("color_encoding", color_encoding, ("rgb8", "bgr8")),
            ("depth_encoding", depth_encoding, DEPTH_ENCODINGS),
            ("camera_info", camera_info, ("every_frame", "on_change")),
            ("compression", compression, ("none", "zstd")),
        ):
            if value not in options:
                raise ValueError(f"BagWriter {name} must be one of {', '.join(options)}, got {value!r}")
        if not frame_id:
            raise ValueError("BagWriter frame_id must be a non-empty TF frame name")
        self.path = Path(path)
        self.topics = topics
        self.storage = storage
        self.skeleton_format = skeleton_format
        self.color_encoding = color_encoding
        self.depth_encoding = depth_encoding
        self.camera_info = camera_info
        self.compression = compression
        self.frame_id = frame_id
        self.custom_data = dict(custom_data or {})
        self.frames_written = 0
        self._writer: Writer | None = None
        self._conns: dict[str, Any] = {}
        self._last_stamp: int | None = None
        self._last_info: CameraIntrinsics | None = None
        self._truth_started = False
        self._ts = typestore()
        self._t = self._ts.types
        self.factory = self._t.__getitem__
        """The message factory of :mod:`ocular_skill.messages`' builders: the typestore's classes."""

    @property
    def typestore(self) -> Any:
        """The typestore messages are built with (``writer.typestore.types['sensor_msgs/msg/Image']``)."""
        return self._ts

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        if self._writer is not None:
            raise BagError(f"{self.path}: bag writer is already open")
        if self.path.exists():
            raise BagError(f"{self.path}: exists already; a bag is only written to a new path")
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(self.path, version=8, storage_plugin=plugin)  # version 8: what ROS 2 Jazzy writes
        if self.compression == "zstd":
            mode = CompressionMode.STORAGE if self.storage == "mcap" else CompressionMode.MESSAGE
            writer.set_compression(mode, CompressionFormat.ZSTD)
        for key, value in self.custom_data.items():
            writer.set_custom_data(key, value)
        try:
            writer.open()
        except Exception as exc:
            raise BagError(f"{self.path}: cannot create bag: {exc}") from None
        self._writer = writer

    def close(self) -> None:
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except Exception as exc:
            raise BagError(f"{self.path}: cannot finish bag: {exc}") from None

    # -- one message each ------------------------------------------------------------------------------------

    def write_message(self, topic: str, msgtype: str, msg: Any, stamp_ns: int) -> None:
        """Serialise ``msg`` (a typestore message of ``msgtype``) onto ``topic`` with log time ``stamp_ns``."""
        if self._writer is None:
            raise BagError(f"{self.path}: bag writer is not open (use it as a context manager)")
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self._ts)
            self._conns[topic] = conn
        elif conn.msgtype != msgtype:
            raise BagError(f"{self.path}: topic {topic} is {conn.msgtype}, cannot also write {msgtype}")
        self._writer.write(conn, int(stamp_ns), self._ts.serialize_cdr(msg, msgtype))

    def header(self, stamp_ns: int, frame_id: str | None = None) -> Any:
        """A ``std_msgs/Header`` (default frame: the writer's ``frame_id``)."""
        return header(self.factory, stamp_ns, frame_id or self.frame_id)

    def image_message(self, pixels: Any, encoding: str, stamp_ns: int) -> Any:
        """A ``sensor_msgs/Image`` of a C-contiguous (H, W[, C]) array with the given encoding (no conversion)."""
        return images.image_message(self.factory, pixels, encoding, stamp_ns, self.frame_id)

    def _log_ns(self, stamp_ns: int, log_time: float | None) -> int:
        return stamp_ns if log_time is None else stamp_to_ns(log_time, "log time")

    def write_color(
        self, color: Any, stamp: float, *, encoding: str | None = None, log_time: float | None = None
    ) -> None:
        """An HxWx3 uint8 RGB image as ``rgb8`` or ``bgr8`` (default: the writer's ``color_encoding``).

        ``log_time`` (every ``write_*``): the bag's receive time when it should differ from the header stamp.
        """
        enc = encoding or self.color_encoding
        pixels = images.color_pixels(color, enc)
        ns = stamp_to_ns(stamp, "colour stamp")
        self.write_message(self.topics.color, IMAGE, self.image_message(pixels, enc, ns), self._log_ns(ns, log_time))

    def write_depth(
        self, depth: Any, stamp: float, *, encoding: str | None = None, log_time: float | None = None
    ) -> None:
        """An HxW float depth in metres as ``16UC1`` mm (NaN, <= 0, > 65.535 m -> 0) or ``32FC1`` m."""
        enc = encoding or self.depth_encoding
        pixels = images.depth_pixels(depth, enc)
        ns = stamp_to_ns(stamp, "depth stamp")
        self.write_message(self.topics.depth, IMAGE, self.image_message(pixels, enc, ns), self._log_ns(ns, log_time))

    def write_camera_info(self, intrinsics: CameraIntrinsics, stamp: float, *, log_time: float | None = None) -> None:
        """``sensor_msgs/CameraInfo`` of a pinhole camera without distortion (plumb_bob, zero coefficients)."""
        ns = stamp_to_ns(stamp, "camera info stamp")
        msg = camera_info.camera_info_message(self.factory, intrinsics, ns, self.frame_id)
        self.write_message(self.topics.camera_info, CAMERA_INFO, msg, self._log_ns(ns, log_time))
        self._last_info = intrinsics

    def write_skeletons(self, people: Sequence[Skeleton], stamp: float, *, log_time: float | None = None) -> None:
        """All people of one tracker frame in the writer's ``skeleton_format`` (``[]`` = nobody tracked)."""
        ns = stamp_to_ns(stamp, "skeleton stamp")
        ids = [s.user_id for s in people]
        if len(set(ids)) != len(ids):
            raise ValueError(f"skeletons of one frame need distinct user_id, got {ids}")
        if self.skeleton_format == "markers":
            msg = self._marker_array(people, ns)
            self.write_message(self.topics.skeleton, MARKER_ARRAY, msg, self._log_ns(ns, log_time))
        elif people:
            msg = self._tf_message(people, ns)
            self.write_message(self.topics.tf, TF_MESSAGE, msg, self._log_ns(ns, log_time))

    def write_truth(self, truth: Truth | None, stamp: float) -> None:
        """The ground-truth JSON (``null`` for None) with log time ``stamp``."""
        msg = truth_message(self.factory, truth)
        self.write_message(self.topics.truth, STRING, msg, stamp_to_ns(stamp, "truth stamp"))

    # -- whole frames -----------------------------------------------------------------------------------------

    def write(self, frame: SessionFrame) -> None:
        """One frame: colour, depth, CameraInfo, skeleton, truth (see the class docstring)."""
        f = frame.frame
        ns = stamp_to_ns(f.stamp, "frame stamp")
        if self._last_stamp is not None and ns <= self._last_stamp:
            raise BagError(
                f"{self.path}: frame stamp {fmt_ns(ns)} is not after the previous frame's {fmt_ns(self._last_stamp)}"
            )
        self.write_color(f.color, f.stamp)
        self.write_depth(f.depth, f.stamp)
        if self.camera_info == "every_frame" or self._last_info != f.intrinsics:
            self.write_camera_info(f.intrinsics, f.stamp)
        self.write_skeletons([frame.skeleton] if frame.skeleton is not None else [], f.stamp)
        if frame.truth is not None or self._truth_started:
            self.write_truth(frame.truth, f.stamp)
            self._truth_started = True
        self._last_stamp = ns
        self.frames_written += 1

    # -- skeleton messages ------------------------------------------------------------------------------------

    def _marker_array(self, people: Sequence[Skeleton], ns: int) -> Any:
        return skeletons.marker_array_message(self.factory, people, ns, self.frame_id)

    def _tf_message(self, people: Sequence[Skeleton], ns: int) -> Any:
        links: skeletons.TfLinks = "rep155" if self.skeleton_format == "tf_rep155" else "canonical"
        return skeletons.tf_message(self.factory, people, ns, self.frame_id, links)


def write_session(
    path: str | Path,
    frames: Iterable[SessionFrame],
    topics: BagTopics = DEFAULT_TOPICS,
    **writer_options: Any,
) -> int:
    """Write every frame to a new bag at ``path`` (options as :class:`BagWriter`); returns the number written."""
    with BagWriter(path, topics, **writer_options) as writer:
        for frame in frames:
            writer.write(frame)
        return writer.frames_written
