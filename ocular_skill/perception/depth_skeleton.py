"""A person and hand finder from depth alone: the :class:`~ocular_skill.types.Skeleton` a body tracker would give,
for RGB-D cameras that publish none (RealSense, Orbbec, ZED; the Kinect trackers NITE, openni_tracker and the
Azure Kinect body-tracking SDK are discontinued). Pure numpy plus one OpenCV call; no state but the hand's side.

Per frame, on a grid subsampled to about ``grid_width`` cells across (160x120 for 640x480; :class:`SkeletonConfig`
names every tunable):

1. Cells: depth within the working range [``min_depth``, ``max_depth``]. With ``drop_horizontal``, cells of
   horizontal surfaces (normal within ``horizontal_angle`` of ``camera_up``: the floor, table tops) are left out,
   so a person standing on the floor or touching a table is a region of their own.
2. Regions: 4-connected cells. Of two neighbours whose depths differ by more than ``depth_jump`` x depth, the
   farther is cut, so a person in front of a wall or a cabinet never joins it.
3. People: regions of at least ``min_area`` square metres (true area, the cells' z^2 / (fx fy)), not cut by the far
   end of the range, whose top outline has a head above shoulders
   (:func:`~ocular_skill.perception.depth_regions.find_heads`): a local top of the outline with a real edge above
   it (not where the range or a dropped floor ends), 0.1-0.3 m wide 0.12 m below its top,
   a narrower neck or chin under it, a shoulder beside it, broad shoulders 0.25-0.55 m below its top, solid (few
   small holes: sensor noise on clutter is ragged) and a filled trunk core 0.3-0.6 m below its top (cells in front,
   an arm, count). A cabinet, a ball on a box, a desk partition or the floor is no person; people standing close
   together are one region with several heads. Small regions touching the person in front or at their depth (an arm
   stretched to the camera is foreshortened into depth steps: its own region, and the object in its hand another)
   are the person's too. ``min_depth`` bounds the body, not the hand, which someone standing 1.1-1.4 m away
   stretches (or holds the object) to 0.5-0.8 m, where a Kinect still measures: such near regions join only where
   they can be the end of an arm from a shoulder (:mod:`~ocular_skill.perception.depth_near`), so clutter before
   the belly or a desk in the bottom rows is no hand (LEARN would learn it) and never moves the torso. The person is
   the nearest person-shaped region; more heads in it, or another such region of at least ``second_person`` times
   its area, is "N people in range".
4. Torso, robust to arms, from the cells in the range (what joined nearer is an arm or what it holds): in the
   head's column (+-0.12 m) and 0.35-0.85 m below the top of the head, the median x and depth of the cells, leaving
   out those more than 5 cm in front of the band's trunk depth (its 75th percentile: an arm or an object held
   before the chest is nearer and covers less than half the band); y is ``torso_below_head`` below the top; the
   joint lies ``torso_behind_surface`` behind the surface (trackers put it inside the trunk).
5. Hands: every cell from the shoulders down to the hips reaches out of the body by the larger of how far it is in
   front of the torso surface (towards the camera) and how far it is sideways past the shoulders (0.2 m from the
   torso's x). The hand is the median x and y of the cells within 0.06 m of the furthest reach (the third furthest
   cell, so a flying pixel is not the hand) and within 0.15 m of that cell, 3 cm behind their nearest surface; a
   second hand is looked for 0.3 m away from the first, on the other side of the torso. A hand's side is the side
   of the torso it is on (the person's right is the camera's -x); a hand straight in front of it keeps its side.
   The elbow is 0.3 m from the hand along the arm: towards the median of the arm's cells 0.1-0.35 m from the
   hand, else towards the shoulder.
6. Confidences in [0, 1]: the hand's (and its elbow's) grows from 0 at half ``min_reach`` to 1 at ``min_reach``;
   every joint is multiplied by ``weak_factor`` for each weakness: another person, the region touching the left,
   right or top border of the image's valid depth (partly out of frame), no torso cells or the torso below the
   image (too close). With the defaults one weakness puts every joint under the 0.5 the gesture needs, so nothing
   is learned on weak evidence. A hand next to near depth left out of the person (too large, too far in front, no
   arm's end, or past the chain of attached regions) is "cut by the near end of the range": the real hand may be
   further out, so its confidence (and its elbow's) is multiplied by ``weak_factor`` too. A reach further than an
   arm (0.9 m) is no hand.

Shoulders, neck and head come from the torso and the head with fixed offsets (an adult's); the finder reports
what it is unsure of through the confidences and :attr:`DepthPerson.reason`, never by raising on a frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import cv2
import numpy as np

from ocular_skill.config import SkeletonConfig
from ocular_skill.perception.depth_near import MIN_REGION_CELLS, join_arms
from ocular_skill.perception.depth_regions import TRUNK_CORE, Region, _borders, _valid_edges, count_heads
from ocular_skill.types import CameraIntrinsics, Skeleton

Side = Literal["left", "right"]

CONTINUED_ROWS = 2
"""Grid rows above a region's outline looked at for a surface going on (see ``_continued``)."""
BODY_DEPTH = 0.15
"""Metres: a region whose median depth is nearer the far end of the working range than this is not a person (the
range cuts through them)."""
HEAD_TOP_ROWS = 0.15
"""Metres below the top of the head whose cells are the head (its x and depth)."""
TORSO_BAND = (0.12, 0.35, 0.85)
"""Torso cells: within this many metres of the head's x, and this far below the top of the head."""
PROTRUDING = 0.05
"""Metres in front of the torso band's trunk depth beyond which a cell is an arm or object, not the trunk."""
TRUNK_PERCENTILE = 75.0
"""The torso band's trunk depth is this percentile of its depths: an arm across the chest is nearer than the trunk
and may cover up to half the band (the trunk itself is all of the band's far side)."""
SHOULDER_HALF = 0.20
"""Metres from the torso's x to the outside of a shoulder: reaching sideways starts past this."""
SHOULDER_OFFSET = (0.18, -0.27)
"""Metres from the torso joint to a shoulder joint (x to the side, y up is negative)."""
NECK_OFFSET = -0.30
"""Metres from the torso joint up to the neck."""
HAND_ROWS = (-0.45, 0.30)
"""Metres about the torso joint's y (up negative) in which hands are looked for: shoulders to hips."""
MAX_REACH = 0.9
"""Metres: a cell reaching further out of the body than an arm can is not a hand (another person, furniture)."""
HAND_BLOB = (0.06, 0.15)
"""A hand is the cells within this much reach of the furthest and within this distance of that cell (metres)."""
SECOND_HAND_APART = 0.30
"""Metres a second hand must be from the first."""
HAND_BEHIND_SURFACE = 0.03
"""Metres from the nearest surface of the hand (or of what it holds) back to the hand joint."""
FOREARM = 0.30
"""Metres from the hand joint to the elbow."""
ARM_CELLS = (0.10, 0.35, 0.04)
"""Arm cells for the elbow: this far from the hand (min, max), reaching out at least this much (metres)."""
SIDE_DEADBAND = 0.04
"""Metres about the torso's x within which a hand keeps the side it had."""
REFUSED_NEAR_HAND = 0.30
"""Metres from a hand to the middle of a near region refused as an arm's end within which the hand counts as cut
(when that region is ``REFUSED_IN_FRONT`` nearer than the hand: where the arm would go on)."""
REFUSED_IN_FRONT = 0.10
"""Metres a refused near region must be in front of a hand to cut it (a desk level with a near hand does not)."""
NEAR_SHARE = 0.05
"""Share of the view nearer than the working range at which a "no person" reason says someone may be too close."""
MIN_CELLS = 3
"""Cells a hand, an arm or a torso band needs."""
ATTACH_CELLS = 2
"""Grid cells between the person and a region in front of them that still counts as touching."""
ATTACH_ROUNDS = 3
"""Regions attached in a chain (body <- forearm <- hand <- object) at most."""
ATTACH_MAX_AREA = 0.25
"""Square metres: a larger region in front of the person is something else (another person, furniture)."""
ATTACH_MAX_REACH = 1.0
"""Metres: a region reaching nearer than this in front of the body is no arm (an arm is ~0.7 m)."""
_KERNEL = np.ones((3, 3), np.uint8)


