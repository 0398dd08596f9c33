"""The skeleton trackers' conventions: joint tables, axis changes and TF frame names of each tracker.

:mod:`ocular_skill.perception.skeleton` converts with these into the canonical :class:`~ocular_skill.types.Skeleton`.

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

import zlib
from collections.abc import Mapping, Sequence

import numpy as np

from ocular_skill.types import JOINTS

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


def _indices(names: Sequence[str], mapping: Mapping[str, str]) -> tuple[list[int], list[str]]:
    """Source indices that have a canonical joint, and those canonical names."""
    pairs = [(i, mapping[n]) for i, n in enumerate(names) if n in mapping]
    return [i for i, _ in pairs], [c for _, c in pairs]


_KINECT_V1_INDEX = _indices(KINECT_V1_JOINTS, _KINECT_V1_MAP)
_K4ABT_INDEX = _indices(K4ABT_JOINTS, K4ABT_MAP)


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

