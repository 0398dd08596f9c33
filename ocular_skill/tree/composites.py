"""py_trees' ``Sequence`` and ``Selector`` without the debug string each ``stop()`` formats (issue 12: tree overhead).

A composite without memory is stopped and restarted on every tick, with each of its children, and py_trees'
``Sequence.stop`` / ``Selector.stop`` format ``f"...stop()[{status}->{new_status}]"`` for a debug log before doing
the work of ``Composite.stop``, whatever py_trees' logging level. These run ``Composite.stop`` directly unless
py_trees logs at DEBUG, when they are py_trees' own. Ticking, memory and child handling are py_trees' unchanged;
the tree files and :func:`~ocular_skill.tree.subtree.create_subtree` build these.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from ocular_skill.behaviours.lean import debugging


class Sequence(py_trees.composites.Sequence):
    """:class:`py_trees.composites.Sequence` with a stop() that formats nothing unless debugging."""

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if debugging():
            super().stop(new_status)
        else:
            py_trees.composites.Composite.stop(self, new_status)


class Selector(py_trees.composites.Selector):
    """:class:`py_trees.composites.Selector` with a stop() that formats nothing unless debugging."""

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if debugging():
            super().stop(new_status)
        else:
            py_trees.composites.Composite.stop(self, new_status)
