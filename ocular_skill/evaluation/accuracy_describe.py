"""Descriptors of a dataset's samples for ``ocular bench accuracy``, described by the pipeline's own functions
and cached (``--cache DIR``) keyed by the files (path, size, mtime), the box and the descriptor configuration."""

from __future__ import annotations

import hashlib
import json
import pickle
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.config import OcularConfig
from ocular_skill.evaluation.datasets.samples import Dataset, Sample, Skipped, load_sample
from ocular_skill.perception.features2d import OrbFeatures
from ocular_skill.perception.foreground import METHODS as FOREGROUND_METHODS
from ocular_skill.perception.foreground import VERSION as FOREGROUND_VERSION
from ocular_skill.perception.foreground import foreground_mask
from ocular_skill.perception.pipeline import (
    Features2D,
    Features3D,
    describe_2d,
    describe_3d,
    describe_mirrored,
    descriptor_params,
)
from ocular_skill.perception.roi import Roi
from ocular_skill.perception.sightings import VERSION as SIGHTINGS_VERSION
from ocular_skill.perception.sightings import synthetic_sightings
from ocular_skill.types import Sighting

CACHE_VERSION = 4
"""Of the descriptor cache: raised whenever what a sample's description holds changes (2: rows with an empty mask or
implausible depth are skipped, c4761ee; 3: ``orb.object_side`` detects on the mask's window; 4: the mirrored crop's
ORB features, ``orb.mirror_views``), so a cached run never reports the old samples."""


# ------------------------------------------------------------------------------------------------ descriptors
@dataclass(frozen=True)
class Described:
    """One sample's descriptors: 2D always, 3D only with depth (and enough points), and with ``orb.mirror_views``
    the mirrored crop's ORB features, which the sample keeps when it is learned
    (:func:`~ocular_skill.perception.pipeline.describe_mirrored`)."""

    f2d: Features2D
    f3d: Features3D | None
    mirrored: OrbFeatures | None = None


def _file_id(path: Path | None) -> str:
    if path is None:
        return "-"
    st = path.stat()
    return f"{path}:{st.st_size}:{st.st_mtime_ns}"


def _sample_key(sample: Sample, params: str, foreground: str) -> str:
    text = "|".join([sample.key, _file_id(sample.rgb), _file_id(sample.mask), _file_id(sample.depth), params,
                     f"{foreground}/{FOREGROUND_VERSION}" if sample.mask is None else "mask"])
    return hashlib.sha1(text.encode()).hexdigest()


def _roi(crop: np.ndarray, mask: np.ndarray | None, points: np.ndarray | None, n_raw: int) -> Roi:
    """A valid ROI holding a dataset crop (and its points): what the tree's ROI stage hands the descriptors."""
    pts = np.zeros((0, 3), np.float32) if points is None else points
    full = np.full(crop.shape[:2], 255, np.uint8) if mask is None else mask
    return Roi(points=pts, colors=np.zeros((len(pts), 3), np.uint8), n_points_raw=n_raw,
               box_min=np.zeros(3), box_max=np.zeros(3), bbox=(0, 0, crop.shape[1], crop.shape[0]), crop=crop,
               mask=full, scale=1.0, valid=True, has_crop=True)


SIGHTING_SEED = "pixels"
"""How :func:`sample_sightings` seeds a sample's sightings, part of their cache key: by the crop's and the mask's
pixels, so the same data gives the same figures however its path is spelled (before: by the sample's key, which
holds the path as typed, so ``../shared/data/lmo`` and ``/work/shared/data/lmo`` gave LM-O's fused 1-view F1 0.950
and 0.949)."""


def pixel_seed(crop: np.ndarray, mask: np.ndarray | None) -> int:
    """A 32-bit seed from the pixels (and shapes) of ``crop`` and ``mask``: the same image, the same seed."""
    digest = hashlib.sha1(repr((crop.shape, crop.dtype.str)).encode())
    digest.update(np.ascontiguousarray(crop).data)
    if mask is not None:
        digest.update(repr((mask.shape, mask.dtype.str)).encode())
        digest.update(np.ascontiguousarray(mask).data)
    return int(digest.hexdigest()[:8], 16)


def sample_sightings(sample: Sample, cfg: OcularConfig, foreground: str = "grabcut") -> list[Sighting]:
    """``vote.calibration_sightings`` synthetic sightings of ``sample``'s crop and mask as :func:`describe_sample`
    loads them (:mod:`~ocular_skill.perception.sightings`), seeded by their pixels (:func:`pixel_seed`)."""
    loaded = load_sample(sample, cfg.roi)
    mask = loaded.mask if loaded.mask is not None else foreground_mask(loaded.crop, foreground)  # type: ignore[arg-type]
    return synthetic_sightings(loaded.crop, mask, cfg, cfg.vote.calibration_sightings, pixel_seed(loaded.crop, mask))


