"""3D cue figures: normals + PFH / FPFH on typical ROIs, and ShapeIndex.rank against 10 objects x 10 views.

    .venv/bin/python benchmarks/bench_3d.py              # all figures
    .venv/bin/python benchmarks/bench_3d.py --quick      # shorter timing loops

ROIs are real: 20 x 20 x 10 cm boxes (RoiConfig.half_size) around the objects of the PCL milk scene
(../shared/data/pcl/milk_cartoon_all_small_clorox.pcd) and of mOSD scenes (../shared/data/mosd, depth in mm,
fx = fy = 525), cut from the full-resolution cloud and 1 cm voxel downsampled as the pipeline does. Without the
data a synthetic 12 x 8 x 18 cm box (camera-facing faces, 1 mm noise) stands in. The index is built from 100 such
boxes at random places in the scenes (10 "objects" x 10 "views").

The 3D cue runs at most ``shape.rate_hz`` (15 Hz, the thesis' figure): its budget is 66.7 ms per frame for
descriptors + rank together.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import open3d as o3d
from PIL import Image

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ocular_skill.config import OcularConfig  # noqa: E402
from ocular_skill.perception import features3d as f3  # noqa: E402
from ocular_skill.perception import match3d as m3  # noqa: E402
from ocular_skill.perception.match3d import ShapeIndex, chi2_distance  # noqa: E402

DATA = REPO.parent / "shared" / "data"
CFG = OcularConfig()
HALF = np.asarray(CFG.roi.half_size)
VOXEL = CFG.roi.voxel_size


def _per_call(fn: Callable[[], object], min_time: float) -> float:
    """Median seconds per call over repeated runs (after one warm-up)."""
    fn()
    times, t_end = [], time.perf_counter() + min_time
    while len(times) < 5 or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _voxel(points: np.ndarray) -> np.ndarray:
    return np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(VOXEL).points)


def _box(cloud: np.ndarray, centre: np.ndarray) -> np.ndarray:
    return _voxel(cloud[np.all(np.abs(cloud - centre) <= HALF, axis=1)])


def _scenes() -> dict[str, np.ndarray]:
    """Full-resolution real clouds (camera frame, metres) by name; empty if ../shared/data is absent."""
    out = {}
    milk = DATA / "pcl" / "milk_cartoon_all_small_clorox.pcd"
    if milk.exists():
        pcd = o3d.io.read_point_cloud(str(milk), remove_nan_points=True, remove_infinite_points=True)
        out["pcl_milk_scene"] = np.asarray(pcd.points)
    for scene in ("learn_learn0", "learn_learn40", "test_test0", "test_test35"):
        depth = DATA / "mosd" / scene / "depth_mm.png"
        if depth.exists():
            z = np.asarray(Image.open(depth), dtype=np.float64) / 1000.0
            v, u = np.nonzero(z > 0)
            zz = z[v, u]
            out[f"mosd_{scene}"] = np.c_[(u - 319.5) * zz / 525.0, (v - 239.5) * zz / 525.0, zz]
    return out


def _rois(scenes: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Typical ROIs: a box around the object centres (known from the data's labels / the milk model)."""
    rois = {}
    if "pcl_milk_scene" in scenes:
        s = scenes["pcl_milk_scene"]
        for name, centre in (("milk", (-0.061, -0.135, 0.778)), ("detergent", (-0.22, -0.018, 0.65)),
                             ("bleach", (0.167, -0.076, 0.70))):
            rois[f"pcl {name}"] = _box(s, np.asarray(centre))
    for scene in ("learn_learn0", "test_test35"):
        label = DATA / "mosd" / scene / "label.png"
        if f"mosd_{scene}" in scenes and label.exists():
            lab = np.asarray(Image.open(label))
            z = np.asarray(Image.open(DATA / "mosd" / scene / "depth_mm.png"), dtype=np.float64) / 1000.0
            v, u = np.nonzero((lab == 20) & (z > 0))  # the first labelled object part
            zz = z[v, u]
            centre = np.median(np.c_[(u - 319.5) * zz / 525.0, (v - 239.5) * zz / 525.0, zz], axis=0)
            rois[f"mosd {scene} object 20"] = _box(scenes[f"mosd_{scene}"], centre)
    if not rois:
        rng = np.random.default_rng(0)
        faces = []
        for axis, size in ((2, (0.12, 0.18)), (0, (0.08, 0.18))):  # front and side face of a box
            a = rng.uniform(-0.5, 0.5, (20000, 2)) * size
            faces.append(np.insert(a, axis, -0.04 if axis == 2 else -0.06, axis=1))
        rois["synthetic box"] = _voxel(np.concatenate(faces) + [0, 0, 1.2] + rng.normal(0, 0.001, (40000, 3)))
    return rois


