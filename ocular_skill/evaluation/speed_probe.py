"""How ``ocular bench speed`` (:mod:`ocular_skill.evaluation.speed`) times a tick: wrappers around the stage
functions the behaviours call and around every behaviour's ``step``, accumulating milliseconds per name for the
current tick (the module docstring there says what each stage holds).
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import CodeType
from typing import Any


def timer_clock(timer: str) -> Callable[[], float]:
    if timer == "wall":
        return time.perf_counter
    if timer == "cpu":
        return time.process_time
    raise ValueError(f"timer must be 'wall' or 'cpu', got {timer!r}")


class Probe:
    """Timing wrappers around functions and methods, accumulating milliseconds per name for the current tick."""

    def __init__(self, timer: str) -> None:
        self.timer = timer
        self.now = timer_clock(timer)
        self.tick: dict[str, float] = defaultdict(float)
        self.ran: set[str] = set()
        self._undo: list[tuple[Any, str, Any, bool]] = []
        self._wrapped: list[tuple[Any, str, Any]] = []  # (owner, attr, wrapper): what resume() puts back
        self.stage_code: set[CodeType] = set()  # the wrapped stage functions' code, as a sampled stack shows it
        self.step_code: set[CodeType] = set()  # the same of the other wrapped functions (the behaviours' steps)
        self.depth = 0  # nesting of stage calls: only outermost calls count towards the direct work
        self.direct = 0.0
        self.inner: dict[str, float] = defaultdict(float)  # of a non-stage wrapper (a step): stage time inside it
        self.calls = 0  # wrapped calls this tick
        self.captured: dict[str, Any] = {}

    def wrap(self, owner: Any, attr: str, name: str, *, stage: bool = True,
             capture: Callable[[tuple[Any, ...], Any], Any] | None = None) -> None:
        """Replace ``owner.attr`` by a timed wrapper adding to ``tick[name]``; ``capture(args, result)`` keeps
        a floor input in ``captured[name]``."""
        had = attr in vars(owner) if isinstance(owner, type) else True
        original = getattr(owner, attr)
        code = getattr(getattr(original, "__func__", original), "__code__", None)
        if code is None:
            raise TypeError(f"{name}: {owner!r}.{attr} has no Python code a sampled stack could show")
        probe = self

        def timed(*args: Any, **kwargs: Any) -> Any:
            probe.calls += 1
            probe.depth += stage
            direct0 = probe.direct
            t0 = probe.now()
            try:
                result = original(*args, **kwargs)
            finally:
                dt = (probe.now() - t0) * 1000.0
                probe.depth -= stage
                probe.tick[name] += dt
                probe.ran.add(name)
                if stage:
                    if probe.depth == 0:
                        probe.direct += dt
                else:
                    probe.inner[name] += probe.direct - direct0
            if capture is not None:
                probe.captured[name] = capture(args, result)
            return result

        setattr(owner, attr, timed)
        self._undo.append((owner, attr, original, had))
        self._wrapped.append((owner, attr, timed))
        (self.stage_code if stage else self.step_code).add(code)

    def start_tick(self) -> None:
        self.tick.clear()
        self.ran.clear()
        self.captured.clear()
        self.inner.clear()
        self.direct = 0.0
        self.calls = 0

    def wrapper_cost_ms(self, calls: int = 2000, rounds: int = 5) -> float:
        """CPU ms one wrapped call adds to the call itself (the wrapper and its two timer reads), measured on a
        no-op wrapped by a throw-away probe of the same timer (best of ``rounds``)."""

        class Noop:
            def call(self) -> None:
                return None

        bare, wrapped = Noop(), Noop()
        Probe(self.timer).wrap(wrapped, "call", "noop")
        best = math.inf
        for _ in range(rounds):
            t0 = self.now()
            for _ in range(calls):
                bare.call()
            t1 = self.now()
            for _ in range(calls):
                wrapped.call()
            t2 = self.now()
            best = min(best, ((t2 - t1) - (t1 - t0)) / calls * 1000.0)
        return max(best, 0.0)

    def suspend(self) -> None:
        """Put the original functions back until :meth:`resume`: a tick run bare (:mod:`speed_sampler`)."""
        self._put_back()

    def resume(self) -> None:
        """Wrap again what :meth:`suspend` unwrapped."""
        for owner, attr, timed in self._wrapped:
            setattr(owner, attr, timed)

    def restore(self) -> None:
        self._put_back()
        self._undo.clear()
        self._wrapped.clear()

    def _put_back(self) -> None:
        for owner, attr, original, had in reversed(self._undo):
            if had:
                setattr(owner, attr, original)
            else:
                delattr(owner, attr)


@contextmanager
def instrumented(probe: Probe, root: Any, context: Any) -> Iterator[None]:
    """Wrap the stage functions (module attributes and class methods the behaviours call) and every behaviour's
    ``step``; undone on exit."""
    from ocular_skill import frame_gate as frame_gate_mod
    from ocular_skill.behaviours import gesture as gesture_mod
    from ocular_skill.behaviours import roi as roi_mod
    from ocular_skill.behaviours.base import OcularBehaviour
    from ocular_skill.behaviours.learning import LearningCycle
    from ocular_skill.perception import pipeline
    from ocular_skill.perception.depth_skeleton import DepthSkeletonFinder
    from ocular_skill.perception.gesture import GestureClassifier
    from ocular_skill.perception.vote import Vote
    from ocular_skill.sources import SkeletonSelector

    def first(args: tuple[Any, ...], result: Any) -> Any:
        return args

    try:
        probe.wrap(context.source, "latest", "intake")
        probe.wrap(frame_gate_mod, "frame_fingerprint", "intake")  # the frozen-camera check hashes the pixels
        probe.wrap(SkeletonSelector, "select", "intake")  # which skeleton: the tracker's, from depth (nested), none
        probe.wrap(DepthSkeletonFinder, "find", "depth_skeleton")  # runs with skeleton.source depth / auto only
        probe.wrap(GestureClassifier, "update", "gesture")
        probe.wrap(gesture_mod, "hand_for_side", "gesture")
        probe.wrap(roi_mod, "roi_3d", "roi_3d")
        probe.wrap(roi_mod, "roi_2d", "roi_2d")
        probe.wrap(pipeline, "extract_orb", "orb", capture=first)
        probe.wrap(pipeline, "colour_histogram", "colour")
        probe.wrap(pipeline, "shape_descriptors", "descriptors_3d", capture=first)
        probe.wrap(pipeline.StoreIndex, "rank_orb", "match_2d", capture=lambda a, r: (a[0], a[1]))
        probe.wrap(pipeline.StoreIndex, "rank_colour", "match_2d")
        probe.wrap(pipeline.StoreIndex, "rank_3d", "match_3d", capture=lambda a, r: (a[0], a[1]))
        probe.wrap(pipeline.StoreIndex, "refresh", "index", capture=lambda a, r: r)
        probe.wrap(Vote, "add", "vote")
        probe.wrap(Vote, "decide", "vote")
        probe.wrap(context, "emit", "publish")
        probe.wrap(context.store, "commit", "commit")
        probe.wrap(LearningCycle, "_describe_sighting", "sightings")  # a learned view's crop re-rendered, described
        for node in root.iterate():
            if isinstance(node, OcularBehaviour):
                probe.wrap(node, "step", f"step:{node.name}", stage=False)
        yield
    finally:
        probe.restore()


class CollectorTime:
    """Milliseconds Python's cycle collector ran since :meth:`take` was last called (``gc.callbacks``)."""

    def __init__(self, now: Callable[[], float]) -> None:
        self.now, self.started, self.ms = now, 0.0, 0.0

    def __call__(self, phase: str, _info: dict[str, Any]) -> None:
        if phase == "start":
            self.started = self.now()
        else:
            self.ms += (self.now() - self.started) * 1000.0

    def take(self) -> float:
        ms, self.ms = self.ms, 0.0
        return ms
