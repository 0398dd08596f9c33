"""Describe2DSchedule / Describe3DSchedule: which descriptors a tick computes (held gesture, views, 3D slots)."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from ocular_skill.clock import ManualClock
from ocular_skill.perception.describe_schedule import (
    HAND_OVER,
    HOLD,
    NOW,
    Describe2DSchedule,
    Describe3DSchedule,
)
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
    s, clock = Describe2DSchedule(), CountingClock()
    starts = []
    for held in ["learn", "learn", "none", "learn", "recognise", "none", None, "learn", None, "learn"]:
        s.tick(held, None, clock)
        starts.append(s.starting)
    # the first held gesture learn starts; a gap ("none") in learn does not; recognise -> gap -> learn does;
    # no gesture at all (None) is no start and keeps the last held gesture
    assert starts == [True, False, False, False, False, False, False, True, False, False]
    assert s.last_held == "learn" and clock.reads == 0  # starting needs no clock


def test_learn_needs_2d_descriptors_only_when_a_view_is_possible() -> None:
    s, clock = Describe2DSchedule(), CountingClock(1.0)
    assert s.tick("learn", None, clock)  # the cycle starts now: its first view is this frame
    assert not s.tick("learn", IDLE, clock)  # no cycle capturing
    assert not s.tick("learn", None, clock)
    assert not s.tick("learn", capturing(None), clock)
    assert clock.reads == 0
    assert not s.tick("learn", capturing(1.5), clock)  # the next view not due yet
    assert s.tick("learn", capturing(1.0 + 1e-7), clock)  # due within TIME_EPS
    assert clock.reads == 2
    clock.set(1.5)
    assert s.tick("learn", capturing(1.5), clock)
    for held in ("recognise", "none", None):  # other gestures always need them
        assert s.tick(held, IDLE, clock)


def test_view_possible_while_recognising_from_the_last_ticks_progress() -> None:
    s, clock = Describe2DSchedule(), CountingClock(2.0)
    s.tick("recognise", capturing(2.0), clock)
    assert not s.starting and s.view_possible(capturing(2.0), clock)
    assert not s.view_possible(capturing(2.1), clock) and not s.view_possible(IDLE, clock)


# --- 2D interleaving --------------------------------------------------------------------------------------------------


def test_recognising_interleaved_holds_orb_on_a_3d_slot_and_hands_it_over_on_the_next_tick() -> None:
    s, clock = Describe2DSchedule(), CountingClock(1.0)
    assert s.tick("recognise", None, clock)
    assert s.plan(True, None, -math.inf, clock) is HOLD  # a 3D slot due: ORB computed, held
    s.pending = ("orb", 1.0)
    clock.set(1.0 + 1 / 30)
    assert s.tick("recognise", None, clock) and s.handing == ("orb", 1.0) and s.pending is None
    assert s.plan(True, None, -math.inf, clock) is HAND_OVER  # handing over wins over a slot due
    clock.set(1.0 + 2 / 30)
    s.tick("recognise", None, clock)
    assert s.handing is None  # handed over once
    assert s.plan(True, None, 1.0 + 2 / 30 + 1e-7, clock) is HOLD  # due within TIME_EPS
    assert s.plan(True, None, 1.1, clock) is NOW  # no slot due: ORB of this frame at once
    assert s.plan(True, None, None, clock) is NOW  # no 3D schedule


def test_no_interleaving_off_not_recognising_or_with_a_view_possible() -> None:
    clock = CountingClock(1.0)
    for held, interleave, progress in [("recognise", False, None), ("none", True, None), (None, True, None),
                                       ("learn", True, None), ("recognise", True, capturing(1.0))]:
        s = Describe2DSchedule()
        s.pending = ("orb", 0.9)
        assert s.tick(held, progress, clock)
        assert s.plan(interleave, progress, -math.inf, clock) is NOW, (held, interleave, progress)
    s = Describe2DSchedule()
    s.tick("recognise", None, clock)
    reads = clock.reads
    assert s.plan(False, None, -math.inf, clock) is NOW and clock.reads == reads  # off: no clock read


@pytest.mark.parametrize("held", ["learn", "recognise", "none", None])
def test_held_orb_is_dropped_by_a_tick_that_does_not_hand_it_over(held: str | None) -> None:
    s, clock = Describe2DSchedule(), CountingClock(1.0)
    s.tick("recognise", None, clock)
    s.pending = ("orb", 1.0)
    s.tick(held, None, clock)  # this tick's ROI fails, it is LEARN, or nothing is held: no hand-over
    s.tick("recognise", None, clock)
    assert s.handing is None and s.plan(True, None, math.inf, clock) is NOW


# --- 3D slots ---------------------------------------------------------------------------------------------------------


def test_3d_slots_at_the_rate_and_a_missed_slot_restarts_the_schedule() -> None:
    s = Describe3DSchedule()
    assert s.next_due == -math.inf
    computed = [t for t in (1.0 + i / 30 for i in range(30)) if s.tick("recognise") and s.slot(t, 15.0)]
    assert computed == pytest.approx([1.0 + i / 15 for i in range(15)], abs=1e-9)  # every other tick of 30 Hz
    s = Describe3DSchedule()
    assert s.slot(0.0, 10.0) and s.next_due == pytest.approx(0.1)
    assert s.slot(0.15, 10.0) and s.next_due == pytest.approx(0.2)  # late by less than a period: on the grid
    assert not s.slot(0.2 - 2e-6, 10.0) and s.slot(0.2 - 1e-7, 10.0)  # due within TIME_EPS
    assert s.next_due == pytest.approx(0.3)
    assert s.slot(0.45, 10.0) and s.next_due == pytest.approx(0.55)  # missed by more than a period: restarts
    assert not s.slot(0.5, 10.0) and s.slot(0.55, 20.0) and s.next_due == pytest.approx(0.6)  # the rate passed in


def test_learn_restarts_the_slots_and_drops_descriptors_not_handed_over() -> None:
    s = Describe3DSchedule()
    assert s.slot(1.0, 15.0)
    s.pending = "features"
    assert not s.tick("learn")
    assert s.next_due == -math.inf and s.handing is None and s.pending is None
    assert s.tick("recognise") and s.handing is None and s.slot(1.01, 15.0)  # due at once after LEARN


def test_3d_descriptors_are_handed_over_on_the_next_tick_only() -> None:
    s = Describe3DSchedule()
    assert s.tick(None) and s.handing is None
    s.pending = "features"
    assert s.tick("recognise") and s.handing == "features" and s.pending is None
    assert s.tick("none") and s.handing is None  # once; a tick whose ROI fails drops them the same way


def test_the_module_needs_no_py_trees() -> None:
    code = "import sys, ocular_skill.perception.describe_schedule; sys.exit('py_trees' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
