"""Gesture: LEARN (arm stretched) or RECOGNISE (hand near the body) and the hand to look at, per frame."""

from __future__ import annotations

from py_trees.common import Status

from ocular_skill.behaviours.base import BehaviourFailure, OcularBehaviour
from ocular_skill.perception.gesture import GestureClassifier, GestureState
from ocular_skill.perception.skeleton import hand_for_side
from ocular_skill.tree.registry import register
from ocular_skill.types import Skeleton


@register("Gesture")
class Gesture(OcularBehaviour):
    """Classify the skeleton with :class:`~ocular_skill.perception.gesture.GestureClassifier` (``config.gesture``).

    SUCCESS while a gesture is held (learn or recognise), also through a short tracking gap the classifier
    bridges (then ``hand`` is None for that frame); FAILURE with the classifier's reason when none is held (no
    skeleton, joints below confidence, a switch still being debounced from "none"). The hand is the one the
    classifier holds for the gesture's duration, taken at ``config.roi.min_hand_confidence``.

    Blackboard:
        * ``skeleton`` [r]: :class:`~ocular_skill.types.Skeleton` or None
        * ``gesture`` [w]: :class:`~ocular_skill.perception.gesture.GestureState` of this frame
        * ``hand`` [w]: :class:`~ocular_skill.perception.skeleton.HandSelection` of the held side, None when this frame
          has no usable hand

    Parameters: none (the thresholds are ``config.gesture``).
    """

    KEYS = {"skeleton": "r", "gesture": "w", "hand": "w"}
    CLEARED_ON_FAILURE = ("hand",)

    def reset(self) -> None:
        self.classifier = GestureClassifier(self.context.config.gesture)

    def step(self) -> Status:
        try:
            skeleton = self.read_as("skeleton", Skeleton)
        except BehaviourFailure:
            self.write("gesture", self.classifier.update(None))  # counts as a frame without data
            raise
        state: GestureState = self.classifier.update(skeleton)
        self.write("gesture", state)
        if state.held == "none":
            return self.fail(state.reason)
        hand = None
        if state.mode != "none" and skeleton is not None and state.side is not None:
            hand = hand_for_side(skeleton, state.side, self.context.config.roi.min_hand_confidence)
        self.write("hand", hand)
        return self.succeed("{}: {}", state.held, state.reason)
