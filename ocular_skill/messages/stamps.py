"""Header stamps <-> integer nanoseconds (the unit every synchronisation rule works in)."""

from __future__ import annotations

import math
import struct
from typing import Any

MAX_SEC = 2**31 - 1
"""A ROS header stamp's ``sec`` is an int32."""


def time_ns(sec: int, nanosec: int) -> int:
    """``builtin_interfaces/Time`` fields -> nanoseconds."""
    return int(sec) * 1_000_000_000 + int(nanosec)


def header_ns(msg: Any) -> int:
    """The message's ``header.stamp`` in nanoseconds."""
    return time_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)


def split_ns(ns: int) -> tuple[int, int]:
    """Nanoseconds -> (sec, nanosec) for a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return sec, nanosec


def fmt_ns(ns: int) -> str:
    """``1.500000000 s``: a stamp as error messages print it."""
    return f"{ns / 1e9:.9f} s"


def stamp_to_ns(stamp: float, what: str = "stamp") -> int:
    """Seconds -> integer nanoseconds for a header stamp; rejects negative, non-finite and > int32 seconds."""
    try:
        s = float(stamp)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number of seconds, got {stamp!r}") from None
    if not math.isfinite(s) or s < 0 or s >= MAX_SEC:
        raise ValueError(f"{what} must be finite, >= 0 and below 2**31 s (a ROS header stamp), got {stamp!r}")
    return round(s * 1_000_000_000)


def serialized_stamp_ns(data: bytes, offset: int = 0) -> int | None:
    """The ``builtin_interfaces/Time`` at byte ``offset`` of a message's CDR body in the serialised ``data`` (as
    rclpy's ``raw=True`` subscriptions and bags hold it), without deserialising the message: ``offset`` 0 is the
    ``header.stamp`` of a message that starts with a Header (Image, CameraInfo), 4 the first element's of a
    sequence of such (a MarkerArray's first marker, which may be a DELETEALL stamped 0: the array's stamp is
    :func:`~ocular_skill.messages.marker_cdr.marker_array_stamp_ns`). None when ``data`` is too short or not CDR.

    Offset 0 reads plain CDR or XCDR2 (final: no DHEADER before a Header-first struct), either byte order. A
    positive offset reads plain CDR only: XCDR2 puts a DHEADER (the byte size) before a sequence of structs, which
    moves the element's stamp, and the one RMW here (rmw_fastrtps_cpp) serialises plain CDR only, so no XCDR2 bytes
    could check a layout; a CDR2 array's stamp is None (received unstamped) rather than a misread one."""
    start = 4 + offset  # the 4-byte encapsulation header; CDR alignment counts from after it
    kinds = (0, 1, 6, 7) if offset == 0 else (0, 1)  # CDR_BE/LE, CDR2_BE/LE
    if len(data) < start + 8 or data[0] != 0 or data[1] not in kinds:
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, start)
    if nanosec >= 1_000_000_000:
        return None
    return time_ns(sec, nanosec)
