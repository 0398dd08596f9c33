"""The hand-held objects of the synthetic session: a catalogue of boxes, cylinders and spheres 8-20 cm with
procedural textures (plain, stripes, checkers, blotches, printed labels), and where one sits in the hand.

An object's textures are fixed by its name, not by the session's seed, so it looks the same in every session.
It is held centred ~1 cm above the hand joint, its visible front 3-6 cm in front of it.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Literal

import cv2
import numpy as np

from ocular_skill.sim.patterns import (
    blotches,
    checker,
    finish,
    meridians,
    plain,
    print_label,
    stripes,
    texels,
    zigzag,
)
from ocular_skill.sim.shading import Texture
from ocular_skill.sim.shapes import LABEL_OBJECT, Box, Cylinder, Primitive, Sphere

UNKNOWN_OBJECT = "unknown_object"
"""Truth name of the object shown at the end that is never learned."""


@dataclass(frozen=True)
class ObjectSpec:
    """A catalogue object: shape and size (metres) and how its textures are made.

    ``size``: box (width, height, depth); cylinder (diameter, height); sphere (diameter,).
    """

    name: str
    shape: Literal["box", "cylinder", "sphere"]
    size: tuple[float, ...]
    textured: bool
    make: Callable[[ObjectSpec, np.random.Generator], tuple[Texture, ...]]

    @property
    def min_half_width(self) -> float:
        """Smallest horizontal half-extent: how far the front is from the centre at the flattest view."""
        return min(self.size[0], self.size[2]) / 2 if self.shape == "box" else self.size[0] / 2

    def face_px(self) -> list[tuple[int, int]]:
        """(height, width) texels of each box face (+x, -x, +y, -y, +z, -z)."""
        w, h, d = self.size
        return [(texels(h), texels(d))] * 2 + [(texels(d), texels(w))] * 2 + [(texels(h), texels(w))] * 2


def _box_faces(spec: ObjectSpec, front, back, side, top) -> tuple[Texture, ...]:
    (hs, ws), (ht, wt), (hf, wf) = spec.face_px()[0], spec.face_px()[2], spec.face_px()[4]
    return (side(hs, ws), side(hs, ws), top(ht, wt), top(ht, wt), back(hf, wf), front(hf, wf))


def _make_red_box(spec, rng):
    red, dark = (188, 32, 28), (150, 26, 22)
    return _box_faces(
        spec,
        lambda h, w: plain(h, w, red, rng),
        lambda h, w: plain(h, w, red, rng),
        lambda h, w: plain(h, w, red, rng),
        lambda h, w: plain(h, w, dark, rng),
    )


def _make_striped_can(spec, rng):
    h, w = texels(spec.size[1]), texels(np.pi * spec.size[0])
    img = stripes(h, w, [(240, 240, 232), (232, 118, 24), (30, 52, 122), (238, 198, 40)], rng)
    img = print_label(img, rng, ["ZEST"], (20, 20, 30), (250, 250, 250), (w // 2, h // 5, w // 2 + w // 3, 4 * h // 5))
    return (finish(img),)


def _make_blue_ball(spec, rng):
    r = spec.size[0] / 2
    return (finish(blotches(texels(np.pi * r), texels(2 * np.pi * r), (30, 70, 190), (236, 236, 240), rng, 14, 0.62)),)


def _make_cereal_box(spec, rng):
    yellow = (244, 200, 42)

    def front(h, w):
        img = np.full((h, w, 3), yellow, np.float32)
        return finish(print_label(img, rng, ["CRUNCH", "O's"], (150, 20, 20), (220, 40, 30)))

    def back(h, w):
        img = np.full((h, w, 3), (250, 246, 232), np.float32)
        img = print_label(img, rng, ["FACTS"], (30, 30, 30), (40, 120, 200))
        return finish(img)

    def side(h, w):
        img = stripes(h, w, [yellow, (232, 170, 30)], rng, 4, 9)
        return finish(print_label(img, rng, ["net"], (120, 20, 20), (220, 40, 30)))

    return _box_faces(spec, front, back, side, lambda h, w: plain(h, w, yellow, rng))


def _make_checker_cube(spec, rng):
    def face(h, w):
        return finish(checker(h, w, (26, 26, 26), (240, 212, 32), 15))

    def front(h, w):
        img = np.ascontiguousarray(checker(h, w, (26, 26, 26), (240, 212, 32), 15), dtype=np.uint8)
        cv2.line(img, (10, 10), (w - 10, h - 10), (210, 30, 30), 6)
        cv2.line(img, (w - 10, 10), (10, h - 10), (210, 30, 30), 6)
        return finish(img.astype(np.float32))

    return _box_faces(spec, front, face, face, face)


def _make_green_can(spec, rng):
    h, w = texels(spec.size[1]), texels(np.pi * spec.size[0])
    img = blotches(h, w, (40, 140, 62), (22, 96, 40), rng, 10, 0.55)
    img[h // 3 : 2 * h // 3] = (245, 245, 245)
    out = np.ascontiguousarray(img, dtype=np.uint8)
    panel = w // 3
    words = ("FIZZ", "lime", "ZERO")
    logos = ((240, 200, 30), (220, 50, 40), (40, 80, 200))
    for i, (word, colour) in enumerate(zip(words, logos, strict=True)):
        x0 = i * panel
        cv2.circle(out, (x0 + panel // 4, h // 2), h // 12, colour, -1, cv2.LINE_AA)
        org = (x0 + panel // 2 - 6, h // 2 + 5)
        cv2.putText(out, word, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 90, 40), 1, cv2.LINE_AA)
    return (finish(out.astype(np.float32)),)


def _make_orange_ball(spec, rng):
    r = spec.size[0] / 2
    h, w = texels(np.pi * r), texels(2 * np.pi * r)
    out = np.ascontiguousarray(meridians(h, w, (228, 112, 32), (30, 22, 18), rng), dtype=np.uint8)
    # a printed maker's mark on one side, as on real balls (and so turning it shows)
    x0 = w // 8
    cv2.rectangle(out, (x0, h // 2 - 26), (x0 + w // 6, h // 2 - 6), (245, 240, 230), -1)
    cv2.putText(out, "PRO", (x0 + 4, h // 2 - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (30, 22, 18), 1, cv2.LINE_AA)
    return (finish(out.astype(np.float32)),)


def _make_noisy_book(spec, rng):
    purple = (96, 50, 130)

    def cover(h, w):
        img = blotches(h, w, purple, (160, 110, 190), rng, 9, 0.55)
        return finish(print_label(img, rng, ["NOISE"], (250, 240, 200), (240, 180, 40)))

    def pages(h, w):
        img = np.full((h, w, 3), (236, 230, 210), np.float32)
        img[::3] = (200, 194, 176)
        return finish(img)

    return _box_faces(spec, cover, cover, pages, pages)


def _make_unknown(spec, rng):
    h, w = texels(spec.size[1]), texels(np.pi * spec.size[0])
    img = checker(h, w, (210, 40, 160), (40, 200, 210), 12)
    return (finish(zigzag(img, (250, 250, 250), 14, h // 4, 4)),)


_CATALOGUE: tuple[ObjectSpec, ...] = (
    ObjectSpec("red_box", "box", (0.10, 0.16, 0.07), False, _make_red_box),
    ObjectSpec("striped_can", "cylinder", (0.068, 0.12), True, _make_striped_can),
    ObjectSpec("blue_ball", "sphere", (0.11,), True, _make_blue_ball),
    ObjectSpec("cereal_box", "box", (0.12, 0.19, 0.05), True, _make_cereal_box),
    ObjectSpec("checker_cube", "box", (0.09, 0.09, 0.09), True, _make_checker_cube),
    ObjectSpec("green_can", "cylinder", (0.08, 0.15), True, _make_green_can),
    ObjectSpec("orange_ball", "sphere", (0.095,), False, _make_orange_ball),
    ObjectSpec("noisy_book", "box", (0.14, 0.20, 0.035), True, _make_noisy_book),
)
_UNKNOWN_SPEC = ObjectSpec(UNKNOWN_OBJECT, "cylinder", (0.085, 0.10), True, _make_unknown)
_SPECS = {s.name: s for s in (*_CATALOGUE, _UNKNOWN_SPEC)}

OBJECT_CATALOGUE: tuple[str, ...] = tuple(s.name for s in _CATALOGUE)
"""Learnable objects in the order ``generate_session(objects=K)`` takes them (red_box and orange_ball are
texture-poor; the rest carry stripes, checkers, blotches or printed labels)."""


@cache
def object_textures(name: str) -> tuple[Texture, ...]:
    """An object's textures: fixed per name (not per seed), so an object looks the same in every session."""
    spec = _SPECS[name]
    return spec.make(spec, np.random.default_rng(zlib.crc32(name.encode())))


def object_primitive(name: str, centre: np.ndarray, yaw: float) -> Primitive:
    """Object ``name`` as a shape centred at ``centre`` (camera frame, metres), turned by ``yaw`` about y."""
    spec, tex = _SPECS[name], object_textures(name)
    c = tuple(float(v) for v in centre)
    if spec.shape == "box":
        return Box(c, tuple(s / 2 for s in spec.size), tex, yaw=yaw, label=LABEL_OBJECT)
    if spec.shape == "cylinder":
        r, hh = spec.size[0] / 2, spec.size[1] / 2
        return Cylinder(c, r, hh, tex[0], caps=(186, 186, 190), yaw=yaw, label=LABEL_OBJECT)
    return Sphere(c, spec.size[0] / 2, tex[0], yaw=yaw, label=LABEL_OBJECT)


def object_centre(name: str, hand: np.ndarray) -> np.ndarray:
    """Where the held object's centre is: ~1 cm above the hand joint, its flattest front 3 cm before it."""
    return hand + np.array([0.0, -0.01, _SPECS[name].min_half_width - 0.03])
