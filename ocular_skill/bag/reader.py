"""rosbag2 reader and writer for replay sessions that need no ROS install (the pure-Python ``rosbags`` library).

Storage: rosbag2 directories (``metadata.yaml`` + one ``.mcap`` or ``.db3`` file) in MCAP or sqlite3; the reader
also takes a bare ``.mcap``/``.db3`` file. Messages are CDR with the bag's own embedded message definitions (the
ROS 2 Jazzy definitions when a bag has none).

Topics (:class:`BagTopics`, defaults after common ROS 2 camera drivers) and messages:

- colour ``/camera/color/image_raw``: ``sensor_msgs/Image`` ``rgb8``, ``bgr8``, ``rgba8`` or ``bgra8`` (the Azure
  Kinect driver's colour is ``bgra8``); converted to HxWx3 RGB uint8. Written as ``rgb8`` (or ``bgr8``).
- depth ``/camera/depth/image_raw``, registered to the colour image (same size and intrinsics):
  ``sensor_msgs/Image`` ``16UC1`` (millimetres, 0 = no data) or ``32FC1`` (metres, 0/NaN = no data); converted to
  float32 metres. Written as ``16UC1`` (or ``32FC1``); 16UC1 stores NaN, <= 0 and > 65.535 m as 0.
- camera info ``/camera/color/camera_info``: ``sensor_msgs/CameraInfo``; :class:`CameraIntrinsics` from ``k``,
  ``width``, ``height`` (distortion is ignored: registered depth drivers publish rectified-enough images). Either one
  per frame (drivers re-stamp it with every image) or only on change: a frame uses the newest CameraInfo stamped no
  later than the frame + ``pair_tolerance``. Frames before the first CameraInfo are skipped (counted, logged), so a
  recording that starts a few ms before the driver's first CameraInfo still plays.
- skeleton ``/body_tracking_data`` as ``visualization_msgs/MarkerArray`` or ``tf2_msgs/TFMessage``; when that topic
  is absent, ``/tf`` (+ ``/tf_static``). The format is taken from the topic's message type.

  MarkerArray, the Azure Kinect ROS driver's body-tracking convention (microsoft/Azure_Kinect_ROS_Driver,
  ``src/k4a_ros_device.cpp``: ``getBodyMarker`` and ``bodyPublisherThread``): every tracked body of one body frame in
  ONE MarkerArray, one ``SPHERE`` marker per joint with ``id = body.id * 100 + joint`` (joint = ``k4abt_joint_id_t``
  index, :data:`~ocular_skill.perception.skeleton.K4ABT_JOINTS`), ``pose.position`` = k4abt position / 1000 (metres, not
  rotated), ``pose.orientation`` = the joint orientation, ``header.frame_id`` = ``<tf_prefix>depth_camera_link`` (the
  depth camera's native x right / y down / z forward axes), ``header.stamp`` = the body frame's capture time,
  ``lifetime`` 0.25 s; an empty array when nobody is tracked. The markers carry NO confidence (k4abt's per-joint
  ``confidence_level`` is dropped by the driver), so joints read as confidence 1.0. This module's writer adds one
  extension the driver never emits: ``text = "confidence=<0..1>"`` when a joint's confidence is known (rviz ignores
  ``text`` on spheres); the reader honours it. Markers with ``id % 100 >= 32`` or an action other than ADD are
  ignored. Positions are taken to be in the images' optical frame: with the real driver the markers are in the
  depth camera's frame, a few cm and degrees from the colour camera's; a differing ``frame_id`` is logged once.

  TF: joint frames named the openni_tracker way (``left_hand_1``) or the ROS4HRI / REP-155 way (``l_wrist_<id>``)
  (see :func:`~ocular_skill.perception.skeleton.parse_tf_joint_frame`). Chains (REP-155's ``body_<id>`` -> ... ->
  joint) are
  composed. Each joint is expressed in the colour image's frame when the TF tree connects them (an image frame is
  optical by ``sensor_msgs/Image``'s definition), else in its first ancestor outside the body, whose axes are
  "optical" when its name contains ``optical`` and REP-103 body axes (x forward, y left, z up; openni_tracker's
  ``openni_depth_frame``) otherwise (``tf_parent_convention`` overrides). Joint transforms of one body within
  ``tf_group_window`` (openni_tracker stamps every joint with its own ``now()``) form one sample, stamped with the
  newest of them. TF has no "nobody" message: a skeleton stays until it is older than ``skeleton_max_age``.
- ground truth ``/ocular/ground_truth``: ``std_msgs/String``, one per frame, a JSON object
  ``{"object": <name or null>, "gesture": "learn" | "recognise" | "none"}`` (both keys required, nothing else), or
  the JSON literal ``null`` for "no truth for this frame". String has no header: the message's log (receive) time
  is its stamp; the writer sets it to the frame's stamp. Truth holds until the next truth message, so a hand-made
  bag may carry it only where it changes.

Synchronisation, all on header stamps (log time only where a message has no header): the frame stamp is the colour
stamp. Colour and depth are paired one-to-one by nearest stamp within ``pair_tolerance`` (a message that has a
nearer partner, or none within the tolerance, is skipped and counted). The skeleton is the nearest EARLIER (or
equal) sample, never a future one, and none when that sample is older than ``skeleton_max_age``. Truth is the
nearest earlier too. When a body frame has several people, the closest one (smallest median joint depth, then the
lowest id) is the frame's skeleton (``person="lowest_id"`` picks the lowest id): the person interacting with the
robot stands nearest to it; :class:`SessionFrame` carries one skeleton.

Bad input: a problem that would hit every message (a required topic missing, a wrong message type, an unsupported
encoding, a skeleton in millimetres, invalid ground truth, a corrupt or truncated bag file) raises
:class:`BagError` naming the bag (or its storage file), the topic and the stamp. A problem with one message (its
header stamp going backwards or repeating, truncated image data, a step/height/data-length mismatch, colour and depth
of different sizes, a CameraInfo of another size or with invalid intrinsics, an unpaired image, no CameraInfo yet) is
a skip: counted in :attr:`BagReader.skipped` by reason, the first of each reason logged as a warning (``strict=True``
makes every skip a BagError). A bag from which no frame at all can be read raises BagError with the skip counts.
"""

from __future__ import annotations

import bisect
import json
import logging
import math
from collections import Counter, deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ocular_skill.perception.skeleton import K4ABT_JOINTS, from_k4abt, from_tf_frames, parse_tf_joint_frame
from ocular_skill.replay.session import SessionFrame, Truth
from ocular_skill.types import JOINTS, CameraIntrinsics, RGBDFrame, Skeleton
from ocular_skill.yamlsupport import closest

log = logging.getLogger(__name__)

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"

COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")
"""Colour encodings the reader accepts (the writer writes rgb8 or bgr8)."""
DEPTH_ENCODINGS = ("16UC1", "32FC1")
"""Depth encodings: 16UC1 millimetres, 32FC1 metres."""
GESTURES = ("learn", "recognise", "none")
SkeletonFormat = Literal["markers", "tf_openni", "tf_rep155"]
SKELETON_FORMATS: tuple[str, ...] = ("markers", "tf_openni", "tf_rep155")

CONFIDENCE_TEXT = "confidence="
"""Prefix of the marker ``text`` this module's writer uses to carry a joint's confidence (not a driver field)."""

REP155_LINKS = {
    "head": "head",
    "torso": "torso",
    "left_shoulder": "l_shoulder",
    "left_elbow": "l_elbow",
    "left_wrist": "l_wrist",
    "left_hip": "l_hip",
    "left_knee": "l_knee",
    "left_foot": "l_ankle",
    "right_shoulder": "r_shoulder",
    "right_elbow": "r_elbow",
    "right_wrist": "r_wrist",
    "right_hip": "r_hip",
    "right_knee": "r_knee",
    "right_foot": "r_ankle",
}
"""Canonical joint -> REP-155 link written for ``skeleton_format="tf_rep155"``. REP-155 has no neck and no hand
link: those joints are not written, and the reader uses the wrist as the hand (see
:func:`~ocular_skill.perception.skeleton.from_tf_frames`)."""

# The Azure Kinect driver's marker look (rviz): per-body palette, 5 cm spheres, 0.25 s lifetime.
_PALETTE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.0))
_MARKER_LIFETIME_NS = 250_000_000
_MAX_SEC = 2**31 - 1

# Skip reasons (keys of BagReader.skipped).
SKIP_COLOR_BACKWARDS = "colour: header stamp went backwards or repeated"
SKIP_DEPTH_BACKWARDS = "depth: header stamp went backwards or repeated"
SKIP_COLOR_DATA = "colour: data length does not match step x height"
SKIP_DEPTH_DATA = "depth: data length does not match step x height"
SKIP_COLOR_UNPAIRED = "colour: no depth within pair_tolerance"
SKIP_DEPTH_UNPAIRED = "depth: no colour within pair_tolerance"
SKIP_SIZE_MISMATCH = "colour and depth sizes differ"
SKIP_NO_CAMERA_INFO = "no CameraInfo yet"
SKIP_BAD_CAMERA_INFO = "CameraInfo invalid"
SKIP_CAMERA_INFO_SIZE = "CameraInfo size differs from the images"


class BagError(Exception):
    """A bag that cannot be read or written as asked; the message names the bag (or file), topic and stamp."""


@dataclass(frozen=True)
class BagTopics:
    """Topic names; the defaults follow common ROS 2 camera drivers (RealSense/Orbbec-style names, Azure Kinect
    body tracking)."""

    color: str = "/camera/color/image_raw"
    depth: str = "/camera/depth/image_raw"
    camera_info: str = "/camera/color/camera_info"
    skeleton: str = "/body_tracking_data"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    truth: str = "/ocular/ground_truth"


_TYPESTORE: Any = None


def typestore() -> Any:
    """The ROS 2 Jazzy typestore used for writing (and for reading bags without embedded definitions)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _ns(sec: int, nanosec: int) -> int:
    return int(sec) * 1_000_000_000 + int(nanosec)


def _header_ns(msg: Any) -> int:
    return _ns(msg.header.stamp.sec, msg.header.stamp.nanosec)


def _fmt(ns: int) -> str:
    return f"{ns / 1e9:.9f} s"


def stamp_to_ns(stamp: float, what: str = "stamp") -> int:
    """Seconds -> integer nanoseconds for a header stamp; rejects negative, non-finite and > int32 seconds."""
    try:
        s = float(stamp)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number of seconds, got {stamp!r}") from None
    if not math.isfinite(s) or s < 0 or s >= _MAX_SEC:
        raise ValueError(f"{what} must be finite, >= 0 and below 2**31 s (a ROS header stamp), got {stamp!r}")
    return round(s * 1_000_000_000)


def _storage_files(path: Path) -> list[Path]:
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3", ".zstd"))
        return files or [path]
    return [path]


def _where_file(path: Path) -> str:
    return ", ".join(str(p) for p in _storage_files(path))


def _open_any(path: Path) -> AnyReader:
    if not path.exists():
        raise BagError(f"{path}: no such bag (expected a rosbag2 directory or a .mcap/.db3 file)")
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # rosbags raises many types (ReaderError, sqlite3, struct, zstd, YAML) for bad files
        raise BagError(f"{_where_file(path)}: not a readable rosbag2 bag (corrupt or truncated?): {exc}") from None
    return reader


def _topic_list(reader: AnyReader) -> str:
    return ", ".join(f"{t} ({info.msgtype}, {info.msgcount})" for t, info in sorted(reader.topics.items())) or "none"


# ----------------------------------------------------------------------------------------------------- images


def _check_image(msg: Any, kind: Literal["colour", "depth"]) -> tuple[str, int, np.dtype] | None:
    """(encoding, channels, dtype) for a supported encoding, or None when it is not supported."""
    enc = str(msg.encoding)
    if kind == "colour":
        if enc in ("rgb8", "bgr8"):
            return enc, 3, np.dtype(np.uint8)
        if enc in ("rgba8", "bgra8"):
            return enc, 4, np.dtype(np.uint8)
        return None
    if enc == "16UC1":
        return enc, 1, np.dtype(">u2" if msg.is_bigendian else "<u2")
    if enc == "32FC1":
        return enc, 1, np.dtype(">f4" if msg.is_bigendian else "<f4")
    return None


def _image_problem(msg: Any, channels: int, dtype: np.dtype) -> str | None:
    """Why the message's buffer cannot hold its image, or None."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    n = len(msg.data)
    if h <= 0 or w <= 0:
        return f"image is {w}x{h}"
    row = w * channels * dtype.itemsize
    if step < row:
        return f"step {step} is less than width {w} x {channels * dtype.itemsize} bytes per pixel"
    if n != step * h:
        return f"data is {n} bytes, step {step} x height {h} = {step * h}"
    return None


