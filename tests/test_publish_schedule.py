"""PublishSchedule: an answer once a period after the session start and the last answer, early when decisive."""

from __future__ import annotations

import math

import pytest

from ocular_skill.perception.publish_schedule import EARLY, PERIOD, PublishSchedule
from ocular_skill.perception.vote import Decision
from ocular_skill.types import UNKNOWN

UNSURE = Decision.unknown("test")


def decided(label: str, confidence: float) -> Decision:
    return Decision(label, confidence, {label: confidence}, {}, 10, "test", 0.0)


def test_the_first_answer_is_due_a_period_after_the_session_start() -> None:
    s = PublishSchedule()
    assert s.next_due == math.inf and s.last_label is None
    s.start_session(10.0, now=10.4, period=1.0)
    assert s.session == 10.0 and s.next_due == 11.0  # from the session's start, not from now
    assert s.due(10.9, UNSURE, True, 0.8) is None
    assert s.due(11.0 - 1e-7, UNSURE, True, 0.8) == PERIOD  # within TIME_EPS of the due time
    s.published(UNKNOWN, 11.0, 1.0)
    assert s.next_due == 12.0 and s.last_label == UNKNOWN
    assert s.due(11.9, UNSURE, True, 0.8) is None and s.due(12.1, UNSURE, True, 0.8) == PERIOD


def test_without_a_session_start_the_schedule_starts_at_the_first_call() -> None:
    s = PublishSchedule()
    s.start_session(None, now=3.0, period=0.5)
    assert s.next_due == 3.5
    s.start_session(None, now=3.2, period=0.5)  # the same (no) session: not restarted
    assert s.next_due == 3.5


def test_early_when_decisive_and_a_new_label_only() -> None:
    s = PublishSchedule()
    s.start_session(0.0, now=0.0, period=1.0)
    assert s.due(0.1, decided("cup", 0.6), True, 0.8) is None  # not decisive
    assert s.due(0.1, decided("cup", 0.9), False, 0.8) is None  # early publishing off
    assert s.due(0.1, decided("cup", 0.8), True, 0.8) == EARLY  # at the decisive confidence
    s.published("cup", 0.1, 1.0)
    assert s.next_due == pytest.approx(1.1)
    assert s.due(0.2, decided("cup", 0.99), True, 0.8) is None  # the same label waits for its period
    assert s.due(0.2, decided("box", 0.9), True, 0.8) == EARLY
    assert s.due(1.1, decided("cup", 0.99), True, 0.8) == PERIOD  # the period wins when both hold


def test_a_new_session_restarts_the_schedule_and_forgets_the_last_answer() -> None:
    s = PublishSchedule()
    s.start_session(0.0, now=0.0, period=1.0)
    s.published("cup", 0.5, 1.0)
    s.start_session(0.0, now=0.7, period=2.0)  # the same session: the period changed, the schedule did not
    assert (s.next_due, s.last_label) == (1.5, "cup")
    s.start_session(5.0, now=5.2, period=2.0)
    assert (s.session, s.next_due, s.last_label) == (5.0, 7.0, None)
    assert s.due(5.3, decided("cup", 0.9), True, 0.8) == EARLY  # cup is new to this session
