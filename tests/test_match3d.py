"""ShapeIndex: nearest-neighbour histogram matching over all views, scores, open-set rejection, unknown decisions,
real data."""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
import open3d as o3d
import pytest

from ocular_skill.config import MatchingConfig, ShapeConfig
from ocular_skill.perception import features3d as f3
from ocular_skill.perception import match3d as m3
from ocular_skill.perception.match3d import ShapeIndex, chi2_distance
from ocular_skill.types import UNKNOWN

CFG = MatchingConfig(shape_max_distance=0.0, shape_min_score=0.1)
"""The relative rule alone (no absolute distance limit, the old minimum score): the tests of the ratio test, the
aggregation and the decision use clusters of sparse random histograms whose spread (nearest unit-mass sqrt chi2
between samples of one pattern: median 0.12, up to 0.23) reaches past the limit; the open-set tests set it."""

OPEN = MatchingConfig(shape_max_distance=0.18, shape_min_score=0.35)
"""Open-set rejection on, at the measured values (off by default: it costs the texture-poor objects recall)."""

MAX_DISTANCE = {"chi2": OPEN.shape_max_distance, "l2": 0.055}
"""Per metric, the limit that separates the real milk crop from the other crops (benchmarks/bench_open_set.py:
best unit-mass thresholds chi2 0.179 FPFH / 0.175 PFH, l2 0.058 FPFH / 0.051 PFH)."""


def _hists(rng: np.random.Generator, n: int, centre: np.ndarray, spread: float = 0.02) -> np.ndarray:
    """n histograms (sum 100) scattered around ``centre``."""
    h = np.abs(centre[None, :] + rng.normal(0, spread * centre.max(), (n, len(centre))))
    return 100.0 * h / h.sum(axis=1, keepdims=True)


def _patterns(rng: np.random.Generator, k: int, dim: int = 33) -> list[np.ndarray]:
    return [rng.dirichlet(np.full(dim, 0.5)) * 100 for _ in range(k)]


def _brute(query: np.ndarray, stored: np.ndarray, metric: str) -> np.ndarray:
    if metric == "l2":
        return np.sqrt(((query[:, None, :] - stored[None]) ** 2).sum(-1)).min(axis=1)
    return chi2_distance(query[:, None, :], stored[None]).min(axis=1)


@pytest.mark.parametrize("metric", ["chi2", "l2"])
def test_distances_are_nearest_neighbours_per_object(metric, monkeypatch):
    rng = np.random.default_rng(0)
    views = {f"o{i}": [rng.dirichlet(np.full(33, 0.3), 200) * 100 for _ in range(3)] for i in range(4)}
    query = rng.dirichlet(np.full(33, 0.3), 150) * 100
    brute = np.stack([_brute(query, np.concatenate(views[f"o{i}"]), metric) for i in range(4)], axis=1)
    cfg = replace(CFG, shape_metric=metric)
    dist = ShapeIndex.build(views, cfg).distances(query)
    assert dist.shape == (150, 4)
    if metric == "l2":  # float32 candidates, float64 re-ranking: exact
        np.testing.assert_allclose(dist, brute, rtol=1e-9)
    else:  # candidates by the Hellinger bound: approximate, never below the true minimum
        assert np.all(dist >= brute - 1e-9)
        assert np.mean(np.isclose(dist, brute, rtol=1e-9)) > 0.9  # measured 0.98
        assert np.mean((dist - brute) / brute) < 0.01
        assert np.mean(dist.argmin(axis=1) == brute.argmin(axis=1)) > 0.95
    # with every stored histogram a candidate, the re-ranking is brute force
    monkeypatch.setattr(m3, "_CANDIDATES", 600)
    np.testing.assert_allclose(ShapeIndex.build(views, cfg).distances(query), brute, rtol=1e-9)


