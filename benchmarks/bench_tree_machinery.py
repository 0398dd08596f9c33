"""What py_trees' machinery costs per tick of the default tree, with every behaviour's own work stubbed out.

Each ocular behaviour's ``step()`` is replaced by one returning a fixed status (``LearningCycle`` FAILURE, so the
tree takes its recognition branch, as on most ticks of a session; every other SUCCESS), and the tree is ticked
four ways in the same run: py_trees' ``BehaviourTree.tick`` (the generators, as a host's tree ticks the skill in
plugin mode), the root's generators alone (``for _ in root.tick()``), ``root.tick_once()`` (a replay and the
benchmark) and :class:`~ocular_skill.tree.behaviour_tree.LeanBehaviourTree` (the standalone node). Each is timed
with hot caches (ticks back to back, best of ``--rounds``) and cold (``--cold`` ticks, each after work that
evicts the caches, as a real tick's OpenCV / Open3D / numpy stages do; the four ways in turn; the median). Run on
one core::

    taskset -c 0 .venv/bin/python benchmarks/bench_tree_machinery.py
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import py_trees
from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour
from ocular_skill.replay.driver import make_tree, replay_context
from ocular_skill.tree.behaviour_tree import LeanBehaviourTree


def stubbed_tree() -> py_trees.behaviour.Behaviour:
    """The default tree with every ocular behaviour's step() a stub (module docstring)."""
    root = make_tree(None, replay_context())
    for node in root.iterate():
        if isinstance(node, OcularBehaviour):
            node.step = _stub(Status.FAILURE if node.name == "LearningCycle" else Status.SUCCESS)  # type: ignore[method-assign]
            node.is_set_up = True
    return root


def _stub(status: Status) -> Callable[[], Status]:
    def step() -> Status:
        return status

    return step


def evict(scratch: np.ndarray, objects: list[dict[str, object]]) -> None:
    """Work touching several MB of memory and a few thousand Python objects, between two cold ticks."""
    scratch.sum()
    np.sort(scratch[: len(scratch) // 5])
    sorted(objects, key=lambda d: str(d["b"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=20000, help="hot ticks per round (default 20000)")
    parser.add_argument("--rounds", type=int, default=5, help="hot rounds, the best is reported (default 5)")
    parser.add_argument("--cold", type=int, default=2000, help="cold ticks of each way (default 2000)")
    args = parser.parse_args(argv)
    root = stubbed_tree()
    tree = py_trees.trees.BehaviourTree(root)

    def generators() -> None:
        for _ in root.tick():
            pass

    ways: dict[str, Callable[[], None]] = {"BehaviourTree.tick": tree.tick, "root.tick() generators": generators,
                                           "root.tick_once()": root.tick_once,
                                           "LeanBehaviourTree.tick": LeanBehaviourTree(root).tick}
    scratch = np.random.default_rng(0).random(1 << 20)
    objects: list[dict[str, object]] = [{"a": i, "b": str(i)} for i in range(20000)]
    print(f"default tree, behaviours stubbed; us per tick (hot: best of {args.rounds} x {args.ticks}; "
          f"cold: median of {args.cold}, caches evicted before each, the ways in turn)")
    hot = {}
    for name, tick in ways.items():
        for _ in range(1000):
            tick()
        hot[name] = min(_timed(tick, args.ticks) for _ in range(args.rounds))
    cold: dict[str, list[float]] = {name: [] for name in ways}
    for _ in range(args.cold):
        for name, tick in ways.items():
            evict(scratch, objects)
            cold[name].append(_timed(tick, 1))
    for name in ways:
        print(f"  {name:<24} hot {hot[name]:6.1f}   cold {statistics.median(cold[name]):6.1f}")
    return 0


def _timed(tick: Callable[[], None], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        tick()
    return (time.perf_counter() - t0) / n * 1e6


if __name__ == "__main__":
    raise SystemExit(main())
