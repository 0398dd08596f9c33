"""Frame intake: newest RGB-D frame from the context's source and its skeleton (a tracker's or from depth) onto the
blackboard."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import Any

from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour, Param
from ocular_skill.config import SkeletonSource
from ocular_skill.messages.time_base import CLOCK_HINT, CLOCK_OFFSET
from ocular_skill.sources import SkeletonSelector, frame_fingerprint
from ocular_skill.tree.registry import register
from ocular_skill.types import RGBDFrame, Skeleton

OFF_CLOCK_FRAMES = 3
"""New frames in a row, each more than :data:`~ocular_skill.messages.time_base.CLOCK_OFFSET` old, after which a stale
frame is reported as stamped on another time base than the clock."""


@register("FrameIntake")
class FrameIntake(OcularBehaviour):
    """Copy the source's newest frame and the frame's skeleton to the blackboard; never RUNNING.

    SUCCESS with fresh data; FAILURE with a reason when the source has no frame yet, gives something that is not
    a frame / skeleton, or the frame is older than ``max_age`` seconds on the injected clock (a stalled camera
    must not be recognised forever). After a failure ``frame`` and ``skeleton`` are None, so nothing downstream
    works on an old frame. When new frames keep coming (:data:`OFF_CLOCK_FRAMES` in a row) each more than
    :data:`~ocular_skill.messages.time_base.CLOCK_OFFSET` old, the stale message says the clock and the stamps
    disagree and what to check (a bag played without ``--clock``, a camera whose clock is not synced): a camera that
    stopped gives no new frames, a frame late once is followed by one on time.

    A frame with a new stamp but the pixels of the previous one (:func:`~ocular_skill.sources.frame_fingerprint`:
    a frozen camera driver re-stamping its last image) is the same frame: it goes on with the stamp of the first
    frame that had those pixels, so it turns stale after ``max_age`` like any frozen camera (FAILURE "camera
    frozen: ...", and one ``camera_frozen`` event per freeze), and a learning cycle, which takes one view per
    frame stamp, never takes two views of the same pixels. The feedback message says when a frame repeats.
    ``config.intake.detect_frozen: false`` turns this off, for a camera whose pixels repeat exactly while it works:
    a simulated one without a noise model, watching a still scene, would otherwise fail as frozen.

    The skeleton is chosen by :class:`~ocular_skill.sources.SkeletonSelector` from ``skeleton_source``
    (``config.skeleton.source``): the tracker's the source gave (``markers`` / ``tf``; None when it is stamped
    more than ``config.intake.max_skeleton_age`` away from the frame: the tracker stopped, its last pose must not
    steer the ROI), the person found in the frame's depth image (``depth``), or the tracker's when fresh and else
    depth (``auto``). Which one it was, and why, is ``skeleton_choice``; the feedback message says it too.

    Blackboard:
        * ``frame`` [w]: :class:`~ocular_skill.types.RGBDFrame`
        * ``skeleton`` [w]: :class:`~ocular_skill.types.Skeleton` or None when nobody is tracked
        * ``skeleton_choice`` [w]: :class:`~ocular_skill.sources.SkeletonChoice` (origin, reason), None after a
          failure

    Parameters:
        * ``max_age`` (float, default ``config.intake.max_age``): seconds after which a frame is stale
        * ``skeleton_source`` (``markers`` | ``tf`` | ``depth`` | ``auto``, default ``config.skeleton.source``)
    """

    PARAMS = {
        "max_age": Param(float | None, None, "seconds after which a frame is stale (None: config)", "intake.max_age"),
        "skeleton_source": Param(SkeletonSource | None, None,
                                 "markers | tf | depth | auto: where the skeleton comes from (None: config)",
                                 "skeleton.source"),
    }
    KEYS = {"frame": "w", "skeleton": "w", "skeleton_choice": "w"}
    CLEARED_ON_FAILURE = ("frame", "skeleton", "skeleton_choice")  # no stale frame downstream after any failure

    def configure(self) -> None:
        age = self.params["max_age"]
        if age is not None and not (math.isfinite(age) and age > 0):
            raise ValueError(f"FrameIntake: parameter 'max_age' must be a finite number of seconds > 0, got {age}")

    def reset(self) -> None:
        cfg = self.context.config
        self.selector = SkeletonSelector(cfg.skeleton, cfg.intake.max_skeleton_age, self.params["skeleton_source"])
        self._last_stamp: float | None = None  # of the last frame the source gave
        self._print: tuple[int, int, int, int] | None = None  # its pixels' fingerprint
        self._first_stamp = 0.0  # of the first frame with those pixels
        self.repeats = 0  # frames in a row that repeated them
        self._frozen_reported = False
        self.off_clock = 0  # new frames in a row more than CLOCK_OFFSET old

    def prepare(self, **kwargs: object) -> None:
        if self.context.source is None:
            raise RuntimeError(f"{self.name}: the context has no frame source (OcularContext.source)")

    @property
    def max_age(self) -> float:
        return self.param_or("max_age", self.context.config.intake.max_age)

    def step(self) -> Status:
        source = self.context.source
        if source is None:
            return self.fail("no frame source")
        latest = source.latest()
        if not isinstance(latest, tuple) or len(latest) != 2:
            return self.fail(f"source.latest() must return (frame, skeleton), got {type(latest).__name__}")
        frame, skeleton = latest
        if frame is None:
            return self.fail("no frame received yet")
        if not isinstance(frame, RGBDFrame):
            return self.fail(f"source gave a {type(frame).__name__} as the frame, not an RGBDFrame")
        if skeleton is not None and not isinstance(skeleton, Skeleton):
            return self.fail(f"source gave a {type(skeleton).__name__} as the skeleton, not a Skeleton")
        new = frame.stamp != self._last_stamp
        if self.context.config.intake.detect_frozen:
            frame = self._same_pixels_same_frame(frame)
        now = self.clock_now()  # a jump back restarts the run (behaviours.timebase)
        age = now - frame.stamp
        if not age <= self.max_age:  # also catches a NaN stamp
            if self.repeats:
                return self._frozen(age)
            if new:
                self.off_clock = self.off_clock + 1 if age > CLOCK_OFFSET else 0
            hint = (f": so is every new frame ({CLOCK_HINT})"
                    if self.off_clock >= OFF_CLOCK_FRAMES else "")
            return self.fail(f"newest frame is stale: {age:.2f} s old (max {self.max_age:.2f} s){hint}")
        self.off_clock = 0
        if age < -self.max_age:
            return self.fail(f"newest frame is stamped {-age:.2f} s in the future: do the clock and the frame "
                             "stamps use the same time base (ROS time vs monotonic), or did the clock jump back (a "
                             "looped bag, a simulator reset) before the camera's frames did?")
        self.write("frame", frame)
        choice = self.selector.select(frame, skeleton)
        self.write("skeleton", choice.skeleton)
        self.write("skeleton_choice", choice)
        notes = [] if choice.origin == "tracker" else [f"skeleton: {choice.reason}"]
        if self.repeats:
            notes.append(f"frame repeats the pixels of the frame stamped {frame.stamp:.3f} ({self.repeats} in a row)")
        return self.succeed("; ".join(notes))

    def _same_pixels_same_frame(self, frame: RGBDFrame) -> RGBDFrame:
        """``frame``, or when it repeats the previous frame's pixels under a new stamp, that frame's first stamp."""
        if frame.stamp == self._last_stamp:
            return frame if not self.repeats else dataclasses.replace(frame, stamp=self._first_stamp)
        self._last_stamp = frame.stamp
        fingerprint = frame_fingerprint(frame)
        if fingerprint != self._print:
            self._print, self._first_stamp, self.repeats, self._frozen_reported = fingerprint, frame.stamp, 0, False
            return frame
        self.repeats += 1
        return dataclasses.replace(frame, stamp=self._first_stamp)

    def _frozen(self, age: float) -> Status:
        reason = (f"camera frozen: {self.repeats} frames with new stamps repeat the pixels of the frame stamped "
                  f"{self._first_stamp:.3f}, {age:.2f} s ago (max {self.max_age:.2f} s): a driver re-stamping its "
                  "last image?")
        if not self._frozen_reported:
            self._frozen_reported = True
            self.context.emit("camera_frozen", since=self._first_stamp, repeats=self.repeats, reason=reason)
        return self.fail(reason)


def skeleton_origins(root: Any) -> tuple[str, Counter[str]] | None:
    """(the skeleton source, how many frames each origin gave) of the first :class:`FrameIntake` under ``root``
    since its last setup, or None when the tree has none: what a report says about where skeletons came from."""
    for node in root.iterate():
        if isinstance(node, FrameIntake):
            return node.selector.source, Counter(node.selector.counts)
    return None
