"""``replay(source, tree=...)``: tick a tree against recorded or synthetic frames through the replay driver.

The frames go through :class:`ocular_skill.replay.driver.Replayer`, the loop ``ocular replay`` and
``ocular demo`` run; this module only turns what a test has (a bag path, a synthetic session, a list of frames,
a tree file, a builder or a tree already built) into what the driver needs.
"""

from __future__ import annotations

import math
import numbers
import os
import shutil
import tempfile
import weakref
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, get_args

from ocular_skill.config import OcularConfig
from ocular_skill.replay.driver import (
    Replayer,
    ReplayRefused,
    ReplayResult,
    Speed,
    StepInfo,
    TreeSpec,
    clear_skill_keys,
    context_of,
    make_tree,
    replay_context,
)
from ocular_skill.session import SessionFrame, as_session_frames, learning_matched

if TYPE_CHECKING:
    import py_trees


class _Source:
    """Frames to replay plus what the source implies: default labels and, for a synthetic session, its
    learning script (views, view interval)."""

    def __init__(self, frames: Iterable[SessionFrame], *, labels: tuple[str, ...] = (),
                 learning: tuple[int, float] | None = None, reader: Any = None) -> None:
        self.frames, self.labels, self.learning, self.reader = frames, labels, learning, reader


def _is_synthetic(source: Any) -> bool:
    return hasattr(source, "object_names") and hasattr(source, "views") and callable(getattr(source, "frames", None))


def open_source(source: Any, config: OcularConfig | None = None) -> _Source:
    """Resolve ``source``: a bag path, a synthetic session (from ``generate_session``, a
    :class:`~ocular_skill.testing.sessions.RenderedSession`, or a mapping of ``generate_session`` arguments),
    anything with ``frames()`` (a :class:`~ocular_skill.bag.reader.BagReader`), or an iterable of frames.

    A bag is opened for ``config`` (default :class:`OcularConfig`) as ``ocular replay`` opens it
    (:meth:`~ocular_skill.bag.reader.BagReader.for_config`: ``config.sync``, ``config.skeleton.source``)."""
    if isinstance(source, str | os.PathLike):
        from ocular_skill.bag.reader import BagReader

        reader = BagReader.for_config(Path(source), config if config is not None else OcularConfig())
        return _Source(reader.frames(), reader=reader)
    if isinstance(source, Mapping):
        from ocular_skill.sim.session import generate_session

        source = generate_session(**source)
    if _is_synthetic(source):
        return _Source(source.frames(), labels=tuple(source.object_names),
                       learning=(int(source.views), float(source.view_interval)))
    if callable(getattr(source, "frames", None)):
        return _Source(as_session_frames(source.frames()), reader=source)
    if isinstance(source, Iterable):
        return _Source(as_session_frames(source))
    raise TypeError(f"replay: cannot read frames from {type(source).__name__}; pass a bag path, a synthetic "
                    "session, or an iterable of SessionFrame / (frame, skeleton) items")


class TemporaryStore:
    """The directory of a store made for one replay (``ReplayResult.workdir``): removed by :meth:`cleanup`, or
    when the result holding it is garbage-collected, or at interpreter exit, whichever comes first. Unlike
    ``tempfile.TemporaryDirectory`` the implicit removal is silent, so a suite run with ``filterwarnings = error``
    sees no ``ResourceWarning``."""

    def __init__(self) -> None:
        self.name = tempfile.mkdtemp(prefix="ocular-replay-store-")
        self._finalizer = weakref.finalize(self, shutil.rmtree, self.name, ignore_errors=True)

    def cleanup(self) -> None:
        """Remove the directory now (again: nothing)."""
        self._finalizer()

    def __repr__(self) -> str:
        return f"TemporaryStore({self.name!r}{'' if self._finalizer.alive else ', removed'})"


def _store_of(store: Any) -> tuple[Any, TemporaryStore | None]:
    """An ObjectStore from ``store`` (a store, a directory, or None: a fresh temporary directory)."""
    from ocular_skill.store import ObjectStore

    if store is None:
        tmp = TemporaryStore()
        return ObjectStore(tmp.name), tmp
    if isinstance(store, str | os.PathLike):
        return ObjectStore(Path(store)), None
    return store, None


