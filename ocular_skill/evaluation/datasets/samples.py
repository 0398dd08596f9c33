"""What every accuracy dataset reader shares."""

from __future__ import annotations

import cv2
import numpy as np


def upscale(crop: np.ndarray, mask: np.ndarray | None, min_side: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Upscale so the shorter side is at least ``min_side`` (as the ROI stage does with ``roi.crop_min_side``):
    crop bilinear, mask nearest. Crops already large enough (or ``min_side`` <= 0) are returned unchanged.
    """
    h, w = crop.shape[:2]
    if min_side <= 0 or min(h, w) >= min_side:
        return crop, mask
    s = min_side / min(h, w)
    size = (max(min_side, round(w * s)), max(min_side, round(h * s)))
    big = cv2.resize(crop, size, interpolation=cv2.INTER_LINEAR)
    return big, None if mask is None else cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
