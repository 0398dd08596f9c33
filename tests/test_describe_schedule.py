"""Describe2DSchedule / Describe3DSchedule: which descriptors a tick computes (held gesture, views, 3D slots)."""

from __future__ import annotations

import gc
import math
import weakref
from types import SimpleNamespace

import pytest

from ocular_skill.clock import ManualClock
from ocular_skill.perception.describe_schedule import Describe2DSchedule, Describe3DSchedule
from ocular_skill.perception.gesture import GestureState
from ocular_skill.perception.learning import LearningProgress


class CountingClock(ManualClock):
    """A manual clock counting its readings: the schedule reads it only when a due time decides."""

    def __init__(self, start: float = 0.0) -> None:
        super().__init__(start)
        self.reads = 0

    def now(self) -> float:
        self.reads += 1
        return super().now()


def capturing(next_due: float | None) -> LearningProgress:
    return LearningProgress("cup", 1, 5, "capturing", started=0.0, next_due=next_due, deadline=30.0)


IDLE = LearningProgress(None, 0, 5, "idle")


# --- held gesture, start of a learning cycle, views possible ----------------------------------------------------------


def test_a_cycle_may_start_when_the_held_gesture_turns_to_learn_through_gaps() -> None:
    s = Describe2DSchedule()
    starts = []
    for held in ["learn", "learn", "none", "learn", "recognise", "none", None, "learn", None, "learn"]:
        s.tick(held, True)
        starts.append(s.starting)
    # the first held gesture learn starts; a gap ("none") in learn does not; recognise -> gap -> learn does;
    # no gesture at all (None) is no start and keeps the last held gesture
    assert starts == [True, False, False, False, False, False, False, True, False, False]
    assert s.last_held == "learn"


def test_learn_needs_2d_descriptors_only_when_a_view_is_possible() -> None:
    s, clock = Describe2DSchedule(), CountingClock(1.0)
    s.tick("learn", True)
    assert s.learning and not s.interleaving and s.view_possible(None, clock)  # the cycle starts: this frame
    s.tick("learn", True)
    assert not s.view_possible(IDLE, clock)  # no cycle capturing
    assert not s.view_possible(None, clock) and not s.view_possible("not a progress", clock)
    assert not s.view_possible(capturing(None), clock)
    assert clock.reads == 0
    assert not s.view_possible(capturing(1.5), clock)  # the next view not due yet
    assert s.view_possible(capturing(1.0 + 1e-7), clock)  # due within TIME_EPS
    assert clock.reads == 2
    for held in ("recognise", "none", None):  # other gestures never ask
        s.tick(held, True)
        assert not s.learning


def test_view_possible_while_recognising_from_the_last_ticks_progress() -> None:
    s, clock = Describe2DSchedule(), CountingClock(2.0)
    s.tick("recognise", True)
    assert not s.starting and s.interleaving and s.view_possible(capturing(2.0), clock)
    assert not s.view_possible(capturing(2.1), clock) and not s.view_possible(IDLE, clock)


# --- 2D interleaving --------------------------------------------------------------------------------------------------


def test_recognising_interleaved_holds_orb_on_a_3d_slot_and_hands_it_over_on_the_next_tick() -> None:
    s, clock = Describe2DSchedule(), CountingClock(1.0)
    assert s.tick("recognise", True) is None and s.interleaving
    assert s.slot_come(-math.inf, clock)  # a 3D slot due: ORB computed, held
    s.pending = ("orb", 1.0)
    clock.set(1.0 + 1 / 30)
    assert s.tick("recognise", True) == ("orb", 1.0) and s.pending is None  # handed out, not kept
    clock.set(1.0 + 2 / 30)
    assert s.tick("recognise", True) is None  # handed over once
    assert s.slot_come(1.0 + 2 / 30 + 1e-7, clock)  # due within TIME_EPS
    assert not s.slot_come(1.1, clock)  # no slot due: ORB of this frame at once
    reads = clock.reads
    assert not s.slot_come(None, clock) and clock.reads == reads  # no 3D schedule: no clock read


