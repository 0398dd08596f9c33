"""The shapes of the synthetic renderer: textured spheres, ellipsoids, capsules, boxes, cylinders and planes,
each with a closed-form ray intersection (``hit``) and a shading of its hit points (``shade``).

Rays are ``d = ((u - cx) / fx, (v - cy) / fy, 1)`` from the camera origin, so the ray parameter of a hit *is*
its depth z. Each primitive gives ``hit(dx, dy) -> z`` over a pixel block (``dx`` one value per column, ``dy``
one per row, broadcast, ``inf`` where missed) and ``shade(x, y, z) -> RGB`` for the hit points that won the
z-buffer (:mod:`ocular_skill.sim.render`); shading is :mod:`ocular_skill.sim.shading`'s. Rotations are about the
vertical (camera y) axis only ("yaw"), which is all the session needs (the person turns the object in the hand).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from ocular_skill.sim.shading import LIGHT, Texture, as_texture, lit, lit_normals, lit_solid, unit

LABEL_BACKGROUND = 0
"""Label image value of background (room) pixels."""
LABEL_PERSON = 1
"""Label image value of the person's body."""
LABEL_OBJECT = 2
"""Label image value of the object held in the hand."""

Vec3: TypeAlias = tuple[float, float, float]
"""A camera-frame point or direction (metres): what a primitive stores."""
Point: TypeAlias = Vec3 | Sequence[float] | np.ndarray
"""What a primitive accepts for a :data:`Vec3` (any three numbers); it is stored as a :data:`Vec3`."""

_LX, _LY, _LZ = (float(v) for v in LIGHT)
_F = np.float32


def _rot_y(yaw: float) -> tuple[float, float]:
    return float(np.cos(yaw)), float(np.sin(yaw))


def _slope_range(slopes: np.ndarray, lo0: float, hi0: float, zlo: float, zhi: float) -> tuple[int, int]:
    """Index range of the evenly spaced, increasing ray ``slopes`` that can see [lo0, hi0] at depths zlo..zhi."""
    n = slopes.shape[0]
    if n < 2:
        return 0, n
    zlo = max(zlo, 1e-3)
    smin, smax = min(lo0 / zlo, lo0 / zhi), max(hi0 / zlo, hi0 / zhi)
    s0, step = float(slopes[0]), float(slopes[1] - slopes[0])
    return max(math.floor((smin - s0) / step) - 1, 0), min(math.ceil((smax - s0) / step) + 2, n)


