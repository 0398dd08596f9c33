"""The learning cycle as a small pure state machine: which frame becomes a view, when the object is done.

``idle -> capturing(name, views, next_due, deadline) -> committed | aborted`` (and from either back to
``capturing`` when the next object starts). No numpy, no py_trees, no store: times are plain seconds on the
injected clock and a view is whatever payload the caller hands in, so the rules are testable with numbers.
The behaviour :class:`~ocular_skill.behaviours.learning.LearningCycle` builds the views from the frame's
descriptors and commits the finished object to the store.

Rules (``views`` = n, ``interval`` = the spacing, ``timeout`` = the cycle's limit, all from
:class:`~ocular_skill.config.LearningConfig`):

- :meth:`LearningCore.start` at ``t0`` sets ``next_due = t0`` (the first view is taken on the first usable
  frame) and ``deadline = t0 + timeout``.
- A view is taken only on a usable frame (the caller decides: valid ROI, enough points and keypoints) at a time
  ``t >= next_due``; then ``next_due = t + interval``. So each view is at the first usable frame at or after the
  previous view + interval: unusable frames delay a view, they never shorten the spacing of the next one.
- With the n-th view the cycle is complete; the caller commits and calls :meth:`LearningCore.committed`.
- At ``t >= deadline`` without the n views the cycle aborts (deadlines are inclusive, like the clock-aware
  ``Timeout``); :meth:`LearningCore.abort` aborts for any other reason (pre-emption, a failed commit).
  Nothing captured by an aborted cycle is kept.

Times are compared with a tolerance of :data:`~ocular_skill.clock.TIME_EPS` seconds, so a view due at
``t0 + 1.0`` is taken on the frame stamped ``30 / 30`` s later even when float rounding puts that stamp a
few ulps early.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from ocular_skill.clock import TIME_EPS

State = Literal["idle", "capturing", "committed", "aborted"]

"""Seconds of tolerance on due times and deadlines (float rounding of frame stamps)."""


@dataclass(frozen=True)
class LearningProgress:
    """Where the cycle is, for the blackboard key ``learning`` and for displays.

    ``name``: the object being (or last) learned, None before the first cycle; ``captured`` / ``total``: views
    so far / wanted; ``state``: idle, capturing, committed or aborted; ``started``: clock time the cycle began;
    ``next_due``: earliest time of the next view (None unless capturing); ``deadline``: when it aborts;
    ``reason``: why it aborted (empty otherwise); ``stamps``: the captured views' times.
    """

    name: str | None
    captured: int
    total: int
    state: State
    started: float | None = None
    next_due: float | None = None
    deadline: float | None = None
    reason: str = ""
    stamps: tuple[float, ...] = ()


def _seconds(value: Any, what: str, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"learning: {what} must be a finite number of seconds, got {value!r}")
    if value < 0 or (positive and value == 0):
        raise ValueError(f"learning: {what} must be {'> 0' if positive else '>= 0'} seconds, got {value}")
    return float(value)


def _time(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"learning: {what} must be a finite clock time in seconds, got {value!r}")
    return float(value)


class LearningCore:
    """One object at a time: ``views`` views ``interval`` seconds apart within ``timeout`` seconds."""

    def __init__(self, views: int, interval: float, timeout: float) -> None:
        if isinstance(views, bool) or not isinstance(views, int) or views < 1:
            raise ValueError(f"learning: views must be an integer >= 1, got {views!r}")
        self.total = views
        self.interval = _seconds(interval, "view_interval", positive=False)
        self.timeout = _seconds(timeout, "timeout", positive=True)
        self.state: State = "idle"
        self.name: str | None = None
        self.views: list[Any] = []
        self.stamps: list[float] = []
        self.started: float | None = None
        self.next_due: float | None = None
        self.deadline: float | None = None
        self.reason = ""

    @property
    def capturing(self) -> bool:
        return self.state == "capturing"

    @property
    def complete(self) -> bool:
        """All views captured (the caller should commit now)."""
        return self.capturing and len(self.views) >= self.total

    def start(self, name: str, now: float) -> None:
        """Begin learning ``name`` at ``now``; ``RuntimeError`` if a cycle is already capturing."""
        if self.capturing:
            raise RuntimeError(f"learning: cannot start '{name}', still capturing '{self.name}'")
        if not isinstance(name, str) or not name:
            raise ValueError(f"learning: the object name must be a non-empty string, got {name!r}")
        now = _time(now, "start time")
        self.state, self.name, self.views, self.stamps, self.reason = "capturing", name, [], [], ""
        self.started, self.next_due, self.deadline = now, now, now + self.timeout

    def expired(self, now: float) -> bool:
        """Capturing and past the deadline (inclusive) without all views."""
        return self.capturing and not self.complete and now >= self.deadline - TIME_EPS  # type: ignore[operator]

    def due(self, now: float) -> bool:
        """Whether a usable frame at ``now`` becomes the next view (capturing, not complete, not expired)."""
        if not self.capturing or self.complete or self.expired(now):
            return False
        return now >= self.next_due - TIME_EPS  # type: ignore[operator]

    def add_view(self, view: Any, now: float) -> bool:
        """Take ``view`` as the next view at ``now``; True when that completes the object.

        ``RuntimeError`` when no view is due (the caller asks :meth:`due` first).
        """
        if not self.due(now):
            raise RuntimeError(f"learning: no view is due at {now} (state {self.state}, next due {self.next_due})")
        now = _time(now, "view time")
        self.views.append(view)
        self.stamps.append(now)
        self.next_due = now + self.interval
        return self.complete

    def committed(self) -> None:
        """The caller stored the complete object: the cycle is done."""
        if not self.complete:
            raise RuntimeError(f"learning: '{self.name}' has {len(self.views)}/{self.total} views, cannot commit")
        self.state, self.next_due = "committed", None

    def abort(self, reason: str) -> None:
        """Drop the cycle and everything it captured (no-op unless capturing)."""
        if not self.capturing:
            return
        self.state, self.reason, self.next_due = "aborted", reason, None
        self.views = []

    def progress(self) -> LearningProgress:
        captured = len(self.stamps) if self.state != "idle" else 0
        return LearningProgress(
            name=self.name,
            captured=captured,
            total=self.total,
            state=self.state,
            started=self.started,
            next_due=self.next_due,
            deadline=self.deadline,
            reason=self.reason,
            stamps=tuple(self.stamps),
        )