def descriptor_timings(rois: dict[str, np.ndarray], min_time: float) -> None:
    s = CFG.shape
    print(f"normals (r={s.normal_radius}) and descriptors (r={s.feature_radius}, max_neighbours={s.max_neighbours}) "
          f"of every point, and shape_descriptors (the pipeline's call: normals + at most max_descriptors="
          f"{s.max_descriptors} described points), median ms per ROI:")
    print(f"  {'ROI':28s} {'points':>6s} {'nbrs':>5s} {'normals':>8s} {'PFH':>8s} {'FPFH':>8s} "
          f"{'n+PFH':>8s} {'n+FPFH':>8s} | {'sd pfh':>8s} {'sd fpfh':>8s} {'subset':>7s}")
    for name, pts in rois.items():
        nrm = f3.estimate_normals(pts, s.normal_radius, s.max_neighbours)
        _, counts = f3.neighbourhoods(pts, s.feature_radius, s.max_neighbours)
        t_n = _per_call(lambda pts=pts: f3.estimate_normals(pts, s.normal_radius, s.max_neighbours), min_time)
        t_p = _per_call(lambda pts=pts, nrm=nrm: f3.pfh(pts, nrm, s.feature_radius, s.max_neighbours), min_time)
        t_f = _per_call(lambda pts=pts, nrm=nrm: f3.fpfh(pts, nrm, s.feature_radius, s.max_neighbours), min_time)
        t_sp = _per_call(lambda pts=pts: f3.shape_descriptors(pts, dataclasses.replace(s, descriptor="pfh")), min_time)
        t_sf = _per_call(lambda pts=pts: f3.shape_descriptors(pts, dataclasses.replace(s, descriptor="fpfh")), min_time)
        t_sub = _per_call(lambda pts=pts: f3.spread_subset(pts, s.max_descriptors), min_time / 2)
        print(f"  {name:28s} {len(pts):6d} {counts.mean():5.1f} {t_n * 1e3:8.2f} {t_p * 1e3:8.2f} {t_f * 1e3:8.2f} "
              f"{(t_n + t_p) * 1e3:8.2f} {(t_n + t_f) * 1e3:8.2f} | {t_sp * 1e3:8.2f} {t_sf * 1e3:8.2f} "
              f"{t_sub * 1e3:7.2f}")
    biggest = max(rois.values(), key=len)
    nrm = f3.estimate_normals(biggest, s.normal_radius, s.max_neighbours)
    print(f"PFH is quadratic in the neighbourhood (largest ROI, {len(biggest)} points, radius 5 cm to fill the cap):")
    for k in (10, 20, 40, 80):
        _, counts = f3.neighbourhoods(biggest, 0.05, k)
        t = _per_call(lambda k=k: f3.pfh(biggest, nrm, 0.05, k), min_time)
        t_f = _per_call(lambda k=k: f3.fpfh(biggest, nrm, 0.05, k), min_time)
        print(f"  max_neighbours {k:3d} (mean {counts.mean():5.1f}): PFH {t * 1e3:8.2f} ms   FPFH {t_f * 1e3:7.2f} ms")


