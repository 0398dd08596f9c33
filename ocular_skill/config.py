"""Every tunable of the skill, with its default, in one typed place.

``config/ocular.yaml`` mirrors these dataclasses key for key (with a comment each); a YAML file may set any
subset, and :func:`load_config` rejects unknown keys and ill-typed values with the file, line and key.
Defaults are the 2014 OCULAR thesis' figures unless a comment says why they differ.

Every field is checked as its section is built (``load_config``, ``ocular tree check --config``: at the key's line)
against what the libraries accept (OpenCV's ORB asserts ``scale_factor > 1``, FLANN's LSH ``1 <= key_size <= 32``)
and what keeps a tick bounded (a huge ``nfeatures`` would allocate gigabytes per frame); NaN and inf are refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ocular_skill.paths import DEFAULT_CONFIG_FILE as DEFAULT_CONFIG_FILE  # re-exported: the shipped defaults
from ocular_skill.types import CUES
from ocular_skill.yamlsupport import YamlError, build_dataclass, load_marked


def _number(section: str, name: str, value: object, lo: float | None = None, hi: float | None = None, *,
            lo_open: bool = False, hi_open: bool = False, why: str = "") -> None:
    """``ValueError`` naming ``section.name`` unless ``value`` is a finite number in the given interval."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo  # type: ignore[operator]
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi  # type: ignore[operator]
    if ok:
        return
    if lo is not None and hi is not None:
        interval = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        interval = f"{'>' if lo_open else '>='} {lo:g}"
    elif hi is not None:
        interval = f"{'<' if hi_open else '<='} {hi:g}"
    else:
        interval = "finite"
    raise ValueError(f"{section}.{name} must be a finite number {interval}{f' ({why})' if why else ''}, "
                     f"got {value!r}")


def _choice(section: str, name: str, value: object, choices: tuple[str, ...]) -> None:
    """``ValueError`` naming ``section.name`` and the ``choices`` unless ``value`` is one of them."""
    if value not in choices:
        raise ValueError(f"{section}.{name} must be {' or '.join(map(repr, choices))}, got {value!r}")


@dataclass(frozen=True)
class RoiConfig:
    """3D box around the hand and the matching 2D crop."""

    half_size: tuple[float, float, float] = (0.10, 0.10, 0.05)  # metres, x/y/z half-extents around the hand joint
    min_hand_confidence: float = 0.5  # hand joints below this confidence are not used
    drop_background: bool = True  # drop points farther than the hand depth + background_margin
    background_margin: float = 0.03  # metres behind the hand joint kept (< half_size z, so the cut bites)
    drop_forearm: bool = True  # drop points near the elbow->hand segment (the arm caused false matches)
    forearm_radius: float = 0.045  # metres around the elbow->hand segment treated as forearm
    forearm_keep: float = 0.04  # metres from the hand joint towards the elbow that are never dropped
    voxel_size: float = 0.01  # metres; 0 disables voxel downsampling
    min_points: int = 50  # a ROI with fewer 3D points (before downsampling) is invalid
    crop_min_side: int = 128  # px; smaller 2D crops are upscaled so ORB finds keypoints (0 disables)
    max_crop_side: int = 512  # px; longer crops shrink to it (1080p at 0.3 m: ~800 px; 640x480 from 1 m: <290; 0: off)
    mask_2d: bool = True  # mask colour pixels whose depth is outside the 3D ROI

    def __post_init__(self) -> None:
        if len(self.half_size) != 3 or not all(math.isfinite(h) and h > 0 for h in self.half_size):
            raise ValueError(f"roi.half_size must be positive x/y/z half-extents (3 numbers), got {self.half_size}")
        for name in ("background_margin", "forearm_radius", "forearm_keep", "voxel_size"):
            _number("roi", name, getattr(self, name), 0)
        for h in self.half_size:
            _number("roi", "half_size", h, 0, 2.0, lo_open=True, why="metres; an arm's reach around the hand at most")
        _number("roi", "min_hand_confidence", self.min_hand_confidence, 0, 1)
        if self.voxel_size != 0:
            _number("roi", "voxel_size", self.voxel_size, 1e-4, 0.1, why="metres, or 0 for no downsampling")
        _number("roi", "min_points", self.min_points, 0)
        _number("roi", "crop_min_side", self.crop_min_side, 0, 1024,
                why="px; 0 disables upscaling; larger crops cost memory and ORB time on every frame")
        lo = max(self.crop_min_side, 64) if self.max_crop_side else 0
        _number("roi", "max_crop_side", self.max_crop_side, lo, 4096, why="px, or 0 for no bound; at least 64 and "
                "crop_min_side, which small crops are upscaled to")


