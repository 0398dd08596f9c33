"""Injectable clocks: every timed behaviour reads time from one of these, never from ``time`` directly.

A replayed session sets a :class:`ManualClock` to each frame's stamp, so learning-cycle spacing, timeouts and
publish periods are deterministic and run faster than real time. The ROS node wraps the node's clock.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

TIME_EPS = 1e-6
"""Seconds of tolerance when comparing clock times: a view due at t0 + 1.0 is taken on the frame stamped
t0 + 1.0 despite float rounding of accumulated 1/30 s stamps."""

CLOCK_BACK_TOLERANCE = 0.25
"""Seconds the clock may go back between two readings before the skill takes it as a new time base (a looped bag
played with ``--clock``, a simulator reset under ``use_sim_time``) and restarts its run
(:func:`ocular_skill.behaviours.timebase.restart_run`): far above float rounding and the jitter of a ``/clock``
publisher, far below the periods that matter (views, answers), so the skill is quiet for at most this long."""

CLOCK_OFFSET = 1.0
"""Seconds a message may be received after its stamp (latency) or before it (clocks slightly apart) on one time
base; further off is another time base. Pairing's :data:`~ocular_skill.messages.pairing.STAMP_JUMP_BACK` is this
second too: a camera's stream stepping back further is a new time base. Here in the core, beside the clock, so that
the core's :class:`~ocular_skill.frame_gate.FrameGate` judges frames by it without importing ``messages/``."""

CLOCK_HINT = "use_sim_time with the bag's /clock? the camera's clock synced?"
"""What to check when the stamps and the clock disagree: the two usual causes."""


@runtime_checkable
class Clock(Protocol):
    """Anything with ``now() -> float`` seconds (monotonic within a run). ROS time under ``use_sim_time`` is not: a
    jump back by more than :data:`CLOCK_BACK_TOLERANCE` starts a new run of the skill (its schedules, sessions and
    learning cycle restart)."""

    def now(self) -> float: ...


class MonotonicClock:
    """Wall-clock default: ``time.monotonic()``."""

    def now(self) -> float:
        return time.monotonic()


class ManualClock:
    """A clock that only moves when told: replays and tests set it to each frame's stamp."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)

    def now(self) -> float:
        return self._now

    def set(self, t: float) -> None:
        """Jump to ``t``; time never runs backwards (a replayed stamp out of order raises)."""
        if t < self._now:
            raise ValueError(f"ManualClock cannot go back in time: {t} < {self._now}")
        self._now = float(t)

    def advance(self, dt: float) -> None:
        self.set(self._now + dt)
