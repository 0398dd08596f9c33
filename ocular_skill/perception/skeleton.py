"""Skeleton-tracker conventions converted into the canonical :class:`~ocular_skill.types.Skeleton`.

Canonical (see :mod:`ocular_skill.types`): joint names from :data:`~ocular_skill.types.JOINTS` meaning the
person's *own* left/right, xyz in metres in the camera OPTICAL frame (x right, y down, z forward, REP-103
``_optical`` suffix frames), confidences in [0, 1] (a joint without one counts as 1.0).

Every adapter is a proper rotation (or, for left-handed sources, a documented reflection plus a left/right
label swap) of the tracker's axes, so bone lengths are preserved. Joints a tracker reports at exactly (0, 0, 0)
are its "not tracked" sentinel (Kinect SDK v1, NITE) and are left out: a joint at the sensor's origin cannot be
real. Adapters validate shapes, names and ranges and raise ``ValueError`` saying what was wrong.

Sources of the conventions (checked where noted on real data):

- Kinect SDK v1 skeleton space: right-handed, origin at the sensor, y up, z out along the sensor's view, and x
  growing to the *sensor's left* ("Coordinate Spaces", Kinect for Windows 1.5-1.8,
  https://learn.microsoft.com/previous-versions/windows/kinect-1.8/hh973078(v=ieb.10); the v2
  ``CameraSpacePoint`` page states the same axes: "X grows to the sensor's left"). Optical = (-x, -y, z), a 180°
  rotation about z. Verified on UTKinect-Action3D (11,551 rows, people facing the camera): ShoulderLeft has the
  smaller SDK x in 99.6 % of rows, i.e. it lies to the sensor's right, which is where a facing person's own left
  shoulder is; Head has the larger SDK y in all but one row.
- NITE / OpenNI 1 (openni_tracker, pi_tracker): real-world coordinates in millimetres, y up, z away from the
  sensor; x follows the depth image's columns, so with the depth generator's Mirror capability ON (NITE's
  samples and pi_tracker's ``SamplesConfig.xml``) x grows to the sensor's left (optical x = -X), and with it
  OFF to the sensor's right (optical x = +X). NITE names joints as if it looked at a mirror image: with Mirror ON
  ``XN_SKEL_LEFT_HAND`` is the person's own left hand; with Mirror OFF it is the person's right hand. That is why
  ros-drivers/openni_tracker (Mirror off in its ``openni_tracker.xml``) publishes ``XN_SKEL_LEFT_*`` as the
  ``right_*`` TF frames on its master branch, while older releases published them as ``left_*`` (the
  often-reported "left and right are swapped"). pi_tracker publishes raw NITE X/Y/Z divided by 1000 (metres)
  with Mirror on, and NITE confidences (0, 0.5 or 1).
- openni_tracker TF: positions (-X, Y, Z)/1000 rotated by EulerZYX(90°, 0, 90°) into ``openni_depth_frame``,
  which gives (Z, -X, Y): a REP-103 body frame (x forward, y left, z up) -> use ``parent_convention="ros_body"``.
- REP-155 (ROS4HRI, https://www.ros.org/reps/rep-0155.html, "Kinematic Model of the Human"): body links
  ``head``, ``torso``, ``waist``, ``l_shoulder``, ``l_elbow``, ``l_wrist``, ``l_hip``, ``l_knee``, ``l_ankle``
  (and ``r_*``), each suffixed ``_<bodyID>``, orientations per REP-103/REP-120. The model ends at the wrist (no
  hand link) and at the ankle (no foot).
- Azure Kinect Body Tracking (k4abt): 32 joints (:data:`K4ABT_JOINTS`, the ``k4abt_joint_id_t`` order), positions
  in millimetres in the depth camera's 3D coordinate system, left/right anatomical (the docs note that only the
  ``k4abt_simple_3d_viewer`` display is mirrored). Confidence levels NONE (out of range), LOW (occluded,
  predicted), MEDIUM (highest the SDK emits), HIGH (reserved). The Azure Kinect ROS driver publishes
  ``visualization_msgs/MarkerArray`` on ``body_tracking_data``, one marker per joint with id
  ``body_id * 100 + joint_index``, position = k4abt position / 1000 (metres) unrotated, frame
  ``depth_camera_link``; the driver also publishes the depth image and its CameraInfo in that frame, so
  ``depth_camera_link`` carries the camera's native optical axes (x right, y down, z forward) despite its name.
  The markers carry no confidence.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ocular_skill.types import JOINTS, Skeleton
from ocular_skill.vocabulary import closest

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")

KINECT_V1_JOINTS = (
    "HipCenter",
    "Spine",
    "ShoulderCenter",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
)
"""Kinect for Windows SDK v1 ``NUI_SKELETON_POSITION_INDEX`` order (20 joints)."""

# Spine (not HipCenter) is the torso: NITE's torso is the middle of the trunk and Spine is the SDK joint
# nearest to it (on UTKinect it sits ~6 cm above HipCenter and ~30 cm below ShoulderCenter). HipCenter has no
# canonical counterpart. Ankles are dropped: the canonical (NITE) leg ends at the foot.
_KINECT_V1_MAP = {
    "Spine": "torso",
    "ShoulderCenter": "neck",
    "Head": "head",
    "ShoulderLeft": "left_shoulder",
    "ElbowLeft": "left_elbow",
    "WristLeft": "left_wrist",
    "HandLeft": "left_hand",
    "ShoulderRight": "right_shoulder",
    "ElbowRight": "right_elbow",
    "WristRight": "right_wrist",
    "HandRight": "right_hand",
    "HipLeft": "left_hip",
    "KneeLeft": "left_knee",
    "FootLeft": "left_foot",
    "HipRight": "right_hip",
    "KneeRight": "right_knee",
    "FootRight": "right_foot",
}

KINECT_V1_TRACKING_CONFIDENCE = (0.0, 0.5, 1.0)
"""Confidence for ``NUI_SKELETON_POSITION_TRACKING_STATE`` NOT_TRACKED, INFERRED, TRACKED (index by the state)."""

K4ABT_JOINTS = (
    "PELVIS",
    "SPINE_NAVEL",
    "SPINE_CHEST",
    "NECK",
    "CLAVICLE_LEFT",
    "SHOULDER_LEFT",
    "ELBOW_LEFT",
    "WRIST_LEFT",
    "HAND_LEFT",
    "HANDTIP_LEFT",
    "THUMB_LEFT",
    "CLAVICLE_RIGHT",
    "SHOULDER_RIGHT",
    "ELBOW_RIGHT",
    "WRIST_RIGHT",
    "HAND_RIGHT",
    "HANDTIP_RIGHT",
    "THUMB_RIGHT",
    "HIP_LEFT",
    "KNEE_LEFT",
    "ANKLE_LEFT",
    "FOOT_LEFT",
    "HIP_RIGHT",
    "KNEE_RIGHT",
    "ANKLE_RIGHT",
    "FOOT_RIGHT",
    "HEAD",
    "NOSE",
    "EYE_LEFT",
    "EAR_LEFT",
    "EYE_RIGHT",
    "EAR_RIGHT",
)
"""Azure Kinect Body Tracking ``k4abt_joint_id_t`` order (32 joints); the index is the ROS marker's ``id % 100``."""

