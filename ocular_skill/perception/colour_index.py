"""Matching a frame's colour histogram against every learned view: the "colour" cue.

The index is built once per change of the object store (:meth:`ColourIndex.build`) and then ranks each frame's
histogram against all objects, returning a :class:`~ocular_skill.types.Ranking` whose ``scores`` list every object
(in [0, 1], higher is better: an object's similarity is the best over its views) and whose label is
:data:`~ocular_skill.types.UNKNOWN` unless the best object reaches ``colour_min_score`` and is clearly ahead of the
second (relative margin ``min_margin``). The ORB cue is :mod:`~ocular_skill.perception.match2d`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ocular_skill.config import MatchingConfig
from ocular_skill.types import Ranking, decide_ranking


def _check_hist(h: np.ndarray, what: str, length: int | None) -> np.ndarray:
    a = np.asarray(h, dtype=np.float64) if isinstance(h, np.ndarray) else None
    if a is None or a.ndim != 1 or a.size == 0:
        raise ValueError(f"{what}: a colour histogram must be a non-empty 1-D array, got {getattr(h, 'shape', h)!r}")
    if length is not None and a.size != length:
        raise ValueError(f"{what}: colour histogram has {a.size} bins, the index has {length}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{what}: colour histogram must be finite and non-negative")
    return a


def _check_hists(rows: Sequence[np.ndarray], views: Mapping[str, Sequence[np.ndarray]]) -> np.ndarray:
    """Every view's histogram (``rows``: ``views``' histograms in order) as one float64 (V, B) array, checked as
    :func:`_check_hist` checks each: on a bad one, its error naming the object and view. A copy (callers
    normalise it in place)."""
    if rows and all(isinstance(h, np.ndarray) and h.ndim == 1 for h in rows) and len({h.size for h in rows}) == 1:
        block = np.array(rows, dtype=np.float64)
        if block.shape[1] > 0 and np.isfinite(block).all() and (block >= 0).all():
            return block
    length = None
    for name, hists in views.items():  # empty, or something is wrong: the first bad view names the error
        for i, h in enumerate(hists):
            length = _check_hist(h, f"ColourIndex: object '{name}' view {i}", length).size
    return np.zeros((0, 0), np.float64)  # no views at all


def colour_similarity(query: np.ndarray, views: np.ndarray, metric: str) -> np.ndarray:
    """Similarity in [0, 1] (1 = identical) of a normalised histogram to each row of ``views`` (V x B).

    bhattacharyya: 1 - sqrt(1 - sum sqrt(q v)) (OpenCV's distance on normalised histograms); chi2: 1 - half the
    symmetric chi-square sum (q - v)^2 / (q + v); intersection: sum min(q, v). An all-zero histogram scores 0.
    """
    q = query[None, :]
    if metric == "bhattacharyya":
        bc = np.sqrt(q * views).sum(axis=1)
        sim = 1.0 - np.sqrt(np.clip(1.0 - bc, 0.0, 1.0))
    elif metric == "chi2":
        s = q + views
        with np.errstate(invalid="ignore", divide="ignore"):
            terms = np.where(s > 0, (q - views) ** 2 / s, 0.0)
        sim = 1.0 - 0.5 * terms.sum(axis=1)
    elif metric == "intersection":
        sim = np.minimum(q, views).sum(axis=1)
    else:
        raise ValueError(f"matching.colour_metric must be bhattacharyya, chi2 or intersection, got {metric!r}")
    empty = (query.sum() <= 0) | (views.sum(axis=1) <= 0)
    return np.where(empty, 0.0, np.clip(sim, 0.0, 1.0))


@dataclass(frozen=True)
class ColourIndex:
    """Every learned view's colour histogram; an object's similarity is the best over its views.

    One matrix-vector product per query for the default metric (Bhattacharyya: the coefficient is
    sqrt(views) @ sqrt(query)), then the best view per object by one segmented maximum.
    """

    objects: tuple[str, ...]
    cfg: MatchingConfig
    _hists: np.ndarray  # V x B, each row normalised to sum 1 (or all zeros), object by object
    _owner: np.ndarray  # V object indices (non-decreasing)
    bins: int
    _sqrt: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))  # sqrt(_hists)
    _empty: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, bool))  # all-zero rows

    @classmethod
    def build(cls, views: Mapping[str, Sequence[np.ndarray]], cfg: MatchingConfig) -> ColourIndex:
        """Index ``views`` (object name -> its views' 1-D histograms, all the same length)."""
        colour_similarity(np.zeros(1), np.zeros((1, 1)), cfg.colour_metric)  # reject a bad metric at build time
        names = [str(name) for name in views]
        rows: list[np.ndarray] = []
        owner: list[int] = []
        for k, hists in enumerate(views.values()):
            rows += hists
            owner += [k] * len(hists)
        hists_arr = _check_hists(rows, views)  # every view at once (one numpy pass, not one per view)
        totals = hists_arr.sum(axis=1, keepdims=True)
        np.divide(hists_arr, totals, out=hists_arr, where=totals > 0)
        owners = np.array(owner, dtype=np.int64)
        bins = hists_arr.shape[1]
        return cls(tuple(names), cfg, hists_arr, owners, bins, np.sqrt(hists_arr), hists_arr.sum(axis=1) <= 0)

    def scores(self, hist: np.ndarray) -> np.ndarray:
        """Per-object best similarity over its views, in ``objects`` order."""
        out = np.zeros(len(self.objects), np.float64)
        if len(self._hists) == 0:
            return out
        q = _check_hist(hist, "ColourIndex.rank query", self.bins)
        total = q.sum()
        if total <= 0:
            return out
        q = q / total
        if self.cfg.colour_metric == "bhattacharyya":
            bc = self._sqrt @ np.sqrt(q)
            sim = np.where(self._empty, 0.0, np.clip(1.0 - np.sqrt(np.clip(1.0 - bc, 0.0, 1.0)), 0.0, 1.0))
        else:
            sim = colour_similarity(q, self._hists, self.cfg.colour_metric)
        starts = np.flatnonzero(np.r_[True, self._owner[1:] != self._owner[:-1]])
        out[self._owner[starts]] = np.maximum.reduceat(sim, starts)
        return out

    def rank(self, hist: np.ndarray) -> Ranking:
        """The "colour" ranking of a frame's histogram; UNKNOWN when none is similar or clear enough."""
        return decide_ranking("colour", self.objects, self.scores(hist), self.cfg.colour_min_score,
                              self.cfg.min_margin)
