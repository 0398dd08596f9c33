"""``ocular bench speed``: where the 30 Hz budget goes, per tick and per stage, at 10 to hundreds of objects.

One run per ``--objects`` value, each in a fresh process (so peak RSS is that scale's own): the built-in synthetic
session (:mod:`ocular_skill.sim.session`, at most 8 catalogue objects learned live with ``views`` views each) is
replayed through the default tree with :class:`~ocular_skill.replay.driver.Replayer`, exactly as ``ocular demo``
replays it, into a store that already holds ``objects - 8`` synthetic objects (random boxes, cans and balls with
procedural textures, rendered alone in front of the room at ``views`` turns and described by the real pipeline;
:func:`synthetic_views`). Rendering happens outside the timed region; only ``root.tick_once()`` is a tick.

Timing: ``timer="wall"`` (``time.perf_counter``) or ``"cpu"`` (``time.process_time``, all threads of the process:
on a machine shared with other work it leaves out the time the process waited for the core). Run it under
``taskset -c 0`` so OpenCV, Open3D and numpy use one core, as the budget assumes.

What is measured (see :class:`ScaleResult`):

- ticks: p50 / p95 / max of ``root.tick_once()`` (every tick, timed and bare: below), overall and per mode
  (``learn``: a learning cycle captured or committed; ``recognise``: the held gesture is recognise; ``idle``:
  anything else), and ticks over 33.3 ms.
- stages: the pure functions the behaviours call, each timed where it is called (:data:`STAGES`): p50 / p95 / max
  over the ticks in which the stage ran. ``intake`` is the source's ``latest()``, the CRC of the frame's pixels
  that tells a frozen camera (:func:`~ocular_skill.sources.frame_fingerprint`) and the choice of the frame's
  skeleton (:meth:`~ocular_skill.sources.SkeletonSelector.select`; ``depth_skeleton`` is the depth finder it may
  call); ``index`` is the rebuild of the per-cue indexes after a store change; ``sightings`` the learning cycle's
  description of one synthetic sighting of a learned view's crop (one a tick, between views and after the last).
- per behaviour: the time inside each behaviour's ``step()``, and its glue: that time outside the stage
  functions it called (what the tree overhead holds besides py_trees' own per-tick work outside ``step()``).
- predictions per second per cue: new per-frame predictions per cue over the recognise ticks, at the session's
  30 Hz.
- the floor, per recognise tick, re-run on the tick's own inputs right after it (not inside the timed tick):
  raw OpenCV ORB (``detectAndCompute`` on the same grey crop and mask), the configured matchers' search on the
  same descriptors (``OrbIndex.search`` / ``ShapeIndex.search``, no scoring or decision) and Open3D normals +
  FPFH on the same points. ``tick_to_floor_ratio`` = sum of recognise ticks / sum of their floors.
- ``tree_overhead_ratio``: 1 - (time in the stage functions) / (tick time), over the timed ticks: what py_trees, the
  blackboard and the behaviours' own glue cost on top of the work called directly. The timing wrappers are part of
  that tick time too: ``probe_share`` is their own cost (wrapped calls x the CPU time one wrapper with its two timer
  reads adds to a no-op, measured at the start of the run) over the tick time, so ``tree_overhead_ratio -
  probe_share`` is about what the tree costs without the measurement: a little under it, since part of a
  wrapper's cost falls between its two timer reads and so counts as stage time, while ``tree_overhead_ratio``
  itself is over it. With ``timer="cpu"`` a timer read is a system call (about 1.1 us here, a wrapped call about
  3 us, about 27 wrapped calls a recognise tick); ``timer="wall"`` reads cost about 0.1 us.
- ``sampled_overhead_ratio``: the same share measured without the wrappers (they cost more in a real tick than
  ``probe_share`` says): every other block of 30 ticks outside learning runs bare, wrappers off, sampled by a
  statistical profiler (:mod:`~ocular_skill.evaluation.speed_sampler`); ``sampled_overhead`` gives the bare ticks
  and the samples by kind (``stage``; ``core``: in the core's functions a ``step()`` calls besides its stages, work
  too; ``glue``: in a behaviour's ``step()`` outside those; ``tree``: outside ``step()``). The stage, behaviour,
  floor and commit figures and ``tree_overhead_ratio`` come from the timed ticks only; a bare tick holds the
  profiler's few us a sample instead of the wrappers' cost.
- ``outside_update_ratio``: py_trees' machinery and the lean nodes' alone, exactly: every other bare block runs
  without the profiler, the wall time inside each behaviour's ``update()`` measured against the tick's
  (:class:`~ocular_skill.evaluation.speed_sampler.UpdateTimer`); ``outside_update`` gives those ``ticks``, their
  ``seconds`` and ``in_update_s``. The sampled ``tree`` share files part of this time elsewhere (see there).
  ``release_ratio``: of those ticks, freeing the values the behaviours' writes overwrite (the previous tick's frame,
  ROI, features: work a direct pipeline does too, filed as glue by the sampler, or as tree where a failing tick's
  outputs are cleared after its ``step()``; ``outside_update`` has its
  ``release_s``). ``overhead_by_mode``: the three ratios per mode of the bare ticks, with the samples the sampled one
  rests on (:class:`ModeSplit`; a learn tick is bare only where learning began in it).
- ``commit_ms``: the slowest learning commit (``store.commit``, an fsync'd file write) plus the index rebuild it
  causes on the next recognition tick. ``decision_latency_s``: the evaluation's mean latency from the start of a
  recognise interval to the first correct published answer (session time, as ``ocular demo`` reports it).
- ``slowest_ticks``: the :data:`SLOWEST_KEPT` slowest ticks and every tick over budget, each with its mode, the
  process's user and system CPU time, minor page faults and involuntary context switches during it
  (``getrusage``, read just outside the timed region), the time in Python's cycle collector during it
  (``gc.callbacks``) and its three costliest stages: tells the product's own slow ticks (one costly stage, a
  collection) from the machine's (unrelated stages all several times their p95, as on this shared machine, or
  system time and faults).
  ``steal_ms``: the hypervisor's steal time on the cores the run is pinned to, over the whole run
  (``/proc/stat``; None where it is not readable).
- ``peak_rss_mb``: the skill's peak resident memory: the peak of the process that ticks the tree (``VmHWM``,
  store building included) plus the calibration worker's own peak (the child reports it with each answer), an
  upper bound of the two together; ``peak_rss_parts_mb`` gives both. The session's frames are rendered in a
  camera process of their own (:mod:`~ocular_skill.evaluation.speed_camera`), as a robot's come from its camera
  driver: the renderer's memory is not the skill's.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import resource
import shutil
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.allocator import peak_rss_mb
from ocular_skill.config import OcularConfig
from ocular_skill.evaluation.speed_camera import SessionCamera
from ocular_skill.evaluation.speed_probe import CollectorTime, Probe, instrumented, timer_clock
from ocular_skill.evaluation.speed_sampler import BareBlocks, ModeSplit, TickSampler, UpdateTimer, sampled_overhead
from ocular_skill.evaluation.speed_store import build_pool
from ocular_skill.evaluation.speed_store import synthetic_views as synthetic_views
from ocular_skill.vocabulary import CUES

BUDGET_MS = 1000.0 / 30.0
"""One tick at 30 Hz."""

FPS = 30.0
"""The synthetic session's frame rate."""

