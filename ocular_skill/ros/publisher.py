"""What the skill publishes on a host node: answers, events, RViz markers, the object's position, a debug image.

Topics (``<prefix>`` is ``~`` for the standalone node, ``~/ocular`` by default in a host node):

=========================== ============================ =========================================================
``<prefix>/object``          ``std_msgs/String``          the decided name or ``unknown``, at each published answer
``<prefix>/result``          ``std_msgs/String`` (JSON)   label, confidence, each cue's label and score, stamp
``<prefix>/event``           ``std_msgs/String`` (JSON)   learning started, view k of N, learned, aborted, forgotten
``<prefix>/markers``         ``visualization_msgs/        the 3D ROI box and the answer at the hand (RViz)
                             MarkerArray``
``<prefix>/object_position`` ``geometry_msgs/            the held object's centroid in the colour camera frame
                             PointStamped``
``<prefix>/debug_image``     ``sensor_msgs/Image`` rgb8   the colour frame with ROI, hand, keypoints, answer; drawn
                                                          only while someone subscribes
=========================== ============================ =========================================================
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import py_trees
from geometry_msgs.msg import PointStamped
from py_trees.common import Access
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import Header, String
from visualization_msgs.msg import MarkerArray

from ocular_skill.messages.stamps import split_ns
from ocular_skill.perception.learning import LearningProgress
from ocular_skill.perception.roi import Roi
from ocular_skill.ros import outgoing
from ocular_skill.ros.clock import node_seconds
from ocular_skill.types import UNKNOWN, RGBDFrame

log = logging.getLogger(__name__)

OBSERVED = ("frame", "roi_3d", "roi_2d", "hand", "features_2d", "learning", "result")
"""Blackboard keys the publisher reads after each tick (relative to the skill's namespace)."""

EVENT_DEPTH = 50  # events are rare and each matters: keep a burst for a late reader


def topic(prefix: str, name: str) -> str:
    """``~`` + ``object`` -> ``~/object``; ``~/ocular`` + ``object`` -> ``~/ocular/object``."""
    return f"{prefix.rstrip('/')}/{name}"


def make_publisher(node: Any, msg_type: Any, name: str, qos: Any) -> Any:
    """A lifecycle publisher on a lifecycle node (silent until activated), a plain one otherwise."""
    if hasattr(node, "create_lifecycle_publisher"):
        return node.create_lifecycle_publisher(msg_type, name, qos)
    return node.create_publisher(msg_type, name, qos)


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


class RosResultPublisher:
    """Publishes the skill's outputs on ``node`` (see the module doc); ``frame_id`` comes from the colour images.

    :meth:`publish_decision` is the skill's ``context.publish``, :meth:`publish_event` its event hook and
    :meth:`after_tick` runs after every tick of the tree. A publish that fails (e.g. during shutdown) is logged,
    never raised into the tree."""

    def __init__(self, namespace: str = "/ocular", prefix: str = "~") -> None:
        self.namespace = namespace
        self.prefix = prefix
        self.node: Any = None
        self._pubs: dict[str, Any] = {}
        self._observer: py_trees.blackboard.Client | None = None
        self._last_roi_stamp: float | None = None
        self._last_drawn_stamp: float | None = None
        self._markers_shown = False
        self.frame_id = ""
        self.exact_ns: Callable[[float], int | None] = lambda stamp: None
        """The exact header stamp (ns) of the frame stamped ``stamp`` (float seconds), None when unknown: the
        source's (:meth:`~ocular_skill.ros.source.RosFrameSource.stamp_ns_of`), so outputs carry the image's stamp."""
        self.published: dict[str, int] = {}
        self.last_answer: str | None = None

    # -- attach / detach --------------------------------------------------------------------------------------
    def attach(self, node: Any) -> None:
        self.node = node
        p = self.prefix
        self._pubs = {
            "object": make_publisher(node, String, topic(p, "object"), _reliable(10)),
            "result": make_publisher(node, String, topic(p, "result"), _reliable(10)),
            "event": make_publisher(node, String, topic(p, "event"), _reliable(EVENT_DEPTH)),
            "markers": make_publisher(node, MarkerArray, topic(p, "markers"), _reliable(5)),
            "object_position": make_publisher(node, PointStamped, topic(p, "object_position"), _reliable(10)),
            "debug_image": make_publisher(node, Image, topic(p, "debug_image"), _reliable(2)),
        }
        self._observer = py_trees.blackboard.Client(name=f"ocular_ros_publisher{self.namespace}",
                                                    namespace=self.namespace)
        for key in OBSERVED:
            self._observer.register_key(key=key, access=Access.READ)

    def detach(self) -> None:
        node, self.node = self.node, None
        if node is not None:
            for pub in self._pubs.values():
                destroy = getattr(node, "destroy_lifecycle_publisher", None) if hasattr(pub, "on_activate") else None
                (destroy or node.destroy_publisher)(pub)
        self._pubs = {}
        self._last_drawn_stamp = None
        if self._observer is not None:
            self._observer.unregister(clear=False)
            self._observer = None

    def topics(self) -> dict[str, str]:
        """Output name -> resolved topic (after attach)."""
        return {k: pub.topic_name for k, pub in self._pubs.items()}

    # -- publishing -------------------------------------------------------------------------------------------
    def _publish(self, key: str, msg: Any) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            return
        try:
            pub.publish(msg)
            self.published[key] = self.published.get(key, 0) + 1
        except Exception as exc:  # the context may already be shut down (SIGINT): never raise into the tree
            log.debug("cannot publish on %s: %s", key, exc)

    def _now(self) -> float:
        return node_seconds(self.node)

    def publish_decision(self, decision: Any) -> None:
        """``~/object`` and ``~/result`` for one published answer (the skill's ``context.publish``)."""
        stamp = decision.stamp if decision.stamp is not None else self._now()
        self.last_answer = decision.label
        self._publish("object", String(data=decision.label))
        self._publish("result", String(data=outgoing.result_json(decision, stamp)))

    def publish_event(self, t: float, kind: str, data: dict[str, Any]) -> None:
        """``~/event`` for every event of the skill (its event hook)."""
        self._publish("event", String(data=outgoing.event_json(t, kind, data)))

    def read(self, key: str) -> Any:
        """The blackboard value of one of :data:`OBSERVED` (None when never written or not attached)."""
        obs = self._observer
        return obs.get(key) if obs is not None and obs.exists(key) else None

    def _header(self, stamp: float) -> Header:
        exact = self.exact_ns(stamp)
        sec, nanosec = split_ns(exact if exact is not None else round(stamp * 1e9))
        h = Header(frame_id=self.frame_id)
        h.stamp.sec, h.stamp.nanosec = sec, nanosec
        return h

    def after_tick(self) -> None:
        """Outputs for the frame this tick worked on: the markers every tick (their lifetime is short), the
        position once per ROI, the debug image once per frame (a tick on a repeated frame does not redraw it)."""
        if self.node is None:
            return
        frame = self.read("frame")
        if not isinstance(frame, RGBDFrame):
            self._clear_markers()
            return
        roi = self.read("roi_2d")
        if not (isinstance(roi, Roi) and roi.stamp == frame.stamp):
            roi = self.read("roi_3d")
        roi = roi if isinstance(roi, Roi) and roi.valid and roi.stamp == frame.stamp else None
        hand_sel = self.read("hand")
        hand = getattr(hand_sel, "hand", None)
        learning = self.read("learning")
        learning_text = None
        if isinstance(learning, LearningProgress) and learning.state == "capturing":
            learning_text = f"learning '{learning.name}' {learning.captured}/{learning.total}"
        result = self.read("result")
        label = getattr(result, "label", None)
        confidence = getattr(result, "confidence", None)
        text = outgoing.answer_text(label, confidence, learning_text)
        header = self._header(frame.stamp)
        if roi is None:
            self._clear_markers(header)
        else:
            state = "learning" if learning_text else ("named" if label not in (None, UNKNOWN) else "unknown")
            self._publish("markers", outgoing.roi_markers(header, roi.box_min, roi.box_max, hand, text, state))
            self._markers_shown = True
            if self._last_roi_stamp != roi.stamp:
                point = outgoing.centroid_point(header, roi.points)
                if point is not None:
                    self._publish("object_position", point)
        self._last_roi_stamp = roi.stamp if roi is not None else None
        pub = self._pubs.get("debug_image")
        if pub is not None and frame.stamp != self._last_drawn_stamp and pub.get_subscription_count() > 0:
            self._last_drawn_stamp = frame.stamp  # drawn only while someone watches, once per frame
            features = self.read("features_2d")
            keypoints = None
            if roi is not None and getattr(features, "stamp", None) == frame.stamp and features.orb is not None:
                keypoints = features.orb.keypoints  # interleaving: of the frame before, on every other frame
            img = outgoing.draw_debug(frame.color, frame.intrinsics, roi, hand, keypoints, text)
            self._publish("debug_image", outgoing.rgb8_image(header, img))

    def _clear_markers(self, header: Header | None = None) -> None:
        if self._markers_shown:
            self._publish("markers", outgoing.delete_markers(header or self._header(self._now())))
            self._markers_shown = False
