"""Recognise: one ranking per cue for the frame's descriptors against every learned view in the store."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from py_trees.common import Status

from ocular_skill.behaviours import ensure_store, perception
from ocular_skill.behaviours.base import OcularBehaviour, Param
from ocular_skill.perception.gesture import GestureState
from ocular_skill.perception.recognition_session import (
    CALIBRATION_LANDED,
    COLOUR,
    ORB,
    SESSION_STARTED,
    SHAPE,
    RecognitionSession,
)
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

    Recognition sessions (kept by a :class:`~ocular_skill.perception.recognition_session.RecognitionSession`, which
    also says which descriptors are new): a session starts on the first tick that recognises after the held gesture
    was not recognise, after no tick for more than ``max_gap`` seconds (e.g. a learning cycle ran instead) or after
    the store changed. Then ``session_start`` is set to the clock time and the three predictions are cleared, so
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
        self.session = RecognitionSession()  # a new run (setup, the clock gone back): no session, nothing ranked

    def step(self) -> Status:
        # every tick, whatever the gesture: the indexes follow a commit at once and its calibration is asked for
        # (and, when it lands, installed) while the person is still lowering the arm
        index = self.store_index
        index.refresh(self.context.store)
        gesture = self.read("gesture")
        held = gesture.held if isinstance(gesture, GestureState) else "none"
        if held != "recognise":
            self.session.end()
            return self.fail(f"held gesture is {held}, not recognise")
        frame = self.require("frame", RGBDFrame)
        now = self.clock_now()  # a jump back restarts the run (behaviours.timebase): reset() made a new session
        session = self.session
        news = session.tick(now, frame.stamp, index.version, index.calibration_serial, self.params["max_gap"])
        if news == SESSION_STARTED:  # predictions, texture and calibration afresh
            for cue in CUES:
                self.write(f"prediction_{cue}", None)
            self.write("texture", dict(index.texture))
            self.write("calibration", index.calibration)
            self.write("session_start", now)
        elif news == CALIBRATION_LANDED:  # from the worker
            self.write("calibration", index.calibration)
        f2d, f3d = self.read("features_2d"), self.read("features_3d")
        has_2d = isinstance(f2d, self._perception.Features2D) and f2d.stamp == frame.stamp
        has_3d = isinstance(f3d, self._perception.Features3D)
        if not has_2d and not (has_3d and f3d.stamp == frame.stamp):
            return self.fail("no 2D descriptors for this frame")  # nor 3D ones (a tree without 2D may bring 3D)
        # ORB apart from colour: interleaving hands it over a tick late, of the frame before, and with a camera
        # slower than the tick rate that tick shows the same frame again, whose colour was ranked already
        orb_frame = f2d.orb_frame if has_2d and f2d.orb is not None else None
        new = session.admit(orb_frame, f2d.stamp if has_2d else None, f3d.stamp if has_3d else None, frame.stamp)
        said = []
        if new & ORB:
            orb = index.rank_orb(f2d)
            self.write("prediction_orb", _stamped(orb, f2d.orb_frame))
            said.append(f"orb {orb.label}")
        if new & COLOUR:
            colour = index.rank_colour(f2d)
            self.write("prediction_colour", _stamped(colour, f2d.stamp))
            said.append(f"colour {colour.label}")
        if new & SHAPE:
            shape = index.rank_3d(f3d)
            self.write("prediction_shape", _stamped(shape, f3d.stamp))
            said.append(f"shape {shape.label}")
        return self.succeed(", ".join(said) if said else "no new descriptors")


def _stamped(ranking: Ranking, stamp: float) -> StampedRanking:
    return StampedRanking(ranking.cue, ranking.label, ranking.scores, float(stamp))
