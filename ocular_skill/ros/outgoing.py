"""Messages the skill publishes that the shared conversions (:mod:`ocular_skill.messages`) do not build:
RViz markers, the object's position, diagnostics, the JSON answer / event payloads and the debug drawing.

Marker conventions (all in the colour image's optical frame, ``header.frame_id`` of the colour image):
namespace ``ocular``, id 0 a translucent ``CUBE`` (the 3D ROI box: green when an object is named, orange while
learning, grey otherwise), id 1 a ``TEXT_VIEW_FACING`` 15 cm above the hand with the answer. Both have a 0.5 s
lifetime, so they vanish when the node stops; a ``DELETEALL`` is sent once when the ROI goes away.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ocular_skill.events import EventKind
from ocular_skill.messages.time_base import clock_offset_text
from ocular_skill.ros.stats import TickReport, TopicReport
from ocular_skill.types import UNKNOWN

MARKER_NS = "ocular"
MARKER_LIFETIME = Duration(sec=0, nanosec=500_000_000)
TEXT_ABOVE_HAND = 0.15  # metres (optical frame: -y is up)

_GREEN = (0.1, 0.8, 0.2)
_ORANGE = (1.0, 0.55, 0.0)
_GREY = (0.6, 0.6, 0.6)


def _colour(rgb: tuple[float, float, float], a: float) -> ColorRGBA:
    return ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(a))


def answer_text(label: str | None, confidence: float | None, learning: str | None) -> str:
    """What the text marker and the debug image say: ``learning 'cup' 2/5``, ``cup 0.82``, ``unknown``."""
    if learning:
        return learning
    if not label:
        return "..."
    if label == UNKNOWN or confidence is None:
        return label
    return f"{label} {confidence:.2f}"


def roi_markers(header: Header, box_min: np.ndarray, box_max: np.ndarray, hand: np.ndarray | None, text: str,
                state: str) -> MarkerArray:
    """The ROI box and the answer at the hand; ``state`` is "named", "learning" or "unknown" (the colour)."""
    rgb = {"named": _GREEN, "learning": _ORANGE}.get(state, _GREY)
    lo, hi = np.asarray(box_min, float), np.asarray(box_max, float)
    centre, size = (lo + hi) / 2, np.maximum(hi - lo, 1e-3)
    box = Marker(header=header, ns=MARKER_NS, id=0, type=Marker.CUBE, action=Marker.ADD, lifetime=MARKER_LIFETIME)
    box.pose.position.x, box.pose.position.y, box.pose.position.z = (float(v) for v in centre)
    box.pose.orientation.w = 1.0
    box.scale.x, box.scale.y, box.scale.z = (float(v) for v in size)
    box.color = _colour(rgb, 0.35)
    label = Marker(header=header, ns=MARKER_NS, id=1, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD,
                   lifetime=MARKER_LIFETIME, text=text)
    anchor = np.asarray(hand, float) if hand is not None else centre
    label.pose.position.x, label.pose.position.y = float(anchor[0]), float(anchor[1] - TEXT_ABOVE_HAND)
    label.pose.position.z = float(anchor[2])
    label.pose.orientation.w = 1.0
    label.scale.z = 0.08  # text height, metres
    label.color = _colour(rgb, 1.0)
    return MarkerArray(markers=[box, label])


def delete_markers(header: Header) -> MarkerArray:
    """One ``DELETEALL`` for the ocular namespace (the ROI went away)."""
    return MarkerArray(markers=[Marker(header=header, ns=MARKER_NS, id=0, action=Marker.DELETEALL)])


def centroid_point(header: Header, points: np.ndarray) -> PointStamped | None:
    """The mean of the ROI's points (the held object's centroid), None when there are no finite points."""
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] == 0:
        return None
    msg = PointStamped(header=header)
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in p.mean(axis=0))
    return msg


# -- JSON payloads --------------------------------------------------------------------------------------------
def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.floating | np.integer):
        return _finite(x.item())
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def result_json(decision: Any, stamp: float, trigger: str | None = None) -> str:
    """The ``~/result`` payload: label, confidence, each cue's label and score, the vote's reason and stamp.

    ``decision`` is a :class:`~ocular_skill.perception.vote.Decision`; a cue's ``score`` is the share of its window
    that named its label, ``weight`` its normalised vote weight."""
    cues = {p.cue: {"label": p.label, "score": float(p.frequency), "frames": int(p.n), "weight": float(p.weight)}
            for p in decision.parts.values()}
    payload = {
        "label": decision.label, "confidence": float(decision.confidence), "cues": cues,
        "scores": {k: float(v) for k, v in dict(decision.scores).items()}, "reason": decision.reason,
        "frames": int(decision.n_frames), "stamp": float(stamp),
    }
    if trigger is not None:
        payload["trigger"] = trigger
    return json.dumps(_finite(payload), sort_keys=True)


EVENT_NAMES: dict[str, str] = {  # EventKind is a str
    EventKind.LEARN_STARTED: "learning started",
    EventKind.VIEW_CAPTURED: "view captured",
    EventKind.LEARN_FINISHED: "learned",
    EventKind.LEARN_ABORTED: "learning aborted",
    EventKind.ANSWER: "answer",
}


def event_json(t: float, kind: str, data: dict[str, Any]) -> str:
    """The ``~/event`` payload: ``{"event": kind, "text": ..., "time": t, ...data}``; text is for people."""
    text = EVENT_NAMES.get(kind, kind.replace("_", " "))
    name = data.get("name")
    if kind == EventKind.VIEW_CAPTURED:
        text = f"view {data.get('views')} of {data.get('total')} captured for '{name}'"
    elif kind == EventKind.LEARN_STARTED:
        text = f"learning started: '{name}', {data.get('total')} views"
    elif kind == EventKind.LEARN_FINISHED:
        text = f"learned '{name}' ({data.get('views')} views)"
    elif kind == EventKind.LEARN_ABORTED:
        text = f"learning '{name}' aborted: {data.get('reason')}"
    elif kind == "forgotten":
        text = f"forgot {', '.join(repr(n) for n in data.get('names', []))}"
    elif kind == "forget_failed":
        text = f"cannot forget {data.get('request')!r}: {data.get('reason')}"
    elif name is not None:
        text = f"{text}: {name}"
    return json.dumps(_finite({"event": kind, "text": text, "time": float(t), **data}), sort_keys=True)


# -- diagnostics ------------------------------------------------------------------------------------------------
def _kv(key: str, value: Any) -> KeyValue:
    if isinstance(value, float):
        value = f"{value:.3f}" if math.isfinite(value) else "n/a"
    return KeyValue(key=key, value=str(value))


def tick_status(node_name: str, tick: TickReport, state: str, frames: int = 0, superseded: int = 0) -> DiagnosticStatus:
    """``<node>: tick``: achieved rate against the target, p95, overruns (WARN below 90 % or p95 > period), and
    the RGB-D frames paired so far of which ``superseded`` were replaced by a newer one before a tick took them."""
    period_ms = 1e3 / tick.target_hz
    level = DiagnosticStatus.OK
    message = f"{tick.rate_hz:.1f} Hz of {tick.target_hz:g}, p95 {tick.p95_ms:.1f} ms"
    if state != "active":
        message = f"{state}: not ticking"
    elif tick.rate_hz < 0.9 * tick.target_hz or tick.p95_ms > period_ms:
        level = DiagnosticStatus.WARN
        message += f" (period {period_ms:.1f} ms; {tick.overruns_recent} overruns in the last second)"
    values = [
        _kv("state", state), _kv("rate_hz", tick.rate_hz), _kv("target_hz", tick.target_hz),
        _kv("tick_mean_ms", tick.mean_ms), _kv("tick_p95_ms", tick.p95_ms), _kv("tick_max_ms", tick.max_ms),
        _kv("ticks", tick.ticks), _kv("overruns", tick.overruns), _kv("overruns_recent", tick.overruns_recent),
        _kv("frames_paired", frames), _kv("frames_superseded", superseded),
    ]
    return DiagnosticStatus(level=level, name=f"{node_name}: tick", message=message, hardware_id=node_name,
                            values=values)


def topic_status(node_name: str, kind: str, report: TopicReport, state: str) -> DiagnosticStatus:
    """``<node>: input <kind>``: received vs expected, drops by reason, messages superseded by a newer one before
    they were used, age, the stamps' offset from the node's clock; WARN when stalled, stamped on another time base
    than the node's clock (what to check: :func:`~ocular_skill.messages.time_base.clock_offset_text`) or dropping."""
    level, problems = DiagnosticStatus.OK, []
    if state == "active" and report.stalled:
        level = DiagnosticStatus.WARN
        problems.append("stalled: " + (f"no message for {report.age:.1f} s" if report.age is not None
                                       else "no message received yet"))
    if report.clock_offset is not None:
        level = DiagnosticStatus.WARN
        problems.append(clock_offset_text(report.clock_offset, report.clock_zero))
    dropped = sum(report.dropped.values())
    if dropped:
        level = DiagnosticStatus.WARN
        worst = max(report.dropped.items(), key=lambda kv: kv[1])
        problems.append(f"{dropped} dropped (most: {worst[0]})")
    lost = report.expected - report.received if report.expected is not None else None
    if lost is not None and report.expected and lost > 0.1 * report.expected:
        level = DiagnosticStatus.WARN
        problems.append(f"received {report.received} of ~{report.expected} by their stamps")
    message = "; ".join(problems) if problems else f"{report.received} received"
    values = [_kv("topic", report.topic), _kv("received", report.received),
              _kv("expected", report.expected if report.expected is not None else "n/a"),
              _kv("age_s", report.age if report.age is not None else float("nan")), _kv("stalled", report.stalled),
              _kv("superseded", report.superseded),
              _kv("clock_offset_s", report.clock_offset if report.clock_offset is not None else float("nan"))]
    values += [_kv(f"dropped: {reason}", n) for reason, n in sorted(report.dropped.items())]
    return DiagnosticStatus(level=level, name=f"{node_name}: input {kind}", message=message, hardware_id=node_name,
                            values=values)


