"""3D local shape descriptors of a ROI cloud: normals, PFH (own numpy implementation) and FPFH (Open3D).

Pure functions: numpy arrays in, numpy arrays out (Open3D only does neighbour search, normals and FPFH).

PFH follows PCL's ``PFHEstimation`` (``pfh.hpp`` / ``pcl::computePairFeatures``) exactly:

- The neighbourhood of a query point is every point within ``radius`` of it, the query point itself included,
  sorted by distance and capped at the ``max_neighbours`` closest (PCL's radius search, sorted, with a cap).
- Every unordered pair (i, j), i > j in that sorted list, gives the Darboux-frame pair features of
  :func:`pair_features` with ``p1`` = neighbour i, ``p2`` = neighbour j (PCL's loop order; it only matters
  when the angle test below ties).
- f1 (theta) is binned over [-pi, pi], f2 (alpha) and f3 (phi) over [-1, 1], 5 bins each (PCL's nr_split 5,
  indices clamped to 0..4); the 125-bin index is ``b1 + 5 * b2 + 25 * b3``. f4 (the distance) is not binned.
- Each pair adds ``100 / (n (n - 1) / 2)`` (n = neighbourhood size); a pair whose features are undefined
  (coincident points, or the line between them parallel to the source normal) adds nothing but still counts
  in n, as in PCL. So a histogram sums to 100 unless such degenerate pairs occur.

Sparse points: a point with fewer than ``min_neighbours`` neighbours (itself included) gets an all-zero PFH row
(PCL would give a NaN row for 0 neighbours and a meaningless histogram for 1-2). Zero rows are the flag:
:func:`shape_descriptors` drops them (and the same points' FPFH rows), so the pipeline never sees them.

Differences from PCL that do not change results beyond float rounding: computations are float64 (PCL uses
float32); PCL's switch test ``acos(|a1|) > acos(|a2|)`` is evaluated as the equivalent ``|a1| < |a2|``, with
near-ties (within 1e-9) treated as exact ties (no swap). That matters: for (nearly) parallel normals the two
orders give phi of opposite sign (bin 0 vs bin 4), so without the tolerance the outcome would hang on the last
bit of rounding. The "zero" tests for undefined pairs are relative (d <= 1e-6 radius, |dp x u| / d <= 1e-6)
instead of exact float zeros.

Known geometry (checked in tests/test_features3d.py):

- Plane: every pair has theta = alpha = phi = 0, so the whole 100 lands in bin 62 (2 + 5*2 + 25*2).
- Sphere of radius R with outward normals: for two points at chord distance d (central angle g), the pair gives
  alpha = 0, phi = -d / (2R) and theta = g = 2 asin(d / (2R)) (both orders of the pair give the same values).
  So a PFH on a sphere depends on nothing but the distribution of d / R over the neighbourhood's pairs, and is
  invariant to rotation, translation and (on average over points) sampling density. The bins by d / R are:
  [0, 0.4) -> 62, [0.4, 2 sin(0.1 pi) = 0.618) -> 37, [0.618, 1.2) -> 38, [1.2, 2 sin(0.3 pi) = 1.618) -> 13,
  [1.618, 2] -> 14. With radius < 0.2 R every pair falls in bin 62 (a small patch of a sphere looks like a
  plane to PFH at 5 bins). For uniform sampling the limit shares are fixed by the cap geometry: radius 0.5 R
  gives 43.3 / 33.9 / 22.8 % in bins 62 / 37 / 38; radius R gives 13.6 / 15.8 / 49.5 / 20.3 / 0.8 % in bins
  62 / 37 / 38 / 13 / 14 (Monte Carlo over pairs in uniform caps; the PFH means at 1000 to 8000 points match
  them to 0.2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ocular_skill.config import ShapeConfig
from ocular_skill.perception.open3d_light import open3d as o3d
from ocular_skill.vocabulary import FPFH_BINS, PFH_BINS, PFH_SPLIT, SHAPE_DESCRIPTOR_BINS

MIN_POINTS = 10
"""A cloud with fewer points gives no shape descriptors (normals and neighbourhoods would be meaningless)."""

MIN_NEIGHBOURS = 5
"""Default: a point needs this many neighbours (itself included) within the feature radius for a descriptor."""

_TIE = 1e-9  # |n1 . dp| and |n2 . dp| / d closer than this count as a tie (no swap, PCL's exact-tie outcome)
_PAIR_BLOCK = 1 << 21  # pair slots per block in pfh(): bounds memory (~ 100 MB of temporaries)
_DENSE_TABLE = 4096  # clouds up to this size look pair bins up in an N x N table, larger ones by sorting
_FPFH_TAKES_INDICES = "indices" in (o3d.pipelines.registration.compute_fpfh_feature.__doc__ or "")
"""Open3D 0.19+ describes only the given points (0.18, which setup.py still allows, describes every point)."""


def _morton_spread_table() -> np.ndarray:
    """(1024,) uint64: the 10 bits of each cell coordinate moved to every third bit (bit b to bit 3b), so a Z-order
    code is three table look-ups, x | y << 1 | z << 2 (the bit loop it replaces cost 0.44 ms per ROI, this 0.11)."""
    values = np.arange(1024, dtype=np.uint64)
    table = np.zeros(1024, dtype=np.uint64)
    for bit in range(10):
        table |= ((values >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit)
    return table


_MORTON_SPREAD = _morton_spread_table()


def descriptor_dim(kind: str) -> int:
    """Histogram length of a descriptor kind ("pfh" -> 125, "fpfh" -> 33)."""
    if kind not in SHAPE_DESCRIPTOR_BINS:
        raise ValueError(f"unknown shape descriptor {kind!r}: expected 'pfh' or 'fpfh'")
    return SHAPE_DESCRIPTOR_BINS[kind]


def _check_cloud(points: np.ndarray, name: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must be an Nx3 array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(p), axis=1)))
        raise ValueError(f"{name} has {bad} non-finite rows (drop NaN points before computing 3D features)")
    return p


def _check_normals(normals: np.ndarray, n: int) -> np.ndarray:
    nr = _check_cloud(normals, "normals")
    if nr.shape[0] != n:
        raise ValueError(f"normals has {nr.shape[0]} rows but points has {n}")
    return nr


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v}")


def _o3d_cloud(points: np.ndarray, normals: np.ndarray | None = None) -> o3d.geometry.PointCloud:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(normals)
    return pcd


def _check_indices(indices: np.ndarray | None, n: int) -> np.ndarray:
    if indices is None:
        return np.arange(n)
    q = np.asarray(indices)
    if q.ndim != 1 or (q.size and (not np.issubdtype(q.dtype, np.integer) or q.min() < 0 or q.max() >= n)):
        raise ValueError(f"indices must be a 1-D array of point indices in [0, {n}), got {q!r:.80}")
    return q.astype(np.int64)


def neighbourhoods(
    points: np.ndarray, radius: float, max_nn: int, indices: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Radius neighbourhoods in ``points``, closest first (the query point itself included), capped at ``max_nn``.

    Queries are ``points[indices]`` (all points by default). Returns ``(neighbours (Q, K) int64 padded with
    -1, counts (Q,) int64)``, K <= max_nn.
    """
    p = _check_cloud(points)
    _check_positive(radius=radius, max_nn=max_nn)
    q = _check_indices(indices, p.shape[0])
    if q.size == 0:
        return np.zeros((0, 0), np.int64), np.zeros(0, np.int64)
    nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(p))  # type: ignore[call-overload]  # open3d stubs
    if not nns.hybrid_index(float(radius)):
        raise RuntimeError("Open3D could not build the hybrid neighbour index")
    # the open3d stubs make Tensor's dtype and device required; both default (from the array, the CPU)
    idx, _, counts = nns.hybrid_search(o3d.core.Tensor(p[q]), float(radius), int(max_nn))  # type: ignore[call-overload]
    idx, counts = idx.numpy().astype(np.int64), counts.numpy().astype(np.int64)
    k = int(counts.max())
    return idx[:, :k], counts


