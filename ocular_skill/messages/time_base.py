"""Header stamps on another time base than the clock reading them: how far off is too far, and what to say.

A message is normally received a fraction of a second after its header stamp (transport and driver latency), so
``now - stamp`` stays small and positive. A large offset, seconds or more, ahead or behind, on every message is not
latency but two time bases: a bag played without ``--clock`` (or a node without ``use_sim_time``) reads recorded
stamps on the wall clock, a camera on another machine whose clock is not synced stamps on its own. A bag played
with ``--clock`` into a ``use_sim_time`` node has no offset: the node's clock is the bag's. The ROS node's topic
statistics (:class:`~ocular_skill.ros.stats.TopicStats`) and :class:`~ocular_skill.frame_gate.FrameGate` (under
:class:`~ocular_skill.behaviours.intake.FrameIntake`) say so instead of reporting the frames as merely stale. How far
off is another time base (:data:`~ocular_skill.clock.CLOCK_OFFSET`) and what to check
(:data:`~ocular_skill.clock.CLOCK_HINT`) are in the core's :mod:`ocular_skill.clock`, which FrameGate may import
(the core imports nothing from ``messages/``); here is what only the message side says.
"""

from __future__ import annotations

from ocular_skill.clock import CLOCK_HINT

CLOCK_ZERO_HINT = "the node's clock is at 0: use_sim_time is set but no /clock came; play the bag with --clock?"
"""What to say when the node's clock reads 0 (ROS time before any ``/clock`` with ``use_sim_time``)."""


def seconds_text(seconds: float) -> str:
    """``0.50 s``, ``40.9 s``, ``3600 s``, ``1.8e9 s``: a duration as far as it matters (an offset of decades
    needs no decimals)."""
    x = abs(seconds)
    if x < 10:
        return f"{seconds:.2f} s"
    if x < 100:
        return f"{seconds:.1f} s"
    if x < 1e5:
        return f"{seconds:.0f} s"
    mantissa, exponent = f"{seconds:.1e}".split("e")
    return f"{mantissa}e{int(exponent)} s"


def clock_offset_text(offset: float, clock_zero: bool = False) -> str:
    """``messages stamped 1.8e9 s behind the node's clock (use_sim_time ...?)`` for ``offset`` = clock - stamp
    (positive: the stamps are behind); ``clock_zero``: the clock read 0 (:data:`CLOCK_ZERO_HINT`)."""
    side = "behind" if offset > 0 else "ahead of"
    return f"messages stamped {seconds_text(abs(offset))} {side} the node's clock " \
        f"({CLOCK_ZERO_HINT if clock_zero else CLOCK_HINT})"
