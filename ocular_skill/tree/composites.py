"""py_trees' ``Sequence`` and ``Selector`` without the debug string each ``stop()`` formats and the generator it
builds, and a ``Sequence`` tick without its debug string and exception (issue 12: tree overhead).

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
RUNNING, take it; after the last success, stop with SUCCESS), yielding the same nodes. Selector ticks are
py_trees' own. The tree files and :func:`~ocular_skill.tree.subtree.create_subtree` build these.
"""

from __future__ import annotations

import typing

import py_trees
from py_trees.common import Status

from ocular_skill.behaviours.lean import LazyIterator, debugging


def _stop(node: py_trees.composites.Composite, new_status: Status) -> None:
    """``Composite.stop`` of py_trees, with the iterator left to :class:`LazyIterator`."""
    if new_status == Status.INVALID:
        node.current_child = None
        for child in node.children:
            if child.status != Status.INVALID:
                child.stop(new_status)
    node.terminate(new_status)
    node.status = new_status
    node._iterator = None  # type: ignore[attr-defined]


class Sequence(LazyIterator, py_trees.composites.Sequence):
    """:class:`py_trees.composites.Sequence` with a tick() and stop() that format and build nothing unless
    debugging (module docstring)."""

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if debugging():
            yield from super().tick()
            return
        children = self.children
        index = 0
        if self.status != Status.RUNNING:
            self.current_child = children[0] if children else None
            for child in children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.initialise()
        elif self.memory and self.current_child is not None:
            index = children.index(self.current_child)
        else:
            self.current_child = children[0] if children else None
        if not children:
            self.current_child = None
            self.stop(Status.SUCCESS)
            yield self
            return
        while index < len(children):
            child = children[index]
            for node in child.tick():
                yield node
                if node is child and node.status != Status.SUCCESS:
                    if not self.memory:  # the rest of the sequence: no dangling runners
                        for later in children[index + 1:]:
                            if later.status != Status.INVALID:
                                later.stop(Status.INVALID)
                    if node.status != Status.RUNNING:
                        self.stop(node.status)
                    else:
                        self.status = node.status
                    yield self
                    return
            if index + 1 >= len(children):
                break
            index += 1
            self.current_child = children[index]
        self.stop(Status.SUCCESS)
        yield self

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if debugging():
            super().stop(new_status)
        else:
            _stop(self, new_status)


class Selector(LazyIterator, py_trees.composites.Selector):
    """:class:`py_trees.composites.Selector` with a stop() that formats and builds nothing unless debugging."""

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if debugging():
            super().stop(new_status)
        else:
            _stop(self, new_status)