@dataclass(frozen=True)
class OrbConfig:
    """OpenCV ORB detector/extractor on the masked crop."""

    nfeatures: int = 250  # maximum keypoints per view (500 matched no better on LM-O/CORe50 and ranks ~3x slower)
    scale_factor: float = 1.2  # pyramid decimation ratio
    nlevels: int = 8  # pyramid levels
    edge_threshold: int = 15  # px border without features (OpenCV default 31 finds none on small crops)
    patch_size: int = 15  # px patch of the oriented BRIEF descriptor
    fast_threshold: int = 10  # FAST corner threshold (OpenCV default 20; lower finds more on low texture)
    min_side: int = 0  # px; >0: detect on the grey crop upscaled so its shorter side is at least this (0: off)
    object_side: int = 0  # px; >0: upscaled (up to 3x) so the object's mask spans about this, not min_side (0: off)
    descriptor: Literal["orb", "teblid"] = "orb"  # teblid: OpenCV contrib's TEBLID-256 on the ORB keypoints
    mirror_views: bool = False  # a learned view also keeps the ORB of its crop mirrored (a symmetric object's far side)

    def __post_init__(self) -> None:
        _number("orb", "nfeatures", self.nfeatures, 1, 10_000, why="OpenCV allocates per feature and level")
        _number("orb", "scale_factor", self.scale_factor, 1, 4, lo_open=True, why="OpenCV ORB asserts > 1")
        _number("orb", "nlevels", self.nlevels, 1, 32)
        top = self.scale_factor ** (self.nlevels - 1)  # how much the top pyramid level shrinks the crop
        _number("orb", "scale_factor ** (nlevels - 1)", top, hi=64, why="beyond, below a pixel: OpenCV fails")
        _number("orb", "edge_threshold", self.edge_threshold, 0, 255)
        _number("orb", "patch_size", self.patch_size, 2, 255, why="OpenCV ORB asserts >= 2")
        _number("orb", "fast_threshold", self.fast_threshold, 0, 255, why="an 8-bit intensity difference")
        _number("orb", "min_side", self.min_side, 0, 1024, why="px; 0: off; larger crops cost ORB time on every frame")
        _number("orb", "object_side", self.object_side, 0, 1024, why="px; 0: off")
        _choice("orb", "descriptor", self.descriptor, ("orb", "teblid"))


@dataclass(frozen=True)
class ColourConfig:
    """Hue-saturation (or CIELAB) histogram of the masked crop (texture-poor objects still have colour)."""

    hue_bins: int = 16  # bins over OpenCV hue 0..180
    saturation_bins: int = 8  # bins over saturation 0..256
    min_value: int = 30  # pixels darker than this (HSV value) are left out: their hue is noise
    grey_bins: int = 0  # >0: achromatic pixels (dark or unsaturated) counted in this many brightness bins instead
    grey_saturation: int = 25  # with grey_bins: pixels less saturated than this are achromatic
    space: Literal["hsv", "lab"] = "hsv"  # lab: L* x a* x b* grid, hue keys unused (wins across sessions, not in one)
    lightness_bins: int = 3  # with space lab: bins over L* 0..256 (8-bit OpenCV Lab)
    chroma_bins: int = 8  # with space lab: bins over each of a* and b* 0..256

    def __post_init__(self) -> None:
        _choice("colour", "space", self.space, ("hsv", "lab"))
        _number("colour", "lightness_bins", self.lightness_bins, 1, 256, why="8-bit L*")
        _number("colour", "chroma_bins", self.chroma_bins, 1, 64, why="8-bit a*, b*; chroma_bins ** 2 bins")
        _number("colour", "hue_bins", self.hue_bins, 1, 180, why="OpenCV's 8-bit hue has 180 values")
        _number("colour", "saturation_bins", self.saturation_bins, 1, 256)
        _number("colour", "min_value", self.min_value, 0, 255)
        _number("colour", "grey_bins", self.grey_bins, 0, 256, why="0: no grey bins")
        _number("colour", "grey_saturation", self.grey_saturation, 0, 255)


