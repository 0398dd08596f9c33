"""Recognition accuracy on real datasets through the skill's own code path: ``ocular bench accuracy``.

Every figure here is the product's figure: each sample is described by the pipeline's
:func:`~ocular_skill.perception.pipeline.describe_2d` / :func:`~ocular_skill.perception.pipeline.describe_3d`,
the learned views are committed to a real :class:`~ocular_skill.store.ObjectStore` (in a temporary directory),
ranked by the tree's :class:`~ocular_skill.perception.pipeline.StoreIndex` (with its calibration, refreshed
from that store) and decided by the tree's :class:`~ocular_skill.perception.vote.Vote` with the configuration
as loaded; only ``vote.window`` (``--window``, default 1: one frame decides) and ``vote.min_frames`` (1) are set
by the benchmark, because a dataset's queries are single frames, not 30 Hz video.

Protocols (:func:`make_splits`)
    ``same``: per object, N views spread evenly over its views (sorted by session, then the dataset's order:
    azimuth for LM-O, the view number otherwise) are learned; every other view is a query (the thesis' setting).
    ``cross``: per round ``r``, each object learns N views spread over its ``r``-th session (sessions sorted;
    ``r`` modulo the object's sessions; rounds = the most sessions any object has) and its views from every
    other session are queries; objects seen in one session only are learned but give no queries. A dataset with
    a declared learning session (the synthetic one) has one round learning from it; objects never in it are
    unseen (their queries' truth is ``unknown``).
    ``open``: ``--splits`` seeded random choices of ``--unseen`` objects that are not learned; the others learn N
    views as in ``same``; every view of an unseen object is a query whose right answer is ``unknown``.
Modalities (:data:`MODALITY_CUES`)
    ``orb``, ``colour`` and ``3d`` (the shape cue, only where the dataset has depth): that cue alone through the
    vote; ``2d``: ORB and colour fused by the vote; ``fused``: every cue the query has (= ``2d`` without depth).
    With ``--window W`` > 1 the vote of a query keeps the predictions of the last W queries of the same object
    and session in view order (the tree's window over the frames of one held object).
Metrics (per number of views and modality, pooled over splits/rounds; :func:`score`)
    Confusion matrix over the learned objects and ``unknown`` (rows true, columns answered), per-object precision,
    recall and F1, ``macro_f1`` (mean F1 over learned objects) and ``macro_f1_with_unknown``, ``top1`` (share of
    known queries whose highest fused score is the true object, whatever the decision), ``unknown_rate`` (all
    queries answered ``unknown``), ``known_rejected`` and ``unseen_unknown`` (the open-set rates), and
    ``ms_per_query`` (ranking with every cue + the vote, descriptors excluded). The open protocol also gives each
    split's macro F1 and rates, their mean and standard deviation.

Descriptors are cached (``--cache DIR``, default ``$TMPDIR/ocular-accuracy-cache``) keyed by the files (path, size,
mtime), the box and the descriptor configuration, so a second run only matches.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pickle
import statistics
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.config import OcularConfig
from ocular_skill.evaluation.datasets.samples import Dataset, Sample, Skipped, load_sample
from ocular_skill.evaluation.scoring import class_scores, confusion_matrix
from ocular_skill.perception.features2d import OrbFeatures
from ocular_skill.perception.foreground import METHODS as FOREGROUND_METHODS
from ocular_skill.perception.foreground import foreground_mask
from ocular_skill.perception.pipeline import (
    Features2D,
    Features3D,
    StoreIndex,
    describe_2d,
    describe_3d,
    descriptor_params,
    make_view,
)
from ocular_skill.perception.roi import Roi
from ocular_skill.perception.vote import Vote
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import UNKNOWN, Ranking
from ocular_skill.vocabulary import SHAPE_DESCRIPTOR_BINS

PROTOCOLS = ("same", "cross", "open")
MODALITY_CUES: dict[str, tuple[str, ...]] = {
    "orb": ("orb",),
    "colour": ("colour",),
    "2d": ("orb", "colour"),
    "3d": ("shape",),
    "fused": ("orb", "colour", "shape"),
}
"""Each modality and the cues its vote is fed."""

CACHE_VERSION = 1


# ------------------------------------------------------------------------------------------------ descriptors
@dataclass(frozen=True)
class Described:
    """One sample's descriptors: 2D always, 3D only with depth (and enough points)."""

    f2d: Features2D
    f3d: Features3D | None