def test_an_objects_score_aggregates_over_all_its_views():
    rng = np.random.default_rng(1)
    a1, a2, b1, c1 = _patterns(rng, 4)
    views = {"a": [_hists(rng, 50, a1), _hists(rng, 50, a2)], "b": [_hists(rng, 50, b1)], "c": [_hists(rng, 50, c1)]}
    index = ShapeIndex.build(views, CFG)
    assert index.n_descriptors == (100, 50, 50) and index.dim == 33
    # half the query looks like a's first view, half like its second: all of it votes for a
    query = np.concatenate([_hists(rng, 20, a1), _hists(rng, 20, a2)])
    r = index.rank(query)
    assert r.cue == "shape" and r.label == "a"
    assert dict(r.scores) == pytest.approx({"a": 1.0, "b": 0.0, "c": 0.0})
    # splitting an object's descriptors over views or not changes nothing
    merged = ShapeIndex.build({"a": [np.concatenate(views["a"])], "b": views["b"], "c": views["c"]}, CFG)
    np.testing.assert_array_equal(merged.scores(query), index.scores(query))
    # a query of b-like and c-like descriptors in 3 : 1
    mixed = np.concatenate([_hists(rng, 30, b1), _hists(rng, 10, c1)])
    r = index.rank(mixed)
    assert r.label == "b" and [n for n, _ in r.scores] == ["b", "c", "a"]
    assert dict(r.scores)["b"] == pytest.approx(0.75) and dict(r.scores)["c"] == pytest.approx(0.25)


def test_ratio_test_drops_descriptors_shared_by_two_objects():
    rng = np.random.default_rng(2)
    shared, a_own, b_own = _patterns(rng, 3)
    views = {  # both objects hold 40 descriptors of the same local shape (own samples) and 40 of their own
        "a": [np.concatenate([_hists(rng, 40, shared), _hists(rng, 40, a_own)])],
        "b": [np.concatenate([_hists(rng, 40, shared), _hists(rng, 40, b_own)])],
    }
    query = np.concatenate([_hists(rng, 30, shared), _hists(rng, 10, a_own)])
    no_ratio = ShapeIndex.build(views, replace(CFG, shape_ratio=1.0)).scores(query)
    ratio = ShapeIndex.build(views, replace(CFG, shape_ratio=0.8)).scores(query)
    # without the ratio test the 30 shared descriptors vote for a or b at random; with it they abstain
    assert no_ratio.sum() > 0.9 and no_ratio[1] > 0.1
    assert ratio[0] == pytest.approx(0.25, abs=0.03) and ratio[1] < 0.03


def test_unknown_when_below_min_score_or_within_the_margin():
    rng = np.random.default_rng(3)
    pa, pb, pc = _patterns(rng, 3)
    views = {"a": [_hists(rng, 40, pa)], "b": [_hists(rng, 40, pb)], "c": [_hists(rng, 40, pc)]}
    query = np.concatenate([_hists(rng, 12, pa), _hists(rng, 10, pb), _hists(rng, 18, pc)])  # 0.30 / 0.25 / 0.45
    base = replace(CFG, shape_ratio=1.0, shape_min_score=0.1, min_margin=0.05)
    r = ShapeIndex.build(views, base).rank(query)
    assert r.label == "c" and r.best_score == pytest.approx(0.45)
    assert ShapeIndex.build(views, replace(base, shape_min_score=0.5)).rank(query).label == UNKNOWN
    # (0.45 - 0.30) / 0.45 = 0.33 relative margin: a margin of 0.4 is not met
    assert ShapeIndex.build(views, replace(base, min_margin=0.3)).rank(query).label == "c"
    assert ShapeIndex.build(views, replace(base, min_margin=0.4)).rank(query).label == UNKNOWN
    # a tie is never a decision
    tie = np.concatenate([_hists(rng, 10, pa), _hists(rng, 10, pb)])
    r = ShapeIndex.build(views, replace(base, min_margin=0.0)).rank(tie)
    assert r.label == UNKNOWN and [n for n, _ in r.scores] == ["a", "b", "c"]  # equal scores sorted by name


def test_metrics_can_disagree_chi2_weighs_small_bins():
    q = np.array([[90.0, 10.0, 0.0]])
    views = {"a": [np.array([[80.0, 20.0, 0.0]])], "b": [np.array([[92.0, 2.0, 6.0]])]}
    # l2: a 14.1, b 10.2 -> b; chi2: a 3.9, b 11.4 -> a
    assert ShapeIndex.build(views, replace(CFG, shape_metric="l2")).rank(q).label == "b"
    assert ShapeIndex.build(views, replace(CFG, shape_metric="chi2")).rank(q).label == "a"
    np.testing.assert_allclose(
        ShapeIndex.build(views, CFG).distances(q), [[np.sqrt(100 / 170 + 100 / 30), np.sqrt(4 / 182 + 64 / 12 + 6)]]
    )


