"""What a recorded or synthetic session is made of, independent of the bag format."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ocular_skill.types import RGBDFrame, Skeleton

GestureTruth = Literal["learn", "recognise", "none"]


@dataclass(frozen=True)
class Truth:
    """Ground truth of one frame: the object in the hand (None when the hand is empty) and the gesture."""

    object: str | None
    gesture: GestureTruth


@dataclass
class SessionFrame:
    """One replayed step: an RGB-D frame, the tracked person (None when nobody is tracked), and ground truth
    when the session carries it."""

    frame: RGBDFrame
    skeleton: Skeleton | None
    truth: Truth | None = None
