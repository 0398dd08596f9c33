"""The per-frame perception chain, composed from the pure stages, and the recogniser over the store.

frame + hand -> :func:`~ocular_skill.perception.roi.extract_roi` -> :func:`describe_2d` (ORB + colour) and
:func:`describe_3d` (PFH/FPFH) -> :class:`StoreIndex` (one ranking per cue). The behaviours call these one
step per behaviour; the benchmarks and tools call them directly. Everything here is numpy in, numpy out.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ocular_skill.config import OcularConfig
from ocular_skill.perception.calibration import Calibration, calibrate_index
from ocular_skill.perception.features2d import OrbFeatures, colour_histogram, extract_orb
from ocular_skill.perception.features3d import shape_descriptors
from ocular_skill.perception.match2d import ColourIndex, OrbIndex
from ocular_skill.perception.match3d import ShapeIndex
from ocular_skill.perception.roi import Roi
from ocular_skill.store import ObjectStore
from ocular_skill.types import Ranking, ViewDescriptors


@dataclass(frozen=True)
class Features2D:
    """The 2D descriptors of one ROI crop."""

    orb: OrbFeatures
    colour: np.ndarray
    stamp: float = 0.0


@dataclass(frozen=True)
class Features3D:
    """The 3D descriptors of one ROI cloud (``kind`` is "pfh" or "fpfh")."""

    shape: np.ndarray
    kind: str
    n_points: int
    stamp: float = 0.0


def describe_2d(roi: Roi, cfg: OcularConfig, stamp: float = 0.0) -> Features2D:
    """ORB keypoints/descriptors and the colour histogram of the ROI's masked crop."""
    return Features2D(extract_orb(roi.crop, roi.mask, cfg.orb), colour_histogram(roi.crop, roi.mask, cfg.colour), stamp)


def describe_3d(roi: Roi, cfg: OcularConfig, stamp: float = 0.0) -> Features3D:
    """Per-point PFH or FPFH descriptors of the ROI's filtered, downsampled cloud."""
    return Features3D(shape_descriptors(roi.points, cfg.shape), cfg.shape.descriptor, roi.n_points, stamp)


def make_view(f2d: Features2D, f3d: Features3D, stamp: float) -> ViewDescriptors:
    """One learned view from a frame's 2D and 3D descriptors."""
    return ViewDescriptors(
        orb=f2d.orb.descriptors, colour=f2d.colour, shape=f3d.shape, shape_kind=f3d.kind, n_points=f3d.n_points,
        stamp=stamp,
    )


def descriptor_params(cfg: OcularConfig) -> dict[str, Any]:
    """The configuration sections that determine descriptors, saved with each object for provenance."""
    return {name: dataclasses.asdict(getattr(cfg, name)) for name in ("roi", "orb", "colour", "shape")}


class StoreIndex:
    """Per-cue indexes over every learned view of every object, updated once per change of the store.

    An update reuses what the previous indexes hold for objects whose views did not change (:meth:`OrbIndex.build`,
    :meth:`ShapeIndex.build` with ``previous``), so a learning commit costs about the new object's share.

    Views whose 3D descriptor kind differs from the configured one (an object learned with PFH while the
    skill now runs FPFH) cannot be compared in 3D and are left out of the 3D index; ``skipped_3d`` names them.
    """

    def __init__(self, cfg: OcularConfig) -> None:
        self.cfg = cfg
        self.version: int | None = None
        self.orb_index = OrbIndex.build({}, cfg.matching)
        self.colour_index = ColourIndex.build({}, cfg.matching)
        self.shape_index = ShapeIndex.build({}, cfg.matching)
        self.texture: dict[str, float] = {}
        self.skipped_3d: list[str] = []
        self.calibration = Calibration.empty()  # weights and per-object thresholds from held-out learned views

    @property
    def names(self) -> list[str]:
        return sorted(self.texture)

    def refresh(self, store: ObjectStore) -> bool:
        """Rebuild the indexes if the store changed since the last build; True when it rebuilt."""
        if self.version == store.version:
            return False
        kind = self.cfg.shape.descriptor
        models = store.items()
        orb = {name: [v.orb for v in m.views] for name, m in models}
        colour = {name: [v.colour for v in m.views] for name, m in models}
        shape = {name: [v.shape for v in m.views if v.shape_kind == kind] for name, m in models}
        self.skipped_3d = [name for name, m in models if any(v.shape_kind != kind for v in m.views)]
        # the previous indexes keep what did not change: a commit indexes the new object, not the whole store
        self.orb_index = OrbIndex.build(orb, self.cfg.matching, previous=self.orb_index)
        self.colour_index = ColourIndex.build(colour, self.cfg.matching)
        self.shape_index = ShapeIndex.build({k: v for k, v in shape.items() if v}, self.cfg.matching,
                                            previous=self.shape_index)
        self.texture = {name: m.mean_keypoints for name, m in models}
        self.calibration = calibrate_index(self, models)  # perception/calibration.py (after the indexes: it ranks)
        self.version = store.version
        return True

    def rank_2d(self, f2d: Features2D) -> tuple[Ranking, Ranking]:
        """(ORB ranking, colour ranking) of one frame's 2D descriptors."""
        return self.rank_orb(f2d), self.rank_colour(f2d)

    def rank_orb(self, f2d: Features2D) -> Ranking:
        """The ORB ranking of one frame's 2D descriptors (label under the calibrated thresholds)."""
        return self.calibration.relabel(self.orb_index.rank(f2d.orb.descriptors))

    def rank_colour(self, f2d: Features2D) -> Ranking:
        """The colour ranking of one frame's 2D descriptors (label under the calibrated thresholds)."""
        return self.calibration.relabel(self.colour_index.rank(f2d.colour))

    def rank_3d(self, f3d: Features3D) -> Ranking:
        """The 3D ranking of one frame's shape descriptors (label under the calibrated thresholds)."""
        return self.calibration.relabel(self.shape_index.rank(f3d.shape))
