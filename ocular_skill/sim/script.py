"""The script of the synthetic session: what the person does when, the ground truth, the motion of the body
and the object in the hand, and what the skeleton tracker reports. No pixels: :mod:`ocular_skill.sim.session`
renders it.

Timeline (defaults: 3 objects, 5 views; :attr:`SessionScript.intervals` lists it, contiguous from 0 to
``duration``)
1. 1.0 s untracked, arm down: Truth(None, "none").
2. Per object, in ``object_names`` order: bring it up (0.6 s, "none"), 1.0 s near the body ("recognise",
   not learned yet), stretch (0.8 s, "none"), hold stretched ``views * view_interval + 2`` s ("learn"), back
   (0.8 s, "none"), 1.5 s near the body ("recognise"), lower (0.6 s, "none"), 0.4 s hand down empty.
3. Each object again, in a different order and from a different starting rotation: up, 3.5 s near the body
   ("recognise"), down, 0.4 s empty.
4. Empty hand near the body, 3.5 s: Truth(None, "recognise").
5. :data:`~ocular_skill.sim.objects.UNKNOWN_OBJECT` ("unknown_object", a mug never in ``object_names``) near
   the body, 3.5 s: Truth("unknown_object", "recognise"); a correct system answers
   :data:`~ocular_skill.types.UNKNOWN`.
6. Arm down, 1.0 s: "none".

Motion: the body sways slightly; the holding arm follows smooth (minimum jerk) transitions between the poses
of :data:`~ocular_skill.sim.body.POSES`; a held object turns about the vertical axis (40 deg/s while
learning, 20 deg/s otherwise) and is swapped while the hand is down at the side.

Skeleton (30 Hz or ``fps``): the canonical :data:`~ocular_skill.types.JOINTS` with ~3 mm white jitter and,
every ~4 s on average, a single-frame glitch of 12-30 cm on the holding hand (confidence stays 1, as real
trackers are confidently wrong). Knees have confidence 0.5, the out-of-view feet 0. The first second is
untracked (skeleton None), as a tracker needs time to lock on.

Truth semantics: ``gesture`` is the gesture the person *holds* ("learn" stretched, "recognise" near the body);
the arm moving between poses and the hand hanging at the side are "none" (score no gesture there). ``object``
is what is in the hand (None = empty). Before an object's learn interval ends a correct recogniser can only
say unknown: :meth:`SessionScript.learned_by` tells which objects are learned by a time.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from ocular_skill.session import GestureTruth, Truth
from ocular_skill.sim.body import POSES, ref_joints, two_link
from ocular_skill.sim.objects import OBJECT_CATALOGUE, UNKNOWN_OBJECT, object_centre
from ocular_skill.types import JOINTS, Skeleton

# --- timeline (seconds) and motion -------------------------------------------------------------------------
UNTRACKED = 1.0  # skeleton None at the start
SWAP = 0.6  # hand between down at the side and near the body
DOWN = 0.4  # hand down, empty, while objects are swapped
TRANSITION = 0.8  # near the body <-> stretched
IDLE_BEFORE_LEARN = 1.0  # near the body before stretching
AFTER_LEARN = 1.5  # near the body after learning
RECOGNISE = 3.5  # each later recognise stretch (objects, empty hand, unknown object)
LEARN_MARGIN = 2.0  # learn hold = views * view_interval + this
END = 1.0
YAW_RATE_LEARN = np.radians(40.0)
YAW_RATE = np.radians(20.0)
GLITCH_PERIOD = 4.0  # mean seconds between hand glitches
JITTER = 0.003  # metres, per-joint white noise


class Interval(NamedTuple):
    """One stretch of the script: [start, end) seconds, the gesture held and the object in the hand."""

    start: float
    end: float
    gesture: GestureTruth
    object: str | None


def _min_jerk(a: float) -> float:
    a = min(max(a, 0.0), 1.0)
    return a * a * a * (10 - 15 * a + 6 * a * a)


@dataclass(frozen=True)
class _Segment:
    start: float
    end: float
    gesture: GestureTruth
    object: str | None
    pose_from: str
    pose_to: str
    yaw0: float
    yaw_rate: float
    tracked: bool = True


@dataclass
class _State:
    joints: dict[str, np.ndarray]
    segment: _Segment
    yaw: float
    object_centre: np.ndarray | None
    sway: np.ndarray  # torso offset from TORSO_REF (the session's person_offset included)


_CONFIDENCE = {name: 1.0 for name in JOINTS} | {"left_knee": 0.5, "right_knee": 0.5}
_CONFIDENCE |= {"left_foot": 0.0, "right_foot": 0.0}  # out of view


class SessionScript:
    """A session's script: timeline, truth, motion and tracker output, all cheap (see the module docstring).

    :class:`~ocular_skill.sim.session.SyntheticSession` (what
    :func:`~ocular_skill.sim.session.generate_session` returns) adds the rendered frames.
    """

    def __init__(
        self,
        objects: int,
        views: int,
        seed: int,
        fps: float,
        view_interval: float,
        hand: Literal["right", "left"],
        person_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        if not 1 <= objects <= len(OBJECT_CATALOGUE):
            raise ValueError(f"generate_session: objects must be 1..{len(OBJECT_CATALOGUE)}, got {objects}")
        if views < 1:
            raise ValueError(f"generate_session: views must be >= 1, got {views}")
        if not fps > 0:
            raise ValueError(f"generate_session: fps must be > 0, got {fps}")
        if not view_interval > 0:
            raise ValueError(f"generate_session: view_interval must be > 0, got {view_interval}")
        if hand not in ("right", "left"):
            raise ValueError(f"generate_session: hand must be 'right' or 'left', got {hand!r}")
        self.seed, self.fps, self.views, self.view_interval = int(seed), float(fps), int(views), float(view_interval)
        self.hand = hand
        self.person_offset = np.asarray(person_offset, dtype=float).reshape(3)
        if not np.all(np.isfinite(self.person_offset)):
            raise ValueError(f"generate_session: person_offset must be 3 finite metres, got {person_offset!r}")
        self.object_names: tuple[str, ...] = OBJECT_CATALOGUE[:objects]
        self.unknown_object = UNKNOWN_OBJECT
        rng = np.random.default_rng([self.seed, 1])
        self._sway_phase = rng.uniform(0, 2 * np.pi, 8)
        self._segments = self._build_timeline(rng)
        self._intervals: tuple[Interval, ...] | None = None
        self._starts = [s.start for s in self._segments]
        self.duration: float = self._segments[-1].end
        self.n_frames: int = int(np.floor(self.duration * self.fps + 1e-9))
        self._side = 1.0 if hand == "left" else -1.0
        self._glitches = self._pick_glitches(rng)

    # --- timeline ---
    def _build_timeline(self, rng: np.random.Generator) -> list[_Segment]:
        segs: list[_Segment] = []
        yaw = 0.0

        def add(dur, gesture, obj, pose_from, pose_to, rate=YAW_RATE, tracked=True):
            nonlocal yaw
            start = segs[-1].end if segs else 0.0
            segs.append(_Segment(start, start + dur, gesture, obj, pose_from, pose_to, yaw, rate, tracked))
            yaw += rate * dur

        def show(obj, hold, gesture_hold, start_yaw, direction, learn=False):
            nonlocal yaw
            yaw = start_yaw
            add(SWAP, "none", obj, "low", "near", direction * YAW_RATE)
            if learn:
                add(IDLE_BEFORE_LEARN, "recognise", obj, "near", "near", direction * YAW_RATE)
                add(TRANSITION, "none", obj, "near", "far", direction * YAW_RATE)
                hold_learn = self.views * self.view_interval + LEARN_MARGIN
                add(hold_learn, "learn", obj, "far", "far", direction * YAW_RATE_LEARN)
                add(TRANSITION, "none", obj, "far", "near", direction * YAW_RATE)
            add(hold, gesture_hold, obj, "near", "near", direction * YAW_RATE)
            add(SWAP, "none", obj, "near", "low", direction * YAW_RATE)
            add(DOWN, "none", None, "low", "low")

        add(UNTRACKED, "none", None, "low", "low", tracked=False)
        start_yaws = {}
        for name in self.object_names:
            start_yaws[name] = rng.uniform(0, 2 * np.pi)
            show(name, AFTER_LEARN, "recognise", start_yaws[name], rng.choice([-1.0, 1.0]), learn=True)
        order = list(self.object_names)
        if len(order) > 1:
            while order == list(self.object_names):
                order = [order[i] for i in rng.permutation(len(order))]
        for name in order:
            turned = start_yaws[name] + rng.uniform(0.5, 1.5) * np.pi  # a different starting rotation
            show(name, RECOGNISE, "recognise", turned, rng.choice([-1.0, 1.0]))
        show(None, RECOGNISE, "recognise", 0.0, 1.0)
        show(UNKNOWN_OBJECT, RECOGNISE, "recognise", rng.uniform(0, 2 * np.pi), 1.0)
        segs.pop()  # the final empty "down" is replaced by the closing stretch
        add(END, "none", None, "low", "low")
        return segs

    @property
    def intervals(self) -> list[Interval]:
        """The timeline as contiguous (start, end, gesture, object) stretches, equal neighbours merged."""
        if self._intervals is None:
            out: list[Interval] = []
            for s in self._segments:
                if out and out[-1].gesture == s.gesture and out[-1].object == s.object:
                    out[-1] = out[-1]._replace(end=s.end)
                else:
                    out.append(Interval(s.start, s.end, s.gesture, s.object))
            self._intervals = tuple(out)
        return list(self._intervals)

    def _segment(self, t: float) -> _Segment:
        i = bisect.bisect_right(self._starts, t) - 1
        return self._segments[min(max(i, 0), len(self._segments) - 1)]

    def learned_by(self, t: float) -> tuple[str, ...]:
        """Objects whose learn interval has ended by time ``t`` (what a correct recogniser can name then)."""
        return tuple(iv.object for iv in self.intervals if iv.gesture == "learn" and iv.end <= t and iv.object)

    def time(self, index: int) -> float:
        """Stamp of frame ``index`` (seconds from the session start)."""
        return index / self.fps

    def truth(self, index: int) -> Truth:
        """Ground truth of frame ``index``."""
        s = self._segment(self.time(self._check(index)))
        return Truth(s.object, s.gesture) if s.tracked else Truth(None, "none")

    def _check(self, index: int) -> int:
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame index {index} outside 0..{self.n_frames - 1}")
        return int(index)

    # --- motion ---
    def _state(self, t: float) -> _State:
        seg = self._segment(t)
        ph = self._sway_phase
        side = self._side
        offset = np.array(
            [
                0.015 * np.sin(2 * np.pi * 0.21 * t + ph[0]),
                0.004 * np.sin(2 * np.pi * 0.37 * t + ph[1]),
                0.012 * np.sin(2 * np.pi * 0.13 * t + ph[2]),
            ]
        ) + self.person_offset
        j = {name: xyz + offset for name, xyz in ref_joints(self.hand).items()}
        j["head"] = j["head"] + np.array([0.006 * np.sin(2 * np.pi * 0.29 * t + ph[3]), 0.0, 0.0])
        s = _min_jerk((t - seg.start) / max(seg.end - seg.start, 1e-9))
        (h0, p0), (h1, p1) = POSES[seg.pose_from], POSES[seg.pose_to]
        mirror = np.array([side, 1.0, 1.0])
        target = (np.asarray(h0) * (1 - s) + np.asarray(h1) * s) * mirror
        drift = 0.008 * np.sin(2 * np.pi * np.array([0.31, 0.23, 0.17]) * t + ph[4:7])
        pole = (np.asarray(p0) * (1 - s) + np.asarray(p1) * s) * mirror
        name = self.hand
        elbow, wrist, hand = two_link(j[f"{name}_shoulder"], j["torso"] + target + drift, pole)
        j[f"{name}_elbow"], j[f"{name}_wrist"], j[f"{name}_hand"] = elbow, wrist, hand
        yaw = seg.yaw0 + seg.yaw_rate * (t - seg.start)
        centre = None if seg.object is None else object_centre(seg.object, hand)
        return _State(j, seg, yaw, centre, offset)

    def object_pose(self, index: int) -> tuple[np.ndarray, float] | None:
        """Centre (camera frame, metres) and yaw (radians about the camera y axis) of the held object in frame
        ``index``, None when the hand is empty: ground truth for ROI and view-coverage evaluations."""
        state = self._state(self.time(self._check(index)))
        return None if state.object_centre is None else (state.object_centre, float(state.yaw))

    @property
    def holding_hand(self) -> str:
        """Joint name of the hand that holds the objects ("right_hand" by default)."""
        return f"{self.hand}_hand"

    def true_joints(self, index: int) -> dict[str, np.ndarray]:
        """Noise-free joint positions of frame ``index`` (what the body is rendered from)."""
        return self._state(self.time(self._check(index))).joints

    def _pick_glitches(self, rng: np.random.Generator) -> dict[int, np.ndarray]:
        first = int(np.ceil(UNTRACKED * self.fps))
        candidates = np.arange(first + 1, self.n_frames - 1)
        n = max(1, round(len(candidates) / (GLITCH_PERIOD * self.fps)))
        picked: list[int] = []
        for i in sorted(rng.choice(candidates, size=min(3 * n, len(candidates)), replace=False).tolist()):
            if len(picked) < n and (not picked or i - picked[-1] >= 10):
                picked.append(i)
        out = {}
        for i in picked:
            d = rng.normal(size=3)
            out[i] = d / np.linalg.norm(d) * rng.uniform(0.12, 0.30)
        return out

    @property
    def glitch_frames(self) -> tuple[int, ...]:
        """Frames whose holding-hand joint is a single-frame tracker glitch."""
        return tuple(sorted(self._glitches))

    def skeleton(self, index: int) -> Skeleton | None:
        """The tracker's output for frame ``index``: jittered joints, glitches, confidences; None untracked."""
        t = self.time(self._check(index))
        return self._skeleton(index, t, self._state(t))

    def _skeleton(self, index: int, t: float, state: _State) -> Skeleton | None:
        if not state.segment.tracked:
            return None
        rng = np.random.default_rng([self.seed, 3, index])
        jitter = rng.normal(0.0, JITTER, (len(JOINTS), 3))
        joints = {name: state.joints[name] + jitter[i] for i, name in enumerate(JOINTS)}
        if index in self._glitches:
            joints[self.holding_hand] = joints[self.holding_hand] + self._glitches[index]
        return Skeleton(joints, dict(_CONFIDENCE), stamp=t, user_id=1)

    def __len__(self) -> int:
        return self.n_frames
