"""Descriptors of the ROI: ORB keypoints + colour histogram of the crop (2D), PFH/FPFH of the cloud (3D)."""

from __future__ import annotations

import math
from types import ModuleType

from py_trees.common import Status

from ocular_skill.behaviours import perception
from ocular_skill.behaviours.base import BehaviourFailure, OcularBehaviour, Param
from ocular_skill.clock import TIME_EPS
from ocular_skill.perception.roi import Roi
from ocular_skill.tree.registry import register


class _Describe(OcularBehaviour):
    """Shared: the perception module is imported in ``setup()``; a tick before that fails with a message."""

    NEEDS_SETUP = True
    _perception: ModuleType

    def prepare(self, **kwargs: object) -> None:
        self._perception = perception()

    def _roi(self, key: str, need_crop: bool) -> Roi:
        """The ROI under ``key`` if usable, else a :class:`BehaviourFailure` with the reason it is not."""
        roi = self.require(key, Roi, f"no {key} this frame")
        if not roi.valid:
            raise BehaviourFailure(roi.reason)
        if need_crop and not roi.has_crop:
            raise BehaviourFailure(f"{key} has no 2D crop (it comes from Roi2D)")
        return roi


@register("Descriptors2D")
class Descriptors2D(_Describe):
    """ORB keypoints/descriptors and the colour histogram of the masked crop (``perception.describe_2d``).

    SUCCESS with the features (stamped with the ROI's frame); FAILURE when there is no usable ``roi_2d``, and
    ``features_2d`` is then None. A crop without keypoints is a success (texture-poor objects still have colour).

    Blackboard:
        * ``roi_2d`` [r]: :class:`~ocular_skill.perception.roi.Roi` with a crop
        * ``features_2d`` [w]: :class:`~ocular_skill.perception.pipeline.Features2D` or None

    Parameters: none (``config.orb``, ``config.colour``).
    """

    KEYS = {"roi_2d": "r", "features_2d": "w"}

    def step(self) -> Status:
        self.write("features_2d", None)
        roi = self._roi("roi_2d", need_crop=True)
        features = self._perception.describe_2d(roi, self.context.config, roi.stamp)
        self.write("features_2d", features)
        return self.succeed(f"{len(features.orb)} keypoints")


@register("Descriptors3D")
class Descriptors3D(_Describe):
    """PFH or FPFH descriptors of the ROI cloud (:func:`~ocular_skill.perception.pipeline.describe_3d`), at most
    ``rate_hz``.

    3D descriptors cost more than a frame at 30 Hz, so they run on a fixed schedule of ``1 / rate_hz`` seconds
    on the injected clock (the first usable frame at or after each slot; a slot missed by more than a period
    restarts the schedule at the next run, so bursts never exceed the rate on average). On a skipped tick this
    returns SUCCESS with feedback "rate-limited" and leaves ``features_3d`` as it was: its ``stamp`` tells
    consumers it is older than the frame. FAILURE (and ``features_3d`` None) when there is no usable ``roi_3d``.

    Blackboard:
        * ``roi_3d`` [r]: :class:`~ocular_skill.perception.roi.Roi` from :class:`~ocular_skill.behaviours.roi.Roi3D`
        * ``features_3d`` [w]: :class:`~ocular_skill.perception.pipeline.Features3D` or None

    Parameters:
        * ``rate_hz`` (float, default ``config.shape.rate_hz`` = 15, the thesis' measured 3D rate): the most
          often per second 3D descriptors are computed
    """

    PARAMS = {"rate_hz": Param(float | None, None, "3D descriptors per second at most (None: config.shape.rate_hz)")}
    KEYS = {"roi_3d": "r", "features_3d": "w"}

    def configure(self) -> None:
        rate = self.rate_hz
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"Descriptors3D: rate_hz must be a finite number > 0, got {rate}")

    @property
    def rate_hz(self) -> float:
        return float(self.param_or("rate_hz", self.context.config.shape.rate_hz))

    def reset(self) -> None:
        self._next_due = -math.inf  # clock time of the next 3D slot

    def step(self) -> Status:
        try:
            roi = self._roi("roi_3d", need_crop=False)
        except BehaviourFailure:
            self.write("features_3d", None)  # only a usable ROI keeps the last (rate-limited) features
            raise
        now = self.context.clock.now()
        if now + TIME_EPS < self._next_due:
            return self.succeed("rate-limited")
        period = 1.0 / self.rate_hz
        self._next_due = self._next_due + period if now - self._next_due < period else now + period
        features = self._perception.describe_3d(roi, self.context.config, roi.stamp)
        self.write("features_3d", features)
        return self.succeed(f"{features.shape.shape[0]} {features.kind} descriptors of {features.n_points} points")
