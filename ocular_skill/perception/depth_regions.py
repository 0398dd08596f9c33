"""Telling a person-shaped region of a depth image from clutter: a head above shoulders on its top outline.

The test of step 3 of :mod:`ocular_skill.perception.depth_skeleton` (:func:`find_heads`), its thresholds, and
what the finder records of each candidate region (:class:`Region`, the image borders it touches).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HEAD_HALF = 0.10
"""Metres either side of a column in which it must be the highest of a region's outline to be a head's top."""
HEAD_BAND = 0.12
"""Metres below a head's top within which the outline is the head (its width is measured there)."""
TOP_NOISE = 0.03
"""Metres a head's outline may rise above its top's column elsewhere in its span (hair, sensor noise)."""
HEAD_WIDTH = (0.10, 0.30)
"""Metres a head may be wide (hair and a little noise included)."""
NECK_ROWS = (0.15, 0.30)
"""Metres below a head's top where its neck (or chin) is (hair makes a real head up to ~0.27 m tall)."""
NECK_PAD = 0.05
"""Metres either side of the head's span in which the neck is measured."""
NECK_OVER_HEAD = 0.9
"""The neck's row is at most this share of the head's width."""
SHOULDERS = (0.15, 0.35, 0.15, 0.45)
"""A head has a shoulder on one side at least: the outline 0.15-0.35 m beside it, 0.15-0.45 m below its top."""
SHOULDER_ROWS = (0.25, 0.55)
"""Metres below a head's top whose widest row (within the shoulders' reach of it) is the shoulders' width."""
SHOULDER_OVER_HEAD = 1.6
"""The shoulders are at least this many times as wide as the head."""
SOLIDITY = 0.9
"""Share of a head-and-shoulders block that is cells rather than small holes (a body is solid, clutter ragged)."""
OWN_HALF = 0.15
"""Metres either side of a head that are its own head, neck and trunk (not an arm beside it, not a neighbour)."""
FILL = 0.8
"""Share of its own rows (top to shoulders) a head needs filled between their outermost cells."""
TRUNK_CORE = (0.10, 0.30, 0.60)
"""The trunk's core under a head: within this many metres of its column, this far below its top (metres)."""
TRUNK_FILL = 0.8
"""Share of the trunk's core a person fills (people 0.86-1.0 in the tests' data, clutter 0.2-0.7)."""


@dataclass(frozen=True)
class Region:
    """One candidate region: its true area (m^2), median depth (m), how many heads above shoulders its outline has
    (people standing close or on one floor may be one region) and which borders of the image's valid depth it
    touches."""

    area: float
    depth: float
    heads: int
    borders: tuple[str, ...]

    @property
    def person(self) -> bool:
        """Whether the region is person-shaped (a head above shoulders at least)."""
        return self.heads > 0


def _valid_edges(data: np.ndarray) -> tuple[int, int, int, int]:
    """First and last grid column and first and last row holding any depth (the sensor's invalid border excluded)."""
    cols = np.flatnonzero(data.any(axis=0))
    rows = np.flatnonzero(data.any(axis=1))
    return int(cols[0]), int(cols[-1]), int(rows[0]), int(rows[-1])


def _borders(bbox: tuple[int, int, int, int], edges: tuple[int, int, int, int]) -> tuple[str, ...]:
    """The image borders (of valid depth) a region's bounding box touches, the bottom left out (legs end there)."""
    x0, y0, w, _ = bbox
    left, right, top, _ = edges
    out = []
    if x0 <= left + 1:
        out.append("left")
    if x0 + w - 1 >= right - 1:
        out.append("right")
    if y0 <= top + 1:
        out.append("top")
    return tuple(out)


def count_heads(block: np.ndarray, row_m: float, col_m: float, open_below: bool = False,
                in_front: np.ndarray | None = None, continued: np.ndarray | None = None) -> int:
    """How many heads above shoulders the top outline of a region's mask has (:func:`find_heads`)."""
    return len(find_heads(block, row_m, col_m, open_below, in_front, continued))


