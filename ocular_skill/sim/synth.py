"""The built-in synthetic session: a person in a room teaching a Kinect-like camera K hand-held objects, then
showing them again, an empty hand and an object it never learned, with ground truth on every frame.

Everything is rendered here with :mod:`ocular_skill.sim.render` (analytic ray casting, numpy only), lazily
and deterministically: the same ``seed`` gives identical arrays, frame by frame, in any order.

Scene
- Camera: 640x480, fx = fy = 525, cx = 319.5, cy = 239.5 (Kinect v1), 1.2 m above the floor.
- Room (rendered once per intrinsics and reused): back wall at 4 m with a poster, side walls, floor, ceiling,
  a bookshelf, a table with a monitor and a cabinet, 2.6-4 m away, textured.
- Person: torso joint ~1.5 m in front of the camera, body as primitives (ellipsoids for shoulders, trunk and
  pelvis, sphere head, capsule neck/limbs) in depth and colour, swaying slightly. The holding arm follows
  smooth (minimum jerk) transitions between three poses solved by two-link IK: ``low`` (hanging at the side),
  ``near`` (hand at chest height in front of the torso, hand-torso distance ~0.28 m) and ``far`` (stretched
  towards the camera, ~0.6 m). The other arm hangs. For speed the parts that only sway (trunk, legs, free
  arm) are ray-cast once per session and composited shifted by the sway (a few cm at 1.5 m: an image shift
  plus a depth offset, right within ~1 px); the head, the holding arm and the object are cast every frame.
- Skeleton (30 Hz or ``fps``): the canonical :data:`~ocular_skill.types.JOINTS` with ~3 mm white jitter and,
  every ~4 s on average, a single-frame glitch of 12-30 cm on the holding hand (confidence stays 1, as real
  trackers are confidently wrong). Knees have confidence 0.5, the out-of-view feet 0. The first second is
  untracked (skeleton None), as a tracker needs time to lock on.
- Held objects (see :data:`OBJECT_CATALOGUE`): boxes, cylinders and spheres 8-20 cm with procedural textures
  (plain, stripes, checkers, blotches, printed labels), turning about the vertical axis while shown (40 deg/s
  while learning, 20 deg/s otherwise), centred ~1 cm above the hand joint so their visible front is 3-6 cm in
  front of it. An object is swapped while the hand is down at the side.
- Depth like a Kinect: noise sigma = 1.4 mm * z^2 (z in metres), quantised to 1 mm, holes (0) along depth
  discontinuities (ragged, with a 3-pixel shadow left of near edges) and ~0.2 % random dropouts.

Timeline (defaults: 3 objects, 5 views; ``intervals`` lists it, contiguous from 0 to ``duration``)
1. 1.0 s untracked, arm down: Truth(None, "none").
2. Per object, in ``object_names`` order: bring it up (0.6 s, "none"), 1.0 s near the body ("recognise",
   not learned yet), stretch (0.8 s, "none"), hold stretched ``views * view_interval + 2`` s ("learn"), back
   (0.8 s, "none"), 1.5 s near the body ("recognise"), lower (0.6 s, "none"), 0.4 s hand down empty.
3. Each object again, in a different order and from a different starting rotation: up, 3.5 s near the body
   ("recognise"), down, 0.4 s empty.
4. Empty hand near the body, 3.5 s: Truth(None, "recognise").
5. :data:`UNKNOWN_OBJECT` ("unknown_object", a mug never in ``object_names``) near the body, 3.5 s:
   Truth("unknown_object", "recognise"); a correct system answers :data:`~ocular_skill.types.UNKNOWN`.
6. Arm down, 1.0 s: "none".

Truth semantics: ``gesture`` is the gesture the person *holds* ("learn" stretched, "recognise" near the body);
the arm moving between poses and the hand hanging at the side are "none" (score no gesture there). ``object``
is what is in the hand (None = empty). Before an object's learn interval ends a correct recogniser can only
say unknown: :meth:`SessionScript.learned_by` tells which objects are learned by a time.
"""

from __future__ import annotations

import bisect
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import Literal, NamedTuple

import cv2
import numpy as np

from ocular_skill.replay.session import GestureTruth, SessionFrame, Truth
from ocular_skill.sim.render import Canvas
from ocular_skill.sim.shading import Texture
from ocular_skill.sim.shapes import (
    LABEL_BACKGROUND,
    LABEL_OBJECT,
    LABEL_PERSON,
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    Plane,
    Primitive,
    Sphere,
)
from ocular_skill.types import JOINTS, CameraIntrinsics, RGBDFrame, Skeleton

__all__ = [
    "KINECT",
    "LABEL_BACKGROUND",
    "LABEL_OBJECT",
    "LABEL_PERSON",
    "OBJECT_CATALOGUE",
    "UNKNOWN_OBJECT",
    "Interval",
    "RenderedFrame",
    "SessionScript",
    "generate_session",
]

KINECT = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
"""Kinect v1 colour/registered-depth intrinsics, the session's default camera."""

UNKNOWN_OBJECT = "unknown_object"
"""Truth name of the object shown at the end that is never learned."""

