"""The synthetic objects of ``ocular bench speed`` (:mod:`ocular_skill.evaluation.speed`): random boxes, cans and
balls with procedural textures, rendered alone in front of the room and described by the real pipeline, and the
store of them that pre-fills the larger store sizes."""

from __future__ import annotations

import json
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.config import OcularConfig


def synthetic_views(index: int, views: int, config: OcularConfig) -> list[Any]:
    """``views`` :class:`~ocular_skill.types.ViewDescriptors` of synthetic object ``index``, described by the
    real pipeline (ROI, ORB + colour, 3D) from renders of it held 1.3 m in front of the camera, turned by
    360 / views degrees between views, over the session's room. Deterministic for ``index``."""
    return [view for view, _ in _described_views(index, views, config)]


def synthetic_model(index: int, views: int, config: OcularConfig, name: str) -> Any:
    """Synthetic object ``index`` as the learning cycle would store it: its :func:`synthetic_views` and, when the
    store is calibrated, ``sightings_per_view`` synthetic sightings of each view's crop, view-major
    (:class:`~ocular_skill.store.ObjectModel`). Deterministic for ``index``."""
    from ocular_skill.perception.pipeline import descriptor_params, iter_sightings, sightings_per_view
    from ocular_skill.store import ObjectModel

    described = _described_views(index, views, config)
    per = sightings_per_view(config, len(described))
    sightings: list[Any] = []
    try:  # as the learning cycle: without every view's crop, or with one it cannot re-render, none at all
        for v, (_, roi) in enumerate(described):
            if not roi.has_crop:
                raise ValueError("a view without a crop")
            made = iter_sightings(roi.crop, roi.mask, config, seed=zlib.crc32(f"ocular-bench {index} {v}".encode()))
            sightings += [next(made) for _ in range(per)]
    except ValueError:
        sightings = []
    return ObjectModel(name=name, views=[view for view, _ in described], params=descriptor_params(config),
                       sightings=sightings)


def _described_views(index: int, views: int, config: OcularConfig) -> list[tuple[Any, Any]]:
    """(view descriptors, its 2D ROI) of each rendered view of synthetic object ``index`` (:func:`synthetic_views`)."""
    from ocular_skill.perception.pipeline import describe_2d, describe_3d, describe_mirrored, make_view
    from ocular_skill.perception.roi import roi_2d, roi_3d
    from ocular_skill.sim.render import Canvas
    from ocular_skill.sim.room import render_room
    from ocular_skill.sim.session import KINECT
    from ocular_skill.types import RGBDFrame

    rng = np.random.default_rng([zlib.crc32(b"ocular-bench-object"), index])
    make = _random_object(rng)
    color, depth, _ = render_room(KINECT)
    hand = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.05, 0.15), rng.uniform(1.15, 1.45)])
    elbow = hand + np.array([0.05, 0.22, 0.12])
    out = []
    start = rng.uniform(0, 2 * np.pi)
    for v in range(views):
        yaw = start + 2 * np.pi * v / views
        canvas = Canvas(KINECT, color.copy(), depth.copy(), np.zeros(depth.shape, np.uint8))
        canvas.draw([make(hand, yaw)])
        frame = RGBDFrame(canvas.color, canvas.depth, KINECT, float(v))
        roi = roi_3d(frame, hand, elbow, config.roi)
        if not roi.valid:
            continue
        roi = roi_2d(frame, roi, config.roi)
        f2d, f3d = describe_2d(roi, config, frame.stamp), describe_3d(roi, config, frame.stamp)
        if len(f3d.shape) == 0:
            continue
        out.append((make_view(f2d, f3d, frame.stamp, describe_mirrored(roi, config)), roi))
    return out


