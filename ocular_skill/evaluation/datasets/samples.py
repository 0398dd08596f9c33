"""One form for every accuracy dataset: :class:`Sample` rows, the rows skipped (with file and line), and loading.

Each reader (``lmo``, ``core50``, the generic ``manifest``) turns its rows into :class:`Sample` s. A row that
cannot be used never aborts a run: a box partly off the image is clipped (:func:`clip_box`), anything else
(unreadable number, missing file, empty box, unknown object) becomes a :class:`Skipped` with its
``file:line`` and the reason, counted in :attr:`Dataset.skipped`. :func:`load_sample` gives what the ROI stage
would: an RGB crop, the object mask (None when the dataset has none) and, with metric depth and intrinsics, the
ROI's 3D points in metres.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ocular_skill.config import RoiConfig
from ocular_skill.perception.roi import voxel_downsample
from ocular_skill.types import CameraIntrinsics

MIN_BOX_SIDE = 4
"""Pixels: a box narrower than this after clipping holds no usable crop and its row is skipped."""


@dataclass(frozen=True)
class Skipped:
    """A row left out of a run: ``where`` is ``file:line`` (header = line 1), ``reason`` why in words."""

    where: str
    reason: str

    def __str__(self) -> str:
        return f"{self.where}: {self.reason}"


@dataclass(frozen=True)
class Sample:
    """One usable row: a view of ``object`` in ``session``.

    ``rgb`` is the colour image (a crop or a whole frame); ``box`` (x0, y0, x1, y1, x1/y1 exclusive, already
    clipped to the image) cuts the object out of it, None = the whole image. ``mask`` (same size as ``rgb``,
    non-zero = object) and ``depth`` (same size, ``depth_scale`` metres per unit, 0 = no data) are optional;
    ``intrinsics`` are those of the whole ``rgb`` image (needed for 3D). ``order`` sorts the views of one
    object (LM-O: azimuth; others: the view number) when N views are spread over them. ``clipped`` says the
    box was clipped to the image.
    """

    object: str
    session: str
    view: int
    rgb: Path
    where: str
    box: tuple[int, int, int, int] | None = None
    mask: Path | None = None
    depth: Path | None = None
    depth_scale: float = 0.001
    intrinsics: tuple[float, float, float, float] | None = None
    order: float = 0.0
    visib_fract: float | None = None
    clipped: bool = False

    @property
    def has_depth(self) -> bool:
        return self.depth is not None and self.intrinsics is not None

    @property
    def key(self) -> str:
        """A stable identity of the row (file and box): what descriptor caches are keyed by."""
        return f"{self.rgb}|{self.mask}|{self.depth}|{self.box}|{self.depth_scale}|{self.intrinsics}"


@dataclass
class Dataset:
    """A dataset read for the accuracy benchmark: its usable samples and every skipped row (``kind``: which
    reader made it)."""

    name: str
    kind: str
    root: Path
    samples: list[Sample] = field(default_factory=list)
    skipped: list[Skipped] = field(default_factory=list)
    learn_session: str | None = None  # the session objects are learned in (cross protocol), None: every one in turn
    ignored_columns: dict[str, str | None] = field(default_factory=dict)
    """Header columns the reader does not use -> the known column closest to it (a likely misspelling) or None."""

    @property
    def objects(self) -> list[str]:
        return sorted({s.object for s in self.samples})

    @property
    def sessions(self) -> list[str]:
        return sorted({s.session for s in self.samples})

    @property
    def has_depth(self) -> bool:
        return any(s.has_depth for s in self.samples)

    @property
    def clipped(self) -> int:
        return sum(s.clipped for s in self.samples)

    def columns(self) -> dict[str, Any]:
        """What the samples carry, for the run's report: how many have a mask, a box, depth usable for 3D (with
        intrinsics), depth without intrinsics (no 3D), neither mask nor depth (masked by the benchmark's
        foreground method), and the ignored header columns (:attr:`ignored_columns`)."""
        return {
            "with_mask": sum(s.mask is not None for s in self.samples),
            "with_box": sum(s.box is not None for s in self.samples),
            "with_depth": sum(s.has_depth for s in self.samples),
            "depth_without_intrinsics": sum(s.depth is not None and s.intrinsics is None for s in self.samples),
            "foreground_masked": sum(s.mask is None and not s.has_depth for s in self.samples),
            "ignored": [{"column": c, "did_you_mean": near} for c, near in self.ignored_columns.items()],
        }



MANIFEST_ENCODING = "utf-8-sig"
"""How every ``MANIFEST.csv`` is opened: UTF-8, with or without the BOM Excel writes ("CSV UTF-8")."""


def _check_separator(manifest: Path, header: Sequence[str]) -> None:
    """ValueError when the header is one column holding a ``;`` or a tab: the file is not comma-separated."""
    if len(header) == 1:
        for sep, name in ((";", "';'"), ("\t", "tab")):
            if sep in header[0]:
                raise ValueError(f"{manifest}:1: the header is one column {header[0]!r}: MANIFEST.csv must be "
                                 f"comma-separated, not {name}-separated")


def manifest_header(manifest: Path) -> list[str]:
    """The column names of ``manifest``'s header, stripped of surrounding spaces (a BOM is no part of them)."""
    with manifest.open(newline="", encoding=MANIFEST_ENCODING) as f:
        return [c.strip() for c in next(csv.reader(f), [])]


