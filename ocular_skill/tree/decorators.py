"""py_trees' status-converting decorators without the debug strings and the status list of each tick (issue 12: tree
overhead).

``Decorator.tick`` formats a debug string and checks the child's new status against a fresh ``list(Status)``
(about 1.3 us on one core here), and ``Decorator.stop`` formats the new status into another, whatever py_trees'
logging level (the default tree's ``FailureIsSuccess`` is stopped twice a tick: by its parent Sequence, which has
no memory, and when it decides). :class:`LeanDecorator` runs the same steps without them (an invalid status is
still logged as an error and becomes INVALID) unless py_trees logs at DEBUG, when they are py_trees' own;
:data:`DECORATORS` holds lean subclasses of py_trees' plain status converters (``Inverter``, ``FailureIsSuccess``,
...), each with py_trees' own ``update()``. The tree files and :func:`~ocular_skill.tree.subtree.create_subtree`
build these.
"""

from __future__ import annotations

import typing

import py_trees
from py_trees.common import Status

from ocular_skill.behaviours.lean import (
    INVALID,
    RUNNING,
    LeanTickOnce,
    debugging,
    take_status,
    tick_child,
)


def _never(status: Status) -> bool:
    """A decorator ticks its child to the end of the child's tick, whatever its status."""
    return False


class LeanDecorator(LeanTickOnce, py_trees.decorators.Decorator):
    """A py_trees decorator whose tick and stop format nothing unless debugging (module docstring); subclasses
    keep their ``update()``."""

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if debugging():
            yield from super().tick()
            return
        if self.status != RUNNING:
            self.initialise()
        yield from self.decorated.tick()
        take_status(self, self.update())
        yield self

    def _tick_once(self) -> None:
        """The steps of :meth:`tick` without generators (the child ticked to the end, as ``yield from`` does)."""
        if self.status != RUNNING:
            self.initialise()
        tick_child(self.decorated, _never)
        take_status(self, self.update())

    def stop(self, new_status: Status) -> None:
        if debugging():
            super().stop(new_status)
            return
        self.terminate(new_status)
        if new_status == INVALID:  # a pre-empting parent: the child stops too
            self.decorated.stop(new_status)
        if self.decorated.status == RUNNING:  # a decided decorator leaves no child running
            self.decorated.stop(INVALID)
        self.status = new_status


def _lean(cls: type[py_trees.decorators.Decorator]) -> type[py_trees.decorators.Decorator]:
    return type(cls.__name__, (LeanDecorator, cls), {"__module__": __name__, "__doc__": cls.__doc__})


DECORATORS: dict[str, type[py_trees.decorators.Decorator]] = {
    name: _lean(getattr(py_trees.decorators, name))
    for name in ("Inverter", "RunningIsFailure", "RunningIsSuccess", "FailureIsSuccess", "FailureIsRunning",
                 "SuccessIsFailure", "SuccessIsRunning")
}
"""Lean subclasses of py_trees' plain status-converting decorators, by py_trees' class name."""

FailureIsSuccess = DECORATORS["FailureIsSuccess"]