# SPINE_NAVEL is the torso for the same reason Kinect v1's Spine is (mid-trunk, like NITE's torso).
K4ABT_MAP = {
    "SPINE_NAVEL": "torso",
    "NECK": "neck",
    "HEAD": "head",
    "SHOULDER_LEFT": "left_shoulder",
    "ELBOW_LEFT": "left_elbow",
    "WRIST_LEFT": "left_wrist",
    "HAND_LEFT": "left_hand",
    "SHOULDER_RIGHT": "right_shoulder",
    "ELBOW_RIGHT": "right_elbow",
    "WRIST_RIGHT": "right_wrist",
    "HAND_RIGHT": "right_hand",
    "HIP_LEFT": "left_hip",
    "KNEE_LEFT": "left_knee",
    "FOOT_LEFT": "left_foot",
    "HIP_RIGHT": "right_hip",
    "KNEE_RIGHT": "right_knee",
    "FOOT_RIGHT": "right_foot",
}
"""K4ABT joint name -> canonical joint (the K4ABT joints without a canonical counterpart are absent)."""

K4ABT_INDEX = {canonical: K4ABT_JOINTS.index(name) for name, canonical in K4ABT_MAP.items()}
"""Canonical joint -> ``k4abt_joint_id_t`` index (the Azure Kinect marker id's ``% 100`` part)."""