def test_empty_index_query_and_objects_without_descriptors():
    rng = np.random.default_rng(4)
    (pa,) = _patterns(rng, 1)
    empty = ShapeIndex.build({}, CFG)
    r = empty.rank(_hists(rng, 5, pa))
    assert r.label == UNKNOWN and r.scores == ()
    assert empty.rank(np.zeros((0, 125), np.float32)).label == UNKNOWN
    index = ShapeIndex.build({"a": [_hists(rng, 20, pa)], "hollow": [np.zeros((0, 33))], "none": []}, CFG)
    assert index.n_descriptors == (20, 0, 0)
    for q in (np.zeros((0, 33), np.float32), np.zeros(0)):
        r = index.rank(q)
        assert r.label == UNKNOWN and dict(r.scores) == {"a": 0.0, "hollow": 0.0, "none": 0.0}
    r = index.rank(_hists(rng, 10, pa))  # a single object with descriptors: every descriptor votes for it
    assert r.label == "a" and dict(r.scores) == {"a": 1.0, "hollow": 0.0, "none": 0.0}
    r = ShapeIndex.build({"x": [np.zeros((0, 33))]}, CFG).rank(_hists(rng, 3, pa))  # nothing stored at all
    assert r.label == UNKNOWN and r.scores == (("x", 0.0),)


def test_bad_input_is_named():
    rng = np.random.default_rng(5)
    (pa,) = _patterns(rng, 1)
    good = _hists(rng, 5, pa)
    with pytest.raises(ValueError, match="object 'b' view 0: descriptors have 125 values, the index holds 33"):
        ShapeIndex.build({"a": [good], "b": [np.ones((3, 125))]}, CFG)
    with pytest.raises(ValueError, match="sequence of per-view arrays"):
        ShapeIndex.build({"a": good}, CFG)
    with pytest.raises(ValueError, match="finite and >= 0"):
        ShapeIndex.build({"a": [-good]}, CFG)
    with pytest.raises(ValueError, match="shape_metric"):
        ShapeIndex.build({"a": [good]}, replace(CFG, shape_metric="cosine"))
    index = ShapeIndex.build({"a": [good]}, CFG)
    with pytest.raises(ValueError, match="query: descriptors have 125 values"):
        index.rank(np.ones((2, 125)))
    with pytest.raises(ValueError, match="finite"):
        index.rank(np.full((2, 33), np.nan))


def test_scores_are_shares_in_0_1_for_every_object():
    rng = np.random.default_rng(6)
    pats = _patterns(rng, 10)
    views = {f"obj{i}": [_hists(rng, 30, p, 0.2) for _ in range(3)] for i, p in enumerate(pats)}
    index = ShapeIndex.build(views, CFG)
    query = _hists(rng, 200, pats[3], 0.3)
    r = index.rank(query)
    values = [s for _, s in r.scores]
    assert len(r.scores) == 10 and all(0.0 <= s <= 1.0 for s in values) and sum(values) <= 1.0 + 1e-9
    assert values == sorted(values, reverse=True) and r.label == "obj3"


def test_descriptors_far_from_everything_learned_vote_for_nothing():
    rng = np.random.default_rng(7)
    pa, pb, new = _patterns(rng, 3)
    views = {"a": [_hists(rng, 60, pa)], "b": [_hists(rng, 60, pb)]}
    # a query like nothing learned (30 % a's shape, 70 % a new one), but "relatively" much nearer to a than to b
    query = _hists(rng, 40, 0.3 * pa + 0.7 * new)
    relative = ShapeIndex.build(views, replace(OPEN, shape_max_distance=0.0))
    assert relative.rank(query).label == "a" and relative.scores(query)[0] == pytest.approx(1.0)
    index = ShapeIndex.build(views, OPEN)
    unit = index.distances(query) / index.unit_scale(query)[:, None]
    assert unit.min() > 0.5  # measured 0.62: far beyond the limit (0.18) for every query descriptor
    r = index.rank(query)
    assert r.label == UNKNOWN and dict(r.scores) == {"a": 0.0, "b": 0.0}
    # the limit does not touch true matches: a's own samples all vote for it (unit distances <= 0.14)
    assert index.rank(_hists(rng, 40, pa)).scores == (("a", 1.0), ("b", 0.0))
    # with one object there is no ratio test at all: before, every descriptor voted for it
    single = ShapeIndex.build({"a": views["a"]}, OPEN)
    assert single.rank(query).label == UNKNOWN and single.rank(_hists(rng, 40, pa)).label == "a"
    assert ShapeIndex.build({"a": views["a"]}, relative.cfg).rank(query).label == "a"


