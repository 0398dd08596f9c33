"""Tick a skill tree once per replayed frame, with the clock set to the frame's stamp, and record a timeline.

This is the one replay loop: ``ocular replay``, ``ocular demo`` and :func:`ocular_skill.testing.replay` all run
:class:`Replayer`. It is deterministic (the injected :class:`~ocular_skill.clock.ManualClock` jumps to each
stamp), and at ``speed="max"`` as fast as the tree runs; ``speed="realtime"`` sleeps to keep the recorded pace.

:func:`replay_context` makes a context the replayer can own (its clock and source), :func:`make_tree` builds the
tree to tick from a file, a builder or nothing (the default tree), and :func:`context_of` finds the skill's
context in a tree someone built. Times in a :class:`ReplayResult` are seconds since the first replayed frame,
as the timeline's ``t``.
"""

from __future__ import annotations

import bisect
import functools
import itertools
import logging
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, cast

import py_trees
from py_trees.common import Access

from ocular_skill.behaviours.base import OcularBehaviour, OcularContext
from ocular_skill.clock import ManualClock
from ocular_skill.collector import freeze_setup, thaw
from ocular_skill.config import OcularConfig
from ocular_skill.evaluation.timeline import Timeline, TimelineRecord
from ocular_skill.events import Event, EventHook, EventKind
from ocular_skill.session import SessionFrame
from ocular_skill.sources import LatestFrameSource
from ocular_skill.types import UNKNOWN
from ocular_skill.vocabulary import CUES

if TYPE_CHECKING:
    from ocular_skill.evaluation.scoring import Evaluation
    from ocular_skill.tree.registry import Registry

log = logging.getLogger(__name__)

Speed = Literal["max", "realtime"]

OBSERVED_KEYS = ("gesture", "learning", "prediction_orb", "prediction_colour", "prediction_shape", "decision")
"""Blackboard keys (under the skill's namespace) the replayer reads after every tick to fill the timeline."""

TreeSpec = str | Path | py_trees.behaviour.Behaviour | Callable[[OcularContext], py_trees.behaviour.Behaviour] | None
"""What :func:`make_tree` builds from: a YAML tree file, a builder ``f(context) -> root``, or None (the default
tree file). A tree already built is a Behaviour; :func:`context_of` finds its context."""


SETTLE_TIMEOUT = 600.0
"""Seconds a replay waits, after a tick, for the skill's background work (a calibration of 300 objects takes
minutes on one core)."""


class SetupError(RuntimeError):
    """A behaviour's setup() failed (e.g. the store directory is a file); the message names the node."""


class ReplayRefused(ValueError):
    """A run refused before its first tick: the recording starts before the built tree's clock (nothing ticked)."""


class ReplayAborted(RuntimeError):
    """The frame source failed to read after frames were replayed (a ``BagError``: a bag damaged or invalid further
    on; an ``OSError``): ``result`` is what those frames gave, ``error`` the source's exception (also the
    ``__cause__``). A source failing before any frame, or with another exception (a wrong item type, a bug),
    raises its own error."""

    def __init__(self, result: ReplayResult, error: Exception) -> None:
        super().__init__(f"the frame source failed after {result.frames} frame(s): {error}")
        self.result, self.error = result, error


SKIP_STAMP = "frame stamp not a finite number"
"""The reason (:attr:`ReplayResult.skipped`) a frame stamped NaN or +-inf is not ticked: it has no place in time."""


class ReplayInterrupted(KeyboardInterrupt):
    """Ctrl-C during :meth:`Replayer.run`; ``result`` is what the frames replayed so far gave (a KeyboardInterrupt:
    callers that do not look for it see Ctrl-C as before)."""

    def __init__(self, result: ReplayResult) -> None:
        super().__init__(f"interrupted after {result.frames} frame(s)")
        self.result = result


@dataclass
class StepInfo:
    """What one replay step did, for progress displays (``events`` carry the clock's own times)."""

    index: int
    record: TimelineRecord
    status: py_trees.common.Status
    wall: float = 0.0
    events: list[Event] = field(default_factory=list)


