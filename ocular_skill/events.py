"""What a skill tells its surroundings as it runs: one definition of the event kinds and the event type.

Behaviours report with ``OcularContext.emit(kind, **data)``; the context keeps the recent :class:`Event`s and
calls its ``event_hook`` with each. The replay driver, ``ocular replay`` and :mod:`ocular_skill.testing` read
them back by kind. The kinds are a :class:`~enum.StrEnum`, so an event compares equal to its plain name
(``event.kind == "answer"``) and serialises as it. Payloads (keyword data) by kind:

- ``learn_started``: ``name``, ``views`` (0), ``total``; ``warning`` when a pending label was rejected
- ``view_captured``: ``name``, ``views`` and ``captured`` (views so far), ``total``, ``stamp`` (the frame's)
- ``learn_finished``: ``name``, ``views``, ``total`` (the object is in the store); ``renamed_from`` and ``warning``
  when the automatic name was taken meanwhile (another process sharing the store) and the next free one was used
- ``learn_aborted``: ``name``, ``views`` (captured before the abort), ``total``, ``reason`` (nothing was stored)
- ``answer``: ``name`` (an object or ``unknown``), ``confidence``, ``trigger`` ("period" or "early")
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum
from typing import Any, NamedTuple


class EventKind(StrEnum):
    """The kinds of event the skill's behaviours emit (module doc: the payload of each)."""

    LEARN_STARTED = "learn_started"
    VIEW_CAPTURED = "view_captured"
    LEARN_FINISHED = "learn_finished"
    LEARN_ABORTED = "learn_aborted"
    ANSWER = "answer"


class Event(NamedTuple):
    """One emitted event: the clock time ``t`` it happened, its ``kind`` and its keyword ``data``.

    A tuple, so ``for t, kind, data in context.events`` reads it as well."""

    t: float
    kind: str
    data: dict[str, Any]


EventHook = Callable[[float, str, dict[str, Any]], None]
"""What ``OcularContext.event_hook`` is called as: ``hook(t, kind, data)`` for every event."""