def find_heads(block: np.ndarray, row_m: float, col_m: float, open_below: bool = False,
               in_front: np.ndarray | None = None, continued: np.ndarray | None = None) -> list[int]:
    """The columns of the heads above shoulders along the top outline of a region's mask (its bounding box; module
    doc, step 3).

    ``row_m`` / ``col_m``: metres a grid row / column spans at the region's depth. A head is a column that is the
    highest of the outline within :data:`HEAD_HALF` either side, whose outline stays within :data:`HEAD_BAND` of
    it over :data:`HEAD_WIDTH`, with a shoulder (:data:`SHOULDERS`) on at least one side (a person half out of
    the frame shows one), a solid head and shoulders and a filled trunk core below. ``open_below``: the region is cut
    by the image's bottom, so the trunk may end there. ``in_front``: cells of the box not behind the region, which
    count for its trunk (an arm in front hides the trunk, and the cut along the arm may split a part of it off).
    ``continued``: per column, whether the surface goes on above the outline, which is then where the working
    range or a dropped floor ends, no head's top. Several people in one region give several heads."""
    h, w = block.shape
    has = block.any(axis=0)
    top = np.where(has, block.argmax(axis=0), h).astype(np.float64) * row_m  # metres below the box's top
    win = max(1, round(HEAD_HALF / col_m))
    padded = np.pad(top, win, constant_values=np.inf)
    lowest = np.lib.stride_tricks.sliding_window_view(padded, 2 * win + 1).min(axis=1)
    candidates = np.flatnonzero(has & (top <= lowest))
    near, far = max(1, round(SHOULDERS[0] / col_m)), max(1, round(SHOULDERS[1] / col_m))
    reach = round(HEAD_WIDTH[1] / col_m) + 1
    heads: list[int] = []
    c_next = 0
    for c in candidates.tolist():  # Python ints (the column arithmetic below types as int)
        if c < c_next or (continued is not None and continued[c]):
            continue  # inside the last candidate's span (a plateau or the same head), or no edge at all
        y0 = top[c]
        a, b = max(c - reach, 0), min(c + reach + 1, w)  # a head's span is narrower than this window
        inside = top[a:b] <= y0 + HEAD_BAND
        left, right = inside[c - a :: -1], inside[c - a :]
        lo = c - (int(np.argmin(left)) if not left.all() else c - a + 1) + 1
        hi = c + (int(np.argmin(right)) if not right.all() else b - c) - 1
        if (top[lo : hi + 1] < y0 - TOP_NOISE).any():
            continue  # something higher adjoins it (it is a shoulder beside a head): not a top
        c_next = hi + 1
        if not HEAD_WIDTH[0] <= (hi - lo + 1) * col_m <= HEAD_WIDTH[1]:
            continue
        head_w = (hi - lo + 1) * col_m
        # a neck under it: some row 0.15-0.3 m below its top narrower than the head (a ball on a box has none)
        r0, r1 = math.ceil((y0 + NECK_ROWS[0]) / row_m), int((y0 + NECK_ROWS[1]) / row_m) + 1
        pad = max(1, round(NECK_PAD / col_m))
        neck = block[r0:r1, max(lo - pad, 0) : hi + pad + 1]
        if neck.shape[0] == 0 or neck.sum(axis=1).min() * col_m > NECK_OVER_HEAD * head_w:
            continue
        beside = np.concatenate([top[max(c - far, 0) : max(c - near + 1, 0)], top[c + near : c + far + 1]])
        if not np.any((beside >= y0 + SHOULDERS[2]) & (beside <= y0 + SHOULDERS[3])):
            continue
        # and broad shoulders under it: the rows 0.25-0.55 m below its top, within the shoulders' reach of it
        r0, r1 = math.ceil((y0 + SHOULDER_ROWS[0]) / row_m), int((y0 + SHOULDER_ROWS[1]) / row_m) + 1
        rows = block[r0:r1, max(c - far, 0) : c + far + 1]
        if not (rows.size and rows.sum(axis=1).max() * col_m >= SHOULDER_OVER_HEAD * head_w):
            continue
        # solid, as a body is (sensor noise on clutter is ragged): from the top to the shoulders few small holes,
        # and its own head, neck and trunk filled between their outermost cells
        trunk = block if in_front is None else block | in_front  # an arm or object in front hides no body
        part = block[round(y0 / row_m) : r1, max(c - far, 0) : c + far + 1]
        half = max(1, round(OWN_HALF / col_m))
        own = trunk[round(y0 / row_m) : r1, max(c - half, 0) : c + half + 1]
        if not (_solidity(part) >= SOLIDITY and _fill(own) >= FILL):
            continue
        # and a trunk under the shoulders: the core below is filled (a region ending there is clutter, unless the
        # image ends there)
        r0, r1 = math.ceil((y0 + TRUNK_CORE[1]) / row_m), int((y0 + TRUNK_CORE[2]) / row_m) + 1
        half = max(1, round(TRUNK_CORE[0] / col_m))
        core = trunk[r0:r1, max(c - half, 0) : c + half + 1]
        expected = (core.shape[0] if open_below else max(r1 - r0, 1)) * core.shape[1]
        if expected and np.count_nonzero(core) >= TRUNK_FILL * expected:
            heads.append(int(c))
    return heads


def _fill(part: np.ndarray) -> float:
    """Cells over the span between the outermost cells of their row, summed over the rows with cells."""
    rows = part.any(axis=1)
    if not rows.any():
        return 0.0
    first = np.argmax(part, axis=1)
    last = part.shape[1] - 1 - np.argmax(part[:, ::-1], axis=1)
    return float(part.sum() / (last - first + 1)[rows].sum())


def _solidity(part: np.ndarray) -> float:
    """Cells over cells plus small holes (gaps of one or two cells between cells of a row) in a mask; wider gaps
    (between two people, beside an arm) do not count."""
    cells = int(np.count_nonzero(part))
    if cells == 0:
        return 0.0
    gap = ~part
    one = np.count_nonzero(part[:, :-2] & gap[:, 1:-1] & part[:, 2:])
    two = np.count_nonzero(part[:, :-3] & gap[:, 1:-2] & gap[:, 2:-1] & part[:, 3:])
    holes = one + 2 * two
    return cells / (cells + holes)
