"""2D descriptors of a masked object crop: ORB keypoints and a hue-saturation (or CIELAB) colour histogram.

Pure functions (numpy in, numpy out). The crop is RGB (see :mod:`ocular_skill.types`); the mask, when given,
selects the object's pixels (non-zero = object) and has the crop's height and width. ORB finds few keypoints on
texture-poor household objects, so the colour histogram is the cue that still separates them.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np

from ocular_skill.config import ColourConfig, OrbConfig
from ocular_skill.vocabulary import ORB_DESCRIPTOR_BYTES as ORB_DESCRIPTOR_BYTES  # re-exported


@dataclass(frozen=True)
class OrbFeatures:
    """ORB keypoints of one crop: ``keypoints`` Nx2 float32 (x, y) pixels, ``descriptors`` Nx32 uint8 (N may be 0)."""

    keypoints: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return int(self.descriptors.shape[0])


def _empty_features() -> OrbFeatures:
    return OrbFeatures(np.zeros((0, 2), np.float32), np.zeros((0, ORB_DESCRIPTOR_BYTES), np.uint8))


_ORB_CACHE = threading.local()


def _orb(cfg: OrbConfig) -> cv2.ORB:
    """The ORB detector for ``cfg``, created once per config and thread (cv2 detectors are not thread-safe)."""
    cache: dict[OrbConfig, cv2.ORB] | None = getattr(_ORB_CACHE, "detectors", None)
    if cache is None:
        cache = _ORB_CACHE.detectors = {}
    orb = cache.get(cfg)
    if orb is None:
        orb = cv2.ORB_create(  # type: ignore[attr-defined]  # the cv2 stubs have only cv2.ORB.create
            nfeatures=cfg.nfeatures,
            scaleFactor=cfg.scale_factor,
            nlevels=cfg.nlevels,
            edgeThreshold=cfg.edge_threshold,
            firstLevel=0,
            WTA_K=2,  # 2-point BRIEF tests: plain Hamming distance (the matchers rely on it)
            scoreType=cv2.ORB_HARRIS_SCORE,
            patchSize=cfg.patch_size,
            fastThreshold=cfg.fast_threshold,
        )
        cache[cfg] = orb
    return orb


def _check_crop(crop: np.ndarray, mask: np.ndarray | None, what: str) -> np.ndarray | None:
    """Validate an RGB crop and its optional mask; returns the mask as uint8 0/255 (or None)."""
    if not isinstance(crop, np.ndarray) or crop.ndim != 3 or crop.shape[2] != 3 or crop.dtype != np.uint8:
        got = f"{crop.dtype} {crop.shape}" if isinstance(crop, np.ndarray) else type(crop).__name__
        raise ValueError(f"{what}: crop must be an HxWx3 uint8 RGB array, got {got}")
    if mask is None:
        return None
    if not isinstance(mask, np.ndarray) or mask.shape != crop.shape[:2]:
        got = getattr(mask, "shape", type(mask).__name__)
        raise ValueError(f"{what}: mask must be HxW = {crop.shape[:2]} like the crop, got {got}")
    if mask.dtype not in (np.uint8, np.bool_):
        raise ValueError(f"{what}: mask must be uint8 or bool, got {mask.dtype}")
    if mask.dtype == np.uint8 and mask.flags.c_contiguous and mask.size:  # the ROI's: one pass, no int64 temporary
        return cast(np.ndarray, cv2.threshold(mask, 0, 255, cv2.THRESH_BINARY)[1])  # > 0 is != 0 for uint8
    return np.where(mask != 0, 255, 0).astype(np.uint8)


def extract_orb(crop: np.ndarray, mask: np.ndarray | None, cfg: OrbConfig) -> OrbFeatures:
    """ORB keypoints and descriptors of the crop, detected only where ``mask`` is non-zero.

    Never returns None: a crop without keypoints (flat, tiny or fully masked) gives empty (0, 2) / (0, 32) arrays.
    """
    m = _check_crop(crop, mask, "extract_orb")
    if m is not None and not m.any():
        return _empty_features()
    gray = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY)  # explicit: ORB's own conversion would assume BGR
    factor, (x0, y0, x1, y1) = _object_view(gray.shape[:2], m, cfg)
    if m is not None and (x0, y0, x1, y1) != (0, 0, gray.shape[1], gray.shape[0]):
        gray, m = gray[y0:y1, x0:x1], m[y0:y1, x0:x1]
    h, w = gray.shape[:2]
    gray, m, _ = _upscaled(gray, m, factor)
    if cfg.descriptor == "teblid":
        kps, desc = teblid().compute(gray, _orb(cfg).detect(gray, m))
    else:
        kps, desc = _orb(cfg).detectAndCompute(gray, m)
    if desc is None or len(kps) == 0:
        return _empty_features()
    # x and y each by its own factor: the whole pixels of a small window round them apart (up to ~1 px at its far edge)
    scale = np.array([gray.shape[1] / w, gray.shape[0] / h], np.float32)
    pts = cast(np.ndarray, cv2.KeyPoint.convert(kps)).reshape(-1, 2) / scale  # float32 x, y: no loop
    if x0 or y0:
        pts += np.array([x0, y0], np.float32)  # back to the crop's pixels
    return OrbFeatures(pts, np.ascontiguousarray(desc, dtype=np.uint8))


TEBLID_MISSING = (
    "orb.descriptor: teblid needs OpenCV's contrib modules (cv2.xfeatures2d.TEBLID_create, OpenCV >= 4.8), and this "
    "OpenCV has none (opencv-python-headless or a distribution's build in place of the skill's dependency, "
    "opencv-contrib-python-headless): both wheels install cv2, so remove the plain one and reinstall the contrib one "
    "(pip uninstall -y opencv-python-headless opencv-contrib-python-headless && pip install "
    "opencv-contrib-python-headless; README, \"The cross-session profile\"), or set orb.descriptor: orb"
)
"""Why ``orb.descriptor: teblid`` cannot run here: what :func:`teblid` raises without the contrib modules."""


def teblid() -> cv2.Feature2D:
    """OpenCV contrib's TEBLID-256 extractor (scale 1.0, the one for ORB keypoints), once per thread; RuntimeError
    :data:`TEBLID_MISSING` where OpenCV has no contrib modules.

    ``orb.descriptor: teblid`` (opt-in) describes the ORB keypoints with it: 32 bytes and Hamming distance as ORB's,
    so the index, the matching rules and the vote are unchanged, but a learned triplet-ensemble descriptor, more
    distinctive than ORB's BRIEF tests. Measured with the profile of ``config/cross_session.yaml`` against the
    defaults (issue 11, ``ocular bench accuracy``, one core): the keypoint cue's top-1 on CORe50 across sessions
    from one view 0.16 -> 0.35; its macro F1 on LM-O (vote over 5 frames) 0.06 / 0.67 / 0.71 -> 0.22 / 0.80 / 0.89
    at 1 / 5 / 10 views; extraction (median) 0.8 -> 4.0 ms a CORe50 crop (99 -> 391 keypoints), 1.1 -> 2.6 ms an
    LM-O one."""
    extractor: cv2.Feature2D | None = getattr(_ORB_CACHE, "teblid", None)
    if extractor is None:
        contrib: Any = getattr(cv2, "xfeatures2d", None)  # Any: the plain build's stubs have no xfeatures2d
        if not hasattr(contrib, "TEBLID_create"):
            raise RuntimeError(TEBLID_MISSING)
        extractor = _ORB_CACHE.teblid = contrib.TEBLID_create(1.0, contrib.TEBLID_SIZE_256_BITS)
    return extractor


_MAX_OBJECT_UPSCALE = 3.0
"""``orb.object_side`` upscales a crop at most this many times (a sliver of a mask stays small)."""

_MAX_UPSCALED_LONG = 4
"""``orb.min_side`` upscaling stops when the longer side would pass this many times ``min_side``."""


def _upscale_factor(shape: tuple[int, ...], mask: np.ndarray | None, cfg: OrbConfig) -> float:
    """How much ORB's grey crop is upscaled (1.0: not at all); only ORB sees the upscaled image (colour, masks and
    the ROI are unchanged): its FAST corners and 31 px BRIEF patches need more pixels than a 128 px hand-held crop
    has.

    ``orb.object_side`` (when > 0) scales by the object's size, ``object_side / sqrt(area)`` of its mask (the
    crop's without one) within [1, :data:`_MAX_OBJECT_UPSCALE`]: a hand-held object fills a crop's centre, not the
    crop, so a small object far off the camera is upscaled and a near one left alone (the cross-session profile,
    ``config/cross_session.yaml``; unlike ``min_side``'s, this factor is not bounded by the crop's length, so ORB
    sees only the mask's box and a margin, :func:`_object_window`, not the whole upscaled crop). Else
    ``orb.min_side`` (0: off) scales the crop's shorter side up to it, until
    the longer passes :data:`_MAX_UPSCALED_LONG` x ``min_side``. Measured with ``min_side`` 256, ``patch_size`` 31,
    ``edge_threshold`` 31, ``fast_threshold`` 5, ``nfeatures`` 500 against the defaults: CORe50 (``ocular bench
    accuracy --dataset ../shared/data/core50 --protocol cross --views 1``, 218 queries, +- 0.03) ORB top-1 0.17 ->
    0.29, fused 0.24 -> 0.26 (ORB from 2x crops without the 31 px patches and border: 0.25); with
    ``matching.ratio`` 0.9 too ORB 0.34, fused 0.33, and with ``colour.space`` lab as well fused 0.38 (LM-O fused
    macro F1 with the ratio: 0.83 / 0.98 / 0.98); LM-O (``--views 1,5,10 --window 5``) fused macro F1 0.92 / 0.97
    / 0.98 -> 0.87 / 0.98 / 0.99, ORB 0.06 / 0.67 / 0.71 -> 0.12 / 0.65 / 0.75; ORB 1.3 -> 2.9 ms per 128 px crop
    on one core, and the tick (``ocular bench speed --objects 10 --timer cpu``, same sitting, a loaded machine) p95
    19.6 -> 22.8 ms."""
    if cfg.object_side > 0:
        area = float(cv2.countNonZero(mask)) if mask is not None else float(shape[0] * shape[1])
        return min(_MAX_OBJECT_UPSCALE, max(1.0, cfg.object_side / max(1.0, area) ** 0.5))
    short, long = sorted(shape)
    if cfg.min_side <= 0 or short >= cfg.min_side or short == 0:
        return 1.0
    return min(cfg.min_side / short, max(1.0, _MAX_UPSCALED_LONG * cfg.min_side / long))  # a sliver stays small


def _object_window(shape: tuple[int, ...], mask: np.ndarray | None, factor: float,
                   cfg: OrbConfig) -> tuple[int, int, int, int]:
    """The part of the crop ORB sees, ``x0, y0, x1, y1`` (the whole crop but under ``orb.object_side`` upscaling):
    the mask's bounding box and a margin, within the crop.

    Why: ``object_side``'s factor follows the mask, not the crop, so a small object in a large crop would cost
    ORB the whole upscaled crop (a 60 x 60 px mask in a 640 x 480 crop: 2.67x, 1707 x 1280 px). The margin,
    ``max(edge_threshold, patch_size)`` pixels of the top pyramid level, keeps every level's border (where ORB
    detects nothing and its and TEBLID's patches would read past the window) off the mask, so the same
    keypoints are found, up to the resampling of another image size (ORB's per-level budgets follow ``nfeatures``
    and ``scale_factor``, not the image's area; a margin for level 0 alone found 417 keypoints on a can instead
    of 500). Measured on one core with that profile (TEBLID), before -> after: a 60 x 60 px mask in a 640 x 480
    LM-O frame 82 -> 8.3 ms, a can's mask in a 200 px crop 12.2 -> 9.0 ms; crops the window covers (full masks,
    128-200 px) unchanged, byte for byte. 28 of 699 LM-O crops and 55 of 79 CORe50 ones get a smaller window;
    83 % / 95 % of their keypoints are found again within 2 upscaled px, as many as when the crop loses its last
    row and column (81 % / 93 %); ``ocular bench accuracy`` fused macro F1 unchanged (LM-O 0.94 / 0.99 / 0.99,
    CORe50 cross 0.14), CORe50 fused top-1 0.42 -> 0.39, within the 0.36-0.42 of crops one pixel smaller. A mask
    scattered over the crop has the whole crop as its box: :func:`_object_view` bounds that case."""
    h, w = shape[:2]
    if cfg.object_side <= 0 or factor <= 1.0 or mask is None:
        return 0, 0, w, h
    bx, by, bw, bh = cv2.boundingRect(mask)  # of the non-zero pixels
    margin = math.ceil(_top_border(cfg) / factor)
    return max(0, bx - margin), max(0, by - margin), min(w, bx + bw + margin), min(h, by + bh + margin)


def _top_border(cfg: OrbConfig) -> float:
    """ORB's border at its top pyramid level, in the pixels of the image it is given: where it detects nothing and
    its and TEBLID's patches would read past the image."""
    return float(max(cfg.edge_threshold, cfg.patch_size) * cfg.scale_factor ** (cfg.nlevels - 1))