def _file_id(path: Path | None) -> str:
    if path is None:
        return "-"
    st = path.stat()
    return f"{path}:{st.st_size}:{st.st_mtime_ns}"


def _sample_key(sample: Sample, params: str, foreground: str) -> str:
    text = "|".join([sample.key, _file_id(sample.rgb), _file_id(sample.mask), _file_id(sample.depth), params,
                     foreground if sample.mask is None else "mask"])
    return hashlib.sha1(text.encode()).hexdigest()


def _roi(crop: np.ndarray, mask: np.ndarray | None, points: np.ndarray | None, n_raw: int) -> Roi:
    """A valid ROI holding a dataset crop (and its points): what the tree's ROI stage hands the descriptors."""
    pts = np.zeros((0, 3), np.float32) if points is None else points
    full = np.full(crop.shape[:2], 255, np.uint8) if mask is None else mask
    return Roi(points=pts, colors=np.zeros((len(pts), 3), np.uint8), n_points_raw=n_raw,
               box_min=np.zeros(3), box_max=np.zeros(3), bbox=(0, 0, crop.shape[1], crop.shape[0]), crop=crop,
               mask=full, scale=1.0, valid=True, has_crop=True)


def describe_sample(sample: Sample, cfg: OcularConfig, foreground: str = "grabcut") -> Described:
    """Load ``sample`` as the ROI stage would and describe it with the pipeline's own functions.

    Without a mask (neither in the data nor from depth) the crop is masked by ``foreground`` (see
    :mod:`ocular_skill.perception.foreground`); with depth and at least ``roi.min_points`` points it also gets
    3D descriptors."""
    loaded = load_sample(sample, cfg.roi)
    mask = loaded.mask
    if mask is None:
        mask = foreground_mask(loaded.crop, foreground)  # type: ignore[arg-type]
    roi = _roi(loaded.crop, mask, loaded.points, loaded.n_points_raw)
    f2d = describe_2d(roi, cfg)
    f3d = None
    if loaded.points is not None and loaded.n_points_raw >= cfg.roi.min_points:
        f3d = describe_3d(roi, cfg)
    return Described(f2d, f3d)


def _pack(d: Described) -> tuple[Any, ...]:
    f3 = d.f3d
    return (d.f2d.orb.keypoints, d.f2d.orb.descriptors, d.f2d.colour,
            None if f3 is None else (f3.shape, f3.kind, f3.n_points))


def _unpack(t: tuple[Any, ...]) -> Described:
    kp, desc, colour, f3 = t
    f3d = None if f3 is None else Features3D(f3[0], f3[1], f3[2])
    return Described(Features2D(OrbFeatures(kp, desc), colour), f3d)


def default_cache() -> Path:
    return Path(tempfile.gettempdir()) / "ocular-accuracy-cache"


