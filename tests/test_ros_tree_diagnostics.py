"""The counters of ``OcularBehaviour.update`` that ``<node>: tree`` in /diagnostics reports: the ticks a behaviour
failed, and of those the unexpected exceptions (a bug, turned into FAILURE in production)."""

from __future__ import annotations

from typing import Any

import pytest
from py_trees.common import Status

from ocular_skill.behaviours.base import NOT_SET_UP, BehaviourFailure, OcularBehaviour, strict_mode


class Scripted(OcularBehaviour):
    """A behaviour whose next step does what ``self.next`` says: a Status, or an exception to raise."""

    next: Any = Status.SUCCESS

    def step(self) -> Status:
        if isinstance(self.next, BaseException):
            raise self.next
        return self.next


# -- OcularBehaviour's counters ----------------------------------------------------------------------------------
def test_update_counts_failures_and_tells_an_exception_from_an_expected_failure():
    b = Scripted(name="s")
    with strict_mode(False):
        b.next = ZeroDivisionError("division by zero")
        assert b.update() == Status.FAILURE
        assert (b.failures, b.exceptions) == (1, 1)
        assert b.last_exception == b.feedback_message == "ZeroDivisionError: division by zero"
        b.next = BehaviourFailure("no depth in the box")  # expected: a failure, not an exception
        assert b.update() == Status.FAILURE and b.feedback_message == "no depth in the box"
        b.next = Status.FAILURE
        b.update()
        b.next = Status.SUCCESS
        assert b.update() == Status.SUCCESS
        b.next = Status.RUNNING
        b.update()
    assert (b.failures, b.exceptions) == (3, 1)
    assert b.last_exception == "ZeroDivisionError: division by zero"  # kept after later ticks said otherwise


def test_strict_mode_raises_without_counting_an_exception_and_not_set_up_is_a_failure():
    b = Scripted(name="s")
    b.next = KeyError("x")
    with strict_mode(True), pytest.raises(KeyError):
        b.update()
    assert (b.failures, b.exceptions, b.last_exception) == (0, 0, "")

    class Heavy(Scripted):
        NEEDS_SETUP = True

    h = Heavy(name="h")
    assert h.update() == Status.FAILURE and h.feedback_message == NOT_SET_UP
    assert (h.failures, h.exceptions) == (1, 0)
