"""Skeleton messages: Azure Kinect body-tracking ``visualization_msgs/MarkerArray`` and TF joint frames.

MarkerArray, the Azure Kinect ROS driver's convention (microsoft/Azure_Kinect_ROS_Driver, ``src/k4a_ros_device.cpp``:
``getBodyMarker`` and ``bodyPublisherThread``): every tracked body of one body frame in ONE MarkerArray, one
``SPHERE`` marker per joint with ``id = body.id * 100 + joint`` (joint = ``k4abt_joint_id_t`` index,
:data:`~ocular_skill.perception.skeleton_formats.K4ABT_JOINTS`), ``pose.position`` = k4abt position / 1000 (metres, not
rotated), ``header.frame_id`` = ``<tf_prefix>depth_camera_link``, ``header.stamp`` = the body frame's capture time,
``lifetime`` 0.25 s; an empty array when nobody is tracked. The markers carry NO confidence, so joints read as 1.0.
This project's writer adds one extension the driver never emits: ``text = "confidence=<0..1>"`` when a joint's
confidence is known (rviz ignores ``text`` on spheres); the reader honours it. Markers with ``id % 100 >= 32`` or an
action other than ADD are ignored.

TF (``tf2_msgs/TFMessage``): :func:`transforms` lists its transforms; joint frames are named the openni_tracker or
the REP-155 way (:func:`~ocular_skill.perception.skeleton_formats.parse_tf_joint_frame`); composing chains over time is
the bag reader's (:mod:`ocular_skill.bag.tf`). :func:`tf_message` writes joints as frames of the camera frame.

When a body frame has several people, :func:`select_person` keeps the closest (smallest median joint depth, then the
lowest id): the person interacting with the robot stands nearest to it. Over a stream, :class:`PersonTracker` keeps
that person: the one chosen when nobody was tracked stays the tracked person while the tracker keeps seeing them
(a sample within :data:`PERSON_LOST_AFTER_NS`; the same body id, or the torso moving no faster than
:data:`TORSO_SPEED` plus :data:`TORSO_SLACK`); other bodies in the same array are ignored meanwhile, and so are
bodies out of that reach from a second publisher on a live topic, so a bystander who steps nearer or a second
tracker neither moves the gesture hand nor teaches an object.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np

from ocular_skill.messages.factory import header
from ocular_skill.messages.names import MARKER_ARRAY, TF_MESSAGE, MessageError, MessageFactory
from ocular_skill.messages.stamps import header_ns
from ocular_skill.perception.skeleton import from_k4abt, median_joint_depth
from ocular_skill.perception.skeleton_formats import K4ABT_INDEX, K4ABT_JOINTS, REP155_LINKS
from ocular_skill.types import JOINTS, Skeleton

CONFIDENCE_TEXT = "confidence="
"""Prefix of the marker ``text`` this project's writer uses to carry a joint's confidence (not a driver field)."""

Person = Literal["closest", "lowest_id"]
PERSONS: tuple[str, ...] = ("closest", "lowest_id")
TfLinks = Literal["canonical", "rep155"]

# The Azure Kinect driver's marker look (rviz): per-body palette, 5 cm spheres, 0.25 s lifetime.
_PALETTE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.0))
MARKER_LIFETIME_NS = 250_000_000
_MAX_BODY_ID = 21_000_000  # id = body * 100 + joint must fit an int32


@dataclass
class MarkerBodies:
    """The bodies of one MarkerArray: ``stamp_ns`` and ``frame_id`` of its first joint marker (None / "" for an
    empty array, which has no header: nobody tracked) and one canonical skeleton per body id, sorted by id."""

    stamp_ns: int | None
    frame_id: str = ""
    skeletons: list[Skeleton] = field(default_factory=list)


def skeletons_from_markers(msg: Any) -> MarkerBodies:
    """An Azure Kinect body-tracking MarkerArray -> its bodies; :class:`MessageError` (with the stamp) for a
    malformed confidence text or positions that are not metres."""
    n = len(K4ABT_JOINTS)
    bodies: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    out = MarkerBodies(None)
    for m in msg.markers:
        if int(m.action) != 0 or int(m.id) < 0 or int(m.id) % 100 >= n:
            continue
        body, joint = divmod(int(m.id), 100)
        if out.stamp_ns is None:
            out.stamp_ns = header_ns(m)
            out.frame_id = str(m.header.frame_id)
        pos, conf = bodies.setdefault(body, (np.zeros((n, 3)), np.ones(n)))
        p = m.pose.position
        pos[joint] = (p.x, p.y, p.z)
        text = str(m.text)
        if text.startswith(CONFIDENCE_TEXT):
            try:
                conf[joint] = float(text[len(CONFIDENCE_TEXT) :])
            except ValueError:
                raise MessageError(f"marker {m.id} has malformed confidence text {text!r}", header_ns(m)) from None
    if out.stamp_ns is None:
        return out
    for body, (pos, conf) in sorted(bodies.items()):
        try:
            out.skeletons.append(from_k4abt(pos, out.stamp_ns / 1e9, body, conf))
        except ValueError as exc:
            raise MessageError(f"body {body}: {exc}", out.stamp_ns) from None
    return out


def select_person(skeletons: Sequence[Skeleton], person: Person = "closest") -> Skeleton | None:
    """The frame's one person: the closest (median joint depth, then lowest id) or the lowest id; None if none."""
    if not skeletons:
        return None
    if person == "lowest_id":
        return min(skeletons, key=lambda s: s.user_id)
    if person != "closest":
        raise ValueError(f"person must be one of {', '.join(PERSONS)}, got {person!r}")

    def distance(s: Skeleton) -> float:
        d = median_joint_depth(s.joints)
        return d if math.isfinite(d) else math.inf

    return min(skeletons, key=lambda s: (distance(s), s.user_id))