def describe_dataset(
    dataset: Dataset,
    cfg: OcularConfig,
    *,
    foreground: str = "grabcut",
    cache: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[dict[int, Described], list[Skipped]]:
    """Descriptors of every sample (index -> :class:`Described`); a sample that cannot be loaded is skipped with
    its row and the reason, never fatal. ``cache``: a folder for the descriptor cache (None: no cache)."""
    if foreground not in FOREGROUND_METHODS:
        raise ValueError(f"foreground must be one of {', '.join(FOREGROUND_METHODS)}, got {foreground!r}")
    params = json.dumps(descriptor_params(cfg), sort_keys=True)
    stored: dict[str, tuple[Any, ...]] = {}
    cache_file = None
    if cache is not None:
        digest = hashlib.sha1(f"{CACHE_VERSION}|{dataset.root.resolve()}|{params}|{foreground}".encode()).hexdigest()
        cache_file = cache / f"{dataset.name}-{digest[:16]}.pkl"
        if cache_file.is_file():
            try:
                with cache_file.open("rb") as f:
                    stored = pickle.load(f)
            except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError):
                stored = {}
    out: dict[int, Described] = {}
    skipped: list[Skipped] = []
    new = 0
    last = time.monotonic()
    for i, sample in enumerate(dataset.samples):
        try:
            key = _sample_key(sample, params, foreground)
        except OSError as exc:
            skipped.append(Skipped(sample.where, f"cannot read: {exc}"))
            continue
        if key in stored:
            out[i] = _unpack(stored[key])
            continue
        try:
            d = describe_sample(sample, cfg, foreground)
        except (OSError, ValueError) as exc:
            skipped.append(Skipped(sample.where, str(exc)))
            continue
        out[i] = d
        stored[key] = _pack(d)
        new += 1
        if progress is not None and time.monotonic() - last > 5:
            progress(f"described {i + 1} of {len(dataset.samples)} samples of {dataset.name}")
            last = time.monotonic()
    if cache_file is not None and new:
        cache_file.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache_file.with_suffix(".tmp")
        with tmp.open("wb") as f:
            pickle.dump(stored, f, protocol=pickle.HIGHEST_PROTOCOL)
        tmp.replace(cache_file)
    return out, skipped


# ----------------------------------------------------------------------------------------------------- splits
@dataclass(frozen=True)
class Split:
    """What one run learns (object -> sample indices) and queries (sample indices), and which objects are
    unseen (not learned: their queries' right answer is unknown)."""

    name: str
    learn: dict[str, list[int]]
    queries: list[int]
    unseen: frozenset[str] = frozenset()


