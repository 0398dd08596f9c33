"""The output of ``ocular bench speed`` (:mod:`ocular_skill.evaluation.speed`): the issue's JSON and the printed
tables."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ocular_skill.evaluation.speed import BUDGET_MS, MODES, STAGES, ScaleResult, _stats


def report_json(results: Sequence[ScaleResult]) -> dict[str, Any]:
    """The issue's JSON: the figures of the first scale, and the scale table over all of them."""
    out = results[0].summary()
    out["objects_scale"] = [r.scale_row() for r in results]
    return out


def _fmt(v: float | None, spec: str = ".1f") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def format_report(results: Sequence[ScaleResult]) -> str:
    """The printed tables: the first scale in detail, then the scale table."""
    r = results[0]
    s = r.summary()
    lines = [f"ocular bench speed: {r.objects} objects x {r.views} views ({r.store_objects} in the store; "
             f"{r.store_descriptors.get('orb', 0)} ORB / {r.store_descriptors.get('shape', 0)} 3D descriptors), "
             f"{r.frames} frames, {r.timer} time, budget {BUDGET_MS:.1f} ms; setup {r.setup_s:.1f} s"]
    lines.append(f"{'ticks':<12}{'n':>6}{'p50 ms':>9}{'p95 ms':>9}{'max ms':>9}{'> 33 ms':>9}")
    for mode in (*MODES, "all"):
        values = r.all_ticks if mode == "all" else r.ticks.get(mode, [])
        st = _stats(values)
        over = sum(t > BUDGET_MS for t in values)
        lines.append(f"{mode:<12}{len(values):>6}{st['p50']:>9.2f}{st['p95']:>9.2f}{st['max']:>9.2f}{over:>9}")
    lines.append("")
    lines.append(f"{'stage':<16}{'ticks':>6}{'p50 ms':>9}{'p95 ms':>9}{'max ms':>9}")
    for stage in STAGES:
        values = r.stages.get(stage, [])
        st = _stats(values)
        lines.append(f"{stage:<16}{len(values):>6}{st['p50']:>9.2f}{st['p95']:>9.2f}{st['max']:>9.2f}")
    lines.append("")
    lines.append("per behaviour, ms per tick (mean / p95):" + "".join(f"{m:>18}" for m in MODES))
    # every mode that ticked lists every behaviour (0 ms where it did not run), a mode that never ticked none (a
    # short run may never learn): the rows are all modes' names, and a mode without ticks shows "-", not 0
    names = list(dict.fromkeys(name for mode in MODES for name in r.behaviours.get(mode, {})))
    for name in names:
        cells = []
        for mode in MODES:
            ms = r.behaviours.get(mode, {}).get(name)
            if ms:
                a = np.asarray(ms)
                cells.append(f"{a.mean():9.2f}{np.percentile(a, 95):9.2f}")
            else:
                cells.append(f"{'-':>9}{'-':>9}")
        lines.append(f"  {name:<38}" + "".join(cells))
    lines.append("")
    pps = ", ".join(f"{c} {v:.1f}" for c, v in s["predictions_per_s"].items())
    lines.append(f"predictions per second while recognising: {pps}")
    floor = ", ".join(f"{k} {v:.2f}" for k, v in s["floor_ms"].items())
    lines.append(f"floor (median ms): {floor}; recognise ticks / floor = {_fmt(s['tick_to_floor_ratio'], '.2f')}")
    overhead, probe = s["tree_overhead_ratio"], s["probe_share"]
    net = overhead - probe if overhead is not None and probe is not None else None
    lines.append(f"tree overhead (tick outside the stage functions): {_fmt(overhead, '.3f')} "
                 f"(outside step(): {_fmt(1 - r.steps_ms / r.tick_ms_total if r.tick_ms_total else None, '.3f')}; "
                 f"of the tick, the timing wrappers' own cost: {_fmt(s['probe_share'], '.3f')}, so without them "
                 f"about {_fmt(net, '.3f')})")
    sampled = s["sampled_overhead_ratio"]
    if sampled is not None:
        seconds = r.sampled_s
        total = sum(seconds.values())
        lines.append(f"tree overhead without the timing wrappers (sampled: {r.sampled_ticks} bare ticks, "
                     f"{sum(r.sampled.values())} samples): {sampled:.3f} (in the behaviours' glue "
                     f"{seconds['glue'] / total:.3f}, outside step() {seconds['tree'] / total:.3f}; counted as "
                     f"work: the core's functions the steps call besides their stages "
                     f"{seconds.get('core', 0.0) / total:.3f})")
    outside = s["outside_update_ratio"]
    if outside is not None:
        lines.append(f"py_trees' machinery alone, exactly (outside the behaviours' update(), wall time, "
                     f"{r.exact['ticks']:.0f} bare ticks without the profiler): {outside:.3f}")
    release = s["release_ratio"]
    if release is not None:
        net = _fmt(sampled - release if sampled is not None else None, '.3f')
        lines.append(f"freeing the values the behaviours' writes overwrite (the previous tick's frame, ROI, features: "
                     f"a direct pipeline frees them too), exactly: {release:.3f}; "
                     f"the sampled overhead net of it: {net}")
    if r.by_mode:
        split = "; ".join(f"{mode} {_fmt(v['sampled_overhead_ratio'], '.3f')} / "
                          f"{_fmt(v['outside_update_ratio'], '.3f')} / {_fmt(v['release_ratio'], '.3f')} "
                          f"({v['samples']} samples, {v['exact_ticks']} exact ticks)"
                          for mode, v in r.by_mode.items())
        lines.append(f"  the same by mode of the bare ticks, sampled / machinery exactly / freeing exactly: {split}")
    ticks = len(r.all_ticks) - r.bare_ticks  # the timed ones
    if ticks:
        per_tick = 1000.0 / ticks  # ms over the timed ticks -> us per tick
        glue = ", ".join(f"{k} {v * per_tick:.0f}" for k, v in sorted(r.glue_ms.items(), key=lambda kv: -kv[1]))
        lines.append(f"overhead, us per tick (mean over the timed ticks): outside step() "
                     f"{(r.tick_ms_total - r.steps_ms) * per_tick:.0f}; timing wrappers {r.probe_ms * per_tick:.0f}; "
                     f"glue inside step() (outside its stages): {glue}")
    lines.extend(_slowest(r))
    lines.append(f"commit + index rebuild: {_fmt(s['commit_ms'], '.1f')} ms (max of {len(r.commits_ms)}); "
                 f"peak RSS {s['peak_rss_mb']:.0f} MB (the tree's process {_fmt(r.peak_rss_mb, '.0f')} + its "
                 f"calibration worker {_fmt(r.worker_peak_rss_mb, '.0f')}, each its own peak)")
    f1 = ", ".join(f"{c} {_fmt(v, '.2f')}" for c, v in r.cue_macro_f1.items())
    lines.append(f"decision latency {_fmt(s['decision_latency_s'], '.2f')} s; fused macro F1 "
                 f"{_fmt(r.fused_macro_f1, '.2f')} ({f1}); {r.answers} answers")
    lines.append("")
    lines.append(f"{'objects':>8}{'views':>7}{'tick p50':>10}{'tick p95':>10}{'tick max':>10}{'> 33 ms':>9}"
                 f"{'match p50':>11}{'match p95':>11}{'RSS MB':>8}{'commit ms':>11}")
    for x in results:
        t, m = _stats(x.all_ticks), _stats(x.match_ticks)
        over = sum(v > BUDGET_MS for v in x.all_ticks)
        commit = max(x.commits_ms) if x.commits_ms else None
        rss = x.peak_rss_mb + (x.worker_peak_rss_mb or 0.0)
        lines.append(f"{x.objects:>8}{x.views:>7}{t['p50']:>10.2f}{t['p95']:>10.2f}{t['max']:>10.2f}{over:>9}"
                     f"{m['p50']:>11.2f}{m['p95']:>11.2f}{rss:>8.0f}{_fmt(commit):>11}")
    return "\n".join(lines)


def _slowest(r: ScaleResult) -> list[str]:
    """The slowest ticks with their diagnosis (``ScaleResult.slowest``), and the run's steal time."""
    steal = "unknown" if r.steal_ms is None else f"{r.steal_ms:.0f} ms"
    lines = [f"slowest ticks (user / system as the kernel samples them; hypervisor steal on our cores over the run: "
             f"{steal}):"]
    for d in r.slowest:
        stages = ", ".join(f"{k} {v:.1f}" for k, v in d["stages_ms"].items()) if not d["bare"] else \
            "a bare tick (stages not timed)"
        lines.append(f"  {d['tick_ms']:6.1f} ms {d['mode']:<9} user {d['user_ms']:5.1f} / system "
                     f"{d['system_ms']:4.1f} ms, {d['minor_faults']} minor faults, {d['involuntary_switches']} "
                     f"involuntary switches, collector {d['gc_ms']:.1f} ms; {stages}")
    return lines
