"""``ocular bench speed`` with tiny settings: the figures it promises are there and consistent (no timing asserted:
speed is measured by running the benchmark, never by the suite)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ocular_skill.cli import main
from ocular_skill.config import OcularConfig
from ocular_skill.evaluation import speed
from ocular_skill.evaluation.speed_probe import CollectorTime
from ocular_skill.vocabulary import CUES

KEYS = {"tick_ms", "over_budget", "stages_ms", "predictions_per_s", "floor_ms", "tick_to_floor_ratio",
        "tree_overhead_ratio", "probe_share", "peak_rss_mb", "peak_rss_parts_mb", "commit_ms", "decision_latency_s",
        "objects_scale", "slowest_ticks", "steal_ms", "sampled_overhead_ratio", "sampled_overhead",
        "outside_update_ratio", "outside_update", "release_ratio", "overhead_by_mode"}


def test_bench_speed_writes_the_issue_json(tmp_path, capsys):
    out = tmp_path / "speed.json"
    # 2 objects: the session's own; 9: the session's 8 + 1 synthetic object in the store; 420 frames reach the
    # first learning cycle (learn ticks, a commit at 2 views) and the recognition after it (14 s of session)
    rc = main(["bench", "speed", "--objects", "2,9", "--views", "2", "--frames", "420", "--timer", "cpu",
               "--json", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "ticks" in printed and "stage" in printed and "objects" in printed
    assert _behaviour_rows(printed)["Recognise"].count("-") == 0  # every mode ticked in 420 frames
    glue = next(line for line in printed.splitlines() if line.startswith("overhead, us per tick"))
    assert all(f"{name} " in glue for name in ("FrameIntake", "Gesture", "Recognise", "Vote"))  # where it goes
    data = json.loads(out.read_text())
    assert set(data) == KEYS
    assert set(data["tick_ms"]) == {"p50", "p95", "max"}
    assert 0 < data["tick_ms"]["p50"] <= data["tick_ms"]["p95"] <= data["tick_ms"]["max"]
    assert isinstance(data["over_budget"], int) and data["over_budget"] >= 0
    assert set(data["stages_ms"]) == set(speed.STAGES)
    assert all(set(v) == {"p50", "p95"} and 0 <= v["p50"] <= v["p95"] for v in data["stages_ms"].values())
    for stage in ("gesture", "roi_3d", "roi_2d", "orb", "colour", "descriptors_3d", "match_2d", "match_3d", "vote",
                  "sightings"):
        assert data["stages_ms"][stage]["p50"] > 0, stage  # each ran in these 420 frames
    assert set(data["predictions_per_s"]) == set(CUES)
    assert all(0 < v <= speed.FPS for v in data["predictions_per_s"].values())
    assert data["floor_ms"]["tick"] > 0 and data["tick_to_floor_ratio"] > 0
    assert 0 <= data["tree_overhead_ratio"] < 1
    assert 0 < data["probe_share"] < data["tree_overhead_ratio"]  # the wrappers are part of the overhead measured
    sampled = data["sampled_overhead"]
    assert sampled["bare_ticks"] > 0
    assert set(sampled["samples"]) == set(sampled["seconds"]) == {"stage", "core", "glue", "tree"}
    assert sampled["samples"]["stage"] > 0 and sampled["seconds"]["stage"] > 0  # the bare ticks ran the stages
    assert 0 < data["sampled_overhead_ratio"] < 1
    assert "tree overhead without the timing wrappers" in printed
    exact = data["outside_update"]  # the other bare blocks: no profiler, the updates timed
    assert exact["ticks"] > 0 and 0 < exact["in_update_s"] < exact["seconds"]
    assert 0 < data["outside_update_ratio"] < 1 and "py_trees' machinery alone, exactly" in printed
    assert 0 < exact["release_s"] < exact["in_update_s"]  # freeing the previous frame's data, inside update()
    assert data["release_ratio"] == pytest.approx(exact["release_s"] / exact["seconds"])
    assert "the sampled overhead net of it" in printed
    by_mode = data["overhead_by_mode"]  # the bare ticks by mode (a learn tick only where learning began in one)
    assert set(by_mode) <= set(speed.MODES) and "recognise" in by_mode
    assert sum(v["exact_ticks"] for v in by_mode.values()) == exact["ticks"]
    assert all(r is None or 0 <= r < 1 for v in by_mode.values()
               for r in (v["sampled_overhead_ratio"], v["outside_update_ratio"], v["release_ratio"]))
    assert "the same by mode of the bare ticks" in printed
    parts = data["peak_rss_parts_mb"]
    assert parts["tree_process"] > 50 and parts["calibration_worker"] > 30  # the commit was calibrated by the worker
    assert data["peak_rss_mb"] == pytest.approx(parts["tree_process"] + parts["calibration_worker"])
    assert data["commit_ms"] is not None and data["commit_ms"] > 0  # the red box was learned and committed
    slowest = data["slowest_ticks"]
    assert len(slowest) >= speed.SLOWEST_KEPT
    assert [d["tick_ms"] for d in slowest] == sorted((d["tick_ms"] for d in slowest), reverse=True)
    assert slowest[0]["tick_ms"] == pytest.approx(data["tick_ms"]["max"])
    assert all(d["mode"] in speed.MODES and d["user_ms"] >= 0 and d["system_ms"] >= 0 and d["minor_faults"] >= 0
               and d["gc_ms"] >= 0 and (d["stages_ms"] == {} if d["bare"] else 1 <= len(d["stages_ms"]) <= 3)
               for d in slowest)
    assert sum(d["tick_ms"] > speed.BUDGET_MS for d in slowest) == data["over_budget"]  # every one over is kept
    assert "slowest ticks" in printed
    assert data["steal_ms"] is None or data["steal_ms"] >= 0
    assert [(r["objects"], r["views"]) for r in data["objects_scale"]] == [(2, 2), (9, 2)]
    assert all(r["tick_ms_p95"] > 0 and r["match_ms_p95"] > 0 for r in data["objects_scale"])


def _behaviour_rows(printed: str) -> dict[str, list[str]]:
    """The per-behaviour table: behaviour name -> its cells (mean and p95 per mode)."""
    lines = printed.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("per behaviour, ms per tick"))
    rows = {}
    for line in lines[start + 1:]:
        if not line.strip():
            break
        name, *cells = line.split()
        rows[name] = cells
    return rows


def test_bench_speed_lists_the_behaviours_when_the_run_never_learns(monkeypatch):
    """60 frames end before the first learning cycle: the per-behaviour table still has every behaviour, with
    "-" for the learn mode that never ticked (its rows were taken from that mode: the table was empty). Every tick
    is timed here (no bare blocks), so recognise and idle have figures."""
    from ocular_skill.evaluation import speed_sampler
    from ocular_skill.evaluation.speed_report import format_report

    monkeypatch.setattr(speed_sampler, "BLOCK", 1000)
    results = speed.run_speed([2], 2, frames=60, timer="cpu", isolate=False, progress=None)
    assert results[0].bare_ticks == 0
    printed = format_report(results)
    assert "\nlearn            0 " in printed
    rows = _behaviour_rows(printed)
    assert {"FrameIntake", "Gesture", "Recognise", "Vote", "LearningCycle"} <= set(rows)
    for name, cells in rows.items():
        assert len(cells) == 6 and cells[:2] == ["-", "-"], name  # learn: no ticks, no figure
        assert all(c != "-" and float(c) >= 0 for c in cells[2:]), name  # recognise and idle ticked
    assert float(rows["Recognise"][2]) > 0


def test_every_tick_over_budget_is_diagnosed(monkeypatch):
    """With a budget every tick exceeds, each one is kept in ``slowest`` (not only the SLOWEST_KEPT slowest)."""
    monkeypatch.setattr(speed, "BUDGET_MS", 1e-6)
    result = speed.run_speed([2], 2, frames=30, timer="cpu", isolate=False, progress=None)[0]
    assert len(result.slowest) == len(result.all_ticks) == 30
    assert result.summary()["over_budget"] == 30
    assert sorted(d["tick_ms"] for d in result.slowest) == sorted(result.all_ticks)


def test_the_collector_time_is_what_collections_took_since_the_last_take():
    import gc
    import time

    collector = CollectorTime(time.perf_counter)
    gc.callbacks.append(collector)
    try:
        junk = [[i] for i in range(200_000)]  # tracked objects, so a full collection has work to do
        collector.take()  # the collections building them triggered
        t0 = time.perf_counter()
        gc.collect()
        elapsed = (time.perf_counter() - t0) * 1000.0
        del junk
    finally:
        gc.callbacks.remove(collector)
    taken = collector.take()
    assert 0 < taken <= elapsed
    assert collector.take() == 0.0


def test_synthetic_objects_are_deterministic_and_described():
    cfg = OcularConfig()
    a, b = speed.synthetic_views(3, 2, cfg), speed.synthetic_views(3, 2, cfg)
    assert len(a) == 2
    for va, vb in zip(a, b, strict=True):
        np.testing.assert_array_equal(va.orb, vb.orb)
        np.testing.assert_array_equal(va.shape, vb.shape)
        assert va.shape.shape[1] == 33 and va.colour.sum() == pytest.approx(1.0, abs=1e-5)
    other = speed.synthetic_views(4, 1, cfg)[0]
    assert not np.array_equal(other.colour, a[0].colour)


def test_synthetic_objects_are_stored_with_the_sightings_the_learning_cycle_would_give_them():
    """The pre-built objects of the larger stores carry what a learned object carries (the calibration ranks them):
    sightings_per_view of each view, view-major, deterministic; none when the store is not calibrated."""
    from ocular_skill.evaluation.speed_store import synthetic_model
    from ocular_skill.perception.pipeline import wants_sightings

    cfg = OcularConfig()
    a, b = synthetic_model(3, 3, cfg, "synth_a"), synthetic_model(3, 3, cfg, "synth_a")
    assert a.name == "synth_a" and len(a.views) == 3
    assert len(a.sightings) == wants_sightings(cfg, 3) > 0
    for sa, sb in zip(a.sightings, b.sightings, strict=True):
        np.testing.assert_array_equal(sa.orb, sb.orb)
        np.testing.assert_array_equal(sa.colour, sb.colour)
    assert not np.array_equal(a.sightings[0].colour, a.sightings[-1].colour)  # each view's crop, re-rendered
    off = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_folds=0))
    assert synthetic_model(3, 3, off, "synth_a").sightings == []


def test_a_kept_pool_is_reused_only_where_it_is_what_this_code_builds(tmp_path):
    """build_pool keeps an object it would build the same (its files untouched) and rebuilds one stored without the
    sightings (a pool from before them) or with other descriptor parameters."""
    from ocular_skill.evaluation.speed_store import build_pool
    from ocular_skill.store import ObjectStore, file_name

    cfg = OcularConfig()
    build_pool(tmp_path, 3, 2, cfg)
    stamps = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.npz")}
    store = ObjectStore(tmp_path)
    old = store.get("synth_001")
    store.commit(dataclasses.replace(old, sightings=[]))
    store.commit(dataclasses.replace(store.get("synth_002"), params={**old.params, "orb": {"nfeatures": 1}}))
    before = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.npz")}
    build_pool(tmp_path, 3, 2, cfg)
    after = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.npz")}
    assert after[file_name("synth_000")] == stamps[file_name("synth_000")]
    assert after[file_name("synth_001")] != before[file_name("synth_001")]
    assert after[file_name("synth_002")] != before[file_name("synth_002")]
    fresh = ObjectStore(tmp_path)
    assert len(fresh.get("synth_001").sightings) == len(old.sightings) > 0
    assert fresh.get("synth_002").params == old.params


def test_bench_speed_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "speed", "--objects", "0"])
    assert main(["bench", "speed", "--objects", "2", "--views", "0"]) == 2
    assert "--views" in capsys.readouterr().err
    # what the learning section refuses is refused before any run, in one line (it was a ValueError traceback)
    for views, why in (("1001", "learning.views must be a finite number in [1, 1000], got 1001"),
                       ("35", "35 views 1 s apart take 34 s, not less than timeout 30 s")):
        assert main(["bench", "speed", "--objects", "2", "--views", views, "--frames", "5"]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"ocular: --views {views}: ") and why in err, err


def test_the_camera_process_renders_the_frames_the_session_renders_in_process():
    from ocular_skill.evaluation.speed_camera import SessionCamera
    from ocular_skill.sim.session import generate_session

    session = generate_session(objects=2, views=2, seed=3)
    with SessionCamera(2, 2, 3) as camera:
        for index in (0, 150):
            got, want = camera.frame(index), session.frame(index)
            np.testing.assert_array_equal(got.frame.color, want.frame.color)
            np.testing.assert_array_equal(got.frame.depth, want.frame.depth)
            assert got.frame.stamp == want.frame.stamp and got.truth == want.truth
            assert got.frame.color.flags.owndata and got.frame.depth.flags.owndata  # not views into the message
        with pytest.raises(RuntimeError, match=f"frame {session.n_frames}: IndexError"):
            camera.frame(session.n_frames)
        assert camera.frame(1).frame.stamp == session.frame(1).frame.stamp  # it keeps serving after a bad index
