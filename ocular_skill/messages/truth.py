"""Ground truth as ``std_msgs/String`` JSON: ``{"object": <name or null>, "gesture": "learn"|"recognise"|"none"}``
(both keys required, nothing else), or the JSON literal ``null`` for "no truth for this frame"."""

from __future__ import annotations

import json
from typing import Any

from ocular_skill.messages.names import STRING, MessageError, MessageFactory
from ocular_skill.session import Truth
from ocular_skill.vocabulary import GESTURE_MODES as GESTURES
from ocular_skill.vocabulary import closest

_KEYS = ("object", "gesture")


def truth_from_json(text: str) -> Truth | None:
    """Parse one ground-truth payload; :class:`MessageError` saying what is wrong with it."""
    try:
        payload = json.loads(text)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"ground truth is not JSON ({exc}): {text!r:.80}") from None
    if payload is None:
        return None
    if not isinstance(payload, dict):
        raise MessageError(f"ground truth must be a JSON object or null, got {text!r:.80}")
    for key in payload:
        if key not in _KEYS:
            near = closest(str(key), _KEYS)
            hint = f" (did you mean '{near}'?)" if near else ""
            raise MessageError(f"unknown ground-truth key '{key}'{hint}; keys: object, gesture")
    for key in _KEYS:
        if key not in payload:
            raise MessageError(f"ground truth lacks '{key}': {text!r:.80}")
    obj, gesture = payload["object"], payload["gesture"]
    if obj is not None and (not isinstance(obj, str) or not obj):
        raise MessageError(f"ground-truth object must be a non-empty string or null, got {obj!r}")
    if gesture not in GESTURES:
        raise MessageError(f"ground-truth gesture must be one of {', '.join(GESTURES)}, got {gesture!r}")
    return Truth(object=obj, gesture=gesture)


def truth_json(truth: Truth | None) -> str:
    """The payload of ``truth`` (``null`` for None); ``ValueError`` for a truth the reader would reject."""
    if truth is None:
        return "null"
    if truth.gesture not in GESTURES:
        raise ValueError(f"truth gesture must be one of {', '.join(GESTURES)}, got {truth.gesture!r}")
    if truth.object is not None and (not isinstance(truth.object, str) or not truth.object):
        raise ValueError(f"truth object must be a non-empty string or None, got {truth.object!r}")
    return json.dumps({"object": truth.object, "gesture": truth.gesture})


def truth_message(factory: MessageFactory, truth: Truth | None) -> Any:
    """A ``std_msgs/String`` carrying :func:`truth_json`."""
    return factory(STRING)(data=truth_json(truth))
