"""Benchmark the built-in synthetic session: generation and per-frame rendering time of the default session.

Target: <= 10 ms per 640x480 frame (so `ocular demo` can generate and replay it within ~2 minutes on 2 cores).
Run: .venv/bin/python benchmarks/bench_synth.py [--objects 3] [--views 5] [--seed 0] [--every 1]
Prints wall-clock and CPU ms/frame (mean, median, p95, max) and the total; CPU time is the fairer figure on a
machine shared with other work.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ocular_skill.sim.session import generate_session


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=3)
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=int, default=1, help="render only every n-th frame (quick look)")
    args = ap.parse_args(argv)

    t0, c0 = time.perf_counter(), time.process_time()
    script = generate_session(objects=args.objects, views=args.views, seed=args.seed)
    first = script.frame(0)  # includes the one-off room render and noise fields
    setup_wall, setup_cpu = time.perf_counter() - t0, time.process_time() - c0
    h, w = first.frame.depth.shape
    print(f"session: {script.n_frames} frames, {script.duration:.1f} s at {script.fps:g} fps, {w}x{h}, "
          f"objects {', '.join(script.object_names)}")
    print(
        f"setup (timeline + room + noise fields + frame 0): {setup_wall * 1e3:.0f} ms wall, "
        f"{setup_cpu * 1e3:.0f} ms CPU"
    )

    walls, cpus = [], []
    t_all, c_all = time.perf_counter(), time.process_time()
    if args.every == 1:
        it = script.frames()
        for _ in range(script.n_frames):
            t, c = time.perf_counter(), time.process_time()
            next(it)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
    else:
        for i in range(0, script.n_frames, args.every):
            t, c = time.perf_counter(), time.process_time()
            script.frame(i)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
    total_wall, total_cpu = time.perf_counter() - t_all, time.process_time() - c_all

    def stats(xs: list[float]) -> str:
        ms = sorted(x * 1e3 for x in xs)
        p95 = ms[min(len(ms) - 1, int(0.95 * len(ms)))]
        return f"mean {statistics.fmean(ms):.2f}  median {statistics.median(ms):.2f}  p95 {p95:.2f}  max {ms[-1]:.2f}"

    print(f"frames rendered: {len(walls)}")
    print(f"ms/frame wall: {stats(walls)}")
    print(f"ms/frame CPU:  {stats(cpus)}")
    budget = 0.010 * len(walls)
    print(f"total: {total_wall:.1f} s wall, {total_cpu:.1f} s CPU (target <= {budget:.1f} s at 10 ms/frame)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
