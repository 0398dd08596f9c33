"""Skeleton-tracker conventions converted into the canonical :class:`~ocular_skill.types.Skeleton`.

Canonical (see :mod:`ocular_skill.types`): joint names from :data:`~ocular_skill.types.JOINTS` meaning the
person's *own* left/right, xyz in metres in the camera OPTICAL frame (x right, y down, z forward, REP-103
``_optical`` suffix frames), confidences in [0, 1] (a joint without one counts as 1.0).

Every adapter is a proper rotation (or, for left-handed sources, a documented reflection plus a left/right
label swap) of the tracker's axes, so bone lengths are preserved. Joints a tracker reports at exactly (0, 0, 0)
are its "not tracked" sentinel (Kinect SDK v1, NITE) and are left out: a joint at the sensor's origin cannot be
real; so are joints with a NaN or infinite coordinate (a tracker's lost joint), the others of the body kept.
Adapters validate shapes, names and ranges and raise ``ValueError`` saying what was wrong.

The trackers' conventions and their sources are in :mod:`ocular_skill.perception.skeleton_formats`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ocular_skill.perception.skeleton_formats import (
    _K4ABT_INDEX,
    _KINECT_V1_INDEX,
    _ROS_BODY,
    _Y_UP_X_LEFT,
    _Y_UP_X_RIGHT,
    K4ABT_JOINTS,
    KINECT_V1_JOINTS,
    parse_tf_joint_frame,
    tf_user_id,
)
from ocular_skill.types import JOINTS, Skeleton
from ocular_skill.vocabulary import closest

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")

MAX_PLAUSIBLE_DEPTH = 100.0
"""Metres: no body tracker sees a person farther away (RGB-D cameras reach about 10 m). A median joint depth
beyond it is refused as implausible, not as a unit mistake, when it is too large even read as millimetres."""
MAX_JOINT_COORDINATE = 1e6
"""Metres: a joint coordinate beyond it is non-physical and left out like a NaN one (distances of such joints
would overflow into inf with a RuntimeWarning)."""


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
    """Rotate (N, 3) ``xyz`` into the optical frame, leaving out the untracked joints: (0, 0, 0) and those with a
    NaN, infinite or non-physical (> :data:`MAX_JOINT_COORDINATE`) coordinate (trackers mark a lost joint with
    NaN; left out before rotating, as inf x 0 would be NaN with a RuntimeWarning)."""
    a = np.asarray(xyz, dtype=float).reshape(-1, 3)
    physical = np.all(np.abs(a) <= MAX_JOINT_COORDINATE, axis=1)  # False for NaN too
    tracked = np.flatnonzero(physical & ~np.all(a == 0.0, axis=1)).tolist()
    rotated = a[tracked] @ rotation.T
    joints = {names[i]: rotated[k] for k, i in enumerate(tracked)}
    conf = {names[i]: float(confidence[i]) for i in tracked}
    return Skeleton(joints=joints, confidence=conf, stamp=stamp, user_id=int(user_id))


def _build_named(
    joints: Mapping[str, np.ndarray], confidence: Mapping[str, float], stamp: float, user_id: int, rotation: np.ndarray
) -> Skeleton:
    names = list(joints)
    xyz = np.array([joints[n] for n in names]).reshape(-1, 3)
    return _build(names, xyz, [confidence.get(n, 1.0) for n in names], stamp, user_id, rotation)




def median_joint_depth(joints: Mapping[str, np.ndarray]) -> float:
    """Median |z| of the finite, non-(0, 0, 0) joints (NaN when there is none): how far away a person is."""
    z = [abs(v[2]) for v in joints.values() if np.all(np.isfinite(v)) and not np.all(v == 0.0)]
    return _median(z) if z else float("nan")


def _median(values: Sequence[float] | np.ndarray) -> float:
    """The median; inf when the middle two of near-float-max values overflow their mean (no RuntimeWarning)."""
    with np.errstate(over="ignore"):
        return float(np.median(values))


def _implausible_depth(what: str, depth: float, unit: str = "") -> str:
    """Why a body ``depth`` away (in ``unit``; "" when the unit is unknown) cannot be a person: for positions far
    too large to be millimetres, which the millimetres hint would mislead about."""
    over = f"over {MAX_PLAUSIBLE_DEPTH:g} m" + ("" if unit else " even read as millimetres")
    return (f"{what}: positions are implausible: median joint depth {depth:.3g}{' ' + unit if unit else ''} is "
            f"{over} (a body tracker sees people up to about 10 m away)")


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
    rejected as ambiguous; beyond :data:`MAX_PLAUSIBLE_DEPTH` (in the given units, as millimetres for ``"auto"``) as
    implausible. Names are the canonical ones (``head``, ``left_hand``, ...); NITE confidences (0, 0.5,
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
    depth = median_joint_depth(parsed)
    if math.isfinite(depth) and depth * (1.0 if units == "m" else 0.001) > MAX_PLAUSIBLE_DEPTH:
        raise ValueError(_implausible_depth(what, depth, "" if units == "auto" else units))
    if units == "auto":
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
    """A Kinect SDK v1 skeleton ((20, 3) metres, :data:`.KINECT_V1_JOINTS` order, skeleton space) -> canonical.

    Optical = (-x, -y, z) (SDK x grows to the sensor's left, y up). Spine becomes ``torso``, ShoulderCenter
    ``neck``, Wrist* ``*_wrist``, Foot* ``*_foot``; HipCenter and the ankles have no canonical joint and are
    dropped. ``confidence``: 20 values in [0, 1] (e.g. :data:`.KINECT_V1_TRACKING_CONFIDENCE` indexed by the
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
    """An Azure Kinect body ((32, 3) metres, :data:`.K4ABT_JOINTS` order) -> canonical.

    ``frame="optical"``: positions as the Azure Kinect ROS driver publishes them (``depth_camera_link``, the
    depth camera's native x right / y down / z forward) or raw k4abt positions divided by 1000. ``"ros_body"``:
    positions already transformed into a REP-103 body frame of the camera (x forward, y left, z up, e.g.
    ``camera_base``). SPINE_NAVEL becomes ``torso``; the pelvis, clavicles, hand tips, thumbs, ankles, nose, eyes
    and ears have no canonical joint. ``confidence``: 32 values in [0, 1] (see :func:`.k4abt_confidence`), None
    when the source has none (the ROS markers carry none). Millimetre input is rejected (median |z| of the tracked
    joints > 20), and so is, as implausible, a median |z| too large even for millimetres (> :data:`MAX_PLAUSIBLE_DEPTH`
    in mm).
    """
    what = "K4ABT"
    s = _check_stamp(stamp, what)
    if frame not in ("optical", "ros_body"):
        raise ValueError(f"{what}: frame must be 'optical' or 'ros_body', got {frame!r}")
    p = _positions(positions, len(K4ABT_JOINTS), what)
    c = _array_confidence(confidence, len(K4ABT_JOINTS), what)
    depth_axis = 2 if frame == "optical" else 0
    finite = np.all(np.isfinite(p), axis=1) & ~np.all(p == 0.0, axis=1)
    depth = _median(np.abs(p[finite, depth_axis])) if finite.any() else 0.0
    if depth > MAX_PLAUSIBLE_DEPTH * 1000.0:
        raise ValueError(_implausible_depth(what, depth))
    if depth > 20.0:
        raise ValueError(
            f"{what}: positions look like millimetres (median depth {depth:.0f} > 20); pass metres (divide by 1000)")
    index, names = _K4ABT_INDEX
    return _build(names, p[index], c[index], s, int(body_id), np.eye(3) if frame == "optical" else _ROS_BODY)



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
    :func:`.parse_tf_joint_frame`). ``parent_convention``: ``"optical"`` when the common parent is an optical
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
