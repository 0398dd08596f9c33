"""What a recorded or synthetic session is made of (frames, skeletons, ground truth), independent of the bag
format: the bottom layer, so the bag reader, the simulator and the replay driver share it."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from ocular_skill.config import OcularConfig
from ocular_skill.types import RGBDFrame, Skeleton
from ocular_skill.vocabulary import GestureMode as GestureTruth  # re-exported: the ground truth's gesture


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


def as_session_frames(items: Iterable[Any]) -> Iterator[SessionFrame]:
    """Any sequence of frames as :class:`SessionFrame` s: a SessionFrame as it is, ``(frame, skeleton)`` or
    ``(frame, skeleton, truth)`` tuples, or a bare :class:`RGBDFrame` (nobody tracked). Lazy, like the input."""
    for i, item in enumerate(items):
        if isinstance(item, SessionFrame):
            yield item
        elif isinstance(item, RGBDFrame):
            yield SessionFrame(item, None)
        elif isinstance(item, tuple) and len(item) in (2, 3) and isinstance(item[0], RGBDFrame):
            skeleton, truth = item[1], item[2] if len(item) == 3 else None
            if skeleton is not None and not isinstance(skeleton, Skeleton):
                raise TypeError(f"frame {i}: the skeleton must be a Skeleton or None, got {type(skeleton).__name__}")
            if truth is not None and not isinstance(truth, Truth):
                raise TypeError(f"frame {i}: the truth must be a Truth or None, got {type(truth).__name__}")
            yield SessionFrame(item[0], skeleton, truth)
        else:
            raise TypeError(f"frame {i}: expected a SessionFrame, an RGBDFrame or a (frame, skeleton[, truth]) "
                            f"tuple, got {type(item).__name__}")


def learning_matched(config: OcularConfig, views: int, view_interval: float | None = None) -> OcularConfig:
    """``config`` learning exactly ``views`` views (``view_interval`` apart, when given): a synthetic session's
    learn stretches are made long enough for that many, so a replay of it learns what it was scripted with."""
    learning = dataclasses.replace(config.learning, views=views)
    if view_interval is not None:
        learning = dataclasses.replace(learning, view_interval=view_interval)
    return dataclasses.replace(config, learning=learning)
