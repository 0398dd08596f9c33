"""Python's cycle collector kept off the tick: every object alive once the skill is set up is frozen out of its
full collections while the skill runs.

CPython's cyclic garbage collector runs, every so often, a full (generation 2) collection that walks every object
it tracks, inside whatever code allocates at that moment. In the process of a 10 objects x 10 views tree, set up,
that is about 52 000 objects (the whole process: interpreter, libraries, tree, store), and one such collection
took 28.6 ms of one core here (``gc.callbacks`` timing them during ``ocular bench speed --objects 10``); it
lands in a tick, mostly the Vote's, which allocates the most: in three runs of the bench at 10a9be8 one Vote
stage took 16.6 / 21.2 / 35.7 ms, and the last made the run's one tick over the 33 ms budget (44.1 ms).
``gc.freeze()`` moves every tracked object into a permanent generation that collections skip, so a later full
collection walks only what was created since: three runs alternating with those, the longest tick 29.6 / 25.4 /
21.6 ms, no Vote stage over 2 ms among the ticks over 20 ms, none over 33 ms.

:func:`freeze_setup` is called once the skill is set up and before it ticks: by the replay driver as each
``run()`` starts and by the standalone node after configure. The outermost call collects everything first
(garbage is not frozen; an earlier tree of this process that is garbage now is freed), then freezes; a nested
call (a replay inside a replay) only counts. :func:`thaw`, called once for each :func:`freeze_setup` that
returned True, unfreezes when the outermost ends: at the end of the replay run, when the node releases its tree.
Frozen objects are still freed by reference counting as ever; only cyclic garbage among them (a py_trees tree:
parents and children refer to each other), and whatever such garbage refers to, waits for the thaw. A process
that froze the collector itself (``gc.freeze()`` before a fork, say) is left alone: :func:`freeze_setup` returns
False. A host in plugin mode can call both around its own tree's life; it freezes the host's whole heap too.
``OCULAR_GC_FREEZE=0`` turns it off.
"""

from __future__ import annotations

import gc
import os

ENV_OFF = "OCULAR_GC_FREEZE"
"""Set to ``0`` / ``false`` / ``no`` / ``off`` to leave the collector alone."""


_depth = 0
"""Calls of :func:`freeze_setup` that returned True and were not thawed yet."""


def _off() -> bool:
    return os.environ.get(ENV_OFF, "").strip().lower() in ("0", "false", "no", "off")


def freeze_setup() -> bool:
    """Collect everything, then freeze every object alive (module docstring); True when the caller must
    :func:`thaw`: False when turned off or when the process froze the collector itself."""
    global _depth
    if _depth:
        _depth += 1
        return True
    if _off() or gc.get_freeze_count():
        return False
    gc.collect()
    gc.freeze()
    _depth = 1
    return True


def thaw() -> None:
    """End one :func:`freeze_setup` that returned True; the outermost gives the frozen objects back to the
    collector (its next full collection walks them again)."""
    global _depth
    if _depth == 0:
        return
    _depth -= 1
    if _depth == 0:
        gc.unfreeze()
