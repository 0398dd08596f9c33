"""The stamp of a serialised ``visualization_msgs/MarkerArray`` without deserialising it (the live source's hot path).

:func:`marker_array_stamp_ns` reads the header stamp of the first marker the decoder
(:func:`~ocular_skill.messages.skeletons.skeletons_from_markers`) takes for its stamp: the first joint ADD marker. Not
simply the first marker's: publishers that clear old markers put a ``DELETEALL`` first, its header stamp left 0
(the usual RViz habit), and an array read as stamped 0 is "at or before" every frame. Skipping a marker walks its
variable-length fields (12 strings and sequences), so arrays with more than :data:`SCAN_LIMIT` markers
before their first joint ADD marker are left unstamped (decoded when the next frame is taken, as an empty array is).

Plain CDR only (``rmw_fastrtps_cpp``, either byte order) and the Jazzy Marker (with ``texture`` and ``mesh_file``);
anything else, truncated bytes or a layout that does not add up, is None (unstamped) rather than a misread stamp.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from ocular_skill.messages.stamps import time_ns

SCAN_LIMIT = 16
"""Markers looked at for the first joint ADD marker (a DELETEALL or a few DELETEs come first in practice)."""

JOINTS_PER_BODY = 32
"""``id % 100`` below this is a joint marker (:data:`~ocular_skill.perception.skeleton_formats.K4ABT_JOINTS`)."""

ADD = 0

_U32 = {order: struct.Struct(order + "I") for order in "<>"}
_STAMP = {order: struct.Struct(order + "iI") for order in "<>"}
_ID_TYPE_ACTION = {order: struct.Struct(order + "3i") for order in "<>"}


def marker_array_stamp_ns(data: bytes) -> int | None:
    """The header stamp (ns) of the first joint ADD marker of a serialised MarkerArray (an action other than ADD,
    a negative id or ``id % 100 >= 32`` is passed over, as the decoder does); None when it has none within
    :data:`SCAN_LIMIT` markers, or ``data`` is not plain CDR of a Jazzy MarkerArray (see the module doc)."""
    if len(data) < 8 or data[0] != 0 or data[1] not in (0, 1):
        return None
    order = "<" if data[1] & 1 else ">"
    u32, stamp, id_action = _U32[order].unpack_from, _STAMP[order].unpack_from, _ID_TYPE_ACTION[order].unpack_from
    try:
        (count,), pos = u32(data, 4), 8
        for _ in range(min(count, SCAN_LIMIT)):
            pos += -pos & 3  # after the previous marker's bool
            sec, nanosec = stamp(data, pos)  # header.stamp
            pos += 8
            pos += 4 + u32(data, pos)[0]  # header.frame_id
            pos += -pos & 3
            pos += 4 + u32(data, pos)[0]  # ns
            pos += -pos & 3
            marker_id, _type, action = id_action(data, pos)
            if action == ADD and marker_id >= 0 and marker_id % 100 < JOINTS_PER_BODY:
                return time_ns(sec, nanosec) if nanosec < 1_000_000_000 else None
            pos = _after_marker(data, pos + 12, u32)
    except struct.error:  # past the end: not the layout assumed
        return None
    return None


def _after_marker(data: bytes, pos: int, u32: Callable[[bytes, int], tuple[Any, ...]]) -> int:
    """The offset after the fields of a Marker that follow its ``action`` (which ends at ``pos``). Offsets count from
    the start of ``data``, CDR alignment from after the 4-byte encapsulation header: the same modulo 4, not 8."""
    pos += -(pos - 4) & 7  # pose (7 float64), scale (3 float64): 8-aligned
    pos += 80 + 16 + 8 + 1  # pose and scale, color (4 float32), lifetime (int32, uint32), frame_locked
    for size, alignment in _AFTER_FRAME_LOCKED:
        pos += -pos & 3
        if size == 0:  # texture.header.stamp
            pos += 8
            continue
        (n,) = u32(data, pos)
        pos += 4
        if n and alignment == 8:
            pos += -(pos - 4) & 7
        pos += n * size
    if pos + 1 > len(data):
        raise struct.error("a Marker past the end of the data")
    return pos + 1  # mesh_use_embedded_materials


_AFTER_FRAME_LOCKED = (
    (24, 8), (16, 4),  # points (3 float64), colors (4 float32)
    (1, 4),  # texture_resource (a string: its bytes and NUL after a uint32 length)
    (0, 4), (1, 4), (1, 4), (1, 4),  # texture: header.stamp (size 0: fixed 8 bytes), header.frame_id, format, data
    (8, 4),  # uv_coordinates (2 float32)
    (1, 4), (1, 4), (1, 4), (1, 4),  # text, mesh_resource, mesh_file.filename, mesh_file.data
)
"""(element size, alignment) of each sequence or string after ``frame_locked``, in order."""
