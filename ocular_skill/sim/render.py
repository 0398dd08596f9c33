"""A tiny analytic ray caster for the synthetic session: :mod:`ocular_skill.sim.shapes` z-buffered into colour,
depth and label images.

Why not a mesh rasteriser: every primitive has a closed-form ray intersection, and each is cast only inside its
projected bounding box, so a person plus a held object costs a few milliseconds per 640x480 frame in plain
numpy. Conventions are the package's (camera optical frame x right / y down / z forward, metres, RGB).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ocular_skill.sim.shapes import Primitive
from ocular_skill.types import CameraIntrinsics

_F = np.float32


def _aabb_bounds(lo, hi, k: CameraIntrinsics) -> tuple[int, int, int, int] | None:
    """Pixel block (v0, v1, u0, u1) covering the projection of a camera-frame axis-aligned box, or None."""
    x0, y0, z0 = (float(v) for v in lo)
    x1, y1, z1 = (float(v) for v in hi)
    if z1 <= 1e-3:
        return None
    z0 = max(z0, 1e-3)
    umin = k.cx + k.fx * min(x0 / z0, x0 / z1)
    umax = k.cx + k.fx * max(x1 / z0, x1 / z1)
    vmin = k.cy + k.fy * min(y0 / z0, y0 / z1)
    vmax = k.cy + k.fy * max(y1 / z0, y1 / z1)
    u0, u1 = max(math.floor(umin), 0), min(math.ceil(umax) + 1, k.width)
    v0, v1 = max(math.floor(vmin), 0), min(math.ceil(vmax) + 1, k.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return v0, v1, u0, u1


@lru_cache(maxsize=8)
def _rays(k: CameraIntrinsics) -> tuple[np.ndarray, ...]:
    """Per-column and per-row ray slopes, rr = |d|^2, the slopes as flat full-image arrays and pixel indices."""
    dx = ((np.arange(k.width) - k.cx) / k.fx).astype(_F)
    dy = ((np.arange(k.height) - k.cy) / k.fy).astype(_F)
    rr = (dx[None, :] ** 2 + dy[:, None] ** 2 + 1.0).astype(_F)
    dx_flat = np.broadcast_to(dx[None, :], rr.shape).reshape(-1).copy()
    dy_flat = np.broadcast_to(dy[:, None], rr.shape).reshape(-1).copy()
    index = np.arange(k.width * k.height, dtype=np.intp).reshape(k.height, k.width)
    out = (dx, dy, rr, dx_flat, dy_flat, index)
    for a in out:
        a.flags.writeable = False
    return out


class Canvas:
    """Colour, depth (inf = nothing yet) and label buffers of one image.

    The buffers are used as given (not copied): pass copies of pre-rendered ones to composite over them.
    """

    def __init__(
        self,
        k: CameraIntrinsics,
        color: np.ndarray | None = None,
        depth: np.ndarray | None = None,
        labels: np.ndarray | None = None,
    ) -> None:
        self.k = k
        self.dx, self.dy, self.rr, self._dx_flat, self._dy_flat, self._index = _rays(k)
        shape = (k.height, k.width)
        self.color = np.zeros((*shape, 3), np.uint8) if color is None else color
        self.depth = np.full(shape, np.inf, _F) if depth is None else depth
        self.labels = np.zeros(shape, np.uint8) if labels is None else labels
        if self.color.shape != (*shape, 3) or self.depth.shape != shape or self.labels.shape != shape:
            raise ValueError(f"Canvas buffers must be {k.width}x{k.height}")
        if self.depth.dtype != _F or self.color.dtype != np.uint8 or self.labels.dtype != np.uint8:
            raise ValueError("Canvas buffers must be uint8 colour, float32 depth and uint8 labels")
        if not all(a.flags.c_contiguous for a in (self.color, self.depth, self.labels)):
            raise ValueError("Canvas buffers must be C-contiguous (pass .copy() of views)")

    def draw(self, prims: list[Primitive]) -> tuple[int, int, int, int] | None:
        """Z-buffer every primitive into the canvas (nearest surface wins, whatever the order).

        Primitives are cast roughly front to back (by the near side of their bounds), so a pixel is seldom
        shaded twice. Returns the union (v0, v1, u0, u1) of the pixel blocks that were cast, or None.
        """
        k = self.k
        boxes = [p.aabb() for p in prims]
        near = [math.inf if box is None else box[0][2] for box in boxes]
        order = sorted(range(len(prims)), key=near.__getitem__)
        color = self.color.view(np.dtype("V3")).reshape(-1)  # RGB triplets as 3-byte items: ~3x faster scatter
        labels = self.labels.reshape(-1)
        union = None
        with np.errstate(invalid="ignore", divide="ignore"):
            for i in order:
                p, box = prims[i], boxes[i]
                b = (0, k.height, 0, k.width) if box is None else _aabb_bounds(box[0], box[1], k)
                if b is None:
                    continue
                v0, v1, u0, u1 = b
                z = p.hit(self.dx[None, u0:u1], self.dy[v0:v1, None], self.rr[v0:v1, u0:u1])
                zbuf = self.depth[v0:v1, u0:u1]
                win = z < zbuf
                win &= z > 1e-3
                if union is None:
                    union = b
                else:
                    union = (min(union[0], v0), max(union[1], v1), min(union[2], u0), max(union[3], u1))
                flat = self._index[v0:v1, u0:u1][win]
                if flat.size == 0:
                    continue
                zw = z[win]
                np.copyto(zbuf, z, where=win)
                xs = np.take(self._dx_flat, flat)
                xs *= zw
                ys = np.take(self._dy_flat, flat)
                ys *= zw
                np.put(color, flat, np.ascontiguousarray(p.shade(xs, ys, zw)).view(np.dtype("V3")).reshape(-1))
                np.put(labels, flat, p.label)
        return union
