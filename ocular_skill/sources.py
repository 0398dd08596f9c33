"""Frame sources: where the intake behaviour gets the newest RGB-D frame and skeleton from, and which skeleton
it uses.

A source is anything with ``latest() -> (RGBDFrame | None, Skeleton | None)``. The replay driver and tests push
frames into a :class:`LatestFrameSource` before each tick; the ROS node does the same from its subscriptions.
The skeleton the source gives is a body tracker's; :class:`SkeletonSelector` (run by the intake, so replay, the
demo and the node share it) keeps it, replaces it by the person found in the depth image, or falls back to that
when the tracker is silent, as ``skeleton.source`` says.
"""

from __future__ import annotations

import dataclasses
import threading
import zlib
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, get_args, runtime_checkable

import numpy as np

from ocular_skill.config import OcularConfig, SkeletonConfig, SkeletonSource
from ocular_skill.types import RGBDFrame, Skeleton

if TYPE_CHECKING:
    from ocular_skill.perception.depth_skeleton import DepthPerson, DepthSkeletonFinder

FINGERPRINT_ROWS = 24
"""Every this-many-th image row is hashed by :func:`frame_fingerprint` (20 of 480 rows): sensor noise changes
every row of a real frame."""


def frame_fingerprint(frame: RGBDFrame) -> tuple[int, int, int, int]:
    """CRC-32s of every :data:`FINGERPRINT_ROWS`-th row of colour and of depth, with the size (tens of us at
    640x480): equal for two frames with the same pixels, such as a frozen camera driver re-stamping its last
    image; a live sensor's noise makes it differ between any two real frames."""
    step = FINGERPRINT_ROWS
    h, w = frame.depth.shape
    return (h, w, zlib.crc32(np.ascontiguousarray(frame.color[::step]).data),
            zlib.crc32(np.ascontiguousarray(frame.depth[::step]).data))


SKELETON_SOURCES: tuple[str, ...] = get_args(SkeletonSource)
"""The values of ``skeleton.source``: ``markers``, ``tf``, ``depth``, ``auto``."""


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


SkeletonOrigin = Literal["tracker", "depth", "none"]
"""Where a frame's skeleton came from: a body tracker (``markers`` / ``tf``), the depth image, or nowhere."""


@dataclass(frozen=True, eq=False)
class SkeletonChoice:
    """One frame's skeleton as :class:`SkeletonSelector` chose it, with where it came from and why.

    ``person`` is the depth finder's full answer when the depth image was searched (else None)."""

    skeleton: Skeleton | None
    origin: SkeletonOrigin
    reason: str
    person: DepthPerson | None = None


class SkeletonSelector:
    """Each frame's skeleton by ``skeleton.source`` (:class:`~ocular_skill.config.SkeletonConfig`):

    - ``markers`` / ``tf``: the tracker's skeleton the frame source gave (the node subscribes to the one named;
      replay takes the bag's, whichever format it holds); None when it is stamped more than ``max_skeleton_age``
      away from the frame (a tracker that stopped must not leave its last pose on every later frame).
    - ``depth``: the person and hand found in the frame's depth image
      (:class:`~ocular_skill.perception.depth_skeleton.DepthSkeletonFinder`); a tracker's skeleton is ignored.
    - ``auto``: the tracker's skeleton when one within ``max_skeleton_age`` of the frame arrived, else depth.

    :attr:`counts` tallies the origins chosen (``tracker``, ``depth``, ``none``) since the last :meth:`reset`, so a
    run can say which source ran.
    """

    def __init__(self, config: SkeletonConfig, max_skeleton_age: float, source: SkeletonSource | None = None) -> None:
        self.config = config
        self.source: SkeletonSource = source if source is not None else config.source
        if self.source not in SKELETON_SOURCES:
            raise ValueError(f"skeleton source must be one of {', '.join(SKELETON_SOURCES)}, got {self.source!r}")
        self.max_skeleton_age = float(max_skeleton_age)
        self.finder: DepthSkeletonFinder | None = None
        if self.source in ("depth", "auto"):
            from ocular_skill.perception.depth_skeleton import DepthSkeletonFinder  # numpy + OpenCV: only if used

            self.finder = DepthSkeletonFinder(config)
        self.counts: Counter[str] = Counter()

    def reset(self) -> None:
        """Forget the depth finder's state and the counts (a new run)."""
        if self.finder is not None:
            self.finder.reset()
        self.counts.clear()

    def select(self, frame: RGBDFrame, tracked: Skeleton | None) -> SkeletonChoice:
        """The skeleton for ``frame`` given the tracker's newest (``tracked``, None when there is none)."""
        choice = self._select(frame, tracked)
        self.counts[choice.origin] += 1
        return choice

    def _select(self, frame: RGBDFrame, tracked: Skeleton | None) -> SkeletonChoice:
        stale = ""
        if tracked is not None and self.source != "depth":
            gap = frame.stamp - tracked.stamp
            if abs(gap) <= self.max_skeleton_age:
                return SkeletonChoice(tracked, "tracker", "tracker skeleton")
            stale = (f"tracker skeleton dropped: {gap:.2f} s {'older' if gap > 0 else 'newer'} than the frame "
                     f"(max {self.max_skeleton_age:.2f} s)")
        if self.finder is None:
            return SkeletonChoice(None, "none", stale or "no tracker skeleton")
        person = self.finder.find(frame.depth, frame.intrinsics, frame.stamp)
        origin: SkeletonOrigin = "depth" if person.skeleton is not None else "none"
        why = f"from depth: {person.reason}"
        if self.source == "auto":
            why = f"{stale or 'no tracker skeleton'}; {why}"
        return SkeletonChoice(person.skeleton, origin, why, person)


def origin_summary(counts: Mapping[str, int]) -> str:
    """``depth on 1890 frames, none on 66``: which skeleton source ran how often (the most used first)."""
    parts = [f"{origin} on {n} frame{'s' if n != 1 else ''}" for origin, n in
             sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])) if n]
    return ", ".join(parts) if parts else "no frames"


def with_skeleton_source(config: OcularConfig, source: SkeletonSource | None) -> OcularConfig:
    """``config`` with ``skeleton.source`` set to ``source`` (unchanged when None): a command line's ``--skeleton``."""
    if source is None:
        return config
    return dataclasses.replace(config, skeleton=dataclasses.replace(config.skeleton, source=source))
