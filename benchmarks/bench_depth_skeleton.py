"""How close the depth-only hand is to the synthetic session's true hand, and what a frame costs (issue 9).

Runs :class:`~ocular_skill.perception.depth_skeleton.DepthSkeletonFinder` on every ``--every``-th frame of the
built-in synthetic session (640x480, Kinect-like noise; 3 objects x 5 views unless told otherwise) and prints, for
the frames in which the person holds a gesture (learn or recognise): the median and p95 distance of the depth hand
(the holding side, confidence >= 0.5) from the true hand joint, the same for the torso, how often a confident
hand was found, whether its side was right, and the per-frame cost (p50 / p95 of ``find``, wall or CPU time; run
it under ``taskset -c 0``). The tracker's skeleton is never read: only the true joints the session renders from.

    taskset -c 0 .venv/bin/python benchmarks/bench_depth_skeleton.py [--objects 3] [--views 5] [--every 3]
        [--timer cpu] [--width 640]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ocular_skill.perception.depth_skeleton import DepthSkeletonFinder
from ocular_skill.sim.session import KINECT, generate_session
from ocular_skill.types import CameraIntrinsics


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", type=int, default=3)
    p.add_argument("--views", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--every", type=int, default=3, help="use every N-th frame (default 3)")
    p.add_argument("--timer", choices=("wall", "cpu"), default="cpu")
    p.add_argument("--width", type=int, default=640, help="image width: 640 (Kinect) or 320 (half)")
    args = p.parse_args()
    scale = args.width / KINECT.width
    k = CameraIntrinsics(KINECT.fx * scale, KINECT.fy * scale, (KINECT.cx + 0.5) * scale - 0.5,
                         (KINECT.cy + 0.5) * scale - 0.5, args.width, round(KINECT.height * scale))
    session = generate_session(objects=args.objects, views=args.views, seed=args.seed, intrinsics=k)
    clock = time.process_time if args.timer == "cpu" else time.perf_counter
    finder = DepthSkeletonFinder()
    hand_err, torso_err, cost, found, sided, held = [], [], [], 0, 0, 0
    side = session.hand
    for i in range(0, session.n_frames, args.every):
        item = session.frame(i)
        t0 = clock()
        person = finder.find(item.frame.depth, item.frame.intrinsics, item.frame.stamp)
        cost.append((clock() - t0) * 1000.0)
        if item.truth is None or item.truth.gesture not in ("learn", "recognise"):
            continue
        held += 1
        truth = session.true_joints(i)
        sk = person.skeleton
        if sk is None:
            continue
        torso = sk.get("torso", 0.5)
        if torso is not None:
            torso_err.append(np.linalg.norm(torso - truth["torso"]) * 100)
        hands = [s for s in ("right", "left") if sk.get(f"{s}_hand", 0.5) is not None]
        if not hands:
            continue
        found += 1
        sided += side in hands
        if side in hands:
            hand_err.append(np.linalg.norm(sk.get(f"{side}_hand", 0.5) - truth[f"{side}_hand"]) * 100)

    def stats(values: list[float]) -> str:
        return f"median {np.median(values):.1f}, p95 {np.percentile(values, 95):.1f}" if values else "none"

    print(f"synthetic session {args.objects} objects x {args.views} views, {k.width}x{k.height}, one frame in "
          f"{args.every}: {len(cost)} frames, {held} with a gesture held")
    print(f"confident hand found on {found}/{held} gesture frames; on the holding ({side}) side on {sided}")
    print(f"depth hand - true hand (cm): {stats(hand_err)} over {len(hand_err)} frames")
    print(f"depth torso - true torso (cm): {stats(torso_err)} over {len(torso_err)} frames")
    print(f"cost per frame ({args.timer} ms): p50 {np.median(cost):.2f}, p95 {np.percentile(cost, 95):.2f}, "
          f"max {max(cost):.2f}")


if __name__ == "__main__":
    main()