PERSON_LOST_AFTER_NS = 1_000_000_000
"""A tracked person not seen for this long (stamps) is forgotten: the next body frame's person is chosen afresh."""
TORSO_SPEED = 2.0
"""m/s a tracked torso may move between two samples (a brisk walk); faster is another body."""
TORSO_SLACK = 0.3
"""m a tracked torso may move between two samples beyond :data:`TORSO_SPEED` (tracker jitter); bodies side by side
are further apart than this."""


def _torso(s: Skeleton) -> np.ndarray | None:
    """The torso joint, else the median of the finite non-zero joints (None when there is none)."""
    t = s.joints.get("torso")
    if t is not None and np.all(np.isfinite(t)) and not np.all(t == 0.0):
        return t
    pts = [v for v in s.joints.values() if np.all(np.isfinite(v)) and not np.all(v == 0.0)]
    return np.median(np.asarray(pts), axis=0) if pts else None


class PersonTracker:
    """The one person of a skeleton stream: :meth:`choose` per body frame.

    With nobody tracked (or the tracked person unseen for :data:`PERSON_LOST_AFTER_NS`) the body frame's person is
    :func:`select_person`'s. After that, of several bodies in one frame the tracked person is kept: the body with
    their id, else the one whose torso is within reach of theirs (:data:`TORSO_SLACK` + :data:`TORSO_SPEED` x the
    time since), else :func:`select_person`'s choice. A lone body is the person, unless ``several_sources`` is set
    (a live topic with more than one publisher: two trackers): then a body out of reach is another person and the
    frame is skipped."""

    def __init__(self, person: Person = "closest") -> None:
        if person not in PERSONS:
            raise ValueError(f"person must be one of {', '.join(PERSONS)}, got {person!r}")
        self.person: Person = person
        self.several_sources = False
        self._torso: np.ndarray | None = None
        self._user_id: int | None = None
        self._stamp_ns = 0

    def reset(self) -> None:
        """Forget the tracked person and the stamp of their last sample (a new time base: that stamp is meaningless
        there, and kept it made every later sample look like a person unseen for seconds)."""
        self._torso, self._user_id, self._stamp_ns = None, None, 0

    def choose(self, skeletons: Sequence[Skeleton], stamp_ns: int) -> tuple[Skeleton | None, bool]:
        """(the person of this body frame or None, whether the frame held only other people: skip it)."""
        if not skeletons:
            return None, False  # the tracker sees nobody
        chosen: Skeleton | None = None
        if self._torso is not None and abs(stamp_ns - self._stamp_ns) <= PERSON_LOST_AFTER_NS:
            reach = TORSO_SLACK + TORSO_SPEED * abs(stamp_ns - self._stamp_ns) * 1e-9
            near = []
            for s in skeletons:
                torso = _torso(s)
                if torso is not None and (d := float(np.linalg.norm(torso - self._torso))) <= reach:
                    near.append((d, s.user_id, s))
            if near:
                chosen = min(near, key=lambda x: (x[0], x[1]))[2]
            elif self.several_sources:
                return None, True
            else:
                chosen = next((s for s in skeletons if s.user_id == self._user_id), None)
                if chosen is None and len(skeletons) == 1:
                    chosen = skeletons[0]
        if chosen is None:
            chosen = select_person(skeletons, self.person)
        if chosen is not None:
            torso = _torso(chosen)
            self._torso = None if torso is None else np.array(torso, dtype=float)
            # max(): an array out of order within normal jitter does not move the stamp back; one further off than
            # the lost time (a single array stamped far ahead, a tracker on a new base) is taken as-is, or it
            # would make every later array look like a person unseen that long (the nearest body taken each time)
            far = abs(stamp_ns - self._stamp_ns) > PERSON_LOST_AFTER_NS
            self._user_id, self._stamp_ns = chosen.user_id, stamp_ns if far else max(stamp_ns, self._stamp_ns)
        return chosen, False


