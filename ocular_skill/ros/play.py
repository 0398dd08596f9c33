"""A small rosbag2 player on rclpy (``ros2 bag`` does not install from pip): ``ocular play BAG``.

Publishes every message of a rosbag2 bag (MCAP or sqlite3, read with ``rosbags``) on its topic, in log-time order
(the receive time; this project's writer sets it to the header stamp), at the recorded pace scaled by ``rate``,
optionally with ``/clock`` (``rosgraph_msgs/Clock``) so nodes with ``use_sim_time`` follow the bag's time. With
``loop`` the bag starts again at its end (the clock jumps back, as with ``ros2 bag play --loop``).

Messages are forwarded as their recorded CDR bytes when the bag's definition of the type is the installed ROS 2
Jazzy one (no decoding, no copy of the image buffers); otherwise (another distro's definitions) the message is
decoded with the bag's own definitions and copied field by field into the rclpy class, fields the bag lacks left at
their defaults. Topics whose type has no installed Python package (``tf2_msgs`` has no wheel) are skipped, named
in :attr:`PlayStats.skipped_topics`. A bag with nothing to play (every topic skipped, or no message on the played
ones) is refused when the player is made (:class:`BagError` saying which), and a pass that publishes nothing (a
bag whose metadata counts messages its storage no longer holds) ends :meth:`BagPlayer.play` with a
:class:`BagError`: a loop would otherwise reopen the bag forever. QoS: reliable, keep last ``qos_depth``
(``/tf_static``: transient local).
"""

from __future__ import annotations

import os
import re
import threading
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ocular_skill.bag.common import BagError, open_any, typestore
from ocular_skill.messages.factory import python_message_class
from ocular_skill.messages.names import DEFAULT_TOPICS
from ocular_skill.messages.stamps import split_ns
from ocular_skill.paths import share_dir

CLOCK_TOPIC = "/clock"
EVALUATION_TOPICS = (DEFAULT_TOPICS.truth,)
"""Topics played but not waited for by :meth:`BagPlayer.wait_for_subscribers` unless named in ``topics``: the
ground truth of ``ocular synth``'s bags is for evaluation, no consumer of the skill subscribes to it (so waiting
for it cost every synthetic bag the whole wait)."""
PLAYER_NODE = "ocular_play"
ACK_SLICE = 0.1
"""Seconds of one blocking rmw wait for acknowledgements (:meth:`BagPlayer.wait_for_acks`)."""
FASTDDS_PROFILE = share_dir() / "config" / "fastdds_shm.xml"
"""Fast DDS profile with a 16 MB shared-memory segment: a 0.9 MB rgb8 frame does not fit the default one and goes
over fragmented UDP, where it is lost (see the file's comment). The publisher's side is what needs it."""
_NESTED = re.compile(r"([A-Za-z0-9_]+/[A-Za-z0-9_]+)")  # rclpy's field types: sequence<geometry_msgs/Point>
_TYPE_NAME = re.compile(r"[A-Za-z0-9_]+/msg/[A-Za-z0-9_]+")  # rosbags' field definitions: std_msgs/msg/Header


@dataclass
class PlayStats:
    """What one :meth:`BagPlayer.play` did."""

    published: Counter[str] = field(default_factory=Counter)
    """Messages published per topic (over every loop)."""
    skipped_topics: dict[str, str] = field(default_factory=dict)
    """Topic -> why it was not played."""
    converted_topics: list[str] = field(default_factory=list)
    """Topics copied field by field (their recorded definition is not the installed one)."""
    clock_messages: int = 0
    passes: int = 0
    wall_seconds: float = 0.0
    bag_seconds: float = 0.0
    """Duration of one pass, first to last message (log time)."""
    max_lag_seconds: float = 0.0
    """Largest delay of a publication behind its scheduled wall time (how well real time was kept)."""


