"""Which nodes of a built tree read and write which blackboard keys, after remapping: what ``ocular tree check``
says about a tree's data flow.

The loader refuses what is wrong within one node (an undeclared key, two of its keys remapped onto one), but a
remap can also be wrong across nodes, and only the whole tree shows it: ``remap: {features_2d: features_3d}`` on
a Descriptors2D makes it write the key Descriptors3D writes, so whichever ticks last wins and the other's result
is lost without an error; a mistyped remap target (``roi3d``) leaves a reader waiting for a key nothing writes,
and every tick fails with "no 3D ROI this frame". Neither is always a mistake (two alternatives under a Selector
may write one key, one a tick; a key read from outside the tree is an input, as ``pending_label``, set by the ROS
node's services, or ``learning_enabled``), so they are reported, not refused.

Keys come from each node's py_trees blackboard clients (``read``, ``write``, ``exclusive``, through
``remappings``), so py_trees' own nodes and the tree builtins count as the behaviours do. A key with write access
counts as written (py_trees' write access reads too: "rw" keys).
"""

from __future__ import annotations

from dataclasses import dataclass

import py_trees


@dataclass(frozen=True)
class DataFlow:
    """Blackboard key (absolute) -> the nodes reading it, and -> the nodes writing it, each in tree order."""

    readers: dict[str, tuple[str, ...]]
    writers: dict[str, tuple[str, ...]]

    @property
    def shared_writes(self) -> dict[str, tuple[str, ...]]:
        """Keys more than one node writes."""
        return {key: nodes for key, nodes in self.writers.items() if len(nodes) > 1}

    @property
    def inputs(self) -> dict[str, tuple[str, ...]]:
        """Keys read that no node of the tree writes: set from outside it, or a mistyped remap."""
        return {key: nodes for key, nodes in self.readers.items() if key not in self.writers}


def _label(node: py_trees.behaviour.Behaviour) -> str:
    """The node's name, with its type when the name is not the type's."""
    kind = type(node).__name__
    return node.name if node.name == kind else f"{node.name} [{kind}]"


def data_flow(root: py_trees.behaviour.Behaviour) -> DataFlow:
    """The keys every node under ``root`` (itself included) reads and writes, remappings applied."""
    readers: dict[str, list[str]] = {}
    writers: dict[str, list[str]] = {}
    for node in root.iterate():
        label = _label(node)
        for client in node.blackboards:
            for keys, into in ((client.read, readers), (client.write | client.exclusive, writers)):
                for key in sorted(keys):
                    nodes = into.setdefault(client.remappings.get(key, key), [])
                    if label not in nodes:
                        nodes.append(label)
    return DataFlow({k: tuple(v) for k, v in readers.items()}, {k: tuple(v) for k, v in writers.items()})


def describe(flow: DataFlow) -> list[str]:
    """Lines for a report: the keys two or more nodes write, then the keys read that no node writes."""
    lines = [f"warning: {key} is written by {len(nodes)} nodes: {', '.join(nodes)} (the last to tick wins; "
             "a remap onto another node's output?)" for key, nodes in sorted(flow.shared_writes.items())]
    inputs = flow.inputs
    if inputs:
        listed = "; ".join(f"{key} ({', '.join(nodes)})" for key, nodes in sorted(inputs.items()))
        lines.append(f"read, written by no node of this tree (an input set from outside it, an optional one, "
                     f"or a mistyped remap): {listed}")
    return lines
