"""LearningCycle: learn a new object from timed views of it (a thin layer over
:mod:`ocular_skill.perception.learning`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from types import ModuleType
from typing import Any

from py_trees.common import Status

from ocular_skill.behaviours import ensure_store, perception
from ocular_skill.behaviours.base import BehaviourFailure, OcularBehaviour, Param, is_strict
from ocular_skill.behaviours.lean import INVALID
from ocular_skill.events import EventKind
from ocular_skill.perception.gesture import GestureState
from ocular_skill.perception.learning import LearningCore, LearningProgress
from ocular_skill.perception.roi import Roi
from ocular_skill.store import ObjectModel, sanitise_name
from ocular_skill.tree.registry import register
from ocular_skill.types import RGBDFrame, Sighting

SET_UP_AGAIN = "the tree was set up again (a new run starts afresh)"
"""The abort reason of a cycle still capturing when ``setup()`` runs again (:meth:`LearningCycle.reset`)."""

STOPPED_BY_PARENT = "stopped by its parent (a higher-priority branch or the tree being halted)"
"""The abort reason of a cycle stopped by a plain ``terminate(INVALID)``: who stopped it and why is not known here."""

AUTO_NAME_TRIES = 5
"""Next free names an automatically named cycle tries when its commit finds the name taken (another process
sharing the store committed an object of that name since this cycle started) before it aborts."""


@register("LearningCycle")
class LearningCycle(OcularBehaviour):
    """Capture ``views`` views of a newly shown object ``view_interval`` seconds apart, then store it at once.

    Start: when the held gesture turns to LEARN from RECOGNISE (through a tracking gap too), or when the very
    first held gesture is LEARN. A LEARN gesture re-acquired after a gap in LEARN is the same gesture and starts
    nothing. The object is named by ``pending_label`` if set (then cleared; the CLI or a ROS topic sets it),
    else ``store.next_free_name(config.learning.name_prefix)``; an existing name is replaced at the commit. A label
    taken by a cycle that then aborts (timeout, failed commit, stopped, the tree set up again) is put back in
    ``pending_label`` for the next cycle, unless a new label was set meanwhile (``pending_label`` not None then); a
    label refused at the start is dropped (the warning of ``learn_started`` says why). An automatic name another
    process sharing the store took meanwhile (its commit found the file there) is not the capture's end: the commit
    is retried under the next free name, up to :data:`AUTO_NAME_TRIES` times, and ``learn_finished`` and the
    feedback say so (a label's name is the user's choice: that commit fails, the label given back).

    Capture (rules in :mod:`ocular_skill.perception.learning`): a view is taken on a frame whose ``roi_3d`` is valid
    with at
    least ``config.learning.min_points`` points (before downsampling) and whose ``features_2d`` have at least
    ``config.learning.min_keypoints`` keypoints, both from this frame; the first view as soon as that holds
    after the start, each next one at the first such frame at or after the previous view + ``view_interval``
    on the injected clock. Every view comes from a frame no earlier view of the object came from (by its stamp): a
    frozen camera, whose last frame the source keeps handing out (or whose driver publishes it again), gives one
    view, not several. A view needs 3D descriptors of its own frame: when the rate-limited
    ``Descriptors3D`` skipped it, this behaviour computes them for that frame itself. With ``config.orb.mirror_views``
    (the cross-session profile) a view also keeps the ORB features of its frame's crop mirrored left-right
    (:func:`~ocular_skill.perception.pipeline.describe_mirrored`, one more ORB extraction on the capture tick), so
    it waits for that frame's ``roi_2d`` too. Views are kept in memory
    only; the finished object is written with one ``store.commit``, so nothing half-learned reaches the disk.

    Each view's crop (``roi_2d`` of its frame) is re-rendered as synthetic sightings
    (:mod:`ocular_skill.perception.sightings`; ``pipeline.sightings_per_view``: ``config.vote.calibration_sightings``
    spread over the views), stored with the object view-major: an object learned from one view has no second view
    the calibration could hold out to weigh the cues, and a held-out view's sightings give the calibration's ORB
    floors. They are described one per tick on the ticks that capture no view (a sighting costs about a frame's 2D
    descriptors: 4-13 ms at 128-300 px crops): between views, and after the last one until all are; the commit
    follows on the next tick. None when the store is not calibrated, and none at all when a view's crop is missing
    or cannot be re-rendered.

    Once started a cycle runs to completion whatever the gesture does (the person may bring the arm in to turn
    the object). It aborts, writing nothing, when ``timeout`` seconds pass without all views, when it is stopped
    (``terminate(INVALID)``: a higher-priority branch took over, the tree was halted, the node deactivated; the
    reason says which when whoever stopped it told, see :func:`stop_with_reason`), when the tree is set up again
    (:meth:`reset`: a new run starts afresh, :data:`SET_UP_AGAIN`), when the clock goes back (a looped bag, a
    simulator reset: :mod:`~ocular_skill.behaviours.timebase`, the reason says by how much), or when the commit
    fails. A LEARN gesture after
    it ended starts the next object.

    Status: RUNNING while capturing, SUCCESS on the commit tick, FAILURE otherwise (feedback "idle" when no
    cycle is active, so a parent Selector falls through to recognition; the reason on the tick it aborts). A tick
    of a capturing cycle that raised (production mode) is RUNNING too, with the exception as feedback and counted
    in ``exceptions``: it took no view, and the cycle goes on until its views or its timeout.

    Events (``context.emit``): ``learn_started`` (name, views=0, total), ``view_captured`` (name, views,
    captured, total, stamp), ``learn_finished`` (name, views, total; ``renamed_from`` and ``warning`` when the
    automatic name was taken, above), ``learn_aborted`` (name, views, total, reason).

    Blackboard:
        * ``gesture`` [r]: :class:`~ocular_skill.perception.gesture.GestureState`
        * ``frame`` [r]: :class:`~ocular_skill.types.RGBDFrame` (its stamp identifies "this frame")
        * ``roi_3d`` [r]: :class:`~ocular_skill.perception.roi.Roi`
        * ``roi_2d`` [r]: :class:`~ocular_skill.perception.roi.Roi` with the crop (the sightings; the mirrored view)
        * ``features_2d`` [r]: :class:`~ocular_skill.perception.pipeline.Features2D`
        * ``features_3d`` [r]: :class:`~ocular_skill.perception.pipeline.Features3D` (possibly of an older frame)
        * ``pending_label`` [w]: name for the next object (str or None), read and cleared when a cycle takes it,
          written back when that cycle aborts (above)
          (write access, which reads too, so others can still set it)
        * ``learning`` [w]: :class:`~ocular_skill.perception.learning.LearningProgress`

    Parameters:
        * ``views`` (int, default ``config.learning.views``): views per object
        * ``view_interval`` (float, default ``config.learning.view_interval``): seconds between views
        * ``timeout`` (float, default ``config.learning.timeout``): seconds before an unfinished cycle aborts
    """

    PARAMS = {
        "views": Param(int | None, None, "views per object (None: config.learning.views)", "learning.views"),
        "view_interval": Param(float | None, None, "seconds between views (None: config.learning.view_interval)",
                               "learning.view_interval"),
        "timeout": Param(float | None, None, "seconds before an unfinished cycle aborts (None: config)",
                         "learning.timeout"),
    }
    KEYS = {
        "gesture": "r",
        "frame": "r",
        "roi_3d": "r",
        "roi_2d": "r",
        "features_2d": "r",
        "features_3d": "r",
        "pending_label": "w",  # read and cleared; plain write access (which reads too), not the exclusive "rw",
        # so the CLI, a ROS topic or a SetBlackboardVariable node can still set it
        "learning": "w",
    }
    NEEDS_SETUP = True  # the perception module and the store come from setup()
    core: LearningCore  # the cycle's state machine, made afresh by reset()

    def configure(self) -> None:
        cfg = self.context.config.learning
        self._settings = {"views": self.param_or("views", cfg.views),
                          "interval": self.param_or("view_interval", cfg.view_interval),
                          "timeout": self.param_or("timeout", cfg.timeout)}
        LearningCore(**self._settings)  # validates: a bad value fails when the tree is built, not mid-run
        self._perception: ModuleType | None = None
        self.stop_reason: str | None = None
        """The abort reason of the next ``terminate(INVALID)`` (set by :func:`stop_with_reason`); None: a parent's."""

    def reset(self) -> None:
        """A fresh cycle state (in ``__init__`` and at every ``setup()``): a cycle still capturing from the last run is
        aborted (:data:`SET_UP_AGAIN`; its views are not this run's), the gesture history forgotten (the first held
        gesture of the run being LEARN starts a cycle, as in a new tree)."""
        old: LearningCore | None = getattr(self, "core", None)  # None in __init__ (no blackboard client yet)
        if old is not None and old.capturing:
            self._end_cycle(SET_UP_AGAIN)  # (setup(): the blackboard client exists; __init__ never gets here)
        self.core = LearningCore(**self._settings)
        self._last_held: str | None = None
        self._used: set[float] = set()  # stamps of the frames this cycle's views came from
        self._progress: LearningProgress | None = None  # the core's progress since its last change (None: changed)
        self._sightings: list[Iterator[Sighting]] | None = None  # per view, describes the sightings of its crop
        self._seen: list[list[Sighting]] = []  # per view, its sightings described so far
        self._label: str | None = None  # the pending_label the capturing cycle took (given back if it aborts)
        self._auto_named = False  # the capturing cycle's name is store.next_free_name's (no label)

    def restart(self, reason: str) -> None:
        """The run restarts mid-tick (:func:`~ocular_skill.behaviours.timebase.restart_run`: the clock went back): a
        capturing cycle aborts with ``reason`` (its label given back), the rest as :meth:`reset`; the aborted cycle
        stays the one ``learning`` shows, with its reason."""
        if self.core.capturing:
            self._abort(reason)
        last = self.core
        self.reset()
        if last.state == "aborted":
            self.core = last

    def prepare(self, **kwargs: object) -> None:
        ensure_store(self.context).load_all()  # read the directory now, not inside the first learning tick
        self._perception = perception()
        # no progress of this run yet (Descriptors2D reads it before this behaviour's first tick; the blackboard is
        # process-global, so it would otherwise see the last run's cycle)
        self.write("learning", None)

    # -- tick -------------------------------------------------------------------------------------------
    def step(self) -> Status:
        now = self.clock_now()  # a jump back restarts the run (behaviours.timebase)
        core = self.core
        started = self._gesture_starts_learning(self.read("gesture"))
        if core.capturing and core.expired(now):
            return self._abort(f"timeout: {len(core.views)}/{core.total} views in {core.timeout:g} s")
        if not core.capturing:
            if not started:
                self._publish_progress()
                return self.fail("idle")
            self._start(now)
        try:  # zero cost without an exception (Python 3.11)
            return self._step_capturing(now, core)
        except Exception as exc:
            return self._survive(exc)

    def _step_capturing(self, now: float, core: LearningCore) -> Status:
        captured = len(core.views)
        why = self._try_capture(now)
        # a view's sightings start on the tick after the view's, so no tick describes both
        fresh = len(core.views) > captured
        if core.complete:
            if (self._sightings is not None and fresh) or self._describe_sighting():
                self._publish_progress()
                self.defer_feedback("'{}': {}/{} views; {}/{} sightings of their crops described", core.name,
                                    len(core.views), core.total, sum(map(len, self._seen)),
                                    self._perception.wants_sightings(self.context.config, core.total))  # type: ignore[union-attr]
                return Status.RUNNING
            return self._commit()
        if not fresh:
            self._describe_sighting()
        self._publish_progress()
        self.defer_feedback("'{}': {}/{} views; {}", core.name, len(core.views), core.total, why)
        return Status.RUNNING

    def _survive(self, exc: Exception) -> Status:
        """An unexpected exception in a capturing tick (production mode): counted and logged as the base class does,
        but RUNNING: this tick took no view and the cycle goes on until its views or its timeout. A FAILURE would
        make the parent Sequence stop the cycle on the next tick, every captured view lost "stopped by its parent".
        A :class:`BehaviourFailure` likewise, as the feedback. Strict mode (but for a BehaviourFailure), or no cycle
        capturing: raised (the base class's handling)."""
        if not self.core.capturing or (is_strict() and not isinstance(exc, BehaviourFailure)):
            raise exc
        if isinstance(exc, BehaviourFailure):  # an expected failure of this tick: said, not counted
            self.feedback_message = str(exc)
            return Status.RUNNING
        self._count_exception(exc)
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status is INVALID and self.core.capturing:  # the global: stopped twice a tick (lean.py)
            self._abort(self.stop_reason or STOPPED_BY_PARENT)

    # -- steps ------------------------------------------------------------------------------------------
    def _gesture_starts_learning(self, gesture: Any) -> bool:
        """True on the tick the held gesture turns to learn from recognise (or is the first held, learn)."""
        if not isinstance(gesture, GestureState) or gesture.held == "none":
            return False  # a gap: remember the last held gesture across it
        previous, self._last_held = self._last_held, gesture.held
        return gesture.held == "learn" and previous != "learn"

    def _start(self, now: float) -> None:
        store = ensure_store(self.context)
        label, warning = self.read("pending_label"), ""
        name = self._label = None
        if label is not None:
            self.write("pending_label", None)  # consumed, valid or not
            try:
                name = sanitise_name(label)
                clash = [n for n in store.names() if n != name and n.casefold() == name.casefold()]
                if clash:  # the commit would refuse it after all views were taken: refuse it now
                    raise ValueError(f"differs from the existing object '{clash[0]}' only in case")
                store.check_writable(name)  # likewise a file the store skipped at load under that name
            except (ValueError, FileExistsError) as exc:
                name = None
                warning = f"pending_label {label!r} rejected: {exc}"
                self.logger.warning(f"{self.name}: {warning}")
        if name is not None:
            self._label = label
        else:
            name = store.next_free_name(self.context.config.learning.name_prefix)
        self._auto_named = self._label is None
        self.core.start(name, now)
        self._progress = None
        self._used = set()
        wanted = self._perception is not None and self._perception.wants_sightings(self.context.config, self.core.total)
        self._sightings, self._seen = ([] if wanted else None), []
        data: dict[str, Any] = {"name": name, "views": 0, "total": self.core.total}
        if warning:
            data["warning"] = warning
        self.context.emit(EventKind.LEARN_STARTED, **data)

    def _try_capture(self, now: float) -> str:
        """Take a view if one is due and this frame is usable; returns what happened (for the feedback)."""
        core = self.core
        if not core.due(now):
            if core.next_due is None:  # step() started the cycle, which sets next_due
                raise RuntimeError("learning: capturing without a next view time")
            return f"next view in {core.next_due - now:.2f} s"
        frame = self.read("frame")
        if not isinstance(frame, RGBDFrame):
            return "waiting for a frame"
        roi = self.read("roi_3d")
        if not isinstance(roi, Roi) or not roi.valid or roi.stamp != frame.stamp:
            return "waiting for a valid ROI"
        cfg = self.context.config
        if roi.n_points_raw < cfg.learning.min_points:
            return f"ROI has {roi.n_points_raw} points < {cfg.learning.min_points}"
        p = self._perception
        if p is None:
            raise RuntimeError("learning: the perception module is set in setup(); setup() was not called")
        f2d = self.read("features_2d")
        if not isinstance(f2d, p.Features2D) or f2d.stamp != frame.stamp:
            return "waiting for 2D descriptors of this frame"
        if f2d.orb is None or f2d.orb_frame != frame.stamp:
            return "waiting for ORB features of this frame"  # interleaving: none this tick, or the last frame's
        if len(f2d.orb) < cfg.learning.min_keypoints:
            return f"{len(f2d.orb)} keypoints < {cfg.learning.min_keypoints}"
        f3d = self.read("features_3d")
        if not isinstance(f3d, p.Features3D) or f3d.stamp != frame.stamp:
            f3d = p.describe_3d(roi, cfg, frame.stamp)  # the rate limiter skipped this frame; a view needs both
        if f3d.shape.shape[0] == 0:
            return "no 3D descriptors on this frame"
        if frame.stamp in self._used:
            return f"waiting for a new frame: the camera repeats the frame stamped {frame.stamp:.3f}, already a view"
        crop = self.read("roi_2d")
        crop_ok = isinstance(crop, Roi) and crop.has_crop and crop.stamp == frame.stamp
        if cfg.orb.mirror_views and not crop_ok:
            return "waiting for the 2D crop of this frame (orb.mirror_views)"
        mirrored = p.describe_mirrored(crop, cfg) if crop_ok else None
        core.add_view(p.make_view(f2d, f3d, frame.stamp, mirrored), now)
        self._progress = None
        self._used.add(frame.stamp)
        if self._sightings is not None:
            if crop_ok:
                seed = int(frame.stamp * 1000) % 2**32
                self._sightings.append(p.iter_sightings(crop.crop, crop.mask, cfg, seed=seed))
                self._seen.append([])
            else:  # the sightings are per view: without this one's, none
                self._sightings, self._seen = None, []
        n = len(core.views)
        self.context.emit(EventKind.VIEW_CAPTURED, name=core.name, views=n, captured=n, total=core.total,
                          stamp=frame.stamp)
        return f"view {n} captured"

    def _describe_sighting(self) -> bool:
        """Describe the next sighting still wanted of a captured view's crop (views in order); False when none is
        (after the last view: the commit is due). A crop the sightings cannot use is logged and the object stored
        without any."""
        if self._sightings is None:
            return False
        per = self._perception.sightings_per_view(self.context.config, self.core.total)  # type: ignore[union-attr]
        todo = next((i for i, seen in enumerate(self._seen) if len(seen) < per), None)
        if todo is None:
            return False
        try:
            self._seen[todo].append(next(self._sightings[todo]))
        except (ValueError, StopIteration) as exc:
            self.logger.warning(f"{self.name}: no sightings of '{self.core.name}': {exc}")
            self._sightings, self._seen = None, []
            return False
        return True

    def _commit(self) -> Status:
        core = self.core
        model = ObjectModel(name=core.name, views=list(core.views),  # type: ignore[arg-type]
                            params=self._perception.descriptor_params(self.context.config),  # type: ignore[union-attr]
                            sightings=[s for seen in self._seen for s in seen])
        self._sightings, self._seen = None, []
        store, first, taken = ensure_store(self.context), model.name, []
        while True:
            try:
                store.commit(model)
                break
            except FileExistsError as exc:  # another process wrote that name since the cycle started
                taken.append(model.name)
                name = store.next_free_name(self.context.config.learning.name_prefix) if self._auto_named else None
                if name is None or name in taken or len(taken) > AUTO_NAME_TRIES:
                    tried = f" (names tried: {', '.join(taken)})" if len(taken) > 1 else ""
                    return self._abort(f"commit failed: {type(exc).__name__}: {exc}{tried}")
                model, core.name = dataclasses.replace(model, name=name), name
            except Exception as exc:  # disk full, read-only store, ...: the cycle ends, nothing half-written
                return self._abort(f"commit failed: {type(exc).__name__}: {exc}")
        core.committed()
        self._label = None
        self._progress = None
        self._publish_progress()
        data: dict[str, Any] = {"name": core.name, "views": len(core.views), "total": core.total}
        renamed = ""
        if taken:
            renamed = (f"{', '.join(repr(n) for n in taken)} taken meanwhile (another process sharing the store): "
                       f"stored as '{core.name}'")
            data.update(renamed_from=first, warning=renamed)
            self.logger.warning(f"{self.name}: {renamed}")
        self.context.emit(EventKind.LEARN_FINISHED, **data)
        learned = f"learned '{core.name}' with {len(core.views)} views"
        return self.succeed(f"{learned} ({renamed})" if renamed else learned)

    def _abort(self, reason: str) -> Status:
        self._sightings, self._seen = None, []
        self._end_cycle(reason, publish=True)
        return self.fail(f"learning '{self.core.name}' aborted: {reason}")

    def _end_cycle(self, reason: str, publish: bool = False) -> None:
        """Abort the capturing core with ``reason``: its label back for the next cycle, the aborted cycle's progress
        written when ``publish`` (in a tick; not at a re-setup, whose prepare() cleared it), then ``learn_aborted``."""
        core = self.core
        captured = len(core.views)
        core.abort(reason)
        self._give_label_back()
        if publish:
            self._progress = None
            self._publish_progress()
        self.context.emit(EventKind.LEARN_ABORTED, name=core.name, views=captured, total=core.total, reason=reason)

    def _give_label_back(self) -> None:
        """The aborted cycle's label back in ``pending_label`` for the next cycle, unless a new one was set since."""
        label, self._label = self._label, None
        if label is not None and self.read("pending_label") is None:
            self.write("pending_label", label)

    def _publish_progress(self) -> None:
        """Write the core's progress; the same (frozen) record while the core did not change: only start, a view,
        the commit and an abort change it, so an idle or waiting tick builds none."""
        progress = self._progress
        if progress is None:
            progress = self._progress = self.core.progress()
        self.write("learning", progress)


def stop_with_reason(root: Any, reason: str) -> None:
    """``root.stop(INVALID)``, with ``reason`` as the abort reason of any learning cycle under ``root`` it stops
    (the lifecycle node's "node deactivated"), instead of :data:`STOPPED_BY_PARENT`."""
    cycles = [b for b in root.iterate() if isinstance(b, LearningCycle)]
    for cycle in cycles:
        cycle.stop_reason = reason
    try:
        root.stop(Status.INVALID)
    finally:
        for cycle in cycles:
            cycle.stop_reason = None