def spread(indices: Sequence[int], n: int, key: Callable[[int], Any]) -> list[int]:
    """``n`` of ``indices`` evenly spread in ``key`` order (deterministic): every len/n-th; all if fewer."""
    if n <= 0:
        raise ValueError(f"views must be >= 1, got {n}")
    ordered = sorted(indices, key=key)
    if n >= len(ordered):
        return ordered
    return [ordered[(i * len(ordered)) // n] for i in range(n)]


def _by_object(dataset: Dataset, usable: Mapping[int, Any]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for i, s in enumerate(dataset.samples):
        if i in usable:
            out.setdefault(s.object, []).append(i)
    return out


def make_splits(
    dataset: Dataset,
    usable: Mapping[int, Any],
    protocol: str,
    views: int,
    *,
    unseen: int = 2,
    splits: int = 5,
    seed: int = 0,
) -> list[Split]:
    """The runs of ``protocol`` with ``views`` learned views per object (module doc), over the usable samples."""
    samples = dataset.samples
    objects = _by_object(dataset, usable)

    def order(i: int) -> tuple[Any, ...]:
        s = samples[i]
        return (s.session, s.order, s.view)

    if protocol == "same":
        learn = {o: spread(ix, views, order) for o, ix in objects.items()}
        taken = {i for ix in learn.values() for i in ix}
        return [Split("same", learn, sorted(i for ix in objects.values() for i in ix if i not in taken))]
    if protocol == "open":
        names = sorted(objects)
        if not 1 <= unseen < len(names):
            raise ValueError(f"open set needs 1 <= unseen < objects ({len(names)}), got unseen {unseen}")
        rng = np.random.default_rng(seed)
        out = []
        for k in range(splits):
            hidden = frozenset(str(x) for x in rng.choice(names, size=unseen, replace=False))
            learn = {o: spread(objects[o], views, order) for o in names if o not in hidden}
            taken = {i for ix in learn.values() for i in ix}
            queries = sorted(i for ix in objects.values() for i in ix if i not in taken)
            out.append(Split(f"open{k}:{'+'.join(sorted(hidden))}", learn, queries, hidden))
        return out
    if protocol == "cross":
        sessions = {o: sorted({samples[i].session for i in ix}, key=_session_key) for o, ix in objects.items()}
        if dataset.learn_session is not None:
            ls = dataset.learn_session
            learn = {o: spread([i for i in ix if samples[i].session == ls], views, order)
                     for o, ix in objects.items() if ls in sessions[o]}
            hidden = frozenset(o for o in objects if o not in learn)
            queries = sorted(i for ix in objects.values() for i in ix if samples[i].session != ls)
            return [Split(f"cross:learn {ls}", learn, queries, hidden)]
        rounds = max((len(v) for v in sessions.values()), default=0)
        out = []
        for r in range(rounds):
            learn, queries = {}, []
            for o, ix in objects.items():
                ls = sessions[o][r % len(sessions[o])]
                learn[o] = spread([i for i in ix if samples[i].session == ls], views, order)
                queries += [i for i in ix if samples[i].session != ls]
            out.append(Split(f"cross{r}", learn, sorted(queries)))
        return out
    raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")


def _session_key(session: str) -> tuple[int, Any]:
    return (0, int(session)) if session.isdigit() else (1, session)


# -------------------------------------------------------------------------------------------------- running
@dataclass
class Answers:
    """Per modality, one entry per query: the true class, the answer, the best-scored object (None: nothing
    scored) and the split it came from; plus the seconds spent ranking and voting."""

    true: list[str] = field(default_factory=list)
    split: list[int] = field(default_factory=list)
    predicted: dict[str, list[str]] = field(default_factory=dict)
    top1: dict[str, list[str | None]] = field(default_factory=dict)
    seconds: float = 0.0
    learned: set[str] = field(default_factory=set)
    calibrations: list[dict[str, Any]] = field(default_factory=list)


def _empty_3d(cfg: OcularConfig) -> Features3D:
    kind = cfg.shape.descriptor
    return Features3D(np.zeros((0, SHAPE_DESCRIPTOR_BINS[kind]), np.float32), kind, 0)


def learn_store(directory: Path, learn: Mapping[str, Sequence[int]], described: Mapping[int, Described],
                cfg: OcularConfig) -> ObjectStore:
    """A real object store in ``directory`` with every object's learned views, committed as the tree commits."""
    store = ObjectStore(directory)
    params = descriptor_params(cfg)
    for name, idx in learn.items():
        views = []
        for k, i in enumerate(idx):
            d = described[i]
            views.append(make_view(d.f2d, d.f3d if d.f3d is not None else _empty_3d(cfg), float(k)))
        store.commit(ObjectModel(name=name, views=views, params=params))
    return store


def benchmark_config(cfg: OcularConfig, window: int) -> OcularConfig:
    """``cfg`` with the vote deciding over ``window`` queries and from the first prediction on."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    return dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, window=window, min_frames=1))


def run_split(
    split: Split,
    index_no: int,
    dataset: Dataset,
    described: Mapping[int, Described],
    cfg: OcularConfig,
    modalities: Sequence[str],
    answers: Answers,
    workdir: Path,
) -> None:
    """Learn ``split`` into a fresh store, rank and vote every query, and append the answers."""
    store = learn_store(workdir / f"store{index_no}", split.learn, described, cfg)
    index = StoreIndex(cfg)
    index.refresh(store)
    calibration = index.calibration
    answers.calibrations.append({"split": split.name, **calibration.summary()})
    answers.learned |= set(split.learn)
    texture = dict(index.texture) if cfg.vote.adaptive else None
    samples = dataset.samples
    groups: dict[tuple[str, str], list[int]] = {}
    for i in split.queries:
        groups.setdefault((samples[i].object, samples[i].session), []).append(i)
    for key in sorted(groups):
        votes = {m: Vote(cfg.vote, cfg.matching) for m in modalities}
        for step, i in enumerate(sorted(groups[key], key=lambda i: (samples[i].view, samples[i].order))):
            d = described[i]
            t0 = time.perf_counter()
            rankings: dict[str, Ranking] = {}
            rankings["orb"], rankings["colour"] = index.rank_2d(d.f2d)
            if d.f3d is not None:
                rankings["shape"] = index.rank_3d(d.f3d)
            for m in modalities:
                vote = votes[m]
                for cue in MODALITY_CUES[m]:
                    if cue in rankings:
                        vote.add_ranking(rankings[cue], float(step))
                decision = vote.decide(texture, calibration)
                answers.predicted.setdefault(m, []).append(decision.label)
                best = max(decision.scores.items(), key=lambda kv: (kv[1], kv[0]), default=(None, 0.0))
                answers.top1.setdefault(m, []).append(best[0] if best[1] > 0 else None)
            answers.seconds += time.perf_counter() - t0
            obj = samples[i].object
            answers.true.append(UNKNOWN if obj in split.unseen or obj not in split.learn else obj)
            answers.split.append(index_no)


# -------------------------------------------------------------------------------------------------- scoring
def _rates(true: Sequence[str], pred: Sequence[str]) -> dict[str, float | None]:
    known = [p for t, p in zip(true, pred, strict=True) if t != UNKNOWN]
    unseen = [p for t, p in zip(true, pred, strict=True) if t == UNKNOWN]
    return {
        "unknown_rate": sum(p == UNKNOWN for p in pred) / len(pred) if pred else None,
        "known_rejected": sum(p == UNKNOWN for p in known) / len(known) if known else None,
        "unseen_unknown": sum(p == UNKNOWN for p in unseen) / len(unseen) if unseen else None,
    }


def score(true: Sequence[str], pred: Sequence[str], top1: Sequence[str | None],
          learned: Sequence[str]) -> dict[str, Any]:
    """Confusion matrix, per-object precision/recall/F1, macro F1 (with and without unknown), top-1, rates."""
    names = sorted(set(learned))
    extra = sorted({p for p in pred if p not in names and p != UNKNOWN} | {t for t in true if t not in names
                                                                          and t != UNKNOWN})
    labels = [*names, *extra, UNKNOWN]
    m = confusion_matrix(true, pred, labels)
    per = class_scores(m, labels)

    def mean_f1(keys: Sequence[str]) -> float | None:
        vals = [per[k].f1 for k in keys if not per[k].f1_undefined]
        return sum(vals) / len(vals) if vals else None

    known = [(t, b) for t, b in zip(true, top1, strict=True) if t != UNKNOWN]
    return {
        "macro_f1": mean_f1(names),
        "macro_f1_with_unknown": mean_f1([*names, UNKNOWN]),
        "top1": sum(t == b for t, b in known) / len(known) if known else None,
        **_rates(true, pred),
        "n_queries": len(true),
        "per_object": {k: {"precision": per[k].precision, "recall": per[k].recall, "f1": per[k].f1,
                           "support": per[k].support} for k in labels},
        "confusion": m.tolist(),
        "labels": labels,
    }


def _spread(values: Sequence[float | None]) -> dict[str, float] | None:
    v = [x for x in values if x is not None]
    if not v:
        return None
    return {"mean": statistics.fmean(v), "std": statistics.pstdev(v) if len(v) > 1 else 0.0,
            "min": min(v), "max": max(v)}


def results_for(answers: Answers, views: int, modalities: Sequence[str], n_splits: int) -> list[dict[str, Any]]:
    """One result row per modality (pooled), with per-split spread when there are several splits."""
    rows = []
    n = len(answers.true)
    for mod in modalities:
        pred, top1 = answers.predicted.get(mod, []), answers.top1.get(mod, [])
        row: dict[str, Any] = {"views": views, "modality": mod,
                               **score(answers.true, pred, top1, sorted(answers.learned)),
                               "ms_per_query": 1e3 * answers.seconds / n if n else None}
        if n_splits > 1:
            per_split = []
            for k in range(n_splits):
                sel = [j for j in range(n) if answers.split[j] == k]
                if not sel:
                    continue
                t = [answers.true[j] for j in sel]
                p = [pred[j] for j in sel]
                b = [top1[j] for j in sel]
                learned = sorted({x for x in t if x != UNKNOWN})
                s = score(t, p, b, learned)
                per_split.append({k2: s[k2] for k2 in ("macro_f1", "macro_f1_with_unknown", "top1", "unknown_rate",
                                                        "known_rejected", "unseen_unknown")})
            row["splits"] = per_split
            row["spread"] = {k2: _spread([s[k2] for s in per_split]) for k2 in per_split[0]} if per_split else {}
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------------------------ run
@dataclass
class AccuracyReport:
    """Everything one ``ocular bench accuracy`` run measured (:meth:`to_json` is the issue's JSON)."""

    dataset: str
    root: str
    protocol: str
    window: int
    foreground: str
    results: list[dict[str, Any]]
    skipped: list[Skipped]
    clipped: int
    n_samples: int
    objects: list[str]
    has_depth: bool
    config: dict[str, Any]
    calibrations: dict[int, list[dict[str, Any]]]
    describe_seconds: float

    def to_json(self) -> dict[str, Any]:
        return {
            "dataset": self.dataset,
            "root": self.root,
            "protocol": self.protocol,
            "window": self.window,
            "foreground": self.foreground,
            "samples": self.n_samples,
            "objects": self.objects,
            "has_depth": self.has_depth,
            "skipped": [{"where": s.where, "reason": s.reason} for s in self.skipped],
            "clipped": self.clipped,
            "config": self.config,
            "results": self.results,
            "calibration": {str(k): v for k, v in self.calibrations.items()},
        }


def run_accuracy(
    dataset: Dataset,
    cfg: OcularConfig,
    *,
    views: Sequence[int] = (1, 5, 10),
    protocol: str = "same",
    window: int = 1,
    unseen: int = 2,
    splits: int = 5,
    seed: int = 0,
    foreground: str = "grabcut",
    cache: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> AccuracyReport:
    """Describe ``dataset`` (cached), then for every number of ``views`` learn, rank and vote each split of
    ``protocol`` and score every modality (module doc)."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    t0 = time.perf_counter()
    described, skipped = describe_dataset(dataset, cfg, foreground=foreground, cache=cache, progress=progress)
    describe_seconds = time.perf_counter() - t0
    bench_cfg = benchmark_config(cfg, window)
    has_depth = any(d.f3d is not None for d in described.values())
    modalities = ["orb", "colour", "2d", *(["3d"] if has_depth else []), "fused"]
    results: list[dict[str, Any]] = []
    calibrations: dict[int, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory(prefix="ocular-accuracy-") as tmp:
        for n in views:
            runs = make_splits(dataset, described, protocol, n, unseen=unseen, splits=splits, seed=seed)
            answers = Answers()
            for k, split in enumerate(runs):
                if progress is not None:
                    progress(f"{dataset.name} {protocol} {n} view(s): {split.name} ({len(split.queries)} queries)")
                run_split(split, k, dataset, described, bench_cfg, modalities, answers, Path(tmp) / f"v{n}")
            results += results_for(answers, n, modalities, len(runs))
            calibrations[n] = answers.calibrations
    vc = bench_cfg.vote
    config = {"vote": dataclasses.asdict(vc), "matching": dataclasses.asdict(cfg.matching),
              "descriptors": descriptor_params(cfg)}
    return AccuracyReport(dataset.name, str(dataset.root), protocol, window, foreground, results,
                          [*dataset.skipped, *skipped], dataset.clipped, len(dataset.samples), dataset.objects,
                          has_depth, config, calibrations, describe_seconds)


# --------------------------------------------------------------------------------------------------- output
def _f(x: float | None, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def format_report(report: AccuracyReport) -> str:
    """The report as text: what was read, the skipped rows, one table per number of views, per-object F1."""
    lines = [
        f"ocular bench accuracy: {report.dataset} ({report.root}), protocol {report.protocol}, "
        f"vote window {report.window}",
        f"{report.n_samples} samples of {len(report.objects)} objects, {'with' if report.has_depth else 'no'} "
        f"depth; {len(report.skipped)} rows skipped, {report.clipped} boxes clipped to the image"
        + ("" if report.has_depth else "; fused = 2d (no 3D without depth)"),
    ]
    for s in report.skipped[:20]:
        lines.append(f"  skipped {s}")
    if len(report.skipped) > 20:
        lines.append(f"  ... and {len(report.skipped) - 20} more (all in --json)")
    open_set = report.protocol == "open" or any(r.get("unseen_unknown") is not None for r in report.results)
    for n in sorted({r["views"] for r in report.results}):
        rows = [r for r in report.results if r["views"] == n]
        lines.append("")
        lines.append(f"{n} learned view(s) per object, {rows[0]['n_queries']} queries:")
        head = "  modality  macro F1  incl. unknown  top-1  unknown"
        if open_set:
            head += "  unseen->unknown  known rejected"
        lines.append(head + "  ms/query")
        for r in rows:
            line = (f"  {r['modality']:8s}  {_f(r['macro_f1']):>8s}  {_f(r['macro_f1_with_unknown']):>13s}  "
                    f"{_f(r['top1']):>5s}  {_f(r['unknown_rate']):>7s}")
            if open_set:
                line += f"  {_f(r['unseen_unknown']):>15s}  {_f(r['known_rejected']):>14s}"
            lines.append(line + f"  {_f(r['ms_per_query'], 1):>8s}")
            spread = r.get("spread") or {}
            if spread.get("macro_f1"):
                sp = spread["macro_f1"]
                extra = ""
                if spread.get("unseen_unknown"):
                    u, k = spread["unseen_unknown"], spread.get("known_rejected") or {}
                    extra = (f", unseen->unknown {u['mean']:.2f} +- {u['std']:.2f}, known rejected "
                             f"{_f(k.get('mean'))} +- {_f(k.get('std'))}")
                lines.append(f"            over {len(r['splits'])} splits: macro F1 {sp['mean']:.2f} +- "
                             f"{sp['std']:.2f} (min {sp['min']:.2f}){extra}")
    fused = [r for r in report.results if r["modality"] == "fused"]
    if fused:
        names = [x for x in fused[0]["labels"] if x != UNKNOWN]
        lines.append("")
        lines.append("Per object F1 (fused): " + ", ".join(f"{r['views']} view(s)" for r in fused))
        for name in names:
            vals = [r["per_object"].get(name, {}).get("f1") for r in fused]
            lines.append(f"  {name:14s} " + "  ".join(f"{_f(v):>5s}" for v in vals))
    return "\n".join(lines)


def write_plots(report: AccuracyReport, directory: Path) -> list[Path]:
    """Per number of views, every modality's confusion matrix (one PNG); and macro F1 against views."""
    from matplotlib.figure import Figure

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for n in sorted({r["views"] for r in report.results}):
        rows = [r for r in report.results if r["views"] == n]
        k = len(rows[0]["labels"])
        side = max(3.5, 1.2 + 0.35 * k)
        fig = Figure(figsize=(side * len(rows), side + 0.6))
        for ax, r in zip(fig.subplots(1, len(rows), squeeze=False)[0], rows, strict=True):
            m = np.asarray(r["confusion"], float)
            share = np.divide(m, m.sum(1, keepdims=True), out=np.zeros_like(m), where=m.sum(1, keepdims=True) > 0)
            ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
            ax.set_xticks(range(k), r["labels"], rotation=60, ha="right", fontsize=7)
            ax.set_yticks(range(k), r["labels"], fontsize=7)
            if k <= 12:
                for i in range(k):
                    for j in range(k):
                        ax.text(j, i, str(int(m[i, j])), ha="center", va="center", fontsize=7,
                                color="white" if share[i, j] > 0.55 else "black")
            ax.set_title(f"{r['modality']}: macro F1 {_f(r['macro_f1'])}", fontsize=9)
        fig.suptitle(f"{report.dataset}, {report.protocol}, {n} view(s): rows true, columns answered", fontsize=10)
        fig.tight_layout()
        path = directory / f"confusion_{report.protocol}_{n}views.png"
        fig.savefig(path, dpi=90)
        paths.append(path)
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    for mod in dict.fromkeys(r["modality"] for r in report.results):
        pts = [(r["views"], r["macro_f1"]) for r in report.results
               if r["modality"] == mod and r["macro_f1"] is not None]
        if pts:
            ax.plot(*zip(*pts, strict=True), marker="o", label=mod)
    ax.set_xlabel("learned views per object")
    ax.set_ylabel("macro F1")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"{report.dataset}, {report.protocol}, window {report.window}")
    fig.tight_layout()
    path = directory / f"macro_f1_{report.protocol}.png"
    fig.savefig(path, dpi=90)
    paths.append(path)
    return paths