def estimate_normals(
    points: np.ndarray, radius: float, max_nn: int, viewpoint: Sequence[float] = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """Nx3 unit surface normals by PCA over the hybrid (radius, max_nn) neighbourhood, flipped towards ``viewpoint``.

    Like PCL's ``flipNormalTowardsViewpoint``: every normal n at p satisfies n . (viewpoint - p) >= 0; the
    camera sits at the origin of the optical frame. Open3D gives points with fewer than 3 neighbours the
    normal (0, 0, 1) before flipping; such points get no descriptor anyway (see :data:`MIN_NEIGHBOURS`).
    """
    p = _check_cloud(points)
    _check_positive(radius=radius, max_nn=max_nn)
    vp = np.asarray(viewpoint, dtype=np.float64).reshape(-1)
    if vp.shape != (3,) or not np.all(np.isfinite(vp)):
        raise ValueError(f"viewpoint must be 3 finite numbers, got {viewpoint}")
    if p.shape[0] == 0:
        return np.zeros((0, 3))
    return _normals_into(_o3d_cloud(p), p, radius, max_nn, vp).copy()


def _normals_into(pcd: o3d.geometry.PointCloud, p: np.ndarray, radius: float, max_nn: int,
                  vp: np.ndarray) -> np.ndarray:
    """:func:`estimate_normals` on ``pcd`` (the cloud of the checked ``p``), flipped in its own buffer: returns the
    (N, 3) view of ``pcd.normals``, so FPFH can run on the same cloud without converting points or normals again."""
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=int(max_nn)))
    nr = np.asarray(pcd.normals)  # a view of the cloud's normals (Vector3dVector's buffer)
    flip = np.einsum("ij,ij->i", nr, vp - p) < 0  # done here, not by Open3D, so the rule is PCL's exactly
    nr[flip] *= -1.0
    return nr


