"""Clock-aware time-based nodes: py_trees' Timeout and Timer read ``time.monotonic()`` / ``time.time()``, which a
replayed session cannot control, so these read an injected :class:`~ocular_skill.clock.Clock` instead.

Registered as the tree-file types ``Timeout`` (decorator) and ``Timer`` (leaf); from YAML both use the
context's clock (``OcularContext.clock``), so a replay driving a :class:`~ocular_skill.clock.ManualClock` gets
the same statuses at the same stamps every run. Deadlines are inclusive: a node with ``duration: 2.0`` entered
at t=10 reacts on the first tick at t >= 12.
"""

from __future__ import annotations

import math
from typing import ClassVar

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from ocular_skill.behaviours.base import OcularContext, Param
from ocular_skill.clock import Clock
from ocular_skill.tree.registry import DECORATOR, LEAF, REQUIRED, register_factory


def _duration(value: float, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{what}: duration must be a number of seconds, got {value!r}")
    if not (math.isfinite(value) and value >= 0):  # NaN would never time out, inf never fire
        raise ValueError(f"{what}: duration must be a finite number >= 0 seconds, got {value}")
    return float(value)


class Timeout(py_trees.decorators.Decorator):
    """Fail (and cancel the child) if the child is still RUNNING ``duration`` seconds after entry.

    Otherwise reflects the child's status. The clock starts in :meth:`initialise`, i.e. each time the decorator
    is entered afresh (a parent restarting it, or the previous run having finished).
    """

    PARAMS: ClassVar[dict[str, Param]] = {
        "duration": Param(float, REQUIRED, "seconds the child may stay RUNNING before this fails"),
    }

    def __init__(self, name: str, child: Behaviour, duration: float, clock: Clock) -> None:
        super().__init__(name=name, child=child)
        self.duration = _duration(duration, f"Timeout '{name}'")
        self.clock = clock
        self.finish_time = 0.0

    def initialise(self) -> None:
        self.finish_time = self.clock.now() + self.duration
        self.feedback_message = ""

    def update(self) -> Status:
        now = self.clock.now()
        if self.decorated.status == Status.RUNNING and now >= self.finish_time:
            self.feedback_message = f"timed out after {self.duration:g} s"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.finish_time - now:.3f} s left"
        else:
            self.feedback_message = "child finished before the timeout"
        return self.decorated.status


class Timer(py_trees.behaviour.Behaviour):
    """RUNNING until ``duration`` seconds after entry, then SUCCESS: a pause on the injected clock."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "duration": Param(float, REQUIRED, "seconds to stay RUNNING"),
    }

    def __init__(self, name: str, duration: float, clock: Clock) -> None:
        super().__init__(name=name)
        self.duration = _duration(duration, f"Timer '{name}'")
        self.clock = clock
        self.finish_time = 0.0

    def initialise(self) -> None:
        self.finish_time = self.clock.now() + self.duration
        self.feedback_message = ""

    def update(self) -> Status:
        if self.clock.now() >= self.finish_time:
            self.feedback_message = f"{self.duration:g} s elapsed"
            return Status.SUCCESS
        self.feedback_message = "waiting"
        return Status.RUNNING


def _timeout(name: str, context: OcularContext, child: Behaviour, duration: float) -> Timeout:
    return Timeout(name=name, child=child, duration=duration, clock=context.clock)


def _timer(name: str, context: OcularContext, duration: float) -> Timer:
    return Timer(name=name, duration=duration, clock=context.clock)


register_factory("Timeout", _timeout, Timeout.PARAMS, kind=DECORATOR,
                 doc="fail if the child is still RUNNING after duration seconds (context clock)")
register_factory("Timer", _timer, Timer.PARAMS, kind=LEAF,
                 doc="RUNNING for duration seconds (context clock), then SUCCESS")