def _image_array(msg: Any, channels: int, dtype: np.dtype) -> np.ndarray:
    """The message's pixels as an (H, W, C) array of ``dtype`` (a view where possible; row padding dropped)."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    raw = np.frombuffer(msg.data, dtype=np.uint8) if not isinstance(msg.data, np.ndarray) else msg.data
    rows = raw.reshape(h, step)[:, : w * channels * dtype.itemsize]
    if step != w * channels * dtype.itemsize:
        rows = np.ascontiguousarray(rows)
    return rows.view(dtype).reshape(h, w, channels)


def _decode_color(msg: Any, enc: str, channels: int) -> np.ndarray:
    a = _image_array(msg, channels, np.dtype(np.uint8))
    if enc in ("bgr8", "bgra8"):
        a = a[..., 2::-1]
    elif channels == 4:
        a = a[..., :3]
    return np.ascontiguousarray(a)


def _decode_depth(msg: Any, enc: str, dtype: np.dtype) -> np.ndarray:
    a = _image_array(msg, 1, dtype)[..., 0]
    if enc == "16UC1":
        return a.astype(np.float32) * np.float32(0.001)
    return a.astype(np.float32)  # always a copy (astype), native byte order


# -------------------------------------------------------------------------------------------------- skeletons


def _median_depth(s: Skeleton) -> float:
    z = [float(v[2]) for v in s.joints.values() if np.all(np.isfinite(v))]
    return float(np.median(z)) if z else math.inf


def _select_person(skeletons: Sequence[Skeleton], person: str) -> Skeleton | None:
    if not skeletons:
        return None
    if person == "lowest_id":
        return min(skeletons, key=lambda s: s.user_id)
    return min(skeletons, key=lambda s: (_median_depth(s), s.user_id))


def _copy_skeleton(s: Skeleton) -> Skeleton:
    return Skeleton(joints=dict(s.joints), confidence=dict(s.confidence), stamp=s.stamp, user_id=s.user_id)


def _k4abt_index() -> dict[str, int]:
    """Canonical joint -> K4ABT index, derived from :func:`from_k4abt` itself so writer and reader cannot disagree."""
    probe = np.zeros((len(K4ABT_JOINTS), 3))
    probe[:, 2] = np.arange(1, len(K4ABT_JOINTS) + 1)  # joint i at z = i + 1 m (metres: median 16.5 < 20)
    s = from_k4abt(probe, 0.0, 0)
    return {name: round(float(xyz[2])) - 1 for name, xyz in s.joints.items()}


_K4ABT_INDEX: dict[str, int] = {}


def k4abt_index() -> dict[str, int]:
    """Canonical joint name -> ``k4abt_joint_id_t`` index (the marker id's ``% 100`` part)."""
    if not _K4ABT_INDEX:
        _K4ABT_INDEX.update(_k4abt_index())
    return dict(_K4ABT_INDEX)


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    n = x * x + y * y + z * z + w * w
    if not (n > 1e-12) or not math.isfinite(n):
        raise ValueError(f"rotation quaternion {q.tolist()} has no length")
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


@dataclass
class _Edge:
    stamps: list[int] = field(default_factory=list)
    parents: list[str] = field(default_factory=list)
    poses: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (R, t) child -> parent
    static: tuple[str, np.ndarray, np.ndarray] | None = None


class _TfBuffer:
    """Every transform of a bag, for composing chains at a stamp (latest dynamic transform at or before it)."""

    def __init__(self) -> None:
        self.edges: dict[str, _Edge] = {}
        self._items: dict[str, list[tuple[int, str, np.ndarray, np.ndarray]]] = {}

    def add(self, child: str, parent: str, stamp: int, t: np.ndarray, q: np.ndarray, static: bool) -> None:
        child, parent = child.lstrip("/"), parent.lstrip("/")  # ROS 1 style "/frame" == "frame"
        pose = (_quat_matrix(q), t)
        if static:
            self.edges.setdefault(child, _Edge()).static = (parent, *pose)
        else:
            self._items.setdefault(child, []).append((stamp, parent, *pose))

    def finish(self) -> None:
        for child, items in self._items.items():
            items.sort(key=lambda it: it[0])
            e = self.edges.setdefault(child, _Edge())
            e.stamps = [it[0] for it in items]
            e.parents = [it[1] for it in items]
            e.poses = [(it[2], it[3]) for it in items]
        self._items = {}

    def lookup(self, child: str, stamp: int) -> tuple[str, np.ndarray, np.ndarray] | None:
        e = self.edges.get(child)
        if e is None:
            return None
        i = bisect.bisect_right(e.stamps, stamp) - 1
        if i >= 0:
            return e.parents[i], *e.poses[i]
        return e.static

    def chain(self, frame: str, stamp: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """[(ancestor, R, t)] mapping points of ``frame`` into each ancestor, nearest first, up to the root."""
        out: list[tuple[str, np.ndarray, np.ndarray]] = []
        frame = frame.lstrip("/")
        rot, trans, cur, seen = np.eye(3), np.zeros(3), frame, {frame}
        while (edge := self.lookup(cur, stamp)) is not None:
            parent, r, t = edge
            rot, trans = r @ rot, r @ trans + t
            out.append((parent, rot, trans))
            if parent in seen:
                raise ValueError(f"TF frames form a cycle through '{parent}'")
            seen.add(parent)
            cur = parent
        return out


def _frame_name(frame: str) -> str:
    return frame.rsplit("/", 1)[-1]


# ------------------------------------------------------------------------------------------------- the reader


@dataclass
class _Pending:
    stamp: int
    msg: Any
    enc: str
    channels: int
    dtype: np.dtype


class BagReader:
    """Replay a rosbag2 bag as time-ordered :class:`SessionFrame` s (see the module docstring for conventions).

    The constructor opens the bag once to check it (topics, types) and raises :class:`BagError` at once for a
    missing topic or a corrupt file. :meth:`frames` re-reads the bag on every call: first the small topics (camera
    info, skeleton, truth), then colour and depth streamed in log order, so memory stays at a few images.
    """

    def __init__(
        self,
        path: str | Path,
        topics: BagTopics = BagTopics(),
        *,
        pair_tolerance: float = 0.02,
        skeleton_max_age: float = 0.5,
        person: Literal["closest", "lowest_id"] = "closest",
        require_skeleton: bool = True,
        tf_parent_convention: Literal["auto", "optical", "ros_body"] = "auto",
        tf_swap_left_right: bool = False,
        tf_group_window: float = 0.005,
        strict: bool = False,
    ) -> None:
        self.path = Path(path)
        self.topics = topics
        for name, value in (
            ("pair_tolerance", pair_tolerance),
            ("skeleton_max_age", skeleton_max_age),
            ("tf_group_window", tf_group_window),
        ):
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"BagReader {name} must be a finite number of seconds >= 0, got {value!r}")
        if person not in ("closest", "lowest_id"):
            raise ValueError(f"BagReader person must be 'closest' or 'lowest_id', got {person!r}")
        if tf_parent_convention not in ("auto", "optical", "ros_body"):
            raise ValueError(
                f"BagReader tf_parent_convention must be 'auto', 'optical' or 'ros_body', got {tf_parent_convention!r}"
            )
        self.pair_tolerance_ns = round(pair_tolerance * 1e9)
        self.skeleton_max_age_ns = round(skeleton_max_age * 1e9)
        self.tf_group_window_ns = round(tf_group_window * 1e9)
        self.person = person
        self.require_skeleton = require_skeleton
        self.tf_parent_convention = tf_parent_convention
        self.tf_swap_left_right = tf_swap_left_right
        self.strict = strict
        self.skipped: Counter[str] = Counter()
        """Frames/messages skipped in the last :meth:`frames` pass, by reason (``SKIP_*`` constants)."""
        self.skeleton_source: Literal["markers", "tf"] | None = None
        self._logged: set[str] = set()
        reader = _open_any(self.path)
        try:
            self.bag_topics = {t: info.msgtype for t, info in reader.topics.items()}
            self._check_topics(reader)
        finally:
            reader.close()

    # -- checks ------------------------------------------------------------------------------------------

    def _check_topics(self, reader: AnyReader) -> None:
        t = self.topics
        have = reader.topics
        for topic, msgtype, what in (
            (t.color, IMAGE, "colour"),
            (t.depth, IMAGE, "depth"),
            (t.camera_info, CAMERA_INFO, "camera info"),
        ):
            if topic not in have:
                near = closest(topic, have)
                hint = f" (did you mean '{near}'?)" if near else ""
                raise BagError(
                    f"{self.path}: {what} topic '{topic}' is not in the bag{hint}; topics: {_topic_list(reader)}"
                )
            if have[topic].msgtype != msgtype:
                raise BagError(f"{self.path}: topic '{topic}' is {have[topic].msgtype}, expected {msgtype} ({what})")
        if have[t.camera_info].msgcount == 0:
            raise BagError(f"{self.path}: camera info topic '{t.camera_info}' has no messages")
        if t.truth in have and have[t.truth].msgtype != STRING:
            raise BagError(f"{self.path}: truth topic '{t.truth}' is {have[t.truth].msgtype}, expected {STRING}")
        if t.skeleton in have:
            kind = have[t.skeleton].msgtype
            if kind == MARKER_ARRAY:
                self.skeleton_source = "markers"
            elif kind == TF_MESSAGE:
                self.skeleton_source = "tf"
            else:
                raise BagError(
                    f"{self.path}: skeleton topic '{t.skeleton}' is {kind}; expected {MARKER_ARRAY} or {TF_MESSAGE}"
                )
        elif t.tf in have and have[t.tf].msgtype == TF_MESSAGE:
            self.skeleton_source = "tf"
        elif self.require_skeleton:
            raise BagError(
                f"{self.path}: no skeleton: neither '{t.skeleton}' (MarkerArray or TFMessage) nor '{t.tf}' is in the "
                f"bag (pass require_skeleton=False to replay without one); topics: {_topic_list(reader)}"
            )

    def _skip(self, reason: str, topic: str, stamp: int, detail: str = "") -> None:
        what = f"{self.path}: topic {topic} at {_fmt(stamp)}: {reason}{': ' + detail if detail else ''}"
        if self.strict:
            raise BagError(what)
        self.skipped[reason] += 1
        if reason not in self._logged:
            self._logged.add(reason)
            log.warning("skipping: %s (further skips for this reason are logged at debug level)", what)
        else:
            log.debug("skipping: %s", what)

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._logged:
            self._logged.add(key)
            log.warning("%s", message)

    # -- reading -----------------------------------------------------------------------------------------

    def _messages(self, reader: AnyReader, topics: Iterable[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time ns, message) in log order; storage and decoding errors become BagError."""
        wanted = set(topics)
        conns = [c for c in reader.connections if c.topic in wanted]
        if not conns:
            return
        counts: Counter[str] = Counter()
        expected: Counter[str] = Counter()
        for c in conns:
            expected[c.topic] += c.msgcount
        it = reader.messages(connections=conns)
        while True:
            try:
                conn, logtime, raw = next(it)
            except StopIteration:
                break
            except Exception as exc:
                raise BagError(
                    f"{_where_file(self.path)}: cannot read messages (corrupt or truncated?): {exc}"
                ) from None
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise BagError(
                    f"{self.path}: topic {conn.topic}: message at log time {_fmt(logtime)} is not a valid "
                    f"{conn.msgtype}: {exc}"
                ) from None
            counts[conn.topic] += 1
            yield conn.topic, logtime, msg
        for topic, n in expected.items():
            if counts[topic] < n:
                raise BagError(
                    f"{_where_file(self.path)}: truncated: topic {topic} has {n} messages in the bag's index, only "
                    f"{counts[topic]} could be read"
                )

    def frames(self) -> Iterator[SessionFrame]:
        """Time-ordered frames (by colour header stamp); resets and fills :attr:`skipped`."""
        self.skipped = Counter()
        self._logged = set()
        reader = _open_any(self.path)
        try:
            side = self._read_side(reader)
            n = 0
            for c, d in self._pairs(reader):
                frame = self._frame(c, d, side)
                if frame is not None:
                    n += 1
                    yield frame
        finally:
            reader.close()
        if self.skipped:
            log.info("%s: %d frames read, skipped %s", self.path, n, dict(self.skipped))
        if n == 0:
            raise BagError(f"{self.path}: no frame could be read; skipped: {dict(self.skipped) or 'nothing'}")

    __iter__ = frames

    # pass 1: the small topics ------------------------------------------------------------------------------

    def _read_side(self, reader: AnyReader) -> _Side:
        t = self.topics
        side = _Side()
        topics = [t.camera_info]
        if t.truth in reader.topics:
            topics.append(t.truth)
        tf = _TfBuffer() if self.skeleton_source == "tf" else None
        tf_topics: set[str] = set()
        if self.skeleton_source == "markers":
            topics.append(t.skeleton)
        elif self.skeleton_source == "tf":
            tf_topics = {t.skeleton} if t.skeleton in reader.topics else set()
            for name in (t.tf, t.tf_static):  # joint frames and the chains that place them
                if name in reader.topics and reader.topics[name].msgtype == TF_MESSAGE:
                    tf_topics.add(name)
            topics.extend(tf_topics)
        infos: list[tuple[int, CameraIntrinsics | str, str]] = []
        skel: list[tuple[int, Skeleton | None]] = []
        truths: list[tuple[int, Truth | None]] = []
        joint_tfs: list[tuple[int, str, str]] = []  # (stamp, child frame, body id)
        for topic, logtime, msg in self._messages(reader, topics):
            if topic == t.camera_info:
                infos.append((_header_ns(msg), self._intrinsics(msg), str(msg.header.frame_id)))
            elif topic == t.truth:
                truths.append((logtime, self._truth(msg, logtime)))
            elif topic in tf_topics:
                assert tf is not None
                self._add_tf(tf, msg, topic, static=topic == t.tf_static, joint_tfs=joint_tfs)
            elif topic == t.skeleton:
                skel.append(self._markers(msg, logtime, side.marker_frames))
        infos.sort(key=lambda x: x[0])
        side.info_stamps = [x[0] for x in infos]
        side.infos = [x[1] for x in infos]
        side.image_frame = infos[0][2] if infos else ""
        if tf is not None:
            tf.finish()
            skel = self._tf_skeletons(tf, joint_tfs, side.image_frame, sorted(tf_topics))
        if self.skeleton_source == "markers":
            self._marker_frames({f for f in side.marker_frames if f}, side.image_frame)
        skel.sort(key=lambda x: x[0])  # stable: of equal stamps the later-logged sample wins below
        side.skel_stamps = [x[0] for x in skel]
        side.skeletons = [x[1] for x in skel]
        truths.sort(key=lambda x: x[0])
        side.truth_stamps = [x[0] for x in truths]
        side.truths = [x[1] for x in truths]
        return side

    def _marker_frames(self, frames: set[str], image_frame: str) -> None:
        other = sorted(f for f in frames if _frame_name(f) != _frame_name(image_frame))
        if other and image_frame:
            self._warn_once(
                "marker frame",
                f"{self.path}: skeleton markers are in frame(s) {other}, the images in '{image_frame}'; positions are "
                "used as if in the image frame (for the Azure Kinect driver's depth_camera_link that is a few cm off)",
            )

    def _intrinsics(self, msg: Any) -> CameraIntrinsics | str:
        try:
            k = np.asarray(msg.k, dtype=float)
            if k.shape != (9,) or not np.all(np.isfinite(k)):
                return f"k must be 9 finite numbers, got {k.tolist()}"
            return CameraIntrinsics.from_matrix(k, int(msg.width), int(msg.height))
        except ValueError as exc:
            return str(exc)

    def _truth(self, msg: Any, logtime: int) -> Truth | None:
        where = f"{self.path}: topic {self.topics.truth} at {_fmt(logtime)}"
        try:
            payload = json.loads(msg.data)
        except (TypeError, ValueError) as exc:
            raise BagError(f"{where}: ground truth is not JSON ({exc}): {msg.data!r:.80}") from None
        if payload is None:
            return None
        if not isinstance(payload, dict):
            raise BagError(f"{where}: ground truth must be a JSON object or null, got {msg.data!r:.80}")
        for key in payload:
            if key not in ("object", "gesture"):
                near = closest(str(key), ("object", "gesture"))
                hint = f" (did you mean '{near}'?)" if near else ""
                raise BagError(f"{where}: unknown ground-truth key '{key}'{hint}; keys: object, gesture")
        for key in ("object", "gesture"):
            if key not in payload:
                raise BagError(f"{where}: ground truth lacks '{key}': {msg.data!r:.80}")
        obj, gesture = payload["object"], payload["gesture"]
        if obj is not None and (not isinstance(obj, str) or not obj):
            raise BagError(f"{where}: ground-truth object must be a non-empty string or null, got {obj!r}")
        if gesture not in GESTURES:
            raise BagError(f"{where}: ground-truth gesture must be one of {', '.join(GESTURES)}, got {gesture!r}")
        return Truth(object=obj, gesture=gesture)

    def _markers(self, msg: Any, logtime: int, frames: set[str]) -> tuple[int, Skeleton | None]:
        n = len(K4ABT_JOINTS)
        bodies: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        stamp: int | None = None
        for m in msg.markers:
            if int(m.action) != 0 or int(m.id) < 0 or int(m.id) % 100 >= n:
                continue
            body, joint = divmod(int(m.id), 100)
            if stamp is None:
                stamp = _header_ns(m)
                frames.add(str(m.header.frame_id))
            pos, conf = bodies.setdefault(body, (np.zeros((n, 3)), np.ones(n)))
            p = m.pose.position
            pos[joint] = (p.x, p.y, p.z)
            text = str(m.text)
            if text.startswith(CONFIDENCE_TEXT):
                try:
                    conf[joint] = float(text[len(CONFIDENCE_TEXT) :])
                except ValueError:
                    raise BagError(
                        f"{self.path}: topic {self.topics.skeleton} at {_fmt(_header_ns(m))}: marker {m.id} has "
                        f"malformed confidence text {text!r}"
                    ) from None
        if stamp is None:  # an empty array (nobody tracked) has no header: its log time is its stamp
            return logtime, None
        skeletons = []
        for body, (pos, conf) in sorted(bodies.items()):
            try:
                skeletons.append(from_k4abt(pos, stamp / 1e9, body, conf))
            except ValueError as exc:
                where = f"{self.path}: topic {self.topics.skeleton} at {_fmt(stamp)}"
                raise BagError(f"{where}: body {body}: {exc}") from None
        return stamp, _select_person(skeletons, self.person)

    def _add_tf(self, tf: _TfBuffer, msg: Any, topic: str, *, static: bool, joint_tfs: list) -> None:
        for ts in msg.transforms:
            child, parent = str(ts.child_frame_id), str(ts.header.frame_id)
            stamp = _header_ns(ts)
            tr, rq = ts.transform.translation, ts.transform.rotation
            try:
                tf.add(child, parent, stamp, np.array([tr.x, tr.y, tr.z]), np.array([rq.x, rq.y, rq.z, rq.w]), static)
            except ValueError as exc:
                raise BagError(f"{self.path}: topic {topic} at {_fmt(stamp)}: transform to '{child}': {exc}") from None
            parsed = parse_tf_joint_frame(child)
            if parsed is not None and not static:
                joint_tfs.append((stamp, child, parsed[1]))

    def _tf_skeletons(
        self, tf: _TfBuffer, joint_tfs: list[tuple[int, str, str]], image_frame: str, topics: list[str]
    ) -> list[tuple[int, Skeleton | None]]:
        """Group joint transforms into samples and express them in the image frame (see the module docstring)."""
        joint_tfs.sort(key=lambda x: x[0])
        groups: list[list[tuple[int, str, str]]] = []
        open_groups: dict[str, list[tuple[int, str, str]]] = {}  # per body id
        for item in joint_tfs:
            stamp, child, body = item
            g = open_groups.get(body)
            if g is None or stamp - g[0][0] > self.tf_group_window_ns or any(c == child for _, c, _ in g):
                g = []
                groups.append(g)
                open_groups[body] = g
            g.append(item)
        # bodies tracked together form one sample when their groups overlap in time
        by_stamp: dict[int, list[list[tuple[int, str, str]]]] = {}
        for g in groups:
            by_stamp.setdefault(g[-1][0], []).append(g)
        merged: list[tuple[int, list[tuple[int, str, str]]]] = []
        for stamp in sorted(by_stamp):
            items = [it for g in by_stamp[stamp] for it in g]
            if merged and stamp - merged[-1][0] <= self.tf_group_window_ns:
                prev_bodies = {b for _, _, b in merged[-1][1]}
                if not prev_bodies & {b for _, _, b in items}:
                    merged[-1] = (stamp, merged[-1][1] + items)
                    continue
            merged.append((stamp, items))
        out: list[tuple[int, Skeleton | None]] = []
        where = f"{self.path}: topic {'/'.join(topics)}"
        for stamp, items in merged:
            positions: dict[str, dict[str, np.ndarray]] = {}
            for joint_stamp, child, body in items:
                conv, xyz = self._tf_position(tf, child, body, joint_stamp, image_frame, where)
                positions.setdefault(conv, {})[child] = xyz
            skeletons: dict[int, Skeleton] = {}
            for conv, frames in positions.items():
                try:
                    found = from_tf_frames(
                        frames, stamp / 1e9, parent_convention=conv, swap_left_right=self.tf_swap_left_right
                    )
                except ValueError as exc:
                    raise BagError(f"{where} at {_fmt(stamp)}: {exc}") from None
                for s in found:
                    if s.user_id in skeletons:
                        skeletons[s.user_id].joints.update(s.joints)
                        skeletons[s.user_id].confidence.update(s.confidence)
                    else:
                        skeletons[s.user_id] = s
            out.append((stamp, _select_person(list(skeletons.values()), self.person)))
        return out

    def _tf_position(
        self, tf: _TfBuffer, child: str, body: str, stamp: int, image_frame: str, where: str
    ) -> tuple[Literal["optical", "ros_body"], np.ndarray]:
        image_frame = image_frame.lstrip("/")
        try:
            chain = tf.chain(child, stamp)
            target = tf.chain(image_frame, stamp) if image_frame else []
        except ValueError as exc:
            raise BagError(f"{where} at {_fmt(stamp)}: {exc}") from None
        root = chain[-1][0] if chain else child
        target_root = target[-1][0] if target else image_frame
        forced = None if self.tf_parent_convention == "auto" else self.tf_parent_convention
        for frame, _rot, trans in chain:
            if frame == image_frame:
                return forced or "optical", trans
        if image_frame and chain and root == target_root:  # same tree, image frame on another branch
            _, r_img, t_img = target[-1]
            return forced or "optical", r_img.T @ (chain[-1][2] - t_img)
        for frame, _rot, trans in chain:
            name = _frame_name(frame)
            if parse_tf_joint_frame(frame) is None and not name.endswith("_" + body):
                self._warn_once(
                    "tf reference",
                    f"{where}: the TF tree does not connect joint frames to the image frame '{image_frame}'; using "
                    f"their parent '{frame}' as the camera frame",
                )
                conv = "optical" if "optical" in name else "ros_body"
                return forced or conv, trans
        raise BagError(f"{where} at {_fmt(stamp)}: joint frame '{child}' has no parent frame outside body '{body}'")

    # pass 2: colour and depth ---------------------------------------------------------------------------

    def _pairs(self, reader: AnyReader) -> Iterator[tuple[_Pending, _Pending]]:
        t = self.topics
        tol = self.pair_tolerance_ns
        cq: deque[_Pending] = deque()
        dq: deque[_Pending] = deque()
        last = {t.color: -1, t.depth: -1}

        def drain(done: bool) -> Iterator[tuple[_Pending, _Pending]]:
            while cq and dq:
                c, d = cq[0], dq[0]
                if c.stamp < d.stamp - tol:
                    cq.popleft()
                    self._skip(SKIP_COLOR_UNPAIRED, t.color, c.stamp, f"nearest depth {_fmt(d.stamp)}")
                    continue
                if d.stamp < c.stamp - tol:
                    dq.popleft()
                    self._skip(SKIP_DEPTH_UNPAIRED, t.depth, d.stamp, f"nearest colour {_fmt(c.stamp)}")
                    continue
                gap = abs(c.stamp - d.stamp)
                # a later colour can only be nearer to d when c is before d (and a later depth when d is before c)
                if c.stamp < d.stamp:
                    if len(cq) < 2 and not done:
                        return
                    if len(cq) >= 2 and abs(cq[1].stamp - d.stamp) < gap:
                        cq.popleft()
                        self._skip(SKIP_COLOR_UNPAIRED, t.color, c.stamp, "the depth has a nearer colour")
                        continue
                if d.stamp < c.stamp:
                    if len(dq) < 2 and not done:
                        return
                    if len(dq) >= 2 and abs(c.stamp - dq[1].stamp) < gap:
                        dq.popleft()
                        self._skip(SKIP_DEPTH_UNPAIRED, t.depth, d.stamp, "the colour has a nearer depth")
                        continue
                cq.popleft()
                dq.popleft()
                yield c, d
            if done:
                for c in cq:
                    self._skip(SKIP_COLOR_UNPAIRED, t.color, c.stamp, "no depth left")
                for d in dq:
                    self._skip(SKIP_DEPTH_UNPAIRED, t.depth, d.stamp, "no colour left")
                cq.clear()
                dq.clear()

        for topic, _logtime, msg in self._messages(reader, [t.color, t.depth]):
            kind: Literal["colour", "depth"] = "colour" if topic == t.color else "depth"
            stamp = _header_ns(msg)
            checked = _check_image(msg, kind)
            if checked is None:
                supported = COLOR_ENCODINGS if kind == "colour" else DEPTH_ENCODINGS
                raise BagError(
                    f"{self.path}: topic {topic} at {_fmt(stamp)}: unsupported {kind} encoding '{msg.encoding}'; "
                    f"supported: {', '.join(supported)}"
                )
            enc, channels, dtype = checked
            if stamp <= last[topic]:
                reason = SKIP_COLOR_BACKWARDS if kind == "colour" else SKIP_DEPTH_BACKWARDS
                self._skip(reason, topic, stamp, f"after {_fmt(last[topic])}")
                continue
            problem = _image_problem(msg, channels, dtype)
            if problem is not None:
                self._skip(SKIP_COLOR_DATA if kind == "colour" else SKIP_DEPTH_DATA, topic, stamp, problem)
                continue
            last[topic] = stamp
            (cq if kind == "colour" else dq).append(_Pending(stamp, msg, enc, channels, dtype))
            yield from drain(done=False)
        yield from drain(done=True)

    def _frame(self, c: _Pending, d: _Pending, side: _Side) -> SessionFrame | None:
        t = self.topics
        stamp = c.stamp
        if (c.msg.width, c.msg.height) != (d.msg.width, d.msg.height):
            self._skip(
                SKIP_SIZE_MISMATCH,
                t.color,
                stamp,
                f"colour {c.msg.width}x{c.msg.height}, depth {d.msg.width}x{d.msg.height} (depth must be registered)",
            )
            return None
        i = bisect.bisect_right(side.info_stamps, stamp + self.pair_tolerance_ns) - 1
        if i < 0:
            self._skip(SKIP_NO_CAMERA_INFO, t.camera_info, stamp, f"first CameraInfo at {_fmt(side.info_stamps[0])}")
            return None
        intrinsics = side.infos[i]
        if isinstance(intrinsics, str):
            self._skip(SKIP_BAD_CAMERA_INFO, t.camera_info, side.info_stamps[i], intrinsics)
            return None
        if (intrinsics.width, intrinsics.height) != (c.msg.width, c.msg.height):
            self._skip(
                SKIP_CAMERA_INFO_SIZE,
                t.camera_info,
                side.info_stamps[i],
                f"CameraInfo {intrinsics.width}x{intrinsics.height}, images {c.msg.width}x{c.msg.height}",
            )
            return None
        color = _decode_color(c.msg, c.enc, c.channels)
        depth = _decode_depth(d.msg, d.enc, d.dtype)
        skeleton = None
        j = bisect.bisect_right(side.skel_stamps, stamp) - 1
        if j >= 0 and stamp - side.skel_stamps[j] <= self.skeleton_max_age_ns and side.skeletons[j] is not None:
            skeleton = _copy_skeleton(side.skeletons[j])
        truth = None
        k = bisect.bisect_right(side.truth_stamps, stamp) - 1
        if k >= 0:
            truth = side.truths[k]
        return SessionFrame(RGBDFrame(color, depth, intrinsics, stamp / 1e9), skeleton, truth)


@dataclass
class _Side:
    """The small topics of one bag, sorted by stamp, for nearest-earlier lookups."""

    info_stamps: list[int] = field(default_factory=list)
    infos: list[CameraIntrinsics | str] = field(default_factory=list)
    image_frame: str = ""
    skel_stamps: list[int] = field(default_factory=list)
    skeletons: list[Skeleton | None] = field(default_factory=list)
    truth_stamps: list[int] = field(default_factory=list)
    truths: list[Truth | None] = field(default_factory=list)
    marker_frames: set[str] = field(default_factory=set)


# ------------------------------------------------------------------------------------------------- the writer


class BagWriter:
    """Write :class:`SessionFrame` s as a rosbag2 bag that :class:`BagReader` (and ROS 2 tools) read back.

    Use as a context manager; :meth:`write` one frame at a time (stamps strictly increasing). Per frame: colour
    (``rgb8``/``bgr8``), depth (``16UC1`` mm / ``32FC1`` m), CameraInfo (every frame, as drivers do, or only on
    change), the skeleton (K4ABT markers on ``topics.skeleton``, an empty MarkerArray when nobody is tracked; or TF
    joint frames on ``topics.tf``, nothing when nobody is tracked), and the truth once any frame has one (JSON
    ``null`` for frames without). Every message's log time is its header stamp. The ``write_*`` methods write one
    message each, for hand-made bags (tests, tools). Connections are created on first use, so a bag only lists the
    topics it has. On an exception inside the ``with`` block the bag is still closed (readable up to that frame).

    ``compression="zstd"`` (MCAP chunks / sqlite3 messages) makes bags ~3x smaller (0.5 instead of 1.5 MB per
    640x480 frame) but writing ~2x and reading ~3x slower (benchmarks/bench_bag.py); the default is none.
    """

    def __init__(
        self,
        path: str | Path,
        topics: BagTopics = BagTopics(),
        *,
        storage: Literal["mcap", "sqlite3"] = "mcap",
        skeleton_format: SkeletonFormat = "markers",
        color_encoding: Literal["rgb8", "bgr8"] = "rgb8",
        depth_encoding: Literal["16UC1", "32FC1"] = "16UC1",
        camera_info: Literal["every_frame", "on_change"] = "every_frame",
        compression: Literal["none", "zstd"] = "none",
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
        ts = typestore()
        self._ts = ts
        self._t = ts.types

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
        t = self._t
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id or self.frame_id
        )

    def image_message(self, pixels: np.ndarray, encoding: str, stamp_ns: int) -> Any:
        """A ``sensor_msgs/Image`` of a C-contiguous (H, W[, C]) array with the given encoding (no conversion)."""
        a = np.ascontiguousarray(pixels)
        h, w = a.shape[:2]
        return self._t[IMAGE](
            header=self.header(stamp_ns),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=a.strides[0],
            data=a.reshape(-1).view(np.uint8),
        )

    def _log_ns(self, stamp_ns: int, log_time: float | None) -> int:
        return stamp_ns if log_time is None else stamp_to_ns(log_time, "log time")

    def write_color(
        self, color: np.ndarray, stamp: float, *, encoding: str | None = None, log_time: float | None = None
    ) -> None:
        """An HxWx3 uint8 RGB image as ``rgb8`` or ``bgr8`` (default: the writer's ``color_encoding``).

        ``log_time`` (every ``write_*``): the bag's receive time when it should differ from the header stamp.
        """
        enc = encoding or self.color_encoding
        c = np.asarray(color)
        if c.ndim != 3 or c.shape[2] != 3 or c.dtype != np.uint8:
            raise ValueError(f"colour must be HxWx3 uint8 RGB, got {c.dtype} {c.shape}")
        if enc == "bgr8":
            c = c[..., ::-1]
        elif enc != "rgb8":
            raise ValueError(f"colour encoding must be rgb8 or bgr8, got {enc!r}")
        ns = stamp_to_ns(stamp, "colour stamp")
        self.write_message(self.topics.color, IMAGE, self.image_message(c, enc, ns), self._log_ns(ns, log_time))

    def write_depth(
        self, depth: np.ndarray, stamp: float, *, encoding: str | None = None, log_time: float | None = None
    ) -> None:
        """An HxW float depth in metres as ``16UC1`` mm (NaN, <= 0, > 65.535 m -> 0) or ``32FC1`` m."""
        enc = encoding or self.depth_encoding
        d = np.asarray(depth, dtype=np.float32)
        if d.ndim != 2:
            raise ValueError(f"depth must be HxW metres, got shape {d.shape}")
        if enc == "16UC1":
            mm = d * np.float32(1000.0)
            np.rint(mm, out=mm)
            with np.errstate(invalid="ignore"):
                np.copyto(mm, 0, where=~((mm > 0) & (mm <= 65535)))  # also NaN
            pixels = mm.astype("<u2")
        elif enc == "32FC1":
            pixels = d.astype("<f4")
        else:
            raise ValueError(f"depth encoding must be 16UC1 or 32FC1, got {enc!r}")
        ns = stamp_to_ns(stamp, "depth stamp")
        self.write_message(self.topics.depth, IMAGE, self.image_message(pixels, enc, ns), self._log_ns(ns, log_time))

    def write_camera_info(self, intrinsics: CameraIntrinsics, stamp: float, *, log_time: float | None = None) -> None:
        """``sensor_msgs/CameraInfo`` of a pinhole camera without distortion (plumb_bob, zero coefficients)."""
        k = intrinsics
        ns = stamp_to_ns(stamp, "camera info stamp")
        t = self._t
        msg = t[CAMERA_INFO](
            header=self.header(ns),
            height=k.height,
            width=k.width,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=np.array([k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]),
            r=np.eye(3).reshape(-1),
            p=np.array([k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
            binning_x=0,
            binning_y=0,
            roi=t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
        )
        self.write_message(self.topics.camera_info, CAMERA_INFO, msg, self._log_ns(ns, log_time))
        self._last_info = intrinsics

    def write_skeletons(self, skeletons: Sequence[Skeleton], stamp: float, *, log_time: float | None = None) -> None:
        """All people of one tracker frame in the writer's ``skeleton_format`` (``[]`` = nobody tracked)."""
        ns = stamp_to_ns(stamp, "skeleton stamp")
        ids = [s.user_id for s in skeletons]
        if len(set(ids)) != len(ids):
            raise ValueError(f"skeletons of one frame need distinct user_id, got {ids}")
        if self.skeleton_format == "markers":
            msg = self._marker_array(skeletons, ns)
            self.write_message(self.topics.skeleton, MARKER_ARRAY, msg, self._log_ns(ns, log_time))
        elif skeletons:
            msg = self._tf_message(skeletons, ns)
            self.write_message(self.topics.tf, TF_MESSAGE, msg, self._log_ns(ns, log_time))

    def write_truth(self, truth: Truth | None, stamp: float) -> None:
        """The ground-truth JSON (``null`` for None) with log time ``stamp``."""
        if truth is None:
            payload = "null"
        else:
            if truth.gesture not in GESTURES:
                raise ValueError(f"truth gesture must be one of {', '.join(GESTURES)}, got {truth.gesture!r}")
            if truth.object is not None and (not isinstance(truth.object, str) or not truth.object):
                raise ValueError(f"truth object must be a non-empty string or None, got {truth.object!r}")
            payload = json.dumps({"object": truth.object, "gesture": truth.gesture})
        ns = stamp_to_ns(stamp, "truth stamp")
        self.write_message(self.topics.truth, STRING, self._t[STRING](data=payload), ns)

    # -- whole frames -----------------------------------------------------------------------------------------

    def write(self, frame: SessionFrame) -> None:
        """One frame: colour, depth, CameraInfo, skeleton, truth (see the class docstring)."""
        f = frame.frame
        ns = stamp_to_ns(f.stamp, "frame stamp")
        if self._last_stamp is not None and ns <= self._last_stamp:
            raise BagError(
                f"{self.path}: frame stamp {_fmt(ns)} is not after the previous frame's {_fmt(self._last_stamp)}"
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

    def _marker_array(self, skeletons: Sequence[Skeleton], ns: int) -> Any:
        t = self._t
        index = k4abt_index()
        header = self.header(ns)
        scale = t["geometry_msgs/msg/Vector3"](x=0.05, y=0.05, z=0.05)
        lifetime = t["builtin_interfaces/msg/Duration"](sec=0, nanosec=_MARKER_LIFETIME_NS)
        texture = t["sensor_msgs/msg/CompressedImage"](header=header, format="", data=np.zeros(0, np.uint8))
        mesh = t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8))
        marker, point = t["visualization_msgs/msg/Marker"], t["geometry_msgs/msg/Point"]
        pose = t["geometry_msgs/msg/Pose"]
        identity = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        markers = []
        for s in skeletons:
            if not (0 <= s.user_id <= 21_000_000):
                raise ValueError(
                    f"K4ABT markers need a body id in [0, 21000000] (id = body * 100 + joint), got {s.user_id}"
                )
            r, g, b = _PALETTE[s.user_id % len(_PALETTE)]
            color = t["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=1.0)
            for name in sorted(s.joints, key=lambda n: index.get(n, -1)):
                if name not in index:
                    raise ValueError(f"skeleton joint '{name}' has no K4ABT counterpart; joints: {', '.join(JOINTS)}")
                x, y, z = (float(v) for v in s.joints[name])
                conf = s.confidence.get(name)
                markers.append(
                    marker(
                        header=header,
                        ns="",
                        id=s.user_id * 100 + index[name],
                        type=2,  # SPHERE
                        action=0,  # ADD
                        pose=pose(position=point(x=x, y=y, z=z), orientation=identity),
                        scale=scale,
                        color=color,
                        lifetime=lifetime,
                        frame_locked=False,
                        points=[],
                        colors=[],
                        texture_resource="",
                        texture=texture,
                        uv_coordinates=[],
                        text="" if conf is None else f"{CONFIDENCE_TEXT}{float(conf)!r}",
                        mesh_resource="",
                        mesh_file=mesh,
                        mesh_use_embedded_materials=False,
                    )
                )
        return t[MARKER_ARRAY](markers=markers)

    def _tf_message(self, skeletons: Sequence[Skeleton], ns: int) -> Any:
        t = self._t
        header = self.header(ns)
        vec, quat = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
        stamped, transform = t["geometry_msgs/msg/TransformStamped"], t["geometry_msgs/msg/Transform"]
        identity = quat(x=0.0, y=0.0, z=0.0, w=1.0)
        out = []
        for s in skeletons:
            if s.user_id < 0:
                raise ValueError(f"TF skeleton frames need a user_id >= 0, got {s.user_id}")
            for name, xyz in s.joints.items():
                if name not in JOINTS:
                    raise ValueError(f"skeleton joint '{name}' is not canonical; joints: {', '.join(JOINTS)}")
                if self.skeleton_format == "tf_rep155":
                    link = REP155_LINKS.get(name)
                    if link is None:  # neck, hands: no REP-155 link
                        continue
                else:
                    link = name
                x, y, z = (float(v) for v in xyz)
                out.append(
                    stamped(
                        header=header,
                        child_frame_id=f"{link}_{s.user_id}",
                        transform=transform(translation=vec(x=x, y=y, z=z), rotation=identity),
                    )
                )
        return t[TF_MESSAGE](transforms=out)


def write_session(
    path: str | Path,
    frames: Iterable[SessionFrame],
    topics: BagTopics = BagTopics(),
    **writer_options: Any,
) -> int:
    """Write every frame to a new bag at ``path`` (options as :class:`BagWriter`); returns the number written."""
    with BagWriter(path, topics, **writer_options) as writer:
        for frame in frames:
            writer.write(frame)
        return writer.frames_written


def bag_info(path: str | Path, topics: BagTopics = BagTopics()) -> dict[str, Any]:
    """Summary for the CLI: storage, start/end/duration (s), message count, per-topic type and count, has_truth,
    the skeleton format of ``topics.skeleton`` (``markers``/``tf``/None) and the bag's custom data."""
    p = Path(path)
    reader = _open_any(p)
    try:
        have = reader.topics
        count = reader.message_count
        start = reader.start_time / 1e9 if count else 0.0
        end = (reader.end_time - 1) / 1e9 if count else 0.0  # rosbags' end_time is one past the last message
        custom: dict[str, str] = {}
        for r in reader.readers:
            metadata = getattr(getattr(r, "storage", None), "metadata", None)
            custom.update(getattr(metadata, "custom", None) or {})
        skeleton = None
        if topics.skeleton in have:
            skeleton = {MARKER_ARRAY: "markers", TF_MESSAGE: "tf"}.get(have[topics.skeleton].msgtype)
        elif topics.tf in have:
            skeleton = "tf"
        suffixes = {f.suffix for f in _storage_files(p)}
        storage = "mcap" if ".mcap" in suffixes else "sqlite3" if ".db3" in suffixes else "unknown"
        return {
            "path": str(p),
            "storage": storage,
            "start": start,
            "end": end,
            "duration": end - start,
            "message_count": count,
            "topics": {name: {"type": info.msgtype, "count": info.msgcount} for name, info in sorted(have.items())},
            "has_truth": topics.truth in have and have[topics.truth].msgcount > 0,
            "skeleton": skeleton,
            "custom_data": custom,
        }
    finally:
        reader.close()