def dense_points(points: np.ndarray, radius: float, min_neighbours: int) -> np.ndarray:
    """(N,) bool: the points with at least ``min_neighbours`` points (themselves included) closer than ``radius``.

    The same test as ``counts >= min_neighbours`` over :func:`neighbourhoods` with a cap of at least
    ``min_neighbours``: Open3D's radius search keeps the points at squared distance < radius^2 (nanoflann's
    radius result set), and its k-nearest search with k = ``min_neighbours`` returns the k smallest of the same
    squared distances, so a point has k neighbours within the radius exactly when its k-th nearest is closer
    than radius^2. Half the cost of the capped radius search, which sorts and returns every neighbour (issue 12:
    on the speed bench's captured ROIs, one core, 0.27 instead of 0.57 ms median).
    """
    p = _check_cloud(points)
    _check_positive(radius=radius, min_neighbours=min_neighbours)
    k = math.ceil(min_neighbours)  # counts >= 4.5 is counts >= 5
    if p.shape[0] < k:
        return np.zeros(p.shape[0], dtype=bool)
    nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(p))  # type: ignore[call-overload]  # open3d stubs
    if not nns.knn_index():
        raise RuntimeError("Open3D could not build the neighbour index")
    _, d2 = nns.knn_search(o3d.core.Tensor(p), k)  # type: ignore[call-overload]  # squared distances, ascending
    return np.asarray(d2.numpy()[:, k - 1] < float(radius) * float(radius))