SESSION_OBJECTS = 8
"""Catalogue objects the synthetic session can teach live; more objects come pre-built into the store."""

STAGES = ("intake", "depth_skeleton", "gesture", "roi_3d", "roi_2d", "orb", "colour", "descriptors_3d", "match_2d",
          "match_3d", "vote", "publish", "index", "sightings", "commit")
"""Stage names of the table and of ``stages_ms``, in tick order."""

MODES = ("learn", "recognise", "idle")

SLOWEST_KEPT = 5
"""Slowest ticks :class:`ScaleResult` keeps with their diagnosis, besides every tick over budget."""


def _usage() -> tuple[float, float, int, int]:
    """The process's user and system CPU time (ms), minor page faults and involuntary context switches so far."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime * 1000.0, ru.ru_stime * 1000.0, ru.ru_minflt, ru.ru_nivcsw


def steal_ms() -> float | None:
    """The hypervisor's steal time so far on the cores this process may run on (``/proc/stat``, in ms), None
    where the file or the affinity is not readable."""
    try:
        cores = os.sched_getaffinity(0)
        ticks = 0
        with open("/proc/stat") as stat:
            for line in stat:
                name, *fields = line.split()
                if name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cores:
                    ticks += int(fields[7])
        return ticks * 1000.0 / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return None



class _Floor:
    """The floor of one tick: the raw library calls on the tick's own inputs (see the module docstring)."""

    def __init__(self, config: OcularConfig, timer: str) -> None:
        import cv2

        from ocular_skill.perception.features2d import _orb
        from ocular_skill.perception.open3d_light import open3d as o3d

        self.cv2, self.o3d, self.config = cv2, o3d, config
        self.orb = _orb(config.orb)
        self.now = timer_clock(timer)

    def _time(self, fn: Callable[[], Any]) -> float:
        t0 = self.now()
        fn()
        return (self.now() - t0) * 1000.0

    def measure(self, captured: dict[str, Any]) -> dict[str, float]:
        """Milliseconds of each raw call whose input this tick captured."""
        out: dict[str, float] = {}
        cv2, o3d = self.cv2, self.o3d
        if "orb" in captured:
            crop, mask = captured["orb"][0], captured["orb"][1]
            if crop.size and (mask is None or mask.any()):
                out["orb"] = self._time(lambda: self.orb.detectAndCompute(cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY),
                                                                          mask))
        if "match_2d" in captured:
            index, f2d = captured["match_2d"]
            q = f2d.orb.descriptors if hasattr(f2d, "orb") else f2d
            out["orb_search"] = self._time(lambda: index.orb_index.search(q))
        if "descriptors_3d" in captured:
            points = np.asarray(captured["descriptors_3d"][0], np.float64)
            s = self.config.shape
            if len(points) >= 10:
                def fpfh() -> None:
                    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
                    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=s.normal_radius,
                                                                              max_nn=s.max_neighbours))
                    o3d.pipelines.registration.compute_fpfh_feature(
                        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=s.feature_radius, max_nn=s.max_neighbours))

                out["fpfh"] = self._time(fpfh)
        if "match_3d" in captured:
            index, f3d = captured["match_3d"]
            out["shape_search"] = self._time(lambda: index.shape_index.search(f3d.shape))
        return out


