"""The region of interest around the held hand: the 3D box of depth points, then the matching colour crop."""

from __future__ import annotations

from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour
from ocular_skill.perception.roi import Roi, roi_2d, roi_3d
from ocular_skill.perception.skeleton import HandSelection
from ocular_skill.tree.registry import register
from ocular_skill.types import RGBDFrame


@register("Roi3D")
class Roi3D(OcularBehaviour):
    """Cut the 3D box ROI around the hand out of the frame's depth (:func:`ocular_skill.perception.roi.roi_3d`).

    SUCCESS with a valid ROI; FAILURE with the reason otherwise (no frame, no hand this frame, hand outside the
    image, too few points). ``roi_3d`` is None after a failure, so nobody uses a stale ROI. The ROI's ``stamp``
    is the frame's.

    Blackboard:
        * ``frame`` [r]: :class:`~ocular_skill.types.RGBDFrame`
        * ``hand`` [r]: :class:`~ocular_skill.perception.skeleton.HandSelection` (its ``elbow`` drives the forearm
          filter)
        * ``roi_3d`` [w]: :class:`~ocular_skill.perception.roi.Roi` without crop (``has_crop`` False), or None

    Parameters: none (the box and filters are ``config.roi``).
    """

    KEYS = {"frame": "r", "hand": "r", "roi_3d": "w"}
    CLEARED_ON_FAILURE = ("roi_3d",)

    def step(self) -> Status:
        frame = self.require("frame", RGBDFrame)
        hand = self.require("hand", HandSelection, "no hand this frame")
        roi = roi_3d(frame, hand.hand, hand.elbow, self.context.config.roi)
        if not roi.valid:
            return self.fail(roi.reason)
        self.write("roi_3d", roi)
        return self.succeed("{} points -> {}", roi.n_points_raw, roi.n_points)


@register("Roi2D")
class Roi2D(OcularBehaviour):
    """Cut the colour crop and mask matching ``roi_3d`` from the same frame
    (:func:`ocular_skill.perception.roi.roi_2d`).

    SUCCESS with the crop; FAILURE when ``roi_3d`` is missing, invalid or from another frame (``roi_2d`` is then
    None).

    Blackboard:
        * ``frame`` [r]: :class:`~ocular_skill.types.RGBDFrame`
        * ``roi_3d`` [r]: :class:`~ocular_skill.perception.roi.Roi` from :class:`Roi3D`
        * ``roi_2d`` [w]: :class:`~ocular_skill.perception.roi.Roi` with ``crop`` and ``mask``, or None

    Parameters: none (crop scaling, ``crop_min_side`` and ``max_crop_side``, and masking are ``config.roi``).
    """

    KEYS = {"frame": "r", "roi_3d": "r", "roi_2d": "w"}
    CLEARED_ON_FAILURE = ("roi_2d",)

    def step(self) -> Status:
        frame = self.require("frame", RGBDFrame)
        roi = self.require("roi_3d", Roi, "no 3D ROI this frame")
        if not roi.valid:
            return self.fail(roi.reason)
        if roi.stamp != frame.stamp:
            return self.fail(f"3D ROI is from the frame at {roi.stamp:.3f} s, not this one ({frame.stamp:.3f} s)")
        out = roi_2d(frame, roi, self.context.config.roi)
        self.write("roi_2d", out)
        height, width = out.crop.shape[:2]
        return self.succeed("crop {}x{} (x{:.2f})", width, height, out.scale)
