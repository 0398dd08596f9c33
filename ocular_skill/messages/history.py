"""Values by header stamp for "newest at or before" lookups (the CameraInfo, skeleton and truth histories)."""

from __future__ import annotations

import bisect
from typing import Generic, TypeVar

V = TypeVar("V")


class StampHistory(Generic[V]):
    """Values by stamp for "newest at or before" lookups; of equal stamps the later added wins.

    ``maxlen`` bounds it for live streams (the oldest are dropped); None keeps everything (a bag's whole topic)."""

    def __init__(self, maxlen: int | None = None) -> None:
        if maxlen is not None and maxlen < 1:
            raise ValueError(f"StampHistory maxlen must be >= 1 or None, got {maxlen}")
        self.maxlen = maxlen
        self.stamps: list[int] = []
        self.values: list[V] = []

    def __len__(self) -> int:
        return len(self.stamps)

    def add(self, stamp_ns: int, value: V) -> None:
        i = bisect.bisect_right(self.stamps, stamp_ns)
        self.stamps.insert(i, stamp_ns)
        self.values.insert(i, value)
        if self.maxlen is not None and len(self.stamps) > self.maxlen:
            del self.stamps[0], self.values[0]

    def drop_after(self, stamp_ns: int) -> None:
        """Forget the entries stamped after ``stamp_ns`` (an old time base's, when the stamps jumped back: a full
        history of them would evict every new entry at once, as the oldest by stamp)."""
        i = bisect.bisect_right(self.stamps, stamp_ns)
        del self.stamps[i:], self.values[i:]

    def at_or_before(self, stamp_ns: int) -> tuple[int, V] | None:
        """(stamp, value) of the newest entry stamped at or before ``stamp_ns``, or None."""
        i = bisect.bisect_right(self.stamps, stamp_ns) - 1
        return (self.stamps[i], self.values[i]) if i >= 0 else None
