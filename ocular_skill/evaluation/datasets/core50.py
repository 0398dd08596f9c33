"""Reader for the CORe50 frames in ``shared/data/core50``: real hand-held objects over several sessions.

``MANIFEST.csv`` lists colour (and a few depth) frames: mostly the official 128x128 crops centred on the object,
some 350x350 full frames with the official tracker box (``bbox350_*``), which :func:`load_crop` cuts out so every
frame becomes an object crop. The official boxes may run off the frame (a box starting at -1): they are clipped
to it; a box that keeps (almost) nothing of the frame is a bad row. Backgrounds and lighting change between
sessions and the hand covers part of the object. ``objects.csv`` maps ids to names and categories. Every error
names the file and its row (line number).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ocular_skill.evaluation.datasets.samples import (
    MANIFEST_ENCODING,
    Dataset,
    Sample,
    Skipped,
    check_row,
    clip_box,
    float_cell,
    int_cell,
    manifest_rows,
    upscale,
)

_REQUIRED = ("path", "session", "object", "frame", "width", "height", "modality")
_BOX = ("bbox350_xmin", "bbox350_ymin", "bbox350_xmax", "bbox350_ymax")


@dataclass(frozen=True)
class Core50Frame:
    """One colour frame. ``box`` is (xmin, ymin, xmax, ymax) in the frame's pixels for full frames, else None."""

    object_id: int
    name: str
    category: str
    session: int
    frame: int
    path: Path
    width: int
    height: int
    box: tuple[int, int, int, int] | None
    manifest: Path
    row: int

    @property
    def where(self) -> str:
        return f"{self.manifest}:{self.row}"


def read_objects(root: str | Path) -> dict[int, tuple[str, str]]:
    """``objects.csv``: object id -> (name, category)."""
    path = Path(root) / "objects.csv"
    if not path.is_file():
        raise FileNotFoundError(f"CORe50 object list not found: {path}")
    out: dict[int, tuple[str, str]] = {}
    with path.open(newline="", encoding=MANIFEST_ENCODING) as f:
        for line, rec in enumerate(csv.DictReader(f), start=2):
            try:
                out[int(rec["object_id"])] = (rec["name"].strip(), rec["category"].strip())
            except (KeyError, TypeError, ValueError) as err:
                raise ValueError(f"{path}:{line}: bad row ({err!r})") from None
    return out


def read_manifest(root: str | Path) -> list[Core50Frame]:
    """The colour frames of ``root/MANIFEST.csv`` (``root`` is the ``core50`` folder), in file order."""
    root = Path(root)
    names = read_objects(root)
    manifest = root / "MANIFEST.csv"
    frames: list[Core50Frame] = []
    for line, rec in manifest_rows(manifest, _REQUIRED, "CORe50"):
        if rec["modality"] is not None and rec["modality"].strip() != "color":
            continue
        try:
            check_row(rec, _REQUIRED)
            oid, w, h = int_cell(rec, "object"), int_cell(rec, "width"), int_cell(rec, "height")
            box = _box(rec, w, h)[0]
            if oid not in names:
                raise ValueError(f"object {oid} is not in objects.csv")
            name, category = names[oid]
            frames.append(
                Core50Frame(
                    object_id=oid,
                    name=name,
                    category=category,
                    session=int_cell(rec, "session"),
                    frame=int_cell(rec, "frame"),
                    path=root / rec["path"],
                    width=w,
                    height=h,
                    box=box,
                    manifest=manifest,
                    row=line,
                )
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{manifest}:{line}: bad row ({err})") from None
    return frames


def _box(rec: dict[str, str], w: int, h: int) -> tuple[tuple[int, int, int, int] | None, bool]:
    """The tracker box of a 350x350 frame clipped to it (and whether it was clipped); None for the 128x128 crops,
    which are already the box's window."""
    if (w, h) != (350, 350):
        return None, False
    check_row(rec, _BOX)
    return clip_box([float_cell(rec, k) for k in _BOX], w, h)


def read_dataset(root: str | Path) -> Dataset:
    """The colour frames as accuracy samples (sessions as they are, views ordered by frame number); a row that
    cannot be used (bad number, unknown object, missing file, a box with nothing inside the frame) is skipped and
    counted with its line, a box partly off the frame is clipped. CORe50's depth is 8-bit relative (brighter =
    nearer), not metric, so depth rows are not used (no 3D)."""
    root = Path(root)
    names = read_objects(root)
    manifest = root / "MANIFEST.csv"
    out = Dataset("core50", "core50", root)
    for line, rec in manifest_rows(manifest, _REQUIRED, "CORe50"):
        where = f"{manifest}:{line}"
        if rec["modality"] is not None and rec["modality"].strip() != "color":  # None: a short row, skipped below
            continue
        try:
            check_row(rec, _REQUIRED)
            oid, w, h = int_cell(rec, "object"), int_cell(rec, "width"), int_cell(rec, "height")
            if oid not in names:
                raise ValueError(f"object {oid} is not in objects.csv")
            box, clipped = _box(rec, w, h)
            path = root / (rec["path"] or "")
            if not path.is_file():
                raise ValueError(f"frame file {path} does not exist")
            frame = int_cell(rec, "frame")
            out.samples.append(Sample(object=names[oid][0], session=str(int_cell(rec, "session")), view=frame,
                                      rgb=path, where=where, box=box, order=float(frame), clipped=clipped))
        except (KeyError, TypeError, ValueError) as err:
            out.skipped.append(Skipped(where, str(err)))
    return out


def load_crop(frame: Core50Frame, min_side: int = 0) -> np.ndarray:
    """The frame's object crop as RGB HxWx3 uint8 (full 350x350 frames are cut to their tracker box), upscaled so
    its shorter side is at least ``min_side`` (as the ROI stage does)."""
    bgr = cv2.imread(str(frame.path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"{frame.where}: cannot read frame {frame.path}")
    if bgr.shape[:2] != (frame.height, frame.width):
        raise ValueError(f"{frame.where}: {frame.path} is {bgr.shape[1]}x{bgr.shape[0]}, manifest says "
                         f"{frame.width}x{frame.height}")
    if frame.box is not None:
        x0, y0, x1, y1 = frame.box
        bgr = bgr[y0:y1, x0:x1]
    return upscale(np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)), None, min_side)[0]


def sessions_by_object(frames: Sequence[Core50Frame]) -> dict[int, list[Core50Frame]]:
    """Frames grouped by object id, each list sorted by (session, frame)."""
    out: dict[int, list[Core50Frame]] = {}
    for fr in frames:
        out.setdefault(fr.object_id, []).append(fr)
    return {k: sorted(v, key=lambda f: (f.session, f.frame)) for k, v in sorted(out.items())}


def cross_session_split(frames: Sequence[Core50Frame]) -> tuple[dict[int, list[Core50Frame]], list[Core50Frame]]:
    """Learn every object from its first session's frames; query the objects' frames from all later sessions.

    Objects seen in one session only are still learned (they are distractors), but give no queries.
    """
    learned: dict[int, list[Core50Frame]] = {}
    queries: list[Core50Frame] = []
    for oid, frs in sessions_by_object(frames).items():
        first = frs[0].session
        learned[oid] = [f for f in frs if f.session == first]
        queries.extend(f for f in frs if f.session != first)
    return learned, queries
