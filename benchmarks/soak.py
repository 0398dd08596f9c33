"""Soak: the whole skill ticked for a long time, learning and recognising in turn; resident memory sampled.

A person keeps teaching and showing three textured objects (``obj_0`` .. ``obj_2``, named through
``pending_label``, so every learning cycle replaces an existing object and the store stays at three): per
7-second round (30 Hz, manual clock) 2 s showing an object near the body (recognise), 3 s with the arm stretched
(learn 3 views 0.5 s apart, then commit), 2 s showing another object near the body. Frames are a few pre-rendered
640x480 scenes (tests/robust_scene.py: a textured card in the hand before a wall) re-stamped each tick, so the
run measures the skill, not a renderer. RSS (``/proc/self/statm``) is sampled every ``--sample`` ticks.

Memory is judged after a warm-up (the first ``--warmup`` share of the ticks: allocator arenas, OpenCV / Open3D
buffers and the store's three objects settle): the Theil-Sen slope of RSS over the remaining ticks (robust to a
few outliers) and the growth from the first to the last quarter of those samples (medians).

    .venv/bin/python benchmarks/soak.py [--ticks 100000] [--sample 500] [--warmup 0.2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Access

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ocular_skill import create_subtree
from ocular_skill.clock import ManualClock
from ocular_skill.config import LearningConfig, OcularConfig
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from ocular_skill.types import CameraIntrinsics, RGBDFrame
from tests.robust_scene import K, person, scene

RATE = 30.0
ROUND = 7.0  # seconds: recognise 2 s, learn 3 s, recognise 2 s
NAMES = ("obj_0", "obj_1", "obj_2")
LEARN_REACH, RECOGNISE_REACH = 0.7, 0.25
_PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes() -> int:
    """Resident set size of this process (Linux /proc)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * _PAGE