def _at_configured_directory(store: Any, config: OcularConfig) -> bool:
    """Whether ``store`` is the one at ``config.store.directory``: what setting a tree up without a store gives
    it (``ensure_store``), the user's real objects, never what a replay learns into unless ``store=`` says so."""
    directory = getattr(store, "directory", None)
    if directory is None:
        return False
    mine = Path(config.store.directory).expanduser().resolve()
    return bool(Path(directory).expanduser().resolve() == mine)


def _built_store(context: Any, store: Any) -> tuple[Any, TemporaryStore | None]:
    """The store a built tree's replay learns into: ``store=`` if given, else the skill's own unless that is the
    configured directory (the tree was set up without one: ``ensure_store`` made it), else a temporary one."""
    current = context.store
    if store is not None:
        if current is not None and store is not current and not _at_configured_directory(current, context.config):
            where = getattr(current, "directory", current)
            raise ValueError(f"replay: the tree's skill already has a store ({where}); store= would be ignored: "
                             "build the skill without one, or leave store= out")
        return _store_of(store)
    if current is None or _at_configured_directory(current, context.config):
        return _store_of(None)
    return current, None


SPEEDS: tuple[str, ...] = get_args(Speed)
"""The accepted ``speed=`` values: ``max`` (as fast as the tree runs) and ``realtime`` (the recorded pace)."""


def _labels_of(labels: Any) -> tuple[str, ...] | None:
    """``labels=`` as a tuple of names (None: the source's); a clear error naming what is not a name."""
    if labels is None:
        return None
    if isinstance(labels, str):
        return (labels,)
    if isinstance(labels, bytes | Mapping) or not isinstance(labels, Iterable):
        raise TypeError(f"replay: labels= must be a name or a list of names (str) for the objects learned, in "
                        f"order; got {type(labels).__name__} {labels!r}")
    names = tuple(labels)
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise TypeError(f"replay: labels[{i}] is {type(name).__name__} {name!r}, not a name (str)")
    return names


def _check_arguments(speed: Any, until: Any) -> None:
    if not isinstance(speed, str) or speed not in SPEEDS:
        raise ValueError(f"replay: speed= must be one of {', '.join(map(repr, SPEEDS))} ('max': as fast as the "
                         f"tree runs, 'realtime': the recorded pace); got {speed!r}")
    # numbers.Real: a numpy number (an until computed from an array of stamps) is one; a bool is not meant as one
    if until is not None and (isinstance(until, bool) or not isinstance(until, numbers.Real)
                              or math.isnan(until) or until < 0):
        raise ValueError(f"replay: until= must be None or a number of seconds >= 0 (replay the first until "
                         f"seconds of the source); got {type(until).__name__} {until!r}")


