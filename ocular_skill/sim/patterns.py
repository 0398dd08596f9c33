"""Procedural textures of the synthetic session: value noise, plain paint, stripes, checkers, blotches, zigzags,
ball meridians and printed labels, drawn in float RGB and finished into :class:`~ocular_skill.sim.shading.Texture`.

Shared by the held objects (:mod:`ocular_skill.sim.objects`) and the room (:mod:`ocular_skill.sim.room`); every
random choice comes from the generator passed in, so a texture is fixed by its seed.
"""

from __future__ import annotations

import cv2
import numpy as np

from ocular_skill.sim.shading import Texture

TEXEL = 0.001
"""Metres per texel of object textures."""


def texels(m: float) -> int:
    """Texels spanning ``m`` metres (at least 8)."""
    return max(8, round(m / TEXEL))


def value_noise(h: int, w: int, rng: np.random.Generator, cell: int) -> np.ndarray:
    """Smooth value noise in ~[0, 1], features ~``cell`` texels."""
    gh, gw = h // cell + 3, w // cell + 3
    grid = rng.random((gh, gw)).astype(np.float32)
    return cv2.resize(grid, (gw * cell, gh * cell), interpolation=cv2.INTER_CUBIC)[:h, :w]


def finish(img: np.ndarray) -> Texture:
    """Clip to 0..255 and soften slightly (as a camera would see print): the finished texture."""
    img = np.clip(img, 0, 255).astype(np.uint8)
    return Texture(cv2.GaussianBlur(img, (3, 3), 0.7))


def plain(h: int, w: int, rgb, rng, amp: float = 5.0) -> Texture:
    """One colour with faint value noise of amplitude ``amp``, finished."""
    n = value_noise(h, w, rng, 24)[..., None]
    return finish(np.asarray(rgb, np.float32) + (n - 0.5) * 2 * amp)


def stripes(h: int, w: int, colours, rng, lo: int = 6, hi: int = 18) -> np.ndarray:
    """Vertical stripes cycling through ``colours``, each ``lo``..``hi`` texels wide."""
    img = np.empty((h, w, 3), np.float32)
    x, i = 0, 0
    while x < w:
        step = int(rng.integers(lo, hi + 1))
        img[:, x : x + step] = colours[i % len(colours)]
        x, i = x + step, i + 1
    return img


def checker(h: int, w: int, c1, c2, cell: int) -> np.ndarray:
    """A checkerboard of ``cell``-texel squares in two colours."""
    yy, xx = np.mgrid[0:h, 0:w]
    m = ((yy // cell + xx // cell) % 2).astype(bool)
    return np.where(m[..., None], np.asarray(c1, np.float32), np.asarray(c2, np.float32))


def blotches(h: int, w: int, bg, fg, rng, cell: int, thresh: float) -> np.ndarray:
    """``fg`` blotches (value noise above ``thresh``) on ``bg``."""
    m = value_noise(h, w, rng, cell) > thresh
    return np.where(m[..., None], np.asarray(fg, np.float32), np.asarray(bg, np.float32))


def print_label(img: np.ndarray, rng, words: list[str], ink, accent, box=None) -> np.ndarray:
    """Print label-like blocks on ``img`` (in place): a logo disc, words and lines of 'small print'."""
    out = np.ascontiguousarray(img, dtype=np.uint8)
    h, w = out.shape[:2]
    x0, y0, x1, y1 = box if box is not None else (0, 0, w, h)
    bw, bh = x1 - x0, y1 - y0
    cv2.circle(out, (x0 + bw // 2, y0 + bh // 4), max(4, min(bw, bh) // 6), accent, -1, cv2.LINE_AA)
    cv2.circle(out, (x0 + bw // 2, y0 + bh // 4), max(2, min(bw, bh) // 12), ink, 2, cv2.LINE_AA)
    y = y0 + bh // 2
    for word in words:
        scale = 0.35 + 0.25 * rng.random()
        (tw, th), _ = cv2.getTextSize(word, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        cv2.putText(out, word, (x0 + max(2, (bw - tw) // 2), y), cv2.FONT_HERSHEY_SIMPLEX, scale, ink, 1, cv2.LINE_AA)
        y += th + 6
    while y < y1 - 6:  # small print: short dark bars
        x = x0 + 4
        while x < x1 - 8:
            ln = int(rng.integers(3, 10))
            cv2.rectangle(out, (x, y), (min(x + ln, x1 - 4), y + 1), ink, -1)
            x += ln + int(rng.integers(2, 5))
        y += 5
    return out.astype(np.float32)


def zigzag(img: np.ndarray, colour, period: int, amp: int, thick: int) -> np.ndarray:
    """A copy of ``img`` with a horizontal zigzag line across its middle."""
    out = np.ascontiguousarray(img, dtype=np.uint8)
    h, w = out.shape[:2]
    pts = np.array([[x, h // 2 + (amp if (x // period) % 2 else -amp)] for x in range(0, w + period, period)])
    cv2.polylines(out, [pts.astype(np.int32)], False, colour, thick, cv2.LINE_AA)
    return out.astype(np.float32)


def meridians(h: int, w: int, base, line, rng) -> np.ndarray:
    """A ball's equirectangular texture: mottled ``base`` with meridians, the equator and two seams."""
    img = blotches(h, w, base, tuple(int(c * 0.9) for c in base), rng, 6, 0.6)
    out = np.ascontiguousarray(img, dtype=np.uint8)
    for k in range(4):
        x = int((k + 0.5) * w / 4)
        cv2.line(out, (x, 0), (x, h), line, 2, cv2.LINE_AA)
    cv2.line(out, (0, h // 2), (w, h // 2), line, 2, cv2.LINE_AA)
    xs = np.arange(w)
    for off in (0.0, 0.5):
        ys = h / 2 + 0.32 * h * np.sin(2 * np.pi * (xs / w * 2 + off))
        cv2.polylines(out, [np.stack([xs, ys], 1).astype(np.int32)], False, line, 2, cv2.LINE_AA)
    return out.astype(np.float32)