_MAX_OBJECT_WINDOW = 2.0
"""``orb.object_side``: ORB's upscaled window holds at most about this many times the pixels of a compact object's
(``object_side`` and the margin on each side, squared)."""


def _object_view(shape: tuple[int, ...], mask: np.ndarray | None,
                 cfg: OrbConfig) -> tuple[float, tuple[int, int, int, int]]:
    """The upscale factor (:func:`_upscale_factor`) and the window ORB sees (:func:`_object_window`), the factor
    lowered (to none at the least) where the upscaled window would hold more than :data:`_MAX_OBJECT_WINDOW` times
    a compact object's pixels.

    Why: the factor follows the mask's area and the window its box, so a mask scattered over its crop (a speckled
    depth mask) has few pixels, the largest factor and the whole crop as its window. Measured on one core with the
    cross-session profile (TEBLID; an LM-O frame, median of alternating calls), before -> after, a speckled mask of
    1 % / 5 % of the pixels: the 640 x 480 frame 80 / 23 -> 14 / 14 ms, a 320 px crop of it 29 / 21 -> 13 / 12 ms,
    a 200 px one 13 / 12 -> 11 / 11 ms (a compact 60 px object: 7 ms). No crop of LM-O's 699 or CORe50's 79 reaches
    the bound (their largest upscaled windows hold 1.7 and 1.0 times a compact object's pixels), so the benchmarks'
    figures are unchanged."""
    factor = _upscale_factor(shape, mask, cfg)
    window = _object_window(shape, mask, factor, cfg)
    if cfg.object_side <= 0 or factor <= 1.0:
        return factor, window
    x0, y0, x1, y1 = window
    area = float((x1 - x0) * (y1 - y0))
    limit = _MAX_OBJECT_WINDOW * (cfg.object_side + 2.0 * _top_border(cfg)) ** 2
    if area * factor * factor <= limit:
        return factor, window
    bounded = max(1.0, math.sqrt(limit / area))
    return bounded, _object_window(shape, mask, bounded, cfg)