def test_the_limit_is_a_share_of_the_query_and_counts_against_shape_min_score():
    rng = np.random.default_rng(8)
    pa, pb, new = _patterns(rng, 3)
    views = {"a": [_hists(rng, 60, pa)], "b": [_hists(rng, 60, pb)]}
    index = ShapeIndex.build(views, OPEN)
    relative = ShapeIndex.build(views, replace(OPEN, shape_max_distance=0.0))
    unlike = 0.3 * pa + 0.7 * new  # like nothing learned, relatively nearer to a
    # 16 of 40 descriptors like a, 24 like nothing learned: a scores 0.4 (>= 0.35), not 1.0 as without the limit
    query = np.concatenate([_hists(rng, 16, pa), _hists(rng, 24, unlike)])
    assert relative.scores(query) == pytest.approx([1.0, 0.0])
    r = index.rank(query)
    assert r.label == "a" and r.best_score == pytest.approx(0.4)
    # 12 of 40 like a: 0.3, below shape_min_score 0.35
    query = np.concatenate([_hists(rng, 12, pa), _hists(rng, 28, unlike)])
    assert relative.rank(query).label == "a"
    r = index.rank(query)
    assert r.label == UNKNOWN and r.best_score == pytest.approx(0.3)


@pytest.mark.parametrize(("metric", "unit"), [("chi2", np.sqrt(100 / 170 + 100 / 30) / 10), ("l2", np.sqrt(200) / 100)])
def test_limit_on_unit_mass_distance_is_the_same_for_any_histogram_mass(metric, unit):
    q = np.array([[90.0, 10.0, 0.0]])  # mass 100; unit-mass distance to the stored one: chi2 0.198, l2 0.141
    stored = np.array([[80.0, 20.0, 0.0]])
    for mass_factor in (1.0, 6.0, 0.01):  # 100 like a PFH row, 600 like an FPFH row, 1 like normalised ones
        views = {"a": [stored * mass_factor]}
        query = q * mass_factor
        index = ShapeIndex.build(views, replace(OPEN, shape_metric=metric, shape_max_distance=unit * 1.001))
        np.testing.assert_allclose(index.distances(query)[:, 0] / index.unit_scale(query), [unit])
        assert index.scores(query) == pytest.approx([1.0])
        below = ShapeIndex.build(views, replace(index.cfg, shape_max_distance=unit * 0.999))
        assert below.scores(query) == pytest.approx([0.0]) and below.rank(query).label == UNKNOWN


def test_bad_shape_max_distance_is_named():
    rng = np.random.default_rng(9)
    (pa,) = _patterns(rng, 1)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"matching.shape_max_distance must be a finite number >= 0"):
            ShapeIndex.build({"a": [_hists(rng, 5, pa)]}, replace(OPEN, shape_max_distance=bad))


# ---------------------------------------------------------------- real data: milk vs the other scene objects


