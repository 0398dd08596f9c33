"""Python's cycle collector kept off the tick: what setup built is frozen out of its full collections.

CPython's cyclic garbage collector runs, every so often, a full (generation 2) collection that walks every object
it tracks, inside whatever code allocates at that moment. After the setup of a 10 objects x 10 views tree that is
about 52 000 objects, and one such collection took 28.6 ms of one core here (``gc.callbacks`` timing them during
``ocular bench speed --objects 10``); it lands in a tick, mostly the Vote's, which allocates the most: in three
runs of the bench at 10a9be8 one Vote stage took 16.6 / 21.2 / 35.7 ms, and the last made the run's one tick
over the 33 ms budget (44.1 ms). ``gc.freeze()`` moves every tracked object into a permanent generation that
collections skip, so a later full collection walks only what was created since: three runs alternating with
those, the longest tick 29.6 / 25.4 / 21.6 ms, no Vote stage over 2 ms among the ticks over 20 ms, none over
33 ms.

:func:`freeze_setup` is called once the skill is set up and before it ticks: by the replay driver as each
``run()`` starts and by the standalone node after configure. It first thaws what an earlier call froze and
collects everything (garbage is not frozen; an earlier tree of this process that is garbage now is freed), then
freezes. :func:`thaw` ends it: at the end of each replay run and when the node releases its tree. Frozen objects
are still freed by reference counting as ever; only cyclic garbage among them (a py_trees tree: parents and
children refer to each other) waits for the thaw. A host in plugin mode can call both around its own tree's life.
``OCULAR_GC_FREEZE=0`` turns both into no-ops.
"""

from __future__ import annotations

import gc
import os

ENV_OFF = "OCULAR_GC_FREEZE"
"""Set to ``0`` / ``false`` / ``no`` / ``off`` to leave the collector alone."""


def _off() -> bool:
    return os.environ.get(ENV_OFF, "").strip().lower() in ("0", "false", "no", "off")


def freeze_setup() -> bool:
    """Thaw, collect everything, then freeze every object alive (module docstring); False when turned off."""
    if _off():
        return False
    gc.unfreeze()
    gc.collect()
    gc.freeze()
    return True


def thaw() -> None:
    """Give the frozen objects back to the collector (its next full collection walks them again)."""
    if not _off():
        gc.unfreeze()
