"""The skill's shared vocabulary, defined once: gesture modes, cue names, descriptor sizes and the did-you-mean
helper of every error message that names a near miss.

Everything here is plain data (no numpy, OpenCV or ROS), so any layer may import it: the perception core, the
behaviours, the bag and message conversions, evaluation and the CLI. Event kinds have their own home,
:mod:`ocular_skill.events`.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Literal

# -- gestures ------------------------------------------------------------------------------------------------

GestureMode = Literal["learn", "recognise", "none"]
"""What a frame shows, or the debounced held gesture: arm stretched (learn), hand near the body (recognise), or
no usable gesture (none). Also the ground truth's gesture."""

ActiveGesture = Literal["learn", "recognise"]
"""A gesture that is actually made (a :data:`GestureMode` other than "none")."""

GESTURE_MODES: tuple[GestureMode, ...] = ("learn", "recognise", "none")
"""Every :data:`GestureMode`, in this order."""

# -- recognition cues ----------------------------------------------------------------------------------------

Cue = Literal["orb", "colour", "shape"]
"""A recognition cue: ORB keypoints (2D), colour histogram (2D) or PFH/FPFH shape histograms (3D)."""

CUES: tuple[Cue, ...] = ("orb", "colour", "shape")
"""Every :data:`Cue`, in the order rankings, votes and reports list them."""

# -- descriptor sizes ----------------------------------------------------------------------------------------

ORB_DESCRIPTOR_BYTES = 32
"""Bytes of one ORB descriptor (256 binary tests)."""

ShapeDescriptor = Literal["pfh", "fpfh"]
"""A 3D descriptor kind: PFH (own numpy implementation, PCL's definition) or FPFH (Open3D)."""

PFH_SPLIT = 5
"""Bins per angle feature in PFH (PCL's ``nr_split``)."""

PFH_BINS = PFH_SPLIT**3
"""Length of a PFH histogram (125): :data:`PFH_SPLIT` bins for each of its three angle features, jointly."""

FPFH_BINS = 33
"""Length of an FPFH histogram: 11 bins for each of its three angle features."""

SHAPE_DESCRIPTOR_BINS: dict[str, int] = {"pfh": PFH_BINS, "fpfh": FPFH_BINS}
"""Histogram length of each :data:`ShapeDescriptor` kind."""

# -- did you mean --------------------------------------------------------------------------------------------


def closest(word: str, options: Iterable[str]) -> str | None:
    """The option most like ``word`` (for did-you-mean hints), or None."""
    found = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return found[0] if found else None


def did_you_mean(word: str, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the option closest to ``word``, or an empty string when none is close."""
    near = closest(word, options)
    return f" (did you mean '{near}'?)" if near else ""
