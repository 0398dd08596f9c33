"""The gesture core: LEARN (arm stretched towards the camera) vs RECOGNISE (hand near the body), per frame.

Pure logic over canonical :class:`~ocular_skill.types.Skeleton` frames; the py_trees behaviour is a thin layer.

Rule (2014 thesis): the hand-torso distance >= 0.5 m means LEARN, else RECOGNISE. Changes over the thesis:

- Distance scaling. Thresholds are multiplied by ``clamp(torso_z / reference_distance, min_scale, max_scale)``,
  so they RISE with the user's distance from the camera. The distance is metric, so perspective does not shrink
  it; what grows with depth is the tracker's joint noise (Kinect-class depth error grows roughly with the square
  of the range, and far skeletons are fitted to fewer pixels), which makes single-frame excursions past a fixed
  0.5 m more likely far away. Close to the camera the opposite holds: a person at ~1 m cannot stretch fully
  towards the camera without the hand leaving its near range, so the threshold drops. Enter and leave scale
  together. ``reference_distance = 0`` disables scaling.
- ``rule = "distance_and_straight"`` additionally requires, to ENTER learn, a straight arm:
  ``|shoulder->hand| / (|shoulder->elbow| + |elbow->hand|) >= straightness`` (needs that arm's shoulder and
  elbow). Leaving is by distance only, so a slightly bent arm during a view does not end the gesture.
- Hysteresis: LEARN is entered at ``learn_enter`` and left only below ``learn_leave``.
- Debounce: a different gesture must be observed on ``debounce_frames`` consecutive frames (with data) before
  the state switches; the old system switched on one frame. ``debounce_frames`` counts frames, so it depends on
  the tracker rate (5 frames = 1/6 s at the Kinect's 30 Hz).
- Hand hold: the hand is chosen (the higher one, :func:`~ocular_skill.perception.skeleton.select_hand`) when a gesture
  is entered and kept while in it. While in RECOGNISE, entering LEARN is judged on the higher hand (the person may
  stretch the other arm); while in LEARN only the held hand counts.

No data: no skeleton, torso or needed hand/arm joint missing or below ``min_confidence``, or the held hand
invalid. Such a frame is reported at once as ``mode="none"`` with the reason (the caller fails that tick: there
is no hand to build an ROI around), but it is a gap, not a gesture: it neither counts towards nor resets a
pending switch, and the held gesture and hand survive it. Only ``debounce_frames`` consecutive gap frames drop
the held gesture (``held`` becomes "none", ``changed`` is True); after that a gesture is entered like at the
start, after ``debounce_frames`` consistent frames. So a single dropped frame never restarts a LEARN gesture.

Hand loss: when the skeleton and torso are there but the held hand is not (trackers lose the hand that holds an
object: the object hides it), the gap is measured in time, on the skeleton stamps: up to ``hand_loss_timeout``
seconds the gesture and the hand are held (the other, empty hand is never taken instead). After a longer loss
the gesture is dropped and may be entered on the other hand; when the lost hand comes back as the higher hand
for ``debounce_frames`` frames, it wins the gesture back (the hand that holds the object is the raised one).

Impossible joints are no evidence (:func:`~ocular_skill.perception.skeleton.implausible_hand`): a hand or torso
at or behind the camera, a hand farther than ``max_reach`` from the torso or ``max_arm_length`` from its
shoulder, or a hand that moved faster than ``max_hand_speed`` since its last plausible sample. Such a hand counts
as missing (for the held hand: a hand loss), so a tracker's glitch can neither start nor end a gesture.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ocular_skill.config import GestureConfig
from ocular_skill.perception.skeleton import MIN_JOINT_DEPTH, HandSelection, hand_for_side, implausible_hand
from ocular_skill.types import Skeleton
from ocular_skill.vocabulary import ActiveGesture
from ocular_skill.vocabulary import GestureMode as Mode


@dataclass(frozen=True)
class GestureState:
    """The classifier's answer for one frame.

    - ``mode``: "learn" / "recognise" (the held gesture, this frame had data) or "none" (no usable data now).
    - ``held``: the debounced gesture, which survives short gaps ("none" before one is entered or after a long
      gap); equal to ``mode`` whenever the frame had data.
    - ``side``: the held hand ("left" / "right") or None when no gesture is held.
    - ``distance``: hand-torso distance (m) of the hand judged this frame, None without data.
    - ``threshold``: the scaled LEARN enter threshold (m) this frame, None without a torso.
    - ``reason``: why "none", or what happened (pending switch, switch, holding).
    - ``changed``: ``held`` switched on this frame.
    """

    mode: Mode
    held: Mode
    side: Literal["left", "right"] | None
    distance: float | None
    threshold: float | None
    reason: str
    changed: bool


@dataclass(frozen=True)
class _Observation:
    """One frame with data: the gesture it shows, on which hand, and the numbers behind it."""

    mode: ActiveGesture
    side: Literal["left", "right"]
    distance: float
    threshold: float
    detail: str


class _Gap(Exception):
    """This frame has no usable data (the message says why); ``hand_loss``: only the held hand is missing."""

    def __init__(self, reason: str, distance: float | None = None, threshold: float | None = None, *,
                 hand_loss: bool = False):
        super().__init__(reason)
        self.reason, self.distance, self.threshold, self.hand_loss = reason, distance, threshold, hand_loss


def straightness(hand: HandSelection) -> float | None:
    """|shoulder->hand| / (|shoulder->elbow| + |elbow->hand|), 1 for a straight arm; None without the joints."""
    if hand.shoulder is None or hand.elbow is None:
        return None
    path = float(np.linalg.norm(hand.elbow - hand.shoulder) + np.linalg.norm(hand.hand - hand.elbow))
    if path <= 0.0:
        return None
    return float(np.linalg.norm(hand.hand - hand.shoulder)) / path


class GestureClassifier:
    """Per-frame LEARN / RECOGNISE classification with hysteresis, debouncing and hand hold (see module doc)."""

    def __init__(self, cfg: GestureConfig):
        self.cfg = cfg  # GestureConfig validates its own values
        self.reset()

    def reset(self) -> None:
        """Forget the held gesture, the held hand and any pending switch."""
        self._held: Mode = "none"
        self._side: Literal["left", "right"] | None = None
        self._pending: ActiveGesture | None = None
        self._pending_count = 0
        self._gap_count = 0
        self._lost_since: float | None = None  # skeleton stamp at which the held hand went missing
        self._reclaim: Literal["left", "right"] | None = None  # a hand lost too long, which may win back
        self._reclaim_count = 0
        self._accepted: dict[str, tuple[float, np.ndarray]] = {}  # last plausible (stamp, position) per hand
        self._hands: dict[str, tuple[HandSelection | None, str]] = {}  # this frame's judgement per hand

    # -- per frame ---------------------------------------------------------------------------------------

    def update(self, skeleton: Skeleton | None) -> GestureState:
        """Classify one frame (None: the tracker gave no skeleton)."""
        self._hands = {}  # this frame's _hand per side
        reclaimed = self._reclaim_hand(skeleton)
        try:
            obs = self._observe(skeleton)
        except _Gap as gap:
            return self._on_gap(gap, skeleton)
        self._gap_count = 0
        self._lost_since = None
        if reclaimed:
            obs = dataclasses.replace(obs, detail=f"{obs.detail}; the {obs.side} hand is back and holds the gesture")
        if obs.mode == self._held:
            self._pending, self._pending_count = None, 0
            return self._state(self._held, obs, f"{obs.detail}; holding {self._held}", changed=False)
        if obs.mode != self._pending:
            self._pending, self._pending_count = obs.mode, 0
        self._pending_count += 1
        if self._pending_count < self.cfg.debounce_frames:
            reason = f"{obs.detail}; {obs.mode} pending {self._pending_count}/{self.cfg.debounce_frames} frames"
            if self._held == "none":
                return GestureState("none", "none", None, obs.distance, obs.threshold, reason, changed=False)
            return self._state(self._held, obs, reason, changed=False)
        previous = self._held
        self._held, self._side = obs.mode, obs.side
        self._pending, self._pending_count = None, 0
        return self._state(self._held, obs, f"{obs.detail}; {previous} -> {obs.mode} ({obs.side} hand)", changed=True)

    def _state(self, mode: Mode, obs: _Observation, reason: str, *, changed: bool) -> GestureState:
        return GestureState(mode, self._held, self._side, obs.distance, obs.threshold, reason, changed)

    def _reclaim_hand(self, skeleton: Skeleton | None) -> bool:
        """Give the gesture back to a hand lost for too long once it is the higher hand again (True when it does)."""
        if self._reclaim is None or skeleton is None:
            return False
        if self._side == self._reclaim or self._held == "none":
            if self._side == self._reclaim:
                self._reclaim = None
            return False
        back = self._hand(skeleton, self._reclaim)[0]
        higher = self._higher(skeleton)
        if back is None or higher is None or higher.side != self._reclaim:
            self._reclaim_count = 0
            return False
        self._reclaim_count += 1
        if self._reclaim_count < self.cfg.debounce_frames:
            return False
        self._side, self._reclaim, self._reclaim_count = self._reclaim, None, 0
        self._pending, self._pending_count = None, 0
        return True

    def _on_gap(self, gap: _Gap, skeleton: Skeleton | None) -> GestureState:
        if gap.hand_loss and self._held != "none" and skeleton is not None:
            return self._on_hand_loss(gap, float(skeleton.stamp))
        self._gap_count += 1
        if self._held == "none":
            if self._gap_count >= self.cfg.debounce_frames:
                self._pending, self._pending_count = None, 0  # a long gap also forgets a half-seen gesture
            return GestureState("none", "none", None, gap.distance, gap.threshold, gap.reason, changed=False)
        if self._gap_count < self.cfg.debounce_frames:
            reason = f"{gap.reason} (gap {self._gap_count}/{self.cfg.debounce_frames}, still holding {self._held})"
            return GestureState("none", self._held, self._side, gap.distance, gap.threshold, reason, changed=False)
        previous = self._held
        self.reset()
        reason = f"{gap.reason} ({self.cfg.debounce_frames} frames without data: {previous} -> none)"
        return GestureState("none", "none", None, gap.distance, gap.threshold, reason, changed=True)

    def _on_hand_loss(self, gap: _Gap, stamp: float) -> GestureState:
        """The held hand is missing (or impossible) on a frame that has the person: bridged for a time."""
        if self._lost_since is None:
            self._lost_since = stamp
        lost_for = stamp - self._lost_since
        timeout = self.cfg.hand_loss_timeout
        if lost_for < timeout:
            reason = f"{gap.reason} (lost {lost_for:.2f} of {timeout:g} s, still holding {self._held})"
            return GestureState("none", self._held, self._side, gap.distance, gap.threshold, reason, changed=False)
        previous, side = self._held, self._side
        self.reset()
        self._reclaim = side
        reason = f"{gap.reason} (lost for {lost_for:.2f} s >= hand_loss_timeout {timeout:g} s: {previous} -> none)"
        return GestureState("none", "none", None, gap.distance, gap.threshold, reason, changed=True)

    def _hand(self, skeleton: Skeleton, side: str) -> tuple[HandSelection | None, str]:
        """The ``side`` hand if it is there, confident and physically possible; else None and why not.

        Judged once per frame and side (a frame asks up to three times): asked again, the same frame's sample
        would be its own previous one (no speed to check), so the answer is the first one."""
        known = self._hands.get(side)
        if known is None:
            known = self._hands[side] = self._judge_hand(skeleton, side)
        return known

    def _judge_hand(self, skeleton: Skeleton, side: str) -> tuple[HandSelection | None, str]:
        cfg = self.cfg
        hand = hand_for_side(skeleton, side, cfg.min_confidence)
        if hand is None:
            return None, f"{side} hand missing or below confidence {cfg.min_confidence}"
        stamp = float(skeleton.stamp)
        problem = implausible_hand(hand, max_arm_length=cfg.max_arm_length, max_reach=cfg.max_reach,
                                   max_speed=cfg.max_hand_speed, previous=self._accepted.get(side), stamp=stamp)
        if problem is not None:
            return None, f"{side} hand impossible: {problem}"
        self._accepted[side] = (stamp, hand.hand)
        return hand, ""

    def _higher(self, skeleton: Skeleton) -> HandSelection | None:
        """The higher (smaller optical y) of the usable hands, right on a tie (as ``select_hand``), or None."""
        hands = [h for h in (self._hand(skeleton, side)[0] for side in ("right", "left")) if h is not None]
        return min(hands, key=lambda h: float(h.hand[1])) if hands else None

    # -- what this frame shows -----------------------------------------------------------------------------

    def _observe(self, skeleton: Skeleton | None) -> _Observation:
        cfg = self.cfg
        if skeleton is None:
            raise _Gap("no skeleton")
        torso = skeleton.get("torso", cfg.min_confidence)
        if torso is None:
            raise _Gap(f"torso missing or below confidence {cfg.min_confidence}")
        if torso[2] < MIN_JOINT_DEPTH:
            raise _Gap(f"torso impossible: {torso[2]:.2f} m deep, at or behind the camera")
        scale = self._scale(float(torso[2]))
        enter, leave = cfg.learn_enter * scale, cfg.learn_leave * scale
        if self._held != "none" and self._side is None:
            raise RuntimeError(f"gesture classifier: '{self._held}' is held without a held hand (inconsistent state)")
        if self._held == "learn" and self._side is not None:
            hand, why = self._hand(skeleton, self._side)
            if hand is None:
                raise _Gap(f"held {why}", None, enter, hand_loss=True)
            d = _distance(hand, torso)
            if d >= leave:
                return _Observation("learn", hand.side, d, enter, f"{hand.side} hand {d:.2f} m >= leave {leave:.2f}")
            return _Observation("recognise", hand.side, d, enter, f"{hand.side} hand {d:.2f} m < leave {leave:.2f}")
        higher = self._higher(skeleton)
        if self._held == "recognise" and self._side is not None:
            held, why = self._hand(skeleton, self._side)
            if held is None:
                raise _Gap(f"held {why}", None, enter, hand_loss=True)
            if higher is not None and higher.side != held.side:
                learn = self._learn_evidence(higher, torso, enter, unknown_is_gap=False)
                if learn is not None:
                    return learn
            learn = self._learn_evidence(held, torso, enter)
            if learn is not None:
                return learn
            d = _distance(held, torso)
            return _Observation("recognise", held.side, d, enter, f"{held.side} hand {d:.2f} m < enter {enter:.2f}")
        if higher is None:
            problems = [why for why in (self._hand(skeleton, side)[1] for side in ("right", "left"))
                        if "impossible" in why]
            raise _Gap("; ".join(problems) or f"no hand at confidence {cfg.min_confidence}", None, enter)
        learn = self._learn_evidence(higher, torso, enter)
        if learn is not None:
            return learn
        d = _distance(higher, torso)
        return _Observation("recognise", higher.side, d, enter, f"{higher.side} hand {d:.2f} m < enter {enter:.2f}")

    def _learn_evidence(
        self, hand: HandSelection, torso: np.ndarray, enter: float, *, unknown_is_gap: bool = True
    ) -> _Observation | None:
        """A LEARN observation if this hand is far enough (and straight enough, by rule), else None.

        A far hand whose straightness cannot be judged makes the frame a gap, unless ``unknown_is_gap`` is off
        (the other, non-held hand: then the held hand decides).
        """
        d = _distance(hand, torso)
        if d < enter:
            return None
        detail = f"{hand.side} hand {d:.2f} m >= enter {enter:.2f}"
        if self.cfg.rule == "distance_and_straight":
            s = straightness(hand)
            if s is None:
                if not unknown_is_gap:
                    return None
                raise _Gap(f"{hand.side} shoulder/elbow missing or unconfident: arm straightness unknown", d, enter)
            if s < self.cfg.straightness:
                return None
            detail += f", arm straightness {s:.2f}"
        return _Observation("learn", hand.side, d, enter, detail)

    def _scale(self, torso_depth: float) -> float:
        cfg = self.cfg
        if cfg.reference_distance <= 0:
            return 1.0
        return min(max(torso_depth / cfg.reference_distance, cfg.min_scale), cfg.max_scale)


def _distance(hand: HandSelection, torso: np.ndarray) -> float:
    return float(np.linalg.norm(hand.hand - torso))
