"""Time extract_roi on 640x480 frames (target: well inside a 30 Hz frame budget of 33 ms).

Synthetic scenes put a person (torso at hand depth, forearm, held object, wall behind) at 1.0, 1.5 and 2.5 m;
the real frame is PCL's Kinect grabber TIFF frame (../shared/data, skipped when absent) with a hand placed on the
laptop lid. Every case uses the default RoiConfig (all filters, 1 cm voxel grid, crop upscaling).

    .venv/bin/python benchmarks/bench_roi.py [--calls 200]
"""

from __future__ import annotations

import argparse
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ocular_skill.config import RoiConfig
from ocular_skill.perception.roi import extract_roi
from ocular_skill.types import CameraIntrinsics, RGBDFrame

SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
K = CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)


def synthetic(hand: np.ndarray) -> RGBDFrame:
    """Fronto-parallel person scene around ``hand``, with 10% Kinect-like holes."""
    hx, hy, hz = hand
    rects = [
        (-10, 10, -10, 10, hz + 1.5),  # wall
        (hx + 0.1, hx + 0.5, -10, 10, hz),  # torso beside the hand at hand depth
        (hx + 0.02, hx + 0.3, hy - 0.03, hy + 0.03, hz + 0.02),  # forearm
        (hx - 0.06, hx + 0.03, hy - 0.07, hy + 0.07, hz - 0.02),  # held object
    ]
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(np.float64)
    rx, ry = (u - K.cx) / K.fx, (v - K.cy) / K.fy
    depth = np.full((K.height, K.width), np.inf)
    for x0, x1, y0, y1, z in rects:
        hit = (rx * z >= x0) & (rx * z <= x1) & (ry * z >= y0) & (ry * z <= y1) & (z < depth)
        depth[hit] = z
    rng = np.random.default_rng(0)
    depth[rng.random(depth.shape) < 0.1] = 0.0
    color = rng.integers(0, 256, (K.height, K.width, 3), dtype=np.uint8)
    return RGBDFrame(color, depth.astype(np.float32), K, 0.0)


def real() -> tuple[RGBDFrame, np.ndarray] | None:
    import cv2

    tiff = SHARED / "pcl" / "grabber_sequences" / "tiff"
    stem = "frame_20121214T142255.814212"
    if not (tiff / f"{stem}_depth.tiff").exists():
        return None
    depth = cv2.imread(str(tiff / f"{stem}_depth.tiff"), cv2.IMREAD_UNCHANGED).astype(np.float32) * 0.001  # mm (XML)
    rgb = cv2.cvtColor(cv2.imread(str(tiff / f"{stem}_rgb.tiff")), cv2.COLOR_BGR2RGB)
    xml = (SHARED / "pcl" / "grabber_sequences" / "pclzf" / f"{stem}.xml").read_text()
    d = ET.fromstring("<frame>" + xml.split("?>", 1)[1] + "</frame>").find("depth")  # two top-level elements
    f = [float(d.findtext(t)) for t in ("focal_length_x", "focal_length_y", "principal_point_x", "principal_point_y")]
    k = CameraIntrinsics(*f, depth.shape[1], depth.shape[0])
    u, v = 250, 220
    hand = k.backproject(u, v, float(np.median(depth[v - 2 : v + 3, u - 2 : u + 3])) - 0.02)
    return RGBDFrame(rgb, depth, k, 0.0), hand


def bench(name: str, frame: RGBDFrame, hand: np.ndarray, calls: int) -> None:
    cfg = RoiConfig()
    elbow = hand + np.array([0.25, 0.05, 0.1])
    roi = extract_roi(frame, hand, elbow, cfg)  # warm-up, and the figures to print
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        extract_roi(frame, hand, elbow, cfg)
        times[i] = time.perf_counter() - t0
    x0, y0, x1, y1 = roi.bbox
    print(
        f"{name:<22} mean {times.mean() * 1e3:6.3f} ms  p95 {np.percentile(times, 95) * 1e3:6.3f} ms  "
        f"min {times.min() * 1e3:6.3f} ms  "
        f"box {x1 - x0}x{y1 - y0} px -> crop {roi.crop.shape[1]}x{roi.crop.shape[0]}  "
        f"points {roi.n_points_raw} -> {roi.points.shape[0]} (voxel)  valid={roi.valid}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=200, help="timed calls per case")
    args = ap.parse_args()
    print(f"extract_roi, 640x480, default RoiConfig, {args.calls} calls per case")
    for z in (1.0, 1.5, 2.5):
        hand = np.array([0.1, 0.0, z])
        bench(f"synthetic hand {z} m", synthetic(hand), hand, args.calls)
    r = real()
    if r is None:
        print(f"real frame: skipped ({SHARED} absent)")
    else:
        bench("real grabber frame", r[0], r[1], args.calls)


if __name__ == "__main__":
    main()