# ---------------------------------------------------------------------------------------------------- results
def _stats(values: Sequence[float]) -> dict[str, float]:
    """p50 / p95 / max (0 for no values)."""
    if not len(values):
        return {"p50": 0.0, "p95": 0.0, "max": 0.0}
    a = np.asarray(values, np.float64)
    return {"p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


@dataclass
class ScaleResult:
    """The figures of one run at one store size (``to_dict`` is what ``--json`` holds per scale)."""

    objects: int
    views: int
    frames: int
    timer: str
    ticks: dict[str, list[float]] = field(default_factory=dict)  # mode -> tick ms
    stages: dict[str, list[float]] = field(default_factory=dict)  # stage -> ms in the ticks it ran
    behaviours: dict[str, dict[str, list[float]]] = field(default_factory=dict)  # mode -> behaviour -> ms per tick
    predictions: dict[str, int] = field(default_factory=dict)
    recognise_ticks: int = 0
    floor_parts: dict[str, list[float]] = field(default_factory=dict)
    floor_ticks: list[float] = field(default_factory=list)
    floored_ticks: list[float] = field(default_factory=list)
    direct_ms: float = 0.0
    steps_ms: float = 0.0
    glue_ms: dict[str, float] = field(default_factory=dict)  # behaviour -> time in step() outside the stages
    probe_ms: float = 0.0  # the timing wrappers' own cost inside the ticks (wrapped calls x wrapper_cost_ms)
    tick_ms_total: float = 0.0  # of the timed ticks (not the bare ones)
    bare_ticks: int = 0  # ticks run without the timing wrappers (speed_sampler), sampled_ticks of them sampled
    sampled_ticks: int = 0
    sampled: dict[str, int] = field(default_factory=dict)  # their profiler's samples by kind (speed_sampler.KINDS)
    sampled_s: dict[str, float] = field(default_factory=dict)  # the bare time those samples stand for, by kind
    exact: dict[str, float] = field(default_factory=dict)  # the exact bare ticks: ticks, seconds, in_update_s
    by_mode: dict[str, dict[str, float | None]] = field(default_factory=dict)  # ModeSplit.ratios()
    commits_ms: list[float] = field(default_factory=list)
    match_ticks: list[float] = field(default_factory=list)
    decision_latency_s: float | None = None
    slowest: list[dict[str, Any]] = field(default_factory=list)  # see SLOWEST_KEPT, slowest first
    steal_ms: float | None = None
    fused_macro_f1: float | None = None
    cue_macro_f1: dict[str, float | None] = field(default_factory=dict)
    peak_rss_mb: float = 0.0  # the tree's process
    worker_peak_rss_mb: float | None = None  # the calibration worker's child (None: it never answered)
    setup_s: float = 0.0
    store_objects: int = 0
    store_descriptors: dict[str, int] = field(default_factory=dict)
    answers: int = 0

    @property
    def all_ticks(self) -> list[float]:
        return [t for mode in MODES for t in self.ticks.get(mode, [])]

    def summary(self) -> dict[str, Any]:
        """The issue's JSON figures for this scale."""
        ticks = self.all_ticks
        floor_total = sum(self.floor_ticks)
        return {
            "tick_ms": _stats(ticks),
            "over_budget": int(sum(t > BUDGET_MS for t in ticks)),
            "stages_ms": {s: {k: v for k, v in _stats(self.stages.get(s, [])).items() if k != "max"}
                          for s in STAGES},
            "predictions_per_s": {c: self.predictions.get(c, 0) / (self.recognise_ticks / FPS)
                                  if self.recognise_ticks else 0.0 for c in CUES},
            "floor_ms": {**{k: statistics.median(v) for k, v in sorted(self.floor_parts.items()) if v},
                         "tick": statistics.median(self.floor_ticks) if self.floor_ticks else 0.0},
            "tick_to_floor_ratio": sum(self.floored_ticks) / floor_total if floor_total > 0 else None,
            "tree_overhead_ratio": 1.0 - self.direct_ms / self.tick_ms_total if self.tick_ms_total > 0 else None,
            "probe_share": self.probe_ms / self.tick_ms_total if self.tick_ms_total > 0 else None,
            "sampled_overhead_ratio": sampled_overhead(self.sampled_s),
            "sampled_overhead": {"bare_ticks": self.sampled_ticks, "samples": self.sampled, "seconds": self.sampled_s},
            "outside_update_ratio": (1.0 - self.exact["in_update_s"] / self.exact["seconds"]
                                     if self.exact.get("seconds") else None), "outside_update": self.exact,
            "release_ratio": self.exact["release_s"] / self.exact["seconds"] if self.exact.get("seconds") else None,
            "overhead_by_mode": self.by_mode,
            "peak_rss_mb": self.peak_rss_mb + (self.worker_peak_rss_mb or 0.0),
            "peak_rss_parts_mb": {"tree_process": self.peak_rss_mb, "calibration_worker": self.worker_peak_rss_mb},
            "commit_ms": max(self.commits_ms) if self.commits_ms else None,
            "decision_latency_s": self.decision_latency_s,
            "slowest_ticks": self.slowest,
            "steal_ms": self.steal_ms,
        }

    def scale_row(self) -> dict[str, Any]:
        return {"objects": self.objects, "views": self.views, "tick_ms_p95": _stats(self.all_ticks)["p95"],
                "match_ms_p95": _stats(self.match_ticks)["p95"]}


def _diagnosis(tick_ms: float, mode: str, usage: tuple[float, float, int, int], gc_ms: float,
               probe: Probe, bare: bool) -> dict[str, Any]:
    """One slow tick: its time, mode, the process's CPU time, faults and switches during it, the collector's
    time in it, its costliest stages (none for a bare tick)."""
    user, system, faults, switches = usage
    costly = sorted(((s, probe.tick[s]) for s in STAGES if s in probe.ran), key=lambda kv: -kv[1])[:3]
    return {"tick_ms": tick_ms, "mode": mode, "bare": bare, "user_ms": user, "system_ms": system,
            "minor_faults": faults, "involuntary_switches": switches, "gc_ms": gc_ms, "stages_ms": dict(costly)}


def run_scale(objects: int, views: int, *, frames: int | None = None, seed: int = 0, timer: str = "wall",
              config: OcularConfig | None = None, pool: Path | None = None) -> ScaleResult:
    """Replay the synthetic session into a store of ``objects`` objects and time every tick (module docstring).

    ``pool``: a store directory holding at least ``objects - 8`` synthetic objects (:func:`build_pool`); built
    in a temporary directory when None.
    """
    from ocular_skill.behaviours.base import OcularBehaviour
    from ocular_skill.perception.calibration_worker import CalibrationWorker
    from ocular_skill.replay.driver import Replayer, make_tree, replay_context
    from ocular_skill.session import learning_matched
    from ocular_skill.sim.session import generate_session
    from ocular_skill.store import ObjectStore

    if objects < 1 or views < 1:
        raise ValueError(f"objects and views must be >= 1, got {objects} and {views}")
    config = learning_matched(config if config is not None else OcularConfig(), views)
    live = min(objects, SESSION_OBJECTS)
    extra = objects - live
    session = generate_session(objects=live, views=views, seed=seed)
    n = session.n_frames if frames is None else max(1, min(frames, session.n_frames))
    result = ScaleResult(objects=objects, views=views, frames=n, timer=timer)
    with tempfile.TemporaryDirectory(prefix="ocular-bench-speed-") as tmp:
        store_dir = Path(tmp) / "store"
        store_dir.mkdir()
        if extra:
            source = pool if pool is not None else Path(tmp) / "pool"
            names = build_pool(source, extra, views, config) if pool is None else \
                [f"synth_{i:03d}" for i in range(extra)]
            from ocular_skill.store import file_name

            for name in names:
                shutil.copy2(source / file_name(name), store_dir / file_name(name))
        store = ObjectStore(store_dir)
        context = replay_context(config, store)
        root = make_tree(None, context)
        replayer = Replayer(root, context, labels=session.object_names)
        probe = Probe(timer)
        wrapper_ms = probe.wrapper_cost_ms()
        floor = _Floor(config, timer)
        modes: list[str] = []
        pending_commit: list[float] = []
        mode_of_tick: dict[str, list[float]] = {m: [] for m in MODES}
        stage_values: dict[str, list[float]] = defaultdict(list)
        behaviour_values: dict[str, dict[str, list[float]]] = {m: defaultdict(list) for m in MODES}
        behaviours = [node for node in root.iterate() if isinstance(node, OcularBehaviour)]
        steps, updates = [node.name for node in behaviours], UpdateTimer(behaviours)
        t_setup = time.perf_counter()
        replayer._set_up_once()  # what run() does first (once): timed apart, so setup is not a tick
        result.setup_s = time.perf_counter() - t_setup
        tick_times: list[float] = []
        tick_usage: list[tuple[float, float, int, int]] = []
        tick_gc: list[float] = []
        collector = CollectorTime(probe.now)
        original_tick = root.tick_once
        blocks = BareBlocks()
        bare_now: list[bool] = []

        def timed_tick() -> None:
            probe.start_tick()
            collector.take()
            bare = blocks.next_is_bare()
            bare_now.append(bare)
            if bare:
                probe.suspend()
            before = _usage()
            if bare:
                (updates if blocks.exact else sampler).start()
            t0 = probe.now()
            original_tick()
            t1 = probe.now()
            sampler.stop()
            updates.stop()
            after = _usage()
            if bare:
                probe.resume()
            tick_times.append((t1 - t0) * 1000.0)
            tick_usage.append(tuple(b - a for a, b in zip(before, after, strict=True)))  # type: ignore[arg-type]
            tick_gc.append(collector.take())

        slowest: list[dict[str, Any]] = []

        inside = getattr(original_tick, "__func__", original_tick).__code__
        with instrumented(probe, root, context), \
                TickSampler(probe.stage_code, probe.step_code, inside=inside) as sampler:
            root.tick_once = timed_tick  # type: ignore[method-assign]
            gc.callbacks.append(collector)
            split = ModeSplit(sampler, updates)
            try:
                def on_step(info: Any) -> None:
                    rec = info.record
                    mode = "learn" if rec.learning is not None else "recognise" if rec.mode == "recognise" else "idle"
                    modes.append(mode)
                    dt, bare = tick_times[-1], bare_now[-1]
                    mode_of_tick[mode].append(dt)
                    if dt > BUDGET_MS or len(slowest) < SLOWEST_KEPT or dt > slowest[-1]["tick_ms"]:
                        slowest.append(_diagnosis(dt, mode, tick_usage[-1], tick_gc[-1], probe, bare))
                        slowest.sort(key=lambda d: -d["tick_ms"])
                        while len(slowest) > SLOWEST_KEPT and slowest[-1]["tick_ms"] <= BUDGET_MS:
                            slowest.pop()
                    if mode == "recognise":
                        result.recognise_ticks += 1
                        for cue in CUES:
                            if getattr(rec, cue) is not None:
                                result.predictions[cue] = result.predictions.get(cue, 0) + 1
                    if "commit" in probe.ran:
                        pending_commit.append(probe.tick["commit"])
                    blocks.allow(mode != "learn" and not pending_commit)
                    if bare:
                        result.bare_ticks += 1
                        split.add(mode)
                        return
                    result.tick_ms_total += dt
                    result.direct_ms += probe.direct
                    result.probe_ms += probe.calls * wrapper_ms
                    for s in STAGES:
                        if s in probe.ran:
                            stage_values[s].append(probe.tick[s])
                    for name in steps:
                        behaviour_values[mode][name].append(probe.tick.get(f"step:{name}", 0.0))
                    result.steps_ms += sum(v for k, v in probe.tick.items() if k.startswith("step:"))
                    for name in steps:
                        key = f"step:{name}"
                        if key in probe.ran:
                            glue = probe.tick[key] - probe.inner[key]
                            result.glue_ms[name] = result.glue_ms.get(name, 0.0) + glue
                    if probe.captured.get("index") and pending_commit:
                        result.commits_ms.append(pending_commit.pop() + probe.tick["index"])
                        pending_commit.clear()
                    match = probe.tick.get("match_2d", 0.0) + probe.tick.get("match_3d", 0.0)
                    if "match_2d" in probe.ran or "match_3d" in probe.ran:
                        result.match_ticks.append(match)
                    if mode == "recognise":
                        parts = floor.measure(probe.captured)
                        if parts:
                            for k, v in parts.items():
                                result.floor_parts.setdefault(k, []).append(v)
                            result.floor_ticks.append(sum(parts.values()))
                            result.floored_ticks.append(dt)

                steal_before = steal_ms()
                with SessionCamera(live, views, seed) as camera:
                    replay = replayer.run(camera.frames(n), on_step=on_step)
                steal_after = steal_ms()
                if steal_before is not None and steal_after is not None:
                    result.steal_ms = steal_after - steal_before
            finally:
                gc.callbacks.remove(collector)
                root.tick_once = original_tick  # type: ignore[method-assign]
                updates.stop()  # a tick that raised leaves no timing wrapper behind
            result.sampled, result.sampled_s, result.sampled_ticks = dict(sampler.counts), dict(sampler.seconds), \
                sampler.ticks
            result.exact = {"ticks": updates.ticks, "seconds": updates.seconds, "in_update_s": updates.in_update_s,
                            "release_s": updates.release_s}
            result.by_mode = split.ratios()
        result.ticks = mode_of_tick
        result.slowest = slowest
        result.stages = dict(stage_values)
        result.behaviours = {m: dict(v) for m, v in behaviour_values.items()}
        result.commits_ms += pending_commit  # a commit with no recognition tick after it (end of the run)
        result.answers = len(replay.answers)
        evaluation = replay.evaluation
        if evaluation is not None:
            result.decision_latency_s = evaluation.latency.mean
            result.fused_macro_f1 = evaluation.fused.macro_f1
            result.cue_macro_f1 = {c: evaluation.systems[c].macro_f1 for c in CUES}
        result.store_objects = len(store)
        result.store_descriptors = {
            "orb": int(sum(len(v.orb) for _, m in store.items() for v in m.views)),
            "shape": int(sum(len(v.shape) for _, m in store.items() for v in m.views)),
        }
    result.peak_rss_mb = peak_rss_mb() or 0.0
    result.worker_peak_rss_mb = CalibrationWorker.shared().child_peak_rss_mb
    return result


def _run_scale_child(kwargs: dict[str, Any]) -> ScaleResult:
    return run_scale(**kwargs)


def run_speed(objects: Sequence[int], views: int = 10, *, frames: int | None = None, seed: int = 0,
              timer: str = "wall", config: OcularConfig | None = None, isolate: bool = True,
              progress: Callable[[str], None] | None = print) -> list[ScaleResult]:
    """:func:`run_scale` at every store size in ``objects`` (each in a fresh spawned process when ``isolate``,
    so each peak RSS is its own); the synthetic objects are built once and shared."""
    if not objects:
        raise ValueError("objects: give at least one store size")
    config = config if config is not None else OcularConfig()
    say = progress or (lambda _msg: None)
    results: list[ScaleResult] = []
    with tempfile.TemporaryDirectory(prefix="ocular-bench-pool-") as tmp:
        pool = Path(tmp)
        need = max(objects) - SESSION_OBJECTS
        if need > 0:
            say(f"building {need} synthetic objects x {views} views for the larger stores ...")
            t0 = time.monotonic()
            build_pool(pool, need, views, config, progress=say)
            say(f"  done in {time.monotonic() - t0:.0f} s")
        for n in objects:
            say(f"running the session with {n} objects x {views} views ({timer} time) ...")
            kwargs: dict[str, Any] = {"objects": n, "views": views, "frames": frames, "seed": seed, "timer": timer,
                      "config": config, "pool": pool}
            if isolate:
                with multiprocessing.get_context("spawn").Pool(1) as workers:
                    results.append(workers.apply(_run_scale_child, (kwargs,)))
            else:
                results.append(run_scale(**kwargs))
    return results
