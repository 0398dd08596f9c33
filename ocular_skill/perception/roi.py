"""The region of interest around the hand: a 3D box of depth points and the matching 2D colour crop.

Pure numpy (+ ``cv2.resize`` for the upscaled crop); no ROS, no py_trees.

3D ROI. An axis-aligned box in the camera optical frame centred on the hand joint with half-extents
``cfg.half_size``. Only the pixels inside the box's projected 2D bounds are back-projected (with the frame's own
intrinsics), and a point is kept iff it lies inside the box in all three axes, faces included. (The 2014 code kept a
z slab only, so torso and background at hand depth leaked in.) Then, optionally:

- ``drop_background``: points farther than ``hand z + background_margin`` are dropped. With the default box
  (z half-size 0.05) and margin (0.03) the cut lies 2 cm in front of the box's back face, so it bites; with a
  margin of at least the z half-size it would coincide with the back face and drop nothing.
- ``drop_forearm``: with ``a`` the unit vector from the hand joint to the elbow and ``s = (p - hand) . a`` a point's
  distance *behind the hand* along the forearm axis, a point is forearm iff ``s > forearm_keep`` and it lies within
  ``forearm_radius`` of the hand->elbow segment. "Behind the hand" therefore means "on the elbow side of the plane
  perpendicular to the forearm, ``forearm_keep`` behind the hand joint", not "farther from the camera": for an arm
  held sideways the forearm is beside the hand at the same depth, for an arm pointed at the camera (LEARN) the axis
  is along z and the two agree. Everything at or in front of that plane (palm, fingers, the held object, which sits
  beyond the hand joint, s < 0) is never dropped, however close to the axis; a half-space keeps the hand's full
  width, where a sphere of radius ``forearm_keep`` would cut the sides of the hand and object. An elbow that is
  None, not finite or on the hand joint disables this filter.
- voxel downsampling (``voxel_size`` > 0): PCL ``VoxelGrid`` semantics, one centroid (and mean colour) per voxel
  ``floor(p / voxel_size)``.

The two halves are separate functions so a pipeline can run them (and the descriptors on each) as separate steps:
:func:`roi_3d` computes the box, the points and which pixels under the box they came from; :func:`roi_2d` cuts the
matching colour crop and mask from the same frame. :func:`extract_roi` is their composition.

2D ROI. The crop is the projection of the box's 8 corners with the real intrinsics: pixel columns
``ceil(min u) .. floor(max u)`` (pixel index u is the pixel coordinate u, as in
:meth:`CameraIntrinsics.depth_to_points`), clipped at the image border, so it holds every pixel whose ray can meet
the box. The mask marks the crop pixels whose back-projected depth point survived the 3D filters (one pixel per
point before downsampling). Crops whose shorter side is below ``crop_min_side`` are upscaled, keeping the aspect
ratio (colour bilinear, mask nearest-neighbour with centre-aligned sampling so mask and colour stay registered), but
never so far that the longer side passes ``MAX_UPSCALED_FACTOR * crop_min_side`` (a thin sliver at the image border
would otherwise allocate tens of MB) or ``max_crop_side``. Crops whose longer side passes ``max_crop_side`` are
downscaled to it (colour averaged over blocks, then bilinear; mask nearest-neighbour, centre-aligned as above; see
:func:`_downscale`): with a 1080p camera and the hand 0.3-0.5 m from it the box projects to ~800 px, and ORB, the
colour histogram and the learned views' sightings cost in proportion to the pixels. ``Roi.scale`` is then below 1;
the pixel mapping of :class:`Roi` holds either way.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any, cast, overload

import cv2
import numpy as np

from ocular_skill.config import RoiConfig
from ocular_skill.types import CameraIntrinsics, RGBDFrame

_NEAR = 1e-6
"""Metres: box parts nearer than this (or behind the camera) cannot hold depth points and are not projected."""

_EPS_PX = 1e-9
"""Pixels: tolerance on the projected bounds so that rounding never loses a pixel exactly on a box face."""

_SIGNS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))


@dataclass
class Roi:
    """The ROI of one frame.

    - ``points``: Nx3 float32 camera-frame points in the box after the filters and voxel downsampling.
    - ``colors``: Nx3 uint8 RGB of those points (the voxel's mean colour when downsampled).
    - ``n_points_raw``: points in the box after the filters, before downsampling (what ``min_points`` checks).
    - ``box_min``, ``box_max``: (3,) corners of the 3D box in metres.
    - ``bbox``: (x0, y0, x1, y1) of the crop in the full image, clipped, x1/y1 exclusive; (0, 0, 0, 0) if empty.
    - ``crop``: hxwx3 uint8 RGB, resized by ``scale``; ``mask``: hxw uint8, 255 where the pixel's depth is in
      the 3D ROI (all 255 with ``mask_2d`` off). Crop pixel (i, j) is full-image pixel about
      ``(x0 + (j + 0.5) / scale - 0.5, y0 + (i + 0.5) / scale - 0.5)``.
    - ``valid``/``reason``: False with a human-readable reason when the ROI must not be used. Fields computed
      before the failure are filled (e.g. too few points still has its crop), the rest are empty.
    - ``pixels``: (y1 - y0) x (x1 - x0) bool, True where the full-image pixel under ``bbox`` gave a point that
      survived the 3D filters (before upscaling; what the 2D mask is made from). Empty (0, 0) when there is no bbox.
    - ``stamp``: the stamp of the frame the ROI was cut from.
    - ``has_crop``: whether the 2D half (:func:`roi_2d`) has been computed; :func:`roi_3d` alone leaves ``crop``
      and ``mask`` empty.
    """

    points: np.ndarray
    colors: np.ndarray
    n_points_raw: int
    box_min: np.ndarray
    box_max: np.ndarray
    bbox: tuple[int, int, int, int]
    crop: np.ndarray
    mask: np.ndarray
    scale: float
    valid: bool
    reason: str = ""
    pixels: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), bool))
    stamp: float = 0.0
    has_crop: bool = False

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])


def _vec3(value: object, name: str) -> np.ndarray:
    """``value`` as a float (3,) array (NaN allowed), or ValueError naming ``name``."""
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be 3 numbers (x, y, z in metres), got {value!r}")
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be 3 numbers (x, y, z in metres), got {value!r}") from err
    if a.shape != (3,):
        raise ValueError(f"{name} must be 3 numbers (x, y, z in metres), got shape {np.shape(cast(Any, value))}")
    return a


def box_corners(center: np.ndarray, half_size: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """The 8 corners (8x3, float64) of the axis-aligned box ``center +- half_size``."""
    c = _vec3(center, "box_corners: center")
    h = _vec3(half_size, "box_corners: half_size")
    return c + _SIGNS * h


def project_box(intrinsics: CameraIntrinsics, box_min: np.ndarray, box_max: np.ndarray) -> tuple[int, int, int, int]:
    """Pixel bounds (x0, y0, x1, y1), clipped to the image and exclusive at x1/y1, of the box's projection.

    The bounds are those of the 8 projected corners, so they contain every pixel whose ray meets the box. The part
    of the box at z < 1e-6 m is cut off first (a box reaching behind the camera projects to an unbounded region,
    which the clipping then limits to the image). Returns (0, 0, 0, 0) when the box is wholly behind the camera or
    its projection misses the image.
    """
    if not isinstance(intrinsics, CameraIntrinsics):
        raise ValueError(f"project_box: intrinsics must be CameraIntrinsics, got {type(intrinsics).__name__}")
    lo = _vec3(box_min, "project_box: box_min")
    hi = _vec3(box_max, "project_box: box_max")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(f"project_box: box corners must be finite, got {lo} .. {hi}")
    if np.any(lo > hi):
        raise ValueError(f"project_box: box_min {lo} exceeds box_max {hi}")
    return _project(intrinsics, lo.tolist(), hi.tolist())


def _project(k: CameraIntrinsics, lo: list[float], hi: list[float]) -> tuple[int, int, int, int]:
    """:func:`project_box` of a checked box (finite, ``lo <= hi``) given as Python floats."""
    if hi[2] <= _NEAR:
        return (0, 0, 0, 0)
    # The 8 corners centre +- half extent, projected as CameraIntrinsics.project does, in Python floats (the same
    # IEEE arithmetic, without numpy's per-call cost on 8 points).
    lo_z = max(lo[2], _NEAR)
    centre = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo_z + hi[2]) / 2]
    half = [(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, (hi[2] - lo_z) / 2]
    zs = (centre[2] - half[2], centre[2] + half[2])
    us = [k.fx * x / z + k.cx for x in (centre[0] - half[0], centre[0] + half[0]) for z in zs]
    vs = [k.fy * y / z + k.cy for y in (centre[1] - half[1], centre[1] + half[1]) for z in zs]
    umin, umax, vmin, vmax = min(us), max(us), min(vs), max(vs)
    w, h = k.width, k.height
    x0 = min(max(math.ceil(umin - _EPS_PX), 0), w)  # Python ints: np.clip costs microseconds per scalar
    y0 = min(max(math.ceil(vmin - _EPS_PX), 0), h)
    x1 = min(max(math.floor(umax + _EPS_PX) + 1, 0), w)
    y1 = min(max(math.floor(vmax + _EPS_PX) + 1, 0), h)
    if x0 >= x1 or y0 >= y1:
        return (0, 0, 0, 0)
    return (x0, y0, x1, y1)


@overload
def voxel_downsample(points: np.ndarray, voxel_size: float, colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...
@overload
def voxel_downsample(
    points: np.ndarray, voxel_size: float, colors: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]: ...
def voxel_downsample(
    points: np.ndarray, voxel_size: float, colors: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """PCL ``VoxelGrid``: one centroid per occupied voxel ``floor(p / voxel_size)`` (and the mean colour).

    Returns (Mx3 float32 centroids, Mx3 uint8 colours or None), ordered by voxel index (z, then y, then x).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"voxel_downsample: points must be Nx3, got {p.shape}")
    if not (math.isfinite(voxel_size) and voxel_size > 0):
        raise ValueError(f"voxel_downsample: voxel_size must be > 0, got {voxel_size}")
    if colors is not None and np.shape(colors) != p.shape:
        raise ValueError(f"voxel_downsample: colors must be Nx3 like points, got {np.shape(colors)}")
    if p.shape[0] == 0:
        return p.astype(np.float32), None if colors is None else np.zeros((0, 3), np.uint8)
    finite = np.isfinite(p).all(axis=1)
    if not finite.all():
        raise ValueError(f"voxel_downsample: {int(np.count_nonzero(~finite))} of {p.shape[0]} points are not finite "
                         f"(NaN or inf), the first at row {int(np.argmin(finite))}")
    cells = (p.max(axis=0) - p.min(axis=0)) / voxel_size + 1
    if float(np.prod(cells)) >= 2.0**62 or float(np.abs(p).max()) / voxel_size >= 2.0**62:  # past int64's voxel index
        raise ValueError(f"voxel_downsample: the points span {' x '.join(f'{c:.3g}' for c in cells)} voxels of "
                         f"{voxel_size:g}, up to {float(np.abs(p).max()):.3g} from the origin: too many to index "
                         "(outliers far away, or a voxel_size in the wrong unit?)")
    return _voxel_grid(p.T.copy(), voxel_size, None if colors is None else np.asarray(colors, dtype=np.float64))


