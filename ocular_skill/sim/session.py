"""The built-in synthetic session: a person in a room teaching a Kinect-like camera K hand-held objects, then
showing them again, an empty hand and an object it never learned, with ground truth on every frame.

Everything is rendered with :mod:`ocular_skill.sim.render` (analytic ray casting, numpy only), lazily and
deterministically: the same ``seed`` gives identical arrays, frame by frame, in any order.

Scene (one module each)
- Camera: 640x480, fx = fy = 525, cx = 319.5, cy = 239.5 (:data:`KINECT`, Kinect v1), 1.2 m above the floor.
- :mod:`~ocular_skill.sim.room`: walls, floor, ceiling and furniture 2.6-4 m away, rendered once per intrinsics.
- :mod:`~ocular_skill.sim.body`: the person, torso joint ~1.5 m in front of the camera, swaying slightly.
- :mod:`~ocular_skill.sim.objects`: the held objects (:data:`~ocular_skill.sim.objects.OBJECT_CATALOGUE`).
- :mod:`~ocular_skill.sim.script`: the timeline, the ground truth, the motion and the skeleton tracker.
- :mod:`~ocular_skill.sim.sensor`: Kinect-like depth and colour noise, holes and dropouts.

Per frame the noisy room is taken from a small bank, the swaying static body is pasted in, and the head, the
holding arm and the object are cast; sensor effects are then applied to the block they cover.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ocular_skill.session import SessionFrame, Truth
from ocular_skill.sim.body import body_layer, moving_body, paste_layer, ref_joints, static_body, two_link
from ocular_skill.sim.objects import object_primitive
from ocular_skill.sim.render import Canvas
from ocular_skill.sim.room import render_room
from ocular_skill.sim.script import SessionScript
from ocular_skill.sim.sensor import KinectSensor, edge_band
from ocular_skill.types import CameraIntrinsics, RGBDFrame

__all__ = ["KINECT", "RenderedFrame", "SyntheticSession", "generate_session"]

KINECT = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
"""Kinect v1 colour/registered-depth intrinsics, the session's default camera."""


@dataclass
class RenderedFrame:
    """One rendered frame with its label image (0 background, 1 person, 2 held object) for evaluations."""

    frame: SessionFrame
    labels: np.ndarray


