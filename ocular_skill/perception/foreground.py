"""A foreground mask for a crop that has no depth: the held object without the background and, mostly, the hand.

The skill's own crops are masked by depth (the ROI's 3D box). Datasets without depth (CORe50's 128x128 crops
around a hand-held object) give the whole crop, where the background and the hand dominate the colour
histogram and the ORB keypoints. Only then is this used:

- ``"grabcut"`` (default): OpenCV GrabCut initialised from priors of a hand-held object crop: a band along the
  border (``BORDER`` of the shorter side) is background, the centre (inside ``MARGIN`` of each side) probably
  object, the rest probably background; skin-coloured pixels (YCrCb: Cr 135..180, Cb 85..135, the classic
  rule) start as probable background and are removed from the result. If GrabCut keeps less than
  ``MIN_SHARE`` of the crop (it lost the object), the centre ellipse is returned instead.
- ``"centre"``: the ellipse inscribed in the central ``CENTRE`` of the crop, without skin pixels.
- ``"none"``: no mask (the whole crop).

Measured on CORe50 cross session, 1 learned view (35 objects, 218 queries, chance 0.03; ``ocular bench accuracy
--dataset ../shared/data/core50 --protocol cross --views 1 [--foreground none]``): top-1 colour 0.05 without a
mask, 0.09 with GrabCut; ORB 0.17 / 0.16; fused 0.06 / 0.12. GrabCut costs ~0.2 s per 128x128 crop (cached by
the benchmark); the tree never needs it, its crops are masked by depth. Tried on the colour cue's top-1 (0.15 with
8 grey bins, 0.22 with ``colour.space: lab``), none a clear gain, all within the 0.02 that the GrabCut seed alone
moves it: 8 iterations, margins 0.08 / 0.18, border 0.08, skin as certain background, skin dilated 5 px, the
largest component only, a 5 px closing, a border-colour background prior, a certain-object centre ellipse (worse:
0.14 / 0.17); the centre ellipse instead of GrabCut 0.07 / 0.09, the whole crop 0.04 / 0.03.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

Method = Literal["grabcut", "centre", "none"]
METHODS: tuple[str, ...] = ("grabcut", "centre", "none")

BORDER = 0.04
"""Share of the shorter side along the border taken as certain background."""
MARGIN = 0.12
"""Share of each side outside which pixels start as probable background (inside: probable object)."""
CENTRE = 0.6
"""The centre method's ellipse spans this share of the crop's width and height."""
MIN_SHARE = 0.03
"""A GrabCut result keeping less of the crop than this has lost the object: the centre ellipse is used."""
ITERATIONS = 4
"""GrabCut iterations (more changed little on CORe50 and cost ~40 ms each on a 128x128 crop)."""
VERSION = 2
"""Bumped whenever a method's masks change (2: GrabCut seeded): the accuracy bench's descriptor cache keys on it."""
SEED = 0
"""OpenCV's RNG is seeded with this before each GrabCut: its k-means start draws from the thread's global RNG,
so unseeded the same crop got a different mask on every call (381 of 327 680 pixels over 20 CORe50 crops), and a
learned view and the synthetic sightings of it, or a cached and a fresh run, disagreed with each other."""


def skin(crop: np.ndarray) -> np.ndarray:
    """HxW bool: pixels whose colour is in the classic YCrCb skin range (Cr 135..180, Cb 85..135)."""
    ycc = cv2.cvtColor(crop, cv2.COLOR_RGB2YCrCb)
    cr, cb = ycc[..., 1], ycc[..., 2]
    return (cr >= 135) & (cr <= 180) & (cb >= 85) & (cb <= 135)


def centre_ellipse(height: int, width: int, share: float = CENTRE) -> np.ndarray:
    """HxW bool: the ellipse centred in the image spanning ``share`` of its width and height."""
    yy, xx = np.mgrid[:height, :width]
    ry, rx = max(share * height / 2, 0.5), max(share * width / 2, 0.5)
    return ((yy + 0.5 - height / 2) / ry) ** 2 + ((xx + 0.5 - width / 2) / rx) ** 2 <= 1.0


def foreground_mask(crop: np.ndarray, method: Method = "grabcut") -> np.ndarray | None:
    """The object's pixels in an RGB HxWx3 uint8 ``crop`` as uint8 0/255 (None for ``"none"``); module doc."""
    if not isinstance(crop, np.ndarray) or crop.ndim != 3 or crop.shape[2] != 3 or crop.dtype != np.uint8:
        got = f"{crop.dtype} {crop.shape}" if isinstance(crop, np.ndarray) else type(crop).__name__
        raise ValueError(f"foreground_mask: crop must be an HxWx3 uint8 RGB array, got {got}")
    if method not in METHODS:
        raise ValueError(f"foreground_mask: method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "none":
        return None
    h, w = crop.shape[:2]
    hand = skin(crop)
    fallback = centre_ellipse(h, w) & ~hand
    if method == "centre" or min(h, w) < 8:
        return np.where(fallback, 255, 0).astype(np.uint8)
    init = np.full((h, w), cv2.GC_PR_BGD, np.uint8)
    my, mx = int(h * MARGIN), int(w * MARGIN)
    init[my : h - my, mx : w - mx] = cv2.GC_PR_FGD
    init[hand & (init == cv2.GC_PR_FGD)] = cv2.GC_PR_BGD
    b = max(1, int(min(h, w) * BORDER))
    init[:b, :] = init[-b:, :] = cv2.GC_BGD
    init[:, :b] = init[:, -b:] = cv2.GC_BGD
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(SEED)  # the same crop always gets the same mask (SEED)
    try:
        # the cv2 stubs want a rect; with GC_INIT_WITH_MASK OpenCV ignores it and takes None
        cv2.grabCut(cv2.cvtColor(crop, cv2.COLOR_RGB2BGR), init, None, bgd, fgd,  # type: ignore[call-overload]
                    ITERATIONS, cv2.GC_INIT_WITH_MASK)
    except cv2.error:  # degenerate colour models (a flat crop): keep the prior
        return np.where(fallback, 255, 0).astype(np.uint8)
    mask = np.isin(init, (cv2.GC_FGD, cv2.GC_PR_FGD)) & ~hand
    if mask.mean() < MIN_SHARE:
        mask = fallback
    return np.where(mask, 255, 0).astype(np.uint8)
