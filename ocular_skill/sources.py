"""Frame sources: where the intake behaviour gets the newest RGB-D frame and skeleton from.

A source is anything with ``latest() -> (RGBDFrame | None, Skeleton | None)``. The replay driver and tests push
frames into a :class:`LatestFrameSource` before each tick; the ROS node does the same from its subscriptions.
"""

from __future__ import annotations

import threading
from typing import Protocol, runtime_checkable

from ocular_skill.types import RGBDFrame, Skeleton


@runtime_checkable
class FrameSource(Protocol):
    """What ``OcularContext.source`` must be: the newest frame and skeleton, each None when there is none yet."""

    def latest(self) -> tuple[RGBDFrame | None, Skeleton | None]: ...


class LatestFrameSource:
    """Holds the newest frame and skeleton (thread-safe: ROS callbacks may push from another thread)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frame: RGBDFrame | None = None
        self._skeleton: Skeleton | None = None

    def push(self, frame: RGBDFrame | None = None, skeleton: Skeleton | None = None) -> None:
        """Replace the frame and/or the skeleton (None leaves that one unchanged)."""
        with self._lock:
            if frame is not None:
                self._frame = frame
            if skeleton is not None:
                self._skeleton = skeleton

    def set(self, frame: RGBDFrame | None, skeleton: Skeleton | None) -> None:
        """Replace both, None included (a replay step with nobody tracked clears the skeleton)."""
        with self._lock:
            self._frame, self._skeleton = frame, skeleton

    def latest(self) -> tuple[RGBDFrame | None, Skeleton | None]:
        with self._lock:
            return self._frame, self._skeleton
