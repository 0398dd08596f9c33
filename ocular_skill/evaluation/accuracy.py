"""Recognition accuracy on real datasets through the skill's own code path: ``ocular bench accuracy``.

Every figure here is the product's figure: each sample is described by the pipeline's
:func:`~ocular_skill.perception.pipeline.describe_2d` / :func:`~ocular_skill.perception.pipeline.describe_3d`,
the learned views are committed to a real :class:`~ocular_skill.store.ObjectStore` (in a temporary directory),
ranked by the tree's :class:`~ocular_skill.perception.pipeline.StoreIndex` (with its calibration, refreshed
from that store) and decided by the tree's :class:`~ocular_skill.perception.vote.Vote` with the configuration
as loaded; only ``vote.window`` (``--window``, default 1: one frame decides) and ``vote.min_frames`` (1) are set
by the benchmark, because a dataset's queries are single frames, not 30 Hz video.

Protocols (:func:`~ocular_skill.evaluation.accuracy_splits.make_splits`)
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
Metrics (per number of views and modality, pooled over splits/rounds; :func:`.accuracy_scoring.score`)
    Confusion matrix over the learned objects and ``unknown`` (rows true, columns answered), per-object precision,
    recall and F1, ``macro_f1`` (mean F1 over learned objects) and ``macro_f1_with_unknown``, ``top1`` (share of
    known queries whose highest fused score is the true object, whatever the decision), ``unknown_rate`` (all
    queries answered ``unknown``), ``known_rejected`` and ``unseen_unknown`` (the open-set rates), and
    ``ms_per_query`` (ranking with every cue + the vote, descriptors excluded). The open protocol also gives each
    split's macro F1 and rates, their mean and standard deviation. A figure with nothing to count is None (null
    in the JSON), never 0: with no queries at all (``--views`` at or above every object's views, or ``cross`` on
    objects seen in one session) every figure, and the report says why there was nothing to query.

Descriptors (:mod:`~ocular_skill.evaluation.accuracy_describe`) are cached (``--cache DIR``, default
``$TMPDIR/ocular-accuracy-cache``) keyed by the files (path, size, mtime), the box and the descriptor
configuration, so a second run only matches.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.config import OcularConfig
from ocular_skill.evaluation.accuracy_describe import Described, describe_dataset, describe_sightings
from ocular_skill.evaluation.accuracy_report import AccuracyReport
from ocular_skill.evaluation.accuracy_scoring import Answers, results_for
from ocular_skill.evaluation.accuracy_splits import PROTOCOLS, Split, make_splits, no_queries_reason
from ocular_skill.evaluation.datasets.samples import Dataset
from ocular_skill.perception.calibration import calibrates
from ocular_skill.perception.pipeline import Features3D, StoreIndex, descriptor_params, make_view, sightings_per_view
from ocular_skill.perception.vote import Vote
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import UNKNOWN, Ranking, Sighting
from ocular_skill.vocabulary import SHAPE_DESCRIPTOR_BINS

MODALITY_CUES: dict[str, tuple[str, ...]] = {
    "orb": ("orb",),
    "colour": ("colour",),
    "2d": ("orb", "colour"),
    "3d": ("shape",),
    "fused": ("orb", "colour", "shape"),
}
"""Each modality and the cues its vote is fed."""


# -------------------------------------------------------------------------------------------------- running
def _empty_3d(cfg: OcularConfig) -> Features3D:
    kind = cfg.shape.descriptor
    return Features3D(np.zeros((0, SHAPE_DESCRIPTOR_BINS[kind]), np.float32), kind, 0)


def learn_store(directory: Path, learn: Mapping[str, Sequence[int]], described: Mapping[int, Described],
                cfg: OcularConfig, sightings: Mapping[int, list[Sighting]] | None = None) -> ObjectStore:
    """A real object store in ``directory`` with every object's learned views, committed as the tree commits: with
    the first ``sightings_per_view`` of each view's ``sightings`` (sample index -> its synthetic sightings),
    view-major, when every view has them."""
    store = ObjectStore(directory)
    params = descriptor_params(cfg)
    for name, idx in learn.items():
        views = []
        for k, i in enumerate(idx):
            d = described[i]
            views.append(make_view(d.f2d, d.f3d if d.f3d is not None else _empty_3d(cfg), float(k), d.mirrored))
        per = sightings_per_view(cfg, len(idx))
        each = [list((sightings or {}).get(i, ()))[:per] for i in idx]
        seen = [s for e in each for s in e] if per and all(len(e) == per for e in each) else []
        store.commit(ObjectModel(name=name, views=views, params=params, sightings=seen))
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
    sightings: Mapping[int, list[Sighting]] | None = None,
) -> None:
    """Learn ``split`` into a fresh store, rank and vote every query, and append the answers. ``sightings``: sample
    index -> synthetic sightings of it, stored with the objects learned from it (as the tree does)."""
    store = learn_store(workdir / f"store{index_no}", split.learn, described, cfg, sightings)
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
    no_queries: dict[int, str] = {}
    with tempfile.TemporaryDirectory(prefix="ocular-accuracy-") as tmp:
        for n in views:
            runs = make_splits(dataset, described, protocol, n, unseen=unseen, splits=splits, seed=seed)
            if not any(split.queries for split in runs):
                no_queries[n] = no_queries_reason(dataset, described, protocol, n)
            learned = {i for split in runs for ix in split.learn.values() for i in ix}
            sightings = describe_sightings(dataset, learned, cfg, foreground=foreground, cache=cache) \
                if learned and calibrates(cfg) and cfg.vote.calibration_sightings > 0 else {}
            answers = Answers()
            for k, split in enumerate(runs):
                if progress is not None:
                    progress(f"{dataset.name} {protocol} {n} view(s): {split.name} ({len(split.queries)} queries)")
                run_split(split, k, dataset, described, bench_cfg, modalities, answers, Path(tmp) / f"v{n}",
                          sightings)
            results += results_for(answers, n, modalities, len(runs))
            calibrations[n] = answers.calibrations
    vc = bench_cfg.vote
    config = {"vote": dataclasses.asdict(vc), "matching": dataclasses.asdict(cfg.matching),
              "descriptors": descriptor_params(cfg)}
    return AccuracyReport(dataset.name, str(dataset.root), protocol, window, foreground, results,
                          [*dataset.skipped, *skipped], dataset.clipped, len(dataset.samples), dataset.objects,
                          has_depth, config, calibrations, describe_seconds, no_queries, dataset.columns())
