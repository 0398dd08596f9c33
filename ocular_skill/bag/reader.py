"""rosbag2 reader for replay sessions that needs no ROS install (the pure-Python ``rosbags`` library).

Storage: rosbag2 directories (``metadata.yaml`` + one ``.mcap`` or ``.db3`` file) in MCAP or sqlite3, or a bare
``.mcap``/``.db3`` file. Messages are CDR with the bag's own embedded message definitions (the ROS 2 Jazzy
definitions when a bag has none). The conversions are :mod:`ocular_skill.messages`'; the synchronisation rules
are :class:`~ocular_skill.messages.pairing.FrameSync`'s (the same as the ROS node's).

Topics (:class:`BagTopics`, defaults after common ROS 2 camera drivers) and messages:

- colour ``/camera/color/image_raw``: ``sensor_msgs/Image`` ``rgb8``, ``bgr8``, ``rgba8`` or ``bgra8``; depth
  ``/camera/depth/image_raw`` registered to the colour image: ``16UC1`` (mm) or ``32FC1`` (m)
  (:mod:`~ocular_skill.messages.images`).
- camera info ``/camera/color/camera_info``: one per frame or only on change; frames before the first are skipped
  (counted, logged), so a recording that starts a few ms before the driver's first CameraInfo still plays.
- skeleton ``/body_tracking_data`` as ``visualization_msgs/MarkerArray`` (the Azure Kinect driver's convention,
  :mod:`~ocular_skill.messages.skeletons`) or ``tf2_msgs/TFMessage``; when that topic is absent, ``/tf``
  (+ ``/tf_static``), composed by :mod:`ocular_skill.bag.tf`; a warning names another topic that looks like the
  skeleton (a renamed one) and tells when ``/tf`` holds no joint frame at all (no frame would get a skeleton).
  The format is taken from the topic's message type.
  Marker positions are taken to be in the images' optical frame: with the real driver the markers are in the depth
  camera's frame, a few cm and degrees from the colour camera's; a differing ``frame_id`` is logged once.
- ground truth ``/ocular/ground_truth``: ``std_msgs/String`` JSON (:mod:`~ocular_skill.messages.truth`). String
  has no header: the message's log (receive) time is its stamp; the writer sets it to the frame's stamp. Truth
  holds until the next truth message (nearest earlier), so a hand-made bag may carry it only where it changes.

Bad input: a problem that would hit every message (a required topic missing, a wrong message type, an unsupported
encoding, a skeleton in millimetres, invalid ground truth, a bag file that does not open) raises
:class:`BagError` naming the bag (or its storage file), the topic and the stamp. A damaged part of a bag that opened
(:mod:`~ocular_skill.bag.damage`: an unreadable MCAP chunk is stepped over, sqlite stops there) is a skip of its
messages, told in :attr:`BagReader.damage` and a warning saying where and which log times. A problem with one
message (its header stamp going backwards or repeating, truncated image data, a step/height/data-length mismatch,
colour and depth of different sizes, a CameraInfo of another size or with invalid intrinsics, an unpaired image, no
CameraInfo yet) is a skip: counted in :attr:`BagReader.skipped` by reason, the first of each reason logged as a
warning (``strict=True`` makes every skip a BagError). A bag from which no frame at all can be read raises BagError
with the skip counts.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from rosbags.highlevel import AnyReader

from ocular_skill.bag.common import (
    DEFAULT_TOPICS,
    BagError,
    BagTopics,
    open_any,
    storage_files,
    topic_list,
    typestore,
    where_file,
)
from ocular_skill.bag.damage import SKIP_DAMAGED, Damage, decoded_messages
from ocular_skill.bag.tf import ParentConvention, TfSkeletons, frame_name
from ocular_skill.config import OcularConfig, SyncConfig
from ocular_skill.messages.names import CAMERA_INFO, IMAGE, MARKER_ARRAY, STRING, TF_MESSAGE, MessageError
from ocular_skill.messages.pairing import (
    DEFAULT_SYNC,
    SKIP_BAD_CAMERA_INFO,
    SKIP_CAMERA_INFO_SIZE,
    SKIP_COLOR_BACKWARDS,
    SKIP_COLOR_DATA,
    SKIP_COLOR_UNPAIRED,
    SKIP_DEPTH_BACKWARDS,
    SKIP_DEPTH_DATA,
    SKIP_DEPTH_UNPAIRED,
    SKIP_NO_CAMERA_INFO,
    SKIP_SIZE_MISMATCH,
    FrameSync,
    StampHistory,
    Stream,
)
from ocular_skill.messages.skeletons import CONFIDENCE_TEXT, Person, transforms
from ocular_skill.messages.stamps import fmt_ns, header_ns
from ocular_skill.messages.truth import truth_from_json
from ocular_skill.perception.skeleton_formats import K4ABT_INDEX, REP155_LINKS
from ocular_skill.session import SessionFrame, Truth
from ocular_skill.vocabulary import closest

__all__ = [
    "CONFIDENCE_TEXT",
    "MARKER_ARRAY",
    "REP155_LINKS",
    "SKIP_BAD_CAMERA_INFO",
    "SKIP_CAMERA_INFO_SIZE",
    "SKIP_COLOR_BACKWARDS",
    "SKIP_COLOR_DATA",
    "SKIP_COLOR_UNPAIRED",
    "SKIP_DAMAGED",
    "SKIP_DEPTH_BACKWARDS",
    "SKIP_DEPTH_DATA",
    "SKIP_DEPTH_UNPAIRED",
    "SKIP_NO_CAMERA_INFO",
    "SKIP_SIZE_MISMATCH",
    "STRING",
    "TF_MESSAGE",
    "BagError",
    "BagReader",
    "BagTopics",
    "bag_info",
    "k4abt_index",
    "typestore",
]

log = logging.getLogger(__name__)


def k4abt_index() -> dict[str, int]:
    """Canonical joint -> K4ABT index (a copy of :data:`~ocular_skill.perception.skeleton_formats.K4ABT_INDEX`)."""
    return dict(K4ABT_INDEX)


@dataclass(frozen=True)
class SkeletonHints:
    """How a missing skeleton topic's error and warning say to name another topic and to replay without one:
    the Python API's words by default; ``ocular replay`` passes its options' (:data:`CLI_SKELETON_HINTS`)."""

    topic: str = "--skeleton-topic / BagTopics(skeleton=...)"
    without: str = "pass require_skeleton=False to replay without one"


CLI_SKELETON_HINTS = SkeletonHints(
    topic="--skeleton-topic",
    without="--skeleton-topic TOPIC names another; --skeleton depth finds the person in the depth image instead",
)


class BagReader:
    """Replay a rosbag2 bag as time-ordered :class:`SessionFrame` s (see the module docstring for conventions).

    The constructor opens the bag once to check it (topics, types) and raises :class:`BagError` at once for a
    missing topic or a corrupt file. :meth:`frames` re-reads the bag on every call: first the small topics (camera
    info, skeleton, truth), then colour and depth streamed in log order, so memory stays at a few images.
    ``pair_tolerance``, ``skeleton_max_age``, ``tf_group_window`` and ``person`` default to :class:`SyncConfig`'s
    (``config.sync``); :meth:`from_config` takes them from a config section.
    """

    def __init__(
        self,
        path: str | Path,
        topics: BagTopics = DEFAULT_TOPICS,
        *,
        pair_tolerance: float = DEFAULT_SYNC.pair_tolerance,
        skeleton_max_age: float = DEFAULT_SYNC.skeleton_max_age,
        person: Person = DEFAULT_SYNC.person,
        require_skeleton: bool = True,
        tf_parent_convention: ParentConvention = "auto",
        tf_swap_left_right: bool = False,
        tf_group_window: float = DEFAULT_SYNC.tf_group_window,
        strict: bool = False,
        skeleton_hints: SkeletonHints | None = None,
    ) -> None:
        self.path = _storage_path(Path(path))
        self.skeleton_hints = skeleton_hints or SkeletonHints()
        self.topics = topics
        try:
            self.sync = SyncConfig(pair_tolerance, skeleton_max_age, tf_group_window, person)
        except ValueError as exc:
            raise ValueError(f"BagReader: {exc}") from None
        if tf_parent_convention not in ("auto", "optical", "ros_body"):
            raise ValueError(
                f"BagReader tf_parent_convention must be 'auto', 'optical' or 'ros_body', got {tf_parent_convention!r}"
            )
        self.person = person
        self.require_skeleton = require_skeleton
        self.tf_parent_convention = tf_parent_convention
        self.tf_swap_left_right = tf_swap_left_right
        self.strict = strict
        self.skipped: Counter[str] = Counter()
        """Frames/messages skipped in the last :meth:`frames` pass, by reason (``SKIP_*`` constants)."""
        self.skeleton_source: Literal["markers", "tf"] | None = None
        self.damage: list[Damage] = []
        """The damaged parts of the bag met in the last :meth:`frames` pass (their messages skipped)."""
        self._logged: set[str] = set()
        reader = open_any(self.path)
        try:
            self.bag_topics = {t: info.msgtype for t, info in reader.topics.items()}
            self._check_topics(reader)
        finally:
            reader.close()

    @classmethod
    def from_config(
        cls, path: str | Path, topics: BagTopics = DEFAULT_TOPICS, sync: SyncConfig = DEFAULT_SYNC, **options: Any
    ) -> BagReader:
        """A reader with the synchronisation of ``sync`` (``config.sync``); other options as the constructor."""
        return cls(
            path,
            topics,
            pair_tolerance=sync.pair_tolerance,
            skeleton_max_age=sync.skeleton_max_age,
            tf_group_window=sync.tf_group_window,
            person=sync.person,
            **options,
        )

    @classmethod
    def for_config(
        cls, path: str | Path, config: OcularConfig, topics: BagTopics = DEFAULT_TOPICS, **options: Any
    ) -> BagReader:
        """The reader a replay with ``config`` reads ``path`` with (``ocular replay`` and
        :func:`ocular_skill.testing.replay` both open bags here): ``config.sync``'s synchronisation, and a skeleton
        topic required unless ``config.skeleton.source`` finds skeletons in the depth image (``depth``/``auto``)."""
        options.setdefault("require_skeleton", config.skeleton.source not in ("depth", "auto"))
        return cls.from_config(path, topics, config.sync, **options)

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
                    f"{self.path}: {what} topic '{topic}' is not in the bag{hint}; topics: {topic_list(reader)}"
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
            # the documented fallback (openni_tracker, REP-155 publish on /tf), told with a warning when another
            # topic looks like the skeleton and the replay needs the recorded one (not for a depth/auto source)
            hint = self._skeleton_hint(have)
            log.log(logging.WARNING if hint and self.require_skeleton else logging.INFO,
                    "%s: skeleton topic '%s' is not in the bag%s; reading skeletons from the joint frames of '%s' "
                    "instead", self.path, t.skeleton, hint, t.tf)
        elif self.require_skeleton:
            raise BagError(
                f"{self.path}: no skeleton: neither '{t.skeleton}' (MarkerArray or TFMessage) nor '{t.tf}' is in the "
                f"bag{self._skeleton_hint(have)} ({self.skeleton_hints.without}); topics: "
                f"{topic_list(reader)}"
            )

    def _skeleton_hint(self, have: dict[str, Any]) -> str:
        """`` (did you mean 'x'? ...)``: the bag's skeleton-typed topic most like the one asked for, if any."""
        t = self.topics
        options = [name for name, info in have.items()
                   if info.msgtype in (MARKER_ARRAY, TF_MESSAGE) and name not in (t.tf, t.tf_static)]
        near = closest(t.skeleton, options) or (options[0] if len(options) == 1 else None)
        return f" (did you mean '{near}'? {self.skeleton_hints.topic})" if near else ""

    def _skip(self, reason: str, stream: Stream, stamp: int, detail: str = "") -> None:
        t = self.topics
        topic = {"colour": t.color, "depth": t.depth, "camera_info": t.camera_info, "skeleton": t.skeleton}[stream]
        what = f"{self.path}: topic {topic} at {fmt_ns(stamp)}: {reason}{': ' + detail if detail else ''}"
        if self.strict:
            raise BagError(what)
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
        """(topic, log time ns, message) in log order, past damaged parts and messages where the storage allows
        (:mod:`ocular_skill.bag.damage`: each told by :meth:`_damaged`); a topic whose messages do not decode (its
        first two, or only one) is a BagError."""
        wanted = set(topics)
        conns = [c for c in reader.connections if c.topic in wanted]
        if not conns:
            return
        for conn, logtime, msg in decoded_messages(reader, conns, self._damaged, where_file(self.path), self.path):
            yield conn.topic, logtime, msg

    def _damaged(self, damage: Damage) -> None:
        """A part of the bag lost: its messages counted among the skips, one warning per part (BagError when
        strict)."""
        if self.strict:
            raise BagError(damage.describe())
        self.skipped[SKIP_DAMAGED] += damage.count
        if damage.key not in {d.key for d in self.damage}:
            self.damage.append(damage)
            log.warning("%s", damage.describe())

    def frames(self) -> Iterator[SessionFrame]:
        """Time-ordered frames (by colour header stamp); resets and fills :attr:`skipped`."""
        self._logged = set()
        t = self.topics
        sync = FrameSync(self.sync, on_skip=self._skip,  # a warning names the bag and topics, as the node's does
                         on_warn=lambda text: self._warn_once(text, f"{self.path}: {t.color}, {t.depth}: {text}"))
        self.skipped = sync.skipped
        self.damage = []
        reader = open_any(self.path)
        n = 0
        try:
            truths = self._read_side(reader, sync)
            for frame in self._images(reader, sync):
                found = truths.at_or_before(frame.stamp_ns)
                n += 1
                yield SessionFrame(frame.frame, frame.skeleton, found[1] if found else None)
        finally:
            reader.close()
        if self.skipped:
            log.info("%s: %d frames read, skipped %s", self.path, n, dict(self.skipped))
        if n == 0:
            raise BagError(f"{self.path}: no frame could be read; skipped: {dict(self.skipped) or 'nothing'}")

    __iter__ = frames

    # pass 1: the small topics ------------------------------------------------------------------------------

    def _read_side(self, reader: AnyReader, sync: FrameSync) -> StampHistory[Truth | None]:
        """CameraInfo and skeleton samples into ``sync``; the truth history returned."""
        t = self.topics
        topics = [t.camera_info]
        if t.truth in reader.topics:
            topics.append(t.truth)
        tf_topics: set[str] = set()
        tf = None
        if self.skeleton_source == "markers":
            topics.append(t.skeleton)
        elif self.skeleton_source == "tf":
            tf_topics = {t.skeleton} if t.skeleton in reader.topics else set()
            for name in (t.tf, t.tf_static):  # joint frames and the chains that place them
                if name in reader.topics and reader.topics[name].msgtype == TF_MESSAGE:
                    tf_topics.add(name)
            topics.extend(tf_topics)
            where = f"{self.path}: topic {'/'.join(sorted(tf_topics))}"
            tf = TfSkeletons(
                group_window_ns=round(self.sync.tf_group_window * 1e9),
                parent_convention=self.tf_parent_convention,
                swap_left_right=self.tf_swap_left_right,
                person=self.sync.person,
                warn=lambda key, text: self._warn_once(key, f"{where}: {text}"),
            )
        truths: StampHistory[Truth | None] = StampHistory()
        image_frame: str | None = None  # the frame of the earliest CameraInfo
        first_info = 0
        marker_frames: set[str] = set()
        for topic, logtime, msg in self._messages(reader, topics):
            if topic == t.camera_info:
                sync.add_camera_info(msg)
                if image_frame is None or header_ns(msg) < first_info:
                    image_frame, first_info = str(msg.header.frame_id), header_ns(msg)
            elif topic == t.truth:
                try:
                    truths.add(logtime, truth_from_json(msg.data))
                except MessageError as exc:
                    raise BagError(f"{self.path}: topic {topic} at {fmt_ns(logtime)}: {exc}") from None
            elif tf is not None and topic in tf_topics:
                for transform in transforms(msg):
                    try:
                        tf.add(transform, static=topic == t.tf_static)
                    except MessageError as exc:
                        raise BagError(f"{self.path}: topic {topic} at {fmt_ns(transform.stamp_ns)}: {exc}") from None
            elif topic == t.skeleton:
                try:
                    bodies = sync.add_markers(msg, logtime)
                except MessageError as exc:
                    raise BagError(f"{self.path}: topic {topic} at {fmt_ns(exc.stamp_ns or logtime)}: {exc}") from None
                if bodies.frame_id:
                    marker_frames.add(bodies.frame_id)
        if tf is not None:
            try:
                samples = tf.samples(image_frame or "")
            except MessageError as exc:
                raise BagError(
                    f"{self.path}: topic {'/'.join(sorted(tf_topics))} at {fmt_ns(exc.stamp_ns or 0)}: {exc}"
                ) from None
            for stamp, skeleton in samples:
                sync.add_skeleton(stamp, skeleton)
            if not samples:
                seen = sorted(tf.buffer.edges)
                log.log(logging.WARNING if self.require_skeleton else logging.INFO,
                        "%s: no skeleton joint frame (like 'head_1' or 'l_wrist_<id>') among its %d child frames "
                        "%s%s: every frame replays without a recorded skeleton", where, len(seen), seen[:6],
                        " ..." if len(seen) > 6 else "")
        if marker_frames:
            self._marker_frames(marker_frames, image_frame or "")
        return truths

    def _marker_frames(self, frames: set[str], image_frame: str) -> None:
        other = sorted(f for f in frames if frame_name(f) != frame_name(image_frame))
        if other and image_frame:
            self._warn_once(
                "marker frame",
                f"{self.path}: skeleton markers are in frame(s) {other}, the images in '{image_frame}'; positions are "
                "used as if in the image frame (for the Azure Kinect driver's depth_camera_link that is a few cm off)",
            )

    # pass 2: colour and depth ---------------------------------------------------------------------------

    def _images(self, reader: AnyReader, sync: FrameSync) -> Iterator[Any]:
        t = self.topics
        for topic, _logtime, msg in self._messages(reader, [t.color, t.depth]):
            kind: Literal["colour", "depth"] = "colour" if topic == t.color else "depth"
            try:
                yield from sync.add_image(kind, msg)
            except MessageError as exc:
                raise BagError(f"{self.path}: topic {topic} at {fmt_ns(header_ns(msg))}: {exc}") from None
        yield from sync.flush()


