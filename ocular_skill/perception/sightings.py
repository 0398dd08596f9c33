"""Synthetic sightings of a learned view: its crop seen again under the changes between two real sightings.

An object learned from a single view has nothing the calibration (:mod:`~ocular_skill.perception.calibration`)
can hold out, so without sightings the configured weights apply however unsuited they are to the objects at
hand. A sighting re-renders the learned view's own crop and mask as another sighting would show them and
describes it with the cues' own functions; the calibration ranks it against the learned views (its source
included, as a real second sighting would be) and rates the cues on it as on a held-out view. Each sighting
draws every change, seeded, so the same view always gives the same sightings:

- viewpoint: in-plane rotation within ``ROTATION`` degrees, scale within ``SCALE``, and a perspective warp moving
  each corner by up to ``PERSPECTIVE`` of the shorter side (a tilt of the object);
- distance and focus: the crop passes through ``RESOLUTION`` of its resolution, then a Gaussian blur (``BLUR``);
- illumination: brightness gain within ``GAIN``, a colour cast of up to ``CAST`` per channel, gamma within
  ``GAMMA``, and sensor noise (``NOISE``);
- partial occlusion: a rectangle of ``OCCLUSION`` of each side, centred on an object pixel, leaves the mask
  (the hand moved over the object).

Held out in the calibration (``vote.calibration_sightings`` per one-view object, :func:`sighting_scores`), they set
the weights where nothing else can. An object learned from more views keeps as many spread over them
(``pipeline.sightings_per_view``); a held-out view's are ranked in its fold, without their source, and give the
calibration's ORB floors (what a view seen otherwise than at learning scores).
``ocular bench accuracy``, 1 learned view, 8 sightings per view: on CORe50
across sessions the sightings are ranked right by ORB 0.74, by colour 0.29 (look-alike colours, relit), weights
ORB 0.9 (the configured 0.6 trusted colour: its scores are larger), fused top-1 0.12 -> 0.24 (ORB 0.17); on LM-O's
texture-poor objects ORB 0.91, colour 0.66, weights ORB 0.6 as configured (fused 0.90, colour 0.89, ORB 0.20;
the weightings that rank the sightings equally well include the configured one, which wins the tie).
Not modelled: the background (the masks leave it out; the tree's by depth) and the object's other sides.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import cv2
import numpy as np

from ocular_skill.config import OcularConfig
from ocular_skill.perception.features2d import colour_histogram, extract_orb
from ocular_skill.perception.held_out import HeldOut, _spread, _Views
from ocular_skill.perception.store_index import Features2D
from ocular_skill.types import ScoreRow, Sighting

ROTATION = 30.0
"""Degrees of in-plane rotation either way."""
SCALE = (0.75, 1.25)
"""Range of the scale change."""
PERSPECTIVE = 0.18
"""Each corner moves by up to this share of the crop's shorter side (a tilt)."""
GAIN = (0.7, 1.3)
"""Range of the brightness gain."""
CAST = 0.12
"""Per-channel gain within 1 +- this (a colour cast of the light)."""
GAMMA = (0.8, 1.25)
"""Range of the gamma change."""
RESOLUTION = (0.5, 1.0)
"""The crop passes through this share of its resolution (a farther sighting)."""
BLUR = (0.5, 1.5)
"""Range of the Gaussian blur's sigma, pixels (focus, motion)."""
NOISE = (2.0, 6.0)
"""Range of the sensor noise's standard deviation, grey levels."""
OCCLUSION = (0.2, 0.4)
"""Range of the occluding rectangle's sides, as shares of the crop's."""
VERSION = 2
"""Changes with what a sighting does or holds (the benchmark's cache key; 2: ORB descriptors without keypoints)."""