def skill_status(node_name: str, objects: Iterable[tuple[str, int]], answer: str | None,
                 learning: str | None, calibration: str = "") -> DiagnosticStatus:
    """``<node>: skill``: learned objects (with view counts), the last answer, learning progress, and the state of
    the store calibration (WARN when it failed: the skill then keeps the previous one)."""
    objects = list(objects)
    names = ", ".join(f"{n} ({v})" for n, v in objects) or "none"
    failed = calibration.startswith("failed")
    message = (f"{len(objects)} learned objects" + (f"; {learning}" if learning else "")
               + (f"; calibration {calibration}" if failed else ""))
    values = [_kv("learned_objects", len(objects)), _kv("objects", names), _kv("last_answer", answer or "none"),
              _kv("learning", learning or "idle"), _kv("calibration", calibration or "none")]
    level = DiagnosticStatus.WARN if failed else DiagnosticStatus.OK
    return DiagnosticStatus(level=level, name=f"{node_name}: skill", message=message,
                            hardware_id=node_name, values=values)


class BehaviourReport(NamedTuple):
    """One behaviour of the tree for ``<node>: tree``: its name, last status (``"FAILURE"``, ...) and
    ``feedback_message``, and over the diagnostics period the ticks it failed (None: it does not count them, a
    py_trees composite or builtin) and of those the unexpected exceptions its tick turned into FAILURE, with the
    last exception's message and the last failure's feedback (:class:`~ocular_skill.behaviours.base.OcularBehaviour`'s
    ``failures``, ``exceptions``, ``last_exception``, ``last_failure``)."""

    name: str
    status: str
    feedback: str
    failures: int | None = None
    exceptions: int = 0
    exception: str = ""
    failure: str = ""


