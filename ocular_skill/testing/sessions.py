"""A small built-in synthetic session for tests, and a rendered copy of a session to replay many times.

:func:`small_session` is the built-in session (:mod:`ocular_skill.sim.session`) cut down for test suites: one
object (``red_box``) learned with 2 views 0.5 s apart, at half Kinect resolution (320x240, 30 Hz): 768 frames,
25.6 s, about 6 s to render and 11 s to replay through the default tree on one core. Timeline (seconds):
nobody tracked until 1.0, the box near the body 1.6-2.6 (not learned yet: ``unknown``), learn 3.4-6.4, shown
again 7.2-8.7 and 10.3-13.8, empty hand 15.4-18.9, a never-learned mug 20.5-24.0. The session's
``intervals`` give the exact stretches.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from ocular_skill.session import SessionFrame
from ocular_skill.types import CameraIntrinsics

HALF_KINECT = CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
"""The Kinect camera at half resolution: rendering and the ROI pipeline are about 4x cheaper."""

SMALL_SESSION: dict[str, Any] = {"objects": 1, "views": 2, "seed": 0, "view_interval": 0.5,
                                 "intrinsics": HALF_KINECT}
"""``generate_session`` arguments of :func:`small_session`."""


def small_session(**overrides: Any) -> Any:
    """The small synthetic session (module doc); ``overrides`` change any ``generate_session`` argument."""
    from ocular_skill.sim.session import generate_session

    return generate_session(**{**SMALL_SESSION, **overrides})


class RenderedSession:
    """A synthetic session whose frames are rendered once and kept, so that every replay after the first skips
    rendering. The arrays are read-only: a behaviour writing into its input frame fails loudly instead of
    changing the next replay's input. Replays like the session itself (same truth, names, learning script)."""

    def __init__(self, session: Any) -> None:
        self.session = session
        self._frames: list[SessionFrame] = []

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(self.session.object_names)

    @property
    def views(self) -> int:
        return int(self.session.views)

    @property
    def view_interval(self) -> float:
        return float(self.session.view_interval)

    @property
    def intervals(self) -> list[Any]:
        """The scripted stretches (gesture, object, start, end) of the session."""
        return list(self.session.intervals)

    @property
    def duration(self) -> float:
        return float(self.session.duration)

    def __len__(self) -> int:
        return int(self.session.n_frames)

    def frames(self) -> Iterator[SessionFrame]:
        """Every frame in order, rendered on first use (up to where an earlier pass stopped) and kept."""
        for i in range(len(self)):
            if i == len(self._frames):
                item = self.session.frame(i)
                item.frame.color.flags.writeable = False
                item.frame.depth.flags.writeable = False
                self._frames.append(item)
            yield self._frames[i]

    def __repr__(self) -> str:
        return (f"RenderedSession({len(self)} frames, {self.duration:.1f} s, objects {self.object_names}, "
                f"{len(self._frames)} rendered)")
