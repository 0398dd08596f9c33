"""The tree overhead without the timing wrappers: blocks of ticks run bare, sampled by a statistical profiler.

The probe (:mod:`~ocular_skill.evaluation.speed_probe`) times every stage call with a wrapper, and the wrappers cost
the tick more than ``probe_share`` (their cost on a hot no-op) says: cold, between OpenCV and Open3D calls, each
wrapped call's bookkeeping and timer reads, and the caches they take from the code around them. A first experiment
(samples counted at the kernel's 4 ms ticks of CPU time, ``SIGPROF``, the stack classified as below; 10 objects x 10
views, one core) put 9.1 % of the tick outside the stage functions with the wrappers on and 5.4 % with them off.

So ``ocular bench speed`` runs every other block of :data:`BLOCK` ticks bare (:class:`BareBlocks`: the wrappers put
back to the original functions, :meth:`Probe.suspend`), except while learning, where the commit and the index update
after it must be timed. During a bare tick :class:`TickSampler` takes a sample every :data:`INTERVAL_S` of wall time
(``ITIMER_REAL``, armed only during the bare ticks, each resuming the countdown the last left, so short ticks are
sampled as often as long ones; the process's CPU-time timer would do, but while it is armed Linux updates the
process's CPU clock only at scheduler ticks, 4 ms here, which the CPU timer of the timed ticks reads) and files it
by the Python stack it interrupted (only a stack that holds ``inside``, the tick's code: a sample landing in the
bench's own code around the tick is not filed, and its time goes to the next), innermost frame first: inside a stage
function (the code the probe wraps as a stage) is ``stage``; inside a behaviour's ``step()`` but outside its stages
is ``core`` where a frame between the two is the core's (:func:`in_core`: the perception functions, the store, the
types and the clock the behaviours call, e.g. ``describe_colour`` around the colour stage, the learning cycle's
state machine, the vote buffer's length: the same work a pipeline calling the core directly does), else ``glue``
(the behaviours' own code: blackboard reads and writes, checks, feedback); anything else is ``tree`` (py_trees and
the lean nodes, the behaviours' ``update()``). ``core`` is work, as ``stage`` is; before it had a kind of its own
its samples were glue (0.6-0.7 % of the tick at 10 objects x 10 views).

Each sample weighs the bare time since the one before: a sample due during a long C call (an OpenCV or Open3D stage)
is taken when the call returns, in the frame that made it, and the expirations missed meanwhile do not queue, so
counting samples would undercount the stages (two runs of ``ocular bench speed --objects 10 --timer cpu`` on one
core: 9.2 % counted, 6.2 % weighted). Time the process waits for the core in a bare tick goes into the next sample's
weight, wherever that lands (little, on a pinned core of its own). The overhead is (glue + tree) / the sampled time:
the split of the probe's ``tree_overhead_ratio`` and ``outside step()``, without the probe in the tick (the
probe's glue holds the core's functions too, ``core`` here). A
sample costs a walk of the stack, inside the tick time of the bare ticks: 11 us on average, 1.7 % of the bare
ticks' time (19 us, 2.8 %, while code objects were looked up by hash; the first 1500 frames of the 10 x 10 session).

Every other bare block is exact instead of sampled: no profiler, and the wall time inside each behaviour's
``update()`` against the tick's (:class:`UpdateTimer`). What lies outside ``update()`` is py_trees' machinery and the
lean nodes', exactly: the sampler files part of it elsewhere, since Python handles a signal at its next check (often
the entry of a behaviour's ``step()`` just called), and its own handler's time lands in the tick too. In one run
(3000 frames of the 10 x 10 session, one core) the sampler put 3.77 % outside ``step()`` and the same ticks timed
around ``update()`` 4.17 %; exact ticks without the sampler, 3.82 %.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable, Iterable, Set
from pathlib import Path
from types import CodeType, FrameType, TracebackType
from typing import Any

BLOCK = 30
"""Ticks (one second of the session) in a block; blocks alternate between timed and bare."""

INTERVAL_S = 0.0005
"""Seconds between two samples (19 000-23 000 samples over the bare ticks of a 10 x 10 run)."""

KINDS = ("stage", "core", "glue", "tree")

_PACKAGE = Path(__file__).resolve().parent.parent
_NOT_CORE = tuple(str(_PACKAGE / layer) + os.sep for layer in ("behaviours", "tree", "evaluation"))


def in_core(code: CodeType) -> bool:
    """Whether ``code`` is the core's: a module of this package outside the tree layer (``behaviours/``,
    ``tree/``) and the bench (``evaluation/``)."""
    path = code.co_filename
    return path.startswith(str(_PACKAGE) + os.sep) and not path.startswith(_NOT_CORE)


def sampled_overhead(seconds: dict[str, float]) -> float | None:
    """(glue + tree) / the sampled time, from the seconds each kind's samples stand for (``core`` is work, as
    ``stage`` is); None with none."""
    total = sum(seconds.values())
    return (seconds.get("glue", 0.0) + seconds.get("tree", 0.0)) / total if total > 0 else None


class BareBlocks:
    """Which ticks run bare: every other block of :data:`BLOCK` ticks, when the tick before was not learning and
    no commit waits for its index update (:meth:`allow` says so after each tick). The bare blocks alternate between
    sampled ones (:class:`TickSampler`) and exact ones (:class:`UpdateTimer`): ``exact`` says which the last tick
    :meth:`next_is_bare` called bare is."""

    def __init__(self, block: int | None = None) -> None:
        block = BLOCK if block is None else block
        if block < 1:
            raise ValueError(f"block must be >= 1 tick, got {block}")
        self.block, self.index, self.allowed, self.exact = block, 0, False, False

    def next_is_bare(self) -> bool:
        """Whether the coming tick runs bare; counts it."""
        phase = (self.index // self.block) % 4
        bare = self.allowed and phase % 2 == 1
        self.exact = bare and phase == 3
        self.index += 1
        return bare

    def allow(self, allowed: bool) -> None:
        self.allowed = allowed


class TickSampler:
    """A ``SIGALRM`` profiler filing the samples taken between :meth:`start` and :meth:`stop` as stage / glue /
    tree (module docstring); a context manager (installs the handler, then disarms the timer and puts back the
    previous handler). Unix, main thread only, as Python's signal handlers are."""

    def __init__(self, stage_code: Set[CodeType], step_code: Set[CodeType], interval_s: float = INTERVAL_S,
                 inside: CodeType | None = None, core: Callable[[CodeType], bool] = in_core) -> None:
        if not interval_s > 0:
            raise ValueError(f"interval_s must be > 0, got {interval_s}")
        self.stage_code, self.step_code, self.interval_s = frozenset(stage_code), frozenset(step_code), interval_s
        # looked up by identity: hashing a code object hashes its bytecode and constants each time (3.9 us for
        # run_scale's), which at a sample every 0.5 ms and a few dozen frames made the bare ticks slower
        self._stage_ids = frozenset(map(id, self.stage_code))
        self._step_ids = frozenset(map(id, self.step_code))
        self.core = core
        # id(code) -> (code, whether it is the core's); the code is held so that its id is never reused
        self._core_ids: dict[int, tuple[CodeType, bool]] = {}
        self.inside = inside  # a sample whose stack lacks this code (the tick's) is not filed: its time goes on
        self.active = False
        self.ticks = 0  # started, i.e. the ticks sampled
        self.counts = dict.fromkeys(KINDS, 0)
        self.seconds = dict.fromkeys(KINDS, 0.0)  # bare time each kind's samples stand for
        self._previous: Any = None
        self._due = interval_s  # seconds to the next sample, kept across stop() / start()
        self._unsampled = 0.0  # bare seconds since the last sample, up to the last stop()
        self._resumed = 0.0  # perf_counter() at the last start() or sample

    def __enter__(self) -> TickSampler:
        self._previous = signal.signal(signal.SIGALRM, self._on_signal)
        signal.siginterrupt(signal.SIGALRM, False)  # a system call the signal interrupts restarts
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.stop()
        signal.signal(signal.SIGALRM, self._previous if self._previous is not None else signal.SIG_DFL)

    def start(self) -> None:
        """Sample from now on, the first sample when the countdown :meth:`stop` left runs out."""
        self.ticks += 1
        self._resumed = time.perf_counter()
        self.active = True
        signal.setitimer(signal.ITIMER_REAL, self._due, self.interval_s)

    def stop(self) -> None:
        """Stop sampling, keeping the countdown to the next sample."""
        if self.active:
            self.active = False
            left, _ = signal.setitimer(signal.ITIMER_REAL, 0.0, 0.0)
            self._due = left if left > 0 else self.interval_s
            self._unsampled += time.perf_counter() - self._resumed

    def _on_signal(self, _signum: int, frame: FrameType | None) -> None:
        if not self.active:
            return
        kind, inside, core = None, self.inside, False
        stage, step = self._stage_ids, self._step_ids
        while frame is not None:
            code = frame.f_code
            if kind is None:
                key = id(code)
                if key in stage:
                    kind = "stage"
                elif key in step:
                    kind = "core" if core else "glue"
                elif not core:
                    core = self._in_core(code)
            if code is inside or (kind is not None and inside is None):
                break
            frame = frame.f_back
        else:
            if inside is not None:
                return  # between start() and the tick, or after it: the time waits for a sample in the tick
        kind = kind or "tree"
        now = time.perf_counter()
        weight, self._unsampled, self._resumed = self._unsampled + now - self._resumed, 0.0, now
        self.counts[kind] += 1
        self.seconds[kind] += weight

    def _in_core(self, code: CodeType) -> bool:
        known = self._core_ids.get(id(code))
        if known is None:
            known = self._core_ids[id(code)] = (code, self.core(code))
        return known[1]

    @property
    def samples(self) -> int:
        return sum(self.counts.values())

    def shares(self) -> dict[str, float] | None:
        """Each kind's share of the sampled time, None before the first sample."""
        total = sum(self.seconds.values())
        return {k: v / total for k, v in self.seconds.items()} if total > 0 else None

    def overhead_ratio(self) -> float | None:
        """(glue + tree) / sampled time: the tick outside the stage functions and the core's; None before the first
        sample."""
        shares = self.shares()
        return None if shares is None else shares["glue"] + shares["tree"]


