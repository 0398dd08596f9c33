"""The synthetic session's RGB-D sensor, Kinect-like: depth noise sigma = 1.4 mm * z^2 (z in metres),
quantised to 1 mm, holes (0) along depth discontinuities (ragged, with a 3-pixel shadow left of near edges),
~0.2 % random dropouts, and colour noise.

For speed the noise is drawn once per session as fields a little larger than the image and cropped at random
offsets per frame (cheap, still varied), and the static room gets a few noisy versions up front instead of
a per-frame simulation.
"""

from __future__ import annotations

import cv2
import numpy as np

from ocular_skill.types import CameraIntrinsics

DEPTH_NOISE = 0.0014  # sigma = this * z^2
EDGE_JUMP = 0.05  # metres; depth steps larger than this leave holes
DROPOUT = 0.002  # share of random dropouts
COLOUR_NOISE = 2.0  # sigma of colour sensor noise, 0..255
BACKGROUND_VERSIONS = 8  # noisy versions of a static view (the room)

_MARGIN = 64  # noise fields are this much larger than the image, cropped at random offsets


def edge_band(depth: np.ndarray) -> np.ndarray:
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


class KinectSensor:
    """The sensor of one session: noise fields drawn once from ``seed``, applied to image blocks in place."""

    def __init__(self, seed: int, intrinsics: CameraIntrinsics) -> None:
        self.seed = int(seed)
        self.intrinsics = intrinsics
        self._fields: dict[str, np.ndarray] | None = None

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

    def apply(
        self,
        color: np.ndarray,
        depth: np.ndarray,
        band: np.ndarray,
        mask: np.ndarray | None,
        rng: np.random.Generator,
        v0: int,
        u0: int,
    ) -> None:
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

    def noisy_versions(
        self, color: np.ndarray, depth: np.ndarray, band: np.ndarray, n: int = BACKGROUND_VERSIONS
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """``n`` noisy versions (colour, depth with holes along ``band``) of a static view, fixed by the seed:
        a frame can start from a random one, so a static background costs no per-frame sensor simulation."""
        rng = np.random.default_rng([self.seed, 5])
        colors, depths = [], []
        for _ in range(n):
            c, d = color.copy(), depth.copy()
            self.apply(c, d, band, None, rng, 0, 0)
            colors.append(c)
            depths.append(d)
        return colors, depths
