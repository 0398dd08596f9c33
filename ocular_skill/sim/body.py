"""The person of the synthetic session: a body of primitives (ellipsoids for shoulders, trunk and pelvis, a
sphere head, capsules for neck and limbs) around a torso joint ~1.5 m in front of the camera, its joints, and
an arm posed by two-link IK.

The holding arm moves between three poses (:data:`POSES`): ``low`` (hanging at the side), ``near`` (hand at
chest height in front of the torso, hand-torso distance ~0.28 m) and ``far`` (stretched towards the camera,
~0.6 m); the other arm hangs. For speed the parts that only sway (trunk, legs, free arm) are ray-cast once
per camera (:func:`body_layer`) and composited shifted by the sway (:func:`paste_layer`: a few cm at 1.5 m are
an image shift plus a depth offset, right within ~1 px); the head and the holding arm are cast every frame
(:func:`moving_body`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from ocular_skill.sim.render import Canvas
from ocular_skill.sim.shading import Texture
from ocular_skill.sim.shapes import LABEL_PERSON, Capsule, Ellipsoid, Primitive, Sphere
from ocular_skill.types import CameraIntrinsics

SKIN = (222, 170, 138)
SHIRT = (46, 94, 122)
TROUSERS = (44, 48, 68)
HAIR = (62, 42, 30)

UPPER_ARM = 0.30
FOREARM = 0.26  # elbow -> wrist
HAND = 0.08  # wrist -> hand joint

# hand target relative to the torso joint and elbow pole (x mirrored per side: +1 = person's left = camera +x)
POSES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "low": ((0.23, 0.28, -0.06), (0.3, 0.0, 1.0)),
    "near": ((0.08, -0.08, -0.26), (0.6, 1.0, 0.2)),
    "far": ((0.14, -0.12, -0.57), (0.5, 1.0, 0.0)),
}
_SHOULDER = (0.18, -0.27, 0.0)
_HIP = (0.10, 0.22, 0.0)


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


def two_link(shoulder, hand, pole) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
def ref_joints(hand: str) -> dict[str, np.ndarray]:
    """Joints of the body at :data:`TORSO_REF` except the holding arm's elbow, wrist and hand."""
    torso = np.array(TORSO_REF)
    j = {"torso": torso, "neck": torso + np.array([0.0, -0.30, 0.0]), "head": torso + np.array([0.0, -0.50, 0.01])}
    for name, sx in (("left", 1.0), ("right", -1.0)):
        j[f"{name}_shoulder"] = torso + np.array([sx * _SHOULDER[0], _SHOULDER[1], _SHOULDER[2]])
        hip = torso + np.array([sx * _HIP[0], _HIP[1], _HIP[2]])
        j[f"{name}_hip"], j[f"{name}_knee"], j[f"{name}_foot"] = hip, hip + (0.0, 0.45, 0.0), hip + (0.0, 0.88, 0.04)
    other, sx = ("right", -1.0) if hand == "left" else ("left", 1.0)
    target = torso + np.array([sx * _OTHER_HAND[0], _OTHER_HAND[1], _OTHER_HAND[2]])
    j[f"{other}_elbow"], j[f"{other}_wrist"], j[f"{other}_hand"] = two_link(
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


def static_body(j: dict[str, np.ndarray], hand: str) -> list[Primitive]:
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
class BodyLayer:
    """The static body pre-rendered at :data:`TORSO_REF`: a block at (v0, u0) with colour, depth and mask."""

    v0: int
    u0: int
    color: np.ndarray
    depth: np.ndarray
    mask: np.ndarray


@lru_cache(maxsize=4)
def body_layer(k: CameraIntrinsics, hand: str) -> BodyLayer:
    """The static body (holding arm on ``hand``'s side left out) ray-cast at :data:`TORSO_REF`, cropped."""
    canvas = Canvas(k)
    canvas.draw(static_body(ref_joints(hand), hand))
    mask = np.isfinite(canvas.depth)
    rows, cols = np.nonzero(mask)
    v0, v1, u0, u1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    block = (slice(v0, v1), slice(u0, u1))
    return BodyLayer(int(v0), int(u0), canvas.color[block].copy(), canvas.depth[block].copy(), mask[block].copy())


def paste_layer(canvas: Canvas, layer: BodyLayer, offset: np.ndarray) -> tuple[int, int, int, int] | None:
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


def moving_body(j: dict[str, np.ndarray], hand: str, holding: bool) -> list[Primitive]:
    """Primitives rendered exactly every frame: the head and the holding arm."""
    return [Sphere(j["head"], 0.095, _head_texture(), label=LABEL_PERSON), *_arm(j, hand, holding)]