class Primitive:
    """Base of every shape: a label for the label image, ``bounds``, ``hit`` and ``shade``.

    ``hit(dx, dy, rr)`` gets a pixel block's ray slopes (``dx`` shape (1, w), ``dy`` shape (h, 1)) and
    ``rr = dx^2 + dy^2 + 1`` (h, w), and returns the (h, w) float32 depth of the nearest entry, NaN or inf
    where the ray misses. ``shade(x, y, z)`` colours hit points (1-D arrays) as uint8 RGB (M, 3).
    """

    label: int = LABEL_BACKGROUND

    def aabb(self) -> tuple[list[float], list[float]] | None:
        """Camera-frame axis-aligned bounds (lo, hi), or None for an unbounded primitive (cast everywhere)."""
        raise NotImplementedError

    def hit(self, dx: np.ndarray, dy: np.ndarray, rr: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def shade(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def _sphere_hit(dx, dy, rr, c: Point, r: float) -> np.ndarray:
    """Nearest z of rays (dx, dy, 1) entering the sphere (c, r); NaN where missed (needs errstate)."""
    b = (dx * c[0] + c[2]) + dy * c[1]
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2] - r * r
    h = b * b
    h -= rr * cc
    np.sqrt(h, out=h)
    b -= h
    b /= rr
    return b


def _f3(v: Point) -> Vec3:
    a, b, c = (float(x) for x in v)
    return a, b, c


@dataclass
class Sphere(Primitive):
    """A sphere with an equirectangular texture turned by ``yaw`` (longitude 0 faces the camera at yaw 0)."""

    centre: Point
    radius: float
    texture: Texture | tuple[int, int, int]
    yaw: float = 0.0
    label: int = LABEL_PERSON

    def __post_init__(self) -> None:
        self.centre = _f3(self.centre)
        self.radius = float(self.radius)
        self.texture = as_texture(self.texture)

    def aabb(self):
        r = self.radius
        return [c - r for c in self.centre], [c + r for c in self.centre]

    def hit(self, dx, dy, rr):
        return _sphere_hit(dx, dy, rr, self.centre, self.radius)

    def shade(self, x, y, z):
        cx, cy, cz = self.centre
        ir = 1.0 / self.radius
        nx, ny, nz = (x - cx) * ir, (y - cy) * ir, (z - cz) * ir  # exact unit normals on the surface
        lam = nx * _LX + ny * _LY + nz * _LZ
        tex = as_texture(self.texture)  # a Texture since __post_init__; the call keeps the type exact
        if tex.h == 1 and tex.w == 1:
            return lit_solid(tuple(tex.image[0, 0]), lam)
        co, si = _rot_y(self.yaw)
        lx = co * nx - si * nz  # R_y(yaw)^T n
        lz = si * nx + co * nz
        u = np.arctan2(lx, -lz) * (1 / (2 * np.pi)) + 0.5
        v = np.arcsin(np.clip(ny, -1, 1)) * (1 / np.pi) + 0.5
        return lit(tex.sample(u, v), lam)


@dataclass
class Ellipsoid(Primitive):
    """An axis-aligned ellipsoid of one colour (the torso)."""

    centre: Point
    radii: Point
    colour: tuple[int, int, int]
    label: int = LABEL_PERSON

    def __post_init__(self) -> None:
        self.centre = _f3(self.centre)
        self.radii = _f3(self.radii)

    def aabb(self):
        lo = [c - r for c, r in zip(self.centre, self.radii, strict=True)]
        return lo, [c + r for c, r in zip(self.centre, self.radii, strict=True)]

    def hit(self, dx, dy, rr):
        # scale space so the ellipsoid is the unit sphere; the ray parameter (= z) is unchanged
        sx, sy, sz = self.radii
        cx, cy, cz = self.centre
        ex, ey, ez = dx * (1 / sx), dy * (1 / sy), 1.0 / sz
        b = (ex * (cx / sx) + ez * (cz / sz)) + ey * (cy / sy)
        a = (ex * ex + ez * ez) + ey * ey
        cc = (cx / sx) ** 2 + (cy / sy) ** 2 + (cz / sz) ** 2 - 1.0
        h = b * b
        h -= a * cc
        np.sqrt(h, out=h)
        b -= h
        b /= a
        return b

    def shade(self, x, y, z):
        (cx, cy, cz), (sx, sy, sz) = self.centre, self.radii
        gx, gy, gz = (x - cx) * (1 / sx**2), (y - cy) * (1 / sy**2), (z - cz) * (1 / sz**2)
        lam = (gx * _LX + gy * _LY + gz * _LZ) / np.sqrt(gx * gx + gy * gy + gz * gz)
        return lit_solid(self.colour, lam)


@dataclass
class Capsule(Primitive):
    """A segment p0-p1 swept by a sphere of ``radius``, one colour (limbs, neck, shoulders, hips)."""

    p0: Point
    p1: Point
    radius: float
    colour: tuple[int, int, int]
    label: int = LABEL_PERSON

    def __post_init__(self) -> None:
        self.p0 = _f3(self.p0)
        self.p1 = _f3(self.p1)
        self.radius = float(self.radius)

    def aabb(self):
        r = self.radius
        lo = [min(a, b) - r for a, b in zip(self.p0, self.p1, strict=True)]
        return lo, [max(a, b) + r for a, b in zip(self.p0, self.p1, strict=True)]

    def hit(self, dx, dy, rr):
        pa, pb, r = self.p0, self.p1, self.radius
        ba = (pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2])
        oa = (-pa[0], -pa[1], -pa[2])  # ray origin (camera) minus pa
        baba = ba[0] ** 2 + ba[1] ** 2 + ba[2] ** 2
        baoa = ba[0] * oa[0] + ba[1] * oa[1] + ba[2] * oa[2]
        oaoa = oa[0] ** 2 + oa[1] ** 2 + oa[2] ** 2
        bard = (dx * ba[0] + ba[2]) + dy * ba[1]
        rdoa = (dx * oa[0] + oa[2]) + dy * oa[1]
        a = rr * baba
        a -= bard * bard
        b = rdoa
        b *= baba
        b -= bard * baoa
        c = baba * oaoa - baoa * baoa - r * r * baba
        h = b * b
        h -= a * c
        np.sqrt(h, out=h)
        h += b
        h /= a
        t = np.negative(h, out=h)  # (-b - sqrt(h)) / a
        y = bard * t
        y += baoa
        bad = (y <= 0) | (y >= baba)  # the side hit is outside the segment's slab
        bad |= a <= 1e-9 * baba  # ray (nearly) parallel to the axis: only the end spheres can be hit
        t[bad] = np.nan
        # the union's first hit is the nearest of the clipped side and the two end spheres, each sphere
        # cast only over the columns/rows that can see it
        for end in (pa, pb):
            c0, c1 = _slope_range(dx[0], end[0] - r, end[0] + r, end[2] - r, end[2] + r)
            r0, r1 = _slope_range(dy[:, 0], end[1] - r, end[1] + r, end[2] - r, end[2] + r)
            if c0 < c1 and r0 < r1:
                sub = t[r0:r1, c0:c1]
                np.fmin(sub, _sphere_hit(dx[:, c0:c1], dy[r0:r1], rr[r0:r1, c0:c1], end, r), out=sub)
        return t

    def shade(self, x, y, z):
        pa, pb, r = self.p0, self.p1, self.radius
        ba = (pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2])
        baba = max(ba[0] ** 2 + ba[1] ** 2 + ba[2] ** 2, 1e-12)
        s = x * ba[0] + y * ba[1] + z * ba[2]
        s -= pa[0] * ba[0] + pa[1] * ba[1] + pa[2] * ba[2]
        s *= 1.0 / baba
        np.clip(s, 0.0, 1.0, out=s)
        # n = (p - pa - s ba) / r exactly on the surface, so n . light needs no normalisation
        lam = x * _LX + y * _LY + z * _LZ
        lam -= pa[0] * _LX + pa[1] * _LY + pa[2] * _LZ
        lam -= s * (ba[0] * _LX + ba[1] * _LY + ba[2] * _LZ)
        lam *= 1.0 / r
        return lit_solid(self.colour, lam)