def k4abt_confidence(levels: Sequence[int] | np.ndarray) -> np.ndarray:
    """Map k4abt confidence levels (NONE=0, LOW=1, MEDIUM=2, HIGH=3) to [0, 1] as level / 3.

    With the default ``min_confidence`` 0.5 MEDIUM joints are used and LOW (occluded, only predicted) are not.
    """
    a = np.asarray(levels)
    if a.shape != (len(K4ABT_JOINTS),):
        raise ValueError(f"k4abt confidence levels need {len(K4ABT_JOINTS)} values, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.integer) or a.min() < 0 or a.max() > 3:
        raise ValueError(f"k4abt confidence levels must be integers 0..3, got {a.tolist()}")
    return a.astype(float) / 3.0


# Axis changes into the optical frame (x right, y down, z forward); rows give the optical axes.
_Y_UP_X_LEFT = np.diag([-1.0, -1.0, 1.0])  # Kinect SDK v1/v2, NITE with Mirror on: 180° about z
_Y_UP_X_RIGHT = np.diag([1.0, -1.0, 1.0])  # NITE with Mirror off: left-handed source, reflection
_ROS_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # REP-103 x fwd, y left, z up


def swap_side(name: str) -> str:
    """``left_hand`` <-> ``right_hand``; names without a side are returned unchanged."""
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


def _check_stamp(stamp: float, what: str) -> float:
    try:
        s = float(stamp)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: stamp must be a number (seconds), got {stamp!r}") from None
    if not math.isfinite(s):
        raise ValueError(f"{what}: stamp must be finite, got {stamp!r}")
    return s


def _check_confidence(value: float, what: str) -> float:
    try:
        c = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number in [0, 1], got {value!r}") from None
    if not (0.0 <= c <= 1.0):  # also rejects NaN
        raise ValueError(f"{what} must be in [0, 1], got {value!r}")
    return c


def _xyz(value: object, what: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be 3 numbers (x, y, z), got {value!r}") from None
    if a.shape != (3,):
        raise ValueError(f"{what} must be 3 numbers (x, y, z), got shape {a.shape}")
    return a


def _positions(positions: object, n: int, what: str) -> np.ndarray:
    try:
        a = np.asarray(positions, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} positions must be a numeric ({n}, 3) array") from None
    if a.ndim != 2 or a.shape[0] != n:
        got = a.shape[0] if a.ndim == 2 else f"shape {a.shape}"
        raise ValueError(f"{what} skeleton needs {n} joints as a ({n}, 3) array, got {got}")
    if a.shape[1] != 3:
        raise ValueError(f"{what} skeleton joints need 3 coordinates (x, y, z), got shape {a.shape}")
    return a


def _array_confidence(confidence: object, n: int, what: str) -> np.ndarray:
    if confidence is None:
        return np.ones(n)
    try:
        c = np.asarray(confidence, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} confidence must be {n} numbers in [0, 1]") from None
    if c.shape != (n,):
        raise ValueError(f"{what} confidence needs {n} values, got shape {c.shape}")
    bad = ~((c >= 0.0) & (c <= 1.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{what} confidence must be in [0, 1], joint {i} has {float(c[i])}")
    return c


def _build(
    names: Sequence[str],
    xyz: np.ndarray,
    confidence: Sequence[float] | np.ndarray,
    stamp: float,
    user_id: int,
    rotation: np.ndarray,
) -> Skeleton:
    """Rotate (N, 3) ``xyz`` into the optical frame and drop (0, 0, 0) "not tracked" joints."""
    rotated = np.asarray(xyz, dtype=float).reshape(-1, 3) @ rotation.T
    tracked = ~np.all(rotated == 0.0, axis=1)
    joints = {name: rotated[i] for i, name in enumerate(names) if tracked[i]}
    conf = {name: float(confidence[i]) for i, name in enumerate(names) if tracked[i]}
    return Skeleton(joints=joints, confidence=conf, stamp=stamp, user_id=int(user_id))


def _build_named(
    joints: Mapping[str, np.ndarray], confidence: Mapping[str, float], stamp: float, user_id: int, rotation: np.ndarray
) -> Skeleton:
    names = list(joints)
    xyz = np.array([joints[n] for n in names]).reshape(-1, 3)
    return _build(names, xyz, [confidence.get(n, 1.0) for n in names], stamp, user_id, rotation)


def _indices(names: Sequence[str], mapping: Mapping[str, str]) -> tuple[list[int], list[str]]:
    """Source indices that have a canonical joint, and those canonical names."""
    pairs = [(i, mapping[n]) for i, n in enumerate(names) if n in mapping]
    return [i for i, _ in pairs], [c for _, c in pairs]


_KINECT_V1_INDEX = _indices(KINECT_V1_JOINTS, _KINECT_V1_MAP)
_K4ABT_INDEX = _indices(K4ABT_JOINTS, K4ABT_MAP)


def median_joint_depth(joints: Mapping[str, np.ndarray]) -> float:
    """Median |z| of the finite, non-(0, 0, 0) joints (NaN when there is none): how far away a person is."""
    z = [abs(v[2]) for v in joints.values() if np.all(np.isfinite(v)) and not np.all(v == 0.0)]
    return float(np.median(z)) if z else float("nan")


def from_nite(
    joints: Mapping[str, Sequence[float] | np.ndarray],
    confidence: Mapping[str, float] | None,
    stamp: float,
    user_id: int = 0,
    *,
    mirrored: bool = True,
    units: Literal["m", "mm", "auto"] = "auto",
) -> Skeleton:
    """A NITE skeleton (openni_tracker / pi_tracker joint names, NITE real-world axes, y up) -> canonical.

    ``mirrored`` says whether the depth generator's Mirror capability was on (NITE's samples and pi_tracker:
    on). Mirrored: x grows to the sensor's left and NITE's names are the person's own sides, so optical =
    (-X, -Y, Z). Not mirrored: x grows to the sensor's right and NITE's names are swapped (its LEFT_HAND is the
    person's right hand), so optical = (X, -Y, Z) and left/right names are exchanged. See the module docstring.

    ``units``: NITE itself reports millimetres, pi_tracker metres. ``"auto"`` decides from the median joint
    depth (a tracked person is 0.5-8 m away): below 10 is metres, above 300 is millimetres, anything between is
    rejected as ambiguous. Names are the canonical ones (``head``, ``left_hand``, ...); NITE confidences (0, 0.5,
    1) are already in [0, 1].
    """
    what = "NITE skeleton"
    s = _check_stamp(stamp, what)
    if not isinstance(joints, Mapping) or not joints:
        raise ValueError(f"{what} needs a non-empty mapping of joint name -> (x, y, z), got {joints!r}")
    parsed: dict[str, np.ndarray] = {}
    for name, xyz in joints.items():
        if name not in JOINTS:
            near = closest(str(name), JOINTS)
            hint = f" (did you mean '{near}'?)" if near else ""
            raise ValueError(f"{what}: unknown joint '{name}'{hint}; known: {', '.join(JOINTS)}")
        parsed[name] = _xyz(xyz, f"{what} joint '{name}'")
    conf: dict[str, float] = {}
    for name, c in (confidence or {}).items():
        if name not in parsed:
            raise ValueError(f"{what}: confidence given for joint '{name}' that has no position")
        conf[name] = _check_confidence(c, f"{what} confidence of '{name}'")
    if units not in ("m", "mm", "auto"):
        raise ValueError(f"{what}: units must be 'm', 'mm' or 'auto', got {units!r}")
    if units == "auto":
        depth = median_joint_depth(parsed)
        if not math.isfinite(depth):
            raise ValueError(f"{what}: cannot detect units, no joint has a finite non-zero position")
        if depth < 10.0:
            units = "m"
        elif depth > 300.0:
            units = "mm"
        else:
            raise ValueError(
                f"{what}: median joint depth {depth:.1f} is neither metres (< 10) nor millimetres (> 300); pass units="
            )
    scale = 0.001 if units == "mm" else 1.0
    parsed = {k: v * scale for k, v in parsed.items()}
    if not mirrored:
        parsed = {swap_side(k): v for k, v in parsed.items()}
        conf = {swap_side(k): v for k, v in conf.items()}
    return _build_named(parsed, conf, s, user_id, _Y_UP_X_LEFT if mirrored else _Y_UP_X_RIGHT)


def from_kinect_v1(
    positions: Sequence[Sequence[float]] | np.ndarray,
    stamp: float,
    user_id: int = 0,
    confidence: Sequence[float] | np.ndarray | None = None,
) -> Skeleton:
    """A Kinect SDK v1 skeleton ((20, 3) metres, :data:`KINECT_V1_JOINTS` order, skeleton space) -> canonical.

    Optical = (-x, -y, z) (SDK x grows to the sensor's left, y up). Spine becomes ``torso``, ShoulderCenter
    ``neck``, Wrist* ``*_wrist``, Foot* ``*_foot``; HipCenter and the ankles have no canonical joint and are
    dropped. ``confidence``: 20 values in [0, 1] (e.g. :data:`KINECT_V1_TRACKING_CONFIDENCE` indexed by the
    tracking state), or None when the source has none (every joint 1.0). (0, 0, 0) joints are "not tracked".
    """
    what = "Kinect v1"
    s = _check_stamp(stamp, what)
    p = _positions(positions, len(KINECT_V1_JOINTS), what)
    c = _array_confidence(confidence, len(KINECT_V1_JOINTS), what)
    index, names = _KINECT_V1_INDEX
    return _build(names, p[index], c[index], s, user_id, _Y_UP_X_LEFT)


def from_k4abt(
    positions: Sequence[Sequence[float]] | np.ndarray,
    stamp: float,
    body_id: int,
    confidence: Sequence[float] | np.ndarray | None = None,
    *,
    frame: Literal["optical", "ros_body"] = "optical",
) -> Skeleton:
    """An Azure Kinect body ((32, 3) metres, :data:`K4ABT_JOINTS` order) -> canonical.

    ``frame="optical"``: positions as the Azure Kinect ROS driver publishes them (``depth_camera_link``, the
    depth camera's native x right / y down / z forward) or raw k4abt positions divided by 1000. ``"ros_body"``:
    positions already transformed into a REP-103 body frame of the camera (x forward, y left, z up, e.g.
    ``camera_base``). SPINE_NAVEL becomes ``torso``; the pelvis, clavicles, hand tips, thumbs, ankles, nose, eyes
    and ears have no canonical joint. ``confidence``: 32 values in [0, 1] (see :func:`k4abt_confidence`), None
    when the source has none (the ROS markers carry none). Millimetre input is rejected (median |z| > 20).
    """
    what = "K4ABT"
    s = _check_stamp(stamp, what)
    if frame not in ("optical", "ros_body"):
        raise ValueError(f"{what}: frame must be 'optical' or 'ros_body', got {frame!r}")
    p = _positions(positions, len(K4ABT_JOINTS), what)
    c = _array_confidence(confidence, len(K4ABT_JOINTS), what)
    depth_axis = 2 if frame == "optical" else 0
    finite = np.all(np.isfinite(p), axis=1)
    if finite.any() and float(np.median(np.abs(p[finite, depth_axis]))) > 20.0:
        raise ValueError(f"{what}: positions look like millimetres (median depth > 20); pass metres (divide by 1000)")
    index, names = _K4ABT_INDEX
    return _build(names, p[index], c[index], s, int(body_id), np.eye(3) if frame == "optical" else _ROS_BODY)


_OPENNI_FRAMES = {name: name for name in JOINTS}  # openni_tracker publishes canonical names + "_<user>"
REP155_FRAMES = {
    "head": "head",
    "torso": "torso",
    "l_shoulder": "left_shoulder",
    "l_elbow": "left_elbow",
    "l_wrist": "left_wrist",
    "l_hip": "left_hip",
    "l_knee": "left_knee",
    "l_ankle": "left_foot",  # REP-155's leg ends at the ankle; NITE's "foot" joint is at the ankle too
    "r_shoulder": "right_shoulder",
    "r_elbow": "right_elbow",
    "r_wrist": "right_wrist",
    "r_hip": "right_hip",
    "r_knee": "right_knee",
    "r_ankle": "right_foot",
}
"""REP-155 body link -> canonical joint (REP-155 has no neck and no hand link)."""
REP155_LINKS = {canonical: link for link, canonical in REP155_FRAMES.items()}
"""Canonical joint -> REP-155 body link (for writing); neck and hands have none."""
_TF_PREFIXES = sorted({**_OPENNI_FRAMES, **REP155_FRAMES}.items(), key=lambda kv: -len(kv[0]))


def parse_tf_joint_frame(frame: str) -> tuple[str, str] | None:
    """``left_hand_1`` -> (``left_hand``, ``1``); ``l_wrist_bd34a`` -> (``left_wrist``, ``bd34a``); else None.

    A leading ``/`` or a ``tf_prefix/`` is ignored. Frames that are not skeleton joints (camera frames,
    ``body_<id>``, ``waist_<id>``, REP-155's intermediate ``l_y_shoulder_<id>``-style joint frames) and joint
    names without an id suffix (openni_tracker's copy of the default user) give None.
    """
    name = frame.rsplit("/", 1)[-1]
    for prefix, canonical in _TF_PREFIXES:
        if name.startswith(prefix + "_") and len(name) > len(prefix) + 1:
            return canonical, name[len(prefix) + 1 :]
    return None


def tf_user_id(body_id: str) -> int:
    """An integer :attr:`Skeleton.user_id` for a TF body id: the number itself, else a stable CRC-32 of the text.

    openni_tracker ids are user numbers; REP-155 ids are short random strings, which ``Skeleton.user_id`` (an
    int) cannot hold, so they are hashed (same id -> same user_id on every frame).
    """
    return int(body_id) if body_id.isdecimal() else zlib.crc32(body_id.encode("utf-8")) & 0x7FFFFFFF


def from_tf_frames(
    frames: Mapping[str, Sequence[float] | np.ndarray],
    stamp: float,
    *,
    parent_convention: Literal["optical", "ros_body"],
    swap_left_right: bool = False,
) -> list[Skeleton]:
    """Skeletons from TF joint frames (all looked up in ONE camera frame), one per body id, sorted by id.

    Accepts openni_tracker names (``left_hand_1``: canonical name + ``_<user>``) and REP-155 names
    (``l_wrist_<bodyID>``, ``r_elbow_<id>``, ``head_<id>``, ``torso_<id>``, ...); other frames are ignored (see
    :func:`parse_tf_joint_frame`). ``parent_convention``: ``"optical"`` when the common parent is an optical
    frame, ``"ros_body"`` when it follows REP-103 (x forward, y left, z up, e.g. openni_tracker's
    ``openni_depth_frame`` or ``camera_link``); converted as optical = (-y, -z, x). REP-155 has no hand link:
    when a body has ``*_wrist`` but no ``*_hand`` the wrist is also used as the hand (the palm is ~7 cm further,
    inside the default 10 cm hand ROI). ``swap_left_right``: for openni_tracker releases that publish NITE's
    mirrored names (``left_hand_N`` = the person's right hand). TF has no confidence: every joint is 1.0.
    """
    s = _check_stamp(stamp, "TF skeleton")
    if parent_convention not in ("optical", "ros_body"):
        raise ValueError(f"TF skeleton: parent_convention must be 'optical' or 'ros_body', got {parent_convention!r}")
    if not isinstance(frames, Mapping):
        raise ValueError(f"TF skeleton: frames must map frame name -> (x, y, z), got {type(frames).__name__}")
    bodies: dict[str, dict[str, np.ndarray]] = {}
    for frame, xyz in frames.items():
        parsed = parse_tf_joint_frame(str(frame))
        if parsed is None:
            continue
        joint, body = parsed
        if swap_left_right:
            joint = swap_side(joint)
        body_joints = bodies.setdefault(body, {})
        if joint in body_joints:
            raise ValueError(f"TF skeleton: body '{body}' has joint '{joint}' twice (frame '{frame}')")
        body_joints[joint] = _xyz(xyz, f"TF frame '{frame}'")
    rotation = np.eye(3) if parent_convention == "optical" else _ROS_BODY
    out = []
    for body in sorted(bodies, key=lambda b: (not b.isdecimal(), int(b) if b.isdecimal() else 0, b)):
        joints = bodies[body]
        for side in SIDES:
            if f"{side}_hand" not in joints and f"{side}_wrist" in joints:
                joints[f"{side}_hand"] = joints[f"{side}_wrist"]
        out.append(_build_named(joints, {}, s, tf_user_id(body), rotation))
    return out


@dataclass(frozen=True, eq=False)
class HandSelection:
    """One hand chosen for the gesture and the ROI, with the arm joints that go with it (optical frame)."""

    side: Side
    hand: np.ndarray
    elbow: np.ndarray | None
    shoulder: np.ndarray | None
    torso: np.ndarray | None


def _check_min_confidence(min_confidence: float) -> float:
    return _check_confidence(min_confidence, "min_confidence")


def hand_for_side(skeleton: Skeleton, side: str, min_confidence: float) -> HandSelection | None:
    """The ``side`` hand with its elbow, shoulder and torso, or None if that hand is missing or unconfident.

    Arm joints below ``min_confidence`` are None; the caller decides whether it needs them.
    """
    if side not in SIDES:
        raise ValueError(f"hand side must be 'left' or 'right', got {side!r}")
    m = _check_min_confidence(min_confidence)
    hand = skeleton.get(f"{side}_hand", m)
    if hand is None:
        return None
    return HandSelection(
        side=side,
        hand=hand,
        elbow=skeleton.get(f"{side}_elbow", m),
        shoulder=skeleton.get(f"{side}_shoulder", m),
        torso=skeleton.get("torso", m),
    )


def select_hand(skeleton: Skeleton, min_confidence: float) -> HandSelection | None:
    """The higher hand (smaller optical y) among the valid, confident hands; None when neither qualifies.

    The thesis' rule: the hand holding the object up is the one to learn from / recognise. On an exact tie the
    right hand wins (deterministic; most people hold objects in their right hand).
    """
    found = [hand_for_side(skeleton, side, min_confidence) for side in ("right", "left")]
    candidates = [h for h in found if h is not None]
    if not candidates:
        return None
    return min(candidates, key=lambda h: float(h.hand[1]))  # min keeps the first (right) on ties


MIN_JOINT_DEPTH = 0.1
"""Metres in front of the camera a tracked joint must be: no RGB-D camera sees (so no tracker can measure) a hand
closer to the lens, let alone behind it."""


def implausible_hand(
    hand: HandSelection,
    *,
    max_arm_length: float,
    max_reach: float,
    max_speed: float,
    previous: tuple[float, np.ndarray] | None = None,
    stamp: float | None = None,
    max_gap: float = 0.5,
) -> str | None:
    """Why ``hand`` cannot be a real hand (None when it can): behind or at the camera, farther than ``max_reach``
    from the torso or ``max_arm_length`` from its shoulder, or moved from ``previous`` = (stamp, position) faster
    than ``max_speed`` m/s (checked only when the samples are 0 < dt <= ``max_gap`` s apart: unstamped or
    repeated skeletons carry no timing, and after a long gap any position is possible)."""
    if hand.hand[2] < MIN_JOINT_DEPTH:
        return f"{hand.side} hand is {hand.hand[2]:.2f} m deep: at or behind the camera"
    if hand.torso is not None:
        if hand.torso[2] < MIN_JOINT_DEPTH:
            return f"torso is {hand.torso[2]:.2f} m deep: at or behind the camera"
        reach = float(np.linalg.norm(hand.hand - hand.torso))
        if reach > max_reach:
            return f"{hand.side} hand is {reach:.2f} m from the torso (a person reaches {max_reach:g} m at most)"
    if hand.shoulder is not None:
        arm = float(np.linalg.norm(hand.hand - hand.shoulder))
        if arm > max_arm_length:
            return f"{hand.side} arm is {arm:.2f} m long (a human arm is {max_arm_length:g} m at most)"
    if previous is not None and stamp is not None:
        dt = stamp - previous[0]
        if 0 < dt <= max_gap:
            speed = float(np.linalg.norm(hand.hand - previous[1])) / dt
            if speed > max_speed:
                return f"{hand.side} hand jumped at {speed:.1f} m/s (a hand moves {max_speed:g} m/s at most)"
    return None
