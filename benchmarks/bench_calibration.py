"""What the store calibration costs after a learning commit, inline and in the background worker (issue 12).

For each store size: a synthetic store (``ocular_skill.evaluation.speed_store.build_pool``, reused from ``--pool``),
then a fresh recogniser refreshes over it

- inline (``vote.calibration_background: false``): the CPU seconds ``StoreIndex.refresh`` takes with the
  calibration, and without it (the index alone);
- background (the tree's default), for the commit of one more object into the store: the CPU this process spends
  in ``refresh`` (the commit tick's share: the incremental index update and the request), the CPU this process
  spends from then until the worker's answer lands (all its threads: the request's pickling on the thread that
  talks to the worker holds the GIL the tick needs; the next ticks pay it), the wall seconds until the answer
  lands, the worker's CPU seconds and its peak RSS. The extra object is deleted afterwards.

Run on one core so the worker competes with this process as it would with the tick:
``taskset -c 0 .venv/bin/python benchmarks/bench_calibration.py --objects 10,100``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

from ocular_skill.config import OcularConfig
from ocular_skill.evaluation.speed_store import build_pool, synthetic_model
from ocular_skill.perception.calibration_worker import CalibrationWorker
from ocular_skill.perception.store_index import StoreIndex
from ocular_skill.store import ObjectStore


def _worker_stats(pid: int) -> tuple[float, float]:
    """(CPU seconds, peak RSS MB) of process ``pid`` from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    hwm = next(line for line in Path(f"/proc/{pid}/status").read_text().splitlines() if line.startswith("VmHWM"))
    return cpu, int(hwm.split()[1]) / 1024


def measure(store: ObjectStore, config: OcularConfig, views: int) -> dict[str, float]:
    """The figures of one store (module docstring)."""
    inline_cfg = dataclasses.replace(config, vote=dataclasses.replace(config.vote, calibration_background=False))
    off = dataclasses.replace(config, vote=dataclasses.replace(config.vote, calibration_folds=0))
    t = time.process_time()
    StoreIndex(off).refresh(store)
    index_cpu = time.process_time() - t
    t = time.process_time()
    inline = StoreIndex(inline_cfg)
    inline.refresh(store)
    inline_cpu = time.process_time() - t

    worker = CalibrationWorker()
    extra = synthetic_model(10_000, views, config, "bench_extra")
    try:
        index = StoreIndex(config, worker=worker)
        index.refresh(store)
        index.settle(3600)
        index.refresh(store)
        assert index.calibration == inline.calibration, "the worker's calibration differs from the inline one"
        store.commit(extra)  # what a learning cycle does; the next tick's refresh follows it
        cpu0 = _worker_stats(worker.pid)[0] if worker.pid else 0.0
        t_cpu, t_wall = time.process_time(), time.monotonic()
        index.refresh(store)
        tick_cpu = time.process_time() - t_cpu
        index.settle(3600)
        wall = time.monotonic() - t_wall
        parent_cpu = time.process_time() - t_cpu
        index.refresh(store)
        assert index.calibration_error is None and index.calibration_serial == 2, "no calibration after the commit"
        cpu1, rss = _worker_stats(worker.pid) if worker.pid else (0.0, 0.0)
    finally:
        worker.close()
        if "bench_extra" in store.names():
            store.delete("bench_extra")
    return {"index_cpu_s": index_cpu, "inline_cpu_s": inline_cpu, "tick_cpu_s": tick_cpu,
            "parent_cpu_s": parent_cpu, "answer_wall_s": wall,
            "worker_cpu_s": cpu1 - cpu0, "worker_peak_rss_mb": rss, "held_out": inline.calibration.n_held_out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="10,100", help="comma-separated store sizes (default 10,100)")
    parser.add_argument("--views", type=int, default=10, help="views per object (default 10)")
    parser.add_argument("--pool", type=Path, default=Path("/tmp/ocular-bench-calibration"),
                        help="where the synthetic stores are built and kept between runs")
    args = parser.parse_args()
    config = OcularConfig()
    print(f"{'objects':>7} {'held-out':>8} {'index CPU s':>11} {'inline CPU s':>12} {'commit tick CPU s':>17} "
          f"{'until answer CPU s':>18} {'answer wall s':>13} {'worker CPU s':>12} {'worker RSS MB':>13}")
    for n in (int(x) for x in args.objects.split(",")):
        directory = args.pool / f"{n}x{args.views}"
        build_pool(directory, n, args.views, config)
        store = ObjectStore(directory)
        store.load_all()
        f = measure(store, config, args.views)
        print(f"{n:>7} {f['held_out']:>8} {f['index_cpu_s']:>11.3f} {f['inline_cpu_s']:>12.3f} "
              f"{f['tick_cpu_s']:>17.3f} {f['parent_cpu_s']:>18.3f} {f['answer_wall_s']:>13.2f} "
              f"{f['worker_cpu_s']:>12.2f} {f['worker_peak_rss_mb']:>13.0f}", flush=True)


if __name__ == "__main__":
    main()
