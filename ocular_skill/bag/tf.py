"""TF in a recorded bag: a buffer of every transform, and skeleton samples from joint frames composed over it.

Joint frames are named the openni_tracker way (``left_hand_1``) or the ROS4HRI / REP-155 way (``l_wrist_<id>``)
(see :func:`~ocular_skill.perception.skeleton_formats.parse_tf_joint_frame`); chains (REP-155's ``body_<id>`` -> ... ->
joint) are composed. Each joint is expressed in the colour image's frame when the TF tree connects them (an image
frame is optical by ``sensor_msgs/Image``'s definition), else in its first ancestor outside the body, whose axes are
"optical" when its name contains ``optical`` and REP-103 body axes (x forward, y left, z up; openni_tracker's
``openni_depth_frame``) otherwise (``parent_convention`` overrides). Joint transforms of one body within
``group_window`` (openni_tracker stamps every joint with its own ``now()``) form one sample, stamped with the newest
of them. TF has no "nobody" message: a skeleton stays until the reader's ``skeleton_max_age``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ocular_skill.messages.names import MessageError
from ocular_skill.messages.skeletons import Person, Transform, select_person
from ocular_skill.perception.skeleton import from_tf_frames
from ocular_skill.perception.skeleton_formats import parse_tf_joint_frame
from ocular_skill.types import Skeleton

Axes = Literal["optical", "ros_body"]
ParentConvention = Literal["auto", "optical", "ros_body"]


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of an (x, y, z, w) quaternion (normalised here); ``ValueError`` for a zero one."""
    x, y, z, w = q
    n = x * x + y * y + z * z + w * w
    if not (n > 1e-12) or not math.isfinite(n):
        raise ValueError(f"rotation quaternion {q.tolist()} has no length")
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def frame_name(frame: str) -> str:
    """The frame without a ``tf_prefix/``."""
    return frame.rsplit("/", 1)[-1]


@dataclass
class _Edge:
    stamps: list[int] = field(default_factory=list)
    parents: list[str] = field(default_factory=list)
    poses: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (R, t) child -> parent
    static: tuple[str, np.ndarray, np.ndarray] | None = None


