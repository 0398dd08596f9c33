"""Matching a frame's 2D descriptors against every learned view: the "orb" and "colour" cues.

Both indexes are built once per change of the object store (:meth:`OrbIndex.build`, :meth:`ColourIndex.build`)
and then rank each frame's query against all objects, returning a :class:`~ocular_skill.types.Ranking` whose
``scores`` list every object (in [0, 1], higher is better) and whose label is :data:`UNKNOWN` unless the best
object is above the cue's threshold and clearly ahead of the second (relative margin ``min_margin``).

ORB score ("distinctive matches"): for every query keypoint, find its nearest learned descriptor in each object
(over ALL of that object's views) by Hamming distance; the keypoint votes for the nearest object if that
distance is at most ``max_hamming`` and below ``ratio`` times the distance to the nearest descriptor of any
*other* object (Lowe's ratio test, taken across objects). An object's score is its share of the query's
keypoints. The label is UNKNOWN unless the best share is at least ``orb_min_score``, ahead by ``min_margin``, and,
with B and S the vote counts of the best and second object, (B - S) / sqrt(B + S) >= ``orb_min_evidence`` (a sign
test: few votes are weak evidence however large their relative lead).

Why this score (measured on LM-O and CORe50 with ``benchmarks/bench_2d.py --accuracy``): the classic ratio test
against the second neighbour *within* a view or an object rejects almost every match on texture-poor objects
(their features repeat, and several views of one object hold the same feature), leaving accuracy at or below
chance; the plain global 2-NN ratio test loses the same way once several views per object are learned, and no
ratio test at all lets big, busy objects win. LM-O top-1 with 1 / 5 / 10 learned views (chance 0.125):
distinctive 0.208 / 0.544 / 0.568, global 2-NN 0.208 / 0.462 / 0.497, nearest-neighbour vote 0.199 / 0.450 / 0.539,
per-object 2-NN 0.092 / 0.250 / 0.382, best single view 0.092 / 0.158 / 0.194, last view only 0.208 / 0.344 /
0.289. The 2014 system kept only the last view's matches and used L2 on binary descriptors; both are fixed here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from ocular_skill.config import MatchingConfig
from ocular_skill.perception.features2d import ORB_DESCRIPTOR_BYTES
from ocular_skill.types import UNKNOWN, Ranking, decide_ranking

_FLANN_INDEX_LSH = 6
_LSH_MIN_TRAIN = 64
"""Objects with fewer learned descriptors are matched by brute force: FLANN LSH asserts when k exceeds the
training set and returns too few neighbours on tiny sets, while brute force on so few is exact and instant."""


def _decide(
    cue: str,
    names: Sequence[str],
    scores: np.ndarray,
    min_score: float,
    min_margin: float,
    votes: int = 0,
    min_evidence: float = 0.0,
) -> Ranking:
    """Ranking of every object (best first, ties by name) and the label, UNKNOWN unless best is clear.

    Clear: best >= ``min_score``, (best - second) >= ``min_margin`` x best and, when the scores are shares of
    ``votes`` keypoint votes, (B - S) / sqrt(B + S) >= ``min_evidence`` for the vote counts B, S (a sign test).
    """
    ranking = decide_ranking(cue, names, scores, min_score, min_margin)
    if ranking.label == UNKNOWN:
        return ranking
    ranked = ranking.scores
    best = ranked[0][1]
    second = ranked[1][1] if len(ranked) > 1 else 0.0
    if votes > 0 and min_evidence > 0:
        b, s = best * votes, second * votes
        if (b - s) < min_evidence * np.sqrt(b + s) - 1e-9:
            return Ranking(cue, UNKNOWN, ranked)
    return ranking


def _check_orb(desc: np.ndarray, what: str) -> np.ndarray:
    """Nx32 uint8 descriptors (any empty array counts as no descriptors)."""
    if not isinstance(desc, np.ndarray):
        raise ValueError(f"{what}: ORB descriptors must be a numpy array, got {type(desc).__name__}")
    if desc.size == 0:
        return np.zeros((0, ORB_DESCRIPTOR_BYTES), np.uint8)
    if desc.ndim != 2 or desc.shape[1] != ORB_DESCRIPTOR_BYTES or desc.dtype != np.uint8:
        raise ValueError(f"{what}: ORB descriptors must be Nx{ORB_DESCRIPTOR_BYTES} uint8, got {desc.dtype} "
                         f"{desc.shape}")
    return np.ascontiguousarray(desc)


class _ObjectMatcher:
    """Two nearest Hamming neighbours of query descriptors among one object's stacked learned descriptors."""

    def __init__(self, train: np.ndarray, cfg: MatchingConfig):
        self.train = train
        self.flann: cv2.FlannBasedMatcher | None = None
        if cfg.orb_matcher == "flann_lsh" and len(train) >= _LSH_MIN_TRAIN:
            params = {
                "algorithm": _FLANN_INDEX_LSH,
                "table_number": cfg.lsh_table_number,
                "key_size": cfg.lsh_key_size,
                "multi_probe_level": cfg.lsh_multi_probe_level,
            }
            self.flann = cv2.FlannBasedMatcher(params, {"checks": 50})
            self.flann.add([train])
            self.flann.train()
        self.bf = cv2.BFMatcher(cv2.NORM_HAMMING)

    def knn2(self, query: np.ndarray) -> np.ndarray:
        """(N, 2) float32 distances to the nearest and second nearest; inf where the matcher found none."""
        out = np.full((len(query), 2), np.inf, np.float32)
        if len(self.train) == 0 or len(query) == 0:
            return out
        matches = None
        if self.flann is not None:
            try:
                matches = self.flann.knnMatch(query, k=2)
            except cv2.error:  # LSH misbehaving: fall back to the exact matcher rather than failing the frame
                matches = None
        if matches is None:
            matches = self.bf.knnMatch(query, self.train, k=2)
        for i, ms in enumerate(matches):
            for j, m in enumerate(ms[:2]):
                out[i, j] = m.distance
        out.sort(axis=1)  # LSH may return neighbours out of order
        return out