class Transform(NamedTuple):
    """One ``geometry_msgs/TransformStamped``: ``child`` in ``parent`` at ``stamp_ns``; rotation as x, y, z, w."""

    child: str
    parent: str
    stamp_ns: int
    translation: np.ndarray
    rotation: np.ndarray


def transforms(msg: Any) -> Iterator[Transform]:
    """The transforms of a ``tf2_msgs/TFMessage``."""
    for ts in msg.transforms:
        tr, rq = ts.transform.translation, ts.transform.rotation
        yield Transform(
            str(ts.child_frame_id),
            str(ts.header.frame_id),
            header_ns(ts),
            np.array([tr.x, tr.y, tr.z], dtype=float),
            np.array([rq.x, rq.y, rq.z, rq.w], dtype=float),
        )


# ------------------------------------------------------------------------------------------------ writing


def marker_array_message(factory: MessageFactory, skeletons: Sequence[Skeleton], stamp_ns: int, frame_id: str) -> Any:
    """All people of one tracker frame as the driver's MarkerArray (plus the confidence text, see the module)."""
    f = factory
    hdr = header(f, stamp_ns, frame_id)
    scale = f("geometry_msgs/msg/Vector3")(x=0.05, y=0.05, z=0.05)
    lifetime = f("builtin_interfaces/msg/Duration")(sec=0, nanosec=MARKER_LIFETIME_NS)
    texture = f("sensor_msgs/msg/CompressedImage")(header=hdr, format="", data=np.zeros(0, np.uint8))
    mesh = f("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, np.uint8))
    marker, point, pose = f("visualization_msgs/msg/Marker"), f("geometry_msgs/msg/Point"), f("geometry_msgs/msg/Pose")
    identity = f("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0)
    markers = []
    for s in skeletons:
        if not (0 <= s.user_id <= _MAX_BODY_ID):
            raise ValueError(
                f"K4ABT markers need a body id in [0, {_MAX_BODY_ID}] (id = body * 100 + joint), got {s.user_id}"
            )
        r, g, b = _PALETTE[s.user_id % len(_PALETTE)]
        color = f("std_msgs/msg/ColorRGBA")(r=r, g=g, b=b, a=1.0)
        for name in sorted(s.joints, key=lambda n: K4ABT_INDEX.get(n, -1)):
            if name not in K4ABT_INDEX:
                raise ValueError(f"skeleton joint '{name}' has no K4ABT counterpart; joints: {', '.join(JOINTS)}")
            x, y, z = (float(v) for v in s.joints[name])
            conf = s.confidence.get(name)
            markers.append(
                marker(
                    header=hdr,
                    ns="",
                    id=s.user_id * 100 + K4ABT_INDEX[name],
                    type=2,  # SPHERE
                    action=0,  # ADD
                    pose=pose(position=point(x=x, y=y, z=z), orientation=identity),
                    scale=scale,
                    color=color,
                    lifetime=lifetime,
                    frame_locked=False,
                    points=[],
                    colors=[],
                    texture_resource="",
                    texture=texture,
                    uv_coordinates=[],
                    text="" if conf is None else f"{CONFIDENCE_TEXT}{float(conf)!r}",
                    mesh_resource="",
                    mesh_file=mesh,
                    mesh_use_embedded_materials=False,
                )
            )
    return f(MARKER_ARRAY)(markers=markers)


def tf_message(
    factory: MessageFactory, skeletons: Sequence[Skeleton], stamp_ns: int, frame_id: str, links: TfLinks = "canonical"
) -> Any:
    """Joints as TF frames of ``frame_id``: ``<joint>_<user_id>`` (openni_tracker names) or, with
    ``links="rep155"``, ``<REP-155 link>_<user_id>`` (REP-155 has no neck and no hand link: those are left out)."""
    f = factory
    hdr = header(f, stamp_ns, frame_id)
    vec, quat = f("geometry_msgs/msg/Vector3"), f("geometry_msgs/msg/Quaternion")
    stamped, transform = f("geometry_msgs/msg/TransformStamped"), f("geometry_msgs/msg/Transform")
    identity = quat(x=0.0, y=0.0, z=0.0, w=1.0)
    out = []
    for s in skeletons:
        if s.user_id < 0:
            raise ValueError(f"TF skeleton frames need a user_id >= 0, got {s.user_id}")
        for name, xyz in s.joints.items():
            if name not in JOINTS:
                raise ValueError(f"skeleton joint '{name}' is not canonical; joints: {', '.join(JOINTS)}")
            link = REP155_LINKS.get(name) if links == "rep155" else name
            if link is None:
                continue
            x, y, z = (float(v) for v in xyz)
            out.append(
                stamped(
                    header=hdr,
                    child_frame_id=f"{link}_{s.user_id}",
                    transform=transform(translation=vec(x=x, y=y, z=z), rotation=identity),
                )
            )
    return f(TF_MESSAGE)(transforms=out)
