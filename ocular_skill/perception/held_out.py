"""Held-out and impostor views: what the calibration (:mod:`~ocular_skill.perception.calibration`) is measured on.

Held-out views (:func:`held_out_scores`). With ``K = min(vote.calibration_folds, most views of any object)`` folds,
fold ``f`` holds out view ``i`` of every object with at least 2 views when ``i % K == f`` (views in learning
order; objects with one view stay learned in every fold and are never held out), builds the recogniser
(:class:`~ocular_skill.perception.pipeline.StoreIndex`, the tree's own, with calibration off) over the views
left, and ranks each held-out view with every cue it has (3D only where the view has descriptors of the
configured kind). A held-out view is a query the skill has never seen, of an object it knows, under the
conditions of learning. Each object holds out at most ``vote.calibration_max_views`` views (its first ones in
fold order), which bounds the cost: one ranking per held-out view and one index build per fold. A held-out view
with synthetic sightings (``model.sightings``: ``len(sightings) // len(views)`` per view, view-major, from
:mod:`~ocular_skill.perception.sightings`) has them ranked in 2D in the same fold: what the view scores under
other conditions than learning's, without itself in the index (the calibration's ORB floors).

Impostor views (:func:`impostor_scores`). Folds over the objects instead: fold ``f`` leaves every ``i``-th object
out (``i % K == f``, ``K = min(vote.calibration_folds, objects)``) and ranks a few of its views against the others.
Such a view is what a never-learned object looks like to the skill; its scores are the open-set side of the
calibration, and exist from the first view of the second object on, when there is nothing to hold out yet. They
matter because colour is an absolute similarity, but ORB's and 3D's are shares of votes between the learned
objects, so an unknown object gives its nearest learned object as high a share as the object's own views do.
Each fold's ORB index starts from the previous one's (its vocabulary is kept, as the tree keeps it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

from ocular_skill.config import OcularConfig, VoteConfig
from ocular_skill.types import Ranking, ScoreRow


class _Model(Protocol):
    __dataclass_fields__: ClassVar[dict[str, Any]]  # a dataclass (dataclasses.replace copies it)
    name: str
    views: list[Any]


class _Ranker(Protocol):
    def refresh(self, store: Any) -> bool: ...
    def rank_2d(self, f2d: Any) -> tuple[Ranking, Ranking]: ...
    def rank_3d(self, f3d: Any) -> Ranking: ...


@dataclass(frozen=True)
class HeldOut:
    """One held-out learned view: its ``object`` and, per cue, every learned object's score for it; ``synthetic``: a
    synthetic sighting (rates the weights, sets no threshold)."""

    object: str
    scores: Mapping[str, Mapping[str, float]]  # per cue a ScoreRow (or a dict)
    synthetic: bool = False


class _Views:
    """A read-only stand-in for the object store over some views of each model (what StoreIndex.refresh reads)."""

    def __init__(self, models: Mapping[str, Any], version: int) -> None:
        self._models = models
        self.version = version

    def items(self) -> list[tuple[str, Any]]:
        return list(self._models.items())


def held_out_scores(
    models: Sequence[tuple[str, _Model]],
    make_index: Callable[[], _Ranker],
    cfg: OcularConfig,
    features_2d: Callable[[Any], Any],
    features_3d: Callable[[Any], Any | None],
    sightings: list[HeldOut] | None = None,
) -> list[HeldOut]:
    """Every held-out view's per-cue scores (module doc). ``make_index()`` gives a fresh recogniser with calibration
    off; ``features_2d`` / ``features_3d`` turn a stored view into the recogniser's query (3D: None when the view
    cannot be ranked in 3D). ``sightings``: when given, the held-out views' sightings ranked in their fold (2D,
    ``synthetic``) are appended to it."""
    vc = cfg.vote
    counts = [len(m.views) for _, m in models]
    if not counts or max(counts) < 2 or vc.calibration_folds < 2:
        return []
    k = min(vc.calibration_folds, max(counts))
    out: list[HeldOut] = []
    for fold in range(k):
        kept: dict[str, Any] = {}
        queries: list[tuple[str, Any]] = []
        seen: list[tuple[str, Any]] = []
        for name, model in models:
            views = list(model.views)
            if len(views) < 2:
                kept[name] = model
                continue
            picked = [i for i in range(len(views)) if i % k == fold and i // k < _per_fold_cap(vc, k, fold)]
            ids = {id(views[i]) for i in picked}
            kept[name] = dataclasses.replace(model, views=[v for v in views if id(v) not in ids])
            queries += [(name, views[i]) for i in picked]
            copies = list(getattr(model, "sightings", ()))
            m = len(copies) // len(views) if sightings is not None and len(copies) % len(views) == 0 else 0
            seen += [(name, copies[i * m + j]) for i in picked for j in range(m)]
        if not queries:
            continue
        out += _fold(make_index, _Views(kept, -1 - fold), queries, features_2d, features_3d, seen, sightings)
    return out


def impostor_scores(
    models: Sequence[tuple[str, _Model]],
    make_index: Callable[[], _Ranker],
    cfg: OcularConfig,
    features_2d: Callable[[Any], Any],
    features_3d: Callable[[Any], Any | None],
) -> list[HeldOut]:
    """Learned views ranked by a recogniser that does not hold their object: what a never-learned object scores
    (module doc). With ``K = min(vote.calibration_folds, objects)`` folds, fold ``f`` leaves out every ``i``-th
    object with ``i % K == f`` (store order) and ranks up to ``ceil(calibration_max_views / K)`` of each one's
    views (spread over them) against the others: ``K`` index builds and at most one query per object per fold,
    fewer than :func:`held_out_scores`. Arguments as there; [] with fewer than two objects."""
    vc = cfg.vote
    if len(models) < 2 or vc.calibration_folds < 2:
        return []
    k = min(vc.calibration_folds, len(models))
    cap = vc.calibration_max_views
    per = -(-cap // k) if cap > 0 else 1 << 30
    out: list[HeldOut] = []
    for fold in range(k):
        kept = {name: m for i, (name, m) in enumerate(models) if i % k != fold}
        queries = [(name, v) for i, (name, m) in enumerate(models) if i % k == fold for v in _spread(m.views, per)]
        if not kept or not queries:
            continue
        out += _fold(make_index, _Views(kept, -101 - fold), queries, features_2d, features_3d)
    return out


def _fold(make_index: Callable[[], _Ranker], views: _Views, queries: Sequence[tuple[str, Any]],
          features_2d: Callable[[Any], Any], features_3d: Callable[[Any], Any | None],
          seen: Sequence[tuple[str, Any]] = (), seen_out: list[HeldOut] | None = None) -> list[HeldOut]:
    """One fold: ``queries`` ranked by a fresh recogniser over ``views``, which is dropped on return, so the next
    fold's ``make_index()`` builds its own without this one alive (and may hand its memory back first); the
    sightings ``seen`` ranked in 2D by it go to ``seen_out``."""
    index = make_index()
    index.refresh(views)
    for name, s in seen:
        orb, colour = index.rank_2d(features_2d(s))
        if seen_out is not None:
            seen_out.append(HeldOut(name, {"orb": ScoreRow(orb.scores), "colour": ScoreRow(colour.scores)}, True))
    return [HeldOut(name, _rank_view(index, view, features_2d, features_3d)) for name, view in queries]


def _spread(views: Sequence[Any], n: int) -> list[Any]:
    """At most ``n`` of ``views``, evenly spread over them (all if there are not more)."""
    if len(views) <= n:
        return list(views)
    return [views[(i * len(views)) // n] for i in range(n)]


def _rank_view(index: _Ranker, view: Any, features_2d: Callable[[Any], Any],
               features_3d: Callable[[Any], Any | None]) -> dict[str, Mapping[str, float]]:
    """Every cue's scores of one stored view against ``index`` (3D only where the view can be ranked in 3D)."""
    orb, colour = index.rank_2d(features_2d(view))
    scores: dict[str, Mapping[str, float]] = {"orb": ScoreRow(orb.scores), "colour": ScoreRow(colour.scores)}
    f3d = features_3d(view)
    if f3d is not None:
        scores["shape"] = ScoreRow(index.rank_3d(f3d).scores)
    return scores


def _per_fold_cap(vc: VoteConfig, k: int, fold: int) -> int:
    """How many views per object fold ``fold`` may hold out so that an object holds out at most
    ``calibration_max_views`` over all folds (folds taken in order)."""
    cap = vc.calibration_max_views
    if cap <= 0:
        return 1 << 30
    return cap // k + (1 if fold < cap % k else 0)