def _around(centre, extent) -> tuple[list[float], list[float]]:
    return [c - e for c, e in zip(centre, extent, strict=True)], [c + e for c, e in zip(centre, extent, strict=True)]


def _local_ray(dx, centre, yaw):
    """Ray origin and x/z direction rows in the frame of a body at ``centre`` turned by ``yaw`` about y."""
    co, si = _rot_y(yaw)
    cx, cy, cz = centre
    o = (-(co * cx - si * cz), -cy, -(si * cx + co * cz))
    return o, co * dx - si, si * dx + co


# Box faces: index -> (axis, sign); texture (u, v) axes per face in the box's own frame.
_BOX_FACES = ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1))
_FACE_UV = {0: (2, 1), 1: (0, 2), 2: (0, 1)}  # face normal axis -> (u axis, v axis)


@dataclass
class Box(Primitive):
    """An upright box turned by ``yaw``, one texture (or colour) per face.

    ``half`` is the half-size along the box's own x (width), y (height, down) and z (depth). Faces are
    ordered +x, -x, +y (bottom), -y (top), +z (back at yaw 0), -z (front at yaw 0: faces the camera).
    """

    centre: Point
    half: Point
    faces: tuple[Texture | tuple[int, int, int], ...]
    yaw: float = 0.0
    label: int = LABEL_OBJECT

    def __post_init__(self) -> None:
        self.centre = _f3(self.centre)
        self.half = _f3(self.half)
        if len(self.faces) == 1:
            self.faces = self.faces * 6
        if len(self.faces) != 6:
            raise ValueError(f"Box needs 1 or 6 face textures, got {len(self.faces)}")
        self.faces = tuple(as_texture(f) for f in self.faces)

    def aabb(self):
        co, si = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        hx, hy, hz = self.half
        e = (co * hx + si * hz, hy, si * hx + co * hz)
        return _around(self.centre, e)

    def hit(self, dx, dy, rr):
        o, ddx, ddz = _local_ray(dx, self.centre, self.yaw)
        hx, hy, hz = self.half
        with np.errstate(divide="ignore", invalid="ignore"):
            tx1, tx2 = (-hx - o[0]) / ddx, (hx - o[0]) / ddx  # rows: x and z only depend on the column
            tz1, tz2 = (-hz - o[2]) / ddz, (hz - o[2]) / ddz
            ty1, ty2 = (-hy - o[1]) / dy, (hy - o[1]) / dy  # column
        lo_row = np.maximum(np.minimum(tx1, tx2), np.minimum(tz1, tz2))
        hi_row = np.minimum(np.maximum(tx1, tx2), np.maximum(tz1, tz2))
        tmin = np.maximum(lo_row, np.minimum(ty1, ty2))
        tmax = np.minimum(hi_row, np.maximum(ty1, ty2))
        tmin[tmax < tmin] = np.nan
        return tmin

    def shade(self, x, y, z):
        co, si = _rot_y(self.yaw)
        px, py, pz = x - self.centre[0], y - self.centre[1], z - self.centre[2]
        q = np.stack([co * px - si * pz, py, si * px + co * pz], axis=1)  # box frame
        rel = np.abs(q) / np.asarray(self.half, _F)
        axis = np.argmax(rel, axis=1)
        sign = np.sign(q[np.arange(len(q)), axis])
        albedo = np.empty((len(q), 3), _F)
        nl = np.zeros_like(q)
        for f, (ax, sg) in enumerate(_BOX_FACES):
            m = (axis == ax) & (sign == sg)
            if not m.any():
                continue
            ua, va = _FACE_UV[ax]
            u = q[m, ua] / (2 * self.half[ua]) + 0.5
            if (ax == 2 and sg > 0) or (ax == 0 and sg < 0):
                u = 1.0 - u  # keep the texture unmirrored seen from outside
            v = q[m, va] / (2 * self.half[va]) + 0.5
            albedo[m] = as_texture(self.faces[f]).sample(u, v)
            nl[m, ax] = sg
        n = np.stack([co * nl[:, 0] + si * nl[:, 2], nl[:, 1], -si * nl[:, 0] + co * nl[:, 2]], axis=1)
        return lit_normals(albedo, n)


