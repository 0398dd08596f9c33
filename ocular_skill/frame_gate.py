"""Frame freshness: whether the source's newest frame may be used, and if not, why.

A stalled camera must not be recognised forever, and a frozen camera driver re-stamping its last image must not pass
for a live one; a skill whose frames are stamped on another time base than its clock should say so rather than only
"stale". This is the judgement every consumer of frames makes (the tree's
:class:`~ocular_skill.behaviours.intake.FrameIntake`, a direct pipeline, a test), so it lives here, free of py_trees:
times and config values come in as arguments, read by the caller each frame.
"""

from __future__ import annotations

import dataclasses

from ocular_skill.clock import CLOCK_HINT, CLOCK_OFFSET
from ocular_skill.sources import frame_fingerprint
from ocular_skill.types import RGBDFrame

OFF_CLOCK_FRAMES = 3
"""New frames in a row, each more than :data:`~ocular_skill.clock.CLOCK_OFFSET` old, after which a stale
frame is reported as stamped on another time base than the clock."""


class FrameGate:
    """Admits a frame when it is fresh on the clock; else gives None and says why in :attr:`reason`.

    A frame older than ``max_age`` is stale, so is one with a NaN stamp, and one stamped more than ``max_age`` in
    the future is refused too (the clock and the stamps on different time bases, or the clock jumped back). When new
    frames keep coming (:data:`OFF_CLOCK_FRAMES` in a row) each more than
    :data:`~ocular_skill.clock.CLOCK_OFFSET` old, the stale reason says the clock and the stamps
    disagree: a camera that stopped gives no new frames, a frame late once is followed by one on time.

    With ``detect_frozen``, a frame with a new stamp but the pixels of the previous one
    (:func:`~ocular_skill.sources.frame_fingerprint`) is the same frame: it is admitted with the stamp of the first
    frame that had those pixels (:attr:`repeats` says how many in a row repeated them), so it turns stale after
    ``max_age`` like any frozen camera; the reason then says "camera frozen", and :attr:`newly_frozen` is True on the
    first such failure of each freeze only (one report per freeze). One gate per run: a new run needs a new gate.
    """

    def __init__(self) -> None:
        self.repeats = 0
        """Frames in a row that repeated the pixels of the frame stamped :attr:`first_stamp`."""
        self.first_stamp = 0.0
        """Stamp of the first frame with the current pixels (with ``detect_frozen``)."""
        self.off_clock = 0
        """New frames in a row more than :data:`~ocular_skill.clock.CLOCK_OFFSET` old."""
        self.reason = ""
        """Why the last :meth:`admit` gave None."""
        self.newly_frozen = False
        """The last :meth:`admit` failed as frozen, and this freeze had not failed before: report it (set on every
        failure; read it only after one)."""
        self._seen_stamp: float | None = None  # of the last frame seen: a frame with another stamp is a new frame
        self._last_stamp: float | None = None  # of the last frame seen with detect_frozen
        self._fingerprint: tuple[int, int, int, int] | None = None  # of its pixels
        self._frozen_reported = False

    def admit(self, frame: RGBDFrame, now: float, max_age: float, detect_frozen: bool) -> RGBDFrame | None:
        """``frame`` (or, repeating the previous frame's pixels, it under the first stamp of those pixels) when it
        is fresh at clock time ``now``; None when it is not, with :attr:`reason` (and :attr:`newly_frozen`) set."""
        new = frame.stamp != self._seen_stamp  # whatever detect_frozen: a stopped camera gives no new frames
        self._seen_stamp = frame.stamp
        if detect_frozen:
            frame = self._same_pixels_same_frame(frame)
        age = now - frame.stamp
        if not age <= max_age:  # also catches a NaN stamp
            if self.repeats:
                self.newly_frozen = not self._frozen_reported
                self._frozen_reported = True
                self.reason = (f"camera frozen: {self.repeats} frames with new stamps repeat the pixels of the frame "
                               f"stamped {self.first_stamp:.3f}, {age:.2f} s ago (max {max_age:.2f} s): a driver "
                               "re-stamping its last image?")
                return None
            if new:
                self.off_clock = self.off_clock + 1 if age > CLOCK_OFFSET else 0
            hint = f": so is every new frame ({CLOCK_HINT})" if self.off_clock >= OFF_CLOCK_FRAMES else ""
            self.newly_frozen = False
            self.reason = f"newest frame is stale: {age:.2f} s old (max {max_age:.2f} s){hint}"
            return None
        self.off_clock = 0
        if age < -max_age:
            self.newly_frozen = False
            self.reason = (f"newest frame is stamped {-age:.2f} s in the future: do the clock and the frame stamps "
                           "use the same time base (ROS time vs monotonic), or did the clock jump back (a looped bag, "
                           "a simulator reset) before the camera's frames did?")
            return None
        return frame

    def _same_pixels_same_frame(self, frame: RGBDFrame) -> RGBDFrame:
        """``frame``, or when it repeats the previous frame's pixels under a new stamp, that frame's first stamp."""
        if frame.stamp == self._last_stamp:
            return frame if not self.repeats else dataclasses.replace(frame, stamp=self.first_stamp)
        self._last_stamp = frame.stamp
        fingerprint = frame_fingerprint(frame)
        if fingerprint != self._fingerprint:
            self._fingerprint, self.first_stamp = fingerprint, frame.stamp
            self.repeats, self._frozen_reported = 0, False
            return frame
        self.repeats += 1
        return dataclasses.replace(frame, stamp=self.first_stamp)
