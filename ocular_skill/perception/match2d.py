"""Matching a frame's ORB descriptors against every learned view: the "orb" cue (the colour cue is
:mod:`~ocular_skill.perception.colour_index`).

The index is built once per change of the object store (:meth:`OrbIndex.build`) and then ranks each frame's
query against all objects, returning a :class:`~ocular_skill.types.Ranking` whose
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

Search (``matching.orb_matcher``; issue 12). The score needs, per query descriptor, only its nearest object, that
distance and the distance to the nearest descriptor of any *other* object (:class:`NearestPairs`). "bruteforce"
computes them exactly (one ``cv2.batchDistance`` per object: linear in the store, ~250 ms a frame at 100 objects
x 10 views). "ivf" (default) files every learned descriptor of every object in ONE inverted file under the leaf
of a two-level binary vocabulary (:class:`Vocabulary`, k-majority as DBoW2/FBoW build for ORB, about one leaf per
48 stored descriptors) and compares each query descriptor exactly, vectorised, with the descriptors of its
``orb_probes`` nearest leaves (found under its 3 nearest coarse words; at most :data:`_MAX_CANDIDATES`
candidates). The nearest other object is the nearest other-object descriptor among those candidates (none found:
inf, and the ratio test passes, as in the exact rule whenever no other object is close). Cost per query
descriptor: C1 + 3 C2 word distances plus the candidates, which grows with the square root of the store. A store
change files only the objects learned since, in the file's tail (the store's rows are not copied:
:data:`_TAIL_SHARE`); the vocabulary is retrained when the store has grown 4x and that is cheap
(:data:`_RETRAIN_BUDGET`), else at the next build from scratch (setup, or the tree's
:class:`~ocular_skill.perception.store_index.StoreIndex` off the tick once the store is 1.5 times what the vocabulary
was trained on: :mod:`~ocular_skill.perception.index_rebuild`). Below :data:`_IVF_MIN_DESCRIPTORS` stored descriptors
the search is exact. "flann_lsh": one FLANN LSH index per object.
Measured against the exact search (real LM-O + CORe50 crops, 10 objects x 10 views: 50 queries; 100 objects: 100
queries; one core): the decided label agrees for 100 % / 98 % of the queries, the top-scored object for 96 % /
75 %, at 2.0 ms / 4.4 ms per frame instead of 12 ms / 270 ms.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import cast

import cv2
import numpy as np

from ocular_skill.config import MatchingConfig
from ocular_skill.perception.features2d import ORB_DESCRIPTOR_BYTES
from ocular_skill.perception.orb_index import (
    _COARSE_PROBES,
    _TAIL_SHARE,
    NearestPairs,
    Vocabulary,
    _InvertedFile,
    _n_leaves,
    _needs_training,
    _no_pairs,
)
from ocular_skill.types import UNKNOWN, Ranking, decide_ranking

_FLANN_INDEX_LSH = 6
_LSH_MIN_TRAIN = 64
"""Objects with fewer learned descriptors are matched by brute force: FLANN LSH asserts when k exceeds the
training set and returns too few neighbours on tiny sets, while brute force on so few is exact and instant."""

MATCHERS = ("ivf", "bruteforce", "flann_lsh")
"""``matching.orb_matcher`` values (module docstring)."""

_IVF_MIN_DESCRIPTORS = 2048
"""Below this many stored descriptors the "ivf" backend searches exactly. Issue 12: at 6 144 (before) the exact search
made the slowest ORB matching of ``ocular bench speed --objects 10``, while its first objects were learned: on that
session's own stores and queries (one core, p50), exact 3.1 / 5.6 / 7.8 ms at 1 590 / 2 525 / 6 018 descriptors,
the inverted file 2.7 / 2.8 / 2.1 ms, the same label for 64 / 64, 76 / 80, 110 / 120 queries. LM-O, vote over 5
frames (``ocular bench accuracy --views 1,5,10 --window 5``): ORB alone at 5 views macro F1 0.666 -> 0.673, top-1
0.706 -> 0.709 (its store now searched by the inverted file), every fused figure unchanged; ``ocular demo``
unchanged (fused 1.00, ORB 0.59)."""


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
            params: dict[str, bool | int | float | str] = {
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


def pairs_from_nearest(d1: np.ndarray) -> NearestPairs:
    """:class:`NearestPairs` from (N, K) nearest distances per object (inf where an object has nothing)."""
    n, k = d1.shape
    if n == 0 or k == 0:
        return _no_pairs(n)
    best = np.argmin(d1, axis=1)
    d_best = d1[np.arange(n), best].astype(np.float32)
    d_other = np.partition(d1, 1, axis=1)[:, 1].astype(np.float32) if k > 1 else np.full(n, np.inf, np.float32)
    best = np.where(np.isfinite(d_best), best, -1)
    return NearestPairs(best.astype(np.int64), d_best, d_other)


def distinctive_votes(pairs: NearestPairs, n_objects: int, ratio: float, max_hamming: float) -> np.ndarray:
    """Per-object share of query descriptors voting for it: nearest within ``max_hamming`` and nearer than
    ``ratio`` x the nearest other object (the module docstring's score, from :class:`NearestPairs`)."""
    n = len(pairs.best)
    if n == 0 or n_objects == 0:
        return np.zeros(n_objects, np.float64)
    good = (pairs.best >= 0) & (pairs.d_best <= max_hamming) & (pairs.d_best < ratio * pairs.d_other)
    return np.bincount(pairs.best[good], minlength=n_objects).astype(np.float64) / n


def distinctive_scores(knn: np.ndarray, ratio: float, max_hamming: float) -> np.ndarray:
    """Per-object ORB scores from :meth:`OrbIndex.knn` distances (N, K, 2): each query keypoint votes for its
    nearest object when that distance is <= ``max_hamming`` and < ``ratio`` x the nearest distance of any
    other object; score = votes / N. With one object the ratio has no competitor and only ``max_hamming``
    applies."""
    n, k = knn.shape[:2]
    if n == 0 or k == 0:
        return np.zeros(k, np.float64)
    return distinctive_votes(pairs_from_nearest(knn[:, :, 0]), k, ratio, max_hamming)


def _nearest_exact(query: np.ndarray, trains: Sequence[np.ndarray]) -> np.ndarray:
    """(N, K) exact nearest Hamming distance from each query descriptor into each train set (inf: empty)."""
    out = np.full((len(query), len(trains)), np.inf, np.float32)
    if len(query) == 0:
        return out
    for k, train in enumerate(trains):
        if len(train):
            d, _ = cv2.batchDistance(query, train, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=1)
            out[:, k] = d[:, 0]
    return out


@dataclass(frozen=True)
class _ObjectEntry:
    """One object's part of an index, reused by the next build while the object's views are the same arrays."""

    views: tuple[np.ndarray, ...]
    train: np.ndarray
    vocabulary: Vocabulary | None = None  # the vocabulary ``leaves`` refer to
    leaves: np.ndarray | None = None  # leaf of each row of ``train``


def _same_views(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> bool:
    """Whether two objects' views are the very same arrays (an index reuses what it computed from them)."""
    return len(a) == len(b) and all(map(operator.is_, a, b))


@dataclass(frozen=True)
class OrbIndex:
    """Every learned view's ORB descriptors; :meth:`rank` scores a frame's query (module docstring).

    ``backend``: "ivf" (one inverted file over a binary vocabulary, the default; "bruteforce" below
    :data:`_IVF_MIN_DESCRIPTORS` stored descriptors), "bruteforce" (exact) or "flann_lsh" (one FLANN LSH
    index per object). ``n_descriptors``: stored descriptors per object. Build it with :meth:`build`, passing
    the previous index on a store change so unchanged objects are not indexed again.
    """

    objects: tuple[str, ...]
    cfg: MatchingConfig
    n_descriptors: tuple[int, ...]
    backend: str
    _entries: tuple[_ObjectEntry, ...] = field(repr=False)
    _ivf: _InvertedFile | None = field(repr=False)
    _matchers: list[_ObjectMatcher | None] = field(repr=False, default_factory=list)  # per object, lazily

    @classmethod
    def build(cls, views: Mapping[str, Sequence[np.ndarray]], cfg: MatchingConfig,
              previous: OrbIndex | None = None, *, train_vocabulary: bool = True) -> OrbIndex:
        """Index ``views`` (object name -> its views' Nx32 uint8 descriptors); call once per store change.

        With ``previous`` (the index of the store before the change, same config), objects whose views are the
        very same arrays keep their stacked descriptors and vocabulary words, and the vocabulary is kept unless
        the store outgrew it (:func:`_needs_training`): a commit costs the new object's share, not the store's.
        ``train_vocabulary=False`` never trains one here (tens of ms): the previous one is kept however the store
        grew, and without one the search stays exact, until a build from scratch (``index_rebuild``) trains it.
        """
        if cfg.orb_matcher not in MATCHERS:
            raise ValueError(f"matching.orb_matcher must be one of {', '.join(MATCHERS)}, got {cfg.orb_matcher!r}")
        if cfg.orb_probes < 1 or cfg.orb_words < 0:
            raise ValueError(f"matching.orb_probes must be >= 1 and orb_words >= 0, got {cfg.orb_probes}, "
                             f"{cfg.orb_words}")
        old = {}
        if previous is not None and previous.cfg == cfg:
            old = dict(zip(previous.objects, previous._entries, strict=True))
        names, entries = [], []
        for name, descs in views.items():
            if isinstance(descs, np.ndarray):
                raise ValueError(f"OrbIndex: views of '{name}' must be a sequence of per-view arrays, not one array")
            name = str(name)
            entry = old.get(name)
            if entry is None or not _same_views(entry.views, descs):
                stacked = [_check_orb(d, f"OrbIndex: object '{name}' view {i}") for i, d in enumerate(descs)]
                train = np.ascontiguousarray(np.concatenate(stacked)) if stacked else \
                    np.zeros((0, ORB_DESCRIPTOR_BYTES), np.uint8)
                entry = _ObjectEntry(tuple(descs), train)
            names.append(name)
            entries.append(entry)
        counts = tuple(len(e.train) for e in entries)
        total = sum(counts)
        backend = cfg.orb_matcher
        if backend == "ivf" and total < _IVF_MIN_DESCRIPTORS:
            backend = "bruteforce"
        ivf = None
        if backend == "ivf":
            prev_ivf = previous._ivf if previous is not None and previous.cfg == cfg else None
            vocabulary = prev_ivf.vocabulary if prev_ivf is not None else None
            if train_vocabulary and _needs_training(vocabulary, total, cfg.orb_words):
                vocabulary = Vocabulary.train(np.concatenate([e.train for e in entries]),
                                              _n_leaves(total, cfg.orb_words))
            if vocabulary is None:
                if train_vocabulary:  # _needs_training is True without one
                    raise RuntimeError("ORB index: no vocabulary after training")
                backend = "bruteforce"  # not trained here: exact until a build from scratch trains one
            else:
                entries = [e if e.vocabulary is vocabulary else
                           dataclasses.replace(e, vocabulary=vocabulary, leaves=vocabulary.assign(e.train))
                           for e in entries]
                ivf = cls._filed(entries, vocabulary, previous if prev_ivf is not None else None)
        return cls(tuple(names), cfg, counts, backend, tuple(entries), ivf, [None] * len(entries))

    @staticmethod
    def _filed(entries: Sequence[_ObjectEntry], vocabulary: Vocabulary, previous: OrbIndex | None) -> _InvertedFile:
        """The inverted file of ``entries`` (leaves under ``vocabulary``): ``previous``'s rows kept (same vocabulary)
        and the entries not its own in a tail (:meth:`_InvertedFile.with_tail`) up to 1 / :data:`_TAIL_SHARE` of
        its rows; past that, or once one of them is removed, replaced or reordered, :meth:`_InvertedFile.updated`."""
        prev_ivf = previous._ivf if previous is not None else None
        if previous is None or prev_ivf is None or prev_ivf.vocabulary is not vocabulary:
            leaves = cast(list[np.ndarray], [e.leaves for e in entries])  # each has leaves under this vocabulary
            return _InvertedFile(vocabulary, [e.train for e in entries], leaves)
        where = {id(e): i for i, e in enumerate(entries)}
        objects = np.array([where.get(id(previous._entries[k]), -1) for k in prev_ivf.objects.tolist()], np.int64)
        held = set(objects.tolist())  # the file's own objects (its tail's are filed again)
        rest = [(i, e) for i, e in enumerate(entries) if i not in held]
        trains, owners = [e.train for _, e in rest], [i for i, _ in rest]
        leaves = cast(list[np.ndarray], [e.leaves for _, e in rest])
        kept = len(objects) > 0 and bool(objects[0] >= 0) and bool(np.all(np.diff(objects) > 0))
        if kept and _TAIL_SHARE * sum(len(t) for t in trains) <= len(prev_ivf.owner):
            return prev_ivf.with_tail(objects, trains, leaves, owners)
        return _InvertedFile.updated(prev_ivf, objects, trains, leaves, owners)

    def vocabulary_trained_on(self) -> int | None:
        """Stored descriptors the "ivf" vocabulary was trained on (None: no vocabulary, another search)."""
        return None if self._ivf is None else self._ivf.vocabulary.trained_on

    @property
    def backends(self) -> tuple[str, ...]:
        """Per object, the matcher used: :attr:`backend`, or "bruteforce" for a FLANN object too small for LSH."""
        if self.backend != "flann_lsh":
            return (self.backend,) * len(self.objects)
        return tuple("flann_lsh" if len(e.train) >= _LSH_MIN_TRAIN else "bruteforce" for e in self._entries)

    @property
    def n_words(self) -> int:
        """Leaves of the inverted file's vocabulary (0 unless the backend is "ivf")."""
        return 0 if self._ivf is None else self._ivf.vocabulary.n_leaves

    def _matcher(self, k: int) -> _ObjectMatcher:
        m = self._matchers[k]
        if m is None:
            cfg = self.cfg if self.backend == "flann_lsh" else dataclasses.replace(self.cfg, orb_matcher="bruteforce")
            m = self._matchers[k] = _ObjectMatcher(self._entries[k].train, cfg)
        return m

    def knn(self, query: np.ndarray) -> np.ndarray:
        """(N, K, 2) Hamming distances from each query descriptor to its two nearest in each object (inf: none),
        by brute force (or each object's FLANN LSH index with that backend): for analyses, not the tick."""
        q = _check_orb(query, "OrbIndex.rank query")
        out = np.full((len(q), len(self.objects), 2), np.inf, np.float32)
        for k in range(len(self.objects)):
            out[:, k, :] = self._matcher(k).knn2(q)
        return out

    def search(self, query: np.ndarray) -> NearestPairs:
        """The search alone (no scoring): nearest object, its distance and the nearest other object's distance
        per query descriptor, by the index's backend."""
        q = _check_orb(query, "OrbIndex.rank query")
        if self.backend == "ivf" and self._ivf is not None:
            return self._ivf.pairs(q, _COARSE_PROBES, self.cfg.orb_probes)
        if self.backend == "flann_lsh":
            return pairs_from_nearest(self.knn(q)[:, :, 0])
        return pairs_from_nearest(_nearest_exact(q, [e.train for e in self._entries]))

    def scores(self, query: np.ndarray) -> np.ndarray:
        """Per-object distinctive-match share in [0, 1] (see the module docstring), in ``objects`` order."""
        return distinctive_votes(self.search(query), len(self.objects), self.cfg.ratio, self.cfg.max_hamming)

    def rank(self, query: np.ndarray) -> Ranking:
        """The "orb" ranking of a frame's Nx32 uint8 descriptors; UNKNOWN when none is good or clear enough."""
        q = _check_orb(query, "OrbIndex.rank query")
        c = self.cfg
        return _decide("orb", self.objects, self.scores(q), c.orb_min_score, c.min_margin, len(q), c.orb_min_evidence)
