"""Descriptors of the ROI: ORB keypoints + colour histogram of the crop (2D), PFH/FPFH of the cloud (3D).

Both compute only what the rest of the tree will use this tick (issue 12: the budget is 33 ms per tick on one
core): while a gesture is held, recognition uses every frame's descriptors, a learning cycle only those of the
frames it captures. So with the held gesture LEARN, 2D descriptors are computed only on ticks where a view can be
captured (a cycle capturing with a view due, or a cycle starting), and 3D descriptors never: the
:class:`~ocular_skill.behaviours.learning.LearningCycle` computes them for the frame it captures (it does when
``features_3d`` is not of that frame). Without a ``gesture`` on the blackboard (a tree without
:class:`~ocular_skill.behaviours.gesture.Gesture`) they compute every tick, as before.

Interleaving (``config.shape.interleave``, on by default): while recognising, the ORB features are computed on
the tick the rate-limited 3D descriptors are (``shape_due``, written by :class:`Descriptors3D`), of the same
frame, and handed over on the next tick, where recognition matches both (with the 3D hand-over below); colour
still comes from every frame. A tick that neither computes 3D descriptors nor hands them over computes ORB and
matches it at once (3D below half the tick rate; no :class:`Descriptors3D` ticking after this one: ORB every
tick, as without interleaving). At 30 Hz with 3D at 15 Hz the ticks alternate between ORB extraction +
FPFH (~7 ms) and ORB matching + 3D matching (~8.5 ms) instead of every tick carrying the whole 2D work and half
the 3D work (~11 ms); ORB gives 15 predictions a second, colour 30, 3D 15. Measured with ``ocular bench speed
--objects 10 --timer cpu`` (one core): see the README's figures table (issue 12). The former interleaving,
which skipped colour with ORB, cost the fused macro F1 of that session 0.99 -> 0.97 and 0.13 s of latency;
this one keeps colour's 30 predictions a second.

Hand-over on the next tick (``config.shape.match_next_tick``, on by default): :class:`Descriptors3D` writes the
descriptors it computed on one tick to the blackboard on the next, so the 3D matching runs there. With 3D at 15 Hz
of 30 every tick then carries the 2D work and one half of the 3D work (FPFH or its matching, ~4-6 ms each) instead
of every other tick carrying both; 3D gives 15 predictions a second, each a tick (33 ms) later. Same run of
``ocular bench speed --objects 10 --timer cpu`` (one core, loaded machine), without interleaving, with the leaner
ROI: tick p95 21.3 -> 17.2 ms, fused macro F1 0.98 both.
"""

from __future__ import annotations

import math
from types import ModuleType

from py_trees.common import Status

from ocular_skill.behaviours import perception
from ocular_skill.behaviours.base import BehaviourFailure, OcularBehaviour, Param
from ocular_skill.perception.describe_schedule import Describe2DSchedule, Describe3DSchedule
from ocular_skill.perception.gesture import GestureState
from ocular_skill.perception.roi import Roi
from ocular_skill.tree.registry import register


class _Describe(OcularBehaviour):
    """Shared: the perception module is imported in ``setup()``; a tick before that fails with a message; and
    the held gesture the frame's descriptors are for (module docstring)."""

    NEEDS_SETUP = True
    _perception: ModuleType

    def prepare(self, **kwargs: object) -> None:
        self._perception = perception()

    def _held(self) -> str | None:
        """The held gesture this tick ("learn", "recognise", "none"), None without a ``gesture``."""
        gesture = self.read("gesture")
        return gesture.held if isinstance(gesture, GestureState) else None

    def _roi(self, key: str, need_crop: bool) -> Roi:
        """The ROI under ``key`` if usable, else a :class:`BehaviourFailure` with the reason it is not."""
        roi = self.require(key, Roi, f"no {key} this frame")
        if not roi.valid:
            raise BehaviourFailure(roi.reason)
        if need_crop and not roi.has_crop:
            raise BehaviourFailure(f"{key} has no 2D crop (it comes from Roi2D)")
        return roi


