"""A replay bag built from REAL public sensor data, for tests and a replay demonstration.

What goes in (all read from ``shared_data_root``, nothing is copied into the repository):

- skeleton: real Kinect v1 joints of one UTKinect-Action3D sequence (Xia, Chen & Aggarwal, CVPRW 2012; research
  use), the rows inside the labelled interval of ``action`` (default ``push``: an arm stretched forward) plus
  ``pad_s`` either side, converted to the canonical optical frame by
  :func:`~ocular_skill.evaluation.datasets.utkinect.read_utkinect` and written as Azure Kinect K4ABT MarkerArrays
  (canonical joints at their K4ABT indices,
  :data:`~ocular_skill.perception.skeleton_formats.K4ABT_INDEX`) or TF (``skeleton_format``).
  UTKinect's frame indices count its 30 fps RGB stream, so each skeleton row is stamped with the 30 Hz frame it
  belongs to (``index / 30`` s, UTKinect's own clock) and written only there: the ~8-15 Hz skeleton stays at its
  real rate and the reader's nearest-earlier rule gives the frames in between the latest row.
- RGB-D: the three real consecutive Kinect frames of PCL's ``grabber_sequences/tiff`` (BSD-3; RGB TIFF + 16-bit
  depth TIFF, millimetres: ``z_multiplication_factor`` 0.001 in the ``pclzf/*.xml`` beside them), cycled over
  the frames (the scene is static), with the intrinsics from those XML files (fx = fy = 525, cx = 320, cy = 240;
  the shared data README says 319.5/239.5, the XML files are the frames' own record and are used). The XML gives
  the same intrinsics for rgb and depth, i.e. the depth is registered to the colour image.
- ground truth (``with_truth``): ``gesture = "learn"`` inside UTKinect's labelled ``action`` interval and
  ``"none"`` in the padding, ``object = None`` (nothing is held). This is UTKinect's action label used as a proxy
  for OCULAR's "arm stretched" gesture, not an OCULAR annotation.

HONESTLY: the skeleton and the images are from different recordings (a person 2-3 m away in UTKinect's room; a
desk scene ~0.9 m away in PCL's), so the hand does not project onto anything meaningful in the images. The bag
exercises the format path end to end on real sensor data (real depth noise and holes, real colour, real joint
jitter and skeleton rate), not the perception.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from ocular_skill.bag.common import BagTopics
from ocular_skill.bag.writer import BagWriter, SkeletonFormat
from ocular_skill.evaluation.datasets.utkinect import (
    UTKINECT_INDEX_RATE_HZ,
    frame_index,
    read_action_labels,
    read_utkinect,
)
from ocular_skill.session import Truth
from ocular_skill.types import CameraIntrinsics

PCL_FRAMES = (
    "frame_20121214T142255.814212",
    "frame_20121214T142256.068683",
    "frame_20121214T142256.332395",
)
"""The three PCL grabber frames (``tiff/<name>_rgb.tiff``, ``tiff/<name>_depth.tiff``, ``pclzf/<name>.xml``)."""


def _xml_intrinsics(path: Path, width: int, height: int) -> tuple[CameraIntrinsics, float]:
    """(colour intrinsics, depth metres per unit) from a PCL grabber XML; the depth section must match the colour."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read file: {exc.strerror or exc}") from None
    body = text.split("?>", 1)[1] if text.lstrip().startswith("<?xml") else text
    try:
        root = ET.fromstring(f"<frame>{body}</frame>")  # the file has two top-level elements, <rgb> and <depth>
    except ET.ParseError as exc:
        raise ValueError(f"{path}: not valid XML: {exc}") from None
    values: dict[str, list[float]] = {}
    for section in ("rgb", "depth"):
        node = root.find(section)
        if node is None:
            raise ValueError(f"{path}: no <{section}> element")
        tags = ("focal_length_x", "focal_length_y", "principal_point_x", "principal_point_y")
        try:
            values[section] = [float(node.findtext(tag) or "nan") for tag in tags]
        except ValueError as exc:
            raise ValueError(f"{path}: <{section}> intrinsics are not numbers: {exc}") from None
        if not np.all(np.isfinite(values[section])):
            raise ValueError(f"{path}: <{section}> lacks one of {', '.join(tags)}")
    if values["rgb"] != values["depth"]:
        raise ValueError(f"{path}: depth intrinsics {values['depth']} differ from rgb {values['rgb']}: not registered")
    factor = float(root.findtext("depth/z_multiplication_factor") or "nan")
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"{path}: <depth><z_multiplication_factor> must be a positive number")
    fx, fy, cx, cy = values["rgb"]
    return CameraIntrinsics(fx, fy, cx, cy, width, height), factor