def distinctive_scores(knn: np.ndarray, ratio: float, max_hamming: float) -> np.ndarray:
    """Per-object ORB scores from :meth:`OrbIndex.knn` distances (N, K, 2): each query keypoint votes for its
    nearest object when that distance is <= ``max_hamming`` and < ``ratio`` x the nearest distance of any other
    object; score = votes / N. With one object the ratio has no competitor and only ``max_hamming`` applies.
    """
    n, k = knn.shape[:2]
    scores = np.zeros(k, np.float64)
    if n == 0 or k == 0:
        return scores
    d1 = knn[:, :, 0]
    best = np.argmin(d1, axis=1)
    rows = np.arange(n)
    d_best = d1[rows, best]
    if k > 1:
        others = d1.copy()
        others[rows, best] = np.inf
        d_other = others.min(axis=1)
    else:
        d_other = np.full(n, np.inf, np.float32)
    good = np.isfinite(d_best) & (d_best <= max_hamming) & (d_best < ratio * d_other)
    np.add.at(scores, best[good], 1.0)
    return scores / n


@dataclass(frozen=True)
class OrbIndex:
    """Every learned view's ORB descriptors, one matcher per object; :meth:`rank` scores a frame's query."""

    objects: tuple[str, ...]
    cfg: MatchingConfig
    _matchers: tuple[_ObjectMatcher, ...]
    n_descriptors: tuple[int, ...]

    @classmethod
    def build(cls, views: Mapping[str, Sequence[np.ndarray]], cfg: MatchingConfig) -> OrbIndex:
        """Index ``views`` (object name -> its views' Nx32 uint8 descriptors); call once per store change."""
        if cfg.orb_matcher not in ("flann_lsh", "bruteforce"):
            raise ValueError(f"matching.orb_matcher must be 'flann_lsh' or 'bruteforce', got {cfg.orb_matcher!r}")
        names, matchers, counts = [], [], []
        for name, descs in views.items():
            if isinstance(descs, np.ndarray):
                raise ValueError(f"OrbIndex: views of '{name}' must be a sequence of per-view arrays, not one array")
            stacked = [_check_orb(d, f"OrbIndex: object '{name}' view {i}") for i, d in enumerate(descs)]
            train = np.ascontiguousarray(np.concatenate(stacked)) if stacked else np.zeros((0, 32), np.uint8)
            names.append(str(name))
            matchers.append(_ObjectMatcher(train, cfg))
            counts.append(len(train))
        return cls(tuple(names), cfg, tuple(matchers), tuple(counts))

    @property
    def backends(self) -> tuple[str, ...]:
        """Per object, the matcher actually used: "flann_lsh", or "bruteforce" (configured, or a tiny training set)."""
        return tuple("flann_lsh" if m.flann is not None else "bruteforce" for m in self._matchers)

    def knn(self, query: np.ndarray) -> np.ndarray:
        """(N, K, 2) Hamming distances from each query descriptor to its two nearest in each object (inf: none)."""
        q = _check_orb(query, "OrbIndex.rank query")
        out = np.full((len(q), len(self.objects), 2), np.inf, np.float32)
        for k, m in enumerate(self._matchers):
            out[:, k, :] = m.knn2(q)
        return out

    def search(self, query: np.ndarray) -> np.ndarray:
        """The nearest-neighbour search alone (no scoring): what :meth:`scores` spends its time on."""
        return self.knn(query)

    def scores(self, query: np.ndarray) -> np.ndarray:
        """Per-object distinctive-match share in [0, 1] (see the module docstring), in ``objects`` order."""
        return distinctive_scores(self.knn(query), self.cfg.ratio, self.cfg.max_hamming)

    def rank(self, query: np.ndarray) -> Ranking:
        """The "orb" ranking of a frame's Nx32 uint8 descriptors; UNKNOWN when none is good or clear enough."""
        q = _check_orb(query, "OrbIndex.rank query")
        c = self.cfg
        return _decide("orb", self.objects, self.scores(q), c.orb_min_score, c.min_margin, len(q), c.orb_min_evidence)


