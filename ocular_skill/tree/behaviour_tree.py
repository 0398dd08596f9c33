"""py_trees' ``BehaviourTree`` whose tick, when no visitor watches, ticks the root with ``tick_once``.

``BehaviourTree.tick`` iterates the root's ``tick()`` generator so that its visitors see each node as it is
ticked, and walks the whole tree once more for the full visitors, building a list of visitors per node either
way. Without visitors that walk is empty, and the ocular nodes' ``tick_once`` takes the same steps without
generators (:mod:`~ocular_skill.tree.composites`, issue 12: the tree overhead). :class:`LeanBehaviourTree` does
exactly that: the pre-tick handlers, ``root.tick_once()``, the post-tick handlers, ``count + 1``; with a visitor
it is py_trees' own tick (decided as the tick starts: a visitor a pre-tick handler adds sees the next tick on).
The standalone node (:mod:`ocular_skill.ros.node`) ticks one; a host's own ``BehaviourTree`` (plugin mode) ticks
the skill through the generators, with the same results.
"""

from __future__ import annotations

import typing

import py_trees


class LeanBehaviourTree(py_trees.trees.BehaviourTree):
    """A py_trees ``BehaviourTree`` ticking its root with ``tick_once`` while it has no visitors (module docstring)."""

    def tick(
        self,
        pre_tick_handler: typing.Callable[[py_trees.trees.BehaviourTree], None] | None = None,
        post_tick_handler: typing.Callable[[py_trees.trees.BehaviourTree], None] | None = None,
    ) -> None:
        if self.visitors:
            super().tick(pre_tick_handler, post_tick_handler)
            return
        if pre_tick_handler is not None:
            pre_tick_handler(self)
        for handler in self.pre_tick_handlers:
            handler(self)
        self.root.tick_once()
        for handler in self.post_tick_handlers:
            handler(self)
        if post_tick_handler is not None:
            post_tick_handler(self)
        self.count += 1
