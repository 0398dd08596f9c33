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

Search: brute-force chi2 costs (query x stored x bins) divisions: 15 s for 786 x 36 000 FPFH, 56 s for PFH
(benchmarks/bench_3d.py on the 2-CPU dev machine).
Instead, per object, the ``_CANDIDATES`` nearest stored histograms are found with one float32 matrix product
(``|y|^2 - 2 x.y``, augmented so no extra pass is needed) and then re-ranked with the exact metric in float64.
For chi2 the candidates come from the Hellinger-type distance ``h(x, y) = sum_i (sqrt(x_i) - sqrt(y_i))^2``,
which bounds it term by term: ``h <= chi2 <= 2 h`` (since ``(x - y)^2 / (x + y) = (sqrt x - sqrt y)^2 *
(sqrt x + sqrt y)^2 / (x + y)`` and the last factor is in [1, 2]). So the chi2 nearest neighbour is found
approximately: measured on 10 objects x 10 views of real ROIs (benchmarks/bench_3d.py), the re-ranked minimum
equals brute-force chi2 for 97 % (FPFH) / 96 % (PFH) of (query, object) pairs with 4 candidates (about 75 %
with 1), it exceeds it by 0.09 % on average, and the nearest object was the same for every query descriptor.
For l2 the candidates are exact up to float32 rounding. Cost is dominated by the matrix product, linear in
query x stored histograms, hence ``ShapeConfig.max_descriptors``.

Decision (as the 2D cues): UNKNOWN if the best score is 0, below ``shape_min_score``, tied with the second, or
ahead of it by less than ``min_margin`` times the best (relative margin); an empty index or query gives UNKNOWN.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ocular_skill.config import MatchingConfig
from ocular_skill.types import Ranking, decide_ranking
from ocular_skill.vocabulary import FPFH_BINS, PFH_BINS

_CANDIDATES = 4
"""Per query and object, nearest stored histograms (by the fast distance) re-ranked with the exact metric."""

_BLOCK = 1 << 22
"""Query x stored distances computed per block (bounds memory to ~16 MB of float32)."""


def _check_hists(h: np.ndarray, what: str, dim: int | None) -> np.ndarray:
    """(M, D) float64, finite and >= 0; any empty array counts as no descriptors."""
    if not isinstance(h, np.ndarray):
        raise ValueError(f"{what}: shape descriptors must be a numpy array, got {type(h).__name__}")
    if h.size == 0:
        return np.zeros((0, dim or 0))
    if h.ndim != 2 or not (np.issubdtype(h.dtype, np.floating) or np.issubdtype(h.dtype, np.integer)):
        raise ValueError(f"{what}: shape descriptors must be an MxD numeric array, got {h.dtype} {h.shape}")
    if dim is not None and h.shape[1] != dim:
        raise ValueError(f"{what}: descriptors have {h.shape[1]} values, the index holds {dim} "
                         f"(pfh {PFH_BINS}, fpfh {FPFH_BINS})")
    out = np.asarray(h, dtype=np.float64)
    if not np.all(np.isfinite(out)) or np.any(out < 0):
        raise ValueError(f"{what}: histograms must be finite and >= 0")
    return out


def chi2_distance(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """sqrt(chi2) between histograms, broadcasting over leading axes (last axis = bins)."""
    s = x + y
    t = np.where(s > 0, (x - y) ** 2 / np.where(s > 0, s, 1.0), 0.0)
    return np.sqrt(t.sum(axis=-1))


@dataclass(frozen=True)
class ShapeIndex:
    """Every learned view's shape histograms, stacked per object; :meth:`rank` scores a frame's query.

    ``objects``: names in build order; ``n_descriptors``: stored histograms per object (0 if it has none);
    ``dim``: histogram length (None while nothing is stored).
    """

    objects: tuple[str, ...]
    cfg: MatchingConfig
    n_descriptors: tuple[int, ...]
    dim: int | None
    _stored: np.ndarray = field(repr=False)  # (S, D) all histograms, object by object
    _search: np.ndarray = field(repr=False)  # (S, D + 1) float32 [-2 y, |y|^2], y = sqrt(hist) for chi2
    _starts: np.ndarray = field(repr=False)  # (O + 1,) object o holds rows _starts[o]:_starts[o + 1]

    @classmethod
    def build(cls, views: Mapping[str, Sequence[np.ndarray]], cfg: MatchingConfig) -> ShapeIndex:
        """Index ``views`` (object name -> its views' (M, D) histograms); call once per store change."""
        if cfg.shape_metric not in ("chi2", "l2"):
            raise ValueError(f"matching.shape_metric must be 'chi2' or 'l2', got {cfg.shape_metric!r}")
        if not (np.isfinite(cfg.shape_max_distance) and cfg.shape_max_distance >= 0):
            raise ValueError(
                f"matching.shape_max_distance must be a finite number >= 0 (0: no limit), got {cfg.shape_max_distance}"
            )
        names: list[str] = []
        per_object: list[np.ndarray] = []
        dim: int | None = None
        for name, descs in views.items():
            if isinstance(descs, np.ndarray):
                raise ValueError(f"ShapeIndex: views of '{name}' must be a sequence of per-view arrays, not one array")
            hists = []
            for i, d in enumerate(descs):
                h = _check_hists(d, f"ShapeIndex: object '{name}' view {i}", dim)
                if len(h):
                    dim = h.shape[1]
                    hists.append(h)
            names.append(str(name))
            per_object.append(hists)
        if len(set(names)) != len(names):
            raise ValueError(f"ShapeIndex: object names must be unique, got {names}")
        width = dim or 0
        stacked = [np.concatenate(h) if h else np.zeros((0, width)) for h in per_object]
        stored = np.concatenate(stacked) if stacked else np.zeros((0, width))
        y = np.sqrt(stored) if cfg.shape_metric == "chi2" else stored
        search = np.hstack([-2.0 * y, np.einsum("ij,ij->i", y, y)[:, None]]).astype(np.float32)
        starts = np.concatenate([[0], np.cumsum([len(s) for s in stacked])]).astype(np.int64)
        return cls(tuple(names), cfg, tuple(len(s) for s in stacked), dim, stored, search, starts)

    def distances(self, query: np.ndarray) -> np.ndarray:
        """(M, O) distance from each query histogram to its nearest stored histogram of each object (inf: none)."""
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

    def search(self, query: np.ndarray) -> np.ndarray:
        """The nearest-neighbour search alone (no scoring): what :meth:`scores` spends its time on."""
        return self.distances(query)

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
        dist = self.distances(query)
        n, n_obj = dist.shape
        scores = np.zeros(n_obj)
        if n == 0 or n_obj == 0:
            return scores
        best = np.argmin(dist, axis=1)
        d1 = dist[np.arange(n), best]
        if n_obj > 1:
            others = dist.copy()
            others[np.arange(n), best] = np.inf
            d2 = others.min(axis=1)
        else:
            d2 = np.full(n, np.inf)
        good = np.isfinite(d1) & (np.isinf(d2) | (d1 < self.cfg.shape_ratio * d2))
        if self.cfg.shape_max_distance > 0:  # open set: a descriptor like nothing learned votes for nothing
            good &= d1 <= self.cfg.shape_max_distance * self.unit_scale(query)
        np.add.at(scores, best[good], 1.0)
        return scores / n

    def rank(self, query: np.ndarray) -> Ranking:
        """The "shape" ranking of a frame's (M, D) histograms; UNKNOWN when none is good or clear enough."""
        return decide_ranking("shape", self.objects, self.scores(query), self.cfg.shape_min_score,
                              self.cfg.min_margin)
