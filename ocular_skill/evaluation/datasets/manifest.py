"""The generic accuracy manifest (``MANIFEST.csv``) and the choice of reader for a dataset folder.

Generic ``MANIFEST.csv``, one row per view, paths relative to the manifest's folder:

- required: ``object`` (name), ``session`` (any text: views of one session were taken under the same
  background and light), ``view`` (an integer; the N learned views are spread over the object's views in
  this order), ``rgb`` (an 8-bit colour image: a crop of the object or a whole frame);
- optional: ``mask`` (same size as ``rgb``, non-zero = object), ``bbox`` (``x0 y0 x1 y1`` in ``rgb``'s pixels,
  x1/y1 exclusive: the object's box, clipped to the image when it runs off it), ``depth`` (same size as ``rgb``,
  registered to it, 0 = no data) with ``depth_scale`` (metres per depth unit, default 0.001: 16-bit
  millimetres) and ``fx``, ``fy``, ``cx``, ``cy`` (pixels, of the whole ``rgb`` image; all four are needed
  for the 3D cue). An empty optional cell is the same as a missing column; any other column is
  ignored, and named in the run's report (with a did-you-mean: ``msk`` -> ``mask``).

A row that cannot be used (bad number, missing file, empty box) is skipped and counted with its line.
:func:`open_dataset` picks the reader from the columns: LM-O's manifest (``rgb_path``, ``mask_path``,
``view_azimuth_deg_objframe``), CORe50's (``bbox350_xmin``), or this one.
"""

from __future__ import annotations

from pathlib import Path

from ocular_skill.evaluation.datasets.samples import (
    Dataset,
    Sample,
    Skipped,
    cell,
    check_row,
    clip_box,
    float_cell,
    image_size,
    int_cell,
    manifest_header,
    manifest_rows,
)
from ocular_skill.vocabulary import closest

REQUIRED = ("object", "session", "view", "rgb")
OPTIONAL = ("mask", "bbox", "depth", "depth_scale", "fx", "fy", "cx", "cy")


def _number(rec: dict[str, str], key: str) -> float | None:
    """An optional number column: None when empty."""
    return float_cell(rec, key) if cell(rec, key) else None


def _file(root: Path, rec: dict[str, str], key: str) -> Path | None:
    raw = cell(rec, key)
    if not raw:
        return None
    path = root / raw
    if not path.is_file():
        raise ValueError(f"{key} file {path} does not exist")
    return path


def _row(root: Path, rec: dict[str, str], where: str) -> Sample:
    check_row(rec, REQUIRED)
    name = (rec.get("object") or "").strip()
    session = (rec.get("session") or "").strip()
    if not name or not session:
        raise ValueError("empty object or session")
    view = int_cell(rec, "view")
    rgb = _file(root, rec, "rgb")
    if rgb is None:
        raise ValueError("empty rgb")
    size = image_size(rgb)
    if size is None:
        raise ValueError(f"rgb {rgb} is not a readable image")
    box, clipped = None, False
    raw_box = (rec.get("bbox") or "").strip()
    if raw_box:
        try:
            values = [float(v) for v in raw_box.replace(",", " ").replace(";", " ").split()]
        except ValueError:
            raise ValueError(f"column 'bbox': {raw_box!r} is not 4 numbers x0 y0 x1 y1") from None
        box, clipped = clip_box(values, *size)
    depth = _file(root, rec, "depth")
    scale = _number(rec, "depth_scale")
    if scale is not None and not scale > 0:
        raise ValueError(f"depth_scale must be > 0 metres per unit, got {scale}")
    k = [_number(rec, c) for c in ("fx", "fy", "cx", "cy")]
    if any(v is not None for v in k) and not all(v is not None for v in k):
        raise ValueError("fx, fy, cx, cy must be given together")
    intrinsics = tuple(float(v) for v in k if v is not None) if all(v is not None for v in k) else None
    if intrinsics is not None and not (intrinsics[0] > 0 and intrinsics[1] > 0):
        raise ValueError(f"fx and fy must be > 0, got {intrinsics[0]}, {intrinsics[1]}")
    return Sample(object=name, session=session, view=view, rgb=rgb, where=where, box=box,
                  mask=_file(root, rec, "mask"), depth=depth, depth_scale=0.001 if scale is None else scale,
                  intrinsics=intrinsics, order=float(view), clipped=clipped)  # type: ignore[arg-type]


def read_generic(root: str | Path) -> Dataset:
    """``root/MANIFEST.csv`` in the generic form (module doc). A column that is neither required nor optional
    is not used: it is listed in :attr:`Dataset.ignored_columns` (with the known column it likely misspells)."""
    root = Path(root)
    manifest = root / "MANIFEST.csv"
    out = Dataset(root.name, "manifest", root)
    for line, rec in manifest_rows(manifest, REQUIRED, "generic"):
        where = f"{manifest}:{line}"
        try:
            out.samples.append(_row(root, rec, where))
        except (TypeError, ValueError) as err:
            out.skipped.append(Skipped(where, str(err)))
    known = (*REQUIRED, *OPTIONAL)
    out.ignored_columns = {c: closest(c, known) for c in manifest_header(manifest) if c and c not in known}
    return out


def open_dataset(root: str | Path) -> Dataset:
    """The dataset in folder ``root``, read by the reader its ``MANIFEST.csv`` columns call for (module doc)."""
    root = Path(root)
    manifest = root / "MANIFEST.csv"
    if not manifest.is_file():
        raise FileNotFoundError(f"no MANIFEST.csv in {root}")
    columns = set(manifest_header(manifest))
    if {"rgb_path", "mask_path", "view_azimuth_deg_objframe"} <= columns:
        from ocular_skill.evaluation.datasets import lmo

        return lmo.read_dataset(root)
    if "bbox350_xmin" in columns:
        from ocular_skill.evaluation.datasets import core50

        return core50.read_dataset(root)
    return read_generic(root)
