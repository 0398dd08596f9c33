"""When the descriptors of a frame are computed: the schedules of the 2D and the 3D descriptors.

Issue 12 gives a tick 33 ms on one core, so each tick computes only the descriptors the rest of the tick (or the
next) will use. :class:`Describe2DSchedule` says whether the 2D descriptors are needed at all (with the held
gesture LEARN only on a tick where the learning cycle can capture a view) and, while recognising with
interleaving, whether this tick hands over the ORB features held from the last tick, computes and holds ORB for
the next (on a 3D slot's tick) or computes everything now. :class:`Describe3DSchedule` keeps the 3D descriptors'
fixed-rate slots and their hand-over on the next tick. Times are the caller's clock readings, and the settings
(interleave, rate) are passed in on every call, since the configuration may change between calls; so the tree's
:class:`~ocular_skill.behaviours.descriptors.Descriptors2D` / ``Descriptors3D`` and a direct pipeline keep the
same schedules without py_trees (the behaviours' module docstring has the measurements behind them).
"""

from __future__ import annotations

import math
from typing import Any, Final

from ocular_skill.clock import TIME_EPS, Clock
from ocular_skill.perception.learning import LearningProgress

NOW: Final = "now"
"""2D plan: colour and ORB of this frame, matched this tick."""

HAND_OVER: Final = "hand_over"
"""2D plan: colour of this frame with the ORB features held from the last tick (:attr:`Describe2DSchedule.handing`)."""

HOLD: Final = "hold"
"""2D plan: colour of this frame now; its ORB features are computed and held for the next tick (a 3D slot)."""


class Describe2DSchedule:
    """Which 2D descriptors a tick computes, for one run (a new run: a new instance).

    ``last_held``: the last held gesture other than "none" (None before one); ``starting``: a learning cycle may
    start this tick (the held gesture turned to learn: the rule of
    :class:`~ocular_skill.behaviours.learning.LearningCycle`); ``held``: this tick's held gesture (None without a
    gesture); ``pending``: the ORB features and their frame's stamp held for the next tick (set by the caller on a
    :data:`HOLD` tick); ``handing``: those held by the last tick, handed over this tick or dropped.
    """

    __slots__ = ("handing", "held", "last_held", "pending", "starting")

    def __init__(self) -> None:
        self.last_held: str | None = None
        self.starting = False
        self.held: str | None = None
        self.pending: Any = None  # (OrbFeatures, stamp) computed on a 3D slot's tick, handed over on the next
        self.handing: Any = None

    def tick(self, held: str | None, progress: LearningProgress | None, clock: Clock) -> bool:
        """A new tick with the held gesture ``held`` ("learn", "recognise", "none"; None without a gesture) and the
        learning cycle's ``progress`` as of the last tick (None without one): whether 2D descriptors are needed
        (with LEARN only when a view is possible, :meth:`view_possible`). The ORB features held by the last tick
        move to :attr:`handing` (handed over by :meth:`plan` or dropped)."""
        self.handing, self.pending = self.pending, None
        self.held = held
        if held is None:
            self.starting = False
            return True
        self.starting = held == "learn" and self.last_held != "learn"
        if held != "none":
            self.last_held = held
        return held != "learn" or self.view_possible(progress, clock)

    def view_possible(self, progress: LearningProgress | None, clock: Clock) -> bool:
        """Whether the learning cycle can capture a view this tick: it starts now, or it is capturing (``progress``)
        and its next view is due on ``clock`` (within :data:`~ocular_skill.clock.TIME_EPS`). The clock is read only
        for a capturing cycle's due view."""
        if self.starting:
            return True
        if progress is None or progress.state != "capturing" or progress.next_due is None:
            return False
        return clock.now() + TIME_EPS >= progress.next_due

    def plan(self, interleave: bool, progress: LearningProgress | None, shape_due: float | None, clock: Clock) -> str:
        """This tick's 2D work (a tick :meth:`tick` found needed): while recognising with ``interleave`` and no view
        possible, :data:`HAND_OVER` when ORB features are :attr:`handing`, else :data:`HOLD` when the 3D slot
        ``shape_due`` (None: no 3D schedule) has come on ``clock``; else :data:`NOW`. A view possible (the arm
        brought in during a cycle) never interleaves: the view needs this frame's ORB features."""
        if self.held == "recognise" and interleave and not self.view_possible(progress, clock):
            if self.handing is not None:
                return HAND_OVER
            if shape_due is not None and clock.now() + TIME_EPS >= shape_due:
                return HOLD
        return NOW


class Describe3DSchedule:
    """The 3D descriptors' slots at a rate, for one run (a new run: a new instance).

    Slots are ``1 / rate_hz`` apart on the caller's clock; the first tick at or after a slot (within
    :data:`~ocular_skill.clock.TIME_EPS`) computes, and a slot missed by more than a period restarts the schedule
    at that tick + a period (so bursts never exceed the rate on average). ``next_due``: the next slot (-inf: due
    now, so at the start and after LEARN); ``pending``: descriptors computed on the last tick for hand-over on this
    one (set by the caller); ``handing``: those taken by :meth:`tick`, handed over this tick or dropped.
    """

    __slots__ = ("handing", "next_due", "pending")

    def __init__(self) -> None:
        self.next_due = -math.inf
        self.pending: Any = None  # Features3D computed on the previous tick, handed over on this one
        self.handing: Any = None

    def tick(self, held: str | None) -> bool:
        """A new tick with the held gesture ``held`` (None without a gesture): whether 3D descriptors are needed.
        With LEARN they are not (the learning cycle describes the frames it captures) and the schedule restarts:
        the next slot is due at once, nothing is handed over. Otherwise the descriptors held by the last tick move
        to :attr:`handing`."""
        self.handing, self.pending = self.pending, None
        if held == "learn":
            self.handing, self.next_due = None, -math.inf
            return False
        return True

    def slot(self, now: float, rate_hz: float) -> bool:
        """Whether a slot has come at ``now``; if so the next one is ``1 / rate_hz`` after it (after ``now`` when this
        slot was missed by more than a period) and the caller computes the descriptors."""
        next_due = self.next_due
        if now + TIME_EPS < next_due:
            return False
        period = 1.0 / rate_hz
        self.next_due = next_due + period if now - next_due < period else now + period
        return True