@register("Descriptors2D")
class Descriptors2D(_Describe):
    """ORB keypoints/descriptors and the colour histogram of the masked crop (``perception.describe_2d``).

    SUCCESS with the features (stamped with the ROI's frame); FAILURE when there is no usable ``roi_2d``, and
    ``features_2d`` is then None. A crop without keypoints is a success (texture-poor objects still have colour).
    With the held gesture LEARN and no view possible this tick (module docstring) nothing is computed: SUCCESS
    with feedback "not needed", ``features_2d`` None. Interleaving (module docstring): on a 3D slot's tick the
    features have no ORB (``orb`` None; it is computed and held), on the next they carry the held ORB features
    with their frame's ``orb_stamp``; a failure, LEARN or a tick not recognising drops ORB features not yet
    handed over. A tick on which a learning cycle can capture a view (the arm brought in during a cycle) does not
    interleave: the view needs this frame's ORB features, now.

    Blackboard:
        * ``roi_2d`` [r]: :class:`~ocular_skill.perception.roi.Roi` with a crop
        * ``gesture`` [r]: :class:`~ocular_skill.perception.gesture.GestureState` (optional)
        * ``learning`` [r]: :class:`~ocular_skill.perception.learning.LearningProgress` (optional)
        * ``shape_due`` [r]: clock time the 3D descriptors are next due (interleaving; optional)
        * ``features_2d`` [w]: :class:`~ocular_skill.perception.pipeline.Features2D` or None

    Parameters: none (``config.orb``, ``config.colour``, ``config.shape.interleave``).
    """

    KEYS = {"roi_2d": "r", "gesture": "r", "learning": "r", "shape_due": "r", "features_2d": "w"}
    CLEARED_ON_FAILURE = ("features_2d",)

    def prepare(self, **kwargs: object) -> None:
        super().prepare(**kwargs)
        if self.context.config.orb.descriptor == "teblid":
            from ocular_skill.perception.features2d import teblid

            teblid()  # without OpenCV's contrib modules setup() fails here, saying what to install

    def reset(self) -> None:
        self._schedule = Describe2DSchedule()  # held gesture, views possible, the ORB held for the next tick

    def step(self) -> Status:
        schedule, clock, cfg = self._schedule, self.context.clock, self.context.config
        held_orb = schedule.tick(self._held(), cfg.shape.interleave)  # held by the last tick: handed over or dropped
        if schedule.learning and not schedule.view_possible(self.read("learning"), clock):
            self.write("features_2d", None)
            return self.succeed("not needed")
        roi = self._roi("roi_2d", need_crop=True)
        if schedule.interleaving and not schedule.view_possible(self.read("learning"), clock):
            if held_orb is not None:  # handing over comes first: a slot falling on this tick moves to the next
                orb, orb_stamp = held_orb
                self.write("features_2d", self._perception.describe_colour(roi, cfg, roi.stamp, orb, orb_stamp))
                return self.succeed("colour, and {} keypoints of the last tick's frame", len(orb))
            due = self.read("shape_due")
            if schedule.slot_come(due if isinstance(due, float) else None, clock):
                orb = self._perception.describe_orb(roi, cfg)
                schedule.pending = (orb, roi.stamp)
                self.write("features_2d", self._perception.describe_colour(roi, cfg, roi.stamp))
                return self.succeed("colour; {} keypoints handed over next tick", len(orb))
        features = self._perception.describe_2d(roi, cfg, roi.stamp)
        self.write("features_2d", features)
        return self.succeed("{} keypoints", len(features.orb))


