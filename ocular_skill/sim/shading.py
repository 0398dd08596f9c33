"""Shading for the synthetic renderer: textures sampled by (u, v) and Lambertian light plus ambient.

One fixed light (up-left-front) and no shadows: enough for a held object's texture and shape to read as they
would under room light, and cheap (one dot product and a lookup per shaded pixel).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

LIGHT = np.array([-0.35, -0.6, -0.72]) / np.linalg.norm([-0.35, -0.6, -0.72])
"""Unit vector from a surface towards the one light (up-left-front of the camera)."""
_AMBIENT = 0.45
_DIFFUSE = 0.6
_F = np.float32

_LIGHT32 = LIGHT.astype(np.float32)


def lit_normals(albedo: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Lambert + ambient: albedo (M,3) in 0..255, unit normals (M,3) -> uint8 RGB (M,3)."""
    return lit(albedo, normals @ _LIGHT32)


def lit(albedo: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Lambert + ambient from ``lam`` = n . light (M,) on albedo (M,3) in 0..255 -> uint8 RGB (M,3)."""
    k = np.maximum(lam, 0.0)
    k *= _DIFFUSE
    k += _AMBIENT
    out = albedo * k[:, None]
    np.minimum(out, 255.0, out=out)
    return out.astype(np.uint8)


@lru_cache(maxsize=64)
def _solid_lut(colour: tuple[int, int, int]) -> np.ndarray:
    levels = _AMBIENT + _DIFFUSE * np.linspace(0.0, 1.0, 256)
    return np.clip(np.outer(levels, colour), 0, 255).astype(np.uint8)


def lit_solid(colour: tuple[int, int, int], lam: np.ndarray) -> np.ndarray:
    """Like :func:`lit` for one colour, through a 256-level lookup table (no (M,3) float work)."""
    idx = lam * 255.0
    np.clip(idx, 0.0, 255.0, out=idx)
    return _solid_lut(tuple(int(c) for c in colour))[idx.astype(np.uint8)]


def unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt(np.einsum("ij,ij->i", v, v))
    np.maximum(n, 1e-9, out=n)
    return v / n[:, None]


class Texture:
    """An RGB image sampled by wrapped (u, v) in [0, 1) with nearest-texel lookup."""

    def __init__(self, image: np.ndarray) -> None:
        img = np.ascontiguousarray(image, dtype=np.uint8)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"texture must be HxWx3 uint8, got {img.shape}")
        self.image = img
        self.h, self.w = img.shape[:2]

    @classmethod
    def solid(cls, rgb: tuple[int, int, int]) -> Texture:
        return cls(np.full((1, 1, 3), rgb, np.uint8))

    def sample(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Albedo (M,3) float32 at texture coordinates u (across) and v (down)."""
        iu = (np.floor(u * self.w).astype(np.int64)) % self.w
        iv = (np.floor(v * self.h).astype(np.int64)) % self.h
        return self.image[iv, iu].astype(_F)


def as_texture(t: Texture | tuple[int, int, int]) -> Texture:
    return t if isinstance(t, Texture) else Texture.solid(t)