def manifest_rows(manifest: Path, required: Sequence[str], what: str) -> Iterator[tuple[int, dict[str, str]]]:
    """The rows of a dataset's ``MANIFEST.csv`` with their line numbers (the header is line 1), once the file is
    there and has every ``required`` column: a missing file or column is an error naming the file. A UTF-8 BOM
    is skipped and the column names are stripped of surrounding spaces (``object, session``); a file separated by
    ``;`` or tabs is an error saying so."""
    if not manifest.is_file():
        raise FileNotFoundError(f"{what} manifest not found: {manifest}")
    with manifest.open(newline="", encoding=MANIFEST_ENCODING) as f:
        reader = csv.DictReader(f)
        header = [c.strip() for c in reader.fieldnames or ()]
        reader.fieldnames = header
        missing = [c for c in required if c not in header]
        if missing:
            _check_separator(manifest, header)
            raise ValueError(f"{manifest}:1: missing column(s) {', '.join(missing)} (required: {', '.join(required)})")
        yield from enumerate(reader, start=2)


def check_row(rec: dict[str, str], required: Sequence[str]) -> None:
    """ValueError when the row has fewer fields than the header, so that a ``required`` column is missing: says
    how many fields it has and which columns (a short row that only lacks optional columns is fine: empty)."""
    missing = [c for c in required if c in rec and rec[c] is None]  # csv.DictReader fills a short row with None
    if missing:
        header = [k for k in rec if k is not None]
        fields = sum(rec[k] is not None for k in header)
        raise ValueError(f"the row has {fields} field(s), the header {len(header)}: no column "
                         + ", ".join(repr(c) for c in missing))


def cell(rec: dict[str, str], column: str) -> str:
    """The stripped text of ``column`` ("" when the row is too short or the header lacks it)."""
    return (rec.get(column) or "").strip()


def int_cell(rec: dict[str, str], column: str) -> int:
    """``column`` as an integer; ValueError naming the column and the value otherwise."""
    raw = cell(rec, column)
    try:
        return int(raw)
    except ValueError:
        raise ValueError(f"column {column!r}: {raw!r} is not an integer") from None


def float_cell(rec: dict[str, str], column: str, default: float | None = None) -> float:
    """``column`` as a number (``default`` when empty, if given); ValueError naming the column and the value."""
    raw = cell(rec, column)
    if not raw and default is not None:
        return default
    try:
        return float(raw)
    except ValueError:
        raise ValueError(f"column {column!r}: {raw!r} is not a number") from None