def _upscaled(gray: np.ndarray, mask: np.ndarray | None, factor: float) -> tuple[np.ndarray, np.ndarray | None, float]:
    """``gray`` (bilinear) and ``mask`` (nearest) upscaled by ``factor`` (:func:`_upscale_factor`), and the factor
    the whole pixels give (1.0: unchanged)."""
    if factor <= 1.0:
        return gray, mask, 1.0
    size = (max(1, round(gray.shape[1] * factor)), max(1, round(gray.shape[0] * factor)))
    big = cv2.resize(gray, size, interpolation=cv2.INTER_LINEAR)
    big_mask = None if mask is None else cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
    return big, big_mask, float(size[0]) / gray.shape[1]


def colour_bins(cfg: ColourConfig) -> int:
    """Length of :func:`colour_histogram`'s histogram under ``cfg``."""
    if cfg.space == "lab":
        return cfg.lightness_bins * cfg.chroma_bins ** 2
    return cfg.hue_bins * cfg.saturation_bins + cfg.grey_bins


def lab_histogram(crop: np.ndarray, mask: np.ndarray | None, cfg: ColourConfig) -> np.ndarray:
    """``colour.space: lab``: CIELAB histogram (``lightness_bins * chroma_bins ** 2`` float32, row-major
    L* x a* x b*, uniform bins over OpenCV's 8-bit 0..256 ranges) of every pixel in ``mask``, summing to 1; all
    zeros if the mask is empty. Called by :func:`colour_histogram`, which checks the crop and mask.

    Why: across sessions (new background, new light) the fine hue of a hue-saturation histogram moves, while a
    coarse lightness x opponent-colour grid keeps black, grey, white and brown objects apart (there hue is noise)
    and still tells the main colours. CORe50 cross session, 1 learned view (``ocular bench accuracy --dataset
    ../shared/data/core50 --protocol cross --views 1 --set colour.space=lab``, 218 queries, 35 objects): colour
    top-1 0.10 -> 0.24, fused 0.24 -> 0.28 (hsv with 8 grey bins: colour 0.15). On the same splits, the colour
    ranking alone, finer or coarser grids were no better (3 x 12 x 12: 0.20, 2 x 8 x 8: 0.19, 3 x 6 x 6: 0.22,
    against 0.22 for 3 x 8 x 8 under the same masks), a grey-world, max-RGB, shades-of-grey or
    border-referenced normalisation of the crop first was worse (0.11-0.17), and so were opponent (0.21) and
    chromaticity rg (0.19) grids. Not the default: within one session fine hue wins; LM-O (``--views 1,5,10
    --window 5``) fused macro F1 0.92 / 0.97 / 0.98 -> 0.75 / 0.87 / 0.97 (colour 0.85 / 0.95 / 0.94 -> 0.71 /
    0.85 / 0.82), ``ocular demo`` fused macro F1 1.00 -> 0.98 (``--views 1``: 0.94 -> 0.88).
    """
    lab = cv2.cvtColor(crop, cv2.COLOR_RGB2LAB)  # 8-bit: L* scaled to 0..255, a* and b* offset by 128
    n = cfg.chroma_bins
    hist = cv2.calcHist([lab], [0, 1, 2], mask, [cfg.lightness_bins, n, n], [0, 256, 0, 256, 0, 256]).reshape(-1)
    total = float(hist.sum())
    if total <= 0:
        return np.zeros(colour_bins(cfg), np.float32)
    return (hist / total).astype(np.float32)