def test_no_interleaving_off_or_not_recognising() -> None:
    for held, interleave in [("recognise", False), ("none", True), (None, True), ("learn", True)]:
        s = Describe2DSchedule()
        s.tick("recognise", True)
        assert s.interleaving
        s.tick(held, interleave)
        assert not s.interleaving, (held, interleave)


@pytest.mark.parametrize("held", ["learn", "recognise", "none", None])
def test_held_orb_is_handed_out_once_whatever_the_next_tick(held: str | None) -> None:
    s = Describe2DSchedule()
    s.tick("recognise", True)
    s.pending = ("orb", 1.0)
    assert s.tick(held, True) == ("orb", 1.0)  # the caller hands it over or drops it with this tick
    assert s.pending is None and s.tick("recognise", True) is None


# --- 3D slots ---------------------------------------------------------------------------------------------------------


def slot(s: Describe3DSchedule, now: float, rate_hz: float) -> bool:
    """A slot at ``now`` computed the way the behaviour does: the rate asked only on a due slot."""
    if not s.due(now):
        return False
    s.advance(now, rate_hz)
    return True


def test_3d_slots_at_the_rate_and_a_missed_slot_restarts_the_schedule() -> None:
    s = Describe3DSchedule()
    assert s.next_due == -math.inf
    computed = [t for t in (1.0 + i / 30 for i in range(30)) if s.tick("recognise") is None and s.needed
                and slot(s, t, 15.0)]
    assert computed == pytest.approx([1.0 + i / 15 for i in range(15)], abs=1e-9)  # every other tick of 30 Hz
    s = Describe3DSchedule()
    assert s.due(0.0) and s.advance(0.0, 10.0) == pytest.approx(0.1) == s.next_due
    assert slot(s, 0.15, 10.0) and s.next_due == pytest.approx(0.2)  # late by less than a period: on the grid
    assert not s.due(0.2 - 2e-6) and s.due(0.2 - 1e-7)  # due within TIME_EPS
    assert slot(s, 0.2 - 1e-7, 10.0) and s.next_due == pytest.approx(0.3)
    assert slot(s, 0.45, 10.0) and s.next_due == pytest.approx(0.55)  # missed by more than a period: restarts
    assert not slot(s, 0.5, 10.0) and slot(s, 0.55, 20.0) and s.next_due == pytest.approx(0.6)  # the rate passed in


def test_learn_restarts_the_slots_and_drops_descriptors_not_handed_over() -> None:
    s = Describe3DSchedule()
    assert slot(s, 1.0, 15.0)
    s.pending = "features"
    assert s.tick("learn") is None and not s.needed
    assert s.next_due == -math.inf and s.pending is None
    assert s.tick("recognise") is None and s.needed and s.due(1.01)  # due at once after LEARN


def test_3d_descriptors_are_handed_out_on_the_next_tick_only() -> None:
    s = Describe3DSchedule()
    assert s.tick(None) is None and s.needed
    s.pending = "features"
    assert s.tick("recognise") == "features" and s.pending is None  # not kept: the caller hands them over or drops
    assert s.tick("none") is None


# --- the behaviours keep no dropped descriptors -----------------------------------------------------------------------


class _Orb(list):
    """ORB features a weak reference can follow."""


class _Features3D:
    def __init__(self, stamp: float) -> None:
        self.stamp, self.shape, self.kind, self.n_points = stamp, SimpleNamespace(shape=(5, 33)), "fpfh", 100


