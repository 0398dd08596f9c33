"""Header stamps <-> integer nanoseconds (the unit every synchronisation rule works in)."""

from __future__ import annotations

import math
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
