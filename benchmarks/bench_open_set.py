"""Open-set rejection of the 3D cue: the synthetic session's scores with and without it, and the distances behind
``matching.shape_max_distance``.

Run: .venv/bin/python benchmarks/bench_open_set.py [--sessions 2:3 3:5] [--max-distance T] [--min-score S]
     [--no-baseline] [--no-real]

For every session K:V (default 2:3, the small session, and 3:5, the built-in default one) it runs
``ocular demo --objects K --views V`` (the synthetic session: learn K objects, show them again, then an empty hand
and a never-learned mug) twice: "off", the 3D rule without an absolute
limit (``shape_max_distance: 0``, ``shape_min_score: 0.1``, the rule before open-set rejection), and "on" (the
configured defaults, or ``--max-distance`` / ``--min-score``). It prints each system's macro F1 from the demo's
evaluation.json and the fused confusion matrix's unknown row, and, from the "on" run, the distribution of every
3D query descriptor's nearest distance (on unit-mass histograms, what ``shape_max_distance`` is compared with)
to: the object really held ("true"), the nearest other learned object ("other"), and, when what is held is not
learned (empty hand, the mug, an object before it is learned), the nearest learned object. ``--no-real`` skips
the same distances on real PCL data (``../shared/data/pcl``: the milk carton model against crops of its scene's
segments), which keep the threshold from being fitted to the renderer.

Each demo run takes ~40-60 s on the 2-CPU dev machine.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ocular_skill import cli  # noqa: E402
from ocular_skill.config import MatchingConfig  # noqa: E402
from ocular_skill.evaluation.scoring import classify_frames, infer_name_map  # noqa: E402
from ocular_skill.evaluation.timeline import Timeline  # noqa: E402
from ocular_skill.perception.match3d import ShapeIndex  # noqa: E402
from ocular_skill.replay import driver  # noqa: E402
from ocular_skill.types import UNKNOWN  # noqa: E402

PCTS = (5, 10, 25, 50, 75, 90, 95)
SYSTEMS = ("fused", "orb", "colour", "shape")


class _Recorder:
    """Records, for every 3D ranking during a replay, the frame's truth and the query's unit-mass distances."""

    def __init__(self) -> None:
        self.truth = None
        self.rows: list[tuple[str | None, str | None, tuple[str, ...], np.ndarray]] = []

    @contextlib.contextmanager
    def installed(self):
        step, rank = driver.Replayer.step, ShapeIndex.rank
        rec = self

        def recording_step(self, index, item, t0):
            rec.truth = item.truth
            return step(self, index, item, t0)

        def recording_rank(self, query):
            if rec.truth is not None and rec.truth.gesture == "recognise" and self.objects:
                dist = self.distances(query)
                if len(dist):
                    unit = dist / self.unit_scale(query)[:, None]
                    rec.rows.append((rec.truth.object, rec.truth.gesture, self.objects, unit))
            return rank(self, query)

        driver.Replayer.step, ShapeIndex.rank = recording_step, recording_rank
        try:
            yield self
        finally:
            driver.Replayer.step, ShapeIndex.rank = step, rank

    def distributions(self) -> dict[str, np.ndarray]:
        """Nearest unit-mass distances per descriptor, by what was held (see the module docstring)."""
        out: dict[str, list[np.ndarray]] = {}
        for obj, _, objects, d in self.rows:
            if obj in objects:
                i = objects.index(obj)
                out.setdefault("true", []).append(d[:, i])
                if len(objects) > 1:
                    out.setdefault("other", []).append(np.delete(d, i, axis=1).min(axis=1))
            else:
                out.setdefault(f"held: {_held(obj)}", []).append(d.min(axis=1))
        return {k: np.concatenate(v) for k, v in out.items()}


def _held(truth_object: str | None) -> str:
    if truth_object is None:
        return "empty hand"
    return "mug (never learned)" if truth_object == "unknown_object" else f"{truth_object} (not yet learned)"


def _unknown_breakdown(timeline: Timeline, system: str) -> dict[str, Counter]:
    """Answers of ``system`` on the scored frames whose true class is unknown, by what was held."""
    out: dict[str, Counter] = {}
    for f in classify_frames(timeline, name_map=infer_name_map(timeline)):
        if f.scored and f.true == UNKNOWN:
            out.setdefault(_held(f.truth_object), Counter())[f.predicted[system]] += 1
    return out


def _demo(objects: int, views: int, overrides: dict[str, float], recorder: _Recorder | None) -> tuple[dict, Timeline]:
    """Run ``ocular demo`` quietly with ``matching`` overrides; its evaluation.json and timeline."""
    with tempfile.TemporaryDirectory(prefix="bench-open-set-") as tmp:
        cfg = Path(tmp, "config.yaml")
        cfg.write_text("matching:\n" + "".join(f"  {k}: {v}\n" for k, v in overrides.items()))
        report = Path(tmp, "report")
        argv = ["demo", "--objects", str(objects), "--views", str(views), "--report", str(report), "--quiet",
                "--config", str(cfg)]
        with contextlib.redirect_stdout(io.StringIO()):
            if recorder is None:
                rc = cli.main(argv)
            else:
                with recorder.installed():
                    rc = cli.main(argv)
        if rc:
            raise SystemExit(f"ocular demo {' '.join(argv)} exited with {rc}")
        return json.loads((report / "evaluation.json").read_text()), Timeline.load_json(report / "timeline.json")


def _print_distribution(name: str, d: np.ndarray, threshold: float | None) -> None:
    pct = " ".join(f"{v:5.3f}" for v in np.percentile(d, PCTS))
    below = f"   below {threshold:g}: {np.mean(d <= threshold):4.0%}" if threshold is not None else ""
    print(f"  {name:36s} n={len(d):6d}  {pct}{below}")


def _separation(pos: np.ndarray, neg: np.ndarray) -> tuple[float, float, float, float]:
    """AUC (P(pos < neg), ties half) and the threshold maximising share(pos <= t) - share(neg <= t), both shares."""
    sneg = np.sort(neg)
    lower = np.searchsorted(sneg, pos, side="left")
    upper = np.searchsorted(sneg, pos, side="right")
    auc = float(np.mean((len(neg) - upper + 0.5 * (upper - lower)) / len(neg)))
    ts = np.unique(np.concatenate([pos, neg]))
    ts = ts[np.isfinite(ts)]
    p = np.searchsorted(np.sort(pos), ts, side="right") / len(pos)
    n = np.searchsorted(np.sort(neg), ts, side="right") / len(neg)
    k = int(np.argmax(p - n))
    return auc, float(ts[k]), float(p[k]), float(n[k])


def _synthetic(objects: int, views: int, on: dict[str, float], baseline: bool) -> None:
    print(f"\n=== synthetic session (ocular demo --objects {objects} --views {views})")
    runs = {}
    if baseline:
        runs["off"] = _demo(objects, views, {"shape_max_distance": 0, "shape_min_score": 0.1}, None)
    rec = _Recorder()
    runs["on"] = _demo(objects, views, on, rec)
    print("macro F1 over learned objects (with 'unknown' as a class too):")
    print("  run   " + "".join(f"{s:>16s}" for s in SYSTEMS))
    for run, (ev, _) in runs.items():
        cells = "".join(f"{ev['systems'][s]['macro_f1']:9.2f} ({ev['systems'][s]['macro_f1_with_unknown']:.2f})"
                        for s in SYSTEMS)
        print(f"  {run:5s} {cells}")
    print("fused recall per learned object; latency to the first right answer (mean / max s; intervals never right):")
    for run, (ev, _) in runs.items():
        per = ev["systems"]["fused"]["per_class"]
        lat = ev["latency"]
        mean, most = (f"{v:.2f}" if v is not None else "-" for v in (lat["mean"], lat["max"]))
        print(f"  {run:5s} " + "  ".join(f"{c} {per[c]['recall']:.2f}" for c in ev["learned"])
              + f"   latency {mean} / {most}, never {lat['never']} of {lat['intervals']}")
    for system in ("fused", "shape"):
        print(f"{system} confusion, row 'unknown' (empty hand, mug, objects before they are learned):")
        for run, (ev, _) in runs.items():
            sys_ev = ev["systems"][system]
            row = sys_ev["matrix"][sys_ev["classes"].index("unknown")]
            print(f"  {run:5s} " + "  ".join(f"{c} {v}" for c, v in zip(sys_ev["classes"], row, strict=True)))
        for run, (_, timeline) in runs.items():
            for held, answers in _unknown_breakdown(timeline, system).items():
                print(f"    {run:5s} {held:30s} " + "  ".join(f"{a} {n}" for a, n in sorted(answers.items())))
    threshold = on["shape_max_distance"]
    dists = rec.distributions()
    print(f"nearest unit-mass distance per 3D query descriptor ('on' run), percentiles {PCTS}:")
    for name, d in dists.items():
        _print_distribution(name, d, threshold)
    for name, d in dists.items():
        if name != "true":
            auc, t, p, n = _separation(dists["true"], d)
            print(f"  true vs {name:28s}: AUC {auc:.3f}; best threshold {t:.3f} (true {p:.0%}, these {n:.0%} below)")


def _real(threshold: float) -> None:
    """The milk model against ROI-like crops of the real scene's segments (tests/test_match3d.py)."""
    data = REPO.parent / "shared" / "data" / "pcl"
    if not (data / "milk_color.pcd").exists():
        print(f"\n(real data skipped: {data} not found)")
        return
    sys.path.insert(0, str(REPO / "tests"))
    from test_match3d import _scene_objects  # the tests' segmentation of the scene, so the figures match

    from ocular_skill.config import ShapeConfig
    from ocular_skill.perception import features3d as f3

    model, _, crops = _scene_objects(str(data / "milk_color.pcd"), str(data / "milk_cartoon_all_small_clorox.pcd"))
    print(f"\n=== real data: {data}/milk_color.pcd against crops of milk_cartoon_all_small_clorox.pcd")
    print(f"nearest unit-mass distance to the milk model per crop descriptor, percentiles {PCTS}:")
    for descriptor in ("fpfh", "pfh"):
        shape = ShapeConfig(descriptor=descriptor)
        for metric in ("chi2", "l2"):
            index = ShapeIndex.build({"milk": [f3.shape_descriptors(model, shape)]},
                                     replace(MatchingConfig(), shape_metric=metric))
            d = {}
            for name, crop in crops.items():
                q = f3.shape_descriptors(crop, shape)
                d[name] = index.distances(q)[:, 0] / index.unit_scale(q)
            print(f" {descriptor} {metric}:")
            for name, v in d.items():  # shape_max_distance is calibrated for chi2; l2 is on another scale
                _print_distribution(f"crop {name}", v, threshold if metric == "chi2" else None)
            auc, t, p, n = _separation(d["milk"], np.concatenate([v for k, v in d.items() if k != "milk"]))
            print(f"  milk vs other crops: AUC {auc:.3f}; best threshold {t:.3f} (milk {p:.0%}, others {n:.0%} below)")