def _check_hist(h: np.ndarray, what: str, length: int | None) -> np.ndarray:
    a = np.asarray(h, dtype=np.float64) if isinstance(h, np.ndarray) else None
    if a is None or a.ndim != 1 or a.size == 0:
        raise ValueError(f"{what}: a colour histogram must be a non-empty 1-D array, got {getattr(h, 'shape', h)!r}")
    if length is not None and a.size != length:
        raise ValueError(f"{what}: colour histogram has {a.size} bins, the index has {length}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{what}: colour histogram must be finite and non-negative")
    return a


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
    """Every learned view's colour histogram; an object's similarity is the best over its views."""

    objects: tuple[str, ...]
    cfg: MatchingConfig
    _hists: np.ndarray  # V x B, each row normalised to sum 1 (or all zeros)
    _owner: np.ndarray  # V object indices
    bins: int

    @classmethod
    def build(cls, views: Mapping[str, Sequence[np.ndarray]], cfg: MatchingConfig) -> ColourIndex:
        """Index ``views`` (object name -> its views' 1-D histograms, all the same length)."""
        colour_similarity(np.zeros(1), np.zeros((1, 1)), cfg.colour_metric)  # reject a bad metric at build time
        names, rows, owner = [], [], []
        bins: int | None = None
        for k, (name, hists) in enumerate(views.items()):
            names.append(str(name))
            for i, h in enumerate(hists):
                a = _check_hist(h, f"ColourIndex: object '{name}' view {i}", bins)
                bins = a.size
                total = a.sum()
                rows.append(a / total if total > 0 else a)
                owner.append(k)
        hists_arr = np.array(rows, dtype=np.float64).reshape(len(rows), bins or 0)
        return cls(tuple(names), cfg, hists_arr, np.array(owner, dtype=np.int64), bins or 0)

    def scores(self, hist: np.ndarray) -> np.ndarray:
        """Per-object best similarity over its views, in ``objects`` order."""
        out = np.zeros(len(self.objects), np.float64)
        if len(self._hists) == 0:
            return out
        q = _check_hist(hist, "ColourIndex.rank query", self.bins)
        total = q.sum()
        if total <= 0:
            return out
        sim = colour_similarity(q / total, self._hists, self.cfg.colour_metric)
        np.maximum.at(out, self._owner, sim)
        return out

    def rank(self, hist: np.ndarray) -> Ranking:
        """The "colour" ranking of a frame's histogram; UNKNOWN when none is similar or clear enough."""
        return _decide("colour", self.objects, self.scores(hist), self.cfg.colour_min_score, self.cfg.min_margin)
