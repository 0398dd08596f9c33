"""Tick time of the default tree (trees/ocular.yaml) on the built-in synthetic session at 640x480, 30 Hz.

The session (ocular_skill.sim.session) teaches the objects with a stretched arm and then shows them again near
the body, so one run covers both modes. Frames are rendered before the clock starts: only ``root.tick_once()``
is timed. Ticks are grouped by what the tree did: ``learn`` (a learning cycle was capturing: ROI + 2D + rate-
limited 3D descriptors, plus a view and the commit now and then), ``recognise`` (recognition held: descriptors
and matching against the learned objects, vote, publish) and ``idle`` (no gesture held). The 30 Hz budget is
33.3 ms per tick.

    .venv/bin/python benchmarks/bench_tick.py [--objects 3] [--views 5] [--seed 0] [--frames N]

A second table breaks the recognise and learn ticks down by behaviour (mean ms per tick of that mode, p95 of
the behaviour's own time), which says where the budget goes.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import py_trees

from ocular_skill.behaviours.base import OcularBehaviour, OcularContext
from ocular_skill.clock import ManualClock
from ocular_skill.config import LearningConfig, OcularConfig
from ocular_skill.events import EventKind
from ocular_skill.sim.session import generate_session
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from ocular_skill.tree.loader import load_tree

TREE = Path(__file__).resolve().parent.parent / "trees" / "ocular.yaml"
BUDGET_MS = 1000.0 / 30.0


def time_steps(root, spent: dict[str, float]) -> None:
    """Wrap every ocular behaviour's ``step`` to add its wall time (ms) to ``spent[name]`` for this tick."""
    for node in root.iterate():
        if isinstance(node, OcularBehaviour):
            step = node.step

            def timed(step=step, name=node.name):
                t0 = time.perf_counter()
                try:
                    return step()
                finally:
                    spent[name] += (time.perf_counter() - t0) * 1000.0

            node.step = timed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", type=int, default=3, help="objects in the session (default 3)")
    ap.add_argument("--views", type=int, default=5, help="views per learned object (default 5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=None, help="stop after this many frames (default: all)")
    args = ap.parse_args(argv)

    session = generate_session(objects=args.objects, views=args.views, seed=args.seed)
    k = session.intrinsics
    n = session.n_frames if args.frames is None else min(args.frames, session.n_frames)
    config = OcularConfig(learning=LearningConfig(views=args.views, view_interval=session.view_interval))
    times: dict[str, list[float]] = {"learn": [], "recognise": [], "idle": []}
    by_node: dict[str, dict[str, list[float]]] = {mode: defaultdict(list) for mode in times}
    spent: dict[str, float] = defaultdict(float)
    render_s = 0.0
    with tempfile.TemporaryDirectory(prefix="bench-tick-") as store_dir:
        context = OcularContext(config=config, clock=ManualClock(), store=ObjectStore(store_dir),
                                source=LatestFrameSource())
        root = load_tree(TREE, context)
        t0 = time.perf_counter()
        py_trees.trees.setup(root)
        setup_s = time.perf_counter() - t0
        learning = next(node for node in root.iterate() if node.name == "LearningCycle")
        gesture = next(node for node in root.iterate() if node.name == "Gesture")
        names = [node.name for node in root.iterate() if isinstance(node, OcularBehaviour)]
        time_steps(root, spent)
        for i in range(n):
            r0 = time.perf_counter()
            item = session.frame(i)
            render_s += time.perf_counter() - r0
            context.clock.set(item.frame.stamp)
            context.source.set(item.frame, item.skeleton)
            spent.clear()
            t0 = time.perf_counter()
            root.tick_once()
            dt = (time.perf_counter() - t0) * 1000.0
            held = getattr(gesture.blackboard.get("gesture") if gesture.blackboard.exists("gesture") else None,
                           "held", "none")
            if learning.core.capturing or learning.status.name == "SUCCESS":
                mode = "learn"
            elif held == "recognise":
                mode = "recognise"
            else:
                mode = "idle"
            times[mode].append(dt)
            for name in names:
                by_node[mode][name].append(spent.get(name, 0.0))
        answers = [d["name"] for _, kind, d in context.events if kind == EventKind.ANSWER]
        learned = [d["name"] for _, kind, d in context.events if kind == EventKind.LEARN_FINISHED]

    print(f"bench_tick: trees/ocular.yaml on the synthetic session, {k.width}x{k.height} @ 30 Hz, "
          f"{args.objects} objects x {args.views} views, {n} frames")
    print(f"setup {setup_s * 1000:.0f} ms; rendering (not timed) {render_s / n * 1000:.1f} ms/frame; "
          f"learned {learned}; {len(answers)} answers published")
    print(f"{'mode':<10}{'ticks':>7}{'mean ms':>10}{'p95 ms':>9}{'max ms':>9}{'> 33 ms':>9}")
    for mode, values in times.items():
        if not values:
            print(f"{mode:<10}{0:>7}")
            continue
        a = np.asarray(values)
        over = int((a > BUDGET_MS).sum())
        print(f"{mode:<10}{a.size:>7}{a.mean():>10.2f}{np.percentile(a, 95):>9.2f}{a.max():>9.2f}{over:>9}")
    all_ticks = [v for values in times.values() for v in values]
    print(f"{'all':<10}{len(all_ticks):>7}{statistics.fmean(all_ticks):>10.2f}"
          f"{np.percentile(all_ticks, 95):>9.2f}{max(all_ticks):>9.2f}")
    print()
    print("per behaviour, ms per tick (mean / p95 / max):")
    print(f"{'behaviour':<16}" + "".join(f"{mode:>24}" for mode in ("learn", "recognise")))
    for name in names:
        cells = []
        for mode in ("learn", "recognise"):
            a = np.asarray(by_node[mode][name] or [0.0])
            cells.append(f"{a.mean():8.2f}{np.percentile(a, 95):8.2f}{a.max():8.2f}")
        print(f"{name:<16}" + "".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