def colour_histogram(crop: np.ndarray, mask: np.ndarray | None, cfg: ColourConfig) -> np.ndarray:
    """Hue-saturation histogram (``hue_bins * saturation_bins`` float32, row-major hue x saturation) of the pixels
    that are in ``mask`` and at least ``cfg.min_value`` bright, normalised to sum 1; all zeros if no pixel counts.

    With ``cfg.grey_bins`` > 0 the achromatic pixels (saturation below ``cfg.grey_saturation`` or darker than
    ``min_value``), whose hue is noise, count instead in ``grey_bins`` brightness (HSV value) bins appended after
    the hue-saturation ones: black, grey and white objects (phones, a white eggbox) get a histogram that says
    so rather than a few noisy hue bins or nothing. On CORe50 (cross session, 1 view) colour top-1 rose from
    0.09 to 0.15 with 8 grey bins below saturation 25, on LM-O from 0.90 / 0.94 / 0.93 to 0.91 / 0.94 / 0.94.

    With ``cfg.space == "lab"`` it is :func:`lab_histogram` instead (better across sessions, worse within one).
    """
    m = _check_crop(crop, mask, "colour_histogram")
    if cfg.space == "lab":
        return lab_histogram(crop, m, cfg)
    if cfg.hue_bins < 1 or cfg.saturation_bins < 1:
        raise ValueError(f"colour: hue_bins and saturation_bins must be >= 1, got {cfg.hue_bins}, "
                         f"{cfg.saturation_bins}")
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)  # 8-bit: H in 0..179, S and V in 0..255
    keep = hsv[:, :, 2] >= cfg.min_value
    grey = None
    if cfg.grey_bins > 0:
        grey = ~keep | (hsv[:, :, 1] < cfg.grey_saturation)
        keep &= ~grey
        if m is not None:
            grey &= m != 0
    if m is not None:
        keep &= m != 0
    hist = cv2.calcHist(
        [hsv], [0, 1], keep.astype(np.uint8), [cfg.hue_bins, cfg.saturation_bins], [0, 180, 0, 256]
    ).reshape(-1)
    if grey is not None:
        values = cv2.calcHist([hsv], [2], grey.astype(np.uint8), [cfg.grey_bins], [0, 256]).reshape(-1)
        hist = np.concatenate([hist, values])
    total = float(hist.sum())
    if total <= 0:
        return np.zeros(colour_bins(cfg), np.float32)
    return (hist / total).astype(np.float32)