MESSAGE_PART = 160
"""Characters of one behaviour's feedback in a status message (the values hold it whole)."""


def _line(text: str, limit: int = MESSAGE_PART) -> str:
    """``text`` on one line, cut to ``limit`` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _said(key: str, b: BehaviourReport) -> str:
    return f"{key}: {_line(b.feedback)}" if b.feedback else key


def tree_status(node_name: str, behaviours: Sequence[BehaviourReport], ticks: int, state: str,
                tip: int | None = None, hidden: Sequence[int] = ()) -> DiagnosticStatus:
    """``<node>: tree``: what each behaviour last said, in tree order (``behaviours[0]`` the root).

    The message is where the last tick stopped, the root's status at its ``tip`` (index in ``behaviours``: the
    deepest node the tick reached, py_trees' ``tip()``) with its feedback, then ``also failed:`` the behaviours at
    ``hidden`` (failures a decorator turned into another status, e.g. perception under ``FailureIsSuccess``).
    FAILURE is a behaviour tree's control flow (no one teaching, no one in view), so it stays OK. An unexpected
    exception a behaviour's tick turned into FAILURE over the ``ticks`` of the period is a bug: the message names
    the behaviour that raised most and its exception; WARN, or ERROR when it raised on every tick of the period
    (that step never works, so nothing after it does either). A name the tree repeats is keyed ``Check #2``."""
    seen = {"ticks": 1, "tip": 1, "exceptions": 1}  # a behaviour named "tip" becomes "tip #2"
    keys = []
    for b in behaviours:
        seen[b.name] = seen.get(b.name, 0) + 1
        keys.append(b.name if seen[b.name] == 1 else f"{b.name} #{seen[b.name]}")
    level, root = DiagnosticStatus.OK, behaviours[0].status if behaviours else "INVALID"
    raised = [i for i, b in enumerate(behaviours) if b.exceptions]
    if raised:
        worst = max(raised, key=lambda i: behaviours[i].exceptions)  # the first in tree order of those
        n = behaviours[worst].exceptions
        level = DiagnosticStatus.ERROR if ticks and n >= ticks else DiagnosticStatus.WARN
        message = f"{keys[worst]} raised in {n} of {ticks} ticks: {_line(behaviours[worst].exception)}"
        if len(raised) > 1:
            message += f" (and {len(raised) - 1} more behaviour{'s' if len(raised) > 2 else ''} raised)"
    elif state != "active":
        message = f"{state}: not ticking"
    elif tip is None:
        message = f"{root}: not ticked yet" if root == "INVALID" else root
    else:
        message = f"{root} at {_said(keys[tip], behaviours[tip])}"
        also = [_said(keys[i], behaviours[i]) for i in hidden if i != tip]
        if also:
            message += "; also failed: " + "; ".join(also)
    values = [_kv("ticks", ticks), _kv("tip", keys[tip] if tip is not None else "none"),
              _kv("exceptions", sum(b.exceptions for b in behaviours))]
    for key, b in zip(keys, behaviours, strict=True):
        value = f"{b.status}: {b.feedback}" if b.feedback else b.status
        if b.failures is not None:  # what failed now and then, when later ticks said something else
            value += f" (failed {b.failures} of {ticks} ticks"
            if b.failures and b.failure and b.failure not in (b.feedback, b.exception):
                value += f", last: {b.failure}"
            if b.exceptions:
                value += f"; {b.exceptions} raised" + (f", last: {b.exception}" if b.exception != b.feedback else "")
            value += ")"
        values.append(_kv(key, value))
    return DiagnosticStatus(level=level, name=f"{node_name}: tree", message=message, hardware_id=node_name,
                            values=values)


