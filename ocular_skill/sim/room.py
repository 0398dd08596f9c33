"""The room behind the person in the synthetic session: back wall at 4 m with a poster, side walls, floor,
ceiling, a bookshelf, a table with a monitor and a cabinet, 2.6-4 m away, textured.

It never moves, so it is rendered once per camera intrinsics and reused by every frame of every session.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ocular_skill.sim.patterns import finish, print_label, stripes, value_noise
from ocular_skill.sim.render import Canvas
from ocular_skill.sim.sensor import edge_band
from ocular_skill.sim.shapes import LABEL_BACKGROUND, Box, Plane, Primitive
from ocular_skill.types import CameraIntrinsics


@lru_cache(maxsize=4)
def render_room(k: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Background colour, clean depth and its static edge-hole band, rendered once per intrinsics."""
    rng = np.random.default_rng(20140)

    def paint(rgb, amp=10.0, size=256, cell=40):
        n = value_noise(size, size, rng, cell)[..., None]
        return finish(np.asarray(rgb, np.float32) + (n - 0.5) * 2 * amp)

    def wood(h=128, w=256):
        base = stripes(h, w, [(150, 104, 64), (138, 94, 56), (160, 114, 72)], rng, 3, 12)
        return finish(base + (value_noise(h, w, rng, 8)[..., None] - 0.5) * 20)

    books = np.full((340, 160, 3), (120, 84, 50), np.float32)
    for row in range(4):
        y0 = 8 + row * 83
        books[y0 + 70 : y0 + 78] = (96, 66, 40)
        x = 4
        while x < 156:
            bw = int(rng.integers(4, 12))
            colour = rng.integers(30, 230, 3).astype(np.float32)
            top = y0 + int(rng.integers(0, 20))
            books[top : y0 + 70, x : x + bw] = colour
            x += bw + 1
    screen = np.full((64, 96, 3), (24, 26, 30), np.float32)
    screen[6:58, 6:90] = (40, 80, 130)
    screen = print_label(screen, rng, ["mail"], (230, 230, 230), (200, 200, 60), (8, 8, 88, 56))
    poster = np.full((160, 120, 3), (236, 232, 220), np.float32)
    poster = print_label(poster, rng, ["OCULAR", "2014"], (30, 40, 90), (200, 60, 40))
    cabinet = np.full((260, 120, 3), (226, 226, 220), np.float32)
    cabinet[:, 58:62] = (120, 120, 120)
    cabinet[120:140, 48:56] = cabinet[120:140, 64:72] = (70, 70, 70)
    wall, side = paint((214, 206, 190)), paint((198, 204, 196))
    prims: list[Primitive] = [
        Plane((0, 0, 4.0), (0, 0, 1), (1, 0, 0), (0, 1, 0), wall, (1.5, 1.5)),
        Plane((-1.6, 0, 0), (1, 0, 0), (0, 0, 1), (0, 1, 0), side, (1.5, 1.5)),
        Plane((2.0, 0, 0), (1, 0, 0), (0, 0, 1), (0, 1, 0), side, (1.5, 1.5)),
        Plane((0, 1.2, 0), (0, 1, 0), (1, 0, 0), (0, 0, 1), wood(), (0.8, 0.8)),
        Plane((0, -1.4, 0), (0, 1, 0), (1, 0, 0), (0, 0, 1), paint((236, 236, 232), 4), (2.0, 2.0)),
        Box((-1.05, 0.35, 3.3), (0.4, 0.85, 0.2), (wood(),) * 5 + (finish(books),), label=LABEL_BACKGROUND),
        Box((0.85, 0.825, 3.0), (0.6, 0.375, 0.35), (wood(),), label=LABEL_BACKGROUND),
        Box((0.75, 0.28, 3.15), (0.24, 0.16, 0.03), ((30, 30, 32),) * 5 + (finish(screen),), label=LABEL_BACKGROUND),
        Box((1.65, 0.55, 3.7), (0.3, 0.65, 0.25), ((214, 214, 208),) * 5 + (finish(cabinet),), label=LABEL_BACKGROUND),
        Box((0.1, -0.45, 3.985), (0.3, 0.4, 0.01), ((236, 232, 220),) * 5 + (finish(poster),), label=LABEL_BACKGROUND),
    ]
    canvas = Canvas(k)
    canvas.draw(prims)
    depth = canvas.depth
    depth[~np.isfinite(depth)] = 0.0
    return canvas.color, depth, edge_band(depth)
