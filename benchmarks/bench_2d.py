"""2D cue figures: speed of extraction and matching, and (``--accuracy``) recognition accuracy on real data.

    .venv/bin/python benchmarks/bench_2d.py                       # timings
    .venv/bin/python benchmarks/bench_2d.py --accuracy            # LM-O and CORe50 accuracy, all score designs
    .venv/bin/python benchmarks/bench_2d.py --accuracy --set orb.fast_threshold=5 --set matching.ratio=0.9

Timings: extract_orb + colour_histogram on a 128x128 crop, and OrbIndex.rank / ColourIndex.rank against
10 objects x 10 views (crops are tiles of the real photographs in ../shared/data/images; random texture if absent).

Accuracy: LM-O (8 objects; learn 1, 5 or 10 views per object spread over azimuth, query all other views; chance
1/8) and CORe50 (learn each object from its first session, query its frames from later sessions; and learn from
every session but the query's). ``top1`` is the best-scored object (ignoring the unknown decision), ``decided``
counts only right non-unknown labels, ``unk`` is the unknown rate and ``wrong`` the rate of wrong labels. The ORB
score designs compared are computed from the same nearest-neighbour distances (see
:mod:`ocular_skill.perception.match2d`):

- distinctive: the shipped score; nearest object vs nearest *other* object ratio test, share of query keypoints
- global_2nn: classic ratio test on the 2 nearest over everything learned, vote for the nearest's object
- object_2nn: per object, classic ratio test on its own 2 nearest (all its views stacked)
- view_best / view_union: per view classic ratio test; object = best view / union of its views' good matches
- nn_vote: nearest descriptor's object gets the vote when within max_hamming (no ratio test)
- last_view: distinctive, but each object keeps only its last learned view (what the 2014 code effectively did)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ocular_skill.cli import UserError  # noqa: E402
from ocular_skill.cli.bench_accuracy import apply_sets  # noqa: E402
from ocular_skill.config import MatchingConfig, OcularConfig  # noqa: E402
from ocular_skill.evaluation.datasets import core50, lmo  # noqa: E402
from ocular_skill.perception.colour_index import ColourIndex  # noqa: E402
from ocular_skill.perception.features2d import colour_histogram, extract_orb  # noqa: E402
from ocular_skill.perception.match2d import OrbIndex, distinctive_scores  # noqa: E402
from ocular_skill.types import UNKNOWN  # noqa: E402

DATA = REPO.parent / "shared" / "data"
MIN_SIDE = OcularConfig().roi.crop_min_side


# ----------------------------------------------------------------------------------------------------- timings
def _tiles(n: int, size: int = 128) -> list[np.ndarray]:
    """``n`` deterministic size x size RGB tiles of the real photographs (random texture if they are absent)."""
    rng = np.random.default_rng(0)
    photos = []
    for p in sorted((DATA / "images").glob("*.png")) + sorted((DATA / "images" / "feature-pairs").glob("*.png")):
        im = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if im is not None and min(im.shape[:2]) > size:
            photos.append(cv2.cvtColor(im, cv2.COLOR_BGR2RGB))
    out = []
    for i in range(n):
        if photos:
            im = photos[i % len(photos)]
            y, x = rng.integers(0, im.shape[0] - size), rng.integers(0, im.shape[1] - size)
            out.append(np.ascontiguousarray(im[y : y + size, x : x + size]))
        else:
            out.append(cv2.GaussianBlur(rng.integers(0, 256, (size, size, 3), dtype=np.uint8), (3, 3), 0))
    return out


def _per_call(fn: Callable[[], object], min_time: float = 1.0) -> float:
    """Median seconds per call over repeated calls for at least ``min_time`` (the median resists other load)."""
    fn()  # warm-up (creates the cached ORB detector, touches the index)
    times: list[float] = []
    start = time.perf_counter()
    while time.perf_counter() - start < min_time or len(times) < 5:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def timings(cfg: OcularConfig) -> None:
    tiles = _tiles(101)
    crop, mask = tiles[0], np.zeros((128, 128), np.uint8)
    cv2.circle(mask, (64, 64), 56, 255, -1)
    n_kp = len(extract_orb(crop, mask, cfg.orb))
    t_orb = _per_call(lambda: extract_orb(crop, mask, cfg.orb))
    t_col = _per_call(lambda: colour_histogram(crop, mask, cfg.colour))
    print(f"128x128 crop, circular mask ({n_kp} keypoints, nfeatures={cfg.orb.nfeatures}):")
    print(f"  extract_orb        {t_orb * 1e3:7.2f} ms")
    print(f"  colour_histogram   {t_col * 1e3:7.2f} ms")
    print(f"  both               {(t_orb + t_col) * 1e3:7.2f} ms per frame")
    orb = {f"obj{o}": [extract_orb(tiles[1 + o * 10 + v], None, cfg.orb).descriptors for v in range(10)]
           for o in range(10)}
    col = {f"obj{o}": [colour_histogram(tiles[1 + o * 10 + v], None, cfg.colour) for v in range(10)]
           for o in range(10)}
    q = extract_orb(crop, mask, cfg.orb).descriptors
    h = colour_histogram(crop, mask, cfg.colour)
    n_train = sum(len(d) for vs in orb.values() for d in vs)
    print(f"index of 10 objects x 10 views ({n_train} descriptors), query of {len(q)} descriptors:")
    for matcher in ("ivf", "bruteforce", "flann_lsh"):
        mcfg = dataclasses.replace(cfg.matching, orb_matcher=matcher)
        t_build = _per_call(lambda mcfg=mcfg: OrbIndex.build(orb, mcfg), 0.5)
        index = OrbIndex.build(orb, mcfg)
        t_rank = _per_call(lambda index=index: index.rank(q))
        print(f"  OrbIndex[{matcher:10s}] build {t_build * 1e3:7.2f} ms   rank {t_rank * 1e3:7.2f} ms")
    cindex = ColourIndex.build(col, cfg.matching)
    print(f"  ColourIndex                    rank {_per_call(lambda: cindex.rank(h)) * 1e6:7.1f} us")


# ---------------------------------------------------------------------------------------------------- accuracy
def _classic(d: np.ndarray, ratio: float, max_h: float) -> np.ndarray:
    """Classic Lowe test on (..., 2) nearest / second-nearest distances."""
    return np.isfinite(d[..., 0]) & (d[..., 0] <= max_h) & (d[..., 0] < ratio * d[..., 1])


def orb_alternatives(per_view: np.ndarray, owner: np.ndarray, k: int, m: MatchingConfig) -> dict[str, np.ndarray]:
    """Every ORB score design from per-view 2-NN distances (N, V, 2) with view owners (V,) of K objects."""
    n = per_view.shape[0]
    out = {}
    if n == 0:
        return {name: np.zeros(k) for name in ("distinctive", "global_2nn", "object_2nn", "view_best", "view_union",
                                               "nn_vote")}
    # per object 2-NN from its views' 2-NN
    obj = np.full((n, k, 2), np.inf, np.float32)
    for o in range(k):
        cand = per_view[:, owner == o, :].reshape(n, -1)
        if cand.shape[1]:
            cand = np.sort(cand, axis=1)
            obj[:, o, : min(2, cand.shape[1])] = cand[:, :2]
    out["distinctive"] = distinctive_scores(obj, m.ratio, m.max_hamming)
    out["object_2nn"] = _classic(obj, m.ratio, m.max_hamming).sum(axis=0) / n
    flat = per_view.reshape(n, -1)
    order = np.argsort(flat, axis=1, kind="stable")[:, :2]
    rows = np.arange(n)
    g = np.stack([flat[rows, order[:, 0]], flat[rows, order[:, 1]]], axis=1)
    nearest_owner = owner[order[:, 0] // 2]
    good = _classic(g, m.ratio, m.max_hamming)
    out["global_2nn"] = np.bincount(nearest_owner[good], minlength=k) / n
    near = np.isfinite(g[:, 0]) & (g[:, 0] <= m.max_hamming)
    out["nn_vote"] = np.bincount(nearest_owner[near], minlength=k) / n
    views_good = _classic(per_view, m.ratio, m.max_hamming)  # (N, V)
    out["view_best"] = np.array([views_good[:, owner == o].sum(axis=0).max(initial=0) for o in range(k)]) / n
    out["view_union"] = np.array([views_good[:, owner == o].any(axis=1).sum() for o in range(k)]) / n
    return out


class Tally:
    """top-1 / decided / unknown counts per design."""

    def __init__(self) -> None:
        self.n = 0
        self.top1: dict[str, int] = {}
        self.decided: dict[str, int] = {}
        self.unknown: dict[str, int] = {}

    def add(self, name: str, scores: np.ndarray, truth: int, label: int | None = None) -> None:
        best = int(np.argmax(scores)) if len(scores) and scores.max() > 0 else -1
        self.top1[name] = self.top1.get(name, 0) + (best == truth)
        if label is not None:
            self.decided[name] = self.decided.get(name, 0) + (label == truth)
            self.unknown[name] = self.unknown.get(name, 0) + (label < 0)

    def lines(self) -> list[str]:
        out = []
        for name in self.top1:
            s = f"    {name:22s} top1 {self.top1[name] / self.n:6.3f}"
            if name in self.decided:
                right, unk = self.decided[name] / self.n, self.unknown[name] / self.n
                s += f"   decided {right:6.3f}   unk {unk:6.3f}   wrong {1 - right - unk:6.3f}"
            out.append(s)
        return out


def _label_index(ranking, names: Sequence[str]) -> int:
    return -1 if ranking.label == UNKNOWN else list(names).index(ranking.label)


def _combined(orb: np.ndarray, col: np.ndarray, how: str) -> np.ndarray:
    def norm(s: np.ndarray) -> np.ndarray:
        return s / s.max() if s.max() > 0 else s

    if how == "sum":
        return orb + col
    if how == "norm_weighted":  # the vote's default weights (orb 0.6, colour 0.4) on per-cue max-normalised scores
        return 0.6 * norm(orb) + 0.4 * norm(col)
    if how == "product":
        return (orb + 1e-3) * col
    raise ValueError(how)


def evaluate(
    cfg: OcularConfig,
    learned: dict[str, list[tuple[np.ndarray, np.ndarray | None]]],
    queries: list[tuple[str, np.ndarray, np.ndarray | None]],
    alternatives: bool,
) -> Tally:
    """Learn ``learned`` (name -> [(crop, mask)]) and tally every query (name, crop, mask)."""
    names = list(learned)
    orb_views = {k: [extract_orb(c, m, cfg.orb).descriptors for c, m in vs] for k, vs in learned.items()}
    col_views = {k: [colour_histogram(c, m, cfg.colour) for c, m in vs] for k, vs in learned.items()}
    oindex = OrbIndex.build(orb_views, cfg.matching)
    last = OrbIndex.build({k: vs[-1:] for k, vs in orb_views.items()}, cfg.matching)
    other = "flann_lsh" if cfg.matching.orb_matcher == "bruteforce" else "bruteforce"
    alt = OrbIndex.build(orb_views, dataclasses.replace(cfg.matching, orb_matcher=other))
    cindex = ColourIndex.build(col_views, cfg.matching)
    metric_idx = {mt: ColourIndex.build(col_views, dataclasses.replace(cfg.matching, colour_metric=mt))
                  for mt in ("bhattacharyya", "chi2", "intersection")}
    per_view_keys = [(k, i) for k in names for i in range(len(orb_views[k]))]
    pv_index = OrbIndex.build({f"{k}#{i}": [orb_views[k][i]] for k, i in per_view_keys},
                              dataclasses.replace(cfg.matching, orb_matcher="bruteforce"))  # exact, for fairness
    owner = np.array([names.index(k) for k, _ in per_view_keys])
    t = Tally()
    for truth_name, crop, mask in queries:
        truth = names.index(truth_name)
        t.n += 1
        q = extract_orb(crop, mask, cfg.orb).descriptors
        h = colour_histogram(crop, mask, cfg.colour)
        r_orb, r_col = oindex.rank(q), cindex.rank(h)
        s_orb, s_col = oindex.scores(q), cindex.scores(h)
        t.add(f"orb[{cfg.matching.orb_matcher}]", s_orb, truth, _label_index(r_orb, names))
        t.add(f"colour[{cfg.matching.colour_metric}]", s_col, truth, _label_index(r_col, names))
        for how in ("sum", "norm_weighted", "product"):
            t.add(f"orb+colour:{how}", _combined(s_orb, s_col, how), truth)
        if not alternatives:
            continue
        t.add(f"orb[{other}]", alt.scores(q), truth, _label_index(alt.rank(q), names))
        t.add("orb:last_view", last.scores(q), truth)
        for name, s in orb_alternatives(pv_index.knn(q), owner, len(names), cfg.matching).items():
            t.add(f"orb:{name}", s, truth)
        for mt, idx in metric_idx.items():
            t.add(f"colour:{mt}", idx.scores(h), truth, _label_index(idx.rank(h), names))
    return t


def accuracy(cfg: OcularConfig, alternatives: bool) -> None:
    views = lmo.read_manifest(DATA / "lmo")
    loaded = {(v.object, v.view): lmo.load_view(v, MIN_SIDE) for v in views}
    print(f"LM-O: {len(views)} views of {len(lmo.by_object(views))} objects, crops upscaled to >= {MIN_SIDE} px, "
          f"chance 0.125")
    for n_learn in (1, 5, 10):
        learned, queries = lmo.learn_query_split(views, n_learn)
        lv = {k: [loaded[(v.object, v.view)] for v in vs] for k, vs in learned.items()}
        for subset, qs in (("all queries", queries), ("visib>=0.5", [v for v in queries if v.visib_fract >= 0.5])):
            qq = [(v.object, *loaded[(v.object, v.view)]) for v in qs]
            t = evaluate(cfg, lv, qq, alternatives)
            print(f"  learn {n_learn:2d} views/object, {subset} ({t.n}):")
            print("\n".join(t.lines()))
    frames = core50.read_manifest(DATA / "core50")
    crops = {f.row: core50.load_crop(f, MIN_SIDE) for f in frames}

    def prep(f: core50.Core50Frame) -> tuple[np.ndarray, None]:
        return crops[f.row], None

    learned, queries = core50.cross_session_split(frames)
    lv = {str(k): [prep(f) for f in fs] for k, fs in learned.items()}
    t = evaluate(cfg, lv, [(str(f.object_id), *prep(f)) for f in queries], alternatives)
    print(f"CORe50: learn from the first session ({len(lv)} objects, chance {1 / len(lv):.3f}), query later "
          f"sessions ({t.n}), whole crop (no mask):")
    print("\n".join(t.lines()))
    # leave the query's session out: learn every other session of every object
    t_all = None
    for q in queries + [f for fs in learned.values() for f in fs]:
        others = {str(k): [prep(f) for f in fs if f.session != q.session]
                  for k, fs in core50.sessions_by_object(frames).items()}
        others = {k: v for k, v in others.items() if v}
        if str(q.object_id) not in others:
            continue
        tq = evaluate(cfg, others, [(str(q.object_id), *prep(q))], False)
        if t_all is None:
            t_all = tq
        else:
            t_all.n += tq.n
            for d_all, d_q in ((t_all.top1, tq.top1), (t_all.decided, tq.decided), (t_all.unknown, tq.unknown)):
                for k, v in d_q.items():
                    d_all[k] = d_all.get(k, 0) + v
    if t_all is not None:
        print(f"CORe50: learn every session but the query's ({t_all.n} queries, ~35 objects):")
        print("\n".join(t_all.lines()))


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--accuracy", action="store_true", help="recognition accuracy on LM-O and CORe50")
    ap.add_argument("--no-alternatives", action="store_true", help="with --accuracy: only the shipped designs")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="config override")
    args = ap.parse_args(argv)
    try:
        cfg = apply_sets(OcularConfig(), args.set)  # the CLI's: all overrides applied together, checked once
    except UserError as exc:
        raise SystemExit(str(exc)) from None
    for section in (cfg.orb, cfg.colour):
        print(f"{type(section).__name__}: {dataclasses.asdict(section)}")
    print("MatchingConfig(2D): " + ", ".join(f"{k}={v}" for k, v in dataclasses.asdict(cfg.matching).items()
                                               if not k.startswith("shape")))
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads; times are medians per call")
    if args.accuracy:
        if not (DATA / "lmo").is_dir():
            raise SystemExit(f"real data not found at {DATA}")
        accuracy(cfg, not args.no_alternatives)
    else:
        timings(cfg)


if __name__ == "__main__":
    main()