class UpdateTimer:
    """The time of the ticks it is started for, and of it the time inside the behaviours' ``update()`` (wall clock,
    ``clock``): the rest is py_trees' machinery and the lean nodes', measured exactly and without the profiler.

    :meth:`start` puts a timing wrapper on each node's ``update`` (an instance attribute, so the tree's code is
    untouched; two clock reads and a frame a call) and starts the tick's clock, :meth:`stop` stops it and takes the
    wrappers off. The node's own ``update()`` then runs inside its wrapper, with the behaviour's checks and its
    ``step()``, so ``outside_ratio`` is the share a pipeline calling the behaviours directly would not spend.

    A node with ``read`` and ``write`` (an :class:`~ocular_skill.behaviours.base.OcularBehaviour`) gets a wrapper on
    ``write`` too, which times freeing the value the write overwrites (``release_s``): the previous tick's frame,
    ROI and features, freed where a behaviour clears or replaces its output. A pipeline calling the stages directly
    frees the same data when it rebinds its variables, so that time is the work's, not the tree's; the profiler files
    it as glue, because the free runs in the C code under the write's line. The wrapper's own read of the old value
    (the behaviour's ``read``: a write key is readable through the client's route) adds about a microsecond a write
    to the time inside ``update()``."""

    def __init__(self, nodes: Iterable[Any], clock: Callable[[], float] = time.perf_counter) -> None:
        self.nodes, self.clock = list(nodes), clock
        self.ticks, self.seconds, self.in_update_s, self.release_s = 0, 0.0, 0.0, 0.0
        self._started: float | None = None
        self._own: list[dict[str, Any]] = []  # each node's own instance update / write (a stub, a spy), put back

    def start(self) -> None:
        """Time the coming tick (ending one still going on first)."""
        self.stop()
        clock = self.clock

        def timed(update: Callable[[], Any]) -> Callable[[], Any]:
            def update_timed() -> Any:
                t0 = clock()
                try:
                    return update()
                finally:
                    self.in_update_s += clock() - t0
            return update_timed

        def releasing(write: Callable[[str, Any], None], read: Callable[[str], Any]) -> Callable[[str, Any], None]:
            def write_timed(key: str, value: Any) -> None:
                try:
                    old = read(key)
                except Exception:  # not readable here: the write itself decides what happens
                    old = None
                write(key, value)
                t0 = clock()
                del old  # the overwritten value is freed here unless something else still holds it
                self.release_s += clock() - t0
            return write_timed

        self._own = []
        for node in self.nodes:
            own = vars(node)
            self._own.append({name: own.get(name) for name in ("update", "write")})
            node.update = timed(node.update)
            if callable(getattr(node, "write", None)) and callable(getattr(node, "read", None)):
                node.write = releasing(node.write, node.read)
        self.ticks += 1
        self._started = clock()

    def stop(self) -> None:
        """End the tick :meth:`start` began (nothing when none is going on)."""
        if self._started is None:
            return
        self.seconds += self.clock() - self._started
        self._started = None
        for node, own in zip(self.nodes, self._own, strict=True):
            for name, attribute in own.items():
                if attribute is not None:
                    setattr(node, name, attribute)
                elif name in vars(node):
                    delattr(node, name)  # the class's method again

    @property
    def outside_ratio(self) -> float | None:
        """The share of the timed ticks outside the behaviours' ``update()``; None before a tick."""
        return 1.0 - self.in_update_s / self.seconds if self.seconds > 0 else None

    @property
    def release_ratio(self) -> float | None:
        """The share of the timed ticks spent freeing the values the behaviours' writes overwrote; None before a
        tick."""
        return self.release_s / self.seconds if self.seconds > 0 else None


