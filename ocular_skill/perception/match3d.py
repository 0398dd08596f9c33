"""Matching a frame's 3D shape descriptors (PFH/FPFH histograms) against every learned view: the "shape" cue.

:class:`ShapeIndex` holds every stored per-point histogram of every view of every object, stacked per object;
build it once per change of the object store, then :meth:`ShapeIndex.rank` each frame's (M, D) query.

Score ("distinctive nearest neighbours", the same rule as the ORB cue in :mod:`ocular_skill.perception.match2d`): for
every query histogram find its nearest stored histogram in each object, over ALL of that object's views, with
``MatchingConfig.shape_metric``; it votes for the nearest object if that distance is below ``shape_ratio``
times the distance to the nearest histogram of any *other* object (a ratio test across objects; with one
object there is none) AND that distance is at most ``shape_max_distance`` on unit-mass histograms (open-set
rejection, below). An object's score is its share of the query's descriptors, so scores are in [0, 1] and sum
to at most 1. Local shape is ambiguous (planar patches look alike on every box), and the ratio test drops such
descriptors instead of letting them vote at random.

Open-set rejection: a ratio test between objects always finds *some* object relatively nearest, so an empty
hand or a never-learned object used to be answered as a learned one. A descriptor also needs an absolute match:
its distance to the nearest object, divided by :meth:`ShapeIndex.unit_scale` (sqrt of the query row's mass for
sqrt chi2, the mass for l2: the distance the two histograms would have if scaled to sum 1), must not exceed
``shape_max_distance`` (0: no limit). Unit mass makes one threshold fit FPFH (rows sum to 600) and PFH (100).
Calibration (``benchmarks/bench_open_set.py``, percentiles of the nearest unit-mass sqrt chi2 per query
descriptor, FPFH):

- real PCL data, the milk carton model against ROI-like crops of its scene: the milk crop's median 0.157
  (59 % <= 0.18), the other two objects' crops 5th percentiles 0.175 / 0.191 (7 % / 3 % <= 0.18); the
  threshold separating them best is 0.179 for FPFH and 0.175 for PFH (unit-mass l2: 0.058 / 0.051).
- the synthetic session (2 objects, 3 views): the object held vs its own views median 0.153 (69 % <= 0.18),
  vs the other learned object 5th percentile 0.177 (6 %), an object not learned yet 0.159 (14 %), best
  threshold 0.19; an empty hand is bimodal (37 % <= 0.18: the hand and arm are in every learned view).

The limit is off by default (``shape_max_distance: 0``): on the default synthetic session it turns 290 instead
of 240 of 300 'unknown' frames right but drops the texture-poor red box's recall from 0.93 to 0.71 and doubles
the worst latency (1.7 s), with the same fused macro F1 (0.92). Enable it with ``shape_max_distance: 0.18`` and
``shape_min_score: 0.35``. With the limit, a frame's score is the share of its descriptors that match a learned
object well, and ``shape_min_score`` (0.35) rejects frames where too few do: the real milk crop scores 0.59
against a milk-only index, the other crops 0.03-0.07 (FPFH; PFH 0.17-0.29). What it cannot reject is an unknown
object of the same local shape: the synthetic mug (a cylinder) is nearer to the learned can (median 0.123) than
the can itself is; only the 2D cues can tell those apart. It also costs recall on views of a learned object
unlike every learned view, which to FPFH look as far as a different object does: in tests/test_subtree.py's
session (3 views only 0.5 s apart) the texture-poor red box's first re-shown frames score 0.03-0.33 (median
distance 0.21-0.33). The threshold is on the sqrt chi2 scale; with ``shape_metric: l2`` use about 0.055.

Metrics (distances, so the ratio test compares like with like):

- ``"l2"``: Euclidean distance between histograms.
- ``"chi2"``: ``sqrt(chi2)`` with ``chi2(x, y) = sum_i (x_i - y_i)^2 / (x_i + y_i)`` (terms with
  ``x_i + y_i = 0`` are 0).

Exact search (:meth:`ShapeIndex.distances`, kept for analyses): brute-force chi2 costs (query x stored x bins)
divisions: 15 s for 786 x 36 000 FPFH, 56 s for PFH (benchmarks/bench_3d.py on the 2-CPU dev machine).
Instead, per object, the ``_CANDIDATES`` nearest stored histograms are found with one float32 matrix product
(``|y|^2 - 2 x.y``, augmented so no extra pass is needed) and then re-ranked with the exact metric in float64.
For chi2 the candidates come from the Hellinger-type distance ``h(x, y) = sum_i (sqrt(x_i) - sqrt(y_i))^2``,
which bounds it term by term: ``h <= chi2 <= 2 h`` (since ``(x - y)^2 / (x + y) = (sqrt x - sqrt y)^2 *
(sqrt x + sqrt y)^2 / (x + y)`` and the last factor is in [1, 2]). So the chi2 nearest neighbour is found
approximately: measured on 10 objects x 10 views of real ROIs (benchmarks/bench_3d.py), the re-ranked minimum
equals brute-force chi2 for 97 % (FPFH) / 96 % (PFH) of (query, object) pairs with 4 candidates (about 75 %
with 1), it exceeds it by 0.09 % on average, and the nearest object was the same for every query descriptor.
For l2 the candidates are exact up to float32 rounding. That cost is linear in query x stored histograms.

Search in the tick (:meth:`ShapeIndex.search`, what :meth:`~ShapeIndex.scores` uses; issue 12): the vote only
needs each query histogram's nearest object, that distance, and the nearest *other* object's distance. The
store's histograms sit in a FLANN randomised KD-forest (``_KD_TREES`` trees, ``matching.shape_checks`` leaves
visited per query) over the fast space (sqrt of the histograms for chi2, where Euclidean is the Hellinger
distance); the ``_NEIGHBOURS`` (16) nearest over all objects are re-ranked with the exact metric, and the
nearest of another object among them is the competitor (none: inf, the ratio test passes, as for the ORB
cue's inverted file). Small segments (under ``_KD_MIN_ROWS``) and objects learned since the forest was built
(the tail, up to ``_TAIL_ROWS``) are searched exactly: one matrix product, each object's nearest row, the 4
nearest objects re-ranked (the tree's :class:`~ocular_skill.perception.store_index.StoreIndex` builds a new forest
over everything off the tick once the tail holds a quarter of the forest's histograms:
:mod:`~ocular_skill.perception.index_rebuild`). Cost: the forest's search is bounded by the checks, not by the
store (measured on synthetic objects, one core: 2.9 ms at 10 objects x 8 views, 3.1 ms at 60; the exact search
3.5 ms at 10 and 32 ms at 60), with the same top object as the exact search on every held-out view measured. In the tree
(``ocular bench speed``, one core, CPU time) the 3D match stage's p95 is 6.9 ms at 100 objects x 10 views
(144 000 stored histograms) and 7.3 ms at 300 (432 000).

Memory (issue 12): the index holds one stack of the stored histograms (float16 as the store keeps them) and
FLANN's float32 copy with its 2 trees: 43 MB of RSS at 92 synthetic objects x 10 views (94 MB with the former
float32 sqrt and augmented copies and 4 trees); see :class:`_Segment`.

Decision (as the 2D cues): UNKNOWN if the best score is 0, below ``shape_min_score``, tied with the second, or
ahead of it by less than ``min_margin`` times the best (relative margin); an empty index or query gives UNKNOWN.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from ocular_skill.config import MatchingConfig
from ocular_skill.perception.orb_index import NearestPairs
from ocular_skill.types import Ranking, decide_ranking
from ocular_skill.vocabulary import FPFH_BINS, PFH_BINS

_CANDIDATES = 4
"""Per query and object, nearest stored histograms (by the fast distance) re-ranked with the exact metric."""

_BLOCK = 1 << 22
"""Query x stored distances computed per block (bounds memory to ~16 MB of float32)."""

_NEIGHBOURS = 16
"""Nearest stored histograms (by the fast distance, over all objects) re-ranked with the exact metric per query
histogram and search segment (see :meth:`ShapeIndex.search`)."""

_EXACT_OBJECTS = 4
"""Searched exactly, the objects nearest by the fast distance whose nearest rows are re-ranked."""

_KD_MIN_ROWS = 1024
"""A segment with fewer stored histograms is searched exactly (one matrix product is then cheaper)."""

_KD_TREES = 2
"""Randomised KD-trees of the FLANN forest. Each costs about 24 bytes of nodes per stored histogram beside FLANN's
copy of the data (issue 12: 4 trees over 420 000 FPFH rows, 292 synthetic objects x 10 views, took 217 MB of RSS, 2
trees 166 MB). With ``shape_checks`` 32, 2 trees gave the exact search's top object for every held-out view (view 0
of each object against the other 9 views of every object: 92 / 92 and 292 / 292 queries, mean score difference
< 1e-4, as 4 trees), at 2.4 instead of 3.2 ms per query at 92 objects."""

_TAIL_ROWS = 16384
"""Histograms of objects learned since the forest was built that are searched exactly, at most; beyond, the
forest is rebuilt over everything at the next store change."""


def _check_hists(h: np.ndarray, what: str, dim: int | None, as_float64: bool = True) -> np.ndarray:
    """(M, D) float64, finite and >= 0; any empty array counts as no descriptors. ``as_float64=False`` checks
    ``h`` as it is and returns it (a stored view: no float64 copy of the store per build)."""
    if not isinstance(h, np.ndarray):
        raise ValueError(f"{what}: shape descriptors must be a numpy array, got {type(h).__name__}")
    if h.size == 0:
        return np.zeros((0, dim or 0))
    if h.ndim != 2 or not (np.issubdtype(h.dtype, np.floating) or np.issubdtype(h.dtype, np.integer)):
        raise ValueError(f"{what}: shape descriptors must be an MxD numeric array, got {h.dtype} {h.shape}")
    if dim is not None and h.shape[1] != dim:
        raise ValueError(f"{what}: descriptors have {h.shape[1]} values, the index holds {dim} "
                         f"(pfh {PFH_BINS}, fpfh {FPFH_BINS})")
    out = np.asarray(h, dtype=np.float64) if as_float64 else h
    if not np.all(np.isfinite(out)) or np.any(out < 0):
        raise ValueError(f"{what}: histograms must be finite and >= 0")
    return out


def chi2_distance(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """sqrt(chi2) between histograms, broadcasting over leading axes (last axis = bins)."""
    s = x + y
    t = np.where(s > 0, (x - y) ** 2 / np.where(s > 0, s, 1.0), 0.0)
    return np.sqrt(t.sum(axis=-1))


def _chi2_rerank(q: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(M, K) :func:`chi2_distance` of ``q`` (M, D) to its candidates ``y`` (M, K, D) float64, which it overwrites.

    The same values bit for bit: each term is the same IEEE operation ((y - x)^2 = (x - y)^2 exactly; a bin empty
    in both histograms gives 0 / 1), summed by the same reduction over a contiguous last axis, with three
    temporaries fewer (issue 12: 0.34 instead of 0.51 ms for 150 query rows x 20 candidates, one core)."""
    x = q[:, None, :]
    s = y + x
    np.subtract(y, x, out=y)
    np.multiply(y, y, out=y)
    s[s == 0] = 1.0  # histograms are >= 0: a zero sum is two empty bins, whose term is 0
    np.divide(y, s, out=y)
    return np.sqrt(y.sum(axis=-1))


