"""Frame intake: newest RGB-D frame from the context's source and its skeleton (a tracker's or from depth) onto the
blackboard."""

from __future__ import annotations

from collections import Counter
from typing import Any

from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour, Param
from ocular_skill.config import SkeletonSource
from ocular_skill.sources import SkeletonSelector
from ocular_skill.tree.registry import register
from ocular_skill.types import RGBDFrame, Skeleton


@register("FrameIntake")
class FrameIntake(OcularBehaviour):
    """Copy the source's newest frame and the frame's skeleton to the blackboard; never RUNNING.

    SUCCESS with fresh data; FAILURE with a reason when the source has no frame yet, gives something that is not
    a frame / skeleton, or the frame is older than ``max_age`` seconds on the injected clock (a stalled camera
    must not be recognised forever). After a failure ``frame`` and ``skeleton`` are None, so nothing downstream
    works on an old frame.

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
        "max_age": Param(float | None, None, "seconds after which a frame is stale (None: config)"),
        "skeleton_source": Param(SkeletonSource | None, None,
                                 "markers | tf | depth | auto: where the skeleton comes from (None: config)"),
    }
    KEYS = {"frame": "w", "skeleton": "w", "skeleton_choice": "w"}

    def reset(self) -> None:
        cfg = self.context.config
        self.selector = SkeletonSelector(cfg.skeleton, cfg.intake.max_skeleton_age, self.params["skeleton_source"])

    def prepare(self, **kwargs: object) -> None:
        if self.context.source is None:
            raise RuntimeError(f"{self.name}: the context has no frame source (OcularContext.source)")

    @property
    def max_age(self) -> float:
        return self.param_or("max_age", self.context.config.intake.max_age)

    def step(self) -> Status:
        self.write("frame", None)  # every failure, an exception included, leaves no stale frame behind
        self.write("skeleton", None)
        self.write("skeleton_choice", None)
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
        age = self.context.clock.now() - frame.stamp
        if not age <= self.max_age:  # also catches a NaN stamp
            return self.fail(f"newest frame is stale: {age:.2f} s old (max {self.max_age:.2f} s)")
        if age < -self.max_age:
            return self.fail(f"newest frame is stamped {-age:.2f} s in the future: do the clock and the frame "
                             "stamps use the same time base (ROS time vs monotonic)?")
        self.write("frame", frame)
        choice = self.selector.select(frame, skeleton)
        self.write("skeleton", choice.skeleton)
        self.write("skeleton_choice", choice)
        return self.succeed("" if choice.origin == "tracker" else f"skeleton: {choice.reason}")


def skeleton_origins(root: Any) -> tuple[str, Counter[str]] | None:
    """(the skeleton source, how many frames each origin gave) of the first :class:`FrameIntake` under ``root``
    since its last setup, or None when the tree has none: what a report says about where skeletons came from."""
    for node in root.iterate():
        if isinstance(node, FrameIntake):
            return node.selector.source, Counter(node.selector.counts)
    return None