@lru_cache(maxsize=1)
def _scene_objects(model_path: str, scene_path: str) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The milk model, the scene's object segments (floor removed, clustered) and ROI-like crops of each.

    Segments and crops are 1 cm voxel downsampled like the pipeline's ROI. Crops are the segment's box grown
    by 2 cm and cut from the full-resolution scene, so they include floor and neighbouring points.
    """
    model = o3d.io.read_point_cloud(model_path)
    scene = o3d.io.read_point_cloud(scene_path, remove_nan_points=True, remove_infinite_points=True)
    down = scene.voxel_down_sample(0.01)
    o3d.utility.random.seed(0)
    _, floor = down.segment_plane(distance_threshold=0.015, ransac_n=3, num_iterations=2000)
    rest = down.select_by_index(floor, invert=True)
    labels = np.asarray(rest.cluster_dbscan(eps=0.02, min_points=10))
    pts = np.asarray(rest.points)
    on_milk = np.asarray(rest.compute_point_cloud_distance(model)) <= 0.005
    near = [c for c in range(labels.max() + 1) if (labels == c).sum() >= 300 and pts[labels == c, 2].mean() < 1.0]
    segments, crops = {}, {}
    full = np.asarray(scene.points)
    for c in near:
        seg = pts[labels == c]
        name = "milk" if on_milk[labels == c].mean() > 0.9 else f"segment_{len(segments)}"
        segments[name] = seg
        lo, hi = seg.min(axis=0) - 0.02, seg.max(axis=0) + 0.02
        box = full[np.all((full >= lo) & (full <= hi), axis=1)]
        box_cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(box))
        crops[name] = np.asarray(box_cloud.voxel_down_sample(0.01).points)
    return np.asarray(model.voxel_down_sample(0.01).points), segments, crops


@pytest.mark.shared_data
@pytest.mark.parametrize(("descriptor", "metric"), [("fpfh", "chi2"), ("fpfh", "l2"), ("pfh", "chi2"), ("pfh", "l2")])
def test_milk_crop_is_recognised_against_the_other_scene_objects(shared_data, descriptor, metric):
    model_path = shared_data.path("pcl", "milk_color.pcd")
    scene_path = shared_data.path("pcl", "milk_cartoon_all_small_clorox.pcd")
    model, segments, crops = _scene_objects(str(model_path), str(scene_path))
    assert "milk" in segments and len(segments) == 3  # milk, the detergent bottle and the bleach bottle
    shape = ShapeConfig(descriptor=descriptor)
    views = {name: [f3.shape_descriptors(model if name == "milk" else seg, shape)] for name, seg in segments.items()}
    index = ShapeIndex.build(views, replace(OPEN, shape_metric=metric, shape_max_distance=MAX_DISTANCE[metric]))
    for name, crop in crops.items():
        r = index.rank(f3.shape_descriptors(crop, shape))
        assert r.scores[0][0] == name, (name, r.scores)
        assert r.best_score > 1.5 * r.scores[1][1], (name, r.scores)
        # open-set rejection at shape_min_score 0.35: a crop clearly above it is named, one below it is unknown;
        # two sit at it (PFH segment_0: 0.32 with l2, 0.35-0.36 with chi2, where the score, a share of about 150
        # described points, moved by two points in one suite run of the fresh-clone CI and not alone) and may be
        # either, but no crop falls far below it
        assert r.best_score >= OPEN.shape_min_score - 0.05, r.scores
        if r.best_score >= OPEN.shape_min_score + 0.02:
            assert r.label == name, r.scores
        elif r.best_score < OPEN.shape_min_score:
            assert r.label == UNKNOWN, r.scores


@pytest.mark.shared_data
@pytest.mark.parametrize(("descriptor", "metric"), [("fpfh", "chi2"), ("fpfh", "l2"), ("pfh", "chi2"), ("pfh", "l2")])
def test_crops_of_other_objects_are_unknown_against_a_milk_only_index(shared_data, descriptor, metric):
    model_path = shared_data.path("pcl", "milk_color.pcd")
    scene_path = shared_data.path("pcl", "milk_cartoon_all_small_clorox.pcd")
    model, _, crops = _scene_objects(str(model_path), str(scene_path))
    shape = ShapeConfig(descriptor=descriptor)
    views = {"milk": [f3.shape_descriptors(model, shape)]}
    index = ShapeIndex.build(views, replace(OPEN, shape_metric=metric, shape_max_distance=MAX_DISTANCE[metric]))
    relative = ShapeIndex.build(views, replace(index.cfg, shape_max_distance=0.0))
    for name, crop in crops.items():
        query = f3.shape_descriptors(crop, shape)
        assert relative.rank(query).label == "milk"  # with one object and no limit, everything is the milk
        r = index.rank(query)
        if name == "milk":  # measured 0.58-0.65
            assert r.label == "milk" and r.best_score > 0.5, r.scores
        else:  # measured 0.03-0.29
            assert r.label == UNKNOWN and r.best_score < 0.3, (name, r.scores)


def test_search_reranks_with_chi2_bit_for_bit_and_survives_every_object_removed():
    rng = np.random.default_rng(9)
    q = rng.random((30, 33)) * 40
    q[:, :6] = 0.0  # bins empty in query and candidates (0 / 0 terms), in the query only, in the candidates only
    y = (rng.random((30, 7, 33)) * 40).astype(np.float16).astype(np.float64)
    y[:, :, 3:9] = 0.0
    np.testing.assert_array_equal(m3._chi2_rerank(q, y.copy()), chi2_distance(q[:, None, :], y))
    (pa,) = _patterns(rng, 1)
    index = ShapeIndex.build({"a": [_hists(rng, 20, pa)]}, CFG)
    gone = ShapeIndex.build({"a": []}, CFG, previous=index)  # its only object's views dropped: no segment left
    pairs = gone.search(_hists(rng, 4, pa))
    assert list(pairs.best) == [-1] * 4 and np.all(np.isinf(pairs.d_best))
    assert gone.rank(_hists(rng, 4, pa)).label == UNKNOWN


def test_kept_forest_survives_a_removal_followed_by_more_changes():
    """Forget one object, then learn another: the kept forest still holds the forgotten object's rows, which the
    index before no longer lists (this raised KeyError in the dead-rows count); the forgotten object is never
    answered and the new one is found, as by an index built afresh."""
    rng = np.random.default_rng(21)
    pats = _patterns(rng, 6)
    views = {name: [_hists(rng, 250, p)] for name, p in zip("abcde", pats, strict=False)}  # 1250 rows: a forest
    first = ShapeIndex.build(views, CFG)
    assert first.backend == "kdtree"
    views.pop("b")
    second = ShapeIndex.build(views, CFG, previous=first)
    views["f"] = [_hists(rng, 60, pats[5])]  # b's 250 rows stay under a quarter of the forest dead
    third = ShapeIndex.build(views, CFG, previous=second)
    assert third._base is first._base and third._dead == frozenset({"b"})  # the forest kept, "b" still dead in it
    fresh = ShapeIndex.build(views, CFG)
    for name, p in zip("acdef", [pats[0], *pats[2:]], strict=True):
        q = _hists(rng, 10, p)
        assert third.rank(q).label == fresh.rank(q).label == name
    assert "b" not in {third.objects[i] for i in third.search(_hists(rng, 20, pats[1])).best if i >= 0}


def test_the_exact_tail_keeps_its_objects_rows_over_a_store_change(monkeypatch):
    """Issue 12: after a store change the exact tail takes the rows of the objects it already held from the previous
    tail instead of computing their fast space again; its arrays are those of a tail built afresh, bit for bit."""
    computed: list[int] = []
    augmented = m3._augmented
    monkeypatch.setattr(m3, "_augmented", lambda raw, chi2: computed.append(len(raw)) or augmented(raw, chi2))
    rng = np.random.default_rng(4)
    pats = _patterns(rng, 12)
    views = {f"obj{k:02d}": [_hists(rng, 120, pats[k]).astype(np.float16) for _ in range(3)] for k in range(8)}
    index = ShapeIndex.build(views, CFG)  # the forest (2 880 rows)
    for k, name in enumerate(("obj03b", "aaa", "zzz")):  # learned since: the tail, amid its objects' order
        views = dict(sorted({**views, name: [_hists(rng, 90, pats[8 + k]).astype(np.float16)]}.items()))
        computed.clear()
        index = ShapeIndex.build(views, CFG, previous=index)
        assert computed == [90]  # the new object's rows only
        tail = index._tail
        assert tail is not None and index._base is not None and index._base.kd is not None
        fresh = m3._Segment(tail.names, tail.entries, True, 0)
        for a, b in ((tail.raw, fresh.raw), (tail.augmented, fresh.augmented), (tail.owner, fresh.owner)):
            assert a is not None and b is not None and a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)
    assert index._tail is not None and index._tail.names == ("aaa", "obj03b", "zzz")