@dataclass(frozen=True)
class ShapeConfig:
    """3D local descriptors on the ROI cloud."""

    descriptor: Literal["pfh", "fpfh"] = "fpfh"  # pfh: own numpy PFH (125 bins); fpfh: Open3D (33 bins)
    normal_radius: float = 0.03  # metres, neighbourhood for normal estimation
    feature_radius: float = 0.03  # metres, neighbourhood for the descriptor
    max_neighbours: int = 40  # cap on neighbours per point (PFH is quadratic in them)
    min_neighbours: int = 5  # points with fewer neighbours (itself included) in feature_radius get no descriptor
    max_descriptors: int = 150  # describe at most this many points, spread over the ROI (0: all); bounds matching
    rate_hz: float = 15.0  # 3D descriptors run at most this often (the thesis measured ~15 Hz)
    interleave: bool = True  # recognising: ORB computed with 3D on its ticks, matched with it on the next
    match_next_tick: bool = True  # 3D descriptors reach recognition the tick after they are computed (not both in one)

    def __post_init__(self) -> None:
        for name in ("normal_radius", "feature_radius", "rate_hz"):
            _number("shape", name, getattr(self, name), 0, lo_open=True)
        for name in ("normal_radius", "feature_radius"):
            _number("shape", name, getattr(self, name), 0, 1.0, lo_open=True, why="metres")
        _number("shape", "max_neighbours", self.max_neighbours, 3, 1000,
                why="normals need 3 points; PFH is quadratic in them")
        _number("shape", "max_descriptors", self.max_descriptors, 0, why="0: every point")
        if not (2 <= self.min_neighbours <= self.max_neighbours):
            raise ValueError(
                f"shape.min_neighbours must be in [2, max_neighbours={self.max_neighbours}], got {self.min_neighbours}"
            )