@dataclass(frozen=True, eq=False)
class DepthPerson:
    """What :meth:`DepthSkeletonFinder.find` saw in one frame.

    ``skeleton`` is None when no person-shaped region is in the working range; ``reason`` always says what was
    found and why the confidences are what they are. ``confidence`` is the person's (before the hand's reach),
    ``weaknesses`` the reasons it was lowered, ``regions`` the candidates (largest first), ``hands`` the sides
    found, ``reach`` how far each reaches out (m)."""

    skeleton: Skeleton | None
    reason: str
    confidence: float = 0.0
    weaknesses: tuple[str, ...] = ()
    people: int = 0
    regions: tuple[Region, ...] = ()
    hands: tuple[Side, ...] = ()
    reach: dict[str, float] = field(default_factory=dict)


@lru_cache(maxsize=8)
def _rays(k: CameraIntrinsics, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Per grid column x/z and per grid row y/z slopes of the cells' centre pixels."""
    off = step // 2
    u = np.arange(off, k.width, step, dtype=np.float32)
    v = np.arange(off, k.height, step, dtype=np.float32)
    rx, ry = (u - np.float32(k.cx)) / np.float32(k.fx), (v - np.float32(k.cy)) / np.float32(k.fy)
    rx.flags.writeable = ry.flags.writeable = False
    return rx, ry


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 and math.isfinite(n) else None


class DepthSkeletonFinder:
    """Finds the person and their hands in depth images (module doc); keeps only the last hand's side."""

    def __init__(self, config: SkeletonConfig | None = None) -> None:
        self.config = config if config is not None else SkeletonConfig()
        up = np.asarray(self.config.camera_up, dtype=np.float32)
        self._up = up / np.linalg.norm(up)
        self._cos_horizontal = math.cos(math.radians(self.config.horizontal_angle))
        self._side: Side | None = None

    def reset(self) -> None:
        """Forget the hand's side (a new run)."""
        self._side = None

    # -- the grid ------------------------------------------------------------------------------------------------
    def step_for(self, width: int) -> int:
        """Pixels per grid cell for an image ``width`` wide."""
        return max(1, round(width / self.config.grid_width))

    def find(self, depth: np.ndarray, intrinsics: CameraIntrinsics, stamp: float = 0.0) -> DepthPerson:
        """The person and their hands in ``depth`` (HxW metres, NaN or 0 = no data) seen with ``intrinsics``."""
        cfg = self.config
        d = np.asarray(depth)
        if d.shape != (intrinsics.height, intrinsics.width):
            raise ValueError(f"depth image is {d.shape[1] if d.ndim == 2 else d.shape}x"
                             f"{d.shape[0] if d.ndim == 2 else ''}, intrinsics are "
                             f"{intrinsics.width}x{intrinsics.height}")
        step = self.step_for(intrinsics.width)
        off = step // 2
        z = np.asarray(d[off::step, off::step], dtype=np.float32)
        rx, ry = _rays(intrinsics, step)
        if z.shape != (ry.shape[0], rx.shape[0]):  # pragma: no cover - the slices agree by construction
            raise AssertionError((z.shape, rx.shape, ry.shape))
        with np.errstate(invalid="ignore"):
            data = np.isfinite(z) & (z > 0)
            z = np.where(data, z, np.float32(np.nan))
            cells = data & (z >= cfg.min_depth) & (z <= cfg.max_depth)
        span = f"{cfg.min_depth:g}-{cfg.max_depth:g} m"
        with np.errstate(invalid="ignore"):
            near = np.count_nonzero(data & (z < cfg.min_depth)) / max(int(np.count_nonzero(data)), 1)
        close = f"; {near:.0%} of the view is nearer than {cfg.min_depth:g} m (someone too close?)" \
            if near >= NEAR_SHARE else ""
        if not cells.any():
            return DepthPerson(None, f"no person: no depth within {span}{close}")
        x = z * rx[None, :]
        y = z * ry[:, None]
        usable = data & ~self._cuts(z)  # cells kept by depth steps and horizontal surfaces, in the range or not
        if cfg.drop_horizontal:
            usable &= ~self._horizontal(x, y, z)
        keep = cells & usable
        n, labels, stats, _ = cv2.connectedComponentsWithStats(keep.view(np.uint8), connectivity=4)
        cell_area = (step / intrinsics.fx) * (step / intrinsics.fy)
        z0 = np.where(keep, z, 0.0)
        areas = np.bincount(labels.ravel(), weights=(z0 * z0).ravel(), minlength=n) * cell_area
        areas[0] = 0.0
        edges = _valid_edges(data)
        order = [int(i) for i in np.argsort(-areas) if areas[i] >= cfg.min_area][:8]
        if not order:
            largest = float(areas.max()) if n > 1 else 0.0
            return DepthPerson(None, f"no person: no region of {cfg.min_area:g} m^2 within {span} "
                                     f"(largest {largest:.2f} m^2){close}")
        regions: list[Region] = []
        person_ids: list[int] = []
        for i in order:
            x0, y0, w, h, _ = (int(v) for v in stats[i])
            block = labels[y0 : y0 + h, x0 : x0 + w] == i
            zm = float(np.median(z[y0 : y0 + h, x0 : x0 + w][block]))
            heads = 0
            if zm <= cfg.max_depth - BODY_DEPTH:  # a body cut by the far end of the range is ragged, not a person
                row_m = zm * step / intrinsics.fy
                # the box down to the trunk under its top, and its cells not behind the region there: an arm in front
                # of the trunk, or the trunk itself split off by the cut along such an arm
                need = max(h, math.ceil(TRUNK_CORE[2] / row_m) + 2)
                tall = labels[y0 : y0 + need, x0 : x0 + w] == i
                box = (slice(y0, y0 + need), slice(x0, x0 + w))
                heads = count_heads(tall, row_m, zm * step / intrinsics.fx, open_below=y0 + need - 1 > edges[3],
                                    in_front=cells[box] & (z[box] < zm + PROTRUDING),
                                    continued=self._continued(z, tall, x0, y0))
            regions.append(Region(float(areas[i]), zm, heads, _borders((x0, y0, w, h), edges)))
            if heads:
                person_ids.append(i)
        if not person_ids:
            r = regions[0]
            where = f", touching the {' and '.join(r.borders)} border" if r.borders else ""
            return DepthPerson(None, f"no person: no region within {span} has a head above shoulders (the largest, "
                                     f"{r.area:.2f} m^2 at {r.depth:.2f} m{where}, has none){close}",
                               regions=tuple(regions))
        main = min(person_ids, key=lambda i: regions[order.index(i)].depth)  # the nearest: who faces the robot
        info = regions[order.index(main)]
        weak: list[str] = []
        people = info.heads + sum(regions[order.index(i)].heads for i in person_ids
                                  if i != main and regions[order.index(i)].area >= cfg.second_person * info.area)
        if people > 1:
            weak.append(f"{people} people in range")
        if info.borders:
            weak.append(f"partly out of frame (touches the {' and '.join(info.borders)} border)")
        # the valid depth nearer than the range is regions of its own (cut the same way), joined where an arm can
        # end there (join_arms): someone standing close who stretches the arm to the camera leaves the range with it
        close_cells = data & (z < cfg.min_depth)
        near_keep = close_cells & usable
        n_body = n  # labels from here on are regions nearer than the range
        if near_keep.any():
            m, near_labels = cv2.connectedComponents(near_keep.view(np.uint8), connectivity=4)
            labels = np.where(near_keep, near_labels + np.int32(n - 1), labels)
            n += m - 1
            z0 = np.where(keep | near_keep, z, 0.0)
            areas = np.bincount(labels.ravel(), weights=(z0 * z0).ravel(), minlength=n) * cell_area
            areas[0] = 0.0
        counts = np.maximum(np.bincount(labels.ravel(), minlength=n), 1)
        mean_z = np.bincount(labels.ravel(), weights=z0.ravel(), minlength=n) / counts
        body_z = float(mean_z[main])
        attachable = (areas <= ATTACH_MAX_AREA) & (mean_z < body_z + PROTRUDING) & \
            (mean_z > body_z - ATTACH_MAX_REACH)
        attachable[0] = attachable[main] = False
        near_ok = attachable.copy()
        near_ok[:n_body] = False
        attachable[n_body:] = False
        sel = self._with_attached(labels, main, attachable)
        trunk = self._trunk(x[sel], y[sel], z[sel])  # the body's, before anything nearer than the range joins
        if near_ok.any():  # an arm stretched to the camera by someone standing close leaves the range with its hand
            torso = np.array([trunk[4], trunk[0] + cfg.torso_below_head, trunk[3] + cfg.torso_behind_surface])
            shoulders = [torso + (sx * SHOULDER_OFFSET[0], SHOULDER_OFFSET[1], 0.0) for sx in (1.0, -1.0)]
            sel, refused = join_arms(sel, labels, near_ok, shoulders, (x, y, z), (rx, ry), ATTACH_ROUNDS,
                                     ATTACH_CELLS)
        else:
            refused = []
        # a hand next to near depth left out (too large, too far in front, no arm's end; speckle aside) may be cut
        # by the range: per cell, the depth of the nearest such cell beside it
        cut = None
        if near_keep.any():
            left_out = near_keep & ~sel & (np.bincount(labels.ravel(), minlength=n)[labels] >= MIN_REGION_CELLS)
            cut = cv2.erode(np.where(left_out, z, np.float32(np.inf)), _KERNEL)[sel]
        return self._skeleton(x[sel], y[sel], z[sel], info, weak, regions, people, stamp, intrinsics, trunk, cut,
                              refused)

    def _with_attached(self, labels: np.ndarray, main: int, attachable: np.ndarray) -> np.ndarray:
        """The person's cells plus the small regions that touch them, in front or at their depth: an arm stretched
        towards the camera and the object in its hand are foreshortened into depth steps larger than ``depth_jump``,
        so they are regions of their own in front of the body, next to it (or to each other) in the image;
        and the cut along such an arm may split a part of the body off. ``attachable``: per label, whether it may
        join (small, at most ``ATTACH_MAX_REACH`` in front); cleared for the regions joined."""
        sel = labels == main
        for _ in range(ATTACH_ROUNDS):
            ring = cv2.dilate(sel.view(np.uint8), _KERNEL, iterations=ATTACH_CELLS).view(bool) & ~sel
            touching = np.unique(labels[ring])
            new = touching[attachable[touching]]
            if new.size == 0:
                break
            attachable[new] = False
            sel |= np.isin(labels, new)
        return sel

    def _continued(self, z: np.ndarray, block: np.ndarray, x0: int, y0: int) -> np.ndarray:
        """Per column of a region's box: whether the cell above its top cell continues its surface (no depth step),
        i.e. the region's outline there is where the working range or a dropped horizontal surface cut it."""
        has = block.any(axis=0)
        top = y0 + block.argmax(axis=0)
        cols = x0 + np.arange(block.shape[1])
        z_top = z[top, cols]
        out = np.zeros(block.shape[1], bool)
        with np.errstate(invalid="ignore"):
            for up in range(1, CONTINUED_ROWS + 1):  # a hole or two just above an edge is sensor noise
                z_above = z[np.maximum(top - up, 0), cols]
                out |= (top - up >= 0) & (np.abs(z_above - z_top) <= self.config.depth_jump * z_top * up)
        return has & out

    # -- cells ------------------------------------------------------------------------------------------------------
    def _cuts(self, z: np.ndarray) -> np.ndarray:
        """Cells cut off their nearer neighbour: the farther side of every depth step above ``depth_jump``."""
        jump = np.float32(self.config.depth_jump)
        cut = np.zeros(z.shape, bool)
        with np.errstate(invalid="ignore"):
            a, b = z[:, :-1], z[:, 1:]
            step = np.abs(a - b) > jump * np.fmin(a, b)
            cut[:, :-1] |= step & (a > b)
            cut[:, 1:] |= step & (b > a)
            a, b = z[:-1], z[1:]
            step = np.abs(a - b) > jump * np.fmin(a, b)
            cut[:-1] |= step & (a > b)
            cut[1:] |= step & (b > a)
        return cut

    def _horizontal(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Cells on a horizontal surface: their normal (from the neighbours left/right and above/below, on one
        surface) within ``horizontal_angle`` of ``camera_up``, in patches of at least 3x3 cells."""
        out = np.zeros(z.shape, bool)
        if z.shape[0] < 3 or z.shape[1] < 3:
            return out
        hx, hy, hz = (a[1:-1, 2:] - a[1:-1, :-2] for a in (x, y, z))
        vx, vy, vz = (a[2:, 1:-1] - a[:-2, 1:-1] for a in (x, y, z))
        nx, ny, nz = hy * vz - hz * vy, hz * vx - hx * vz, hx * vy - hy * vx
        ux, uy, uz = (float(c) for c in self._up)
        limit = 2 * self.config.depth_jump * z[1:-1, 1:-1]
        with np.errstate(invalid="ignore"):
            dot = nx * ux + ny * uy + nz * uz
            out[1:-1, 1:-1] = ((dot * dot) > (self._cos_horizontal ** 2) * (nx * nx + ny * ny + nz * nz)) & \
                (np.abs(hz) < limit) & (np.abs(vz) < limit)
        # a surface, not a rim: the top of a head or a shoulder is horizontal in a row or two of cells only
        return cv2.morphologyEx(out.view(np.uint8), cv2.MORPH_OPEN, _KERNEL).view(bool)

    # -- the skeleton -----------------------------------------------------------------------------------------------
    def _skeleton(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, info: Region, weak: list[str],
                  regions: list[Region], people: int, stamp: float, k: CameraIntrinsics,
                  trunk: tuple[float, float, float, float, float, bool], cut: np.ndarray | None = None,
                  refused: list[np.ndarray] | None = None) -> DepthPerson:
        cfg = self.config
        top, x_head, head_z, surface, torso_x, has_band = trunk  # the body's: what joined nearer is arm or object
        torso_y = top + cfg.torso_below_head
        if not has_band:
            weak.append("no torso in view (too close, or the trunk is hidden)")
        torso = np.array([torso_x, torso_y, surface + cfg.torso_behind_surface])
        if torso_y > (k.height - 1 - k.cy) / k.fy * surface:
            weak.append("torso below the image (too close?)")
        conf = cfg.weak_factor ** len(weak)
        joints = {"torso": torso, "head": np.array([x_head, top + 0.10, head_z + 0.08]),
                  "neck": torso + (0.0, NECK_OFFSET, 0.0)}
        for side, sx in (("left", 1.0), ("right", -1.0)):
            joints[f"{side}_shoulder"] = torso + (sx * SHOULDER_OFFSET[0], SHOULDER_OFFSET[1], 0.0)
        confidence = {name: conf for name in joints}
        hands, reach = self._hands(x, y, z, torso, surface, cut)
        sides = self._sides([h[0] for h in hands], torso_x)
        parts, unsure = [], list(weak)
        for (hand, extent, elbow_dir, is_cut), side in zip(hands, sides, strict=True):
            r = float(np.clip((extent - cfg.min_reach / 2) / (cfg.min_reach / 2), 0.0, 1.0))
            # near depth touching the person within an arm of a shoulder but refused as its end, next to this hand:
            # the arm may go on there (bent out to the side), so the hand found may be its forearm
            is_cut = is_cut or any(float(np.linalg.norm(hand - e)) < REFUSED_NEAR_HAND and
                                   e[2] < hand[2] - REFUSED_IN_FRONT for e in refused or ())
            if is_cut:  # the arm goes on nearer than the range: the real hand is further out, unseen
                r *= cfg.weak_factor
                unsure.append(f"{side} hand cut by the near end of the range (depth nearer than "
                              f"{cfg.min_depth:g} m beside it)")
            if elbow_dir is None:
                elbow_dir = _unit(joints[f"{side}_shoulder"] - hand)
                elbow_conf = 0.6
            else:
                elbow_conf = 1.0
            joints[f"{side}_hand"] = hand
            confidence[f"{side}_hand"] = conf * r
            if elbow_dir is not None:
                joints[f"{side}_elbow"] = hand + elbow_dir * FOREARM
                confidence[f"{side}_elbow"] = conf * r * elbow_conf
            reach[side] = extent
            parts.append(f"{side} hand reaching {extent:.2f} m")
        if len(sides) == 1:
            self._side = sides[0]
        skeleton = Skeleton(joints, confidence, stamp=stamp, user_id=0)
        if not parts:
            best = reach.get("best", 0.0)
            parts.append(f"no hand reaches out of the body ({best:.2f} m < {cfg.min_reach / 2:.2f} m)")
        reach.pop("best", None)
        what = f"person at {torso[2]:.2f} m, {', '.join(parts)}"
        reason = f"{what}; unsure: {'; '.join(unsure)}" if unsure else what
        return DepthPerson(skeleton, reason, conf, tuple(weak), people, tuple(regions), tuple(sides), reach)

    @staticmethod
    def _trunk(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[float, float, float, float, float, bool]:
        """(top of the head's y, head's x and depth, trunk surface depth, torso's x, whether the torso band had
        cells) of a person's cells (module doc, step 4); without band cells the surface and x are the head's."""
        top = float(np.partition(y, MIN_CELLS - 1)[MIN_CELLS - 1]) if y.shape[0] >= MIN_CELLS else float(y.min())
        head = y < top + HEAD_TOP_ROWS
        x_head = float(np.median(x[head]))
        head_z = float(np.median(z[head]))
        band = (np.abs(x - x_head) < TORSO_BAND[0]) & (y > top + TORSO_BAND[1]) & (y < top + TORSO_BAND[2])
        if np.count_nonzero(band) < MIN_CELLS:
            return top, x_head, head_z, head_z, x_head, False
        zb = z[band]
        trunk = zb > np.percentile(zb, TRUNK_PERCENTILE) - PROTRUDING
        return top, x_head, head_z, float(np.median(zb[trunk])), float(np.median(x[band][trunk])), True

    def _hands(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, torso: np.ndarray, surface: float,
               cut: np.ndarray | None = None
               ) -> tuple[list[tuple[np.ndarray, float, np.ndarray | None, bool]], dict[str, float]]:
        """Up to two (hand, reach, unit vector towards the elbow or None, whether it is cut) extremities, furthest
        first; a hand is cut when ``cut`` (per cell: the depth of the nearest cell beside it that is nearer than the
        range and left out of the person, else inf) is within an arm's reach in front of it."""
        zone = (y > torso[1] + HAND_ROWS[0]) & (y < torso[1] + HAND_ROWS[1])
        px, py, pz = x[zone], y[zone], z[zone]
        pcut = cut[zone] if cut is not None else np.full(px.shape[0], np.inf, np.float32)
        if px.shape[0] < MIN_CELLS:
            return [], {"best": 0.0}
        ext = np.maximum(surface - pz, np.abs(px - torso[0]) - SHOULDER_HALF)
        ext[ext > MAX_REACH] = -np.inf  # further than an arm reaches: someone or something else

        def dist2(c: np.ndarray) -> np.ndarray:
            return (px - c[0]) ** 2 + (py - c[1]) ** 2 + (pz - c[2]) ** 2

        def median(m: np.ndarray) -> np.ndarray:
            return np.array([np.median(px[m]), np.median(py[m]), np.median(pz[m])])

        found: list[tuple[np.ndarray, float, np.ndarray | None, bool]] = []
        free = np.ones(px.shape[0], bool)
        best = 0.0
        for _ in range(2):
            idx = np.flatnonzero(free)
            if idx.shape[0] < MIN_CELLS:
                break
            tip_i = idx[np.argpartition(-ext[idx], MIN_CELLS - 1)[MIN_CELLS - 1]]  # the third furthest cell
            extent = float(ext[tip_i])
            best = max(best, extent)
            if extent < self.config.min_reach / 2:
                break
            tip = np.array([px[tip_i], py[tip_i], pz[tip_i]])
            blob = free & (ext >= extent - HAND_BLOB[0])
            blob &= dist2(tip) < HAND_BLOB[1] ** 2
            if np.count_nonzero(blob) < MIN_CELLS:
                break
            hand = median(blob)
            if found and (hand[0] - torso[0]) * (found[0][0][0] - torso[0]) > 0:
                break  # on the first hand's side: its own elbow or forearm, not the other hand
            d2 = dist2(hand)
            arm = free & (d2 > ARM_CELLS[0] ** 2) & (d2 < ARM_CELLS[1] ** 2) & (ext >= ARM_CELLS[2])
            elbow_dir = _unit(median(arm) - hand) if np.count_nonzero(arm) >= MIN_CELLS else None
            # depth: the hand's (or its object's) nearest surface, then into the hand; the blob's median depth
            # would move with the object's shape (a flat box face against a ball's cap), learning versus recognising
            near_surface = float(np.partition(pz[blob], MIN_CELLS - 1)[MIN_CELLS - 1])
            hand[2] = near_surface + HAND_BEHIND_SURFACE
            # cut: beside near depth left out, within an arm of it (where the rest of the arm would go on)
            beside = float(pcut[blob].min())
            found.append((hand, extent, elbow_dir, math.isfinite(beside) and near_surface - beside < MAX_REACH))
            free &= d2 > SECOND_HAND_APART ** 2
        return found, {"best": best}

    def _sides(self, hands: list[np.ndarray], torso_x: float) -> list[Side]:
        """The person's side of each hand: the camera's -x is the person's right."""
        if len(hands) == 2:
            return ["right", "left"] if hands[0][0] < hands[1][0] else ["left", "right"]
        if len(hands) == 1:
            dx = float(hands[0][0]) - torso_x
            if dx < -SIDE_DEADBAND:
                return ["right"]
            if dx > SIDE_DEADBAND:
                return ["left"]
            return [self._side or "right"]
        return []