class ModeSplit:
    """The bare ticks' sampled and exact figures, split by each tick's mode (``recognise``, ``idle``, and
    ``learn`` for a tick in which learning began, the only learn ticks run bare): an idle tick
    does a fifth of a recognise tick's work with as many nodes ticked, so the share of the whole run hides what the
    tick that fills the budget pays.

    :meth:`add` files what ``sampler`` (:class:`TickSampler`) and ``updates`` (:class:`UpdateTimer`) gathered since
    its last call under the mode of the bare tick just run. A sample's weight can hold the tail of the bare tick
    before it, so at a change of mode up to one sampling interval goes to the other mode; modes come in runs of
    seconds (a recognise interval, an empty hand), so that is rare."""

    def __init__(self, sampler: TickSampler, updates: UpdateTimer) -> None:
        self.sampler, self.updates = sampler, updates
        self.sampled_s: dict[str, dict[str, float]] = {}  # mode -> kind -> seconds
        self.samples: dict[str, int] = {}  # mode -> samples
        self.exact: dict[str, dict[str, float]] = {}  # mode -> ticks, seconds, in_update_s
        self._last = self._totals()

    def _totals(self) -> tuple[dict[str, float], int, dict[str, float]]:
        u = self.updates
        exact = {"ticks": u.ticks, "seconds": u.seconds, "in_update_s": u.in_update_s, "release_s": u.release_s}
        return dict(self.sampler.seconds), self.sampler.samples, exact

    def add(self, mode: str) -> None:
        """File the figures gathered since the last call under ``mode``: call it after each bare tick."""
        now = self._totals()
        (sampled, samples, exact), (sampled_0, samples_0, exact_0) = now, self._last
        kinds = self.sampled_s.setdefault(mode, dict.fromkeys(KINDS, 0.0))
        for kind, seconds in sampled.items():
            kinds[kind] += seconds - sampled_0[kind]
        self.samples[mode] = self.samples.get(mode, 0) + samples - samples_0
        timed = self.exact.setdefault(mode, dict.fromkeys(exact, 0.0))
        for key, value in exact.items():
            timed[key] += value - exact_0[key]
        self._last = now

    def ratios(self) -> dict[str, dict[str, float | None]]:
        """Per mode: ``sampled_overhead_ratio`` ((glue + tree) / sampled time) and the ``samples`` it rests on,
        ``outside_update_ratio`` (outside the behaviours' ``update()``, exactly), ``release_ratio`` (freeing
        overwritten values, exactly; see :class:`UpdateTimer`) and ``exact_ticks``; a ratio with nothing measured is
        None. A learn tick runs bare only where learning begins, a few a session: its ratios rest on a few dozen
        samples and a handful of ticks."""
        out: dict[str, dict[str, float | None]] = {}
        for mode in sorted(set(self.sampled_s) | set(self.exact)):
            kinds, timed = self.sampled_s.get(mode, {}), self.exact.get(mode, {})
            seconds = timed.get("seconds", 0.0)
            out[mode] = {
                "sampled_overhead_ratio": sampled_overhead(kinds),
                "samples": self.samples.get(mode, 0),
                "outside_update_ratio": 1.0 - timed["in_update_s"] / seconds if seconds > 0 else None,
                "release_ratio": timed["release_s"] / seconds if seconds > 0 else None,
                "exact_ticks": int(timed.get("ticks", 0)),
            }
        return out
