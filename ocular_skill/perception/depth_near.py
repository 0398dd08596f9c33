"""Which depth nearer than ``skeleton.min_depth`` is a person's arm, for the depth-only skeleton
(:mod:`ocular_skill.perception.depth_skeleton`).

Someone standing 1.1-1.4 m away who stretches the arm to the camera puts the hand (and what it holds) at 0.5-0.8 m,
nearer than the body's range, where a Kinect still measures; seen from the front the arm is hidden behind the hand,
so the hand touches the trunk in the image. Clutter in front of the person (a box before the belly, a desk in the
bottom rows) touches it the same way, and joined as a hand it would make the robot learn the clutter. A near region
joins only where it can be the end of an arm from one of the shoulders: within ``ARM_LENGTH`` of it, and nothing
seen behind the straight line from the shoulder to it (the arm is there, visible, or hidden by what is in front of
it; a box before the belly leaves the chest in view, at the trunk's depth, behind the line from the shoulder).
"""

from __future__ import annotations

import cv2
import numpy as np

ARM_LENGTH = 0.80
"""Metres from a shoulder joint to the middle of a near region it may be the arm's end of (an adult arm is ~0.7 m,
plus a held object's depth)."""
LINE_SAMPLES = np.linspace(0.15, 0.85, 8)
"""Where along the shoulder-to-region line (share of its length) the depth seen is compared with the line's."""
LINE_TOLERANCE = 0.10
"""Metres the depth seen may be behind the line's (the arm's radius, the shoulder's offset being an adult's)."""
LINE_WINDOW = 7
"""Grid cells (square) over which the nearest depth is taken at each sample: the arm is a few cells wide."""
MIN_REGION_CELLS = 4
"""Grid cells a near region needs to be an arm's end: a hand at 0.6 m covers many more; fewer is speckle."""
MAX_CANDIDATES = 8
"""Near regions (the largest) tested per round: an arm's end is one or two regions (hand, object)."""
_KERNEL = np.ones((3, 3), np.uint8)


def _line_clear(shoulder: np.ndarray, end: np.ndarray, nearest: np.ndarray, rx: np.ndarray, ry: np.ndarray) -> bool:
    """Whether nothing is seen behind the line from ``shoulder`` to ``end`` (``nearest``: per cell the nearest
    depth about it, inf where there is none; ``rx``/``ry``: the grid's x/z and y/z slopes, evenly spaced)."""
    pts = shoulder[None, :] + LINE_SAMPLES[:, None] * (end - shoulder)[None, :]
    if not np.all(pts[:, 2] > 0):
        return False
    col = np.rint((pts[:, 0] / pts[:, 2] - rx[0]) / (rx[1] - rx[0])).astype(int)
    row = np.rint((pts[:, 1] / pts[:, 2] - ry[0]) / (ry[1] - ry[0])).astype(int)
    inside = (col >= 0) & (col < rx.shape[0]) & (row >= 0) & (row < ry.shape[0])
    seen = nearest[row[inside], col[inside]]
    return bool(np.all(seen <= pts[inside, 2] + LINE_TOLERANCE))  # no depth (inf) there: nothing to contradict


def join_arms(sel: np.ndarray, labels: np.ndarray, candidates: np.ndarray, shoulders: list[np.ndarray],
              xyz: tuple[np.ndarray, np.ndarray, np.ndarray], rays: tuple[np.ndarray, np.ndarray],
              rounds: int, ring_cells: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """``sel`` (the person's grid cells) plus the regions of ``labels`` that ``candidates`` (per label: small, near,
    not too far in front) allows, that touch the person within ``ring_cells`` (in a chain of at most ``rounds``)
    and can be the end of an arm from one of ``shoulders`` (module doc); and the middles of the regions refused
    that touched it and were within an arm of a shoulder (an arm the line test missed: the hand beside is cut).
    Regions of fewer than ``MIN_REGION_CELLS`` (speckle) are not candidates; each region's cells are gathered once
    (one sort of the candidates' cells), so the cost grows with the candidates' cells, not with grid x candidates."""
    x, y, z = xyz
    rx, ry = rays
    if rx.shape[0] < 2 or ry.shape[0] < 2:
        return sel, []
    flat = labels.ravel()
    counts = np.bincount(flat, minlength=candidates.shape[0])[:candidates.shape[0]]
    candidates = candidates & (counts >= MIN_REGION_CELLS)
    cells = np.flatnonzero(candidates[flat])
    if cells.size == 0:
        return sel, []
    cells = cells[np.argsort(flat[cells], kind="stable")]
    starts = np.searchsorted(flat[cells], np.arange(candidates.shape[0] + 1))
    xs, ys, zs = x.ravel()[cells], y.ravel()[cells], z.ravel()[cells]
    window = np.ones((LINE_WINDOW, LINE_WINDOW), np.uint8)
    nearest = cv2.erode(np.where(np.isfinite(z), z, np.float32(np.inf)).astype(np.float32), window)
    sel = sel.copy()
    refused: list[np.ndarray] = []
    for _ in range(rounds):
        ring = cv2.dilate(sel.view(np.uint8), _KERNEL, iterations=ring_cells).view(bool) & ~sel
        touching = np.unique(labels[ring])
        touching = touching[candidates[touching]]
        candidates[touching] = False
        touching = touching[np.argsort(-counts[touching], kind="stable")][:MAX_CANDIDATES]  # the largest first
        new = []
        for label in touching:
            a, b = starts[label], starts[label + 1]
            end = np.array([np.median(xs[a:b]), np.median(ys[a:b]), np.median(zs[a:b])])
            reach = [float(np.linalg.norm(end - s)) <= ARM_LENGTH for s in shoulders]
            if any(r and _line_clear(s, end, nearest, rx, ry) for r, s in zip(reach, shoulders, strict=True)):
                new.append(label)
            elif any(reach):
                refused.append(end)
        if not new:
            break
        join = np.zeros(candidates.shape[0], bool)
        join[new] = True
        sel |= join[labels]
    return sel, refused