class SyntheticSession(SessionScript):
    """A generated session: its script (timeline, truth, motion, skeletons) and lazily rendered frames.

    Use :func:`generate_session` to make one. ``frames()`` renders on demand; ``frame(i)`` / ``render(i)``
    render any single frame (identical to the i-th of ``frames()``); ``skeleton(i)`` and ``truth(i)`` cost no
    rendering.
    """

    def __init__(
        self,
        objects: int,
        views: int,
        seed: int,
        fps: float,
        view_interval: float,
        hand: Literal["right", "left"],
        intrinsics: CameraIntrinsics,
        person_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        bystander: tuple[float, float, float] | None = None,
    ) -> None:
        super().__init__(objects, views, seed, fps, view_interval, hand, person_offset)
        self.intrinsics = intrinsics
        self.bystander = None if bystander is None else np.asarray(bystander, dtype=float).reshape(3)
        if self.bystander is not None and not np.all(np.isfinite(self.bystander)):
            raise ValueError(f"generate_session: bystander must be 3 finite metres, got {bystander!r}")
        self._sensor = KinectSensor(self.seed, intrinsics)
        self._bank: tuple[list[np.ndarray], list[np.ndarray]] | None = None

    def _backgrounds(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The sensor's noisy versions of the room (colour, depth with holes), made on first use."""
        if self._bank is None:
            self._bank = self._sensor.noisy_versions(*render_room(self.intrinsics))
        return self._bank

    def render(self, index: int) -> RenderedFrame:
        """Render frame ``index`` (deterministic for the seed) with its label image."""
        k = self.intrinsics
        t = self.time(self._check(index))
        state = self._state(t)
        _, clean_depth, _ = render_room(k)
        colors, depths = self._backgrounds()
        rng = np.random.default_rng([self.seed, 4, index])
        pick = int(rng.integers(0, len(colors)))
        canvas = Canvas(k, colors[pick].copy(), clean_depth.copy(), np.zeros(clean_depth.shape, np.uint8))
        other = None if self.bystander is None else self._draw_bystander(canvas, t)
        if self.person_offset.any():  # a shifted layer is the wrong size at another depth: cast the body in full
            body = _union(other, canvas.draw(static_body(state.joints, self.hand)))
        else:
            body = _union(other, paste_layer(canvas, body_layer(k, self.hand), state.sway))
        prims = moving_body(state.joints, self.hand, state.object_centre is not None)
        held = state.segment.object
        if held is not None and state.object_centre is not None:
            prims.append(object_primitive(held, state.object_centre, state.yaw))
        region = _union(body, canvas.draw(prims))
        depth = depths[pick].copy()
        if region is not None:
            v0, v1, u0, u1 = region
            v0, v1, u0, u1 = max(v0 - 4, 0), min(v1 + 4, k.height), max(u0 - 4, 0), min(u1 + 4, k.width)
            block = canvas.depth[v0:v1, u0:u1]
            band = edge_band(block)
            self._sensor.apply(canvas.color[v0:v1, u0:u1], block, band, canvas.labels[v0:v1, u0:u1], rng, v0, u0)
            depth[v0:v1, u0:u1] = block
        rgbd = RGBDFrame(canvas.color, depth, k, t)
        truth = Truth(state.segment.object, state.segment.gesture) if state.segment.tracked else Truth(None, "none")
        frame = SessionFrame(rgbd, self._skeleton(index, t, state), truth)
        return RenderedFrame(frame, canvas.labels)

    def _draw_bystander(self, canvas: Canvas, t: float) -> tuple[int, int, int, int] | None:
        """A second person, arms hanging, standing ``bystander`` metres from the person's place (and swaying like
        them), ray-cast in full (not pasted: at another depth a shifted layer would be the wrong size). Drawn before
        the person, whose static body is pasted over it: the two must not overlap in the image."""
        offset = self._state(t).sway - self.person_offset + self.bystander
        joints = {name: xyz + offset for name, xyz in ref_joints(self.hand).items()}
        side = 1.0 if self.hand == "left" else -1.0
        target = joints["torso"] + np.array([side * 0.23, 0.28, -0.05])
        joints[f"{self.hand}_elbow"], joints[f"{self.hand}_wrist"], joints[f"{self.hand}_hand"] = two_link(
            joints[f"{self.hand}_shoulder"], target, np.array([side * 0.3, 0.0, 1.0]))
        return canvas.draw(static_body(joints, self.hand) + moving_body(joints, self.hand, holding=False))

    def frame(self, index: int) -> SessionFrame:
        """Frame ``index`` as a SessionFrame (RGB-D, skeleton, truth)."""
        return self.render(index).frame

    def frames(self) -> Iterator[SessionFrame]:
        """All frames in order, rendered one at a time as they are taken."""
        for i in range(self.n_frames):
            yield self.frame(i)


def _union(a: tuple[int, int, int, int] | None, b: tuple[int, int, int, int] | None):
    if a is None or b is None:
        return a if b is None else b
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def generate_session(
    objects: int = 3,
    views: int = 5,
    seed: int = 0,
    fps: float = 30.0,
    *,
    view_interval: float = 1.0,
    hand: Literal["right", "left"] = "right",
    intrinsics: CameraIntrinsics = KINECT,
    person_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    bystander: tuple[float, float, float] | None = None,
) -> SyntheticSession:
    """The built-in synthetic session: ``objects`` catalogue objects learned with ``views`` views
    ``view_interval`` s apart, then recognised, plus an empty hand and an unknown object (module docstring).

    ``person_offset`` (metres, camera frame) moves the person (joints and pixels; e.g. x = -0.9 puts half of them
    out of the frame); ``bystander`` adds a second person, arms hanging, that far from the person's place (beside
    them, not overlapping them in the image). Both are for tests of what sees people without a tracker.

    Cheap to call (the timeline only); frames render when taken. Same arguments give identical frames.
    """
    return SyntheticSession(objects, views, seed, fps, view_interval, hand, intrinsics, person_offset, bystander)