# --- timeline (seconds) and motion -------------------------------------------------------------------------
UNTRACKED = 1.0  # skeleton None at the start
SWAP = 0.6  # hand between down at the side and near the body
DOWN = 0.4  # hand down, empty, while objects are swapped
TRANSITION = 0.8  # near the body <-> stretched
IDLE_BEFORE_LEARN = 1.0  # near the body before stretching
AFTER_LEARN = 1.5  # near the body after learning
RECOGNISE = 3.5  # each later recognise stretch (objects, empty hand, unknown object)
LEARN_MARGIN = 2.0  # learn hold = views * view_interval + this
END = 1.0
YAW_RATE_LEARN = np.radians(40.0)
YAW_RATE = np.radians(20.0)
GLITCH_PERIOD = 4.0  # mean seconds between hand glitches
JITTER = 0.003  # metres, per-joint white noise
DEPTH_NOISE = 0.0014  # sigma = this * z^2
EDGE_JUMP = 0.05  # metres; depth steps larger than this leave holes
DROPOUT = 0.002  # share of random dropouts
COLOUR_NOISE = 2.0  # sigma of colour sensor noise, 0..255

SKIN = (222, 170, 138)
SHIRT = (46, 94, 122)
TROUSERS = (44, 48, 68)
HAIR = (62, 42, 30)

UPPER_ARM = 0.30
FOREARM = 0.26  # elbow -> wrist
HAND = 0.08  # wrist -> hand joint

# hand target relative to the torso joint and elbow pole (x mirrored per side: +1 = person's left = camera +x)
_POSES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "low": ((0.23, 0.28, -0.06), (0.3, 0.0, 1.0)),
    "near": ((0.08, -0.08, -0.26), (0.6, 1.0, 0.2)),
    "far": ((0.14, -0.12, -0.57), (0.5, 1.0, 0.0)),
}
_SHOULDER = (0.18, -0.27, 0.0)
_HIP = (0.10, 0.22, 0.0)


class Interval(NamedTuple):
    """One stretch of the script: [start, end) seconds, the gesture held and the object in the hand."""

    start: float
    end: float
    gesture: GestureTruth
    object: str | None


@dataclass
class RenderedFrame:
    """One rendered frame with its label image (0 background, 1 person, 2 held object) for evaluations."""

    frame: SessionFrame
    labels: np.ndarray


# --- procedural textures ------------------------------------------------------------------------------------
TEXEL = 0.001  # metres per texel of object textures


def _px(m: float) -> int:
    return max(8, round(m / TEXEL))


def _noise(h: int, w: int, rng: np.random.Generator, cell: int) -> np.ndarray:
    """Smooth value noise in ~[0, 1], features ~``cell`` texels."""
    gh, gw = h // cell + 3, w // cell + 3
    grid = rng.random((gh, gw)).astype(np.float32)
    return cv2.resize(grid, (gw * cell, gh * cell), interpolation=cv2.INTER_CUBIC)[:h, :w]


def _finish(img: np.ndarray) -> Texture:
    img = np.clip(img, 0, 255).astype(np.uint8)
    return Texture(cv2.GaussianBlur(img, (3, 3), 0.7))


def _plain(h: int, w: int, rgb, rng, amp: float = 5.0) -> Texture:
    n = _noise(h, w, rng, 24)[..., None]
    return _finish(np.asarray(rgb, np.float32) + (n - 0.5) * 2 * amp)


def _stripes(h: int, w: int, colours, rng, lo: int = 6, hi: int = 18) -> np.ndarray:
    img = np.empty((h, w, 3), np.float32)
    x, i = 0, 0
    while x < w:
        step = int(rng.integers(lo, hi + 1))
        img[:, x : x + step] = colours[i % len(colours)]
        x, i = x + step, i + 1
    return img


