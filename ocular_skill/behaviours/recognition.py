"""Recognise: one ranking per cue for the frame's descriptors against every learned view in the store."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from py_trees.common import Status

from ocular_skill.behaviours import ensure_store, perception
from ocular_skill.behaviours.base import OcularBehaviour, Param
from ocular_skill.perception.gesture import GestureState
from ocular_skill.tree.registry import register
from ocular_skill.types import Ranking, RGBDFrame
from ocular_skill.vocabulary import CUES


@dataclasses.dataclass(frozen=True)
class StampedRanking(Ranking):
    """A :class:`~ocular_skill.types.Ranking` with the stamp of the frame it ranks, so a consumer takes each once."""

    stamp: float = 0.0


@register("Recognise")
class Recognise(OcularBehaviour):
    """Rank the frame's descriptors against the store with a :class:`~ocular_skill.perception.pipeline.StoreIndex`.

    FAILURE when the held gesture is not recognise, or when this frame brought no descriptors (no hand, bad
    ROI: nothing to say about it). Otherwise SUCCESS, writing ``prediction_colour`` for the frame's 2D features
    when the frame is newer than the last colour prediction, ``prediction_orb`` when they carry ORB features
    newer than the last ORB prediction (interleaving brings them on every other tick, of the frame before,
    stamped with that frame; ranked whether or not this frame's colour was: with a camera slower than the tick
    rate that tick shows the same frame again) and ``prediction_shape`` only when ``features_3d`` is newer than
    the last shape prediction (3D is rate-limited). Each frame's ORB features are ranked once at most. ORB and 3D
    descriptors older than the session's first frame are not used, nor those stamped after this frame (left from
    before the clock went back). The recogniser is built in
    ``setup()`` from the context's store (created from ``config.store.directory`` if the context has none; loaded
    once with ``load_all``); every tick, whatever the gesture, it refreshes, which updates the indexes only when
    the store's version changed (after a learning commit). With ``vote.calibration_background`` (default) the
    store's calibration is measured in a worker process (:mod:`~ocular_skill.perception.calibration_worker`):
    ``calibration`` is written when it lands, a few seconds after a commit, and until then the previous one
    applies; the recogniser is in ``context.background``, so a replay waits for it after each tick.

    Recognition sessions: a session starts on the first tick that recognises after the held gesture was not
    recognise, after no tick for more than ``max_gap`` seconds (e.g. a learning cycle ran instead) or after the
    store changed. Then ``session_start`` is set to the clock time and the three predictions are cleared, so
    :class:`~ocular_skill.behaviours.vote.Vote` and
    :class:`~ocular_skill.behaviours.publish.PublishResult` start afresh.

    Blackboard:
        * ``gesture`` [r]: :class:`~ocular_skill.perception.gesture.GestureState`
        * ``frame`` [r]: :class:`~ocular_skill.types.RGBDFrame`
        * ``features_2d`` [r]: :class:`~ocular_skill.perception.pipeline.Features2D`
        * ``features_3d`` [r]: :class:`~ocular_skill.perception.pipeline.Features3D`
        * ``prediction_orb``, ``prediction_colour``, ``prediction_shape`` [w]: :class:`StampedRanking` (a
          :class:`~ocular_skill.types.Ranking` with the frame's ``stamp``) or None at a session start
        * ``texture`` [w]: object name -> mean ORB keypoints per stored view (for adaptive vote weights)
        * ``calibration`` [w]: :class:`~ocular_skill.perception.calibration.Calibration` of the store (vote weights
          and per-object thresholds)
        * ``session_start`` [w]: clock time the current recognition session started

    Parameters:
        * ``max_gap`` (float, default 0.5): seconds without a recognising tick after which a new session starts
    """

    PARAMS = {"max_gap": Param(float, 0.5, "seconds without recognising after which a new session starts")}
    KEYS = {
        "gesture": "r",
        "frame": "r",
        "features_2d": "r",
        "features_3d": "r",
        "prediction_orb": "w",
        "prediction_colour": "w",
        "prediction_shape": "w",
        "texture": "w",
        "calibration": "w",
        "session_start": "w",
    }

    NEEDS_SETUP = True
    store_index: Any
    _perception: Any

    def configure(self) -> None:
        gap = self.params["max_gap"]
        if not (math.isfinite(gap) and gap > 0):
            raise ValueError(f"Recognise: max_gap must be a finite number of seconds > 0, got {gap}")

    def prepare(self, **kwargs: object) -> None:
        self._perception = perception()
        store = ensure_store(self.context)
        store.load_all()
        cfg = self.context.config
        worker = None
        if cfg.vote.calibration_background:
            from ocular_skill.perception.calibration_worker import CalibrationWorker

            worker = CalibrationWorker.shared()
        previous = getattr(self, "store_index", None)
        if previous in self.context.background:  # set up again: the old recogniser's work is not waited for
            self.context.background.remove(previous)
        self.store_index = self._perception.StoreIndex(cfg, worker=worker, clock=self.context.clock)
        self.context.background.append(self.store_index)
        self.store_index.refresh(store)

    def reset(self) -> None:
        self._last_tick: float | None = None  # clock time of the last recognising tick of this session
        self._version: int | None = None
        self._last_2d = -math.inf  # stamp of the last frame whose colour was ranked
        self._last_orb = -math.inf  # of the last whose ORB features were (interleaving hands them over a tick late)
        self._last_3d = -math.inf
        self._floor = -math.inf  # descriptors older than the session's first frame are not used
        self._calibration_serial: int | None = None  # the store_index calibration last written

    def step(self) -> Status:
        # every tick, whatever the gesture: the indexes follow a commit at once and its calibration is asked for
        # (and, when it lands, installed) while the person is still lowering the arm
        self.store_index.refresh(self.context.store)
        gesture = self.read("gesture")
        held = gesture.held if isinstance(gesture, GestureState) else "none"
        if held != "recognise":
            self._last_tick = None  # the session ends
            return self.fail(f"held gesture is {held}, not recognise")
        frame = self.require("frame", RGBDFrame)
        now = self.clock_now()  # a jump back restarts the run (behaviours.timebase)
        if (self._last_tick is None or now - self._last_tick > self.params["max_gap"]
                or self._version != self.store_index.version):
            self._new_session(now, frame.stamp)
        elif self._calibration_serial != self.store_index.calibration_serial:  # landed from the worker
            self._write_calibration()
        self._last_tick = now
        f2d, f3d = self.read("features_2d"), self.read("features_3d")
        has_2d = isinstance(f2d, self._perception.Features2D) and f2d.stamp == frame.stamp
        if not has_2d and not (isinstance(f3d, self._perception.Features3D) and f3d.stamp == frame.stamp):
            return self.fail("no 2D descriptors for this frame")  # nor 3D ones (a tree without 2D may bring 3D)
        said = []
        if has_2d:
            # ORB apart from colour: interleaving hands it over a tick late, of the frame before, and with a camera
            # slower than the tick rate that tick shows the same frame again, whose colour was ranked already
            orb_frame = f2d.orb_frame
            if (f2d.orb is not None and orb_frame > self._last_orb
                    and self._floor <= orb_frame <= f2d.stamp):  # not of a later frame: an earlier time base's
                orb = self.store_index.rank_orb(f2d)
                self.write("prediction_orb", _stamped(orb, orb_frame))
                self._last_orb = orb_frame
                said.append(f"orb {orb.label}")
        if has_2d and f2d.stamp > self._last_2d:
            colour = self.store_index.rank_colour(f2d)
            self.write("prediction_colour", _stamped(colour, f2d.stamp))
            self._last_2d = f2d.stamp
            said.append(f"colour {colour.label}")
        if (isinstance(f3d, self._perception.Features3D) and f3d.stamp > self._last_3d
                and self._floor <= f3d.stamp <= frame.stamp):  # not of a later frame: an earlier time base's
            shape = self.store_index.rank_3d(f3d)
            self.write("prediction_shape", _stamped(shape, f3d.stamp))
            self._last_3d = f3d.stamp
            said.append(f"shape {shape.label}")
        return self.succeed(", ".join(said) if said else "no new descriptors")

    def _new_session(self, now: float, stamp: float) -> None:
        """Start a session at ``now`` on the frame stamped ``stamp``: older descriptors are not this session's."""
        self._version = self.store_index.version
        self._floor = stamp
        for cue in CUES:
            self.write(f"prediction_{cue}", None)
        self._last_2d = self._last_orb = self._last_3d = -math.inf
        self.write("texture", dict(self.store_index.texture))
        self._write_calibration()
        self.write("session_start", now)

    def _write_calibration(self) -> None:
        self.write("calibration", self.store_index.calibration)
        self._calibration_serial = self.store_index.calibration_serial


def _stamped(ranking: Ranking, stamp: float) -> StampedRanking:
    return StampedRanking(ranking.cue, ranking.label, ranking.scores, float(stamp))