@dataclass
class SoakResult:
    """What a soak measured: ticks, RSS samples (tick index, bytes), tick times (s), events by kind."""

    ticks: int
    wall: float
    samples: list[tuple[int, int]] = field(default_factory=list)
    tick_seconds: list[float] = field(default_factory=list)
    events: dict[str, int] = field(default_factory=dict)
    objects: int = 0

    def after_warmup(self, warmup: float) -> list[tuple[int, int]]:
        start = self.ticks * warmup
        return [(i, r) for i, r in self.samples if i >= start]

    def slope_bytes_per_tick(self, warmup: float) -> float:
        """Theil-Sen slope of RSS against the tick index, after the warm-up."""
        pts = self.after_warmup(warmup)
        slopes = [(r2 - r1) / (i2 - i1) for k, (i1, r1) in enumerate(pts) for i2, r2 in pts[k + 1:] if i2 != i1]
        return float(statistics.median(slopes)) if slopes else 0.0

    def quarter_growth(self, warmup: float) -> int:
        """Median RSS of the last quarter of the samples after the warm-up minus that of the first quarter."""
        rss = [r for _, r in self.after_warmup(warmup)]
        q = max(1, len(rss) // 4)
        return int(statistics.median(rss[-q:]) - statistics.median(rss[:q]))


class _Frames:
    """Pre-rendered frames per (object, reach), a few noise variants each, handed out re-stamped."""

    def __init__(self, k: CameraIntrinsics, variants: int = 3) -> None:
        self.frames: dict[tuple[int, float], list[RGBDFrame]] = {}
        for obj in range(len(NAMES)):
            for reach in (LEARN_REACH, RECOGNISE_REACH):
                hand = person(reach, 0.0).joints["right_hand"]
                self.frames[obj, reach] = [scene(hand, 0.0, seed=obj + 1, noise=1 + v + 10 * obj, k=k)
                                           for v in range(variants)]

    def get(self, obj: int, reach: float, i: int, t: float) -> RGBDFrame:
        base = self.frames[obj, reach][i % len(self.frames[obj, reach])]
        return RGBDFrame(base.color, base.depth, base.intrinsics, t)


def camera(width: int) -> CameraIntrinsics:
    """The Kinect-like camera of the scenes, scaled to ``width`` pixels (640: as shipped)."""
    s = width / K.width
    return CameraIntrinsics(K.fx * s, K.fy * s, (K.width * s - 1) / 2, (K.height * s - 1) / 2, round(K.width * s),
                            round(K.height * s))


def run_soak(ticks: int, *, sample: int = 500, width: int = 640, store_dir: str | Path | None = None,
             progress: bool = False, on_tick: Callable[[int], None] | None = None) -> SoakResult:
    """Tick the skill ``ticks`` times through rounds of recognise / learn / recognise (see the module doc).

    ``width`` scales the camera (320: a quarter of the pixels, for a quick run); ``on_tick(i)`` is called after
    every tick (the suite's test injects a leak through it to show that the measure sees one)."""
    frames = _Frames(camera(width))
    with tempfile.TemporaryDirectory(prefix="ocular-soak-") as tmp:
        store = ObjectStore(store_dir if store_dir is not None else Path(tmp) / "objects")
        config = OcularConfig(learning=LearningConfig(views=3, view_interval=0.5, timeout=10.0))
        clock, source = ManualClock(), LatestFrameSource()
        root = create_subtree(config=config, store=store, clock=clock, source=source)
        py_trees.trees.setup(root)
        labeller = py_trees.blackboard.Client(name="soak", namespace="/ocular")
        labeller.register_key("pending_label", access=Access.WRITE)
        result = SoakResult(ticks=ticks, wall=0.0)
        counts: dict[str, int] = {}
        per_round = round(ROUND * RATE)
        t0 = time.perf_counter()
        for i in range(ticks):
            t = i / RATE
            clock.set(t)
            k, phase = divmod(i, per_round)
            seconds = phase / RATE
            if seconds < 2.0:
                obj, reach = k % len(NAMES), RECOGNISE_REACH
            elif seconds < 5.0:
                obj, reach = (k + 1) % len(NAMES), LEARN_REACH
            else:
                obj, reach = (k + 2) % len(NAMES), RECOGNISE_REACH
            if phase == 0:
                labeller.set("pending_label", NAMES[(k + 1) % len(NAMES)])  # the object this round teaches
            source.set(frames.get(obj, reach, i, t), person(reach, t))
            start = time.perf_counter()
            root.tick_once()
            result.tick_seconds.append(time.perf_counter() - start)
            if on_tick is not None:
                on_tick(i)
            events = root.ocular_context.events
            while events:
                kind = str(getattr(events.popleft(), "kind", "?"))
                counts[kind] = counts.get(kind, 0) + 1
            if i % sample == 0 or i == ticks - 1:
                result.samples.append((i, rss_bytes()))
                if progress:
                    print(f"  tick {i:>7}  rss {result.samples[-1][1] / 2**20:7.1f} MB  "
                          f"{i / max(time.perf_counter() - t0, 1e-9):5.1f} ticks/s", file=sys.stderr)
        result.wall = time.perf_counter() - t0
        result.events = {k.split(".")[-1].lower(): n for k, n in counts.items()}
        result.objects = len(store)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=100_000)
    parser.add_argument("--sample", type=int, default=500, help="ticks between RSS samples")
    parser.add_argument("--warmup", type=float, default=0.2, help="share of the ticks before memory is judged")
    parser.add_argument("--width", type=int, default=640, help="camera width in pixels (height 3/4 of it)")
    parser.add_argument("--progress", action="store_true", help="print RSS and speed at every sample")
    args = parser.parse_args()
    r = run_soak(args.ticks, sample=args.sample, width=args.width, progress=args.progress)
    rss = np.array([b for _, b in r.samples]) / 2**20
    after = np.array([b for _, b in r.after_warmup(args.warmup)]) / 2**20
    ms = np.array(r.tick_seconds) * 1000
    print(f"ticks            {r.ticks} ({r.ticks / RATE / 3600:.2f} h of 30 Hz input, {args.width} px wide) in "
          f"{r.wall:.0f} s wall")
    print(f"tick             mean {ms.mean():.1f} ms, p50 {np.percentile(ms, 50):.1f}, "
          f"p95 {np.percentile(ms, 95):.1f}, p99.9 {np.percentile(ms, 99.9):.1f}, max {ms.max():.1f}")
    first, last = ms[: len(ms) // 10], ms[-len(ms) // 10:]
    print(f"tick drift       first tenth mean {first.mean():.1f} ms, last tenth {last.mean():.1f} ms")
    print(f"rss              start {rss[0]:.1f} MB, min {rss.min():.1f}, max {rss.max():.1f}, end {rss[-1]:.1f}")
    print(f"after warm-up    {after.min():.1f}-{after.max():.1f} MB; slope "
          f"{r.slope_bytes_per_tick(args.warmup) * 1000 / 2**20:+.3f} MB per 1000 ticks; first->last quarter "
          f"{r.quarter_growth(args.warmup) / 2**20:+.1f} MB")
    print(f"events           {dict(sorted(r.events.items()))}")
    print(f"store            {r.objects} objects at the end")


if __name__ == "__main__":
    main()