def _random_object(rng: np.random.Generator) -> Callable[[np.ndarray, float], Any]:
    """A random box, can or ball 8-20 cm with a procedural texture: ``f(hand, yaw) -> primitive`` held there."""
    from ocular_skill.sim.patterns import blotches, checker, finish, plain, print_label, stripes, texels
    from ocular_skill.sim.shapes import LABEL_OBJECT, Box, Cylinder, Sphere

    def colour() -> tuple[int, int, int]:
        return tuple(int(c) for c in rng.integers(20, 245, 3))  # type: ignore[return-value]

    def texture(h: int, w: int) -> Any:
        kind = int(rng.integers(0, 5))
        if kind == 0:
            return plain(h, w, colour(), rng)
        if kind == 1:
            img = stripes(h, w, [colour() for _ in range(int(rng.integers(2, 5)))], rng)
        elif kind == 2:
            img = checker(h, w, colour(), colour(), int(rng.integers(8, 24)))
        elif kind == 3:
            img = blotches(h, w, colour(), colour(), rng, int(rng.integers(8, 20)), float(rng.uniform(0.45, 0.7)))
        else:
            img = np.full((h, w, 3), colour(), np.float32)
            words = ["".join(chr(int(c)) for c in rng.integers(65, 91, int(rng.integers(3, 7))))]
            img = print_label(img, rng, words, colour(), colour())
        return finish(img)

    shape = ("box", "cylinder", "sphere")[int(rng.integers(0, 3))]
    if shape == "box":
        size = rng.uniform([0.07, 0.08, 0.04], [0.16, 0.20, 0.12])
        w, h, d = size
        faces = (texture(texels(h), texels(d)), texture(texels(h), texels(d)), texture(texels(d), texels(w)),
                 texture(texels(d), texels(w)), texture(texels(h), texels(w)), texture(texels(h), texels(w)))

        def box(hand: np.ndarray, yaw: float) -> Any:
            c = hand + np.array([0.0, -0.01, min(w, d) / 2 - 0.03])
            return Box(tuple(float(x) for x in c), (w / 2, h / 2, d / 2), faces, yaw=yaw, label=LABEL_OBJECT)

        return box
    if shape == "cylinder":
        dia, hgt = rng.uniform(0.06, 0.11), rng.uniform(0.08, 0.20)
        side = texture(texels(hgt), texels(np.pi * dia))

        def can(hand: np.ndarray, yaw: float) -> Any:
            c = hand + np.array([0.0, -0.01, dia / 2 - 0.03])
            return Cylinder(tuple(float(x) for x in c), dia / 2, hgt / 2, side, caps=colour(), yaw=yaw,
                            label=LABEL_OBJECT)

        return can
    dia = rng.uniform(0.07, 0.14)
    skin = texture(texels(np.pi * dia / 2), texels(np.pi * dia))

    def ball(hand: np.ndarray, yaw: float) -> Any:
        c = hand + np.array([0.0, -0.01, dia / 2 - 0.03])
        return Sphere(tuple(float(x) for x in c), dia / 2, skin, yaw=yaw, label=LABEL_OBJECT)

    return ball


def build_pool(directory: Path, count: int, views: int, config: OcularConfig,
               progress: Callable[[str], None] | None = None) -> list[str]:
    """Commit synthetic objects ``synth_000`` .. (:func:`synthetic_model`) into the store at ``directory`` until
    it holds ``count``; names. An object already there is kept only if it is what this code and ``config`` would
    build (its descriptor parameters and number of sightings), so a pool kept between runs never goes stale."""
    from ocular_skill.perception.pipeline import descriptor_params, wants_sightings
    from ocular_skill.store import ObjectStore

    store = ObjectStore(directory)
    names = [f"synth_{i:03d}" for i in range(count)]
    params = json.loads(json.dumps(descriptor_params(config)))  # as a stored object's read back (tuples: lists)

    def current(name: str) -> bool:
        model = store.get(name)
        return model.params == params and len(model.sightings) == wants_sightings(config, len(model.views))

    have = {name for name in store.names() if current(name)}
    t0 = time.monotonic()
    for i, name in enumerate(names):
        if name in have:
            continue
        store.commit(synthetic_model(i, views, config, name))
        if progress is not None and (i + 1) % 25 == 0:
            progress(f"  built {i + 1}/{count} synthetic objects ({time.monotonic() - t0:.0f} s)")
    return names