@dataclass(frozen=True)
class MatchingConfig:
    """Per-frame matching of each cue against every learned view."""

    orb_matcher: Literal["ivf", "bruteforce", "flann_lsh"] = "ivf"  # ivf: inverted file of all views; bruteforce: exact
    orb_probes: int = 8  # ivf: vocabulary leaves searched per query descriptor (more: closer to exact, slower)
    orb_words: int = 0  # ivf: vocabulary leaves (0: one per 48 stored descriptors, retrained as the store grows)
    lsh_table_number: int = 6  # FLANN LSH tables
    lsh_key_size: int = 12  # FLANN LSH key bits
    lsh_multi_probe_level: int = 1  # FLANN LSH multi-probe level
    ratio: float = 0.8  # ORB ratio test: nearest object's distance < ratio x the nearest other object's
    max_hamming: int = 64  # a match farther than this (of 256 bits) is discarded
    orb_min_score: float = 0.05  # below this share of matched query keypoints the ORB cue says unknown
    orb_min_evidence: float = 1.0  # ORB best must lead the second by this many std errors, (B-S)/sqrt(B+S) votes
    colour_metric: Literal["bhattacharyya", "chi2", "intersection"] = "bhattacharyya"  # histogram similarity
    colour_min_score: float = 0.5  # similarity (1 = identical) below which the colour cue says unknown
    shape_metric: Literal["chi2", "l2"] = "chi2"  # histogram distance for 3D nearest neighbours
    shape_checks: int = 32  # 3D: KD-forest leaves visited per histogram (more: nearer exact, slower; 0: exact search)
    shape_min_score: float = 0.1  # below this score (share of query descriptors voting) the 3D cue says unknown
    shape_ratio: float = 0.9  # a 3D descriptor votes if nearer than this times the nearest of any other object
    shape_max_distance: float = 0.0  # open-set limit, sqrt chi2 of unit-mass histograms (0.18 measured; 0: off)
    min_margin: float = 0.05  # best must beat the second best by this (relative) margin, else unknown

    def __post_init__(self) -> None:
        _number("matching", "lsh_table_number", self.lsh_table_number, 1, 64)
        _number("matching", "lsh_key_size", self.lsh_key_size, 1, 32, why="FLANN's LSH refuses other key sizes")
        _number("matching", "lsh_multi_probe_level", self.lsh_multi_probe_level, 0, 3,
                why="probes grow as key_size ** level")
        _number("matching", "ratio", self.ratio, 0, 1, lo_open=True)
        _number("matching", "max_hamming", self.max_hamming, 0, 256, why="bits of a 256-bit ORB descriptor")
        _number("matching", "orb_probes", self.orb_probes, 1, 4096, why="vocabulary leaves searched per descriptor")
        _number("matching", "orb_words", self.orb_words, 0, 32767, why="0: sized from the store")
        for name in ("orb_min_score", "colour_min_score", "shape_min_score"):
            _number("matching", name, getattr(self, name), 0, 1)
        _number("matching", "orb_min_evidence", self.orb_min_evidence, 0)
        _number("matching", "shape_checks", self.shape_checks, 0, 100_000, why="0: exact search")
        _number("matching", "shape_ratio", self.shape_ratio, 0, 1, lo_open=True)
        _number("matching", "shape_max_distance", self.shape_max_distance, 0, why="0: off")
        _number("matching", "min_margin", self.min_margin, 0, 1, hi_open=True)