@dataclass(frozen=True)
class _Entry:
    """One object's views (checked; empty ones dropped) and their total rows, reused by the next build while its
    views are the same arrays."""

    views: tuple[np.ndarray, ...]  # as given, for the identity check
    kept: tuple[np.ndarray, ...]  # the non-empty ones
    rows: int

    def same(self, views: Sequence[np.ndarray]) -> bool:
        return len(views) == len(self.views) and all(map(operator.is_, views, self.views))  # 3x the generator's speed


def _same_entry(a: _Entry, b: _Entry | None) -> bool:
    return b is not None and a is b


class _Segment:
    """Some objects' histograms for the search: exactly (matrix product) or with a FLANN randomised KD-forest
    over the fast space (sqrt of the histograms for chi2: Euclidean there is the Hellinger distance, a lower
    bound of sqrt chi2; the histograms themselves for l2).

    Memory (issue 12): ``raw`` is the one (S, D) stack of the objects' histograms (for the exact re-ranking),
    float16 when every view is (the store keeps them so: nothing is lost), else float32. FLANN copies the data it
    indexes, so a forest segment keeps no fast-space array of its own (a float32 build-time temporary); only an
    exact segment keeps ``augmented``, the float32 fast space with the squared norms, for its matrix product. Row
    owners are int32."""

    def __init__(self, names: Sequence[str], entries: Sequence[_Entry], chi2: bool, checks: int,
                 reuse: _Segment | None = None) -> None:
        self.names = tuple(names)
        # what an exact segment's rows are of, for the next tail to reuse them; a forest keeps none (it is kept over
        # store changes, and would keep a removed object's histograms alive until the next rebuild)
        self.entries: tuple[_Entry, ...] = ()
        kept = [v for e in entries for v in e.kept]
        dtype = np.float16 if all(v.dtype == np.float16 for v in kept) else np.float32
        self.owner = np.repeat(np.arange(len(entries), dtype=np.int32), [e.rows for e in entries])
        self.starts = np.cumsum([0] + [e.rows for e in entries])[:-1]  # first row of each object
        self.checks = checks
        self.kd = None
        self.augmented: np.ndarray | None = None
        if checks > 0 and len(self.owner) >= _KD_MIN_ROWS:
            self.raw = np.concatenate(kept, dtype=dtype)  # one copy of the stored histograms
            # float32, C-contiguous (raw is one concatenation)
            fast = np.sqrt(self.raw, dtype=np.float32) if chi2 else self.raw.astype(np.float32, copy=False)
            cv2.setRNGSeed(0)  # FLANN draws its split dimensions from OpenCV's RNG: the same forest every build
            self.kd = cv2.flann_Index(fast, {"algorithm": 1, "trees": _KD_TREES})  # type: ignore[attr-defined]  # not in the cv2 stubs
            return
        self.entries = tuple(entries)
        if reuse is None or reuse.augmented is None or reuse.raw.dtype != dtype:
            self.raw = np.concatenate(kept, dtype=dtype)
            self.augmented = _augmented(self.raw, chi2)
            return
        # an exact segment (the tail) after a store change: the rows of the objects it held are the same values
        where, ends = {id(e): k for k, e in enumerate(reuse.entries)}, np.r_[reuse.starts[1:], len(reuse.raw)]
        raws, augs = [], []
        for e in entries:
            k = where.get(id(e))
            raws.append(np.concatenate(e.kept, dtype=dtype) if k is None else reuse.raw[reuse.starts[k] : ends[k]])
            augs.append(_augmented(raws[-1], chi2) if k is None else reuse.augmented[reuse.starts[k] : ends[k]])
        self.raw, self.augmented = np.concatenate(raws), np.concatenate(augs)

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays this segment keeps in Python (not FLANN's own copy and trees)."""
        extra = 0 if self.augmented is None else self.augmented.nbytes
        return self.raw.nbytes + self.owner.nbytes + self.starts.nbytes + extra

    def __len__(self) -> int:
        return len(self.raw)

    def candidates(self, fast_q: np.ndarray) -> np.ndarray:
        """(Q, k) candidate rows per query histogram: with the forest its :data:`_NEIGHBOURS` nearest (fast
        distance) over all objects; exactly, the nearest row of each of the :data:`_EXACT_OBJECTS` nearest
        objects (one matrix product, a per-object minimum; only these rows are re-ranked)."""
        if self.kd is not None:
            k = min(_NEIGHBOURS, len(self.raw))
            idx, _ = self.kd.knnSearch(fast_q, k, params={"checks": self.checks})
            idx = idx.astype(np.int64)
            return np.where(idx < 0, -1, idx)
        if self.augmented is None:  # every exact segment keeps it (__init__)
            raise RuntimeError("an exact 3D search segment without its augmented array")
        g = np.hstack([-2.0 * fast_q, np.ones((len(fast_q), 1), np.float32)]) @ self.augmented.T
        ends = np.r_[self.starts[1:], len(self.raw)]
        nearest = np.empty((len(fast_q), len(self.starts)), np.int64)  # (Q, O) each object's nearest row
        for o, (lo, hi) in enumerate(zip(self.starts, ends, strict=True)):  # objects of an exact segment: few
            nearest[:, o] = lo + np.argmin(g[:, lo:hi], axis=1)
        per_object = np.take_along_axis(g, nearest, axis=1)
        k = min(_EXACT_OBJECTS, per_object.shape[1])
        if k == per_object.shape[1]:
            return nearest
        objs = np.argpartition(per_object, k - 1, axis=1)[:, :k]
        return np.take_along_axis(nearest, objs, axis=1)


def _augmented(raw: np.ndarray, chi2: bool) -> np.ndarray:
    """[y, |y|^2] per row of ``raw`` (y: its fast space; [-2 x, 1] @ this^T is the squared fast distance up to |x|^2,
    in one product), each row on its own: a tail keeps the rows of its objects over a store change (issue 12)."""
    dim = raw.shape[1]
    augmented = np.empty((len(raw), dim + 1), np.float32)
    fast = augmented[:, :dim]
    if chi2:
        np.sqrt(raw, out=fast)
    else:
        fast[:] = raw
    augmented[:, dim] = np.einsum("ij,ij->i", fast, fast)
    return augmented


@dataclass(frozen=True)
class ShapeIndex:
    """Every learned view's shape histograms; :meth:`rank` scores a frame's query.

    ``objects``: names in build order; ``n_descriptors``: stored histograms per object (0 if it has none);
    ``dim``: histogram length (None while nothing is stored). Build it with :meth:`build`, passing the previous
    index on a store change so the objects already indexed are not indexed again.
    """

    objects: tuple[str, ...]
    cfg: MatchingConfig
    n_descriptors: tuple[int, ...]
    dim: int | None
    _entries: tuple[_Entry, ...] = field(repr=False)
    _base: _Segment | None = field(repr=False)  # the forest built when the index was last built from scratch
    _tail: _Segment | None = field(repr=False)  # objects not in the base: searched exactly
    _dead: frozenset[str] = field(repr=False, default=frozenset())  # base objects removed or changed since

    @classmethod
    def build(cls, views: Mapping[str, Sequence[np.ndarray]], cfg: MatchingConfig,
              previous: ShapeIndex | None = None) -> ShapeIndex:
        """Index ``views`` (object name -> its views' (M, D) histograms); call once per store change.

        With ``previous`` (the index before the change, same config) its KD-forest is kept: objects learned
        since are searched exactly in a tail (up to :data:`_TAIL_ROWS` histograms), objects removed or changed
        since are left out of its answers; past that (or a quarter of the forest dead), everything is
        indexed afresh. So a learning commit costs the new object's share, not the store's.
        """
        if cfg.shape_metric not in ("chi2", "l2"):
            raise ValueError(f"matching.shape_metric must be 'chi2' or 'l2', got {cfg.shape_metric!r}")
        if not (np.isfinite(cfg.shape_max_distance) and cfg.shape_max_distance >= 0):
            raise ValueError(
                f"matching.shape_max_distance must be a finite number >= 0 (0: no limit), got {cfg.shape_max_distance}"
            )
        if cfg.shape_checks < 0:
            raise ValueError(f"matching.shape_checks must be >= 0 (0: exact search), got {cfg.shape_checks}")
        old = {}
        if previous is not None and previous.cfg == cfg:
            old = dict(zip(previous.objects, previous._entries, strict=True))
        names: list[str] = []
        entries: list[_Entry] = []
        dim: int | None = previous.dim if old and previous is not None else None  # old is empty without previous
        for name, descs in views.items():
            if isinstance(descs, np.ndarray):
                raise ValueError(f"ShapeIndex: views of '{name}' must be a sequence of per-view arrays, not one array")
            name = str(name)
            entry = old.get(name)
            if entry is None or not entry.same(descs):
                hists = []
                for i, d in enumerate(descs):
                    h = _check_hists(d, f"ShapeIndex: object '{name}' view {i}", dim, as_float64=False)
                    if len(h):
                        dim = h.shape[1]
                        hists.append(d)  # checked; kept as given (no float64 copy of the store)
                entry = _Entry(tuple(descs), tuple(hists), sum(len(h) for h in hists))
            names.append(name)
            entries.append(entry)
        if len(set(names)) != len(names):
            raise ValueError(f"ShapeIndex: object names must be unique, got {names}")
        chi2, checks = cfg.shape_metric == "chi2", cfg.shape_checks
        with_rows = [(n, e) for n, e in zip(names, entries, strict=True) if e.rows]
        dead: frozenset[str]
        base, dead = None, frozenset()
        if old and previous is not None and previous._base is not None:
            current = dict(with_rows)
            base = previous._base
            dead = frozenset(n for n in base.names if n not in current or not _same_entry(current[n], old.get(n)))
            base_rows = dict(zip(base.names, np.diff(np.r_[base.starts, len(base)]).tolist(), strict=True))
            dead_rows = sum(base_rows[n] for n in dead)  # the forest's rows (an object removed before is not in old)
            if dead_rows > len(base) // 4:
                base, dead = None, frozenset()
        in_base = set(base.names) - dead if base is not None else set()
        rest = [(n, e) for n, e in with_rows if n not in in_base]
        if base is not None and sum(e.rows for _, e in rest) > _TAIL_ROWS:
            base, dead, in_base, rest = None, frozenset(), set(), with_rows
        if base is None and rest:
            base, rest = _Segment([n for n, _ in rest], [e for _, e in rest], chi2, checks), []
        reuse = previous._tail if old and previous is not None else None  # its objects' rows are not computed again
        tail = _Segment([n for n, _ in rest], [e for _, e in rest], chi2, 0, reuse) if rest else None
        counts = tuple(e.rows for e in entries)
        return cls(tuple(names), cfg, counts, dim, tuple(entries), base, tail, dead)

    @functools.cached_property
    def _stored(self) -> np.ndarray:
        """(S, D) all histograms, object by object (for the exact :meth:`distances`)."""
        width = self.dim or 0
        rows = [np.asarray(v, np.float64) for e in self._entries for v in e.kept]
        return np.concatenate(rows) if rows else np.zeros((0, width))

    @functools.cached_property
    def _search(self) -> np.ndarray:
        """(S, D + 1) float32 [-2 y, |y|^2], y = sqrt(hist) for chi2 (for the exact :meth:`distances`)."""
        y = np.sqrt(self._stored) if self.cfg.shape_metric == "chi2" else self._stored
        return np.hstack([-2.0 * y, np.einsum("ij,ij->i", y, y)[:, None]]).astype(np.float32)

    @functools.cached_property
    def _starts(self) -> np.ndarray:
        """(O + 1,): object o holds rows ``_starts[o]:_starts[o + 1]`` of :attr:`_stored`."""
        return np.concatenate([[0], np.cumsum(self.n_descriptors)]).astype(np.int64)

    def segment_rows(self) -> tuple[int, int]:
        """(histograms searched exactly in the tail, histograms in the KD-forest): how far the store outgrew the
        forest it was indexed with (:mod:`~ocular_skill.perception.index_rebuild`)."""
        forest = len(self._base) if self._base is not None and self._base.kd is not None else 0
        exact = sum(len(s) for s in (self._base, self._tail) if s is not None) - forest
        return exact, forest

    @property
    def backend(self) -> str:
        """"kdtree" when the bulk of the store is in a FLANN KD-forest, else "exact"."""
        return "kdtree" if self._base is not None and self._base.kd is not None else "exact"

    def distances(self, query: np.ndarray) -> np.ndarray:
        """(M, O) distance from each query histogram to its nearest stored histogram of each object (inf: none),
        by the exact (per-object candidates) search: for analyses; the tick uses :meth:`search`."""
        n_obj = len(self.objects)
        if isinstance(query, np.ndarray) and query.size == 0:
            return np.full((0, n_obj), np.inf)
        q = _check_hists(query, "ShapeIndex.rank query", self.dim)
        out = np.full((len(q), n_obj), np.inf)
        if self.dim is None or len(q) == 0:
            return out
        block = max(1, _BLOCK // max(1, len(self._stored)))
        for s in range(0, len(q), block):
            out[s : s + block] = self._nearest(q[s : s + block])
        return out

    def search(self, query: np.ndarray) -> NearestPairs:
        """Per query histogram: the nearest object by the metric, that distance and the nearest other object's.

        Each segment (the KD-forest and the exact tail) gives its :data:`_NEIGHBOURS` nearest histograms by the
        fast distance, over all its objects; those are re-ranked with the exact metric. When none of them belongs to
        another object than the nearest, the other distance is inf (no competitor near: the ratio test passes, as
        it would in the exact search whenever the other objects are farther than the nearest one's own
        neighbours), as for the ORB cue's inverted file.
        """
        n_q = 0 if (isinstance(query, np.ndarray) and query.size == 0) else len(query)
        out = NearestPairs(np.full(n_q, -1, np.int64), np.full(n_q, np.inf), np.full(n_q, np.inf))
        if n_q == 0 or self.dim is None:
            return out
        q = _check_hists(query, "ShapeIndex.rank query", self.dim)
        if not self._owners:  # every object with histograms removed since: nothing to find
            return out
        chi2 = self.cfg.shape_metric == "chi2"
        fast_q = np.ascontiguousarray(np.sqrt(q) if chi2 else q, dtype=np.float32)
        cand_raw, cand_owner = [], []
        for seg, to_global in self._owners:
            rows = seg.candidates(fast_q)
            safe = np.maximum(rows, 0)
            cand_owner.append(np.where(rows >= 0, to_global[seg.owner[safe]], -1))
            cand_raw.append(np.take(seg.raw, safe, axis=0))
        # (M, K, D) float64 (float16/32 -> float64 is exact) and (M, K); one conversion of all segments' rows
        raw = (np.concatenate(cand_raw, axis=1) if len(cand_raw) > 1 else cand_raw[0]).astype(np.float64)
        owner = np.concatenate(cand_owner, axis=1) if len(cand_owner) > 1 else cand_owner[0]
        dist = _chi2_rerank(q, raw) if chi2 else np.sqrt(((q[:, None, :] - raw) ** 2).sum(axis=2))
        dist[owner < 0] = np.inf
        rows = np.arange(n_q)
        j = np.argmin(dist, axis=1)
        d1 = dist[rows, j]
        best = np.where(np.isfinite(d1), owner[rows, j], -1)
        other = np.where(owner != best[:, None], dist, np.inf).min(axis=1)
        return NearestPairs(best, d1, other)

    @functools.cached_property
    def _owners(self) -> tuple[tuple[_Segment, np.ndarray], ...]:
        """The non-empty search segments, each with its objects' indices in ``objects`` (-1: removed or changed
        since the segment was built): computed once per index instead of per query (issue 12)."""
        index = {n: i for i, n in enumerate(self.objects)}
        return tuple((seg, np.array([-1 if n in self._dead else index.get(n, -1) for n in seg.names], np.int64))
                     for seg in (self._base, self._tail) if seg is not None and len(seg) > 0)

    def _nearest(self, q: np.ndarray) -> np.ndarray:
        chi2 = self.cfg.shape_metric == "chi2"
        x = np.sqrt(q) if chi2 else q
        # |y|^2 - 2 x.y for every stored y: the squared fast distance up to |x|^2, constant per row
        g = np.hstack([x, np.ones((len(q), 1))]).astype(np.float32) @ self._search.T
        out = np.full((len(q), len(self.objects)), np.inf)
        rows = np.arange(len(q))
        for o in range(len(self.objects)):
            lo, hi = int(self._starts[o]), int(self._starts[o + 1])
            if hi == lo:
                continue
            seg = g[:, lo:hi]
            k = min(_CANDIDATES, hi - lo)
            cand = np.empty((len(q), k), dtype=np.int64)
            for t in range(k):  # k argmin passes: cheaper than argpartition for small k
                cand[:, t] = np.argmin(seg, axis=1)
                seg[rows, cand[:, t]] = np.inf
            y = self._stored[lo + cand]  # (M, k, D)
            if chi2:
                out[:, o] = chi2_distance(q[:, None, :], y).min(axis=1)
            else:
                out[:, o] = np.sqrt(((q[:, None, :] - y) ** 2).sum(axis=2)).min(axis=1)
        return out

    def unit_scale(self, query: np.ndarray) -> np.ndarray:
        """(M,) factor from distances between histograms scaled to unit mass to :meth:`distances`, per query row.

        sqrt(chi2) grows with the square root of the histograms' mass, l2 with the mass (for histograms of equal
        mass, as every FPFH (600) or PFH (100) row is); the query row's own sum stands for it.
        """
        if isinstance(query, np.ndarray) and query.size == 0:
            return np.zeros(0)
        mass = _check_hists(query, "ShapeIndex.rank query", self.dim).sum(axis=1)
        return np.sqrt(mass) if self.cfg.shape_metric == "chi2" else mass

    def scores(self, query: np.ndarray) -> np.ndarray:
        """Per-object share of the query's descriptors that vote for it (module docstring), in ``objects`` order."""
        pairs = self.search(query)
        n, n_obj = len(pairs.best), len(self.objects)
        scores = np.zeros(n_obj)
        if n == 0 or n_obj == 0:
            return scores
        d1, d2 = pairs.d_best, pairs.d_other
        good = (pairs.best >= 0) & np.isfinite(d1) & (np.isinf(d2) | (d1 < self.cfg.shape_ratio * d2))
        if self.cfg.shape_max_distance > 0:  # open set: a descriptor like nothing learned votes for nothing
            good &= d1 <= self.cfg.shape_max_distance * self.unit_scale(query)
        np.add.at(scores, pairs.best[good], 1.0)
        return scores / n

    def rank(self, query: np.ndarray) -> Ranking:
        """The "shape" ranking of a frame's (M, D) histograms; UNKNOWN when none is good or clear enough."""
        return decide_ranking("shape", self.objects, self.scores(query), self.cfg.shape_min_score,
                              self.cfg.min_margin)
