"""3D descriptors: PCL's PFH checked against its definition on known geometry, FPFH, shape_descriptors, real data."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from ocular_skill.config import MatchingConfig, ShapeConfig
from ocular_skill.perception import features3d as f3
from ocular_skill.perception.match3d import ShapeIndex, chi2_distance

RNG_SEED = 7


def _rotation(axis, angle: float) -> np.ndarray:
    return o3d.geometry.get_rotation_matrix_from_axis_angle(np.asarray(axis, float) / np.linalg.norm(axis) * angle)


def _sphere(rng: np.random.Generator, n: int, radius: float, centre=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """n points uniformly on a sphere and their exact outward normals."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * radius + np.asarray(centre), v


def _downsample(points: np.ndarray, voxel: float = 0.01) -> np.ndarray:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(pcd.voxel_down_sample(voxel).points)


def _reference_pfh(points, normals, radius, max_nn, min_nn, queries) -> np.ndarray:
    """PFH from the definition, slowly: explicit Darboux frames (pair_features) and pfh_bin, loop per point."""
    idx, counts = f3.neighbourhoods(points, radius, max_nn, queries)
    out = np.zeros((len(queries), f3.PFH_BINS))
    for r in range(len(queries)):
        c = counts[r]
        if c < min_nn:
            continue
        nb = idx[r, :c]
        i, j = np.tril_indices(c, -1)  # PCL: i_idx > j_idx, p1 = indices[i_idx]
        f, ok = f3.pair_features(points[nb[i]], normals[nb[i]], points[nb[j]], normals[nb[j]])
        np.add.at(out[r], f3.pfh_bin(f[ok]), 100.0 / (c * (c - 1) // 2))
    return out


# ---------------------------------------------------------------- pair features worked out by hand


def test_pair_features_two_point_configurations_by_hand():
    # A: p1 = 0, n1 = (0.8, 0, 0.6); p2 = (2, 0, 0), n2 = (0, 0.8, 0.6). dp = (2, 0, 0), d = 2.
    # n1.dp/d = 0.8, n2.dp/d = 0 -> acos(0.8) < acos(0): no swap, u = n1, phi = 0.8.
    # v = dp x u / |.| = (0, -1.2, 0) / 1.2 = (0, -1, 0); w = u x v = (0.6, 0, -0.8).
    # alpha = v.n2 = -0.8; theta = atan2(w.n2, u.n2) = atan2(-0.48, 0.36) = -atan(4/3).
    p1, n1 = [0.0, 0.0, 0.0], [0.8, 0.0, 0.6]
    p2, n2 = [2.0, 0.0, 0.0], [0.0, 0.8, 0.6]
    expected_a = [-math.atan(4.0 / 3.0), -0.8, 0.8, 2.0]
    f, ok = f3.pair_features(p1, n1, p2, n2)
    assert ok.tolist() == [True]
    np.testing.assert_allclose(f[0], expected_a, atol=1e-12)
    # the same pair given the other way round: n1.dp/d = 0, n2.dp/d = -0.8 -> swap, identical features
    f, ok = f3.pair_features(p2, n2, p1, n1)
    np.testing.assert_allclose(f[0], expected_a, atol=1e-12)
    # bins: theta 5 (pi - 0.927) / 2pi = 1.76 -> 1; alpha 5 (0.2) / 2 = 0.5 -> 0; phi 5 (1.8) / 2 = 4.5 -> 4
    assert f3.pfh_bin(f).tolist() == [1 + 5 * 0 + 25 * 4]

    # C: p1 = 0, n1 = (0, 0, 1); p2 = (1, 0, 0), n2 = (-0.8, 0, 0.6). n1.dp = 0, n2.dp = -0.8 -> swap:
    # u = n2, target normal n1, dp = (-1, 0, 0), phi = -(-0.8) = 0.8. v = dp x u / |.| = (0, 1, 0);
    # w = u x v = (-0.6, 0, -0.8); alpha = v.n1 = 0; theta = atan2(w.n1, u.n1) = atan2(-0.8, 0.6).
    f, ok = f3.pair_features([0, 0, 0], [0, 0, 1], [1, 0, 0], [-0.8, 0, 0.6])
    np.testing.assert_allclose(f[0], [math.atan2(-0.8, 0.6), 0.0, 0.8, 1.0], atol=1e-12)
    assert f3.pfh_bin(f).tolist() == [1 + 5 * 2 + 25 * 4]

    # undefined pairs, as PCL returns false: the line along the source normal, and coincident points
    f, ok = f3.pair_features([[0, 0, 0], [0, 0, 0]], [[0, 0, 1], [0, 0, 1]], [[0, 0, 1], [0, 0, 0]], [[0, 0, 1]] * 2)
    assert ok.tolist() == [False, False] and np.all(f == 0)


def test_pfh_of_two_points_is_their_one_pair():
    pts = np.array([[0.0, 0.0, 1.0], [0.02, 0.0, 1.0]])
    nrm = np.array([[0.8, 0.0, 0.6], [0.0, 0.8, 0.6]])  # configuration A scaled: bin 101
    h = f3.pfh(pts, nrm, radius=0.03, max_neighbours=10, min_neighbours=2)
    expected = np.zeros((2, f3.PFH_BINS))
    expected[:, 101] = 100.0  # n = 2: one pair, increment 100 / (2 * 1 / 2)
    np.testing.assert_allclose(h, expected, atol=1e-4)
    assert np.all(f3.pfh(pts, nrm, 0.03, 10, min_neighbours=3) == 0)  # too few neighbours: zero rows


# ---------------------------------------------------------------- PFH on known geometry


def test_pfh_plane_is_a_single_peak_in_bin_62():
    rng = np.random.default_rng(RNG_SEED)
    uv = rng.uniform(-0.1, 0.1, (1500, 2))
    rot = _rotation([1, 2, 0.5], 0.7)
    pts = np.c_[uv, np.zeros(len(uv))] @ rot.T + [0.1, -0.05, 0.9]
    nrm = f3.estimate_normals(pts, 0.03, 40)
    h = f3.pfh(pts, nrm, 0.03, 40)
    assert np.all(h.sum(axis=1) > 0)
    np.testing.assert_allclose(h[:, 62], 100.0, atol=1e-3)  # theta = alpha = phi = 0 -> 2 + 5*2 + 25*2
    np.testing.assert_allclose(h.sum(axis=1), 100.0, atol=1e-3)


def test_pfh_sums_to_100_and_sparse_points_get_zero_rows():
    rng = np.random.default_rng(RNG_SEED)
    xy = rng.uniform(0, 0.25, (2000, 2))
    z = 1.0 + 0.03 * np.sin(xy[:, 0] * 40) * np.cos(xy[:, 1] * 30) + rng.normal(0, 0.002, len(xy))
    far = [[2.0, 2.0, 2.0], [2.01, 2.0, 2.0]]  # an isolated pair: 2 neighbours < min_neighbours
    pts = np.vstack([np.c_[xy, z], far])
    nrm = f3.estimate_normals(pts, 0.03, 40)
    h = f3.pfh(pts, nrm, 0.03, 40)
    assert h.shape == (len(pts), 125) and h.dtype == np.float32 and np.all(np.isfinite(h))
    np.testing.assert_allclose(h[:-2].sum(axis=1), 100.0, atol=1e-3)
    assert np.all(h[-2:] == 0)
    assert len(np.unique(h[:-2].argmax(axis=1))) > 3  # a curved surface spreads over several bins


def test_fast_pfh_equals_the_definition_computed_pair_by_pair(monkeypatch):
    rng = np.random.default_rng(RNG_SEED + 1)
    xy = rng.uniform(0, 0.2, (1200, 2))
    z = 0.9 + 0.04 * np.sin(xy[:, 0] * 50) + 0.02 * np.cos(xy[:, 1] * 70) + rng.normal(0, 0.003, len(xy))
    pts = np.c_[xy, z]
    nrm = f3.estimate_normals(pts, 0.03, 30)
    queries = np.arange(0, len(pts), 5)
    ref = _reference_pfh(pts, nrm, 0.03, 30, 5, queries)
    fast = f3.pfh(pts, nrm, 0.03, 30, indices=queries)
    np.testing.assert_allclose(fast, ref, atol=1e-3)
    # the large-cloud path (blocks renumbered, sorted pair keys) gives the same
    monkeypatch.setattr(f3, "_DENSE_TABLE", 50)
    np.testing.assert_allclose(f3.pfh(pts, nrm, 0.03, 30, indices=queries), ref, atol=1e-3)


# Sphere of radius R, exact outward normals: a pair at chord distance d has alpha = 0, phi = -d / 2R and
# theta = 2 asin(d / 2R) (the central angle), so its bin depends on d / R only (module docstring).
_SPHERE_BANDS = [(0.0, 62), (0.4, 37), (2 * math.sin(0.1 * math.pi), 38), (1.2, 13), (2 * math.sin(0.3 * math.pi), 14)]


def _sphere_pfh_from_chords(pts: np.ndarray, radius_sphere: float, radius: float, queries) -> np.ndarray:
    """The PFH the sphere analysis predicts, from pairwise distances alone (no normals, no frames)."""
    edges = np.array([b[0] for b in _SPHERE_BANDS] + [np.inf])
    bins = np.array([b[1] for b in _SPHERE_BANDS])
    out = np.zeros((len(queries), f3.PFH_BINS))
    for r, qi in enumerate(queries):
        nb = pts[np.linalg.norm(pts - pts[qi], axis=1) <= radius]
        n = len(nb)
        d = np.linalg.norm(nb[:, None] - nb[None], axis=-1)[np.tril_indices(n, -1)] / radius_sphere
        np.add.at(out[r], bins[np.searchsorted(edges, d, side="right") - 1], 100.0 / (n * (n - 1) // 2))
    return out


def test_pfh_on_a_sphere_is_the_predicted_chord_distribution():
    rng = np.random.default_rng(RNG_SEED)
    big_r = 0.05
    pts, nrm = _sphere(rng, 1500, big_r)
    queries = np.arange(60)
    for radius in (0.025, 0.05):  # 0.5 R and R: pairs up to ~1 R and ~1.7 R apart
        h = f3.pfh(pts, nrm, radius, 100000, indices=queries)
        np.testing.assert_allclose(h, _sphere_pfh_from_chords(pts, big_r, radius, queries), atol=1e-3)
        assert set(np.flatnonzero(h.sum(axis=0))) <= {62, 37, 38, 13, 14}
    # radius < 0.2 R: every pair is closer than 0.4 R, so a sphere looks like a plane to PFH
    h = f3.pfh(pts, nrm, 0.009, 100000, min_neighbours=3, indices=queries)
    rows = h.sum(axis=1) > 0
    assert rows.sum() > 30
    np.testing.assert_allclose(h[rows, 62], 100.0, atol=1e-3)


def test_pfh_on_a_sphere_is_invariant_to_density_rotation_and_position():
    rng = np.random.default_rng(RNG_SEED + 2)
    big_r, radius = 0.05, 0.025
    # the limit shares for radius = 0.5 R (Monte Carlo over uniform caps, 40 000 pairs x 100, documented)
    limit = {62: 43.3, 37: 33.9, 38: 22.8}
    means = []
    for n in (1000, 4000):
        pts, nrm = _sphere(rng, n, big_r)
        h = f3.pfh(pts, nrm, radius, 100000, indices=np.arange(150))
        means.append(h.mean(axis=0))
        for b, share in limit.items():
            assert abs(h[:, b].mean() - share) < 2.5, (n, b, h[:, b].mean())
    assert np.abs(means[0] - means[1]).max() < 2.5  # sampling density 4x: same distribution
    # rotation about an arbitrary axis and a translation: the same points give the same histograms
    pts, nrm = _sphere(rng, 1500, big_r)
    rot = _rotation([0.3, -1.0, 0.4], 1.1)
    q = np.arange(100)
    h0 = f3.pfh(pts, nrm, radius, 100000, indices=q)
    h1 = f3.pfh(pts @ rot.T + [0.4, -0.2, 0.7], nrm @ rot.T, radius, 100000, indices=q)
    np.testing.assert_allclose(h0, h1, atol=1e-3)
    # with normals estimated from the points (as the pipeline does) the distribution stays close
    est = -f3.estimate_normals(pts, 0.015, 60, viewpoint=(0.0, 0.0, 1.0))  # flipped to the centre, negated
    he = f3.pfh(pts, est, radius, 100000, indices=q)
    assert np.abs(he.mean(axis=0) - h0.mean(axis=0)).max() < 5.0


# ---------------------------------------------------------------- normals, FPFH and PFH vs FPFH


def test_normals_face_the_viewpoint():
    rng = np.random.default_rng(RNG_SEED)
    pts = np.c_[rng.uniform(-0.1, 0.1, (400, 2)), np.full(400, 1.0)]
    n = f3.estimate_normals(pts, 0.03, 30)
    np.testing.assert_allclose(n, np.tile([0.0, 0.0, -1.0], (400, 1)), atol=1e-6)  # camera at the origin
    n = f3.estimate_normals(pts, 0.03, 30, viewpoint=(0.0, 0.0, 3.0))
    np.testing.assert_allclose(n[:, 2], 1.0, atol=1e-6)
    with pytest.raises(ValueError, match="non-finite"):
        f3.estimate_normals(np.vstack([pts, [np.nan, 0, 1]]), 0.03, 30)


def _shape_cloud(kind: str, rng: np.random.Generator, n: int = 6000) -> np.ndarray:
    if kind == "plane":
        p = np.c_[rng.uniform(-0.1, 0.1, (n, 2)), np.full(n, 0.8)]
    elif kind == "sphere":  # the camera-facing cap of a 4 cm ball
        v = rng.normal(size=(n, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        p = v[v[:, 2] < 0.2] * 0.04 + [0, 0, 0.8]
    else:  # cylinder of radius 3 cm, axis along y, camera-facing side
        t = rng.uniform(-0.9 * np.pi, -0.1 * np.pi, n)
        p = np.c_[0.03 * np.cos(t), rng.uniform(-0.1, 0.1, n), 0.8 + 0.03 * np.sin(t)]
    return _downsample(p + rng.normal(0, 0.001, p.shape))


def test_fpfh_plane_peaks_and_pfh_fpfh_both_tell_plane_sphere_cylinder_apart():
    rng = np.random.default_rng(RNG_SEED)
    plane = _shape_cloud("plane", rng)
    pn = f3.estimate_normals(plane, 0.03, 40)
    core = np.all(np.abs(plane[:, :2]) < 0.06, axis=1)  # away from the border
    fp = f3.fpfh(plane, pn, 0.03, 40)
    assert fp.shape == (len(plane), 33) and fp.dtype == np.float32
    # Open3D: each 11-bin part sums to 200; on a plane theta = alpha = phi = 0 -> the middle bin of each part
    np.testing.assert_allclose(fp.reshape(-1, 3, 11).sum(axis=2), 200.0, rtol=1e-4)
    assert np.all(fp[core][:, [5, 16]] > 190)
    # phi = n . dp / d: 1 mm noise over ~1 cm pairs spreads it past FPFH's narrow 11-bin centre (width 0.18),
    # while PFH's 5 bins (width 0.4) keep it; still the centre bin holds the most
    assert np.all(fp[core][:, 22:33].argmax(axis=1) == 5) and fp[core][:, 27].mean() > 100
    assert np.all(f3.pfh(plane, pn, 0.03, 40)[core][:, 62] > 90)  # ~95: noise moves a few pairs out

    # on the same clouds, per-point nearest neighbour (chi2) against a second sampling of each shape
    kinds = ("plane", "sphere", "cylinder")
    clouds = {k: (_shape_cloud(k, rng), _shape_cloud(k, rng)) for k in kinds}
    for descriptor in ("pfh", "fpfh"):
        cfg = ShapeConfig(descriptor=descriptor)

        def central(points: np.ndarray, cfg=cfg) -> np.ndarray:
            d = np.linalg.norm(points - points.mean(axis=0), axis=1)
            return f3.shape_descriptors(points[d < np.quantile(d, 0.5)], cfg)

        train = [central(clouds[k][0]) for k in kinds]
        labels = np.concatenate([[i] * len(t) for i, t in enumerate(train)])
        stored = np.concatenate(train)
        for i, k in enumerate(kinds):
            q = central(clouds[k][1])
            nearest = labels[chi2_distance(q[:, None, :], stored[None]).argmin(axis=1)]
            assert (nearest == i).mean() > 0.8, (descriptor, k, (nearest == i).mean())


def test_fpfh_on_a_sphere_is_rotation_invariant():
    rng = np.random.default_rng(RNG_SEED)
    pts, nrm = _sphere(rng, 3000, 0.05)
    rot = _rotation([1.0, 0.2, -0.3], 2.0)
    a = f3.fpfh(pts, nrm, 0.02, 60)
    b = f3.fpfh(pts @ rot.T - [0.1, 0.3, 0.2], nrm @ rot.T, 0.02, 60)
    np.testing.assert_allclose(a, b, atol=1e-2)


def test_fpfh_of_some_points_equals_those_rows_of_every_point(monkeypatch):
    rng = np.random.default_rng(RNG_SEED)
    cloud = _shape_cloud("cylinder", rng)
    nrm = f3.estimate_normals(cloud, 0.03, 40)
    full = f3.fpfh(cloud, nrm, 0.03, 40)
    some = np.sort(rng.choice(len(cloud), 40, replace=False))
    np.testing.assert_array_equal(f3.fpfh(cloud, nrm, 0.03, 40, indices=some), full[some])
    assert f3.fpfh(cloud, nrm, 0.03, 40, indices=np.zeros(0, np.int64)).shape == (0, 33)
    with pytest.raises(ValueError, match="indices"):
        f3.fpfh(cloud, nrm, 0.03, 40, indices=np.array([len(cloud)]))
    monkeypatch.setattr(f3, "_FPFH_TAKES_INDICES", False)  # an Open3D before 0.19: every row, then the subset
    np.testing.assert_array_equal(f3.fpfh(cloud, nrm, 0.03, 40, indices=some), full[some])


# ---------------------------------------------------------------- shape_descriptors (the pipeline's call)


def test_shape_descriptors_dims_small_clouds_nan_and_sparse_points():
    rng = np.random.default_rng(RNG_SEED)
    cloud = _shape_cloud("sphere", rng)
    for kind, dim in (("pfh", 125), ("fpfh", 33)):
        cfg = ShapeConfig(descriptor=kind)
        d = f3.shape_descriptors(cloud, cfg)
        assert d.dtype == np.float32 and d.shape[1] == dim and 0 < len(d) <= len(cloud)
        assert f3.shape_descriptors(cloud[:9], cfg).shape == (0, dim)
        assert f3.shape_descriptors(np.zeros((0, 3)), cfg).shape == (0, dim)
        with_nan = np.vstack([cloud, [[np.nan, 0.0, 1.0]]])
        np.testing.assert_array_equal(f3.shape_descriptors(with_nan, cfg), d)  # NaN points are dropped
        lonely = np.vstack([cloud, [[1.0, 1.0, 2.0]]])  # no neighbours: no descriptor for it
        assert len(f3.shape_descriptors(lonely, cfg)) == len(d)
    with pytest.raises(ValueError, match="Nx3"):
        f3.shape_descriptors(np.zeros((20, 2)), ShapeConfig())
    with pytest.raises(ValueError, match="shot"):
        f3.descriptor_dim("shot")
    with pytest.raises(ValueError, match="min_neighbours"):
        ShapeConfig(min_neighbours=1)


def test_spread_subset_follows_the_z_order_curve_of_its_definition():
    """The table look-up gives the Morton order of the bit-by-bit definition (bit b of axis a to bit 3b + a)."""
    rng = np.random.default_rng(RNG_SEED)
    for cloud in (rng.normal(size=(500, 3)), _shape_cloud("cylinder", rng), np.c_[np.arange(60.0), np.zeros((60, 2))]):
        lo, span = cloud.min(axis=0), np.ptp(cloud, axis=0)
        cell = np.floor((cloud - lo) / np.where(span > 0, span, 1.0) * 1023.999).astype(np.int64)
        code = [sum(((int(c[axis]) >> bit) & 1) << (3 * bit + axis) for bit in range(10) for axis in range(3))
                for c in cell]
        order = np.argsort(np.array(code, dtype=np.uint64), kind="stable")
        for m in (7, 40):
            expected = np.sort(order[((np.arange(m) + 0.5) * len(cloud) / m).astype(np.int64)])
            assert np.array_equal(f3.spread_subset(cloud, m), expected)


def test_max_descriptors_describes_a_spread_subset_with_the_whole_cloud_as_surface():
    rng = np.random.default_rng(RNG_SEED)
    cloud = _shape_cloud("cylinder", rng)
    cloud = cloud[np.argsort(cloud[:, 0])]  # ordered along x: taking the first m would fail below
    sub = f3.spread_subset(cloud, 40)
    assert len(sub) == 40 == len(np.unique(sub)) and np.array_equal(sub, f3.spread_subset(cloud, 40))
    assert np.array_equal(f3.spread_subset(cloud, len(cloud) + 5), np.arange(len(cloud)))
    # spread over the cloud: the subset spans it and is centred like it
    extent = np.ptp(cloud, axis=0)
    assert np.all(np.ptp(cloud[sub], axis=0) > 0.8 * extent)
    assert np.all(np.abs(cloud[sub].mean(axis=0) - cloud.mean(axis=0)) < 0.1 * extent)
    for kind in ("pfh", "fpfh"):
        capped = f3.shape_descriptors(cloud, ShapeConfig(descriptor=kind, max_descriptors=40))
        full = f3.shape_descriptors(cloud, ShapeConfig(descriptor=kind, max_descriptors=0))
        assert len(capped) == 40 and len(full) > 100
        # the capped rows are rows of the full result: neighbourhoods still use every point
        assert all(np.abs(full - row).sum(axis=1).min() < 1e-3 for row in capped)
    with pytest.raises(ValueError, match="max_descriptors"):
        ShapeConfig(max_descriptors=-1)


# ---------------------------------------------------------------- real data: the PCL milk carton in its scene


def _milk_clouds(shared_data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(model, scene, milk mask over scene) after 1 cm voxel downsampling, as the pipeline does."""
    model = o3d.io.read_point_cloud(str(shared_data.path("pcl", "milk_color.pcd")))
    scene = o3d.io.read_point_cloud(
        str(shared_data.path("pcl", "milk_cartoon_all_small_clorox.pcd")),
        remove_nan_points=True,
        remove_infinite_points=True,
    )
    md = model.voxel_down_sample(0.01)
    sd = scene.voxel_down_sample(0.01)
    # the model is a crop of the scene: scene voxels within 5 mm of a raw model point are the milk
    milk = np.asarray(sd.compute_point_cloud_distance(model)) <= 0.005
    return np.asarray(md.points), np.asarray(sd.points), milk


@pytest.mark.shared_data
@pytest.mark.parametrize(("descriptor", "least_share"), [("fpfh", 0.5), ("pfh", 0.4)])
def test_milk_model_descriptors_find_the_milk_in_the_scene(shared_data, descriptor, least_share):
    model, scene, milk = _milk_clouds(shared_data)
    assert 500 < milk.sum() < 1000 and len(scene) > 20000
    # the two voxel grids differ: the model's points are resampled, not copies of the scene's
    gap = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model)).compute_point_cloud_distance(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scene))))
    assert np.median(gap) > 0.002
    cfg = ShapeConfig(descriptor=descriptor)

    def described(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nrm = f3.estimate_normals(points, cfg.normal_radius, cfg.max_neighbours)
        _, counts = f3.neighbourhoods(points, cfg.feature_radius, cfg.max_neighbours)
        if descriptor == "pfh":
            d = f3.pfh(points, nrm, cfg.feature_radius, cfg.max_neighbours)
        else:
            d = f3.fpfh(points, nrm, cfg.feature_radius, cfg.max_neighbours)
        keep = counts >= cfg.min_neighbours
        return d[keep], keep

    dm, _ = described(model)
    ds, keep = described(scene)
    on_milk = milk[keep]
    # every model descriptor's nearest scene descriptor (chi2): on the milk, or elsewhere in the scene?
    index = ShapeIndex.build({"milk": [ds[on_milk]], "elsewhere": [ds[~on_milk]]}, MatchingConfig(shape_ratio=1.0))
    share = dict(zip(index.objects, index.scores(dm), strict=True))["milk"]
    chance = on_milk.mean()  # ~3 % of the scene is milk
    assert share > least_share and share > 10 * chance, (share, chance)


def test_dense_points_is_the_capped_radius_count_test_boundary_included():
    """The k-nearest test gives the radius search's ``counts >= k`` for every k, also with points exactly one
    radius apart (squared distance == radius^2 is outside: nanoflann's strict <) and for k beyond the cloud."""
    rng = np.random.default_rng(RNG_SEED)
    grid = np.stack(np.meshgrid(*[np.arange(4) * 0.5] * 3, indexing="ij"), -1).reshape(-1, 3)  # exact 0.25 apart^2
    for cloud, radius in ((_shape_cloud("cylinder", rng), 0.03), (rng.normal(size=(300, 3)) * 0.05, 0.02),
                          (grid, 0.5), (grid, 0.5000001)):
        _, counts = f3.neighbourhoods(cloud, radius, 40)
        for k in (2, 5, 9, 40, len(cloud) + 1):
            dense = f3.dense_points(cloud, radius, k)
            assert dense.dtype == bool and np.array_equal(dense, counts >= k), (len(cloud), radius, k)
    assert not f3.dense_points(grid, 0.5, 2).any() and f3.dense_points(grid, 0.5000001, 7).sum() == 8


def test_shape_descriptors_are_the_public_stages_composed(monkeypatch):
    """One Open3D cloud for normals and FPFH, and the k-nearest density test, give the rows of the separate calls."""
    rng = np.random.default_rng(RNG_SEED)
    cloud = np.vstack([_shape_cloud("cylinder", rng), [[0.5, 0.5, 1.5]]])  # one lonely point: not described
    takes_indices = f3._FPFH_TAKES_INDICES  # this Open3D's, restored after each fallback check
    for kind in ("fpfh", "pfh"):
        for cap in (40, 0):
            cfg = ShapeConfig(descriptor=kind, max_descriptors=cap)
            nr = f3.estimate_normals(cloud, cfg.normal_radius, cfg.max_neighbours)
            _, counts = f3.neighbourhoods(cloud, cfg.feature_radius, cfg.max_neighbours)
            keep = np.flatnonzero(counts >= cfg.min_neighbours)
            assert len(keep) == len(cloud) - 1
            if cap:
                keep = keep[f3.spread_subset(cloud[keep], cap)]
            if kind == "fpfh":
                expected = f3.fpfh(cloud, nr, cfg.feature_radius, cfg.max_neighbours, indices=keep)
            else:
                expected = f3.pfh(cloud, nr, cfg.feature_radius, cfg.max_neighbours, cfg.min_neighbours, indices=keep)
            np.testing.assert_array_equal(f3.shape_descriptors(cloud, cfg), expected)
            if kind == "fpfh":
                monkeypatch.setattr(f3, "_FPFH_TAKES_INDICES", False)  # Open3D 0.18: every row, then the subset
                np.testing.assert_array_equal(f3.shape_descriptors(cloud, cfg), expected)
                monkeypatch.setattr(f3, "_FPFH_TAKES_INDICES", takes_indices)
