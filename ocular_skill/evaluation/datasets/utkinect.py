"""Reader for the UTKinect-Action3D skeletons in ``shared/data/utkinect`` (Xia, Chen & Aggarwal, CVPRW 2012).

``joints_sXX_eYY.txt``: one row per skeleton, ``<frame index> x1 y1 z1 ... x20 y20 z20``: 20 Kinect SDK v1 joints
(:data:`~ocular_skill.perception.skeleton_formats.KINECT_V1_JOINTS` order) in metres, skeleton space (y up).
Frame indices count
the 30 fps RGB stream; skeleton rows come every 2-6 indices (~8-15 Hz effective) and an index sometimes appears twice in
a row. The two rows of a repeated index are different skeleton samples (they differ by 3-10 cm in the median, up to 1.4
m), both stamped with the RGB frame that was current when they arrived.
``actionLabel.txt``: a sequence name line (``s01_e01``) followed by ``action: start end`` lines (RGB frame
indices, inclusive; ``NaN NaN`` where the subject did not perform the action).

Every error names the file and line.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Literal

import numpy as np

from ocular_skill.perception.skeleton import from_kinect_v1
from ocular_skill.perception.skeleton_formats import KINECT_V1_JOINTS
from ocular_skill.types import Skeleton

UTKINECT_INDEX_RATE_HZ = 30.0
"""Nominal rate of the RGB frame indices the skeleton rows and action labels refer to."""

_N_VALUES = 1 + 3 * len(KINECT_V1_JOINTS)
_SEQUENCE = re.compile(r"^s\d+_e\d+$")
_JOINTS_FILE = re.compile(r"^joints_(s\d+_e\d+)\.txt$")


def sequence_name(path: str | Path) -> str:
    """``.../joints_s01_e02.txt`` -> ``s01_e02`` (the key used by :func:`read_action_labels`)."""
    m = _JOINTS_FILE.match(Path(path).name)
    if m is None:
        raise ValueError(f"{path}: not a UTKinect joints file name (expected joints_sXX_eYY.txt)")
    return m.group(1)


def frame_index(skeleton: Skeleton, rate_hz: float = UTKINECT_INDEX_RATE_HZ) -> int:
    """The RGB frame index a skeleton read by :func:`read_utkinect` came from (its stamp times the index rate)."""
    return round(skeleton.stamp * rate_hz)


def read_utkinect(
    path: str | Path,
    *,
    duplicates: Literal["last", "first", "all"] = "last",
    rate_hz: float = UTKINECT_INDEX_RATE_HZ,
) -> list[Skeleton]:
    """All skeletons of one ``joints_sXX_eYY.txt``, converted to the canonical optical frame, in file order.

    Stamps are ``frame index / rate_hz`` seconds (the 30 Hz index rate, not the skeleton rate). A repeated
    index keeps, by default, only its ``"last"`` row: the newest skeleton when that RGB frame was taken, which
    keeps stamps strictly increasing (windowing, velocities and debouncing by time need that). ``"first"`` keeps
    the older row; ``"all"`` keeps both (equal stamps). The files carry no tracking state, so every joint has
    confidence 1.0. Indices must not decrease.
    """
    path = Path(path)
    if duplicates not in ("last", "first", "all"):
        raise ValueError(f"duplicates must be 'last', 'first' or 'all', got {duplicates!r}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read file: {exc.strerror or exc}") from None
    rows: list[tuple[int, np.ndarray]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        tokens = line.split()
        if not tokens:
            continue
        where = f"{path}:{lineno}"
        if len(tokens) != _N_VALUES:
            raise ValueError(
                f"{where}: expected a frame index and {_N_VALUES - 1} numbers (20 joints x y z), "
                f"got {len(tokens)} values"
            )
        try:
            index = int(tokens[0])
        except ValueError:
            raise ValueError(f"{where}: frame index must be a non-negative integer, got {tokens[0]!r}") from None
        if index < 0:
            raise ValueError(f"{where}: frame index must be a non-negative integer, got {index}")
        try:
            values = np.array([float(t) for t in tokens[1:]])
        except ValueError as exc:
            raise ValueError(f"{where}: joint coordinates must be numbers ({exc})") from None
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            joint = KINECT_V1_JOINTS[bad // 3]
            raise ValueError(f"{where}: joint {joint} coordinate {'xyz'[bad % 3]} is not finite ({tokens[1 + bad]})")
        if rows and index < rows[-1][0]:
            raise ValueError(f"{where}: frame index {index} after {rows[-1][0]}; indices must not decrease")
        if rows and index == rows[-1][0] and duplicates != "all":
            if duplicates == "last":
                rows[-1] = (index, values)
            continue
        rows.append((index, values))
    if not rows:
        raise ValueError(f"{path}: no skeleton rows")
    return [from_kinect_v1(v.reshape(len(KINECT_V1_JOINTS), 3), i / rate_hz) for i, v in rows]


def read_action_labels(path: str | Path) -> dict[str, dict[str, tuple[int, int]]]:
    """``actionLabel.txt`` -> {sequence: {action: (start, end)}}, frame indices inclusive, file order.

    Actions labelled ``NaN NaN`` (not performed in that sequence) are left out.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read file: {exc.strerror or exc}") from None
    labels: dict[str, dict[str, tuple[int, int]]] = {}
    current: str | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        where = f"{path}:{lineno}"
        if not line:
            continue
        if ":" not in line:
            if not _SEQUENCE.match(line):
                raise ValueError(f"{where}: expected a sequence name like 's01_e01' or 'action: start end': {line!r}")
            if line in labels:
                raise ValueError(f"{where}: sequence {line} appears twice")
            current = line
            labels[current] = {}
            continue
        if current is None:
            raise ValueError(f"{where}: action line before any sequence name")
        action, _, rest = line.partition(":")
        action = action.strip()
        parts = rest.split()
        if not action or len(parts) != 2:
            raise ValueError(f"{where}: expected 'action: start end', got {line!r}")
        if action in labels[current]:
            raise ValueError(f"{where}: action '{action}' appears twice in {current}")
        if parts[0] == "NaN" and parts[1] == "NaN":
            continue
        try:
            start, end = int(parts[0]), int(parts[1])
        except ValueError:
            raise ValueError(f"{where}: start and end must be integers (or both NaN), got {rest.strip()!r}") from None
        if start < 0 or end < start:
            raise ValueError(f"{where}: interval [{start}, {end}] is empty or negative")
        labels[current][action] = (start, end)
    if not labels:
        raise ValueError(f"{path}: no sequences")
    return labels
