"""The whole skill as one py_trees subtree, built in Python (``trees/ocular.yaml`` is the same tree in YAML).

::

    Sequence "Ocular"                                   (memory: false)
        FailureIsSuccess "Perceive"
            Sequence "Perception"                       (memory: false)
                FrameIntake  Gesture  Roi3D  Roi2D  Descriptors2D  Descriptors3D
        Selector "Act"                                  (memory: false)
            LearningCycle
            Sequence "Recognition"                      (memory: false)
                Recognise  Vote  PublishResult

Why perception sits under ``FailureIsSuccess`` rather than gating the tree: a py_trees Sequence without memory
stops (``terminate(INVALID)``) every later child the moment an earlier one fails, and a stopped
``LearningCycle`` aborts. With the intake or the gesture as gates, a camera stall of half a second or a
tracking loss of a sixth of a second would throw away a five-second learning cycle, which has its own timeout
for that. So a failed perception step only leaves its outputs empty (a behaviour that fails writes None), the
cycle keeps running and recognition simply has nothing to rank until perception recovers. The steps after a
failed one do not tick, so their keys keep the last frame's values: every consumer (the learning cycle,
recognition, ``Roi2D``, the ROS node's publishers) compares their ``stamp`` with ``frame``'s, and a host's
behaviour reading them must too.

The blackboard lives under ``namespace`` (default ``/ocular``), so a larger tree can hold this subtree (or
several, with different namespaces) next to its own behaviours; the keys are listed in
:data:`BLACKBOARD_KEYS`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from py_trees.behaviour import Behaviour

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.behaviours.descriptors import Descriptors2D, Descriptors3D
from ocular_skill.behaviours.gesture import Gesture
from ocular_skill.behaviours.intake import FrameIntake
from ocular_skill.behaviours.learning import LearningCycle
from ocular_skill.behaviours.publish import PublishResult
from ocular_skill.behaviours.recognition import Recognise
from ocular_skill.behaviours.roi import Roi2D, Roi3D
from ocular_skill.behaviours.vote import Vote
from ocular_skill.clock import Clock, MonotonicClock
from ocular_skill.config import OcularConfig
from ocular_skill.tree.composites import Selector, Sequence
from ocular_skill.tree.decorators import FailureIsSuccess

BLACKBOARD_KEYS = {
    "frame": "RGBDFrame of this tick (None when the intake failed)",
    "skeleton": "Skeleton of this tick or None",
    "skeleton_choice": "sources.SkeletonChoice: where the skeleton came from (tracker, depth, none) and why",
    "gesture": "GestureState: mode, held gesture, side, reason",
    "hand": "HandSelection of the held hand, None when this frame has none",
    "roi_3d": "Roi without crop: the box points (None after Roi3D failed; compare its stamp with frame's)",
    "roi_2d": "Roi with crop and mask (None after Roi2D failed; compare its stamp with frame's)",
    "features_2d": "perception.Features2D: colour of this frame, ORB of it or (interleaving) of the one before or none",
    "features_3d": "perception.Features3D (PFH/FPFH), possibly of an older frame (rate-limited)",
    "pending_label": "name for the next learned object (set by the CLI / a ROS topic; cleared when used)",
    "learning": "learning.LearningProgress: name, captured, total, state, started, next_due",
    "prediction_orb": "Ranking with stamp: the ORB cue's answer for a frame",
    "prediction_colour": "Ranking with stamp: the colour cue's answer for a frame",
    "prediction_shape": "Ranking with stamp: the 3D cue's answer for a frame",
    "texture": "object -> mean ORB keypoints per stored view (adaptive vote weights)",
    "calibration": "perception.calibration.Calibration: vote weights and per-object thresholds from held-out views",
    "session_start": "clock time the current recognition session started",
    "decision": "vote.Decision over the last frames",
    "result": "PublishedResult: the last published answer",
}
"""Every blackboard key the skill uses (relative to its namespace), with what it holds."""


def build_subtree(context: OcularContext) -> Behaviour:
    """The skill's tree (see the module doc) for an existing context; the root keeps it as ``ocular_context``."""
    perception = Sequence(
        name="Perception",
        memory=False,
        children=[
            FrameIntake(context=context),
            Gesture(context=context),
            Roi3D(context=context),
            Roi2D(context=context),
            Descriptors2D(context=context),
            Descriptors3D(context=context),
        ],
    )
    recognition = Sequence(
        name="Recognition",
        memory=False,
        children=[Recognise(context=context), Vote(context=context), PublishResult(context=context)],
    )
    root = Sequence(
        name="Ocular",
        memory=False,
        children=[
            FailureIsSuccess(name="Perceive", child=perception),
            Selector(
                name="Act", memory=False, children=[LearningCycle(context=context), recognition]
            ),
        ],
    )
    root.ocular_context = context  # type: ignore[attr-defined]  # for callers that need events or the store
    return root


def create_subtree(
    config: OcularConfig | None = None,
    store: Any = None,
    clock: Clock | None = None,
    source: Any = None,
    publish: Callable[[Any], None] | None = None,
    namespace: str = "/ocular",
) -> Behaviour:
    """Build the whole skill: learn objects shown with a stretched arm, recognise them held near the body.

    ``config`` defaults to :class:`~ocular_skill.config.OcularConfig`, ``clock`` to a monotonic clock;
    ``store`` (an :class:`~ocular_skill.store.ObjectStore`) is created from ``config.store.directory`` in
    ``setup()`` when None; ``source`` is anything with ``latest() -> (RGBDFrame | None, Skeleton | None)``;
    ``publish`` is called with each published :class:`~ocular_skill.perception.vote.Decision`. Set the whole tree up
    before ticking it: ``py_trees.trees.setup(root)`` (or ``root.setup_with_descendants()``, or
    ``BehaviourTree.setup()`` of the tree holding it); ``root.setup()`` alone sets up no child, since py_trees
    composites do not recurse. ``root.ocular_context`` is the shared
    :class:`~ocular_skill.behaviours.base.OcularContext` (events, store).
    """
    if not isinstance(namespace, str) or not namespace.startswith("/"):
        raise ValueError(f"create_subtree: namespace must be an absolute blackboard namespace like '/ocular', "
                         f"got {namespace!r}")
    context = OcularContext(
        config=config if config is not None else OcularConfig(),
        clock=clock if clock is not None else MonotonicClock(),
        store=store,
        source=source,
        publish=publish,
        namespace=namespace,
    )
    return build_subtree(context)