class Answer(NamedTuple):
    """One published answer: when (seconds since the first frame), what, how sure and why ("period"/"early")."""

    t: float
    name: str
    confidence: float | None
    trigger: str | None


@dataclass
class ReplayResult:
    """What a replay did: the timeline, every event, and helpers for the assertions tests make.

    ``events`` and every time here are seconds since the first frame (``t0`` is that frame's stamp), like the
    timeline's ``t``. ``tree`` and ``store`` are what was ticked and learned into, when known."""

    timeline: Timeline
    events: list[Event]
    frames: int
    wall_seconds: float
    t0: float = 0.0
    tree: py_trees.behaviour.Behaviour | None = None
    store: Any = None
    skipped: dict[str, int] = field(default_factory=dict)
    """Input dropped, by reason: by the source (a bag's unreadable or unpaired messages) or by the replay (frames
    stamped NaN or +-inf, :data:`SKIP_STAMP`)."""
    workdir: Any = field(default=None, repr=False)
    """A temporary store directory made for this replay, removed with the result."""
    exceptions: dict[str, int] = field(default_factory=dict)
    """Unexpected exceptions the behaviours raised during the run, by node name: each became that tick's FAILURE
    (production mode; in strict mode the first one propagates instead). A test asserts it is empty."""

    @property
    def fps(self) -> float:
        return self.frames / self.wall_seconds if self.wall_seconds > 0 else 0.0

    def of_kind(self, kind: str) -> list[Event]:
        """The events of one kind (an :class:`~ocular_skill.events.EventKind` or its name), in order."""
        return [e for e in self.events if e.kind == kind]

    @functools.cached_property
    def answers(self) -> list[Answer]:
        """Every published answer, in order."""
        return [Answer(e.t, e.data.get("name", UNKNOWN), e.data.get("confidence"), e.data.get("trigger"))
                for e in self.of_kind(EventKind.ANSWER)]

    @property
    def learned(self) -> list[str]:
        """The names of the objects learned (committed to the store), in learning order."""
        return list(self.timeline.learned)

    def learned_at(self, name: str) -> float | None:
        """When ``name`` was first learned (its ``learn_finished``), or None if it never was."""
        return next((e.t for e in self.of_kind(EventKind.LEARN_FINISHED) if e.data.get("name") == name), None)

    def first_answer(self, name: str | None = None, after: float = 0.0) -> Answer | None:
        """The first answer at or after ``after`` naming ``name`` (any name when None), or None."""
        return next((a for a in self.answers if a.t >= after - 1e-9 and (name is None or a.name == name)), None)

    def answer_at(self, t: float) -> Answer | None:
        """The answer standing at time ``t``: the last one published at or before it (None before the first)."""
        i = bisect.bisect_right([a.t for a in self.answers], t + 1e-9)
        return self.answers[i - 1] if i else None

    @property
    def has_truth(self) -> bool:
        """Whether any frame carried ground truth (then :attr:`evaluation` is computed)."""
        return any(r.truth_gesture is not None for r in self.timeline.records)

    @functools.cached_property
    def evaluation(self) -> Evaluation | None:
        """The recognition scores against the ground truth (learned names mapped to the objects held while they
        were learned), or None when the source has no ground truth."""
        if not self.has_truth:
            return None
        from ocular_skill.evaluation.scoring import evaluate, infer_name_map

        return evaluate(self.timeline, name_map=infer_name_map(self.timeline))


def replay_context(
    config: OcularConfig | None = None, store: Any = None, *, namespace: str = "/ocular"
) -> OcularContext:
    """A context for a replayed tree: a :class:`ManualClock` and a :class:`LatestFrameSource` the replayer sets."""
    return OcularContext(config=config if config is not None else OcularConfig(), clock=ManualClock(),
                         store=store, source=LatestFrameSource(), namespace=namespace)


