"""Frame intake: newest RGB-D frame + skeleton from the context's source onto the blackboard."""

from __future__ import annotations

from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour, Param
from ocular_skill.tree.registry import register
from ocular_skill.types import RGBDFrame, Skeleton


@register("FrameIntake")
class FrameIntake(OcularBehaviour):
    """Copy the source's newest frame and skeleton to the blackboard; never RUNNING.

    SUCCESS with fresh data; FAILURE with a reason when the source has no frame yet, gives something that is not
    a frame / skeleton, or the frame is older than ``max_age`` seconds on the injected clock (a stalled camera
    must not be recognised forever). After a failure ``frame`` and ``skeleton`` are None, so nothing downstream
    works on an old frame.

    Blackboard:
        * ``frame`` [w]: :class:`~ocular_skill.types.RGBDFrame`
        * ``skeleton`` [w]: :class:`~ocular_skill.types.Skeleton` or None when nobody is tracked

    A skeleton stamped more than ``config.intake.max_skeleton_age`` away from the frame is written as None (the
    tracker stopped; its last pose must not steer the ROI).

    Parameters:
        * ``max_age`` (float, default ``config.intake.max_age``): seconds after which a frame is stale
    """

    PARAMS = {"max_age": Param(float | None, None, "seconds after which a frame is stale (None: config)")}
    KEYS = {"frame": "w", "skeleton": "w"}

    def prepare(self, **kwargs: object) -> None:
        if self.context.source is None:
            raise RuntimeError(f"{self.name}: the context has no frame source (OcularContext.source)")

    @property
    def max_age(self) -> float:
        return self.param_or("max_age", self.context.config.intake.max_age)

    def step(self) -> Status:
        self.write("frame", None)  # every failure, an exception included, leaves no stale frame behind
        self.write("skeleton", None)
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
        max_skeleton_age = self.context.config.intake.max_skeleton_age
        if skeleton is not None and not abs(frame.stamp - skeleton.stamp) <= max_skeleton_age:
            # a tracker that stopped publishing must not leave its last pose on every later frame
            self.write("skeleton", None)
            return self.succeed(f"skeleton dropped: {frame.stamp - skeleton.stamp:.2f} s older than the frame "
                                f"(max {max_skeleton_age:.2f} s)")
        self.write("skeleton", skeleton)
        return self.succeed()