def sighting(crop: np.ndarray, mask: np.ndarray | None, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One synthetic sighting of an RGB ``crop`` and its ``mask`` (None: the whole crop): (crop, uint8 0/255 mask),
    the same size (module doc)."""
    h, w = crop.shape[:2]
    m = np.full((h, w), 255, np.uint8) if mask is None else np.where(mask != 0, 255, 0).astype(np.uint8)
    affine = cv2.getRotationMatrix2D((w / 2, h / 2), rng.uniform(-ROTATION, ROTATION), rng.uniform(*SCALE))
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
    moved = (corners + rng.uniform(-1, 1, (4, 2)) * PERSPECTIVE * min(h, w)).astype(np.float32)
    warp = np.asarray(cv2.getPerspectiveTransform(corners, moved), np.float64) @ np.vstack([affine, [0.0, 0.0, 1.0]])
    img: np.ndarray = cv2.warpPerspective(crop, warp, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    m = np.asarray(cv2.warpPerspective(m, warp, (w, h), flags=cv2.INTER_NEAREST, borderValue=0), np.uint8)
    if (f := rng.uniform(*RESOLUTION)) < 1.0:  # seen from farther: the detail is lost, then upscaled again
        small = cv2.resize(img, (max(1, round(w * f)), max(1, round(h * f))), interpolation=cv2.INTER_AREA)
        img = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    img = cv2.GaussianBlur(img, (0, 0), rng.uniform(*BLUR))
    gain = rng.uniform(*GAIN) * rng.uniform(1 - CAST, 1 + CAST, 3)
    lit = np.clip((img.astype(np.float32) / 255.0) ** rng.uniform(*GAMMA) * gain.astype(np.float32), 0.0, 1.0)
    noisy = lit * 255.0 + rng.normal(0.0, rng.uniform(*NOISE), lit.shape).astype(np.float32)
    img = np.clip(noisy + 0.5, 0, 255).astype(np.uint8)
    ys, xs = np.nonzero(m)
    if len(ys):
        k = int(rng.integers(len(ys)))
        rh, rw = int(h * rng.uniform(*OCCLUSION)) // 2, int(w * rng.uniform(*OCCLUSION)) // 2
        m[max(0, ys[k] - rh): ys[k] + rh, max(0, xs[k] - rw): xs[k] + rw] = 0
    return img, m


def sighting_scores(models: Sequence[tuple[str, Any]], make_index: Callable[[], Any], cfg: OcularConfig,
                    f2d: Callable[[Any], Features2D]) -> list[HeldOut]:
    """The sightings (``model.sightings``, made 2D queries by ``f2d``) of every object of ``models`` with fewer
    than 2 learned views, at most ``vote.calibration_max_views`` each, ranked in 2D by one recogniser
    (``make_index()``, calibration off) over every learned view: the held-out views (``synthetic``) of objects
    that have none; [] when there are none."""
    cap = cfg.vote.calibration_max_views
    queries = [(name, s) for name, m in models if len(m.views) < 2
               for s in _spread(list(getattr(m, "sightings", ())), cap if cap > 0 else 1 << 30)]
    if not queries:
        return []
    index = make_index()
    index.refresh(_Views(dict(models), -201))
    out = []
    for name, sighting in queries:
        orb, colour = index.rank_2d(f2d(sighting))
        out.append(HeldOut(name, {"orb": ScoreRow(orb.scores), "colour": ScoreRow(colour.scores)}, synthetic=True))
    return out


def synthetic_sightings(crop: np.ndarray, mask: np.ndarray | None, cfg: OcularConfig, n: int,
                        seed: int = 0) -> list[Sighting]:
    """The 2D descriptors (ORB, colour: the cues' own functions and configuration) of ``n`` sightings of ``crop``
    seeded by ``seed``: the first ``n`` of :func:`iter_sightings`."""
    return list(itertools.islice(iter_sightings(crop, mask, cfg, seed), n))


def iter_sightings(crop: np.ndarray, mask: np.ndarray | None, cfg: OcularConfig, seed: int = 0) -> Iterator[Sighting]:
    """The 2D descriptors of sightings of ``crop`` (an HxWx3 uint8 RGB crop; ``mask`` HxW, non-zero = object, or
    None), one per ``next()``: the learning cycle describes one a tick. ``ValueError`` for a malformed crop or
    mask (at the first ``next()``)."""
    if not isinstance(crop, np.ndarray) or crop.ndim != 3 or crop.shape[2] != 3 or crop.dtype != np.uint8:
        got = f"{crop.dtype} {crop.shape}" if isinstance(crop, np.ndarray) else type(crop).__name__
        raise ValueError(f"synthetic_sightings: crop must be an HxWx3 uint8 RGB array, got {got}")
    if min(crop.shape[:2]) < 2:
        raise ValueError(f"synthetic_sightings: crop must be at least 2x2 pixels, got {crop.shape[1]}x{crop.shape[0]}")
    if mask is not None and (not isinstance(mask, np.ndarray) or mask.shape != crop.shape[:2]):
        got = getattr(mask, "shape", type(mask).__name__)
        raise ValueError(f"synthetic_sightings: mask must be HxW = {crop.shape[:2]}, got {got}")
    rng = np.random.default_rng(seed)
    while True:
        img, m = sighting(crop, mask, rng)
        yield Sighting(extract_orb(img, m, cfg.orb).descriptors, colour_histogram(img, m, cfg.colour))