def _views(clouds: list[np.ndarray], shape, rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """10 objects x 10 views: descriptors of ROI boxes at random places in the real scenes."""
    views: dict[str, list[np.ndarray]] = {}
    for o in range(10):
        views[f"obj{o}"] = []
        while len(views[f"obj{o}"]) < 10:
            cloud = clouds[rng.integers(len(clouds))]
            d = f3.shape_descriptors(_box(cloud, cloud[rng.integers(len(cloud))]), shape)
            if len(d) >= min(100, shape.max_descriptors or 100):
                views[f"obj{o}"].append(d)
    return views


def index_timings(scenes: dict[str, np.ndarray], rois: dict[str, np.ndarray], min_time: float) -> None:
    clouds = list(scenes.values()) or [np.concatenate(list(rois.values()))]
    roi = max(rois.values(), key=len)
    for kind in ("fpfh", "pfh"):
        for cap in (0, 300, 150, 100):
            shape = dataclasses.replace(CFG.shape, descriptor=kind, max_descriptors=cap)
            views = _views(clouds, shape, np.random.default_rng(1))
            query = f3.shape_descriptors(roi, shape)
            stored = sum(len(v) for vs in views.values() for v in vs)
            t_desc = _per_call(lambda shape=shape: f3.shape_descriptors(roi, shape), min_time / 2)
            line = [f"{kind:4s} max_descriptors {cap:3d}: {len(query):3d} x {stored:5d} histograms, "
                    f"normals+descriptors {t_desc * 1e3:6.1f} ms"]
            for metric in ("chi2", "l2"):
                mcfg = dataclasses.replace(CFG.matching, shape_metric=metric)
                index = ShapeIndex.build(views, mcfg)
                t_r = _per_call(lambda index=index, query=query: index.rank(query), min_time)
                line.append(f"rank[{metric}] {t_r * 1e3:6.1f} ms")
            print("  ".join(line))
            if cap == 0:
                _chi2_quality(views, query)


def _chi2_quality(views: dict[str, list[np.ndarray]], query: np.ndarray) -> None:
    """ShapeIndex chi2 (Hellinger candidates, exact re-ranking) against brute-force chi2, and their times."""
    index = ShapeIndex.build(views, CFG.matching)
    q = query[::4].astype(np.float64)
    fast = index.distances(q)
    t0 = time.perf_counter()
    brute = np.stack(
        [np.concatenate([chi2_distance(q[s : s + 8, None, :], np.concatenate(vs).astype(np.float64)[None]).min(axis=1)
                         for s in range(0, len(q), 8)]) for vs in views.values()], axis=1)
    t_brute = (time.perf_counter() - t0) * len(query) / len(q)
    same = np.isclose(fast, brute, rtol=1e-9, atol=1e-9)
    rel = np.where(brute > 0, (fast - brute) / np.where(brute > 0, brute, 1), 0.0)
    print(f"    chi2 vs brute force ({len(q)} queries x 10 objects): per-object nearest equal {same.mean():.1%}, "
          f"mean excess {rel.mean():.2%}, nearest object equal {np.mean(fast.argmin(1) == brute.argmin(1)):.1%}; "
          f"brute force would take {t_brute * 1e3:.0f} ms for the whole query (candidates: {m3._CANDIDATES})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="shorter timing loops")
    args = parser.parse_args()
    min_time = 0.3 if args.quick else 1.5
    scenes = _scenes()
    rois = _rois(scenes)
    print(f"data: {', '.join(scenes) or 'none (synthetic ROI)'}; voxel {VOXEL} m, ROI half size "
          f"{tuple(float(h) for h in HALF)} m; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    descriptor_timings(rois, min_time)
    index_timings(scenes, rois, min_time)
    print(f"15 Hz budget: {1e3 / CFG.shape.rate_hz:.1f} ms per frame for descriptors + rank "
          f"(load average now {os.getloadavg()[0]:.1f}: timings on a busy machine are inflated)")


if __name__ == "__main__":
    main()