@dataclass(frozen=True)
class VoteConfig:
    """The decision over the last frames (the thesis' "system output"); weights are relative (see vote.py)."""

    window: int = 15  # per-frame predictions kept per cue (0.5 s at 30 Hz; thesis 30, for label fusion)
    weight_orb: float = 0.6  # thesis: w2d = 0.6 (weights are normalised over the cues with predictions)
    weight_shape: float = 0.4  # thesis: w3d = 0.4
    weight_colour: float = 0.4  # the colour cue's own weight (not in the thesis)
    adaptive: bool = False  # set weights per object from its texture (FR031, never implemented in 2014)
    textured_keypoints: int = 100  # with adaptive: mean ORB keypoints per view at which ORB gets full weight
    min_confidence: float = 0.5  # winner needs this weighted share: one cue alone (ORB 0.43) is not enough
    min_margin: float = 0.1  # winner must lead the runner-up by this much, else unknown
    min_frames: int = 5  # fewer predictions than this in the window (all cues together): no decision yet
    fusion: Literal["labels", "scores", "confidence"] = "scores"  # labels: thesis; scores, confidence: vote.py
    calibration_folds: int = 5  # scores: folds of held-out learned views for weights and thresholds (0: none)
    calibration_max_views: int = 10  # held-out views per object at most (bounds the work after each store change)
    calibration_slack: float = 0.7  # per-object threshold = this x the median score of its held-out views
    calibration_sightings: int = 8  # sightings of a one-view object's crop stored with it, held out for the weights
    calibration_background: bool = True  # calibrate in a low-priority worker process, not in the tick (tree only)

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ValueError(f"vote.window must be >= 1, got {self.window}")
        _choice("vote", "fusion", self.fusion, ("labels", "scores", "confidence"))
        _number("vote", "calibration_folds", self.calibration_folds, 0, 100, why="0 or 1: no calibration")
        _number("vote", "calibration_max_views", self.calibration_max_views, 0, 10000, why="0: every view")
        _number("vote", "calibration_sightings", self.calibration_sightings, 0, 100, why="0: none")
        _number("vote", "calibration_slack", self.calibration_slack, 0, 1, lo_open=True,
                why="above 1 the threshold would reject most of the object's own views")
        weights = {f"weight_{cue}": getattr(self, f"weight_{cue}") for cue in CUES}
        for name, w in weights.items():
            if not (math.isfinite(w) and w >= 0):
                raise ValueError(f"vote.{name} must be a finite number >= 0, got {w}")
        if not any(w > 0 for w in weights.values()):
            raise ValueError(f"vote: at least one of {', '.join(weights)} must be > 0")
        if self.textured_keypoints <= 0:
            raise ValueError(f"vote.textured_keypoints must be > 0, got {self.textured_keypoints}")
        for name in ("min_confidence", "min_margin"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise ValueError(f"vote.{name} must be in [0, 1], got {v}")
        most = len(CUES) * self.window  # every cue's window full: more can never be reached
        if not (0 <= self.min_frames <= most):
            raise ValueError(f"vote.min_frames must be in [0, {most}] ({len(CUES)} cues x window {self.window}), "
                             f"got {self.min_frames}")


@dataclass(frozen=True)
class GestureConfig:
    """LEARN (arm stretched to the camera) vs RECOGNISE (hand near the body)."""

    rule: Literal["distance", "distance_and_straight"] = "distance"  # thesis: hand-torso distance only
    learn_enter: float = 0.5  # metres hand-torso distance to enter LEARN (thesis: 0.5 m)
    learn_leave: float = 0.4  # metres below which LEARN is left (hysteresis)
    reference_distance: float = 1.5  # metres; thresholds scale with torso depth / this (0 disables scaling)
    min_scale: float = 0.8  # lower clamp of the distance scaling
    max_scale: float = 1.2  # upper clamp of the distance scaling
    straightness: float = 0.9  # with distance_and_straight: (shoulder->hand) / (upper arm + forearm) >= this
    debounce_frames: int = 5  # consecutive frames a new gesture must persist before it switches (5 = 1/6 s at 30 Hz)
    min_confidence: float = 0.5  # joint confidence needed to classify at all
    hand_loss_timeout: float = 1.0  # seconds (skeleton stamps) the held hand may be lost before another hand is used
    max_arm_length: float = 1.0  # metres shoulder->hand; longer is a tracking error, not evidence of a gesture
    max_reach: float = 1.5  # metres torso->hand; farther is a tracking error (shoulder offset + the longest arm)
    max_hand_speed: float = 10.0  # m/s between skeleton samples; faster is a tracking jump (a throw's peak ~10 m/s)

    def __post_init__(self) -> None:
        _number("gesture", "hand_loss_timeout", self.hand_loss_timeout, 0, 60, why="seconds")
        _number("gesture", "max_arm_length", self.max_arm_length, 0.3, 3.0, why="metres")
        _number("gesture", "max_reach", self.max_reach, 0.3, 3.0, why="metres")
        _number("gesture", "max_hand_speed", self.max_hand_speed, 0.5, 100.0, why="m/s")
        if self.max_reach <= self.learn_enter * self.max_scale:
            raise ValueError(f"gesture.max_reach {self.max_reach:g} m must exceed the largest LEARN threshold "
                             f"(learn_enter x max_scale = {self.learn_enter * self.max_scale:g} m)")
        _choice("gesture", "rule", self.rule, ("distance", "distance_and_straight"))
        for name in ("learn_enter", "learn_leave", "reference_distance", "min_scale", "max_scale", "straightness"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"gesture.{name} must be a finite number, got {v}")
        if not (0 < self.learn_leave <= self.learn_enter):
            raise ValueError(f"gesture needs 0 < learn_leave <= learn_enter, got {self.learn_leave}/{self.learn_enter}")
        if self.reference_distance < 0:
            raise ValueError(f"gesture.reference_distance must be >= 0 (0: no scaling), got {self.reference_distance}")
        if not (0 < self.min_scale <= self.max_scale):
            raise ValueError(f"gesture needs 0 < min_scale <= max_scale, got {self.min_scale}, {self.max_scale}")
        if not (0 < self.straightness <= 1):
            raise ValueError(f"gesture.straightness must be in (0, 1], got {self.straightness}")
        if self.debounce_frames < 1:
            raise ValueError(f"gesture.debounce_frames must be >= 1, got {self.debounce_frames}")
        if not (0 <= self.min_confidence <= 1):
            raise ValueError(f"gesture.min_confidence must be in [0, 1], got {self.min_confidence}")


@dataclass(frozen=True)
class LearningConfig:
    """Timed multi-view learning cycles."""

    views: int = 5  # views captured per object (the thesis ran 1, 5 and 10)
    view_interval: float = 1.0  # seconds between views, on the injected clock
    timeout: float = 30.0  # seconds; a cycle that cannot capture all views by then is aborted, nothing written
    min_points: int = 50  # a view needs at least this many 3D ROI points
    min_keypoints: int = 0  # and at least this many ORB keypoints (0: texture-poor objects are allowed)
    name_prefix: str = "object_"  # unnamed objects become object_<n>

    def __post_init__(self) -> None:
        _number("learning", "views", self.views, 1, 1000)
        _number("learning", "view_interval", self.view_interval, 0, 3600, why="seconds")
        _number("learning", "timeout", self.timeout, 0, 86400, lo_open=True, why="seconds")
        if (self.views - 1) * self.view_interval >= self.timeout:
            raise ValueError(f"learning: {self.views} views {self.view_interval:g} s apart take "
                             f"{(self.views - 1) * self.view_interval:g} s, not less than timeout {self.timeout:g} s: "
                             "no cycle could ever finish")
        _number("learning", "min_points", self.min_points, 0)
        _number("learning", "min_keypoints", self.min_keypoints, 0)
        from ocular_skill.store import sanitise_name  # lazy: the store imports this module

        try:
            sanitise_name(f"{self.name_prefix}1")
        except ValueError as exc:
            raise ValueError(f"learning.name_prefix {self.name_prefix!r} cannot start an object name: {exc}") from None


@dataclass(frozen=True)
class RecognitionConfig:
    """Publishing the decided object."""

    publish_period: float = 0.5  # seconds between published answers (the thesis: ~1 s; 0.5 halves the wait)
    publish_early: bool = True  # also publish as soon as the vote is decisive
    decisive_confidence: float = 0.7  # vote share that counts as decisive (0.71 = two of the three cues agree)

    def __post_init__(self) -> None:
        _number("recognition", "publish_period", self.publish_period, 0, 3600, lo_open=True, why="seconds")
        _number("recognition", "decisive_confidence", self.decisive_confidence, 0, 1)


@dataclass(frozen=True)
class IntakeConfig:
    """Taking frames from a source."""

    max_age: float = 0.5  # seconds; older frames are stale and the intake fails
    max_skeleton_age: float = 0.5  # seconds between frame and skeleton stamps before the skeleton is dropped
    detect_frozen: bool = True  # new stamps on the last pixels are a frozen driver (off: a noise-free sim camera)

    def __post_init__(self) -> None:
        _number("intake", "max_age", self.max_age, 0, 3600, lo_open=True, why="seconds")
        _number("intake", "max_skeleton_age", self.max_skeleton_age, 0, 3600, why="seconds")


SkeletonSource = Literal["markers", "tf", "depth", "auto"]
"""Where the skeleton comes from (``skeleton.source``); see :class:`SkeletonConfig`."""


@dataclass(frozen=True)
class SkeletonConfig:
    """Where the skeleton comes from: a body tracker, or the person and hand found in the depth image alone."""

    source: SkeletonSource = "markers"  # markers/tf: a tracker (replay: the bag's); depth: from depth alone; auto: both
    min_depth: float = 0.8  # metres; the body's range starts here (an arm or object stretched nearer is joined)
    max_depth: float = 3.0  # metres; farther depth is background (the working range ends here)
    grid_width: int = 160  # cells; the depth image is subsampled to about this width (640x480 -> step 4)
    depth_jump: float = 0.05  # neighbouring cells further apart in depth than this share of their depth are separate
    drop_horizontal: bool = True  # cells of horizontal surfaces (floor, table tops) split people from what they touch
    horizontal_angle: float = 30.0  # degrees between a cell's normal and camera_up within which it is horizontal
    camera_up: tuple[float, float, float] = (0.0, -1.0, 0.0)  # the world's up in the camera optical frame
    min_area: float = 0.05  # square metres a region needs to be a person (a head and shoulders are ~0.1)
    torso_below_head: float = 0.6  # metres from the top of the head down to the torso joint (mid-trunk)
    torso_behind_surface: float = 0.07  # metres from the body's front surface back to the torso joint
    min_reach: float = 0.12  # metres a hand reaches out of the body (to the camera or past the shoulder) to count
    second_person: float = 0.3  # another person-shaped region this share of the person's area makes it ambiguous
    weak_factor: float = 0.4  # joint confidences are multiplied by this per weakness (two people, border, no torso)

    def __post_init__(self) -> None:
        _choice("skeleton", "source", self.source, ("markers", "tf", "depth", "auto"))
        _number("skeleton", "min_depth", self.min_depth, 0.1, 20.0, why="metres")
        _number("skeleton", "max_depth", self.max_depth, 0.1, 20.0, why="metres")
        if not self.min_depth < self.max_depth:
            raise ValueError(f"skeleton needs min_depth < max_depth, got {self.min_depth:g} / {self.max_depth:g}")
        _number("skeleton", "grid_width", self.grid_width, 32, 1280, why="cells; the cost grows with its square")
        _number("skeleton", "depth_jump", self.depth_jump, 0, 1, lo_open=True, why="a share of the depth")
        _number("skeleton", "horizontal_angle", self.horizontal_angle, 0, 90, hi_open=True, why="degrees")
        if len(self.camera_up) != 3 or not all(math.isfinite(v) for v in self.camera_up) \
                or math.hypot(*self.camera_up) < 1e-6:
            raise ValueError(f"skeleton.camera_up must be a non-zero direction (3 numbers), got {self.camera_up}")
        _number("skeleton", "min_area", self.min_area, 0.01, 2.0, why="square metres")
        _number("skeleton", "torso_below_head", self.torso_below_head, 0.2, 1.2, why="metres")
        _number("skeleton", "torso_behind_surface", self.torso_behind_surface, 0, 0.3, why="metres")
        _number("skeleton", "min_reach", self.min_reach, 0.02, 1.0, why="metres")
        _number("skeleton", "second_person", self.second_person, 0, 1, lo_open=True)
        _number("skeleton", "weak_factor", self.weak_factor, 0, 1)


@dataclass(frozen=True)
class SyncConfig:
    """Frames from image topics by header stamp (bag replay and the ROS node; messages/pairing.py)."""

    pair_tolerance: float = 0.02  # seconds; colour and depth further apart are no pair (CameraInfo may lead by this)
    skeleton_max_age: float = 0.5  # seconds; a frame takes the newest earlier skeleton, none when older than this
    tf_group_window: float = 0.005  # seconds; TF joint transforms of one body this close form one skeleton sample
    person: Literal["closest", "lowest_id"] = "closest"  # who to follow first: nearest or lowest id (then kept)

    def __post_init__(self) -> None:
        for name in ("pair_tolerance", "skeleton_max_age", "tf_group_window"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"sync.{name} must be a finite number of seconds >= 0, got {v!r}")
        _choice("sync", "person", self.person, ("closest", "lowest_id"))


@dataclass(frozen=True)
class StoreConfig:
    """Where learned objects live."""

    directory: str = "~/.local/share/ocular_skill/objects"  # one .npz per object; created on first write

    def __post_init__(self) -> None:
        if not isinstance(self.directory, str) or not self.directory.strip():
            raise ValueError(f"store.directory must name a directory, got {self.directory!r}")
        if "\0" in self.directory:
            raise ValueError(f"store.directory must not contain a NUL byte, got {self.directory!r}")


Reliability = Literal["best_available", "reliable", "best_effort"]
"""QoS reliability of a subscription. best_available takes what the publishers discovered when the subscription
is created offer (reliable if none is up yet, so a best-effort camera started later is never heard)."""


@dataclass(frozen=True)
class RosConfig:
    """The ROS 2 node and plugin (ocular_skill.ros): input topics, their QoS, the tick rate (pairing: sync)."""

    rate_hz: float = 30.0  # tick rate of the node's timer; a tick longer than 1/rate_hz is counted, never queued
    color_topic: str = "/camera/color/image_raw"  # sensor_msgs/Image rgb8 or bgr8 (rgba8/bgra8 too)
    depth_topic: str = "/camera/depth/image_raw"  # sensor_msgs/Image 16UC1 mm or 32FC1 m, registered to colour
    camera_info_topic: str = "/camera/color/camera_info"  # sensor_msgs/CameraInfo of the colour camera
    skeleton_topic: str = "/body_tracking_data"  # visualization_msgs/MarkerArray (Azure Kinect body tracking)
    color_qos: Reliability = "reliable"  # reliable kept the most frames here; best_effort for such drivers
    depth_qos: Reliability = "reliable"  # as color_qos
    camera_info_qos: Reliability = "reliable"  # as color_qos
    skeleton_qos: Reliability = "reliable"  # as color_qos
    qos_depth: int = 10  # history depth of every subscription (5 lost more reliable frames than 10 here)
    stall_timeout: float = 1.0  # seconds without a message before a topic is reported stalled
    warn_period: float = 5.0  # seconds between repeats of one warning (per topic and reason)

    def __post_init__(self) -> None:
        _number("ros", "rate_hz", self.rate_hz, 0, 1000, lo_open=True, why="a faster tick timer only spins the CPU")
        for name in ("stall_timeout", "warn_period"):
            _number("ros", name, getattr(self, name), 0, lo_open=True)
        _number("ros", "qos_depth", self.qos_depth, 1, 1000, why="messages DDS keeps per subscription")
        for name in ("color_topic", "depth_topic", "camera_info_topic", "skeleton_topic"):
            if not getattr(self, name).strip():
                raise ValueError(f"ros.{name} must name a topic, got an empty string")


@dataclass(frozen=True)
class OcularConfig:
    """The whole skill's configuration."""

    roi: RoiConfig = field(default_factory=RoiConfig)
    orb: OrbConfig = field(default_factory=OrbConfig)
    colour: ColourConfig = field(default_factory=ColourConfig)
    shape: ShapeConfig = field(default_factory=ShapeConfig)
    matching: MatchingConfig = field(default_factory=MatchingConfig)
    vote: VoteConfig = field(default_factory=VoteConfig)
    gesture: GestureConfig = field(default_factory=GestureConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)
    recognition: RecognitionConfig = field(default_factory=RecognitionConfig)
    intake: IntakeConfig = field(default_factory=IntakeConfig)
    skeleton: SkeletonConfig = field(default_factory=SkeletonConfig)
    sync: SyncConfig = field(default_factory=SyncConfig)
    store: StoreConfig = field(default_factory=StoreConfig)
    ros: RosConfig = field(default_factory=RosConfig)

    def __post_init__(self) -> None:
        if self.learning.min_keypoints > self.orb.nfeatures:
            raise ValueError(f"learning.min_keypoints {self.learning.min_keypoints} is more than orb.nfeatures "
                             f"{self.orb.nfeatures} keypoints: no view could ever be taken")


def load_config(path: str | Path | None = None) -> OcularConfig:
    """Load a YAML config (a partial one is fine: missing keys keep their defaults).

    ``None`` gives the built-in defaults. Errors are :class:`~ocular_skill.yamlsupport.YamlError` (file, line, key).
    """
    if path is None:
        return OcularConfig()
    data = load_marked(path)
    if data is None:
        return OcularConfig()
    if not isinstance(data, dict):
        raise YamlError("a config file must be a mapping of sections (roi:, orb:, ...)", path, 1)
    return build_dataclass(OcularConfig, data, "config")