def make_tree(
    tree: TreeSpec, context: OcularContext, *, registry: Registry | None = None
) -> py_trees.behaviour.Behaviour:
    """Build the tree to replay for ``context``: None -> the default tree file, a path -> that YAML file (node
    types from ``registry``, default: the global one with its entry points), a callable -> ``tree(context)``.

    A YAML problem raises :class:`~ocular_skill.yamlsupport.YamlError` naming file, line and column."""
    if isinstance(tree, py_trees.behaviour.Behaviour):
        raise TypeError("make_tree builds trees; a tree already built is replayed with its own context "
                        "(see context_of)")
    if tree is None or isinstance(tree, str | Path):
        from ocular_skill.paths import DEFAULT_TREE_FILE
        from ocular_skill.tree.loader import load_tree

        return load_tree(DEFAULT_TREE_FILE if tree is None else Path(tree), context, registry=registry)
    if callable(tree):
        root = tree(context)
        if not isinstance(root, py_trees.behaviour.Behaviour):
            raise TypeError(f"the tree builder {tree!r} returned {type(root).__name__}, not a py_trees Behaviour")
        return root
    raise TypeError(f"tree must be a YAML file path, a builder f(context) -> Behaviour, a built tree or None; "
                    f"got {type(tree).__name__}")


def context_of(root: py_trees.behaviour.Behaviour) -> OcularContext:
    """The one skill context the ocular behaviours under ``root`` share (a subtree root's ``ocular_context``)."""
    found: dict[int, OcularContext] = {}
    for node in root.iterate():
        ctx = node.context if isinstance(node, OcularBehaviour) else getattr(node, "ocular_context", None)
        if isinstance(ctx, OcularContext):
            found[id(ctx)] = ctx
    if not found:
        raise ValueError(f"the tree '{root.name}' holds no ocular behaviour: nothing to replay frames into")
    if len(found) > 1:
        raise ValueError(f"the tree '{root.name}' holds {len(found)} skill instances with different contexts; "
                         "replay drives one (its clock and frame source)")
    return next(iter(found.values()))


def clear_skill_keys(root: py_trees.behaviour.Behaviour, namespace: str) -> None:
    """Unset what an earlier tree in this process left for ``root``'s skill: the skill's own outputs under
    ``namespace`` (what the replay observes, ``result``, ``pending_label``) and every key an ocular behaviour of
    ``root`` writes (a remapped output may live elsewhere). A leftover would change the run: a rate-limited
    ``features_3d`` keeps the last value it finds, so a second replay in one process would read the first one's
    last features. Keys the tree only reads stay: they are inputs someone set on purpose (``learning_enabled``,
    which ``trees/ocular_supervised.yaml`` learns under, is set by a service, a GUI or the test itself)."""
    prefix = namespace.rstrip("/") + "/"
    stale = {f"{prefix}{key}" for key in (*OBSERVED_KEYS, "result", "pending_label")}
    for node in root.iterate():
        if isinstance(node, OcularBehaviour):
            client = node.blackboard
            stale.update(client.remappings.get(key, key) for key in (*client.write, *client.exclusive))
    for key in stale:
        py_trees.blackboard.Blackboard.unset(key)


