"""Memory of the 3D index (issue 12, peak RSS at 100 objects): one float32 copy of the stored histograms per search
segment, no fast-space copy beside FLANN's own, no float64 copy of the store while building; the search answers are
those of the exact search as before."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import MatchingConfig
from ocular_skill.perception import match3d as m3
from ocular_skill.perception.match3d import ShapeIndex

CFG = MatchingConfig()


def _views(n_obj: int, per_view: int, views: int, seed: int, dtype: type = np.float32) -> dict[str, list[np.ndarray]]:
    """Objects of FPFH-like histograms (33 bins, sum 100) scattered around one pattern each."""
    rng = np.random.default_rng(seed)
    out = {}
    for o in range(n_obj):
        centre = rng.dirichlet(np.full(33, 0.5)) * 100
        out[f"o{o}"] = [
            (lambda h: (100.0 * h / h.sum(axis=1, keepdims=True)).astype(dtype))(
                np.abs(centre[None, :] + rng.normal(0, 0.02 * centre.max(), (per_view, 33))))
            for _ in range(views)
        ]
    return out


def _jitter(h: np.ndarray, seed: int) -> np.ndarray:
    """Stored histograms, each bin scaled by 0.9-1.1: near its object, never one of its rows."""
    return (h * np.random.default_rng(seed).uniform(0.9, 1.1, h.shape)).astype(np.float32)


def _rows(views: dict[str, list[np.ndarray]]) -> int:
    return sum(len(v) for vs in views.values() for v in vs)


@pytest.mark.parametrize("metric", ["chi2", "l2"])
def test_a_forest_segment_keeps_one_float32_copy_and_no_fast_space_array(metric):
    views = _views(8, 150, 2, seed=1)  # 2 400 rows: above _KD_MIN_ROWS
    index = ShapeIndex.build(views, dataclasses.replace(CFG, shape_metric=metric))
    seg = index._base
    assert index.backend == "kdtree" and seg is not None and seg.kd is not None
    assert seg.raw.dtype == np.float32 and seg.raw.shape == (_rows(views), 33) and seg.raw.flags.c_contiguous
    assert seg.augmented is None  # FLANN holds its own copy of the fast space; nothing else is kept for it
    assert seg.owner.dtype == np.int32
    assert not hasattr(seg, "fast")
    assert seg.nbytes <= seg.raw.nbytes * 1.05  # the histograms once, plus row owners and object starts
    np.testing.assert_array_equal(seg.raw, np.concatenate([v for vs in views.values() for v in vs]))


@pytest.mark.parametrize("metric", ["chi2", "l2"])
def test_an_exact_segment_keeps_the_fast_space_with_its_norms(metric):
    views = _views(3, 100, 2, seed=2)  # 600 rows: searched exactly
    index = ShapeIndex.build(views, dataclasses.replace(CFG, shape_metric=metric))
    seg = index._base
    assert index.backend == "exact" and seg is not None and seg.kd is None and seg.augmented is not None
    assert seg.augmented.dtype == np.float32 and seg.augmented.shape == (600, 34)
    fast = np.sqrt(seg.raw) if metric == "chi2" else seg.raw
    np.testing.assert_array_equal(seg.augmented[:, :33], fast)
    half = ShapeIndex.build({k: [v.astype(np.float16) for v in vs] for k, vs in views.items()},
                            dataclasses.replace(CFG, shape_metric=metric))._base
    assert half is not None and half.raw.dtype == np.float16 and half.augmented is not None
    assert half.augmented.dtype == np.float32
    np.testing.assert_allclose(seg.augmented[:, 33], (fast.astype(np.float64) ** 2).sum(axis=1), rtol=1e-5)


def test_building_checks_the_stored_views_without_copying_them():
    views = _views(8, 150, 2, seed=3)
    index = ShapeIndex.build(views, CFG)
    for entry, name in zip(index._entries, index.objects, strict=True):
        assert all(a is b for a, b in zip(entry.kept, views[name], strict=True))  # the caller's arrays, as given


@pytest.mark.parametrize(("dtype", "kept"), [(np.float64, np.float32), (np.float16, np.float16)])
def test_views_of_other_float_dtypes_are_kept_at_most_as_float32_with_the_same_answers(dtype, kept):
    """float16 views (the store's) stay float16 in the index: widening them would add nothing but bytes."""
    views32 = _views(8, 150, 2, seed=4)
    other = {k: [v.astype(dtype) for v in vs] for k, vs in views32.items()}
    a, b = ShapeIndex.build(views32, CFG), ShapeIndex.build(other, CFG)
    assert b._base is not None and b._base.raw.dtype == kept and b._base.kd is not None
    np.testing.assert_array_equal(b._base.raw, np.concatenate([v for vs in other.values() for v in vs]).astype(kept))
    query = _jitter(views32["o5"][1][:80], seed=4)
    assert a.rank(query).label == b.rank(query).label == "o5"


@pytest.mark.parametrize("metric", ["chi2", "l2"])
def test_the_forest_search_re_ranks_with_the_stored_histograms_exactly(metric):
    """The candidates' distances are the exact metric on the stored rows (float64 on the float32 store)."""
    views = _views(8, 150, 2, seed=5)
    cfg = dataclasses.replace(CFG, shape_metric=metric)
    index = ShapeIndex.build(views, cfg)
    query = _jitter(views["o2"][0][:60], seed=5)
    pairs = index.search(query)
    stored = {n: np.concatenate(views[n]).astype(np.float64) for n in index.objects}
    q = query.astype(np.float64)
    for i in np.flatnonzero(pairs.best >= 0)[:20]:
        rows = stored[index.objects[pairs.best[i]]]
        if metric == "chi2":
            d = m3.chi2_distance(q[i][None, :], rows)
        else:
            d = np.sqrt(((q[i][None, :] - rows) ** 2).sum(axis=1))
        assert d.min() <= pairs.d_best[i] + 1e-9  # never nearer than the true nearest row of that object
        assert np.any(np.isclose(d, pairs.d_best[i], rtol=1e-12, atol=0))  # and one of its rows, exactly
