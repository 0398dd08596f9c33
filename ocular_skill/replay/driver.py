"""Tick a skill tree once per replayed frame, with the clock set to the frame's stamp, and record a timeline.

This is what ``ocular replay`` and ``ocular demo`` run, and what tests use to tick trees against recorded
frames: deterministic (the injected :class:`~ocular_skill.clock.ManualClock` jumps to each stamp), and at
``speed="max"`` as fast as the tree runs; ``speed="realtime"`` sleeps to keep the recorded pace.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

import py_trees
from py_trees.common import Access

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.clock import ManualClock
from ocular_skill.evaluation.timeline import Timeline, TimelineRecord
from ocular_skill.replay.session import SessionFrame
from ocular_skill.sources import LatestFrameSource
from ocular_skill.types import UNKNOWN

Speed = Literal["max", "realtime"]

OBSERVED_KEYS = ("gesture", "learning", "prediction_orb", "prediction_colour", "prediction_shape", "decision")


class SetupError(RuntimeError):
    """A behaviour's setup() failed (e.g. the store directory is a file); the message names the node."""


@dataclass
class StepInfo:
    """What one replay step did, for progress displays."""

    index: int
    record: TimelineRecord
    status: py_trees.common.Status
    wall: float = 0.0
    events: list[tuple[float, str, dict[str, Any]]] = field(default_factory=list)


@dataclass
class ReplayResult:
    timeline: Timeline
    events: list[tuple[float, str, dict[str, Any]]]
    frames: int
    wall_seconds: float

    @property
    def fps(self) -> float:
        return self.frames / self.wall_seconds if self.wall_seconds > 0 else 0.0


class Replayer:
    """Drives ``root`` (a tree built with ``context``) from a sequence of :class:`SessionFrame`.

    ``context.clock`` must be a :class:`ManualClock` and ``context.source`` a :class:`LatestFrameSource`: the
    replayer owns time and input. ``labels`` name the objects learned, in order, through ``pending_label``
    (unnamed objects become ``object_<n>``). ``py_trees.trees.setup(root)`` runs once before the first tick.
    """

    def __init__(
        self, root: py_trees.behaviour.Behaviour, context: OcularContext, labels: Iterable[str] = ()
    ) -> None:
        if not isinstance(context.clock, ManualClock):
            raise TypeError("Replayer needs the context's clock to be a ManualClock (it sets it to each stamp)")
        if not isinstance(context.source, LatestFrameSource):
            raise TypeError("Replayer needs the context's source to be a LatestFrameSource")
        self.root, self.context = root, context
        self._observer = py_trees.blackboard.Client(name="ocular_replay_observer", namespace=context.namespace)
        for key in OBSERVED_KEYS:
            self._observer.register_key(key=key, access=Access.READ)
        self._observer.register_key(key="pending_label", access=Access.WRITE)
        self._labels = list(labels)  # names for the next objects learned, in order (like a user typing them)
        self._last: dict[str, Any] = {}
        self._step_events: list[tuple[float, str, dict[str, Any]]] = []
        self._all_events: list[tuple[float, str, dict[str, Any]]] = []  # a replay is finite: keep them all
        self._set_up = False
        self.t0: float | None = None  # stamp of the first replayed frame

    def _read(self, key: str) -> Any:
        return self._observer.get(key) if self._observer.exists(key) else None

    def _new(self, key: str) -> Any:
        """The key's value if a behaviour wrote a new object this tick, else None."""
        value = self._read(key)
        fresh = value is not None and value is not self._last.get(key)
        self._last[key] = value
        return value if fresh else None

    def step(self, index: int, item: SessionFrame, t0: float) -> StepInfo:
        """Set the clock and the source to ``item``, tick once, and record what the tree wrote."""
        clock: ManualClock = self.context.clock  # type: ignore[assignment]
        clock.set(max(item.frame.stamp, clock.now()))
        self.context.source.set(item.frame, item.skeleton)
        if self._labels and self._read("pending_label") is None:
            self._observer.set("pending_label", self._labels.pop(0))
        self._step_events = []
        self.root.tick_once()
        events = self._step_events
        gesture, learning, decision = self._read("gesture"), self._read("learning"), self._read("decision")
        orb, colour, shape = (self._new(f"prediction_{c}") for c in ("orb", "colour", "shape"))
        published = [e for e in events if e[1] == "answer"]
        # the commit tick counts as a learn frame too: it captured the last view
        committed_now = any(kind == "learn_finished" for _, kind, _ in events)
        capturing = learning is not None and (learning.state == "capturing" or committed_now)
        record = TimelineRecord(
            t=item.frame.stamp - t0,
            truth_object=item.truth.object if item.truth else None,
            truth_gesture=item.truth.gesture if item.truth else None,
            mode=getattr(gesture, "held", "none") if gesture is not None else "none",
            fused=decision.label if decision is not None else None,
            orb=orb.label if orb is not None else None,
            colour=colour.label if colour is not None else None,
            shape=shape.label if shape is not None else None,
            learning=learning.name if capturing else None,
            views=learning.captured if capturing else 0,
            published=published[-1][2].get("name", UNKNOWN) if published else None,
            confidence=decision.confidence if decision is not None else None,
        )
        return StepInfo(index, record, self.root.status, events=events)

    def run(
        self,
        frames: Iterable[SessionFrame],
        *,
        speed: Speed = "max",
        on_step: Callable[[StepInfo], None] | None = None,
    ) -> ReplayResult:
        """Tick once per frame; returns the timeline (with the names learned, in order) and all events."""
        user_hook = self.context.event_hook

        def collect(t: float, kind: str, data: dict[str, Any]) -> None:
            self._step_events.append((t, kind, data))
            self._all_events.append((t, kind, data))
            if user_hook is not None:
                user_hook(t, kind, data)

        self.context.event_hook = collect
        if not self._set_up:
            try:  # every node's setup(); a composite's own setup() does not recurse
                py_trees.trees.setup(self.root)
            except Exception as exc:
                raise SetupError(f"setting up the tree failed: {type(exc).__name__}: {exc}") from exc
            self._set_up = True
        records: list[TimelineRecord] = []
        start_wall = time.monotonic()
        for index, item in enumerate(frames):
            if self.t0 is None:
                self.t0 = item.frame.stamp
            if speed == "realtime":
                ahead = (item.frame.stamp - self.t0) - (time.monotonic() - start_wall)
                if ahead > 0:
                    time.sleep(ahead)
            info = self.step(index, item, self.t0)
            info.wall = time.monotonic() - start_wall
            records.append(info.record)
            if on_step is not None:
                on_step(info)
        self.context.event_hook = user_hook
        learned = [data["name"] for _, kind, data in self._all_events if kind == "learn_finished"]
        timeline = Timeline(records=records, learned=learned)
        return ReplayResult(timeline, self._all_events, len(records), time.monotonic() - start_wall)
