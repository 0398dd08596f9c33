"""The skill's frame source on live topics: colour, depth, CameraInfo and skeleton subscriptions on a host node.

Frames are built by :class:`~ocular_skill.messages.pairing.FrameSync`, the same pairing and skeleton association
as bag replay: colour and depth paired by nearest header stamp within ``sync.pair_tolerance``, the newest
CameraInfo stamped no later than the frame, the newest skeleton at or before the frame (re-associated when the tree
takes the frame, so a tracker that lags the camera by a few ms still counts). :meth:`RosFrameSource.latest` gives the
newest complete frame; frames the tree had no tick for are counted as ``superseded``, never queued.

CameraInfo from an on-change driver comes once: the newest one held is kept over a deactivate/activate (stamped 0,
so it serves any frame until a newer one comes), and the subscription is transient-local when every publisher
discovered on the topic is latched (the message sent before the node subscribed is delivered), volatile otherwise
(it matches any publisher; re-checked once a second while no CameraInfo is held, for a latched driver that came up
after the node).

A frame with the pixels of the previous one under a new stamp (a frozen driver) is dropped and counted too, so the
tree keeps the earlier frame and finds it stale after ``intake.max_age``.

A message with a wrong encoding, size or intrinsics is dropped with a warning naming the topic and the reason
(throttled to one per topic and reason every ``ros.warn_period`` s) and counted in the topic's statistics, which
``/diagnostics`` reports with received against expected counts, ages, stalls and stamps on another time base than
the node's clock (also a throttled warning: a bag played without ``--clock``, a camera whose clock is not synced).

Skeleton arrays are taken serialised (``raw``) and decoded only when the tree takes a frame: the newest stamped at
or before that frame (the one it is associated with) and any empty array (no header) after it; later ones wait for
a later frame (at most :data:`SKELETONS_WAITING`). Decoding one Azure Kinect MarkerArray into Python objects takes
about 1.3 ms, so a flooded skeleton topic would otherwise starve the tick. The others are counted as ``superseded``
in the topic's statistics (each stamp, read from the serialised bytes, still counts as received: the first joint ADD
marker's, as the decoder takes it, not a leading DELETEALL's; :mod:`~ocular_skill.messages.marker_cdr`).

Of several people on the skeleton topic the node follows one (:class:`~ocular_skill.messages.skeletons.PersonTracker`:
the nearest when nobody is tracked, then that person while the tracker sees them); when another node publishes on
the topic too, arrays holding only other bodies are dropped and counted.

Skeleton sources (``skeleton.source``, :class:`~ocular_skill.sources.SkeletonSelector` in the tree's intake does the
choosing): ``markers`` and ``auto`` subscribe to ``ros.skeleton_topic`` (``visualization_msgs/MarkerArray``, Azure
Kinect body tracking); ``depth`` subscribes to no skeleton topic (the intake finds the person in the depth image);
``tf`` (TF joint frames) is refused at construction, so configure fails saying why (:func:`tf_unavailable`).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import MarkerArray

from ocular_skill.bag.tf import frame_name
from ocular_skill.behaviours.base import is_strict
from ocular_skill.config import OcularConfig
from ocular_skill.messages.marker_cdr import marker_array_stamp_ns
from ocular_skill.messages.names import MessageError
from ocular_skill.messages.pairing import (
    PENDING_SPAN,
    SKIP_BAD_CAMERA_INFO,
    SKIP_COLOR_WAITED,
    SKIP_DEPTH_WAITED,
    STAMP_JUMP_BACK,
    FrameSync,
    ImageKind,
    SyncedFrame,
)
from ocular_skill.messages.stamps import header_ns
from ocular_skill.messages.time_base import clock_offset_text
from ocular_skill.ros.clock import node_seconds
from ocular_skill.ros.qos import latched_only, qos_profile
from ocular_skill.ros.stats import Throttle, TopicStats
from ocular_skill.sources import SKELETON_SOURCES, frame_fingerprint
from ocular_skill.types import CameraIntrinsics, RGBDFrame, Skeleton

HISTORY = 60
"""CameraInfo / skeleton samples and unpaired images FrameSync keeps (2 s at 30 Hz; unpaired images also at most
``max(PENDING_SPAN, intake.max_age)`` of stamps: a frame paired later is stale to the tree)."""

SKIP_REPEATED_PIXELS = "pixels repeat the previous frame (a frozen camera driver re-stamping its last image?)"
"""The drop reason of a frame whose pixels equal the previous frame's (:func:`~ocular_skill.sources.frame_fingerprint`):
the tree keeps the earlier frame, which turns stale after ``intake.max_age``. Not checked with
``intake.detect_frozen: false`` (a noise-free simulated camera repeats its pixels while it works)."""

SKELETONS_WAITING = 3
"""Serialised skeleton arrays kept for the next frame the tree takes (the newest: the tracker's sample at or before
the frame and those after it); an older one waiting is superseded, counted and never decoded."""

SKELETON_TOPIC_SOURCES = ("markers", "auto")
"""The skeleton sources that subscribe to ``ros.skeleton_topic`` (a MarkerArray topic)."""


def tf_unavailable() -> str:
    """Why the node cannot take ``skeleton.source: tf``."""
    try:
        import tf2_msgs.msg  # noqa: F401
    except ImportError:
        return ("skeleton.source 'tf' needs tf2_msgs (TF joint frames of openni_tracker or REP-155), which has no pip "
                "wheel: source a ROS 2 install that has it (ros-jazzy-tf2-msgs), or use markers, depth or auto")
    return ("skeleton.source 'tf': the node does not subscribe to TF skeletons yet (ocular replay reads them from a "
            "bag's /tf); use markers, depth or auto")


class RosFrameSource:
    """``latest() -> (RGBDFrame | None, Skeleton | None)`` from subscriptions on a node (see the module doc).

    :meth:`attach` binds it to a node; :meth:`listen` / :meth:`unlisten` create and destroy the subscriptions
    (a lifecycle node does so on activate / deactivate); :meth:`detach` releases everything."""

    def __init__(self, config: OcularConfig, skeleton_source: str | None = None) -> None:
        skeleton_source = config.skeleton.source if skeleton_source is None else skeleton_source
        if skeleton_source not in SKELETON_SOURCES:
            raise ValueError(f"skeleton source must be one of {', '.join(SKELETON_SOURCES)}, got {skeleton_source!r}")
        if skeleton_source == "tf":
            raise ValueError(tf_unavailable())
        self.config = config
        self.ros = config.ros
        self.skeleton_source = skeleton_source
        self.topics = {"colour": self.ros.color_topic, "depth": self.ros.depth_topic,
                       "camera_info": self.ros.camera_info_topic}
        if skeleton_source in SKELETON_TOPIC_SOURCES:
            self.topics["skeleton"] = self.ros.skeleton_topic
        self.node: Any = None
        self._lock = threading.Lock()
        self._subs: list[Any] = []
        self.group: Any = None
        """Callback group of the subscriptions (the tree, the control services and the timers stay in the node's
        default group), for a host that spins a multi-threaded executor. The node itself spins rclpy's
        single-threaded one: under a flood the multi-threaded one starved the tick (see ``ocular_skill.ros.node``)."""
        self.throttle = Throttle(self.ros.warn_period)
        self._info_sub: Any = None
        self._info_durability, self._latched_checked = DurabilityPolicy.VOLATILE, -math.inf
        self._reset()

    def _reset(self) -> None:
        self._sync = FrameSync(self.config.sync, on_skip=self._on_skip, history=HISTORY, jump_back=STAMP_JUMP_BACK,
                               pending_span=max(PENDING_SPAN, self.config.intake.max_age),
                               on_warn=self._on_sync_warning)
        self._latest: SyncedFrame | None = None
        self._publishers_checked = -math.inf
        self._raw_markers: deque[tuple[bytes, int, int | None]] = deque()  # (data, receipt ns, stamp ns)
        self._fingerprint: tuple[int, int, int, int] | None = None
        self._taken = True
        self.frame_id = ""
        self.superseded = 0
        self.frames = 0
        self.listening_since: float | None = None
        self.stats = {kind: TopicStats(name, self.ros.stall_timeout) for kind, name in self.topics.items()}
        self.info_kept = False
        """Whether the CameraInfo in use came before the last :meth:`listen` (kept over a deactivate/activate)."""
        self._marker_frame_warned = False
        self._exact: deque[tuple[float, int]] = deque(maxlen=8)  # (frame.stamp, its header stamp in ns)

    # -- lifecycle ----------------------------------------------------------------------------------------------
    def attach(self, node: Any) -> None:
        self.node = node
        self.group = MutuallyExclusiveCallbackGroup()

    def listen(self) -> None:
        """Create the subscriptions (fresh statistics and pairing state)."""
        if self.node is None:
            raise RuntimeError("RosFrameSource.listen(): attach(node) first")
        self.unlisten()
        with self._lock:
            kept = self._sync.infos.values[-1] if self._sync.infos.values else None
            self._reset()
            if kept is not None:  # an on-change driver sent it once, before a deactivate: it is not sent again
                self._sync.infos.add(0, kept)  # stamped 0: valid for any frame until a newer one comes (the
                self.info_kept = isinstance(kept, CameraIntrinsics)  # driver may be on another time base now)
            self.listening_since = self._now()
        r = self.ros
        self._info_durability = self._camera_info_durability()
        self._info_sub = self._subscribe(CameraInfo, "camera_info", self._on_camera_info, r.camera_info_qos,
                                         durability=self._info_durability)
        self._subs = [
            self._subscribe(Image, "colour", self._on_color, r.color_qos),
            self._subscribe(Image, "depth", self._on_depth, r.depth_qos),
            self._info_sub,
            *self._skeleton_subscriptions(),
        ]

    def _subscribe(self, msg_type: Any, kind: str, callback: Callable[[Any], None], reliability: str,
                   raw: bool = False, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> Any:
        return self.node.create_subscription(msg_type, self.topics[kind], self._guard(kind, callback),
                                             qos_profile(reliability, self.ros.qos_depth, durability),
                                             callback_group=self.group, raw=raw)

    def _camera_info_durability(self) -> DurabilityPolicy:
        """Transient-local when every CameraInfo publisher discovered is (:func:`latched_only`: a latched on-change
        driver's one message, sent before this subscription, is delivered), else volatile (it matches any).

        Not rclpy's ``BEST_AVAILABLE`` durability: with no publisher discovered yet (the node up before the camera)
        it resolves to transient-local, and a volatile CameraInfo publisher (most drivers) appearing later is
        incompatible, never heard (measured on Jazzy)."""
        latched = latched_only(self.node.get_publishers_info_by_topic(self.topics["camera_info"]))
        return DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE

    def _check_latched_camera_info(self) -> None:
        """While no CameraInfo is held, at most once a second: a volatile CameraInfo subscription whose publishers
        are now all latched (the driver came up after the node: its one message may have gone before the two
        matched) is made again transient-local, which has the publisher deliver it."""
        now = time.monotonic()
        if (self._info_sub is None or self._sync.infos.values or now - self._latched_checked < 1.0
                or self._info_durability == DurabilityPolicy.TRANSIENT_LOCAL):
            return
        self._latched_checked = now
        if self._camera_info_durability() != DurabilityPolicy.TRANSIENT_LOCAL:
            return
        old = self._info_sub
        self._info_durability = DurabilityPolicy.TRANSIENT_LOCAL
        self._info_sub = self._subscribe(CameraInfo, "camera_info", self._on_camera_info, self.ros.camera_info_qos,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._subs = [self._info_sub if s is old else s for s in self._subs]
        self.node.destroy_subscription(old)
        self.node.get_logger().info(f"{self.topics['camera_info']}: no CameraInfo yet and its publishers are "
                                    "latched (transient-local): subscribed again transient-local to get it")

    def _guard(self, kind: str, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        """``callback`` with a catch-all: an unexpected exception drops the message (counted in the topic's
        statistics, a throttled warning) instead of ending the executor's spin; strict mode re-raises it (as
        :meth:`~ocular_skill.behaviours.base.OcularBehaviour.update` does)."""

        def guarded(msg: Any) -> None:
            try:
                callback(msg)
            except Exception as exc:
                self._callback_error(kind, exc)

        return guarded

    def _callback_error(self, kind: str, exc: Exception) -> None:
        if is_strict():
            raise exc
        reason = f"callback error: {type(exc).__name__}"
        with self._lock:
            self.stats[kind].drop(reason)
        self._warn(kind, reason, str(exc))

    def _skeleton_subscriptions(self) -> list[Any]:
        """The subscriptions the chosen skeleton source needs (none for a source computed from the frame)."""
        r = self.ros
        if self.skeleton_source in SKELETON_TOPIC_SOURCES:
            return [self._subscribe(MarkerArray, "skeleton", self._on_raw_markers, r.skeleton_qos, raw=True)]
        return []  # depth: the intake finds the person in the depth image

    def unlisten(self) -> None:
        """Destroy the subscriptions; the newest frame is forgotten (an old frame must not be ticked on later)."""
        subs, self._subs, self._info_sub = self._subs, [], None
        if self.node is not None:
            for sub in subs:
                self.node.destroy_subscription(sub)
        with self._lock:
            self._latest = None
            self.listening_since = None
            self._sync.drop_pending()  # the images waiting for a partner: none will come while inactive
            self._raw_markers.clear()

    @property
    def listening(self) -> bool:
        return bool(self._subs)

    def detach(self) -> None:
        self.unlisten()
        self.node = self.group = None

    # -- the FrameSource protocol -------------------------------------------------------------------------------
    def latest(self) -> tuple[RGBDFrame | None, Skeleton | None]:
        """The newest frame, taken under the lock, and its skeleton, decoded for that frame's stamp: a frame a
        host's other executor thread pairs meanwhile waits for the next call (with its own skeleton)."""
        with self._lock:
            synced = self._latest
            self._taken = self._taken or synced is not None
        self._decode_markers(synced.stamp_ns if synced is not None else None)
        if synced is None:
            return None, None
        with self._lock:
            if not self._exact or self._exact[-1][1] != synced.stamp_ns:
                self._exact.append((synced.frame.stamp, synced.stamp_ns))
            return synced.frame, self._skeleton_for(synced)

    def stamp_ns_of(self, stamp: float) -> int | None:
        """The exact header stamp (ns) of a recent frame of :meth:`latest` by its ``frame.stamp`` (float seconds
        lose an epoch stamp's ns; outputs are stamped with this), None for another."""
        with self._lock:
            return next((ns for s, ns in reversed(self._exact) if s == stamp), None)

    def _skeleton_for(self, synced: SyncedFrame) -> Skeleton | None:
        """The frame's skeleton by the chosen source: for markers, re-associated now (a lagging tracker's sample
        for this stamp may have arrived since the frame was paired)."""
        found = self._sync.skeleton_at(synced.stamp_ns)  # exact: epoch ns do not survive float seconds
        return found if found is not None else synced.skeleton

    # -- callbacks ------------------------------------------------------------------------------------------------
    def _now(self) -> float:
        return node_seconds(self.node)

    def _warn(self, kind: str, reason: str, detail: str = "") -> None:
        topic = self.topics[kind]
        if self.node is not None and self.throttle.ready((topic, reason), self._now()):
            suppressed = self.throttle.suppressed.pop((topic, reason), 0)
            more = f" ({suppressed} more since the last warning)" if suppressed else ""
            self.node.get_logger().warning(f"{topic}: dropped: {reason}{': ' + detail if detail else ''}{more}")

    def _on_skip(self, reason: str, stream: str, stamp_ns: int, detail: str) -> None:
        if reason in (SKIP_COLOR_WAITED, SKIP_DEPTH_WAITED):  # the partner stream's fault: counted, not a drop
            self.stats[stream].supersede()
            return
        self.stats[stream].drop(reason)
        self._warn(stream, reason, detail)

    def _receive(self, kind: str, msg: Any) -> None:
        try:
            stamp = header_ns(msg) * 1e-9
        except AttributeError:
            stamp = None
        self.stats[kind].receive(stamp, self._now())

    def _on_image(self, kind: ImageKind, msg: Image) -> None:
        with self._lock:
            self._receive(kind, msg)
            try:
                frames = self._sync.add_image(kind, msg)
            except MessageError as exc:
                self.stats[kind].drop(str(exc).split(";")[0])
                self._warn(kind, str(exc))
                return
            except ValueError as exc:  # e.g. an RGBDFrame the intrinsics do not fit
                self.stats[kind].drop(f"invalid frame: {exc}")
                self._warn(kind, f"invalid frame: {exc}")
                return
            for synced in frames:
                fingerprint = frame_fingerprint(synced.frame) if self.config.intake.detect_frozen else None
                if fingerprint is not None and fingerprint == self._fingerprint:  # a frozen driver re-stamping
                    self.stats["colour"].drop(SKIP_REPEATED_PIXELS)
                    self._warn("colour", SKIP_REPEATED_PIXELS, f"stamp {synced.stamp_ns / 1e9:.3f} s")
                    continue
                self._fingerprint = fingerprint
                if not self._taken:
                    self.superseded += 1
                self._latest, self._taken = synced, False
                self.frames += 1
                self.frame_id = synced.frame_id or self.frame_id  # the optical frame markers and points are in

    def _on_sync_warning(self, text: str) -> None:
        """A pairing problem that drops nothing (depth in another frame than colour): warned once per :meth:`listen`."""
        if self.node is not None:
            self.node.get_logger().warning(f"{self.topics['colour']}, {self.topics['depth']}: {text}")

    def _on_color(self, msg: Image) -> None:
        self._on_image("colour", msg)  # the output frame_id is the paired frames' (not a dropped image's)

    def _on_depth(self, msg: Image) -> None:
        self._on_image("depth", msg)

    def _on_camera_info(self, msg: CameraInfo) -> None:
        with self._lock:
            self._receive("camera_info", msg)
            got = self._sync.add_camera_info(msg)
            if isinstance(got, str):  # counted once here; the frames it spoils are colour drops (FrameSync's)
                self.stats["camera_info"].drop(f"{SKIP_BAD_CAMERA_INFO}: {got}")
                self._warn("camera_info", SKIP_BAD_CAMERA_INFO, got)

    def _several_trackers(self) -> bool:
        """Whether more than one node publishes on the skeleton topic (asked of the ROS graph at most once a
        second): then a body far from the tracked person is another person's (see ``PersonTracker``)."""
        now = time.monotonic()
        if self.node is not None and now - self._publishers_checked >= 1.0:
            self._publishers_checked = now
            self._sync.people.several_sources = self.node.count_publishers(self.topics["skeleton"]) > 1
        return self._sync.people.several_sources

    def _now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds if self.node is not None else 0

    def _on_raw_markers(self, data: bytes) -> None:
        """A serialised MarkerArray: received now (its stamp read from the bytes), decoded when the tree takes a
        frame (:meth:`_decode_markers`); the oldest waiting beyond :data:`SKELETONS_WAITING` is superseded."""
        now_ns = self._now_ns()
        stamp = marker_array_stamp_ns(data)  # the first joint ADD marker's (not a DELETEALL's, stamped 0)
        with self._lock:
            self.stats["skeleton"].receive(stamp * 1e-9 if stamp is not None else None, now_ns * 1e-9)
            self._raw_markers.append((data, now_ns, stamp))
            if len(self._raw_markers) > SKELETONS_WAITING:
                self._raw_markers.popleft()
                self.stats["skeleton"].supersede()

    def _decode_markers(self, limit: int | None) -> None:
        """Decode the newest waiting skeleton array stamped at or before ``limit`` (the taken frame's stamp; any
        when None, before the first frame) and the empty arrays after it (an empty array has no header: it counts
        as at the frame, stamped at receipt, and must not supersede the person's array before it), and add them to
        the skeleton history; those before are superseded, those after ``limit`` wait. With several publishers on
        the topic every one due is decoded (one tracker's array does not supersede another's). Decoded outside the
        lock: the subscriptions go on meanwhile."""
        with self._lock:
            due: list[tuple[bytes, int, int | None]] = []
            later: deque[tuple[bytes, int, int | None]] = deque()
            for w in self._raw_markers:
                (due if limit is None or w[2] is None or w[2] <= limit else later).append(w)
            if not due:
                return
            self._raw_markers = later
            if not self._several_trackers():
                first = max((i for i, w in enumerate(due) if w[2] is not None), default=0)  # the newest stamped
                for _ in due[:first]:
                    self.stats["skeleton"].supersede()
                due = due[first:]
        for data, now_ns, _stamp in due:
            try:
                msg = deserialize_message(data, MarkerArray)
                with self._lock:
                    self._add_markers(msg, now_ns)
            except Exception as exc:
                self._callback_error("skeleton", exc)

    def _add_markers(self, msg: MarkerArray, now_ns: int) -> None:
        """Into the pairing's skeleton history (the caller holds the lock); a malformed array is a counted drop."""
        self._several_trackers()
        try:
            bodies = self._sync.add_markers(msg, now_ns)
        except MessageError as exc:
            self.stats["skeleton"].drop(str(exc))
            self._warn("skeleton", str(exc))
            return
        self._check_marker_frame(bodies.frame_id)

    def _check_marker_frame(self, marker_frame: str) -> None:
        """Warn once per :meth:`listen` when the markers are in another frame than the colour images (as the bag
        reader does): their positions are used as if in the image frame (no TF lookup)."""
        image = self.frame_id
        if self._marker_frame_warned or not marker_frame or not image or frame_name(marker_frame) == frame_name(image):
            return
        self._marker_frame_warned = self.node is not None
        if self.node is not None:
            self.node.get_logger().warning(
                f"{self.topics['skeleton']}: skeleton markers are in frame '{marker_frame}', the images in '{image}'; "
                "positions are used as if in the image frame (for the Azure Kinect driver's depth_camera_link that "
                "is a few cm off)")

    # -- health -------------------------------------------------------------------------------------------------
    def check_stalls(self, now: float) -> list[str]:
        """Warn (throttled) about topics without messages for ``ros.stall_timeout`` and topics stamped on another
        time base than the node's clock (:meth:`~ocular_skill.ros.stats.TopicStats.clock_offset`); returns the
        stalled kinds.

        CameraInfo counts as stalled only before its first message (or one kept over a deactivate/activate): on-change
        publishers send it once. While none is held, a subscription to latched publishers is made transient-local
        (:meth:`_check_latched_camera_info`).

        When node time went back (use_sim_time: a looped bag, a simulator reset), the start of listening and each
        topic's last receipt, later than ``now``, count as ``now`` (:class:`~ocular_skill.ros.stats.TopicStats`): a
        topic that stops at the jump is stalled ``stall_timeout`` after this check, not once the clock climbs back."""
        since = self.listening_since
        if since is None:
            return []
        if since <= 0.0 < now or since > now:  # use_sim_time: listening began before the first /clock, or the
            since = self.listening_since = now  # clock went back since: count from now
        stalled = []
        self._warn_clock_offsets(now)
        self._check_latched_camera_info()
        for kind, st in self.stats.items():
            if kind == "camera_info" and (st.received or self.info_kept):
                continue
            if st.stalled(now, since):
                stalled.append(kind)
                if self.node is not None and self.throttle.ready((st.topic, "stalled"), now):
                    age = st.age(now)
                    what = f"no message for {age:.1f} s" if age is not None else \
                        f"no message since the node started listening {now - since:.1f} s ago"
                    self.node.get_logger().warning(f"{st.topic}: stalled: {what}; the skill keeps ticking")
        return stalled

    def _warn_clock_offsets(self, now: float) -> None:
        """One warning (throttled) naming the topics stamped on another time base than the node's clock: usually
        every topic at once (one bag, one camera), so one line for those with the same text."""
        with self._lock:
            offsets = [(st.topic, st.clock_offset(), st.last_receipt == 0.0) for st in self.stats.values()]
        said: dict[str, list[str]] = {}
        for topic, offset, zero in offsets:
            if offset is not None:
                said.setdefault(clock_offset_text(offset, zero), []).append(topic)
        if said and self.node is not None and self.throttle.ready("clock offset", now):
            for text, topics in said.items():
                self.node.get_logger().warning(f"{', '.join(topics)}: {text}")

    def reports(self, now: float) -> dict[str, Any]:
        """Topic kind -> :class:`~ocular_skill.ros.stats.TopicReport`."""
        since = self.listening_since if self.listening_since is not None else now
        with self._lock:
            return {kind: st.report(now, since) for kind, st in self.stats.items()}