def diagnostic_array(header: Header, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    return DiagnosticArray(header=header, status=statuses)


# -- the debug image ---------------------------------------------------------------------------------------------
def rgb8_image(header: Header, rgb: np.ndarray) -> Image:
    """An ``rgb8`` Image of an HxWx3 uint8 array. ``data`` is given as bytes: rclpy copies bytes in well under a
    millisecond, while a numpy array is converted element by element (about 0.1 s for 640x480)."""
    a = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = a.shape[:2]
    return Image(header=header, height=h, width=w, encoding="rgb8", is_bigendian=0, step=w * 3, data=a.tobytes())


def draw_debug(color: np.ndarray, intrinsics: Any, roi: Any, hand: np.ndarray | None, keypoints: np.ndarray | None,
               text: str) -> np.ndarray:
    """The colour frame (RGB) with the ROI's crop rectangle and box corners, the hand, ORB keypoints (crop pixels
    mapped back to the image) and the answer drawn on a copy."""
    import cv2

    img = np.ascontiguousarray(color.copy())
    h, w = img.shape[:2]
    if roi is not None and roi.bbox != (0, 0, 0, 0):
        x0, y0, x1, y1 = (int(v) for v in roi.bbox)
        cv2.rectangle(img, (x0, y0), (max(x0, x1 - 1), max(y0, y1 - 1)), (0, 255, 0), 2)
        if keypoints is not None and len(keypoints) and roi.scale > 0:
            kp = np.asarray(keypoints, float).reshape(-1, 2)
            u = x0 + (kp[:, 0] + 0.5) / roi.scale - 0.5
            v = y0 + (kp[:, 1] + 0.5) / roi.scale - 0.5
            for x, y in zip(u, v, strict=True):
                if 0 <= x < w and 0 <= y < h:
                    cv2.circle(img, (round(x), round(y)), 2, (255, 255, 0), -1)
    if roi is not None and getattr(roi, "box_min", None) is not None and np.size(roi.box_min) == 3:
        lo, hi = np.asarray(roi.box_min, float), np.asarray(roi.box_max, float)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        if np.all(corners[:, 2] > 0):
            for u, v in intrinsics.project(corners):
                if 0 <= u < w and 0 <= v < h:
                    cv2.circle(img, (round(u), round(v)), 3, (0, 200, 0), -1)
    if hand is not None and np.all(np.isfinite(hand)) and hand[2] > 0:
        (u, v), = intrinsics.project(np.asarray(hand, float)[None])
        if 0 <= u < w and 0 <= v < h:
            cv2.circle(img, (round(u), round(v)), 8, (255, 0, 0), 2)
    cv2.putText(img, text, (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(img, text, (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2, cv2.LINE_AA)
    return img
