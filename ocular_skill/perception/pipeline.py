"""The per-frame perception chain, composed from the pure stages, and the recogniser over the store.

frame + hand -> :func:`~ocular_skill.perception.roi.extract_roi` -> :func:`describe_2d` (ORB + colour) and
:func:`describe_3d` (PFH/FPFH) -> :class:`StoreIndex` (one ranking per cue; in
:mod:`~ocular_skill.perception.store_index`, re-exported here). The behaviours call these one
step per behaviour; the benchmarks and tools call them directly. Everything here is numpy in, numpy out.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ocular_skill.config import OcularConfig
from ocular_skill.perception.calibration import calibrates
from ocular_skill.perception.features2d import OrbFeatures, colour_histogram, extract_orb
from ocular_skill.perception.features3d import shape_descriptors
from ocular_skill.perception.roi import Roi
from ocular_skill.perception.sightings import iter_sightings
from ocular_skill.perception.store_index import Features2D, Features3D, StoreIndex
from ocular_skill.types import ViewDescriptors

__all__ = ["Features2D", "Features3D", "StoreIndex", "calibrates", "describe_2d", "describe_3d", "describe_colour",
           "describe_mirrored", "describe_orb", "descriptor_params", "iter_sightings", "make_view",
           "sightings_per_view", "wants_sightings"]


def describe_2d(roi: Roi, cfg: OcularConfig, stamp: float = 0.0) -> Features2D:
    """ORB keypoints/descriptors and the colour histogram of the ROI's masked crop."""
    return Features2D(extract_orb(roi.crop, roi.mask, cfg.orb), colour_histogram(roi.crop, roi.mask, cfg.colour), stamp)


def describe_colour(roi: Roi, cfg: OcularConfig, stamp: float = 0.0, orb: OrbFeatures | None = None,
                    orb_stamp: float | None = None) -> Features2D:
    """The colour histogram of the ROI's masked crop, with the ORB features of another frame (``orb_stamp``) or none:
    what an interleaved tick brings (:class:`Features2D`)."""
    return Features2D(orb, colour_histogram(roi.crop, roi.mask, cfg.colour), stamp, orb_stamp)


def describe_orb(roi: Roi, cfg: OcularConfig) -> OrbFeatures:
    """The ORB keypoints and descriptors of the ROI's masked crop."""
    return extract_orb(roi.crop, roi.mask, cfg.orb)


def describe_mirrored(roi: Roi, cfg: OcularConfig) -> OrbFeatures | None:
    """With ``orb.mirror_views``, the ORB features of the ROI's masked crop mirrored left-right (keypoints in the
    crop's own coordinates), which a learned view keeps beside its own (:func:`make_view`); None when it is off.

    Why: a view learned in one session is recognised in another from the side the person shows then, and for the
    many objects that are (nearly) mirror-symmetric, a cup, a bottle, a bulb, a pair of scissors, the side not seen
    looks like the mirror image of the side seen; the ORB and TEBLID descriptors are rotation- but not
    mirror-invariant. Measured on CORe50 across sessions from one view with the cross-session profile (README,
    "Accuracy on real data"): fused top-1 0.396 -> 0.431 over nine perturbed runs, higher in eight of the nine."""
    if not cfg.orb.mirror_views:
        return None
    crop = np.ascontiguousarray(roi.crop[:, ::-1])
    mask = None if roi.mask is None else np.ascontiguousarray(roi.mask[:, ::-1])
    features = extract_orb(crop, mask, cfg.orb)
    keypoints = features.keypoints.copy()
    if len(keypoints):
        keypoints[:, 0] = np.float32(crop.shape[1] - 1) - keypoints[:, 0]
    return OrbFeatures(keypoints, features.descriptors)


def describe_3d(roi: Roi, cfg: OcularConfig, stamp: float = 0.0) -> Features3D:
    """Per-point PFH or FPFH descriptors of the ROI's filtered, downsampled cloud."""
    return Features3D(shape_descriptors(roi.points, cfg.shape), cfg.shape.descriptor, roi.n_points, stamp)


def make_view(f2d: Features2D, f3d: Features3D, stamp: float, mirrored: OrbFeatures | None = None) -> ViewDescriptors:
    """One learned view from a frame's 2D and 3D descriptors; ``mirrored`` (:func:`describe_mirrored`) adds the ORB
    descriptors of the mirrored crop to the view's own."""
    orb = f2d.require_orb().descriptors
    if mirrored is not None and len(mirrored):
        orb = np.ascontiguousarray(np.concatenate([orb, mirrored.descriptors]))
    return ViewDescriptors(
        orb=orb, colour=f2d.colour, shape=f3d.shape, shape_kind=f3d.kind, n_points=f3d.n_points, stamp=stamp,
    )


def descriptor_params(cfg: OcularConfig) -> dict[str, Any]:
    """The configuration sections that determine descriptors, saved with each object for provenance."""
    return {name: dataclasses.asdict(getattr(cfg, name)) for name in ("roi", "orb", "colour", "shape")}


def sightings_per_view(cfg: OcularConfig, views: int) -> int:
    """How many synthetic sightings (:mod:`~ocular_skill.perception.sightings`) of each learned view's crop an
    object learned from ``views`` views keeps for the calibration: ``vote.calibration_sightings`` spread over its
    views (rounded up): one view's are its held-out views for the weights (nothing real can be held out), more
    views' are ranked with their held-out view for the ORB floors; 0 when the store is not calibrated."""
    return -(-cfg.vote.calibration_sightings // max(1, views)) if calibrates(cfg) else 0


def wants_sightings(cfg: OcularConfig, views: int) -> int:
    """How many synthetic sightings an object learned from ``views`` views keeps in all
    (:func:`sightings_per_view` of each view, stored view-major)."""
    return sightings_per_view(cfg, views) * max(1, views)