@register("Descriptors3D")
class Descriptors3D(_Describe):
    """PFH or FPFH descriptors of the ROI cloud (:func:`~ocular_skill.perception.pipeline.describe_3d`), at most
    ``rate_hz``.

    3D descriptors cost more than a frame at 30 Hz, so they run on a fixed schedule of ``1 / rate_hz`` seconds
    on the injected clock (the first usable frame at or after each slot; a slot missed by more than a period
    restarts the schedule at the next run, so bursts never exceed the rate on average). On a skipped tick this
    returns SUCCESS with feedback "rate-limited" and leaves ``features_3d`` as it was: its ``stamp`` tells
    consumers it is older than the frame. FAILURE (and ``features_3d`` None) when there is no usable ``roi_3d``.
    With the held gesture LEARN nothing is computed (the learning cycle describes the frames it captures): SUCCESS
    with feedback "not needed", ``features_3d`` None, and the schedule restarts at the next recognising tick.

    Hand-over on the next tick (``match_next_tick``, default ``config.shape.match_next_tick`` = on): the
    descriptors computed on a slot's tick are written to ``features_3d`` on the next tick instead, so recognition
    matches them there (issue 12: computing FPFH and matching it cost ~9 ms together; on one tick with the 2D
    work they made the slowest tick of all, on two ticks each carries half). The 3D prediction is one tick
    (33 ms) later and still names its own frame by its ``stamp``; 3D still runs at ``rate_hz`` when that is at
    most half the tick rate, and a slot falling on a hand-over tick moves to the next tick (so at most every
    other tick computes). A failure (no usable ROI) or LEARN drops descriptors not yet handed over.

    Blackboard:
        * ``roi_3d`` [r]: :class:`~ocular_skill.perception.roi.Roi` from :class:`~ocular_skill.behaviours.roi.Roi3D`
        * ``gesture`` [r]: :class:`~ocular_skill.perception.gesture.GestureState` (optional)
        * ``features_3d`` [w]: :class:`~ocular_skill.perception.pipeline.Features3D` or None
        * ``shape_due`` [w]: clock time of the next 3D slot (-inf: due now; so at ``setup()``), for interleaving

    Parameters:
        * ``rate_hz`` (float, default ``config.shape.rate_hz`` = 15, the thesis' measured 3D rate): the most
          often per second 3D descriptors are computed
        * ``match_next_tick`` (bool, default ``config.shape.match_next_tick``): hand the descriptors over on the
          tick after the one that computed them
    """

    PARAMS = {"rate_hz": Param(float | None, None, "3D descriptors per second at most (None: config.shape.rate_hz)",
                               "shape.rate_hz"),
              "match_next_tick": Param(bool | None, None,
                                       "hand 3D descriptors over on the next tick (None: config.shape)")}
    KEYS = {"roi_3d": "r", "gesture": "r", "features_3d": "w", "shape_due": "w"}

    def configure(self) -> None:
        rate = self.rate_hz
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"Descriptors3D: rate_hz must be a finite number > 0, got {rate}")

    @property
    def rate_hz(self) -> float:
        return float(self.param_or("rate_hz", self.context.config.shape.rate_hz))

    @property
    def match_next_tick(self) -> bool:
        return bool(self.param_or("match_next_tick", self.context.config.shape.match_next_tick))

    def prepare(self, **kwargs: object) -> None:
        super().prepare(**kwargs)
        # a run starts with a slot due: Descriptors2D reads this before this behaviour's first tick, and py_trees'
        # blackboard is process-global, so it would otherwise see the schedule of a tree ticked before this one
        self.write("shape_due", -math.inf)

    def reset(self) -> None:
        self._schedule = Describe3DSchedule()  # the slots at rate_hz, the descriptors held for the next tick

    def step(self) -> Status:
        schedule = self._schedule
        handed = schedule.tick(self._held())  # held by the last tick: handed over below or dropped with this tick
        if not schedule.needed:  # LEARN: the learning cycle describes its views; the slots restart
            self.write("features_3d", None)
            self.write("shape_due", schedule.next_due)
            return self.succeed("not needed")
        try:
            roi = self._roi("roi_3d", need_crop=False)
        except BehaviourFailure:
            self.write("features_3d", None)  # only a usable ROI keeps the last (rate-limited) features
            raise
        if handed is not None:
            self.write("features_3d", handed)
        now = self.clock_now()  # a jump back restarts the run (behaviours.timebase): reset() makes a new schedule
        if handed is not None:  # a hand-over tick never computes (Describe3DSchedule): at most every other tick does
            return self.succeed("handed over the last tick's descriptors")
        schedule = self._schedule  # a new one if clock_now() restarted the run
        if not schedule.due(now):
            return self.succeed("rate-limited")
        self.write("shape_due", schedule.advance(now, self.rate_hz))
        features = self._perception.describe_3d(roi, self.context.config, roi.stamp)
        if self.match_next_tick:
            schedule.pending = features
            return self.succeed("{} {} descriptors of {} points, handed over next tick", features.shape.shape[0],
                                features.kind, features.n_points)
        self.write("features_3d", features)
        return self.succeed("{} {} descriptors of {} points", features.shape.shape[0], features.kind, features.n_points)
