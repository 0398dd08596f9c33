"""py_trees' ``Sequence`` and ``Selector`` without the debug string each ``stop()`` formats and the generator it
builds, ticks without their debug strings (and the Sequence's exception), and a ``tick_once`` without generators
(issue 12: tree overhead).

A composite without memory is stopped and restarted on every tick, with each of its children, and py_trees'
``Sequence.stop`` / ``Selector.stop`` format ``f"...stop()[{status}->{new_status}]"`` for a debug log before doing
the work of ``Composite.stop``, whatever py_trees' logging level; ``Composite.stop`` then builds a fresh ``tick()``
generator for the ``iterator`` attribute, which py_trees never reads. Unless py_trees logs at DEBUG (then they are
py_trees' own) these run the steps of ``Composite.stop`` (on INVALID: forget the current child, stop every child
that is not INVALID; then terminate and set the status) and make ``iterator`` on first read
(:class:`~ocular_skill.behaviours.lean.LazyIterator`).

``Sequence.tick`` formats a debug string too, and steps to the next child by indexing past the last one and
catching the ``IndexError`` (once a tick for a sequence whose children all succeed: the default tree's three).
:meth:`Sequence.tick` takes the same steps in the same order without either (initialise unless RUNNING, after
stopping every child that is not INVALID; resume at the current child with memory; tick the children in turn; at
the first that does not succeed, without memory stop the children after it, then stop with its status or, when
RUNNING, take it; after the last success, stop with SUCCESS), yielding the same nodes; :meth:`Selector.tick` does
the same for py_trees' selector (initialise unless RUNNING; with memory resume at the current child and stop the
ones before it; the first child that runs or succeeds becomes the current child, a change of it stops every child
of lower priority, and the selector takes its status; when all fail, FAILURE with the last as the current child).

``tick_once`` (what a replay, the benchmark and the standalone node's
:class:`~ocular_skill.tree.behaviour_tree.LeanBehaviourTree` call on the root every tick) is py_trees' loop over
those generators; every lean node (these, :class:`~ocular_skill.tree.decorators.LeanDecorator` and
:class:`~ocular_skill.behaviours.lean.LeanBehaviour`) takes the same steps in its ``_tick_once`` instead, calling
its children's ``_tick_once`` as py_trees' composites call their ``tick()``, without a generator per node and a
yield through every level above it for each node ticked (``benchmarks/bench_tree_machinery.py`` times both on the
default tree, its behaviours' work stubbed). A node whose ``tick`` is its own (a subclass overriding ``tick``
alone, a ``tick`` set on the instance, any plain py_trees node) is ticked through that ``tick``, and a composite
stops iterating it where py_trees' would (:func:`~ocular_skill.behaviours.lean.lean_tick_once`,
:func:`~ocular_skill.behaviours.lean.tick_child`). Under a plain py_trees root (a host's Selector) the generators
run all the way down, as before.
The tree files and :func:`~ocular_skill.tree.subtree.create_subtree` build these.
"""

from __future__ import annotations

import typing

import py_trees
from py_trees.common import Status

from ocular_skill.behaviours.lean import (
    FAILURE,
    INVALID,
    RUNNING,
    SUCCESS,
    LazyIterator,
    LeanTickOnce,
    debugging,
    tick_child,
)


def _stop(node: py_trees.composites.Composite, new_status: Status) -> None:
    """``Composite.stop`` of py_trees, with the iterator left to :class:`LazyIterator`."""
    if new_status == INVALID:
        node.current_child = None
        for child in node.children:
            if child.status != INVALID:
                child.stop(new_status)
    node.terminate(new_status)
    node.status = new_status
    node._iterator = None  # type: ignore[attr-defined]


def _unsuccessful(status: Status) -> bool:
    """A sequence decides on a child that did not succeed."""
    return status != SUCCESS


def _running_or_successful(status: Status) -> bool:
    """A selector decides on a child that runs or succeeded."""
    return status is RUNNING or status is SUCCESS