def replay(
    source: Any,
    tree: TreeSpec = None,
    *,
    config: OcularConfig | None = None,
    store: Any = None,
    labels: Iterable[str] | str | None = None,
    registry: Any = None,
    namespace: str = "/ocular",
    speed: Speed = "max",
    until: float | None = None,
    on_step: Callable[[StepInfo], None] | None = None,
) -> ReplayResult:
    """Tick ``tree`` once per frame of ``source`` (the clock set to each stamp) and return what it did.

    ``source``: a rosbag2 bag (path), a synthetic session (``generate_session(...)``, the ``ocular_session``
    fixture, or a dict of ``generate_session`` arguments), a ``BagReader``, or any iterable of
    :class:`~ocular_skill.session.SessionFrame` / ``(frame, skeleton[, truth])`` / ``RGBDFrame``.

    ``tree``: None (``trees/ocular.yaml``), a YAML tree file (node types from ``registry``, default: the global
    registry with the ``ocular_skill.behaviours`` entry points), a builder ``f(context) -> root`` given the
    replay's context (use :func:`ocular_skill.tree.subtree.build_subtree` for the skill inside your tree), or
    a tree already built around a skill made with ``clock=ManualClock(), source=LatestFrameSource()``.

    ``config`` (not with a built tree) defaults to :class:`~ocular_skill.config.OcularConfig`; a synthetic
    session sets ``learning.views`` / ``view_interval`` to what it was scripted with. A bag is read as
    ``ocular replay --config`` reads it: with ``config.sync`` (the tree's config for a built tree), and without a
    skeleton topic when ``skeleton.source`` is ``depth`` or ``auto``. ``store``: an ``ObjectStore``, a directory,
    or None for a fresh temporary one (:class:`TemporaryStore`, ``result.workdir``: removed with the result). A
    built tree learns into its skill's own store, except one at ``config.store.directory`` (what setting the tree
    up without a store gives it: the user's real objects), which is replaced by a temporary one for the run
    unless ``store=`` names it; the tree gets its own store back afterwards. ``labels`` name the objects learned,
    in order (default: a synthetic session's object names, else ``object_<n>``). ``speed``: ``"max"`` or
    ``"realtime"``. ``until``: replay only the first ``until`` seconds (a real number, numpy's too; counted from
    the first frame stamped a finite time). ``on_step`` is called after every tick. However the run ends, the
    blackboard keys the skill wrote are unset afterwards (:func:`~ocular_skill.replay.driver.clear_skill_keys`: a
    label the run did not use would name the next tree's first object); the result keeps what it observed. A
    replay refused before it runs (its arguments, a built tree's store or clock) leaves the blackboard alone.
    """
    names = _labels_of(labels)
    _check_arguments(speed, until)
    built = tree if isinstance(tree, _behaviour_type()) else None
    if built is not None and config is not None:
        raise ValueError("replay: config= applies to a tree replay builds; a built tree has its context's "
                         "config (pass it to create_subtree, or pass tree as a builder)")
    built_context = context_of(built) if built is not None else None
    src = open_source(source, built_context.config if built_context is not None else config)
    if until is not None:
        src.frames = frames_until(src.frames, until)
    if built is not None and built_context is not None and src.learning is not None:
        _check_learning(built_context.config, *src.learning)
    tmp: TemporaryStore | None = None
    root: Any = None
    context: Any = None
    own_store: Any = None
    started = False  # the driver ran (it clears the skill's keys first): a refused replay leaves the keys alone
    try:
        if built is not None and built_context is not None:
            root, context = built, built_context
            own_store = context.store
            context.store, tmp = _built_store(context, store)
        else:
            config = config if config is not None else OcularConfig()
            if src.learning is not None:
                config = learning_matched(config, *src.learning)
            object_store, tmp = _store_of(store)
            context = replay_context(config, object_store, namespace=namespace)
            root = make_tree(tree, context, registry=registry)
        run_labels = names if names is not None else src.labels
        replayer = Replayer(root, context, labels=run_labels)
        started = True
        try:
            result = replayer.run(src.frames, speed=speed, on_step=on_step)
        except ReplayRefused:  # the recording starts before the tree's clock: nothing ticked, the keys stay
            started = False
            raise
    except BaseException as exc:
        held = getattr(exc, "result", None)  # ReplayInterrupted / ReplayAborted: what the frames so far gave
        if tmp is not None:
            if isinstance(held, ReplayResult):
                held.workdir = tmp
            else:
                tmp.cleanup()
        raise
    finally:
        if started:
            clear_skill_keys(root, context.namespace)
        if built is not None and tmp is not None:
            context.store = own_store  # never a directory that goes with the result
    result.workdir = tmp
    skipped = getattr(src.reader, "skipped", None)
    if skipped:  # the source's drops first, then the replay's own (frames it could not tick)
        result.skipped = {**dict(skipped), **result.skipped}
    return result


def _behaviour_type() -> type[py_trees.behaviour.Behaviour]:
    import py_trees

    return py_trees.behaviour.Behaviour


def _check_learning(config: OcularConfig, views: int, view_interval: float) -> None:
    got = (config.learning.views, config.learning.view_interval)
    if got != (views, view_interval):
        raise ValueError(
            f"replay: the synthetic session is scripted for {views} views {view_interval:g} s apart, but the tree's "
            f"skill learns {got[0]} views {got[1]:g} s apart; build it with "
            f"config=learning_matched(config, {views}, {view_interval:g}) (ocular_skill.testing), or pass tree as "
            "a builder f(context) and replay sets it")


def frames_until(frames: Iterable[SessionFrame], t: float) -> Iterator[SessionFrame]:
    """The frames of the first ``t`` seconds (since the first frame stamped a finite time): replay a prefix of a
    session. A frame stamped NaN or +-inf is passed through, wherever it is, for the driver to skip and report
    (it has no place in time: it neither starts the prefix nor ends it)."""
    t0 = None
    for item in frames:
        stamp = item.frame.stamp
        if math.isfinite(stamp):
            t0 = stamp if t0 is None else t0
            if stamp - t0 >= t - 1e-9:
                return
        yield item