@overload
def _voxel_grid(coords: np.ndarray, voxel_size: float, colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...
@overload
def _voxel_grid(
    coords: np.ndarray, voxel_size: float, colors: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]: ...
def _voxel_grid(
    coords: np.ndarray, voxel_size: float, colors: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`voxel_downsample` of the points ``coords.T`` (``coords``: 3xN float64, C-contiguous, N > 0).

    Column-major so the per-axis minimum and maximum and each bincount's weights are contiguous rows (a min over
    axis 0 of an Nx3 int64 array costs ~45 us at 2,300 points, over the rows of 3xN ~3 us). ``colors``: Nx3 of
    any real dtype (bincount reads its weights as float64, as :func:`voxel_downsample` converts them)."""
    keys = np.floor(coords / voxel_size).astype(np.int64)
    keys -= keys.min(axis=1)[:, None]
    dims = keys.max(axis=1) + 1
    lin = keys[0] + dims[0] * (keys[1] + dims[1] * keys[2])
    n_cells = int(np.prod(dims))
    if n_cells <= max(4 * lin.shape[0], 1 << 16):  # a ROI-sized grid: count per cell, no sort
        cell_counts = np.bincount(lin, minlength=n_cells)
        occupied = np.flatnonzero(cell_counts)
        slot = np.zeros(n_cells, np.int64)
        slot[occupied] = np.arange(occupied.shape[0])
        inverse, counts = slot[lin], cell_counts[occupied]
    else:  # sparse over a large extent
        _, inverse, counts = np.unique(lin, return_inverse=True, return_counts=True)
    m = counts.shape[0]

    def mean(columns: list[np.ndarray]) -> np.ndarray:
        sums = np.stack([np.bincount(inverse, weights=v, minlength=m) for v in columns], axis=1)
        return sums / counts[:, None]

    centroids = mean([coords[0], coords[1], coords[2]]).astype(np.float32)
    if colors is None:
        return centroids, None
    return centroids, np.clip(np.rint(mean([colors[:, 0], colors[:, 1], colors[:, 2]])), 0, 255).astype(np.uint8)


def _pixels_of(image: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``image[rows, cols]``; through one flat index and ``np.take`` when the image is contiguous (numpy's fancy
    indexing of 3-byte rows costs ~75 us for 2,300 pixels, ``take`` ~9 us)."""
    if image.flags.c_contiguous:
        return np.take(image.reshape(-1, image.shape[2]), rows * image.shape[1] + cols, axis=0)
    return image[rows, cols]


MAX_UPSCALED_FACTOR = 4
"""An upscaled crop's longer side stays within ``MAX_UPSCALED_FACTOR * crop_min_side`` (or its own length, if
longer): a sliver of a crop at the image border (1 x 480 px) scaled until its short side reaches ``crop_min_side``
would otherwise be 128 x 61,440 px, ~31 MB of colour and mask per frame."""


def _upscale(
    crop: np.ndarray, mask: np.ndarray, min_side: int, max_side: int = 0
) -> tuple[np.ndarray, np.ndarray, float]:
    """Upscale so the shorter side is ``min_side`` (aspect kept); colour bilinear, mask nearest.

    A sliver is scaled less, only until its longer side reaches the bound of :data:`MAX_UPSCALED_FACTOR` or a
    non-zero ``max_side``, whichever is smaller (its shorter side then stays below ``min_side``; a crop that thin
    has no ORB keypoints to find anyway). ``crop``'s longer side must not pass ``max_side`` (:func:`_downscale`)."""
    h, w = mask.shape
    short, long = min(h, w), max(h, w)
    if short >= min_side:
        return crop, mask, 1.0
    scale = min_side / short
    bound = max(long, MAX_UPSCALED_FACTOR * min_side)
    if 0 < max_side < bound and round(long * scale) > max_side:  # a longer side rounded to max_side is within it
        bound = max_side
    if long * scale > bound:
        scale = bound / long
        if scale <= 1.0:
            return crop, mask, 1.0
        nh, nw = min(bound, max(1, round(h * scale))), min(bound, max(1, round(w * scale)))
    else:
        nh, nw = (min_side, max(min_side, round(w * scale))) if h <= w else (max(min_side, round(h * scale)), min_side)
    crop = cv2.resize(crop, (nw, nh), interpolation=cv2.INTER_LINEAR)
    mask = cv2.resize(mask, (nw, nh), interpolation=cv2.INTER_NEAREST_EXACT)
    return crop, mask, scale


def _downscale(crop: np.ndarray, mask: np.ndarray, max_side: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Downscale so the longer side is ``max_side`` (aspect kept, the shorter side at least 1 px); the mask
    nearest-neighbour centre-aligned (0/255 kept, registered with the colour).

    The colour is first averaged over k x k blocks, k the integer part of the factor when it is 2 or more (OpenCV's
    area filter for an integer factor: no aliasing), then resized bilinearly by the rest (a factor below 2): ~1 ms
    for 1080 x 1080 px to 512 on one core, where OpenCV's area filter at a fractional factor costs 7-9 ms a crop
    (790 or 1080 px to 512), more than the smaller crop saves in ORB. Both steps map pixel centres as the single resize
    would, to within a source pixel. The scale is ``max_side / longer side``, exact along the longer side; the
    shorter side is rounded, as when upscaling. The results are new arrays (never views of ``crop``)."""
    h, w = mask.shape
    scale = max_side / max(h, w)
    nh, nw = (max_side, max(1, round(w * scale))) if h >= w else (max(1, round(h * scale)), max_side)
    k = max(h, w) // max_side
    if k >= 2 and min(h, w) >= k:
        crop = cv2.resize(crop, None, fx=1 / k, fy=1 / k, interpolation=cv2.INTER_AREA)
    crop = cv2.resize(crop, (nw, nh), interpolation=cv2.INTER_LINEAR)
    mask = cv2.resize(mask, (nw, nh), interpolation=cv2.INTER_NEAREST_EXACT)
    return crop, mask, scale


def _roi(
    reason: str,
    box_min: np.ndarray,
    box_max: np.ndarray,
    bbox: tuple[int, int, int, int] = (0, 0, 0, 0),
    crop: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    scale: float = 1.0,
    n_raw: int = 0,
    pixels: np.ndarray | None = None,
    stamp: float = 0.0,
) -> Roi:
    """An invalid ROI with whatever was computed before the failure."""
    return Roi(
        points=np.zeros((0, 3), np.float32),
        colors=np.zeros((0, 3), np.uint8),
        n_points_raw=n_raw,
        box_min=box_min,
        box_max=box_max,
        bbox=bbox,
        crop=np.zeros((0, 0, 3), np.uint8) if crop is None else crop,
        mask=np.zeros((0, 0), np.uint8) if mask is None else mask,
        scale=scale,
        valid=False,
        reason=reason,
        pixels=np.zeros((0, 0), bool) if pixels is None else pixels,
        stamp=stamp,
        has_crop=crop is not None,
    )


def extract_roi(frame: RGBDFrame, hand: np.ndarray, elbow: np.ndarray | None, cfg: RoiConfig) -> Roi:
    """The 3D box ROI and 2D crop around ``hand`` (camera frame, metres): ``roi_2d(frame, roi_3d(...), cfg)``.

    Unusable input (hand not finite, hand behind the camera, box outside the image, fewer than
    ``cfg.min_points`` points) gives an invalid :class:`Roi` with the reason; wrong-typed input raises ValueError.
    """
    return _roi_2d(frame, _roi_3d(frame, hand, elbow, cfg, "extract_roi"), cfg, "extract_roi")


def roi_3d(frame: RGBDFrame, hand: np.ndarray, elbow: np.ndarray | None, cfg: RoiConfig) -> Roi:
    """The 3D half of :func:`extract_roi`: box, filtered (and downsampled) points, their pixels; no crop yet.

    The result's ``crop``/``mask`` are empty (``has_crop`` False) until :func:`roi_2d` adds them. Invalid input
    gives an invalid :class:`Roi` with the reason, like :func:`extract_roi`.
    """
    return _roi_3d(frame, hand, elbow, cfg, "roi_3d")


def roi_2d(frame: RGBDFrame, roi: Roi, cfg: RoiConfig) -> Roi:
    """The 2D half of :func:`extract_roi`: ``roi`` (from :func:`roi_3d` on the same ``frame``) with its crop and mask.

    An invalid ``roi`` stays invalid with its reason (its crop is still cut when it has pixels under the box, for
    debugging). ``ValueError`` when ``roi`` is not from a frame of this size, or its stamp is not the frame's.
    """
    return _roi_2d(frame, roi, cfg, "roi_2d")


def _check_inputs(frame: object, cfg: object, what: str) -> None:
    if not isinstance(frame, RGBDFrame):
        raise ValueError(f"{what}: frame must be an RGBDFrame, got {type(frame).__name__}")
    if not isinstance(cfg, RoiConfig):
        raise ValueError(f"{what}: cfg must be a RoiConfig, got {type(cfg).__name__}")


def _depth_in(depth: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``(depth > 0) & (depth >= lo) & (depth <= hi)`` as a bool mask, the test made in float64.

    On a float32 image the bounds become the float32 values that select the same depths (the least float32 >=
    ``lo``, the greatest <= ``hi``: every float32 is a float64, so a depth passes the one test iff it passes the
    other), and the test runs on the image as it is. With ``0 < lo``: positive float32s order as their bit
    patterns read as uint32, and every negative float, -0.0 and NaN reads as more than +inf, so ``lo <= z <= hi``
    is the one unsigned test ``bits(z) - bits(lo) <= bits(hi) - bits(lo)`` (a value below ``lo`` wraps around to
    more than that): two passes over the window instead of five (~8 us instead of ~38 us at 120 x 120 px)."""
    if depth.dtype != np.float32 or not (math.isfinite(lo) and math.isfinite(hi)):
        z = depth.astype(np.float64)
        return (z > 0) & (z >= lo) & (z <= hi)
    lo32, hi32 = np.float32(lo), np.float32(hi)
    if float(lo32) < lo:
        lo32 = np.nextafter(lo32, np.float32(np.inf))
    if float(hi32) > hi:
        hi32 = np.nextafter(hi32, np.float32(-np.inf))
    if lo32 > 0:
        if hi32 < lo32:  # also a negative hi, whose sign bit would read as a large pattern
            return np.zeros(depth.shape, bool)
        lo_bits, hi_bits = int(lo32.view(np.uint32)), int(hi32.view(np.uint32))
        return (depth.view(np.uint32) - np.uint32(lo_bits)) <= np.uint32(hi_bits - lo_bits)
    return (depth > 0) & (depth <= hi32)


def _roi_3d(frame: RGBDFrame, hand: np.ndarray, elbow: np.ndarray | None, cfg: RoiConfig, what: str) -> Roi:
    _check_inputs(frame, cfg, what)
    hand = _vec3(hand, f"{what}: hand")
    elbow = None if elbow is None else _vec3(elbow, f"{what}: elbow")
    stamp = frame.stamp
    half = np.asarray(cfg.half_size, dtype=float)
    if not all(map(math.isfinite, hand.tolist())):
        nan3 = np.full(3, np.nan)
        return _roi(f"hand position is not finite ({hand})", nan3, nan3.copy(), stamp=stamp)
    box_min, box_max = hand - half, hand + half
    if hand[2] <= 0:
        return _roi(f"hand behind camera (z={hand[2]:.3f} m)", box_min, box_max, stamp=stamp)
    k = frame.intrinsics
    bbox = _project(k, box_min.tolist(), box_max.tolist())  # finite, min <= max: project_box's checks hold
    x0, y0, x1, y1 = bbox
    if x0 >= x1:
        return _roi("box outside image", box_min, box_max, stamp=stamp)

    # Back-project only the pixels under the box whose depth lies in the box's z range (same arithmetic as
    # CameraIntrinsics.backproject): the z test on the depth window picks the candidates, x and y are computed
    # for those alone (a fraction of the window: the box is 10 cm deep), in float64 as before. The z test runs on
    # the float32 window itself against the float32 bounds that select exactly the same depths (no float64 copy
    # of the window), and the pixel's column / row offsets from the principal point are looked up per column/row.
    depth = frame.depth[y0:y1, x0:x1]
    z_hi = min(box_max[2], hand[2] + cfg.background_margin) if cfg.drop_background else box_max[2]
    with np.errstate(invalid="ignore", over="ignore"):
        candidates = _depth_in(depth, float(box_min[2]), float(z_hi))
    cand = np.flatnonzero(candidates)  # flat window index; a boolean mask and flat indexes are the fast numpy paths
    zc = depth[candidates].astype(np.float64)
    width = x1 - x0
    rows = cand // width
    cols = cand - rows * width
    xc = (np.arange(x0, x1, dtype=np.float64) - k.cx)[cols] * zc / k.fx
    yc = (np.arange(y0, y1, dtype=np.float64) - k.cy)[rows] * zc / k.fy
    inside = (xc >= box_min[0]) & (xc <= box_max[0]) & (yc >= box_min[1]) & (yc <= box_max[1])
    if not inside.all():
        cand, rows, cols, xc, yc, zc = cand[inside], rows[inside], cols[inside], xc[inside], yc[inside], zc[inside]
    pts = np.stack([xc, yc, zc], axis=1)

    if cfg.drop_forearm and elbow is not None and all(map(math.isfinite, elbow.tolist())) and pts.shape[0]:
        axis = elbow - hand
        length = float(np.linalg.norm(axis))
        if length > 1e-6:
            a = axis / length
            rel = np.stack([xc - hand[0], yc - hand[1], zc - hand[2]], axis=1)  # pts - hand, from the columns
            s = rel @ a  # distance behind the hand along the forearm (towards the elbow)
            behind = np.flatnonzero(s > cfg.forearm_keep)  # only these can be forearm: the distance is for them
            if behind.shape[0]:
                sb = s[behind]
                dist = np.linalg.norm(rel[behind] - np.clip(sb, 0.0, length)[:, None] * a, axis=1)
                arm = behind[dist <= cfg.forearm_radius]
                if arm.shape[0]:
                    arm_mask = np.ones(pts.shape[0], bool)
                    arm_mask[arm] = False
                    cand, rows, cols, pts = cand[arm_mask], rows[arm_mask], cols[arm_mask], pts[arm_mask]
    keep = np.zeros(depth.shape, bool)
    keep.ravel()[cand] = True

    n_raw = int(pts.shape[0])
    if n_raw < cfg.min_points:
        reason = f"only {n_raw} points in the 3D ROI (min {cfg.min_points})"
        return _roi(reason, box_min, box_max, bbox, n_raw=n_raw, pixels=keep, stamp=stamp)
    colors = _pixels_of(frame.color, rows + y0, cols + x0)
    points = pts.astype(np.float32)
    if cfg.voxel_size > 0 and n_raw:
        points, colors = _voxel_grid(points.T.astype(np.float64, order="C"), cfg.voxel_size, colors)
    return Roi(
        points=points,
        colors=colors,
        n_points_raw=n_raw,
        box_min=box_min,
        box_max=box_max,
        bbox=bbox,
        crop=np.zeros((0, 0, 3), np.uint8),
        mask=np.zeros((0, 0), np.uint8),
        scale=1.0,
        valid=True,
        pixels=keep,
        stamp=stamp,
    )


def _roi_2d(frame: RGBDFrame, roi: Roi, cfg: RoiConfig, what: str) -> Roi:
    _check_inputs(frame, cfg, what)
    if not isinstance(roi, Roi):
        raise ValueError(f"{what}: roi must be a Roi (from roi_3d), got {type(roi).__name__}")
    x0, y0, x1, y1 = roi.bbox
    if x0 >= x1 or y0 >= y1:
        return roi  # no box in the image: nothing to crop
    h, w = frame.depth.shape
    if x1 > w or y1 > h or roi.pixels.shape != (y1 - y0, x1 - x0):
        raise ValueError(f"{what}: roi bbox {roi.bbox} / pixels {roi.pixels.shape} do not fit this {w}x{h} frame")
    if roi.stamp != frame.stamp:
        raise ValueError(f"{what}: roi is from the frame stamped {roi.stamp}, not this one ({frame.stamp})")
    color = frame.color[y0:y1, x0:x1]
    keep = roi.pixels
    mask = keep.astype(np.uint8) * 255 if cfg.mask_2d else np.full(keep.shape, 255, np.uint8)
    if cfg.max_crop_side and max(keep.shape) > cfg.max_crop_side:
        crop, mask, scale = _downscale(color, mask, cfg.max_crop_side)  # new arrays: no copy of the frame's needed
    else:  # copy: never alias the frame's buffer
        crop, mask, scale = _upscale(color.copy(), mask, cfg.crop_min_side, cfg.max_crop_side)
    return replace(roi, crop=crop, mask=mask, scale=scale, has_crop=True)