class Sequence(LazyIterator, LeanTickOnce, py_trees.composites.Sequence):
    """:class:`py_trees.composites.Sequence` with a tick() and stop() that format and build nothing unless
    debugging, and a tick_once() without generators (module docstring)."""

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if debugging():
            yield from super().tick()
            return
        index = self._start()
        if index is not None:
            children = self.children
            while True:
                child = children[index]
                for node in child.tick():
                    yield node
                    if node is child and node.status != SUCCESS:
                        self._decide(index, node.status)
                        yield self
                        return
                index += 1
                if index >= len(children):
                    break
                self.current_child = children[index]
            self.stop(SUCCESS)
        yield self

    def _tick_once(self) -> None:
        """The steps of :meth:`tick`, each child ticked by :func:`~ocular_skill.behaviours.lean.tick_child`."""
        index = self._start()
        if index is None:
            return
        children = self.children
        while True:
            child = children[index]
            tick_child(child, _unsuccessful)
            if child.status != SUCCESS:
                self._decide(index, child.status)
                return
            index += 1
            if index >= len(children):
                break
            self.current_child = children[index]
        self.stop(SUCCESS)

    def _start(self) -> int | None:
        """Initialise unless RUNNING (after stopping every child that is not INVALID), resume at the current child
        with memory; the index of the first child to tick, None when there is none (then stopped with SUCCESS)."""
        children = self.children
        index = 0
        if self.status != RUNNING:
            self.current_child = children[0] if children else None
            for child in children:
                if child.status != INVALID:
                    child.stop(INVALID)
            self.initialise()
        elif self.memory and self.current_child is not None:
            index = children.index(self.current_child)
        else:
            self.current_child = children[0] if children else None
        if not children:
            self.current_child = None
            self.stop(SUCCESS)
            return None
        return index

    def _decide(self, index: int, status: Status) -> None:
        """The child at ``index`` did not succeed: without memory stop the children after it (no dangling
        runners), then stop with its status or, when RUNNING, take it."""
        if not self.memory:
            for later in self.children[index + 1:]:
                if later.status != INVALID:
                    later.stop(INVALID)
        if status != RUNNING:
            self.stop(status)
        else:
            self.status = status

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if debugging():
            super().stop(new_status)
        else:
            _stop(self, new_status)


class Selector(LazyIterator, LeanTickOnce, py_trees.composites.Selector):
    """:class:`py_trees.composites.Selector` with a tick() and stop() that format and build nothing unless
    debugging, and a tick_once() without generators (module docstring)."""

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if debugging():
            yield from super().tick()
            return
        start = self._start()
        if start is not None:
            index, previous = start
            for child in self.children[index:]:
                for node in child.tick():
                    yield node
                    if node is child and self._take(child, previous):
                        yield self
                        return
            self._all_failed()
        yield self

    def _tick_once(self) -> None:
        """The steps of :meth:`tick`, each child ticked by :func:`~ocular_skill.behaviours.lean.tick_child`."""
        start = self._start()
        if start is None:
            return
        index, previous = start
        for child in self.children[index:]:
            tick_child(child, _running_or_successful)
            if self._take(child, previous):
                return
        self._all_failed()

    def _start(self) -> tuple[int, py_trees.behaviour.Behaviour | None] | None:
        """Initialise unless RUNNING; with memory stop the children before the current one. (The index of the
        first child to tick, the current child before this tick), None when there is none (then FAILURE)."""
        children = self.children
        if self.status != RUNNING:
            self.current_child = children[0] if children else None
            self.initialise()
        if not children:
            self.current_child = None
            self.stop(FAILURE)
            return None
        index = 0
        if self.memory:
            assert self.current_child is not None  # set whenever there are children
            index = children.index(self.current_child)
            for child in children[:index]:
                if child.status != INVALID:
                    child.stop(INVALID)
        return index, self.current_child

    def _take(self, child: py_trees.behaviour.Behaviour, previous: py_trees.behaviour.Behaviour | None) -> bool:
        """After ``child`` ticked: when it runs or succeeds, it becomes the current child (a change stops every
        child of lower priority) and the selector takes its status (True); False to go on to the next child."""
        status = child.status
        if status != RUNNING and status != SUCCESS:
            return False
        self.current_child = child
        if previous is None or previous != child:  # interrupted: invalidate everything at a lower priority
            passed = False
            for other in self.children:
                if passed and other.status != INVALID:
                    other.stop(INVALID)
                passed = passed or other == child
        if status == SUCCESS:
            self.stop(status)
        else:
            self.status = status
        return True

    def _all_failed(self) -> None:
        """Every child failed: FAILURE, with the last child as the current one."""
        self.stop(FAILURE)
        self.current_child = self.children[-1] if self.children else None

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if debugging():
            super().stop(new_status)
        else:
            _stop(self, new_status)