def _same_definition(bag: Any, installed: Any, name: str, seen: set[str] | None = None) -> bool:
    """Whether ``name`` and every type nested in it have the same fields in both typestores."""
    seen = set() if seen is None else seen
    if name in seen:
        return True
    seen.add(name)
    try:
        ours, theirs = bag.fielddefs[name], installed.fielddefs[name]
    except KeyError:
        return False
    if ours != theirs:
        return False
    return all(_same_definition(bag, installed, n, seen) for n in _TYPE_NAME.findall(repr(ours[1])))


def copy_into(src: Any, cls: Any) -> Any:
    """A new ``cls`` (rclpy message class) with the fields of ``src`` (any object with those fields), recursively;
    fields ``src`` lacks keep their defaults."""
    out = cls()
    for name, kind in cls.get_fields_and_field_types().items():
        if not hasattr(src, name):
            continue
        value = getattr(src, name)
        current = getattr(out, name)
        if hasattr(current, "get_fields_and_field_types"):
            value = copy_into(value, type(current))
        elif "/" in kind:  # a sequence or array of messages
            element = python_message_class(_NESTED.search(kind).group(1))  # type: ignore[union-attr]
            value = [copy_into(v, element) for v in value]
        setattr(out, name, value)
    return out


class BagPlayer:
    """Publish a bag's messages through ``node`` (see the module docstring); :meth:`play` blocks until done."""

    def __init__(
        self,
        node: Node,
        path: str | Path,
        *,
        rate: float = 1.0,
        clock: bool = False,
        clock_hz: float = 100.0,
        loop: bool = False,
        topics: Sequence[str] | None = None,
        qos_depth: int = 10,
        field_copy: bool = False,
    ) -> None:
        if not (rate > 0 and rate < float("inf")):
            raise ValueError(f"play rate must be a finite number > 0, got {rate!r}")
        if not (clock_hz > 0 and clock_hz < float("inf")):
            raise ValueError(f"clock rate must be a finite number of Hz > 0, got {clock_hz!r}")
        if qos_depth < 1:
            raise ValueError(f"QoS depth must be >= 1, got {qos_depth}")
        self.node = node
        self.path = Path(path)
        self.rate, self.clock, self.clock_period, self.loop = float(rate), clock, 1.0 / clock_hz, loop
        self.field_copy = field_copy
        self.stats = PlayStats()
        reader = open_any(self.path)
        try:
            if not getattr(reader, "is2", True):  # a salvaged (truncated) MCAP is rosbag2
                raise BagError(f"{self.path}: a ROS 1 bag; ocular play plays rosbag2 (MCAP/sqlite3) bags")
            have = reader.topics
            wanted = list(have) if topics is None else list(topics)
            self._named = topics is not None
            for topic in wanted:
                if topic not in have:
                    raise BagError(f"{self.path}: topic '{topic}' is not in the bag; topics: {', '.join(sorted(have))}")
            self._publishers: dict[str, Any] = {}
            self._classes: dict[str, Any] = {}
            self._copy: set[str] = set()
            for topic in wanted:
                msgtype = str(have[topic].msgtype)
                try:
                    cls = python_message_class(msgtype)
                except LookupError as exc:
                    self.stats.skipped_topics[topic] = str(exc)
                    continue
                self._classes[topic] = cls
                bag_types = getattr(reader, "typestore", None) or typestore()  # salvaged: the installed one
                if field_copy or not _same_definition(bag_types, typestore(), msgtype):
                    self._copy.add(topic)
            counts = {t: have[t].msgcount for t in self._classes}
            self._refuse_nothing_to_play(counts)
            self._messages = sum(counts.values())
            for topic, cls in self._classes.items():
                self._publishers[topic] = node.create_publisher(cls, topic, self._qos(topic, qos_depth))
            self.stats.converted_topics = sorted(self._copy)
            self.start_ns = reader.start_time if reader.message_count else 0
            self.end_ns = reader.end_time - 1 if reader.message_count else 0
        finally:
            reader.close()
        self.stats.bag_seconds = (self.end_ns - self.start_ns) / 1e9
        self._clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock

            self._clock_cls = Clock
            self._clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(depth=1))

    def _refuse_nothing_to_play(self, counts: dict[str, int]) -> None:
        """:class:`BagError` saying why when the topics to play (``counts``: topic -> messages in the bag) are none
        or hold no message: rosbags reads every connection when asked for none, and a loop over no message would
        reopen the bag forever."""
        if not counts:
            skipped = "; ".join(f"{t}: {why}" for t, why in sorted(self.stats.skipped_topics.items()))
            why = f"every topic is skipped ({skipped})" if skipped else "the bag has no topic"
            raise BagError(f"{self.path}: nothing to play: {why}")
        if not any(counts.values()):
            skipped = f" (skipped: {', '.join(sorted(self.stats.skipped_topics))})" if self.stats.skipped_topics else ""
            raise BagError(f"{self.path}: nothing to play: no message on {', '.join(sorted(counts))}{skipped}")

    @staticmethod
    def _qos(topic: str, depth: int) -> QoSProfile:
        latched = topic.endswith("/tf_static")
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

    @property
    def wait_topics(self) -> list[str]:
        """The topics :meth:`wait_for_subscribers` waits for: every played one, but :data:`EVALUATION_TOPICS`
        only when named in ``topics``."""
        return sorted(t for t in self._publishers if self._named or t not in EVALUATION_TOPICS)

    def wait_for_subscribers(self, timeout: float, stop: threading.Event | None = None) -> list[str]:
        """Wait up to ``timeout`` s until every topic of :attr:`wait_topics` has a subscriber (discovery under load
        can take seconds; messages published before it are lost to that subscriber); returns the topics still
        without one."""
        stop = stop or threading.Event()
        deadline = time.monotonic() + timeout
        wait = {t: self._publishers[t] for t in self.wait_topics}
        while True:
            waiting = sorted(t for t, pub in wait.items() if pub.get_subscription_count() == 0)
            if not waiting or time.monotonic() >= deadline or stop.is_set():
                return waiting
            stop.wait(0.05)

    def wait_for_acks(self, timeout: float) -> list[str]:
        """Wait up to ``timeout`` s in all until every reliable subscriber has acknowledged every message published
        so far (as ``ros2 bag play --wait-for-all-acked`` does), ``/clock`` too when it is published (a
        ``use_sim_time`` node that misses the last clock message stops a clock period short of the bag's end): a
        player that closes right after its last message can drop the messages still in flight, the last of a short
        bag. Returns the topics not fully acknowledged in time. It waits in slices of at most
        :data:`ACK_SLICE` s, so a Ctrl-C (``KeyboardInterrupt``) is not held up by rmw's blocking wait."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout
        pubs = dict(self._publishers)
        if self._clock_pub is not None:
            pubs[CLOCK_TOPIC] = self._clock_pub
        unacked = []
        for topic, pub in sorted(pubs.items()):
            while True:
                left = max(0.0, deadline - time.monotonic())
                if pub.wait_for_all_acked(Duration(nanoseconds=round(min(left, ACK_SLICE) * 1e9))):
                    break
                if left <= ACK_SLICE:
                    unacked.append(topic)
                    break
        return unacked

    @property
    def topics(self) -> list[str]:
        """The topics that are played."""
        return sorted(self._publishers)

    def _publish_clock(self, ns: int) -> None:
        if self._clock_pub is None:
            return
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = split_ns(ns)
        self._clock_pub.publish(msg)
        self.stats.clock_messages += 1

    def _wait_until(self, wall: float, wall0: float, stop: threading.Event) -> None:
        """Sleep until ``wall`` (monotonic), publishing the clock every period meanwhile."""
        while not stop.is_set():
            now = time.monotonic()
            if now >= wall:
                return
            nap = min(wall - now, self.clock_period) if self._clock_pub is not None else wall - now
            stop.wait(nap)
            if self._clock_pub is not None and time.monotonic() < wall:
                self._publish_clock(self.start_ns + round((time.monotonic() - wall0) * self.rate * 1e9))

    def play(self, stop: threading.Event | None = None) -> PlayStats:
        """Play the bag (every pass when looping) until it ends or ``stop`` is set; returns :attr:`stats`.
        :class:`BagError` when a pass published no message (the loop stops there)."""
        stop = stop or threading.Event()
        begin = time.monotonic()
        try:
            while not stop.is_set():
                before = sum(self.stats.published.values())
                self._pass(stop)
                self.stats.passes += 1
                if stop.is_set():
                    break
                if sum(self.stats.published.values()) == before:  # else a loop would reopen the bag forever
                    raise BagError(f"{self.path}: pass {self.stats.passes} published no message: none of the "
                                   f"{self._messages} message(s) on {', '.join(self.topics)} could be read"
                                   f"{'; stopped looping' if self.loop else ''}")
                if not self.loop:
                    break
        finally:
            self.stats.wall_seconds = time.monotonic() - begin
        return self.stats

    def _pass(self, stop: threading.Event) -> None:
        reader = open_any(self.path)
        try:
            conns = [c for c in reader.connections if c.topic in self._publishers]
            if not conns:  # rosbags reads every connection when given none
                return
            wall0 = 0.0
            for conn, stamp, raw in reader.messages(connections=conns):
                if not wall0:  # the pace starts at the first message read (opening a chunk takes time)
                    wall0 = time.monotonic()
                    self._publish_clock(self.start_ns)
                due = wall0 + (stamp - self.start_ns) / 1e9 / self.rate
                self._wait_until(due, wall0, stop)
                if stop.is_set():
                    return
                self.stats.max_lag_seconds = max(self.stats.max_lag_seconds, time.monotonic() - due)
                self._publish_clock(stamp)
                topic = conn.topic
                if topic in self._copy:
                    msg = copy_into(reader.deserialize(raw, conn.msgtype), self._classes[topic])
                    self._publishers[topic].publish(msg)
                else:
                    self._publishers[topic].publish(bytes(raw))
                self.stats.published[topic] += 1
        except (BagError, TypeError):
            raise
        except Exception as exc:  # rosbags' storage errors (corrupt chunk, truncated file) have many types
            raise BagError(f"{self.path}: cannot play: {type(exc).__name__}: {exc}") from exc
        finally:
            reader.close()

    def close(self) -> None:
        """Destroy the publishers (the node stays the caller's)."""
        for pub in self._publishers.values():
            self.node.destroy_publisher(pub)
        if self._clock_pub is not None:
            self.node.destroy_publisher(self._clock_pub)
        self._publishers = {}
        self._clock_pub = None


def player_environment(env: dict[str, str]) -> dict[str, str]:
    """What :func:`player_node` adds to ``env`` (only what the user did not set): discovery on this machine only
    (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; set it to ``SUBNET`` to play to a robot on another host) and,
    with that localhost range, :data:`FASTDDS_PROFILE` as ``FASTRTPS_DEFAULT_PROFILES_FILE``. The profile is
    added only with the localhost range because its UDPv4 transport lists no interfaces: it is not checked here
    that the range still confines discovery once a profile sets the transports."""
    added: dict[str, str] = {}
    if "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env:
        added["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    localhost = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST").strip().upper() == "LOCALHOST"
    if localhost and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env and FASTDDS_PROFILE.is_file():
        added["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    return added


@contextmanager
def player_node(name: str = PLAYER_NODE) -> Iterator[Node]:
    """A node of its own rclpy context for :class:`BagPlayer` (``ocular play``), shut down on exit; the
    environment of :func:`player_environment` is in effect while rclpy and the node start, then restored."""
    import rclpy

    added = player_environment(dict(os.environ))
    os.environ.update(added)
    ctx = rclpy.Context()
    try:
        rclpy.init(context=ctx)
        node = rclpy.create_node(name, context=ctx)
    except BaseException:
        rclpy.try_shutdown(context=ctx)
        raise
    finally:
        for key in added:
            os.environ.pop(key, None)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
