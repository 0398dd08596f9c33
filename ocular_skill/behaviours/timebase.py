"""The clock going back: a new time base, so the skill's run starts afresh.

Every time-based state of the behaviours (the 3D schedule, the recognition session and its stamps, the vote's
window, the publishing schedule, the learning cycle's next view and deadline, the gesture's hand-loss timer) assumes
the injected clock never goes back, as :class:`~ocular_skill.clock.Clock` says. ROS time does under ``use_sim_time``
when a bag played with ``--clock --loop`` starts again or a simulator is reset: every schedule then lies in the
future and the skill goes quiet until the clock climbs back past it. One mechanism covers them all: each behaviour
that reads the clock through :meth:`~ocular_skill.behaviours.base.OcularBehaviour.clock_now` keeps a floor (the last
reading minus :data:`~ocular_skill.clock.CLOCK_BACK_TOLERANCE`, one comparison a reading) and, on a reading below
it, calls :func:`restart_run`, which restarts every ocular behaviour of the tree sharing that context as ``setup()``
would (their ``reset()``; a capturing learning cycle aborts saying why, its label kept for the next). Replays never
go back (:class:`~ocular_skill.clock.ManualClock` refuses to), so they are unchanged and deterministic. The tree
builtins timed on the clock (``Timer``, ``Timeout``) take a jump back the same way: their duration is timed again
from it (:class:`~ocular_skill.tree.builtins._Timed`).
"""

from __future__ import annotations

import math
from typing import Any

CLOCK_JUMPED_BACK = "clock_jumped_back"
"""The event :func:`restart_run` emits: ``back`` (seconds), ``before`` and ``now`` (clock times)."""


def restart_run(node: Any, now: float, floor: float, tolerance: float) -> str:
    """The clock read ``now`` by ``node`` is below ``floor`` (its last reading minus ``tolerance``): restart the run
    of every :class:`~ocular_skill.behaviours.base.OcularBehaviour` in ``node``'s tree sharing its context, each by
    its ``restart(reason)`` when it has one (the learning cycle: abort, then reset), else its ``reset()``. Returns the
    reason (also logged once and emitted as :data:`CLOCK_JUMPED_BACK`)."""
    from ocular_skill.behaviours.base import OcularBehaviour

    before = floor + tolerance
    reason = (f"clock jumped back {before - now:.2f} s (from {before:.3f} to {now:.3f} s: a looped bag, a "
              "simulator reset): a new time base, the run starts afresh")
    root = node
    while root.parent is not None:
        root = root.parent
    context = node.context
    for behaviour in root.iterate():
        if isinstance(behaviour, OcularBehaviour) and behaviour.context is context:
            restart = getattr(behaviour, "restart", None)
            if restart is not None:
                restart(reason)
            else:
                behaviour.reset()
            behaviour._clock_floor = -math.inf  # as after setup(): the new time base's first reading sets it
    node.logger.warning(f"{node.name}: {reason}")
    context.emit(CLOCK_JUMPED_BACK, back=before - now, before=before, now=now)
    return reason