def describe_sightings(dataset: Dataset, indices: Iterable[int], cfg: OcularConfig, *, foreground: str = "grabcut",
                       cache: Path | None = None) -> dict[int, list[Sighting]]:
    """:func:`sample_sightings` of the samples at ``indices`` (index -> sightings), cached as the descriptors are;
    a sample that cannot be loaded gets none."""
    params = json.dumps([descriptor_params(cfg), cfg.vote.calibration_sightings, SIGHTINGS_VERSION, SIGHTING_SEED],
                        sort_keys=True)
    cache_file = None
    stored: dict[str, list[tuple[Any, ...]]] = {}
    if cache is not None:
        digest = hashlib.sha1(f"{CACHE_VERSION}|{dataset.root.resolve()}|{params}|{foreground}".encode()).hexdigest()
        cache_file = cache / f"{dataset.name}-sightings-{digest[:16]}.pkl"
        stored = _load(cache_file)
    out: dict[int, list[Sighting]] = {}
    new = 0
    for i in sorted(set(indices)):
        sample = dataset.samples[i]
        try:
            key = _sample_key(sample, params, foreground)
            if key not in stored:
                stored[key] = [(f.orb, f.colour) for f in sample_sightings(sample, cfg, foreground)]
                new += 1
        except (OSError, ValueError):
            continue
        out[i] = [Sighting(orb, colour) for orb, colour in stored[key]]
    if cache_file is not None and new:
        _save(cache_file, stored)
    return out


def describe_sample(sample: Sample, cfg: OcularConfig, foreground: str = "grabcut") -> Described:
    """Load ``sample`` as the ROI stage would and describe it with the pipeline's own functions.

    Without a mask (neither in the data nor from depth) the crop is masked by ``foreground`` (see
    :mod:`ocular_skill.perception.foreground`); with depth and at least ``roi.min_points`` points it also gets
    3D descriptors."""
    loaded = load_sample(sample, cfg.roi)
    mask = loaded.mask
    if mask is None:
        mask = foreground_mask(loaded.crop, foreground)  # type: ignore[arg-type]
    roi = _roi(loaded.crop, mask, loaded.points, loaded.n_points_raw)
    f2d = describe_2d(roi, cfg)
    f3d = None
    if loaded.points is not None and loaded.n_points_raw >= cfg.roi.min_points:
        f3d = describe_3d(roi, cfg)
    return Described(f2d, f3d, describe_mirrored(roi, cfg))


def _pack(d: Described) -> tuple[Any, ...]:
    f3 = d.f3d
    orb = d.f2d.require_orb()
    mirrored = None if d.mirrored is None else (d.mirrored.keypoints, d.mirrored.descriptors)
    return (orb.keypoints, orb.descriptors, d.f2d.colour,
            None if f3 is None else (f3.shape, f3.kind, f3.n_points), mirrored)


def _unpack(t: tuple[Any, ...]) -> Described:
    kp, desc, colour, f3, mirrored = t
    f3d = None if f3 is None else Features3D(f3[0], f3[1], f3[2])
    return Described(Features2D(OrbFeatures(kp, desc), colour), f3d,
                     None if mirrored is None else OrbFeatures(*mirrored))


def default_cache() -> Path:
    return Path(tempfile.gettempdir()) / "ocular-accuracy-cache"


def describe_dataset(
    dataset: Dataset,
    cfg: OcularConfig,
    *,
    foreground: str = "grabcut",
    cache: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[dict[int, Described], list[Skipped]]:
    """Descriptors of every sample (index -> :class:`Described`); a sample that cannot be loaded is skipped with
    its row and the reason, never fatal. ``cache``: a folder for the descriptor cache (None: no cache)."""
    if foreground not in FOREGROUND_METHODS:
        raise ValueError(f"foreground must be one of {', '.join(FOREGROUND_METHODS)}, got {foreground!r}")
    params = json.dumps(descriptor_params(cfg), sort_keys=True)
    stored: dict[str, tuple[Any, ...]] = {}
    cache_file = None
    if cache is not None:
        digest = hashlib.sha1(f"{CACHE_VERSION}|{dataset.root.resolve()}|{params}|{foreground}".encode()).hexdigest()
        cache_file = cache / f"{dataset.name}-{digest[:16]}.pkl"
        stored = _load(cache_file)
    out: dict[int, Described] = {}
    skipped: list[Skipped] = []
    new = 0
    last = time.monotonic()
    for i, sample in enumerate(dataset.samples):
        try:
            key = _sample_key(sample, params, foreground)
        except OSError as exc:
            skipped.append(Skipped(sample.where, f"cannot read: {exc}"))
            continue
        if key in stored:
            out[i] = _unpack(stored[key])
            continue
        try:
            d = describe_sample(sample, cfg, foreground)
        except (OSError, ValueError) as exc:
            skipped.append(Skipped(sample.where, str(exc)))
            continue
        out[i] = d
        stored[key] = _pack(d)
        new += 1
        if progress is not None and time.monotonic() - last > 5:
            progress(f"described {i + 1} of {len(dataset.samples)} samples of {dataset.name}")
            last = time.monotonic()
    if cache_file is not None and new:
        _save(cache_file, stored)
    return out, skipped


def _load(cache_file: Path) -> dict[str, Any]:
    """A cache file's entries ({} when absent or unreadable)."""
    if not cache_file.is_file():
        return {}
    try:
        with cache_file.open("rb") as f:
            loaded = pickle.load(f)
        return loaded if isinstance(loaded, dict) else {}
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError):
        return {}


def _save(cache_file: Path, stored: dict[str, Any]) -> None:
    cache_file.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache_file.with_suffix(".tmp")
    with tmp.open("wb") as f:
        pickle.dump(stored, f, protocol=pickle.HIGHEST_PROTOCOL)
    tmp.replace(cache_file)