def clip_box(box: Sequence[float], width: int, height: int) -> tuple[tuple[int, int, int, int], bool]:
    """(x0, y0, x1, y1) rounded to whole pixels and clipped to a ``width`` x ``height`` image, and whether it was
    clipped. ValueError when it is not four finite numbers, is inverted, or keeps less than
    :data:`MIN_BOX_SIDE` pixels a side inside the image (wholly or almost wholly off it)."""
    if len(box) != 4 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in box):
        raise ValueError(f"box must be 4 finite numbers x0 y0 x1 y1, got {list(box)}")
    x0, y0, x1, y1 = (round(v) for v in box)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"box {(x0, y0, x1, y1)} is empty or inverted (x1 <= x0 or y1 <= y0)")
    cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(width, x1), min(height, y1)
    if cx1 - cx0 < MIN_BOX_SIDE or cy1 - cy0 < MIN_BOX_SIDE:
        raise ValueError(f"box {(x0, y0, x1, y1)} keeps less than {MIN_BOX_SIDE} px a side of the {width}x{height} "
                         f"image")
    clipped = (cx0, cy0, cx1, cy1) != (x0, y0, x1, y1)
    return (cx0, cy0, cx1, cy1), clipped


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of an image file, None if it cannot be read."""
    im = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return None if im is None else (int(im.shape[1]), int(im.shape[0]))


@dataclass(frozen=True)
class Loaded:
    """A sample as the ROI stage would give it: ``crop`` RGB uint8, ``mask`` uint8 0/255 or None (no mask in the
    data), ``points`` Nx3 float32 metres after voxel downsampling (None without depth), ``n_points_raw``."""

    crop: np.ndarray
    mask: np.ndarray | None
    points: np.ndarray | None
    n_points_raw: int = 0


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


def _read(path: Path, flags: int, what: str) -> np.ndarray:
    im = cv2.imread(str(path), flags)
    if im is None:
        raise FileNotFoundError(f"cannot read {what} {path}")
    return im


def _depth_mask(depth_m: np.ndarray, roi: RoiConfig) -> np.ndarray:
    """Pixels whose depth is within the ROI box's depth range around the crop centre's depth: the tree keeps the
    points in ``hand z - half_size z .. hand z + background_margin``; here the centre's median depth stands for
    the hand's."""
    h, w = depth_m.shape
    centre = depth_m[h // 3 : max(h // 3 + 1, 2 * h // 3), w // 3 : max(w // 3 + 1, 2 * w // 3)]
    valid = centre[centre > 0]
    if valid.size == 0:
        return np.zeros((h, w), bool)
    z0 = float(np.median(valid))
    return (depth_m > 0) & (depth_m >= z0 - roi.half_size[2]) & (depth_m <= z0 + roi.background_margin)


DEPTH_RANGE = (0.1, 20.0)
"""Metres the median valid depth of a crop must lie in: beyond what RGB-D cameras measure, the scale is wrong."""


def load_sample(sample: Sample, roi: RoiConfig) -> Loaded:
    """Crop, mask and (with depth) 3D points of ``sample``; errors name the file, not the row: the caller adds
    ``sample.where`` once (as a :class:`Skipped`).

    The crop is cut to ``box`` and upscaled to ``roi.crop_min_side`` like the ROI stage. With depth and
    intrinsics, the points are the crop's pixels inside the mask (or, without a mask, inside the depth range of
    the ROI box around the crop centre's depth, which then also becomes the mask) back-projected with the
    intrinsics and voxel-downsampled with ``roi.voxel_size``.
    """
    bgr = _read(sample.rgb, cv2.IMREAD_COLOR, "image")
    h, w = bgr.shape[:2]
    x0, y0, x1, y1 = sample.box if sample.box is not None else (0, 0, w, h)
    if x1 > w or y1 > h:
        raise ValueError(f"box {sample.box} exceeds the {w}x{h} image {sample.rgb}")
    rgb = np.ascontiguousarray(cv2.cvtColor(bgr[y0:y1, x0:x1], cv2.COLOR_BGR2RGB))
    mask = None
    if sample.mask is not None:
        m = _read(sample.mask, cv2.IMREAD_GRAYSCALE, "mask")
        if m.shape != (h, w):
            raise ValueError(f"mask {sample.mask} is {m.shape[1]}x{m.shape[0]}, image is {w}x{h}")
        mask = np.where(m[y0:y1, x0:x1] > 0, 255, 0).astype(np.uint8)
        if not mask.any():  # an empty mask would describe nothing: a wrong file or an object out of the box
            raise ValueError(f"mask {sample.mask} marks no pixel of the object" + (f" inside box {sample.box}"
                                                                                  if sample.box is not None else ""))
    points = None
    n_raw = 0
    if sample.depth is not None and sample.intrinsics is not None:
        d = _read(sample.depth, cv2.IMREAD_UNCHANGED, "depth")
        if d.ndim == 3:
            d = d[:, :, 0]
        if d.shape != (h, w):
            raise ValueError(f"depth {sample.depth} is {d.shape[1]}x{d.shape[0]}, image is {w}x{h}")
        depth_m = d[y0:y1, x0:x1].astype(np.float32) * np.float32(sample.depth_scale)
        valid = depth_m[depth_m > 0]
        if valid.size and not DEPTH_RANGE[0] <= float(np.median(valid)) <= DEPTH_RANGE[1]:
            raise ValueError(f"depth {sample.depth}: median {float(np.median(valid)):.3g} m with depth_scale "
                             f"{sample.depth_scale:g}, outside what an RGB-D camera sees ({DEPTH_RANGE[0]:g}-"
                             f"{DEPTH_RANGE[1]:g} m): is depth_scale right (0.001 for millimetres)?")
        keep = (mask > 0) & (depth_m > 0) if mask is not None else _depth_mask(depth_m, roi)
        if mask is None:
            mask = np.where(keep, 255, 0).astype(np.uint8)
        fx, fy, cx, cy = sample.intrinsics
        k = CameraIntrinsics(fx, fy, cx - x0, cy - y0, x1 - x0, y1 - y0)
        cloud = k.depth_to_points(depth_m)[keep]
        cloud = cloud[np.all(np.isfinite(cloud), axis=1)]
        n_raw = int(cloud.shape[0])
        points = voxel_downsample(cloud, roi.voxel_size)[0] if roi.voxel_size > 0 and n_raw else cloud
        points = points.astype(np.float32)
    crop, mask = upscale(rgb, mask, roi.crop_min_side)
    return Loaded(crop, mask, points, n_raw)