class TfBuffer:
    """Every transform of a bag, for composing chains at a stamp (latest dynamic transform at or before it)."""

    def __init__(self) -> None:
        self.edges: dict[str, _Edge] = {}
        self._items: dict[str, list[tuple[int, str, np.ndarray, np.ndarray]]] = {}

    def add(self, child: str, parent: str, stamp: int, t: np.ndarray, q: np.ndarray, static: bool) -> None:
        """One transform (``ValueError`` for a zero quaternion); call :meth:`finish` after the last."""
        child, parent = child.lstrip("/"), parent.lstrip("/")  # ROS 1 style "/frame" == "frame"
        pose = (quat_matrix(q), t)
        if static:
            self.edges.setdefault(child, _Edge()).static = (parent, *pose)
        else:
            self._items.setdefault(child, []).append((stamp, parent, *pose))

    def finish(self) -> None:
        for child, items in self._items.items():
            items.sort(key=lambda it: it[0])
            e = self.edges.setdefault(child, _Edge())
            e.stamps = [it[0] for it in items]
            e.parents = [it[1] for it in items]
            e.poses = [(it[2], it[3]) for it in items]
        self._items = {}

    def lookup(self, child: str, stamp: int) -> tuple[str, np.ndarray, np.ndarray] | None:
        e = self.edges.get(child)
        if e is None:
            return None
        i = bisect.bisect_right(e.stamps, stamp) - 1
        if i >= 0:
            return e.parents[i], *e.poses[i]
        return e.static

    def chain(self, frame: str, stamp: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """[(ancestor, R, t)] mapping points of ``frame`` into each ancestor, nearest first, up to the root."""
        out: list[tuple[str, np.ndarray, np.ndarray]] = []
        frame = frame.lstrip("/")
        rot, trans, cur, seen = np.eye(3), np.zeros(3), frame, {frame}
        while (edge := self.lookup(cur, stamp)) is not None:
            parent, r, t = edge
            rot, trans = r @ rot, r @ trans + t
            out.append((parent, rot, trans))
            if parent in seen:
                raise ValueError(f"TF frames form a cycle through '{parent}'")
            seen.add(parent)
            cur = parent
        return out


_JointTf = tuple[int, str, str]  # (stamp, child frame, body id)


class TfSkeletons:
    """Collects a bag's TF messages and turns the joint frames into stamped skeleton samples.

    Errors are :class:`MessageError` s (with the stamp) that the reader prefixes with the bag and topic;
    ``warn(key, text)`` is called for approximations (joint frames not connected to the image frame)."""

    def __init__(
        self,
        *,
        group_window_ns: int,
        parent_convention: ParentConvention = "auto",
        swap_left_right: bool = False,
        person: Person = "closest",
        warn: Callable[[str, str], None] | None = None,
    ) -> None:
        self.buffer = TfBuffer()
        self.group_window_ns = group_window_ns
        self.parent_convention = parent_convention
        self.swap_left_right = swap_left_right
        self.person = person
        self.warn = warn or (lambda key, text: None)
        self.joints: list[_JointTf] = []

    def add(self, tf: Transform, *, static: bool) -> None:
        """One transform of ``/tf`` (``static=False``) or ``/tf_static``; MessageError for a bad rotation."""
        try:
            self.buffer.add(tf.child, tf.parent, tf.stamp_ns, tf.translation, tf.rotation, static)
        except ValueError as exc:
            raise MessageError(f"transform to '{tf.child}': {exc}", tf.stamp_ns) from None
        parsed = parse_tf_joint_frame(tf.child)
        if parsed is not None and not static:
            self.joints.append((tf.stamp_ns, tf.child, parsed[1]))

    def samples(self, image_frame: str) -> list[tuple[int, Skeleton | None]]:
        """(stamp ns, the selected person) per sample, in stamp order; MessageError (with its stamp) for bad TF."""
        self.buffer.finish()
        out: list[tuple[int, Skeleton | None]] = []
        for stamp, items in self._groups():
            positions: dict[Axes, dict[str, np.ndarray]] = {}
            for joint_stamp, child, body in items:
                conv, xyz = self._position(child, body, joint_stamp, image_frame)
                positions.setdefault(conv, {})[child] = xyz
            skeletons: dict[int, Skeleton] = {}
            for conv, frames in positions.items():
                try:
                    found = from_tf_frames(
                        frames, stamp / 1e9, parent_convention=conv, swap_left_right=self.swap_left_right
                    )
                except ValueError as exc:
                    raise MessageError(str(exc), stamp) from None
                for s in found:
                    if s.user_id in skeletons:
                        skeletons[s.user_id].joints.update(s.joints)
                        skeletons[s.user_id].confidence.update(s.confidence)
                    else:
                        skeletons[s.user_id] = s
            out.append((stamp, select_person(list(skeletons.values()), self.person)))
        return out

    def _groups(self) -> list[tuple[int, list[_JointTf]]]:
        """Joint transforms grouped per body within the window, then bodies tracked together merged."""
        joint_tfs = sorted(self.joints, key=lambda x: x[0])
        groups: list[list[_JointTf]] = []
        open_groups: dict[str, list[_JointTf]] = {}  # per body id
        for item in joint_tfs:
            stamp, child, body = item
            g = open_groups.get(body)
            if g is None or stamp - g[0][0] > self.group_window_ns or any(c == child for _, c, _ in g):
                g = []
                groups.append(g)
                open_groups[body] = g
            g.append(item)
        by_stamp: dict[int, list[list[_JointTf]]] = {}
        for g in groups:
            by_stamp.setdefault(g[-1][0], []).append(g)
        merged: list[tuple[int, list[_JointTf]]] = []
        for stamp in sorted(by_stamp):
            items = [it for g in by_stamp[stamp] for it in g]
            if merged and stamp - merged[-1][0] <= self.group_window_ns:
                prev_bodies = {b for _, _, b in merged[-1][1]}
                if not prev_bodies & {b for _, _, b in items}:
                    merged[-1] = (stamp, merged[-1][1] + items)
                    continue
            merged.append((stamp, items))
        return merged

    def _position(
        self, child: str, body: str, stamp: int, image_frame: str
    ) -> tuple[Axes, np.ndarray]:
        image_frame = image_frame.lstrip("/")
        try:
            chain = self.buffer.chain(child, stamp)
            target = self.buffer.chain(image_frame, stamp) if image_frame else []
        except ValueError as exc:
            raise MessageError(str(exc), stamp) from None
        root = chain[-1][0] if chain else child
        target_root = target[-1][0] if target else image_frame
        forced = None if self.parent_convention == "auto" else self.parent_convention
        for frame, _rot, trans in chain:
            if frame == image_frame:
                return forced or "optical", trans
        if image_frame and chain and root == target_root:  # same tree, image frame on another branch
            _, r_img, t_img = target[-1]
            return forced or "optical", r_img.T @ (chain[-1][2] - t_img)
        for frame, _rot, trans in chain:
            name = frame_name(frame)
            if parse_tf_joint_frame(frame) is None and not name.endswith("_" + body):
                self.warn(
                    "tf reference",
                    f"the TF tree does not connect joint frames to the image frame '{image_frame}'; using "
                    f"their parent '{frame}' as the camera frame",
                )
                conv: Axes = "optical" if "optical" in name else "ros_body"
                return forced or conv, trans
        raise MessageError(f"joint frame '{child}' has no parent frame outside body '{body}'", stamp)