def pair_features(
    p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """PCL's ``computePairFeatures`` for K pairs at once: ``(features (K, 4) = theta, alpha, phi, d; valid (K,))``.

    With dp = p2 - p1 and d = |dp|: the source is the point whose normal makes the smaller angle with the
    line (p1 unless |n1 . dp| < |n2 . dp|, in which case the roles swap and dp flips). With u = source normal,
    v = dp x u / |dp x u|, w = u x v and nt the target normal: theta = atan2(w . nt, u . nt), alpha = v . nt,
    phi = u . dp / d, d = d. Pairs with d = 0 or dp x u = 0 are invalid (features 0), as PCL returns false.
    """
    p1, n1, p2, n2 = (np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in (p1, n1, p2, n2))
    if not (p1.shape == n1.shape == p2.shape == n2.shape):
        raise ValueError(f"pair_features: shapes differ: {p1.shape}, {n1.shape}, {p2.shape}, {n2.shape}")
    dp = p2 - p1
    d = np.sqrt(np.einsum("ij,ij->i", dp, dp))
    ok = d > 0
    safe_d = np.where(ok, d, 1.0)
    a1 = np.einsum("ij,ij->i", n1, dp) / safe_d
    a2 = np.einsum("ij,ij->i", n2, dp) / safe_d
    swap = np.abs(a2) - np.abs(a1) > _TIE  # acos(|a1|) > acos(|a2|), near-ties kept unswapped
    u = np.where(swap[:, None], n2, n1)
    nt = np.where(swap[:, None], n1, n2)
    dp = np.where(swap[:, None], -dp, dp)
    phi = np.where(swap, -a2, a1)
    v = np.cross(dp, u)
    v_norm = np.sqrt(np.einsum("ij,ij->i", v, v))
    ok &= v_norm > 0
    v = v / np.where(ok, v_norm, 1.0)[:, None]
    w = np.cross(u, v)
    alpha = np.einsum("ij,ij->i", v, nt)
    theta = np.arctan2(np.einsum("ij,ij->i", w, nt), np.einsum("ij,ij->i", u, nt))
    f = np.stack([theta, alpha, phi, d], axis=1)
    f[~ok] = 0.0
    return f, ok


def pfh_bin(features: np.ndarray, nr_split: int = PFH_SPLIT) -> np.ndarray:
    """PCL's PFH bin index of each pair: theta over [-pi, pi], alpha and phi over [-1, 1], clamped."""
    f = np.asarray(features, dtype=np.float64).reshape(-1, 4)
    return _bin_index(f[:, 0], f[:, 1], f[:, 2], nr_split)


def pfh(
    points: np.ndarray,
    normals: np.ndarray,
    radius: float,
    max_neighbours: int,
    min_neighbours: int = MIN_NEIGHBOURS,
    indices: np.ndarray | None = None,
) -> np.ndarray:
    """(Q, 125) float32 PFH of ``points[indices]`` (all N points by default; PCL's definition, module docstring).

    Neighbourhoods are searched in all of ``points`` (PCL's search surface). Rows of points with fewer than
    ``min_neighbours`` neighbours (itself included, at least 2) are all zero.

    Speed: neighbourhoods overlap, so the Q * K (K - 1) / 2 pair slots hold far fewer distinct point pairs
    (about 6x fewer for a 1 cm ROI with K = 40). Each distinct pair is evaluated once, vectorised
    (:func:`_pair_bins`), and the slots look their bin up, like PCL's optional feature cache. A pair's bin does
    not depend on its order except at a tie of the switch test, where PCL keeps p1 as source: for those
    pairs both orders are evaluated. No Python loop per point or pair; blocks of neighbourhoods bound memory.
    """
    p = _check_cloud(points)
    nr = _unit(_check_normals(normals, p.shape[0]))
    _check_positive(radius=radius, max_neighbours=max_neighbours)
    if min_neighbours < 2:
        raise ValueError(f"min_neighbours must be >= 2 (a pair needs two points), got {min_neighbours}")
    q = _check_indices(indices, p.shape[0])
    out = np.zeros((q.size, PFH_BINS), dtype=np.float64)
    if q.size == 0:
        return out.astype(np.float32)
    idx, counts = neighbourhoods(p, radius, max_neighbours, q)
    k = idx.shape[1]
    if k < 2:
        return out.astype(np.float32)
    n = p.shape[0]
    incr = 100.0 / np.maximum(counts * (counts - 1) // 2, 1)  # PCL: 100 / (n (n - 1) / 2), n incl. the point
    rows = np.flatnonzero(counts >= min_neighbours)
    if n > _DENSE_TABLE:  # spatially coherent blocks keep each block's set of points small
        cell = np.floor(p[q[rows]] / (4.0 * radius)).astype(np.int64)
        rows = rows[np.lexsort(cell.T[::-1])]
    pi, pj = np.tril_indices(k, -1)  # pi > pj: p1 = neighbour pi, p2 = neighbour pj, as PCL loops
    block = max(1, (_PAIR_BLOCK if n <= _DENSE_TABLE else _PAIR_BLOCK // 2) // len(pi))
    for start in range(0, len(rows), block):
        r = rows[start : start + block]
        hist = _pfh_block(p, nr, idx[r], counts[r], pi, pj, radius)
        out[r] = hist * incr[r, None]
    return out.astype(np.float32)


def _pfh_block(
    p: np.ndarray, nr: np.ndarray, nb: np.ndarray, counts: np.ndarray, pi: np.ndarray, pj: np.ndarray, radius: float
) -> np.ndarray:
    """(B, 125) pair counts per bin of B neighbourhoods (``nb``: their point indices, -1 padded)."""
    used = pi[None, :] < counts[:, None]
    if len(p) > _DENSE_TABLE:  # renumber the block's points 0..U-1 so a U x U table may do
        pts = np.unique(nb[nb >= 0])
        nb = np.where(nb >= 0, np.searchsorted(pts, nb), -1)
        p, nr = p[pts], nr[pts]
    n = len(p)
    stride = n + 1  # point index n stands for "no pair" (slots beyond a neighbourhood's count)
    dense = n <= _DENSE_TABLE
    nb = nb.astype(np.int32 if stride * stride < 2**31 else np.int64)
    a = np.where(used, np.take(nb, pi, axis=1), nb.dtype.type(n))  # (B, P) p1 of each pair slot
    b = np.where(used, np.take(nb, pj, axis=1), nb.dtype.type(n))  # p2
    lo = np.minimum(a, b)
    pair_key = lo * stride + (a + b - lo)
    if dense:
        seen = np.zeros(stride * stride, dtype=bool)
        seen[pair_key] = True
        seen[-1] = False
        keys = np.flatnonzero(seen)
    else:
        keys = np.unique(pair_key)
        keys = keys[keys != stride * stride - 1]
    ulo, uhi = keys // stride, keys % stride
    bin_lh, tie = _pair_bins(p[ulo], nr[ulo], p[uhi], nr[uhi], radius)  # p1 = the lower point index
    bin_hl = bin_lh.copy()
    if np.any(tie):
        bin_hl[tie], _ = _pair_bins(p[uhi[tie]], nr[uhi[tie]], p[ulo[tie]], nr[ulo[tie]], radius)
    bin_lh[bin_lh < 0] = PFH_BINS  # undefined pairs and empty slots count in an extra bin, then dropped
    bin_hl[bin_hl < 0] = PFH_BINS
    if dense:
        table = np.full(stride * stride, PFH_BINS, dtype=np.int16)
        table[keys] = bin_lh
        table[uhi * stride + ulo] = bin_hl
        bins = table.take(a * stride + b)
    else:
        pos = np.minimum(np.searchsorted(keys, pair_key), len(keys) - 1)
        found = keys[pos] == pair_key
        bins = np.where(found, np.where(a < b, bin_lh[pos], bin_hl[pos]), PFH_BINS)
    flat = np.arange(len(nb), dtype=np.int64)[:, None] * (PFH_BINS + 1) + bins
    hist = np.bincount(flat.ravel(), minlength=len(nb) * (PFH_BINS + 1)).reshape(-1, PFH_BINS + 1)
    return hist[:, :PFH_BINS]


def _unit(normals: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(normals, axis=1)
    if np.any(norm == 0):
        raise ValueError(f"normals has {int(np.count_nonzero(norm == 0))} zero rows; PFH needs unit normals")
    return normals / norm[:, None]


def _bin_index(theta: np.ndarray, alpha: np.ndarray, phi: np.ndarray, nr_split: int) -> np.ndarray:
    b1 = np.clip(np.floor(nr_split * ((theta + np.pi) / (2.0 * np.pi))), 0, nr_split - 1)
    b2 = np.clip(np.floor(nr_split * ((alpha + 1.0) * 0.5)), 0, nr_split - 1)
    b3 = np.clip(np.floor(nr_split * ((phi + 1.0) * 0.5)), 0, nr_split - 1)
    return (b1 + nr_split * b2 + nr_split * nr_split * b3).astype(np.int64)


_COS_02PI = float(np.cos(0.2 * np.pi))  # theta bin edges at +-0.2 pi and +-0.6 pi (5 bins over [-pi, pi])
_COS_06PI = float(np.cos(0.6 * np.pi))


def _pair_bins(
    p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """PFH bin (-1 for an undefined pair) and switch-test tie flag of each pair, for 5 bins per angle.

    The bin :func:`pfh_bin` gives for :func:`pair_features`, from scalar products instead of the explicit
    frame: with a1 = n1 . dp / d, a2 = n2 . dp / d, c = n1 . n2 (the same for both orders) and
    phi = a1, or -a2 when swapped: s = sqrt(1 - phi^2) = |dp x u| / d; alpha = det[dp, n1, n2] / (d s) (equal
    whether swapped or not); w . nt = (a2 - a1 c) / s, or (a2 c - a1) / s when swapped; u . nt = c. theta's
    bin follows from cos(theta) = c / |(c, w . nt)| against cos(0.2 pi), cos(0.6 pi) and the sign of w . nt,
    so no arctan is needed (numpy's arctan2 was 60 % of the run time).
    Undefined (PCL returns false): d <= 1e-6 radius (coincident points) or s^2 <= 1e-12 (dp along u).
    """
    dp = p2 - p1
    d2 = np.einsum("ij,ij->i", dp, dp)
    ok = d2 > (1e-6 * radius) ** 2
    d = np.sqrt(np.where(ok, d2, 1.0))
    a1 = np.einsum("ij,ij->i", n1, dp) / d
    a2 = np.einsum("ij,ij->i", n2, dp) / d
    c = np.einsum("ij,ij->i", n1, n2)
    det = (  # dp . (n1 x n2)
        dp[:, 0] * (n1[:, 1] * n2[:, 2] - n1[:, 2] * n2[:, 1])
        + dp[:, 1] * (n1[:, 2] * n2[:, 0] - n1[:, 0] * n2[:, 2])
        + dp[:, 2] * (n1[:, 0] * n2[:, 1] - n1[:, 1] * n2[:, 0])
    )
    diff = np.abs(a2) - np.abs(a1)
    swap = diff > _TIE
    tie = np.abs(diff) <= _TIE
    phi = np.where(swap, -a2, a1)
    s2 = 1.0 - phi * phi
    ok &= s2 > 1e-12
    s = np.sqrt(np.where(ok, s2, 1.0))
    alpha = det / (d * s)
    wn = np.where(swap, a2 * c - a1, a2 - a1 * c) / s
    r = np.sqrt(c * c + wn * wn)
    neg = np.signbit(wn)
    b1 = np.where(
        (c > _COS_02PI * r) | (r == 0), 2, np.where(c > _COS_06PI * r, np.where(neg, 1, 3), np.where(neg, 0, 4))
    )
    b2 = np.clip(np.floor(PFH_SPLIT * ((alpha + 1.0) * 0.5)), 0, PFH_SPLIT - 1).astype(np.int64)
    b3 = np.clip(np.floor(PFH_SPLIT * ((phi + 1.0) * 0.5)), 0, PFH_SPLIT - 1).astype(np.int64)
    bins = b1 + PFH_SPLIT * b2 + PFH_SPLIT * PFH_SPLIT * b3
    bins[~ok] = -1
    return bins, tie & ok


def fpfh(points: np.ndarray, normals: np.ndarray, radius: float, max_nn: int,
         indices: np.ndarray | None = None) -> np.ndarray:
    """(N, 33) float32 FPFH of every point via Open3D (``compute_fpfh_feature``, hybrid radius/max_nn search), or
    (Q, 33) of ``points[indices]`` only, with the whole cloud as their neighbourhood.

    Open3D's convention: each 11-bin part sums to 200 (the point's own SPFH, 100, plus the distance-weighted
    neighbours' SPFHs normalised to 100); points without neighbours get an all-zero row. With ``indices`` Open3D
    (0.19 and later) computes the SPFHs of those points and their neighbours only: the same rows as the full
    computation (issue 12: 2.2 instead of 2.8 ms median, 4.3 instead of 6.1 p95, for the 150 described points of
    the speed bench's ROIs); an older Open3D computes every row and the rows are taken from it.
    """
    p = _check_cloud(points)
    nr = _check_normals(normals, p.shape[0])
    _check_positive(radius=radius, max_nn=max_nn)
    q = None if indices is None else _check_indices(indices, p.shape[0])
    if p.shape[0] == 0 or (q is not None and q.size == 0):
        return np.zeros((0, FPFH_BINS), dtype=np.float32)
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=int(max_nn))
    if q is not None and _FPFH_TAKES_INDICES:
        feat = o3d.pipelines.registration.compute_fpfh_feature(_o3d_cloud(p, nr), search, q.tolist())
        return np.asarray(feat.data, dtype=np.float32).T.copy()
    feat = o3d.pipelines.registration.compute_fpfh_feature(_o3d_cloud(p, nr), search)  # type: ignore[call-arg]
    rows = np.asarray(feat.data, dtype=np.float32).T
    return (rows if q is None else rows[q]).copy()


def spread_subset(points: np.ndarray, m: int) -> np.ndarray:
    """Sorted indices of ``m`` points spread over the cloud, deterministic and O(N log N).

    The points are ordered along a Z-order (Morton) curve over a 1024^3 grid of their bounding box, which keeps
    nearby points nearby in the order, and every (N / m)-th is taken. All indices when N <= m. (Farthest-point
    sampling covers a little more evenly but cost 5-8 ms per ROI in Python, as much as FPFH itself.)
    """
    p = _check_cloud(points)
    n = p.shape[0]
    if m >= n:
        return np.arange(n)
    if m <= 0:
        return np.zeros(0, dtype=np.int64)
    lo = p.min(axis=0)
    span = p.max(axis=0) - lo  # np.ptp
    span[span <= 0] = 1.0
    cell = np.floor((p - lo) / span * 1023.999)  # in [0, 1023]: p - lo <= span as rounded
    if not np.isfinite(cell).all():  # an extent overflowing float64 gives NaN
        cell = np.nan_to_num(cell, nan=0.0).clip(0, 1023)
    cell = cell.astype(np.intp)
    x, y, z = _MORTON_SPREAD[cell[:, 0]], _MORTON_SPREAD[cell[:, 1]], _MORTON_SPREAD[cell[:, 2]]
    code = x | (y << np.uint64(1)) | (z << np.uint64(2))  # interleave the 10 bits of x, y, z
    order = np.argsort(code, kind="stable")
    return np.sort(order[((np.arange(m) + 0.5) * n / m).astype(np.int64)])


def shape_descriptors(points: np.ndarray, cfg: ShapeConfig) -> np.ndarray:
    """The pipeline's one call: (M, D) float32 descriptors of a ROI cloud (already filtered and downsampled).

    Non-finite points are dropped; normals use ``cfg.normal_radius`` and the camera at the origin; the
    descriptor (``cfg.descriptor``) uses ``cfg.feature_radius`` and ``cfg.max_neighbours`` (which also caps
    the normal neighbourhood). Points with fewer than ``cfg.min_neighbours`` neighbours within the feature
    radius get no descriptor. Of the rest, at most ``cfg.max_descriptors`` points spread over the cloud
    (:func:`spread_subset`; 0 keeps all) are described, with all points as the neighbourhood surface: matching
    cost grows with query x stored descriptors, and PFH's own cost with the described points.
    Fewer than :data:`MIN_POINTS` points give a (0, D) array.
    """
    dim = descriptor_dim(cfg.descriptor)
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"shape_descriptors: points must be an Nx3 array, got shape {p.shape}")
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] < MIN_POINTS:
        return np.zeros((0, dim), dtype=np.float32)
    pcd = _o3d_cloud(p)
    nr = _normals_into(pcd, p, cfg.normal_radius, cfg.max_neighbours, np.zeros(3))
    keep = np.flatnonzero(dense_points(p, cfg.feature_radius, cfg.min_neighbours))
    if cfg.max_descriptors and len(keep) > cfg.max_descriptors:
        keep = keep[spread_subset(p[keep], cfg.max_descriptors)]
    if cfg.descriptor == "pfh":
        return pfh(p, nr.copy(), cfg.feature_radius, cfg.max_neighbours, cfg.min_neighbours, indices=keep)
    if not _FPFH_TAKES_INDICES or len(keep) == 0:
        return fpfh(p, nr.copy(), cfg.feature_radius, cfg.max_neighbours, indices=keep)
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=float(cfg.feature_radius), max_nn=int(cfg.max_neighbours))
    feat = o3d.pipelines.registration.compute_fpfh_feature(pcd, search, keep.tolist())  # fpfh() on the same cloud
    return np.asarray(feat.data, dtype=np.float32).T.copy()
