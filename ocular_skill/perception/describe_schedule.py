"""When the descriptors of a frame are computed: the schedules of the 2D and the 3D descriptors.

Issue 12 gives a tick 33 ms on one core, so each tick computes only the descriptors the rest of the tick (or the
next) will use. :class:`Describe2DSchedule` says whether the 2D descriptors are needed at all (with the held
gesture LEARN only on a tick where the learning cycle can capture a view) and, while recognising with
interleaving, whether this tick hands over the ORB features held from the last tick, computes and holds ORB for
the next (on a 3D slot's tick) or computes everything now. :class:`Describe3DSchedule` keeps the 3D descriptors'
fixed-rate slots and their hand-over on the next tick. Times are the caller's clock readings, and the settings
(interleave, rate) are arguments of the calls that use them, since the configuration may change between calls;
the calls are split so that the caller reads an input only on a tick whose answer needs it. So the tree's
:class:`~ocular_skill.behaviours.descriptors.Descriptors2D` / ``Descriptors3D`` and a direct pipeline keep the
same schedules without py_trees (the behaviours' module docstring has the measurements behind them). Neither
schedule keeps descriptors past the tick that drops them: :meth:`Describe2DSchedule.tick` and
:meth:`Describe3DSchedule.tick` hand the held ones out to their caller.
"""

from __future__ import annotations

import math
from typing import Any

from ocular_skill.clock import TIME_EPS, Clock
from ocular_skill.perception.learning import LearningProgress


class Describe2DSchedule:
    """Which 2D descriptors a tick computes, for one run (a new run: a new instance).

    Each tick asks in order, so that its caller reads an input only when the answer needs it: :meth:`tick` (every
    tick, before the ROI); with :attr:`learning`, :meth:`view_possible` (the 2D descriptors are needed only for a
    view); after the ROI, with :attr:`interleaving` and no view possible: the ORB features :meth:`tick` returned
    are handed over, or else, when :meth:`slot_come` (a 3D slot), this frame's ORB features are computed and held
    in :attr:`pending` for the next tick; every other case computes everything now. A view possible (the arm
    brought in during a cycle) never interleaves: the view needs this frame's ORB features.

    ``last_held``: the last held gesture other than "none" (None before one); ``starting``: a learning cycle may
    start this tick (the held gesture turned to learn: the rule of
    :class:`~ocular_skill.behaviours.learning.LearningCycle`); ``learning``: the held gesture is LEARN;
    ``interleaving``: recognising with interleaving on; ``pending``: the ORB features and their frame's stamp
    held for the next tick (set by the caller on a 3D slot's tick).
    """

    __slots__ = ("interleaving", "last_held", "learning", "pending", "starting")

    def __init__(self) -> None:
        self.last_held: str | None = None
        self.starting = False
        self.learning = False
        self.interleaving = False
        self.pending: Any = None  # (OrbFeatures, stamp) computed on a 3D slot's tick, handed over on the next

    def tick(self, held: str | None, interleave: bool) -> Any:
        """A new tick with the held gesture ``held`` ("learn", "recognise", "none"; None without a gesture) and the
        setting ``interleave``. Returns the ORB features held by the last tick (None: none), no longer referenced
        here: the caller hands them over this tick or drops them with it (a failure, LEARN, not recognising)."""
        held_orb, self.pending = self.pending, None
        if held is None:
            self.starting = self.learning = self.interleaving = False
            return held_orb
        self.starting = held == "learn" and self.last_held != "learn"
        if held != "none":
            self.last_held = held
        self.learning = held == "learn"
        self.interleaving = interleave and held == "recognise"
        return held_orb

    def view_possible(self, progress: object, clock: Clock) -> bool:
        """Whether the learning cycle can capture a view this tick: it starts now, or it is capturing (``progress``,
        its :class:`~ocular_skill.perception.learning.LearningProgress` as of the last tick; anything else, such as
        None: no cycle) and its next view is due on ``clock`` (within :data:`~ocular_skill.clock.TIME_EPS`). The
        clock is read only for a capturing cycle's due view."""
        if self.starting:
            return True
        if not isinstance(progress, LearningProgress) or progress.state != "capturing" or progress.next_due is None:
            return False
        return clock.now() + TIME_EPS >= progress.next_due

    @staticmethod
    def slot_come(shape_due: float | None, clock: Clock) -> bool:
        """Whether the 3D slot ``shape_due`` (None: no 3D schedule) has come on ``clock`` (within
        :data:`~ocular_skill.clock.TIME_EPS`): the ORB features are then computed now and held for the next tick."""
        return shape_due is not None and clock.now() + TIME_EPS >= shape_due


class Describe3DSchedule:
    """The 3D descriptors' slots at a rate, for one run (a new run: a new instance).

    Slots are ``1 / rate_hz`` apart on the caller's clock; the first tick at or after a slot (within
    :data:`~ocular_skill.clock.TIME_EPS`) computes, and a slot missed by more than a period restarts the schedule
    at that tick + a period (so bursts never exceed the rate on average). A tick that hands descriptors over (the
    ones :meth:`tick` returned) never computes and does not ask :meth:`due`: a slot falling on it moves to the next
    tick, so at most every other tick computes. ``next_due``: the next slot (-inf: due now, so at the start and
    after LEARN); ``needed``: this tick needs 3D descriptors (not with LEARN); ``pending``: descriptors computed
    on this tick for hand-over on the next (set by the caller).
    """

    __slots__ = ("needed", "next_due", "pending")

    def __init__(self) -> None:
        self.next_due = -math.inf
        self.needed = True
        self.pending: Any = None  # Features3D computed on the previous tick, handed over on this one

    def tick(self, held: str | None) -> Any:
        """A new tick with the held gesture ``held`` (None without a gesture). Returns the descriptors held by the
        last tick (None: none), no longer referenced here: the caller hands them over this tick or drops them with
        it (a failure). With LEARN :attr:`needed` is False (the learning cycle describes the frames it captures),
        nothing is returned and the schedule restarts: the next slot is due at once."""
        held_features, self.pending = self.pending, None
        if held == "learn":
            self.needed, self.next_due = False, -math.inf
            return None
        self.needed = True
        return held_features

    def due(self, now: float) -> bool:
        """Whether a slot has come at ``now``; if so the caller computes the descriptors and calls :meth:`advance`."""
        return now + TIME_EPS >= self.next_due

    def advance(self, now: float, rate_hz: float) -> float:
        """Past the slot that came at ``now`` (:meth:`due`): the next one, ``1 / rate_hz`` after it (after ``now``
        when this slot was missed by more than a period), which this returns."""
        next_due = self.next_due
        period = 1.0 / rate_hz
        self.next_due = next_due = next_due + period if now - next_due < period else now + period
        return next_due
