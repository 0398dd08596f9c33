"""Reader for the Linemod-Occluded crops in ``shared/data/lmo`` (8 texture-poor objects, ~90 views each).

``MANIFEST.csv`` has one row per (object, view): the colour crop of the visible part, a mask rendered from the
CAD model and ground-truth pose, the view direction in the object frame and the visible fraction. Crops are RGB
uint8, masks uint8 0/255. Every error names the manifest file and its row (line number).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ocular_skill.evaluation.datasets.samples import (
    Dataset,
    Sample,
    Skipped,
    check_row,
    float_cell,
    int_cell,
    manifest_rows,
)
from ocular_skill.evaluation.datasets.samples import upscale as upscale  # re-exported: core50, benchmarks

_REQUIRED = ("object", "view", "rgb_path", "mask_path", "view_azimuth_deg_objframe", "visib_fract")


@dataclass(frozen=True)
class LmoView:
    """One manifest row: a view of one object. ``row`` is its line in the manifest (header = line 1)."""

    object: str
    view: int
    crop_path: Path
    mask_path: Path
    azimuth_deg: float
    elevation_deg: float
    visib_fract: float
    manifest: Path
    row: int

    @property
    def where(self) -> str:
        return f"{self.manifest}:{self.row}"


def read_manifest(root: str | Path) -> list[LmoView]:
    """All rows of ``root/MANIFEST.csv`` (``root`` is the ``lmo`` folder), in file order."""
    manifest = Path(root) / "MANIFEST.csv"
    views: list[LmoView] = []
    for line, rec in manifest_rows(manifest, _REQUIRED, "LM-O"):
        try:
            check_row(rec, _REQUIRED)
            views.append(
                LmoView(
                    object=rec["object"].strip(),
                    view=int_cell(rec, "view"),
                    crop_path=manifest.parent / rec["rgb_path"],
                    mask_path=manifest.parent / rec["mask_path"],
                    azimuth_deg=float_cell(rec, "view_azimuth_deg_objframe"),
                    elevation_deg=float_cell(rec, "view_elevation_deg_objframe", float("nan")),
                    visib_fract=float_cell(rec, "visib_fract"),
                    manifest=manifest,
                    row=line,
                )
            )
        except (TypeError, ValueError) as err:
            raise ValueError(f"{manifest}:{line}: bad row ({err})") from None
        if not views[-1].object:
            raise ValueError(f"{manifest}:{line}: empty object name")
    return views


def read_dataset(root: str | Path) -> Dataset:
    """``root/MANIFEST.csv`` as accuracy samples (one session, views ordered by azimuth); a row with a bad number,
    an empty name or a missing crop or mask file is skipped and counted with its line, never fatal."""
    root = Path(root)
    manifest = root / "MANIFEST.csv"
    out = Dataset("lmo", "lmo", root)
    for line, rec in manifest_rows(manifest, _REQUIRED, "LM-O"):
        where = f"{manifest}:{line}"
        try:
            check_row(rec, _REQUIRED)
            name = (rec["object"] or "").strip()
            if not name:
                raise ValueError("empty object name")
            crop, mask = root / (rec["rgb_path"] or ""), root / (rec["mask_path"] or "")
            for what, path in (("crop", crop), ("mask", mask)):
                if not path.is_file():
                    raise ValueError(f"{what} file {path} does not exist")
            sample = Sample(object=name, session=(rec.get("source") or "lmo").strip(), view=int_cell(rec, "view"),
                            rgb=crop, mask=mask, where=where, order=float_cell(rec, "view_azimuth_deg_objframe"),
                            visib_fract=float_cell(rec, "visib_fract"))
        except (TypeError, ValueError) as err:
            out.skipped.append(Skipped(where, str(err)))
            continue
        out.samples.append(sample)
    return out


def load_view(view: LmoView, min_side: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(RGB crop HxWx3 uint8, mask HxW uint8 0/255) of a view, upscaled to ``min_side`` if it is smaller."""
    bgr = cv2.imread(str(view.crop_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"{view.where}: cannot read crop {view.crop_path}")
    mask = cv2.imread(str(view.mask_path), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise FileNotFoundError(f"{view.where}: cannot read mask {view.mask_path}")
    if mask.shape != bgr.shape[:2]:
        raise ValueError(f"{view.where}: mask {view.mask_path} is {mask.shape[::-1]}, crop is {bgr.shape[1::-1]}")
    crop = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    mask = np.where(mask > 0, 255, 0).astype(np.uint8)
    big, big_mask = upscale(crop, mask, min_side)
    return big, mask if big_mask is None else big_mask


def by_object(views: Sequence[LmoView]) -> dict[str, list[LmoView]]:
    """Views grouped by object (objects in first-seen order, views in manifest order)."""
    out: dict[str, list[LmoView]] = {}
    for v in views:
        out.setdefault(v.object, []).append(v)
    return out


def spread_over_azimuth(views: Sequence[LmoView], n: int) -> list[LmoView]:
    """``n`` of the views evenly spread over azimuth (deterministic): sort by azimuth, take every len/n-th."""
    if n <= 0:
        raise ValueError(f"spread_over_azimuth: n must be >= 1, got {n}")
    ordered = sorted(views, key=lambda v: (v.azimuth_deg, v.view))
    if n >= len(ordered):
        return ordered
    return [ordered[(i * len(ordered)) // n] for i in range(n)]


def learn_query_split(views: Sequence[LmoView], n_learn: int) -> tuple[dict[str, list[LmoView]], list[LmoView]]:
    """Per object, ``n_learn`` views spread over azimuth to learn from; every other view is a query."""
    learned = {obj: spread_over_azimuth(vs, n_learn) for obj, vs in by_object(views).items()}
    taken = {(v.object, v.view) for vs in learned.values() for v in vs}
    return learned, [v for v in views if (v.object, v.view) not in taken]
