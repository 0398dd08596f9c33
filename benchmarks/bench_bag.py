"""Time writing and reading a replay bag (target: a 90 s, 30 Hz, 640x480 session writes in well under a minute).

Frames are PCL's three real Kinect grabber frames cycled (../shared/data; random images when absent) with a
moving skeleton and ground truth on every frame, so each frame is colour + depth + CameraInfo + skeleton + truth.
The bag goes to a temporary directory and is deleted afterwards (90 s uncompressed is ~4 GB).

    .venv/bin/python benchmarks/bench_bag.py [--seconds 90] [--storage mcap|sqlite3] [--compression none|zstd]
        [--skeleton-format markers|tf_openni|tf_rep155] [--depth-encoding 16UC1|32FC1] [--no-read]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ocular_skill.bag.reader import BagReader, bag_info
from ocular_skill.bag.writer import BagWriter
from ocular_skill.session import SessionFrame, Truth
from ocular_skill.types import JOINTS, CameraIntrinsics, RGBDFrame, Skeleton

SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
RATE = 30.0


def images() -> tuple[list[tuple[np.ndarray, np.ndarray, CameraIntrinsics]], str]:
    try:
        from ocular_skill.evaluation.datasets.realbag import load_pcl_frames

        return load_pcl_frames(SHARED), "real PCL grabber frames"
    except (FileNotFoundError, ValueError):
        rng = np.random.default_rng(0)
        k = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
        out = [
            (rng.integers(0, 256, (480, 640, 3), dtype=np.uint8), rng.uniform(0.5, 4, (480, 640)).astype(np.float32), k)
            for _ in range(3)
        ]
        return out, "random images (../shared/data absent)"


def session(n: int, imgs: list[tuple[np.ndarray, np.ndarray, CameraIntrinsics]]) -> Iterator[SessionFrame]:
    rng = np.random.default_rng(1)
    base = {name: rng.normal(scale=0.3, size=3) + (0.0, 0.0, 1.8) for name in JOINTS}
    for i in range(n):
        t = i / RATE
        color, depth, k = imgs[i % len(imgs)]
        wave = np.array([0.1 * np.sin(t), 0.0, 0.05 * np.cos(t)])
        skeleton = Skeleton({name: xyz + wave for name, xyz in base.items()}, stamp=t, user_id=1)
        truth = Truth("mug" if (i // 300) % 2 else None, "learn" if (i // 150) % 2 else "none")
        yield SessionFrame(RGBDFrame(color, depth, k, t), skeleton, truth)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=90.0)
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--compression", choices=("none", "zstd"), default="none")
    ap.add_argument("--skeleton-format", choices=("markers", "tf_openni", "tf_rep155"), default="markers")
    ap.add_argument("--depth-encoding", choices=("16UC1", "32FC1"), default="16UC1")
    ap.add_argument("--no-read", action="store_true", help="only time writing")
    args = ap.parse_args()
    n = round(args.seconds * RATE)
    imgs, source = images()
    print(
        f"{n} frames ({args.seconds:g} s at {RATE:g} Hz, 640x480, {source}); storage {args.storage}, "
        f"compression {args.compression}, skeleton {args.skeleton_format}, depth {args.depth_encoding}"
    )
    with tempfile.TemporaryDirectory(prefix="bench_bag_") as tmp:
        path = Path(tmp) / "session"
        t0 = time.perf_counter()
        with BagWriter(
            path,
            storage=args.storage,
            compression=args.compression,
            skeleton_format=args.skeleton_format,
            depth_encoding=args.depth_encoding,
        ) as writer:
            for frame in session(n, imgs):
                writer.write(frame)
        dt = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in path.iterdir())
        print(
            f"write: {dt:.1f} s total, {dt / n * 1e3:.2f} ms/frame, {n / dt:.0f} frames/s "
            f"({args.seconds / dt:.1f}x real time); bag {size / 1e9:.2f} GB ({size / n / 1e6:.2f} MB/frame)"
        )
        info = bag_info(path)
        print(f"bag: {info['message_count']} messages, {info['duration']:.2f} s, has_truth={info['has_truth']}")
        if not args.no_read:
            t0 = time.perf_counter()
            reader = BagReader(path)
            count = sum(1 for _ in reader.frames())
            dt = time.perf_counter() - t0
            print(
                f"read: {dt:.1f} s total, {dt / count * 1e3:.2f} ms/frame, {count / dt:.0f} frames/s; "
                f"{count} frames, skipped {dict(reader.skipped) or 'none'}"
            )


if __name__ == "__main__":
    main()