def _storage_path(path: Path) -> Path:
    """``path``, or the one sqlite3 file of a directory without ``metadata.yaml`` (a recording interrupted before
    rosbag2 wrote it: sqlite commits as it goes, so the file is whole; an MCAP one is salvaged as it is)."""
    try:
        if not path.is_dir() or (path / "metadata.yaml").exists():
            return path
        files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    except (OSError, ValueError):  # a name over the file system's limit: open_any says so
        return path
    if len(files) != 1 or files[0].suffix != ".db3":
        return path
    log.warning("%s has no metadata.yaml (an interrupted recording?): reading its storage file %s", path, files[0].name)
    return files[0]


def bag_info(path: str | Path, topics: BagTopics = DEFAULT_TOPICS) -> dict[str, Any]:
    """Summary for the CLI: storage, start/end/duration (s), message count, per-topic type and count, has_truth,
    the skeleton format of ``topics.skeleton`` (``markers``/``tf``/None) and the bag's custom data."""
    p = _storage_path(Path(path))
    reader = open_any(p)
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
            skeleton = {MARKER_ARRAY: "markers", TF_MESSAGE: "tf"}.get(str(have[topics.skeleton].msgtype))
        elif topics.tf in have:
            skeleton = "tf"
        suffixes = {f.suffix for f in storage_files(p)}
        storage = "mcap" if ".mcap" in suffixes else "sqlite3" if ".db3" in suffixes else "unknown"
        return {
            "path": str(path),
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