class Replayer:
    """Drives ``root`` (a tree built with ``context``) from a sequence of :class:`SessionFrame`.

    ``context.clock`` must be a :class:`ManualClock` and ``context.source`` a :class:`LatestFrameSource`: the
    replayer owns time and input. ``labels`` name the objects learned, in order, through ``pending_label``
    (unnamed objects become ``object_<n>``). Before the first tick every key the skill writes is cleared
    (:func:`clear_skill_keys`: a value left by an earlier tree in this process would change this run)
    and ``py_trees.trees.setup(root)`` runs. A run continues the clock: its first frame stamped before the
    clock's time (a tree replayed a second time over a recording that starts earlier) raises ValueError.
    """

    def __init__(
        self, root: py_trees.behaviour.Behaviour, context: OcularContext, labels: Iterable[str] = ()
    ) -> None:
        if not isinstance(context.clock, ManualClock):
            raise TypeError("Replayer needs the context's clock to be a ManualClock (it sets it to each stamp): "
                            "build the skill with clock=ManualClock()")
        if not isinstance(context.source, LatestFrameSource):
            raise TypeError("Replayer needs the context's source to be a LatestFrameSource (it pushes each frame): "
                            "build the skill with source=LatestFrameSource()")
        self.root, self.context = root, context
        self._observer = py_trees.blackboard.Client(name="ocular_replay_observer", namespace=context.namespace)
        for key in OBSERVED_KEYS:
            self._observer.register_key(key=key, access=Access.READ)
        self._observer.register_key(key="pending_label", access=Access.WRITE)
        self._labels = list(labels)  # names for the next objects learned, in order (like a user typing them)
        self._last: dict[str, Any] = {}
        self._step_events: list[Event] = []
        self._set_up, self._unsettled = False, False  # _unsettled: set up, its background work not waited for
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
        cast(LatestFrameSource, self.context.source).set(item.frame, item.skeleton)  # checked in __init__
        if self._labels and self._read("pending_label") is None:
            self._observer.set("pending_label", self._labels.pop(0))
        self._step_events = []
        self.root.tick_once()
        self._settle()
        events = self._step_events
        gesture, learning, decision = self._read("gesture"), self._read("learning"), self._read("decision")
        orb, colour, shape = (self._new(f"prediction_{c}") for c in CUES)
        published = [e for e in events if e.kind == EventKind.ANSWER]
        # the commit tick counts as a learn frame too: it captured the last view
        committed_now = any(e.kind == EventKind.LEARN_FINISHED for e in events)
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
            published=published[-1].data.get("name", UNKNOWN) if published else None,
            confidence=decision.confidence if decision is not None else None,
        )
        return StepInfo(index, record, self.root.status, events=events)

    def set_up(self, settle: bool = True) -> None:
        """Clear the skill's keys and set the tree up (:meth:`run` does it first, once): a caller may do it
        beforehand, e.g. with Ctrl-C held back while it imports extension modules. ``SetupError`` naming why.
        ``settle=False``: without waiting for the background work the setup started (the store calibration, up to
        :data:`SETTLE_TIMEOUT` s): the next call, or :meth:`run`, waits for it."""
        self._set_up_once(settle)

    def _set_up_once(self, settle: bool = True) -> None:
        if self._set_up:
            if settle and self._unsettled:
                self._settle()
                self._unsettled = False
            return
        clear_skill_keys(self.root, self.context.namespace)
        try:  # every node's setup(); a composite's own setup() does not recurse
            py_trees.trees.setup(self.root)
        except Exception as exc:
            raise SetupError(f"setting up the tree failed: {type(exc).__name__}: {exc}") from exc
        # a cycle the setup aborted gave its label back (LearningCycle.reset): the last recording's, not this one's
        self._observer.unset("pending_label")
        self._set_up, self._unsettled = True, True
        if settle:
            self._settle()
            self._unsettled = False

    def _check_start(self, stamp: float) -> None:
        """A run's first frame must not be stamped before the clock: the clock cannot go back, and clamping it
        would freeze the skill's time (no view interval, no vote period ever passing) for the whole recording."""
        now = self.context.clock.now()
        if stamp < now:
            raise ReplayRefused(
                f"replay: the first frame is stamped {stamp:.3f} s, before the skill's clock ({now:.3f} s): this tree "
                "already ran (a ManualClock cannot go back in time); build a fresh tree with a fresh ManualClock to "
                "replay this recording")

    def _settle(self) -> None:
        """Wait for what the tick left running off the tick (the store calibration), so that its result lands on
        the next tick on every run: a replay is deterministic whatever the machine's speed."""
        if not self.context.settle(SETTLE_TIMEOUT):
            raise RuntimeError(f"the skill's background work (store calibration) did not finish within "
                               f"{SETTLE_TIMEOUT:.0f} s")

    def run(
        self,
        frames: Iterable[SessionFrame],
        *,
        speed: Speed = "max",
        on_step: Callable[[StepInfo], None] | None = None,
        on_event: EventHook | None = None,
    ) -> ReplayResult:
        """Tick once per frame; returns the timeline (with the names learned, in order) and this run's events.

        ``on_event(t, kind, data)`` sees every event as it happens (clock time), after the context's own
        ``event_hook``, which is restored however the run ends. Ctrl-C raises :class:`ReplayInterrupted` with
        the result of the frames replayed until then; ``frames`` failing to read after one was replayed (a damaged
        bag), :class:`ReplayAborted` with it. A frame stamped NaN or +-inf is skipped, a warning naming its index."""
        user_hook = self.context.event_hook
        run_events: list[Event] = []

        def collect(t: float, kind: str, data: dict[str, Any]) -> None:
            event = Event(t, kind, data)
            self._step_events.append(event)
            run_events.append(event)  # a replay is finite: keep them all
            if user_hook is not None:
                user_hook(t, kind, data)
            if on_event is not None:
                on_event(t, kind, data)

        self.context.event_hook = collect
        records: list[TimelineRecord] = []
        skipped: dict[str, int] = {}
        start_wall = time.monotonic()
        frozen = False
        interrupted = False
        failed: Exception | None = None
        raised = _exceptions(self.root)  # counts before the run: a built tree may have ticked already
        try:
            source = _source(frames)
            first = next(source, None)
            if first is not None and isinstance(first[1], SessionFrame) and math.isfinite(first[1].frame.stamp):
                self._check_start(first[1].frame.stamp)  # before setup clears the keys: refused, they stay
            self._set_up_once()
            frozen = freeze_setup()  # no full collection of what setup built inside a tick (ocular_skill.collector)
            for index, item in itertools.chain([first] if first is not None else [], source):
                if isinstance(item, Exception):  # the source failed: the frames so far may be a result
                    if not records or not _read_failure(item):
                        raise item
                    failed = item
                    break
                if not math.isfinite(item.frame.stamp):
                    _skip_stamp(index, item.frame.stamp, skipped)
                    continue
                if not records:
                    self._check_start(item.frame.stamp)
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
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if frozen:
                thaw()
            self.context.event_hook = user_hook
        t0 = self.t0 if self.t0 is not None else 0.0
        learned = [e.data["name"] for e in run_events if e.kind == EventKind.LEARN_FINISHED]
        result = ReplayResult(
            timeline=Timeline(records=records, learned=learned),
            events=[Event(e.t - t0, e.kind, e.data) for e in run_events],
            frames=len(records),
            wall_seconds=time.monotonic() - start_wall,
            t0=t0,
            tree=self.root,
            store=self.context.store,
            skipped=skipped,
            exceptions={name: n - raised.get(name, 0) for name, n in _exceptions(self.root).items()
                        if n > raised.get(name, 0)},
        )
        if interrupted:
            raise ReplayInterrupted(result)
        if failed is not None:
            raise ReplayAborted(result, failed) from failed
        return result