def load_pcl_frames(shared_data_root: str | Path) -> list[tuple[np.ndarray, np.ndarray, CameraIntrinsics]]:
    """The three real PCL grabber frames as (RGB uint8, depth float32 metres, intrinsics)."""
    base = Path(shared_data_root) / "pcl" / "grabber_sequences"
    out = []
    for name in PCL_FRAMES:
        rgb_path, depth_path = base / "tiff" / f"{name}_rgb.tiff", base / "tiff" / f"{name}_depth.tiff"
        for p in (rgb_path, depth_path):
            if not p.is_file():
                raise FileNotFoundError(f"{p}: PCL grabber frame missing (is shared_data_root right?)")
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        if bgr is None or raw is None:
            raise ValueError(f"{rgb_path if bgr is None else depth_path}: cannot decode TIFF")
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise ValueError(f"{depth_path}: expected a 16-bit single-channel depth TIFF, got {raw.dtype} {raw.shape}")
        if bgr.shape[:2] != raw.shape:
            raise ValueError(f"{rgb_path}: colour {bgr.shape[:2]} and depth {raw.shape} sizes differ")
        k, factor = _xml_intrinsics(base / "pclzf" / f"{name}.xml", raw.shape[1], raw.shape[0])
        depth = raw.astype(np.float32) * np.float32(factor)
        out.append((cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth, k))
    return out


def build_real_bag(
    out_path: str | Path,
    shared_data_root: str | Path,
    *,
    sequence: str = "s01_e01",
    action: str = "push",
    pad_s: float = 1.0,
    storage: Literal["mcap", "sqlite3"] = "mcap",
    skeleton_format: SkeletonFormat = "markers",
    depth_encoding: Literal["16UC1", "32FC1"] = "16UC1",
    with_truth: bool = True,
    topics: BagTopics | None = None,
) -> Path:
    """Write the real-data bag described in the module docstring to ``out_path`` (a new path); returns it.

    Frames run at UTKinect's 30 Hz index rate from the first skeleton row at or after ``start - pad_s`` to the last
    at or before ``end + pad_s`` of the ``action`` interval of ``sequence``.
    """
    root = Path(shared_data_root)
    out = Path(out_path)
    if not (np.isfinite(pad_s) and pad_s >= 0):
        raise ValueError(f"pad_s must be a number of seconds >= 0, got {pad_s!r}")
    ut = root / "utkinect"
    labels = read_action_labels(ut / "actionLabel.txt")
    if sequence not in labels:
        raise ValueError(f"{ut / 'actionLabel.txt'}: no sequence '{sequence}'; sequences: {', '.join(labels)}")
    if action not in labels[sequence]:
        raise ValueError(
            f"{ut / 'actionLabel.txt'}: sequence {sequence} has no '{action}' interval; "
            f"actions: {', '.join(labels[sequence])}"
        )
    start, end = labels[sequence][action]
    pad = round(pad_s * UTKINECT_INDEX_RATE_HZ)
    rows = {frame_index(s): s for s in read_utkinect(ut / f"joints_{sequence}.txt")}
    segment = sorted(i for i in rows if start - pad <= i <= end + pad)
    if not segment:
        raise ValueError(f"{ut / f'joints_{sequence}.txt'}: no skeleton rows in [{start - pad}, {end + pad}]")
    images = load_pcl_frames(root)
    custom = {
        "ocular.source": (
            f"REAL data, two unrelated recordings: UTKinect-Action3D {sequence} '{action}' joints (frames "
            f"{segment[0]}-{segment[-1]}) and PCL grabber_sequences/tiff RGB-D frames cycled; skeleton and images "
            "do not show the same scene"
        )
    }
    with BagWriter(
        out,
        topics or BagTopics(),
        storage=storage,
        skeleton_format=skeleton_format,
        depth_encoding=depth_encoding,
        custom_data=custom,
    ) as writer:
        for n, index in enumerate(range(segment[0], segment[-1] + 1)):
            stamp = index / UTKINECT_INDEX_RATE_HZ
            color, depth, k = images[n % len(images)]
            writer.write_color(color, stamp)
            writer.write_depth(depth, stamp)
            writer.write_camera_info(k, stamp)
            if index in rows:
                writer.write_skeletons([rows[index]], stamp)
            if with_truth:
                writer.write_truth(Truth(object=None, gesture="learn" if start <= index <= end else "none"), stamp)
    return out