class _StubPerception:
    def describe_orb(self, roi: object, cfg: object) -> _Orb:
        return _Orb([1, 2, 3])

    def describe_colour(self, roi: object, cfg: object, stamp: float, orb: object = None,
                        orb_stamp: object = None) -> tuple:
        return ("colour", stamp, orb, orb_stamp)

    def describe_2d(self, roi: object, cfg: object, stamp: float) -> SimpleNamespace:
        return SimpleNamespace(orb=[1])

    def describe_3d(self, roi: object, cfg: object, stamp: float) -> _Features3D:
        return _Features3D(stamp)


def _roi(stamp: float) -> object:
    import numpy as np

    from ocular_skill.perception.roi import Roi

    return Roi(points=np.zeros((3, 3)), colors=np.zeros((3, 3)), n_points_raw=3, box_min=np.zeros(3),
               box_max=np.ones(3), bbox=(0, 0, 4, 4), crop=np.zeros((4, 4, 3), np.uint8), mask=np.ones((4, 4), bool),
               scale=1.0, valid=True, stamp=stamp, has_crop=True)


@pytest.mark.parametrize("drop", ["roi_fails", "learn", "none"])
def test_descriptors_dropped_by_a_tick_are_not_kept_alive_past_it(drop: str) -> None:
    """Descriptors held for the next tick and dropped by it (its ROI fails, LEARN, not recognising) are freed on
    that tick, as the behaviours did before their schedules moved to the core: nothing references them after."""
    import py_trees  # this one test drives the behaviours over the schedules; the rest of the file is pure
    from py_trees.common import Access

    from ocular_skill.behaviours.base import OcularContext
    from ocular_skill.behaviours.descriptors import Descriptors2D, Descriptors3D

    ns, clock = f"/test_describe_drop_{drop}", ManualClock(1.0)
    ctx = OcularContext(clock=clock, namespace=ns)
    d2, d3 = Descriptors2D(context=ctx), Descriptors3D(context=ctx, match_next_tick=True)
    board = py_trees.blackboard.Client(name=f"describe_drop_{drop}", namespace=ns)
    for key in ("roi_2d", "roi_3d", "gesture"):
        board.register_key(key, access=Access.WRITE)
    d2.setup()
    d3.setup()
    d2._perception = d3._perception = _StubPerception()  # type: ignore[assignment]
    board.set("gesture", GestureState("recognise", "recognise", "right", 0.2, 0.5, "", False), overwrite=True)
    board.set("roi_2d", _roi(1.0), overwrite=True)
    board.set("roi_3d", _roi(1.0), overwrite=True)
    d2.tick_once()
    d3.tick_once()
    assert "handed over next tick" in d2.feedback_message and "handed over next tick" in d3.feedback_message
    held_2d, held_3d = weakref.ref(d2._schedule.pending[0]), weakref.ref(d3._schedule.pending)
    clock.set(1.0 + 1 / 30)
    if drop == "roi_fails":
        board.set("roi_2d", None, overwrite=True)
        board.set("roi_3d", None, overwrite=True)
    else:
        board.set("gesture", GestureState(drop, drop, "right", 0.2, 0.5, "", False), overwrite=True)
    d2.tick_once()
    d3.tick_once()
    gc.collect()
    if drop != "none":  # held none: 3D descriptors are still handed over (3D does not interleave)
        assert held_3d() is None, d3.feedback_message
    assert held_2d() is None, d2.feedback_message


def test_a_cycle_not_capturing_takes_no_view_whatever_its_next_due() -> None:
    s = Describe2DSchedule()
    s.tick("learn", True)
    s.tick("learn", True)  # held on: no cycle starts on this tick
    done = LearningProgress("cup", 5, 5, "committed", started=0.0, next_due=0.5, deadline=30.0)
    assert not s.view_possible(done, ManualClock(1.0))


def test_a_slot_missed_by_exactly_a_period_restarts_the_schedule() -> None:
    s = Describe3DSchedule()
    assert s.advance(0.0, 4.0) == 0.25
    assert s.advance(0.5, 4.0) == 0.75  # 0.5 - 0.25 is a whole period: from now, not from the missed slot