def _checker(h: int, w: int, c1, c2, cell: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    m = ((yy // cell + xx // cell) % 2).astype(bool)
    return np.where(m[..., None], np.asarray(c1, np.float32), np.asarray(c2, np.float32))


def _blotches(h: int, w: int, bg, fg, rng, cell: int, thresh: float) -> np.ndarray:
    m = _noise(h, w, rng, cell) > thresh
    return np.where(m[..., None], np.asarray(fg, np.float32), np.asarray(bg, np.float32))


def _label(img: np.ndarray, rng, words: list[str], ink, accent, box=None) -> np.ndarray:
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


def _zigzag(img: np.ndarray, colour, period: int, amp: int, thick: int) -> np.ndarray:
    out = np.ascontiguousarray(img, dtype=np.uint8)
    h, w = out.shape[:2]
    pts = np.array([[x, h // 2 + (amp if (x // period) % 2 else -amp)] for x in range(0, w + period, period)])
    cv2.polylines(out, [pts.astype(np.int32)], False, colour, thick, cv2.LINE_AA)
    return out.astype(np.float32)


def _meridians(h: int, w: int, base, line, rng) -> np.ndarray:
    img = _blotches(h, w, base, tuple(int(c * 0.9) for c in base), rng, 6, 0.6)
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
        return [(_px(h), _px(d))] * 2 + [(_px(d), _px(w))] * 2 + [(_px(h), _px(w))] * 2


def _box_faces(spec: ObjectSpec, front, back, side, top) -> tuple[Texture, ...]:
    (hs, ws), (ht, wt), (hf, wf) = spec.face_px()[0], spec.face_px()[2], spec.face_px()[4]
    return (side(hs, ws), side(hs, ws), top(ht, wt), top(ht, wt), back(hf, wf), front(hf, wf))


def _make_red_box(spec, rng):
    red, dark = (188, 32, 28), (150, 26, 22)
    return _box_faces(
        spec,
        lambda h, w: _plain(h, w, red, rng),
        lambda h, w: _plain(h, w, red, rng),
        lambda h, w: _plain(h, w, red, rng),
        lambda h, w: _plain(h, w, dark, rng),
    )


def _make_striped_can(spec, rng):
    h, w = _px(spec.size[1]), _px(np.pi * spec.size[0])
    img = _stripes(h, w, [(240, 240, 232), (232, 118, 24), (30, 52, 122), (238, 198, 40)], rng)
    img = _label(img, rng, ["ZEST"], (20, 20, 30), (250, 250, 250), (w // 2, h // 5, w // 2 + w // 3, 4 * h // 5))
    return (_finish(img),)


def _make_blue_ball(spec, rng):
    r = spec.size[0] / 2
    return (_finish(_blotches(_px(np.pi * r), _px(2 * np.pi * r), (30, 70, 190), (236, 236, 240), rng, 14, 0.62)),)


def _make_cereal_box(spec, rng):
    yellow = (244, 200, 42)

    def front(h, w):
        img = np.full((h, w, 3), yellow, np.float32)
        return _finish(_label(img, rng, ["CRUNCH", "O's"], (150, 20, 20), (220, 40, 30)))

    def back(h, w):
        img = np.full((h, w, 3), (250, 246, 232), np.float32)
        img = _label(img, rng, ["FACTS"], (30, 30, 30), (40, 120, 200))
        return _finish(img)

    def side(h, w):
        img = _stripes(h, w, [yellow, (232, 170, 30)], rng, 4, 9)
        return _finish(_label(img, rng, ["net"], (120, 20, 20), (220, 40, 30)))

    return _box_faces(spec, front, back, side, lambda h, w: _plain(h, w, yellow, rng))


def _make_checker_cube(spec, rng):
    def face(h, w):
        return _finish(_checker(h, w, (26, 26, 26), (240, 212, 32), 15))

    def front(h, w):
        img = np.ascontiguousarray(_checker(h, w, (26, 26, 26), (240, 212, 32), 15), dtype=np.uint8)
        cv2.line(img, (10, 10), (w - 10, h - 10), (210, 30, 30), 6)
        cv2.line(img, (w - 10, 10), (10, h - 10), (210, 30, 30), 6)
        return _finish(img.astype(np.float32))

    return _box_faces(spec, front, face, face, face)


def _make_green_can(spec, rng):
    h, w = _px(spec.size[1]), _px(np.pi * spec.size[0])
    img = _blotches(h, w, (40, 140, 62), (22, 96, 40), rng, 10, 0.55)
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
    return (_finish(out.astype(np.float32)),)


def _make_orange_ball(spec, rng):
    r = spec.size[0] / 2
    h, w = _px(np.pi * r), _px(2 * np.pi * r)
    out = np.ascontiguousarray(_meridians(h, w, (228, 112, 32), (30, 22, 18), rng), dtype=np.uint8)
    # a printed maker's mark on one side, as on real balls (and so turning it shows)
    x0 = w // 8
    cv2.rectangle(out, (x0, h // 2 - 26), (x0 + w // 6, h // 2 - 6), (245, 240, 230), -1)
    cv2.putText(out, "PRO", (x0 + 4, h // 2 - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (30, 22, 18), 1, cv2.LINE_AA)
    return (_finish(out.astype(np.float32)),)


def _make_noisy_book(spec, rng):
    purple = (96, 50, 130)

    def cover(h, w):
        img = _blotches(h, w, purple, (160, 110, 190), rng, 9, 0.55)
        return _finish(_label(img, rng, ["NOISE"], (250, 240, 200), (240, 180, 40)))

    def pages(h, w):
        img = np.full((h, w, 3), (236, 230, 210), np.float32)
        img[::3] = (200, 194, 176)
        return _finish(img)

    return _box_faces(spec, cover, cover, pages, pages)


def _make_unknown(spec, rng):
    h, w = _px(spec.size[1]), _px(np.pi * spec.size[0])
    img = _checker(h, w, (210, 40, 160), (40, 200, 210), 12)
    return (_finish(_zigzag(img, (250, 250, 250), 14, h // 4, 4)),)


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
def _textures(name: str) -> tuple[Texture, ...]:
    """An object's textures: fixed per name (not per seed), so an object looks the same in every session."""
    spec = _SPECS[name]
    return spec.make(spec, np.random.default_rng(zlib.crc32(name.encode())))


def _object_primitive(name: str, centre: np.ndarray, yaw: float) -> Primitive:
    spec, tex = _SPECS[name], _textures(name)
    c = tuple(float(v) for v in centre)
    if spec.shape == "box":
        return Box(c, tuple(s / 2 for s in spec.size), tex, yaw=yaw, label=LABEL_OBJECT)
    if spec.shape == "cylinder":
        r, hh = spec.size[0] / 2, spec.size[1] / 2
        return Cylinder(c, r, hh, tex[0], caps=(186, 186, 190), yaw=yaw, label=LABEL_OBJECT)
    return Sphere(c, spec.size[0] / 2, tex[0], yaw=yaw, label=LABEL_OBJECT)


def _object_centre(name: str, hand: np.ndarray) -> np.ndarray:
    """Where the held object's centre is: ~1 cm above the hand joint, its flattest front 3 cm before it."""
    return hand + np.array([0.0, -0.01, _SPECS[name].min_half_width - 0.03])


# --- the room -----------------------------------------------------------------------------------------------
@lru_cache(maxsize=4)
def _room(k: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Background colour, clean depth and its static edge-hole band, rendered once per intrinsics."""
    rng = np.random.default_rng(20140)

    def paint(rgb, amp=10.0, size=256, cell=40):
        n = _noise(size, size, rng, cell)[..., None]
        return _finish(np.asarray(rgb, np.float32) + (n - 0.5) * 2 * amp)

    def wood(h=128, w=256):
        base = _stripes(h, w, [(150, 104, 64), (138, 94, 56), (160, 114, 72)], rng, 3, 12)
        return _finish(base + (_noise(h, w, rng, 8)[..., None] - 0.5) * 20)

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
    screen = _label(screen, rng, ["mail"], (230, 230, 230), (200, 200, 60), (8, 8, 88, 56))
    poster = np.full((160, 120, 3), (236, 232, 220), np.float32)
    poster = _label(poster, rng, ["OCULAR", "2014"], (30, 40, 90), (200, 60, 40))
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
        Box((-1.05, 0.35, 3.3), (0.4, 0.85, 0.2), (wood(),) * 5 + (_finish(books),), label=LABEL_BACKGROUND),
        Box((0.85, 0.825, 3.0), (0.6, 0.375, 0.35), (wood(),), label=LABEL_BACKGROUND),
        Box((0.75, 0.28, 3.15), (0.24, 0.16, 0.03), ((30, 30, 32),) * 5 + (_finish(screen),), label=LABEL_BACKGROUND),
        Box((1.65, 0.55, 3.7), (0.3, 0.65, 0.25), ((214, 214, 208),) * 5 + (_finish(cabinet),), label=LABEL_BACKGROUND),
        Box((0.1, -0.45, 3.985), (0.3, 0.4, 0.01), ((236, 232, 220),) * 5 + (_finish(poster),), label=LABEL_BACKGROUND),
    ]
    canvas = Canvas(k)
    canvas.draw(prims)
    depth = canvas.depth
    depth[~np.isfinite(depth)] = 0.0
    return canvas.color, depth, _edge_band(depth)


def _edge_band(depth: np.ndarray) -> np.ndarray:
    """Pixels a Kinect loses at depth discontinuities: both sides of a jump, plus a shadow left of near edges."""
    band = np.zeros(depth.shape, bool)
    gx = depth[:, 1:] - depth[:, :-1]
    jump = np.abs(gx) > EDGE_JUMP
    band[:, 1:] |= jump
    band[:, :-1] |= jump
    shadow = gx < -EDGE_JUMP  # far on the left, near on the right: the projector's shadow falls left
    for s in (1, 2):
        band[:, : -1 - s] |= shadow[:, s:]
    gy = np.abs(depth[1:] - depth[:-1]) > EDGE_JUMP
    band[1:] |= gy
    band[:-1] |= gy
    return band


# --- the person ---------------------------------------------------------------------------------------------
@lru_cache(maxsize=1)
def _head_texture() -> Texture:
    h, w = 64, 128
    img = np.full((h, w, 3), SKIN, np.uint8)
    img[: int(0.36 * h)] = HAIR
    img[:, : int(0.22 * w)] = HAIR
    img[:, int(0.78 * w) :] = HAIR
    for u in (0.45, 0.55):
        cv2.ellipse(img, (int(u * w), int(0.47 * h)), (2, 1), 0, 0, 360, (40, 30, 30), -1)
    cv2.line(img, (int(0.47 * w), int(0.6 * h)), (int(0.53 * w), int(0.6 * h)), (160, 80, 80), 1)
    return Texture(img)


def _two_link(shoulder, hand, pole) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Elbow, wrist and (reachable) hand of an arm from the shoulder to a hand target, elbow towards ``pole``."""
    l1, l2 = UPPER_ARM, FOREARM + HAND
    v = hand - shoulder
    d = float(np.linalg.norm(v))
    d_ok = float(np.clip(d, abs(l1 - l2) + 1e-3, l1 + l2 - 1e-3))
    u = v / max(d, 1e-9)
    hand = shoulder + u * d_ok
    a = (l1 * l1 - l2 * l2 + d_ok * d_ok) / (2 * d_ok)
    b = np.sqrt(max(l1 * l1 - a * a, 0.0))
    p = pole - (pole @ u) * u
    p = p / max(float(np.linalg.norm(p)), 1e-9)
    elbow = shoulder + a * u + b * p
    wrist = elbow + (hand - elbow) * (FOREARM / l2)
    return elbow, wrist, hand


TORSO_REF = (0.05, 0.10, 1.50)  # the torso joint's mean position; the body sways around it
_OTHER_HAND = (0.23, 0.28, -0.05)  # the free arm hangs: hand relative to the torso (x mirrored)


@lru_cache(maxsize=2)
def _ref_joints(hand: str) -> dict[str, np.ndarray]:
    """Joints of the body at :data:`TORSO_REF` except the holding arm's elbow, wrist and hand."""
    torso = np.array(TORSO_REF)
    j = {"torso": torso, "neck": torso + np.array([0.0, -0.30, 0.0]), "head": torso + np.array([0.0, -0.50, 0.01])}
    for name, sx in (("left", 1.0), ("right", -1.0)):
        j[f"{name}_shoulder"] = torso + np.array([sx * _SHOULDER[0], _SHOULDER[1], _SHOULDER[2]])
        hip = torso + np.array([sx * _HIP[0], _HIP[1], _HIP[2]])
        j[f"{name}_hip"], j[f"{name}_knee"], j[f"{name}_foot"] = hip, hip + (0.0, 0.45, 0.0), hip + (0.0, 0.88, 0.04)
    other, sx = ("right", -1.0) if hand == "left" else ("left", 1.0)
    target = torso + np.array([sx * _OTHER_HAND[0], _OTHER_HAND[1], _OTHER_HAND[2]])
    j[f"{other}_elbow"], j[f"{other}_wrist"], j[f"{other}_hand"] = _two_link(
        j[f"{other}_shoulder"], target, np.array([sx * 0.3, 0.0, 1.0])
    )
    return j


def _arm(j: dict[str, np.ndarray], side: str, holding: bool) -> list[Primitive]:
    hand, wrist = j[f"{side}_hand"], j[f"{side}_wrist"]
    tip = hand if holding else hand + 0.3 * (hand - wrist)  # fingers close around a held object
    return [
        Capsule(j[f"{side}_shoulder"], j[f"{side}_elbow"], 0.045, SHIRT),
        Capsule(j[f"{side}_elbow"], wrist, 0.035, SKIN),
        Capsule(wrist, tip, 0.026, SKIN),
    ]


def _static_body(j: dict[str, np.ndarray], hand: str) -> list[Primitive]:
    """Primitives of the body that only sway with the torso: trunk, neck, legs and the free arm."""
    t, ls, rs = j["torso"], j["left_shoulder"], j["right_shoulder"]
    lh, rh = j["left_hip"], j["right_hip"]
    prims: list[Primitive] = [
        Capsule(j["neck"], j["head"] + np.array([0.0, 0.06, 0.0]), 0.05, SKIN),  # ends inside the head
        Ellipsoid((ls + rs) / 2 + np.array([0.0, 0.01, 0.0]), (0.23, 0.065, 0.075), SHIRT),  # shoulder girdle
        Ellipsoid(t + np.array([0.0, -0.04, 0.02]), (0.16, 0.27, 0.10), SHIRT),  # chest and belly
        Ellipsoid((lh + rh) / 2, (0.185, 0.10, 0.10), TROUSERS),  # pelvis
    ]
    for side in ("left", "right"):
        prims += [
            Capsule(j[f"{side}_hip"], j[f"{side}_knee"], 0.075, TROUSERS),
            Capsule(j[f"{side}_knee"], j[f"{side}_foot"], 0.055, TROUSERS),
        ]
    return prims + _arm(j, "right" if hand == "left" else "left", holding=False)


@dataclass(frozen=True)
class _Layer:
    """The static body pre-rendered at :data:`TORSO_REF`: a block at (v0, u0) with colour, depth and mask."""

    v0: int
    u0: int
    color: np.ndarray
    depth: np.ndarray
    mask: np.ndarray


@lru_cache(maxsize=4)
def _body_layer(k: CameraIntrinsics, hand: str) -> _Layer:
    canvas = Canvas(k)
    canvas.draw(_static_body(_ref_joints(hand), hand))
    mask = np.isfinite(canvas.depth)
    rows, cols = np.nonzero(mask)
    v0, v1, u0, u1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    block = (slice(v0, v1), slice(u0, u1))
    return _Layer(int(v0), int(u0), canvas.color[block].copy(), canvas.depth[block].copy(), mask[block].copy())


def _paste_layer(canvas: Canvas, layer: _Layer, offset: np.ndarray) -> tuple[int, int, int, int] | None:
    """Composite the static body swayed by ``offset`` (metres): an image shift plus a depth offset, which
    is what a sway of a few centimetres at 1.5 m amounts to (within ~1 px). Returns the block written."""
    k = canvas.k
    du = round(k.fx * float(offset[0]) / TORSO_REF[2])
    dv = round(k.fy * float(offset[1]) / TORSO_REF[2])
    h, w = layer.mask.shape
    v0, u0 = layer.v0 + dv, layer.u0 + du
    sv0, su0 = max(0, -v0), max(0, -u0)
    sv1, su1 = min(h, k.height - v0), min(w, k.width - u0)
    if sv0 >= sv1 or su0 >= su1:
        return None
    dst = (slice(v0 + sv0, v0 + sv1), slice(u0 + su0, u0 + su1))
    src = (slice(sv0, sv1), slice(su0, su1))
    mask = layer.mask[src]
    np.copyto(canvas.color[dst], layer.color[src], where=mask[..., None])
    np.copyto(canvas.depth[dst], layer.depth[src] + np.float32(offset[2]), where=mask)
    np.copyto(canvas.labels[dst], LABEL_PERSON, where=mask)
    return v0 + sv0, v0 + sv1, u0 + su0, u0 + su1


def _moving_body(j: dict[str, np.ndarray], hand: str, holding: bool) -> list[Primitive]:
    """Primitives rendered exactly every frame: the head and the holding arm."""
    return [Sphere(j["head"], 0.095, _head_texture(), label=LABEL_PERSON), *_arm(j, hand, holding)]


def _min_jerk(a: float) -> float:
    a = min(max(a, 0.0), 1.0)
    return a * a * a * (10 - 15 * a + 6 * a * a)


@dataclass(frozen=True)
class _Segment:
    start: float
    end: float
    gesture: GestureTruth
    object: str | None
    pose_from: str
    pose_to: str
    yaw0: float
    yaw_rate: float
    tracked: bool = True


@dataclass
class _State:
    joints: dict[str, np.ndarray]
    segment: _Segment
    yaw: float
    object_centre: np.ndarray | None
    sway: np.ndarray  # torso offset from TORSO_REF


_CONFIDENCE = {name: 1.0 for name in JOINTS} | {"left_knee": 0.5, "right_knee": 0.5}
_CONFIDENCE |= {"left_foot": 0.0, "right_foot": 0.0}  # out of view


class SessionScript:
    """A generated session: its timeline, truth and lazily rendered frames (see the module docstring).

    Use :func:`generate_session` to make one. ``frames()`` renders on demand; ``frame(i)`` / ``render(i)``
    render any single frame (identical to the i-th of ``frames()``); ``skeleton(i)`` and ``truth(i)`` cost no
    rendering.
    """

    def __init__(
        self,
        objects: int,
        views: int,
        seed: int,
        fps: float,
        view_interval: float,
        hand: Literal["right", "left"],
        intrinsics: CameraIntrinsics,
    ) -> None:
        if not 1 <= objects <= len(_CATALOGUE):
            raise ValueError(f"generate_session: objects must be 1..{len(_CATALOGUE)}, got {objects}")
        if views < 1:
            raise ValueError(f"generate_session: views must be >= 1, got {views}")
        if not fps > 0:
            raise ValueError(f"generate_session: fps must be > 0, got {fps}")
        if not view_interval > 0:
            raise ValueError(f"generate_session: view_interval must be > 0, got {view_interval}")
        if hand not in ("right", "left"):
            raise ValueError(f"generate_session: hand must be 'right' or 'left', got {hand!r}")
        self.seed, self.fps, self.views, self.view_interval = int(seed), float(fps), int(views), float(view_interval)
        self.hand = hand
        self.intrinsics = intrinsics
        self.object_names: tuple[str, ...] = OBJECT_CATALOGUE[:objects]
        self.unknown_object = UNKNOWN_OBJECT
        rng = np.random.default_rng([self.seed, 1])
        self._sway_phase = rng.uniform(0, 2 * np.pi, 8)
        self._segments = self._build_timeline(rng)
        self._intervals: tuple[Interval, ...] | None = None
        self._starts = [s.start for s in self._segments]
        self.duration: float = self._segments[-1].end
        self.n_frames: int = int(np.floor(self.duration * self.fps + 1e-9))
        self._side = 1.0 if hand == "left" else -1.0
        self._glitches = self._pick_glitches(rng)
        self._fields: dict[str, np.ndarray] | None = None
        self._bank: tuple[list[np.ndarray], list[np.ndarray]] | None = None

    # --- timeline ---
    def _build_timeline(self, rng: np.random.Generator) -> list[_Segment]:
        segs: list[_Segment] = []
        yaw = 0.0

        def add(dur, gesture, obj, pose_from, pose_to, rate=YAW_RATE, tracked=True):
            nonlocal yaw
            start = segs[-1].end if segs else 0.0
            segs.append(_Segment(start, start + dur, gesture, obj, pose_from, pose_to, yaw, rate, tracked))
            yaw += rate * dur

        def show(obj, hold, gesture_hold, start_yaw, direction, learn=False):
            nonlocal yaw
            yaw = start_yaw
            add(SWAP, "none", obj, "low", "near", direction * YAW_RATE)
            if learn:
                add(IDLE_BEFORE_LEARN, "recognise", obj, "near", "near", direction * YAW_RATE)
                add(TRANSITION, "none", obj, "near", "far", direction * YAW_RATE)
                hold_learn = self.views * self.view_interval + LEARN_MARGIN
                add(hold_learn, "learn", obj, "far", "far", direction * YAW_RATE_LEARN)
                add(TRANSITION, "none", obj, "far", "near", direction * YAW_RATE)
            add(hold, gesture_hold, obj, "near", "near", direction * YAW_RATE)
            add(SWAP, "none", obj, "near", "low", direction * YAW_RATE)
            add(DOWN, "none", None, "low", "low")

        add(UNTRACKED, "none", None, "low", "low", tracked=False)
        start_yaws = {}
        for name in self.object_names:
            start_yaws[name] = rng.uniform(0, 2 * np.pi)
            show(name, AFTER_LEARN, "recognise", start_yaws[name], rng.choice([-1.0, 1.0]), learn=True)
        order = list(self.object_names)
        if len(order) > 1:
            while order == list(self.object_names):
                order = [order[i] for i in rng.permutation(len(order))]
        for name in order:
            turned = start_yaws[name] + rng.uniform(0.5, 1.5) * np.pi  # a different starting rotation
            show(name, RECOGNISE, "recognise", turned, rng.choice([-1.0, 1.0]))
        show(None, RECOGNISE, "recognise", 0.0, 1.0)
        show(UNKNOWN_OBJECT, RECOGNISE, "recognise", rng.uniform(0, 2 * np.pi), 1.0)
        segs.pop()  # the final empty "down" is replaced by the closing stretch
        add(END, "none", None, "low", "low")
        return segs

    @property
    def intervals(self) -> list[Interval]:
        """The timeline as contiguous (start, end, gesture, object) stretches, equal neighbours merged."""
        if self._intervals is None:
            out: list[Interval] = []
            for s in self._segments:
                if out and out[-1].gesture == s.gesture and out[-1].object == s.object:
                    out[-1] = out[-1]._replace(end=s.end)
                else:
                    out.append(Interval(s.start, s.end, s.gesture, s.object))
            self._intervals = tuple(out)
        return list(self._intervals)

    def _segment(self, t: float) -> _Segment:
        i = bisect.bisect_right(self._starts, t) - 1
        return self._segments[min(max(i, 0), len(self._segments) - 1)]

    def learned_by(self, t: float) -> tuple[str, ...]:
        """Objects whose learn interval has ended by time ``t`` (what a correct recogniser can name then)."""
        return tuple(iv.object for iv in self.intervals if iv.gesture == "learn" and iv.end <= t and iv.object)

    def time(self, index: int) -> float:
        """Stamp of frame ``index`` (seconds from the session start)."""
        return index / self.fps

    def truth(self, index: int) -> Truth:
        """Ground truth of frame ``index``."""
        s = self._segment(self.time(self._check(index)))
        return Truth(s.object, s.gesture) if s.tracked else Truth(None, "none")

    def _check(self, index: int) -> int:
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame index {index} outside 0..{self.n_frames - 1}")
        return int(index)

    # --- motion ---
    def _state(self, t: float) -> _State:
        seg = self._segment(t)
        ph = self._sway_phase
        side = self._side
        offset = np.array(
            [
                0.015 * np.sin(2 * np.pi * 0.21 * t + ph[0]),
                0.004 * np.sin(2 * np.pi * 0.37 * t + ph[1]),
                0.012 * np.sin(2 * np.pi * 0.13 * t + ph[2]),
            ]
        )
        j = {name: xyz + offset for name, xyz in _ref_joints(self.hand).items()}
        j["head"] = j["head"] + np.array([0.006 * np.sin(2 * np.pi * 0.29 * t + ph[3]), 0.0, 0.0])
        s = _min_jerk((t - seg.start) / max(seg.end - seg.start, 1e-9))
        (h0, p0), (h1, p1) = _POSES[seg.pose_from], _POSES[seg.pose_to]
        mirror = np.array([side, 1.0, 1.0])
        target = (np.asarray(h0) * (1 - s) + np.asarray(h1) * s) * mirror
        drift = 0.008 * np.sin(2 * np.pi * np.array([0.31, 0.23, 0.17]) * t + ph[4:7])
        pole = (np.asarray(p0) * (1 - s) + np.asarray(p1) * s) * mirror
        name = self.hand
        elbow, wrist, hand = _two_link(j[f"{name}_shoulder"], j["torso"] + target + drift, pole)
        j[f"{name}_elbow"], j[f"{name}_wrist"], j[f"{name}_hand"] = elbow, wrist, hand
        yaw = seg.yaw0 + seg.yaw_rate * (t - seg.start)
        centre = None if seg.object is None else _object_centre(seg.object, hand)
        return _State(j, seg, yaw, centre, offset)

    def object_pose(self, index: int) -> tuple[np.ndarray, float] | None:
        """Centre (camera frame, metres) and yaw (radians about the camera y axis) of the held object in frame
        ``index``, None when the hand is empty: ground truth for ROI and view-coverage evaluations."""
        state = self._state(self.time(self._check(index)))
        return None if state.object_centre is None else (state.object_centre, float(state.yaw))

    @property
    def holding_hand(self) -> str:
        """Joint name of the hand that holds the objects ("right_hand" by default)."""
        return f"{self.hand}_hand"

    def true_joints(self, index: int) -> dict[str, np.ndarray]:
        """Noise-free joint positions of frame ``index`` (what the body is rendered from)."""
        return self._state(self.time(self._check(index))).joints

    def _pick_glitches(self, rng: np.random.Generator) -> dict[int, np.ndarray]:
        first = int(np.ceil(UNTRACKED * self.fps))
        candidates = np.arange(first + 1, self.n_frames - 1)
        n = max(1, round(len(candidates) / (GLITCH_PERIOD * self.fps)))
        picked: list[int] = []
        for i in sorted(rng.choice(candidates, size=min(3 * n, len(candidates)), replace=False).tolist()):
            if len(picked) < n and (not picked or i - picked[-1] >= 10):
                picked.append(i)
        out = {}
        for i in picked:
            d = rng.normal(size=3)
            out[i] = d / np.linalg.norm(d) * rng.uniform(0.12, 0.30)
        return out

    @property
    def glitch_frames(self) -> tuple[int, ...]:
        """Frames whose holding-hand joint is a single-frame tracker glitch."""
        return tuple(sorted(self._glitches))

    def skeleton(self, index: int) -> Skeleton | None:
        """The tracker's output for frame ``index``: jittered joints, glitches, confidences; None untracked."""
        t = self.time(self._check(index))
        return self._skeleton(index, t, self._state(t))

    def _skeleton(self, index: int, t: float, state: _State) -> Skeleton | None:
        if not state.segment.tracked:
            return None
        rng = np.random.default_rng([self.seed, 3, index])
        jitter = rng.normal(0.0, JITTER, (len(JOINTS), 3))
        joints = {name: state.joints[name] + jitter[i] for i, name in enumerate(JOINTS)}
        if index in self._glitches:
            joints[self.holding_hand] = joints[self.holding_hand] + self._glitches[index]
        return Skeleton(joints, dict(_CONFIDENCE), stamp=t, user_id=1)

    # --- rendering ---
    def _noise_fields(self) -> dict[str, np.ndarray]:
        """Per-session sensor-noise fields, cropped at random offsets per frame (cheap, still varied)."""
        if self._fields is None:
            k, m = self.intrinsics, _MARGIN
            rng = np.random.default_rng([self.seed, 2])
            shape = (k.height + m, k.width + m)
            n = rng.normal(0.0, COLOUR_NOISE, (*shape, 3)).astype(np.float32)
            self._fields = {
                "depth": (rng.standard_normal(shape, dtype=np.float32) * DEPTH_NOISE),
                "keep_edge": rng.random(shape, dtype=np.float32) < 0.8,
                "dropout": rng.random(shape, dtype=np.float32) < DROPOUT,
                "c_pos": np.clip(np.rint(n), 0, 255).astype(np.uint8),
                "c_neg": np.clip(np.rint(-n), 0, 255).astype(np.uint8),
            }
        return self._fields

    def _sensor(self, color, depth, band, mask, rng, v0: int, u0: int) -> None:
        """Kinect-like sensor effects, in place, on an image block at (v0, u0): depth noise growing with z^2,
        1 mm quantisation, holes along ``band`` (ragged) and random dropouts; colour noise where ``mask``."""
        f = self._noise_fields()
        h, w = depth.shape
        crops = []
        for name in ("depth", "keep_edge", "dropout", "c_pos", "c_neg"):
            oy, ox = (int(v) for v in rng.integers(0, _MARGIN + 1, 2))
            crops.append(f[name][oy + v0 : oy + v0 + h, ox + u0 : ox + u0 + w])
        holes = band & crops[1]
        holes |= crops[2]
        depth += depth * depth * crops[0]
        depth *= 1000.0
        np.rint(depth, out=depth)
        depth *= 0.001
        np.copyto(depth, 0.0, where=holes)
        cv2.add(color, crops[3], dst=color, mask=mask)
        cv2.subtract(color, crops[4], dst=color, mask=mask)

    def _backgrounds(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """A few noisy versions of the room (colour, depth with holes): each frame starts from a random one,
        so the static background costs no per-frame sensor simulation."""
        if self._bank is None:
            k = self.intrinsics
            color, depth, band = _room(k)
            rng = np.random.default_rng([self.seed, 5])
            colors, depths = [], []
            for _ in range(_BANK):
                c, d = color.copy(), depth.copy()
                self._sensor(c, d, band, None, rng, 0, 0)
                colors.append(c)
                depths.append(d)
            self._bank = (colors, depths)
        return self._bank

    def render(self, index: int) -> RenderedFrame:
        """Render frame ``index`` (deterministic for the seed) with its label image."""
        k = self.intrinsics
        t = self.time(self._check(index))
        state = self._state(t)
        _, clean_depth, _ = _room(k)
        colors, depths = self._backgrounds()
        rng = np.random.default_rng([self.seed, 4, index])
        pick = int(rng.integers(0, _BANK))
        canvas = Canvas(k, colors[pick].copy(), clean_depth.copy(), np.zeros(clean_depth.shape, np.uint8))
        body = _paste_layer(canvas, _body_layer(k, self.hand), state.sway)
        prims = _moving_body(state.joints, self.hand, state.object_centre is not None)
        if state.object_centre is not None:
            prims.append(_object_primitive(state.segment.object, state.object_centre, state.yaw))
        region = _union(body, canvas.draw(prims))
        depth = depths[pick].copy()
        if region is not None:
            v0, v1, u0, u1 = region
            v0, v1, u0, u1 = max(v0 - 4, 0), min(v1 + 4, k.height), max(u0 - 4, 0), min(u1 + 4, k.width)
            block = canvas.depth[v0:v1, u0:u1]
            band = _edge_band(block)
            self._sensor(canvas.color[v0:v1, u0:u1], block, band, canvas.labels[v0:v1, u0:u1], rng, v0, u0)
            depth[v0:v1, u0:u1] = block
        rgbd = RGBDFrame(canvas.color, depth, k, t)
        truth = Truth(state.segment.object, state.segment.gesture) if state.segment.tracked else Truth(None, "none")
        frame = SessionFrame(rgbd, self._skeleton(index, t, state), truth)
        return RenderedFrame(frame, canvas.labels)

    def frame(self, index: int) -> SessionFrame:
        """Frame ``index`` as a SessionFrame (RGB-D, skeleton, truth)."""
        return self.render(index).frame

    def frames(self) -> Iterator[SessionFrame]:
        """All frames in order, rendered one at a time as they are taken."""
        for i in range(self.n_frames):
            yield self.frame(i)

    def __len__(self) -> int:
        return self.n_frames


_MARGIN = 64  # noise fields are this much larger than the image, cropped at random offsets
_BANK = 8  # noisy room versions


def _union(a: tuple[int, int, int, int] | None, b: tuple[int, int, int, int] | None):
    if a is None or b is None:
        return a if b is None else b
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def generate_session(
    objects: int = 3,
    views: int = 5,
    seed: int = 0,
    fps: float = 30.0,
    *,
    view_interval: float = 1.0,
    hand: Literal["right", "left"] = "right",
    intrinsics: CameraIntrinsics = KINECT,
) -> SessionScript:
    """The built-in synthetic session: ``objects`` catalogue objects learned with ``views`` views
    ``view_interval`` s apart, then recognised, plus an empty hand and an unknown object (module docstring).

    Cheap to call (the timeline only); frames render when taken. Same arguments give identical frames.
    """
    return SessionScript(objects, views, seed, fps, view_interval, hand, intrinsics)
