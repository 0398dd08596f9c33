"""Frame intake: newest RGB-D frame from the context's source and its skeleton (a tracker's or from depth) onto the
blackboard."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour, Param
from ocular_skill.config import SkeletonSource
from ocular_skill.frame_gate import FrameGate
from ocular_skill.sources import SkeletonSelector
from ocular_skill.tree.registry import register
from ocular_skill.types import RGBDFrame, Skeleton


@register("FrameIntake")
class FrameIntake(OcularBehaviour):
    """Copy the source's newest frame and the frame's skeleton to the blackboard; never RUNNING.

    SUCCESS with fresh data; FAILURE with a reason when the source has no frame yet, gives something that is not
    a frame / skeleton, or the frame is older than ``max_age`` seconds on the injected clock (a stalled camera
    must not be recognised forever; the judgement is :class:`~ocular_skill.frame_gate.FrameGate`'s). After a failure
    ``frame`` and ``skeleton`` are None, so nothing downstream works on an old frame. When new frames keep coming
    (:data:`~ocular_skill.frame_gate.OFF_CLOCK_FRAMES` in a row) each more than
    :data:`~ocular_skill.clock.CLOCK_OFFSET` old, the stale message says the clock and the stamps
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
        self.gate = FrameGate()  # a new run: no frame seen yet

    def prepare(self, **kwargs: object) -> None:
        if self.context.source is None:
            raise RuntimeError(f"{self.name}: the context has no frame source (OcularContext.source)")

    @property
    def max_age(self) -> float:
        return self.param_or("max_age", self.context.config.intake.max_age)

    @property
    def repeats(self) -> int:
        """Frames in a row that repeated the pixels of an earlier one (:attr:`FrameGate.repeats`)."""
        return self.gate.repeats

    @property
    def off_clock(self) -> int:
        """New frames in a row stamped far off the clock (:attr:`FrameGate.off_clock`)."""
        return self.gate.off_clock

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
        now = self.clock_now()  # a jump back restarts the run (behaviours.timebase): reset() made a new gate
        gate = self.gate
        fresh = gate.admit(frame, now, self.max_age, self.context.config.intake.detect_frozen)
        if fresh is None:
            if gate.newly_frozen:
                self.context.emit("camera_frozen", since=gate.first_stamp, repeats=gate.repeats, reason=gate.reason)
            return self.fail(gate.reason)
        self.write("frame", fresh)
        choice = self.selector.select(fresh, skeleton)
        self.write("skeleton", choice.skeleton)
        self.write("skeleton_choice", choice)
        notes = [] if choice.origin == "tracker" else [f"skeleton: {choice.reason}"]
        if gate.repeats:
            notes.append(f"frame repeats the pixels of the frame stamped {fresh.stamp:.3f} ({gate.repeats} in a row)")
        return self.succeed("; ".join(notes))


def skeleton_origins(root: Any) -> tuple[str, Counter[str]] | None:
    """(the skeleton source, how many frames each origin gave) of the first :class:`FrameIntake` under ``root``
    since its last setup, or None when the tree has none: what a report says about where skeletons came from."""
    for node in root.iterate():
        if isinstance(node, FrameIntake):
            return node.selector.source, Counter(node.selector.counts)
    return None