@dataclass
class Cylinder(Primitive):
    """An upright cylinder turned by ``yaw``: a wrapped side texture (u = angle, v = height) and cap colour."""

    centre: Point
    radius: float
    half_height: float
    side: Texture | tuple[int, int, int]
    caps: tuple[int, int, int] = (180, 180, 180)
    yaw: float = 0.0
    label: int = LABEL_OBJECT

    def __post_init__(self) -> None:
        self.centre = _f3(self.centre)
        self.radius, self.half_height = float(self.radius), float(self.half_height)
        self.side = as_texture(self.side)

    def aabb(self):
        e = (self.radius, self.half_height, self.radius)
        return _around(self.centre, e)

    def hit(self, dx, dy, rr):
        o, ddx, ddz = _local_ray(dx, self.centre, self.yaw)
        r, hh = self.radius, self.half_height
        a = ddx * ddx + ddz * ddz  # the side only depends on the column
        b = o[0] * ddx + o[2] * ddz
        c = o[0] * o[0] + o[2] * o[2] - r * r
        t_side = (-b - np.sqrt(b * b - a * c)) / a
        y = dy * t_side
        y += o[1]
        z = np.broadcast_to(t_side, y.shape).copy()
        z[np.abs(y) > hh] = np.nan
        for cap in (-hh, hh):
            with np.errstate(divide="ignore"):
                t = (cap - o[1]) / dy  # column
            x_ = ddx * t + o[0]
            z_ = ddz * t + o[2]
            inside = (x_ * x_ + z_ * z_ <= r * r) & (t > 0)
            z = np.where(inside, np.fmin(z, t), z)
        return z

    def shade(self, x, y, z):
        co, si = _rot_y(self.yaw)
        px, py, pz = x - self.centre[0], y - self.centre[1], z - self.centre[2]
        qx, qz = co * px - si * pz, si * px + co * pz
        on_cap = np.abs(py) >= self.half_height - 1e-4
        radial = np.stack([qx, np.zeros_like(qx), qz], axis=1)
        nl = np.where(on_cap[:, None], np.stack([0 * qx, np.sign(py), 0 * qx], axis=1), unit(radial))
        u = np.arctan2(qx, -qz) * (1 / (2 * np.pi)) + 0.5
        v = py * (1 / (2 * self.half_height)) + 0.5
        albedo = as_texture(self.side).sample(u, v)
        albedo[on_cap] = np.asarray(self.caps, _F)
        n = np.stack([co * nl[:, 0] + si * nl[:, 2], nl[:, 1], -si * nl[:, 0] + co * nl[:, 2]], axis=1)
        return lit_normals(albedo, n)


@dataclass
class Plane(Primitive):
    """An infinite textured plane (walls, floor): texture tiles every ``tile`` metres along ``u_axis``/``v_axis``."""

    point: Point
    normal: Point
    u_axis: Point
    v_axis: Point
    texture: Texture | tuple[int, int, int]
    tile: tuple[float, float] = (1.0, 1.0)
    label: int = LABEL_BACKGROUND

    def __post_init__(self) -> None:
        self.texture = as_texture(self.texture)
        n = unit(np.asarray(self.normal, _F)[None])[0]
        self._n = -n if float(n @ np.asarray(self.point, _F)) > 0 else n  # the side facing the camera

    def aabb(self):
        return None

    def hit(self, dx, dy, rr):
        n = self._n
        num = float(n @ np.asarray(self.point, _F))
        den = (dx * float(n[0]) + float(n[2])) + dy * float(n[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        t[~(t > 0)] = np.nan
        return t

    def shade(self, x, y, z):
        p = np.stack([x, y, z], axis=1) - np.asarray(self.point, _F)
        u = (p @ np.asarray(self.u_axis, _F)) / self.tile[0]
        v = (p @ np.asarray(self.v_axis, _F)) / self.tile[1]
        return lit_normals(as_texture(self.texture).sample(u, v), np.broadcast_to(self._n, p.shape))