def main(argv: list[str] | None = None) -> int:
    defaults = MatchingConfig()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", nargs="+", default=["2:3", "3:5"], metavar="OBJECTS:VIEWS",
                    help="synthetic sessions to run (default: 2:3 3:5)")
    ap.add_argument("--max-distance", type=float, default=defaults.shape_max_distance)
    ap.add_argument("--min-score", type=float, default=defaults.shape_min_score)
    ap.add_argument("--no-baseline", action="store_true", help="skip the runs without rejection")
    ap.add_argument("--no-real", action="store_true", help="skip the real PCL data")
    args = ap.parse_args(argv)
    on = {"shape_max_distance": args.max_distance, "shape_min_score": args.min_score}
    print(f"'on': shape_max_distance {args.max_distance:g}, shape_min_score {args.min_score:g}; "
          "'off': shape_max_distance 0 (no limit), shape_min_score 0.1")
    if not args.no_real:
        _real(args.max_distance)
    for session in args.sessions:
        try:
            k, v = (int(x) for x in session.split(":"))
        except ValueError:
            ap.error(f"--sessions: {session!r} is not OBJECTS:VIEWS (e.g. 2:3)")
        _synthetic(k, v, on, baseline=not args.no_baseline)
    return 0


if __name__ == "__main__":
    sys.exit(main())