def _exceptions(root: py_trees.behaviour.Behaviour) -> dict[str, int]:
    """The unexpected exceptions each ocular behaviour under ``root`` counted so far, by name (summed over nodes
    of one name)."""
    counts: dict[str, int] = {}
    for node in root.iterate():
        if isinstance(node, OcularBehaviour):
            counts[node.name] = counts.get(node.name, 0) + node.exceptions
    return counts


def _source(frames: Iterable[SessionFrame]) -> Iterator[tuple[int, SessionFrame | Exception]]:
    """(index, frame) of ``frames``, then (index, the exception) if reading the next one raised."""
    iterator = iter(frames)
    index = 0
    while True:
        try:
            item = next(iterator)
        except StopIteration:
            return
        except Exception as exc:  # a bag reader's BagError, a user's generator failing
            yield index, exc
            return
        yield index, item
        index += 1


def _read_failure(error: Exception) -> bool:
    """Whether the source's exception is a failure to read its input (a damaged or invalid bag, an I/O error)."""
    if isinstance(error, OSError):
        return True
    from ocular_skill.bag.common import BagError  # here: a replay of frames in memory needs no rosbags

    return isinstance(error, BagError)


def _skip_stamp(index: int, stamp: float, skipped: dict[str, int]) -> None:
    """A frame stamped NaN or +-inf skipped (the clock cannot be set to it), as the bag reader skips a message
    whose stamp goes backwards: counted, the first one a warning naming the frame."""
    first = SKIP_STAMP not in skipped
    skipped[SKIP_STAMP] = skipped.get(SKIP_STAMP, 0) + 1
    further = " (further ones are logged at debug level)" if first else ""
    log.log(logging.WARNING if first else logging.DEBUG, "replay: skipping the frame at index %d of the source: "
            "stamped %r, not a finite number of seconds%s", index, stamp, further)
