"""A tiny synthetic RGB-D scene and person for the robustness tests: fast to render, enough for the whole skill.

A wall at 3 m, a person 1.5 m away whose right hand holds a textured card 3 cm in front of the hand joint; the
card's texture (``seed``) makes objects distinguishable, ``noise`` gives every frame its own sensor noise.
"""

from __future__ import annotations

import numpy as np

from ocular_skill.types import CameraIntrinsics, RGBDFrame, Skeleton

K = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
TORSO = np.array([0.05, 0.1, 1.5])
_RAYS: dict[CameraIntrinsics, tuple[np.ndarray, np.ndarray]] = {}


def person(reach: float, stamp: float) -> Skeleton:
    """The person with the right hand ``reach`` m in front of the torso (0.7: LEARN, 0.25: RECOGNISE)."""
    joints = {"torso": TORSO, "head": TORSO + (0.0, -0.5, 0.0), "neck": TORSO + (0.0, -0.3, 0.0)}
    for side, sx, r in (("right", -1.0, reach), ("left", 1.0, 0.1)):
        shoulder = TORSO + (sx * 0.18, -0.27, 0.0)
        hand = TORSO + (sx * 0.1, -0.15 if side == "right" else 0.25, -r)
        joints[f"{side}_shoulder"], joints[f"{side}_hand"] = shoulder, hand
        joints[f"{side}_elbow"] = (shoulder + hand) / 2 + (0.0, 0.05, 0.0)
    return Skeleton(joints=joints, stamp=stamp, user_id=1)


def scene(hand: np.ndarray, stamp: float, *, seed: int = 0, noise: int = 0, k: CameraIntrinsics = K) -> RGBDFrame:
    """A textured 12 x 16 cm card 3 cm in front of ``hand`` before a wall; ``noise`` seeds per-frame noise."""
    if k not in _RAYS:
        v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
        _RAYS[k] = ((u - k.cx) / k.fx, (v - k.cy) / k.fy)
    rx, ry = _RAYS[k]
    depth = np.full((k.height, k.width), 3.0)
    hx, hy, hz = hand
    z = hz - 0.03
    card = (rx * z >= hx - 0.06) & (rx * z <= hx + 0.06) & (ry * z >= hy - 0.08) & (ry * z <= hy + 0.08)
    depth[card] = z
    rng = np.random.default_rng(seed)
    color = np.full((k.height, k.width, 3), 90, np.uint8)
    texture = rng.integers(0, 256, (k.height // 8 + 1, k.width // 8 + 1, 3), dtype=np.uint8)
    texture = np.kron(texture, np.ones((8, 8, 1), np.uint8))[: k.height, : k.width]
    color[card] = texture[card]
    if noise:
        jitter = np.random.default_rng(noise).normal(0.0, 0.002, depth.shape)
        depth = depth + jitter
    return RGBDFrame(color, depth.astype(np.float32), k, stamp)
