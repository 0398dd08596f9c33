"""The recogniser over the object store: one index per cue over every learned view, and the descriptors a frame
brings to it.

:class:`StoreIndex` ranks a frame's :class:`Features2D` (ORB + colour) and :class:`Features3D` (PFH/FPFH) against
every object with :mod:`~ocular_skill.perception.match2d` and :mod:`~ocular_skill.perception.match3d`, and holds
the :mod:`~ocular_skill.perception.calibration` of the store. It needs OpenCV but not Open3D, so a process that only
matches (the background calibration worker) stays light. Numpy in, numpy out.
"""

from __future__ import annotations

import dataclasses
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ocular_skill.clock import Clock, MonotonicClock
from ocular_skill.config import OcularConfig
from ocular_skill.perception.calibration import Calibration, calibrate_index, calibrates
from ocular_skill.perception.colour_index import ColourIndex
from ocular_skill.perception.features2d import OrbFeatures, colour_bins
from ocular_skill.perception.index_rebuild import IndexRebuild, fresh_indexes, outgrown
from ocular_skill.perception.match2d import OrbIndex
from ocular_skill.perception.match3d import ShapeIndex
from ocular_skill.perception.orb_index import warm_up
from ocular_skill.store import ObjectStore
from ocular_skill.storefile import ObjectModel
from ocular_skill.storeio import delete_command
from ocular_skill.types import Ranking

if TYPE_CHECKING:
    from ocular_skill.perception.calibration_worker import CalibrationWorker

CALIBRATION_RETRIES = 3
"""Times a calibration the worker's death lost (the OOM killer, a user's kill) is asked for again, for the same
store version (a new child each time): without it the object just learned (or, at setup, the whole store) would
stay uncalibrated until the store next changed."""
CALIBRATION_RETRY_BACKOFF_S = 1.0
"""Clock seconds before the first re-submission, doubled for each next one: a child killed for its memory is not
restarted at once into the same pressure."""


@dataclass(frozen=True)
class Features2D:
    """The 2D descriptors of one ROI crop: its colour histogram and, usually, its ORB features.

    Interleaving (``config.shape.interleave``) computes ORB with the 3D descriptors and hands it over a tick later:
    ``orb`` is then None on the tick it is computed and, on the next, the previous frame's, with that frame's stamp
    in ``orb_stamp`` (None: the ORB features are of this frame, ``stamp``)."""

    orb: OrbFeatures | None
    colour: np.ndarray
    stamp: float = 0.0
    orb_stamp: float | None = None

    @property
    def orb_frame(self) -> float:
        """The stamp of the frame the ORB features are of."""
        return self.stamp if self.orb_stamp is None else self.orb_stamp

    def require_orb(self) -> OrbFeatures:
        """The ORB features; ValueError when this tick brought none (a view needs them, a ranking too)."""
        if self.orb is None:
            raise ValueError(f"the 2D features of frame {self.stamp} have no ORB features (an interleaved tick)")
        return self.orb


@dataclass(frozen=True)
class Features3D:
    """The 3D descriptors of one ROI cloud (``kind`` is "pfh" or "fpfh")."""

    shape: np.ndarray
    kind: str
    n_points: int
    stamp: float = 0.0


@dataclass(frozen=True)
class _Described:
    """One stored object's views as the indexes take them, kept while the store holds the very same model (a store
    replaces a model it changes): a commit lists the new object's, not every view of the store again (issue 12)."""

    model: ObjectModel
    orb: list[np.ndarray]
    colour: list[np.ndarray]
    shape: list[np.ndarray]  # of the configured kind
    skipped_3d: bool  # some views are of another 3D descriptor kind (left out of the 3D index)
    texture: float  # mean ORB keypoints per view

    @classmethod
    def of(cls, model: ObjectModel, kind: str) -> _Described:
        """``model``'s views listed once (``kind``: the configured 3D descriptor kind)."""
        views = model.views
        return cls(model, [v.orb for v in views], [v.colour for v in views],
                   [v.shape for v in views if v.shape_kind == kind], any(v.shape_kind != kind for v in views),
                   model.mean_keypoints)


class StoreIndex:
    """Per-cue indexes over every learned view of every object, updated once per change of the store.

    An update reuses what the previous indexes hold for objects whose views did not change (:meth:`OrbIndex.build`,
    :meth:`ShapeIndex.build` with ``previous``) and the views it listed of every model the store still holds
    (:class:`_Described`), so a learning commit costs about the new object's share, the colour index aside (rebuilt:
    a few ms at 300 objects). Issue 12, 300 objects x 10 views, one core: the update after a commit 18-19 -> 9 ms
    (median of 8 commits, max 21-22 -> 11), the same rankings bit for bit.

    Views whose 3D descriptor kind differs from the configured one (an object learned with PFH while the
    skill now runs FPFH) cannot be compared in 3D and are left out of the 3D index; ``skipped_3d`` names them. An
    object whose colour histograms the configured one cannot be compared with (learned with other colour bins or
    another colour space) is an error (:func:`check_colour_layout`), raised by :meth:`refresh`: at setup, before any
    frame, instead of on every frame; so is one learned under another ``orb.descriptor`` (:func:`check_orb_descriptor`:
    ORB's and TEBLID's 32 bytes look alike but do not compare).

    Calibration (:mod:`~ocular_skill.perception.calibration`) follows every change of the store. Without a
    ``worker`` it runs inside :meth:`refresh` (what the benchmarks and tools want: the answer at once). With a
    :class:`~ocular_skill.perception.calibration_worker.CalibrationWorker` (the tree's default,
    ``vote.calibration_background``) :meth:`refresh` only asks for it and returns; a later :meth:`refresh` installs
    the answer for the current version (``calibration_serial`` counts installs), and until then ``calibration``
    stays the previous one. ``calibration_error`` says why the last request failed (the previous calibration
    stays); :meth:`settle` waits for the answer. A request the worker's death lost (``worker_died``) is submitted
    again by a later :meth:`refresh`, up to :data:`CALIBRATION_RETRIES` times for a version, the first
    :data:`CALIBRATION_RETRY_BACKOFF_S` s after the failure on ``clock`` (doubling): the tick never waits for it;
    :meth:`settle` submits a due retry at once, so a replay retries on the tick after the failure on every run
    alike. ``calibration_retries`` counts re-submissions; :meth:`calibration_state` says when one is due or made.

    The incremental indexes slow down as a session learns (the ORB vocabulary's leaves fill up, new objects' 3D
    histograms are searched exactly): once one has :func:`~ocular_skill.perception.index_rebuild.outgrown` the store,
    a fresh one is built as setup would build it, inside :meth:`refresh` without a worker, else in a low-priority
    thread (:class:`~ocular_skill.perception.index_rebuild.IndexRebuild`, started after the tick that asked for it)
    whose indexes a later :meth:`refresh` installs for the current version (``rebuilds`` counts installs,
    ``rebuild_error`` says why the last one failed; the incremental indexes then stay); :meth:`settle` starts and
    waits for it too, so a replay installs it on the tick after the commit on every run alike.
    """

    def __init__(self, cfg: OcularConfig, worker: CalibrationWorker | None = None, clock: Clock | None = None) -> None:
        self.cfg = cfg
        self.worker = worker
        self.clock = clock if clock is not None else MonotonicClock()
        self._channel = worker.channel() if worker is not None else 0
        if worker is not None:
            weakref.finalize(self, worker.forget, self._channel)
        self.calibration_serial = 0
        warm_up()  # once per process: the first vocabulary training then costs no first-use overhead in a tick
        self.calibration_error: str | None = None
        self.calibration_retries = 0  # requests submitted again after the worker died (every version)
        self._asked: list[tuple[str, ObjectModel]] = []  # the models the current version's request carried
        self._retried = 0  # re-submissions of the current version's request
        self._retry_due: tuple[float, float] | None = None  # (clock time scheduled, due) of the next one
        self._retry_why: str | None = None  # the death the last re-submission of this version follows
        self.version: int | None = None
        self.orb_index = OrbIndex.build({}, cfg.matching)
        self.colour_index = ColourIndex.build({}, cfg.matching)
        self.shape_index = ShapeIndex.build({}, cfg.matching)
        self.texture: dict[str, float] = {}
        self.skipped_3d: list[str] = []
        self._described: dict[str, _Described] = {}  # the objects indexed (check_colour_layout passed them), by name
        self.calibration = Calibration.empty()  # weights and per-object thresholds from held-out learned views
        self.rebuilds = 0
        self.rebuild_error: str | None = None
        self._rebuild: IndexRebuild | None = None

    @property
    def names(self) -> list[str]:
        return sorted(self.texture)

    def refresh(self, store: ObjectStore) -> bool:
        """Rebuild the indexes if the store changed since the last build; True when it rebuilt. Also installs a
        calibration the worker has finished for the current version."""
        if self.version == store.version:
            self._take_calibration()
            self._retry_calibration()
            self._take_rebuild()
            if self._rebuild is not None:
                self._rebuild.start()  # asked for by an earlier tick (settle() starts it sooner in a replay)
            return False
        # the version first, then the objects: a change from another thread in between (plugin mode, a host's
        # callback) is then newer than the version recorded, and the next refresh indexes it
        version = store.version
        models = store.items()
        known = self._described  # the objects indexed before, as listed then
        fresh = [(n, m) for n, m in models if (d := known.get(n)) is None or d.model is not m]
        check_colour_layout(fresh, self.cfg, store)  # only new or changed objects: 1.2 ms at 300 objects otherwise
        check_orb_descriptor(fresh, self.cfg, store)
        described = dict(known)
        described.update((n, _Described.of(m, self.cfg.shape.descriptor)) for n, m in fresh)
        self._described = described = {n: described[n] for n, _ in models}
        orb = {name: d.orb for name, d in described.items()}
        colour = {name: d.colour for name, d in described.items()}
        shape = {name: d.shape for name, d in described.items() if d.shape}
        self.skipped_3d = [name for name, d in described.items() if d.skipped_3d]
        # the previous indexes keep what did not change: a commit indexes the new object, not the whole store
        # with a worker a commit trains no vocabulary in the tick (the rebuild below does, off the tick); the first
        # build (setup) does, as it always did: until the rebuild, the search would be exact over the whole store
        self.orb_index = OrbIndex.build(orb, self.cfg.matching, previous=self.orb_index,
                                        train_vocabulary=self.worker is None or self.version is None)
        self.colour_index = ColourIndex.build(colour, self.cfg.matching)
        self.shape_index = ShapeIndex.build(shape, self.cfg.matching, previous=self.shape_index)
        self.texture = {name: d.texture for name, d in described.items()}
        self.version = version
        orb_stale, shape_stale = outgrown(self.orb_index, self.shape_index)
        if orb_stale or shape_stale:
            views = (orb if orb_stale else None, shape if shape_stale else None)
            if self.worker is None:
                self._install_indexes(*fresh_indexes(*views, self.cfg.matching))
            else:  # started after this tick; one for an older version still running is dropped (_take_rebuild)
                self._rebuild = IndexRebuild(version, *views, self.cfg.matching)
        # a new version: a retry still due was the previous version's request (its models may be gone)
        self._asked, self._retried, self._retry_due, self._retry_why = models, 0, None, None
        if self.worker is None or not calibrates(self.cfg) or not models:
            self._install(calibrate_index(self, models))  # after the indexes: it ranks
        else:
            self.worker.submit(self._channel, self.cfg, models, version)
        return True

    @property
    def calibrating(self) -> bool:
        """Whether a calibration of this index is being computed in the worker."""
        return self.worker is not None and self.worker.busy(self._channel)

    def calibration_state(self) -> str:
        """The calibration in words, for diagnostics: "measuring", "failed: <why>" (the previous one applies),
        "ready (<n> held-out views)" or "none" (nothing to hold out, or calibration switched off); a request the
        worker's death lost says which retry is due or running ("failed: <why>; retry 1 of 3 in 1.0 s",
        "measuring (retry 1 of 3 after: <why>)", "ready (<n> held-out views; after 1 retry)"); followed by
        "; index rebuild failed: <why>" when the last background rebuild failed (the incremental indexes apply)."""
        if self.calibrating:
            state = "measuring" if self._retry_why is None else (
                f"measuring (retry {self._retried} of {CALIBRATION_RETRIES} after: {self._retry_why})")
        elif self.calibration_error is not None:
            state = f"failed: {self.calibration_error}"
            if self._retry_due is not None:
                wait = max(0.0, self._retry_due[1] - self.clock.now())
                state += f"; retry {self._retried + 1} of {CALIBRATION_RETRIES} in {wait:.1f} s"
            elif self._retried:
                state += f" (retried {self._retried} times)"
        elif self.calibration.calibrated:
            after = f"; after {self._retried} retr{'y' if self._retried == 1 else 'ies'}" if self._retried else ""
            state = f"ready ({self.calibration.n_held_out} held-out views{after})"
        else:
            state = "none"
        return state if self.rebuild_error is None else f"{state}; index rebuild failed: {self.rebuild_error}"

    def settle(self, timeout: float | None = None) -> bool:
        """Wait for the worker's calibration and an index rebuild (installed by the next :meth:`refresh`); False on
        timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        self._retry_calibration(now=True)  # a replay does not wait out the backoff: it retries on the next tick
        job = self._rebuild
        if job is not None and not job.wait(timeout):
            return False
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        return self.worker is None or self.worker.settle(self._channel, left)

    def _take_rebuild(self) -> None:
        """Install the fresh indexes of a finished rebuild of the current version (drop one of an older version)."""
        job = self._rebuild
        if job is None or not job.done():
            return
        self._rebuild = None
        if job.version != self.version:
            return
        try:
            fresh = job.result()
        except Exception as exc:  # the incremental indexes stay: a tick never fails for it
            self.rebuild_error = f"{type(exc).__name__}: {exc}"
        else:
            self._install_indexes(*fresh)

    def _install_indexes(self, orb: OrbIndex | None, shape: ShapeIndex | None) -> None:
        """Fresh indexes in place of the incremental ones (None: that one is kept)."""
        if orb is not None:
            self.orb_index = orb
        if shape is not None:
            self.shape_index = shape
        self.rebuilds += 1
        self.rebuild_error = None

    def _take_calibration(self) -> None:
        if self.worker is None:
            return
        answer = self.worker.take(self._channel)
        if answer is None or answer.version != self.version:
            return
        if answer.calibration is None:
            self.calibration_error = answer.error
            if answer.worker_died and self._retried < CALIBRATION_RETRIES:
                now = self.clock.now()
                self._retry_due = (now, now + CALIBRATION_RETRY_BACKOFF_S * 2 ** self._retried)
        else:
            self._install(answer.calibration)

    def _retry_calibration(self, now: bool = False) -> None:
        """Submit again the current version's request the worker's death lost, once its backoff has passed on the
        clock (``now``: at once; a clock that went back, a new time base, counts as passed)."""
        if self._retry_due is None or self.worker is None or self.version is None:
            return
        scheduled, due = self._retry_due
        t = self.clock.now()
        if not now and scheduled <= t < due:
            return
        self._retry_due, self._retry_why = None, self.calibration_error
        self._retried += 1
        self.calibration_retries += 1
        self.worker.submit(self._channel, self.cfg, self._asked, self.version)

    def _install(self, calibration: Calibration) -> None:
        self.calibration = calibration
        self.calibration_error = None
        self.calibration_serial += 1

    def rank_2d(self, f2d: Features2D) -> tuple[Ranking, Ranking]:
        """(ORB ranking, colour ranking) of one frame's 2D descriptors."""
        return self.rank_orb(f2d), self.rank_colour(f2d)

    def rank_orb(self, f2d: Features2D) -> Ranking:
        """The ORB ranking of one frame's 2D descriptors (label under the calibrated thresholds)."""
        return self.calibration.relabel(self.orb_index.rank(f2d.require_orb().descriptors))

    def rank_colour(self, f2d: Features2D) -> Ranking:
        """The colour ranking of one frame's 2D descriptors (label under the calibrated thresholds)."""
        return self.calibration.relabel(self.colour_index.rank(f2d.colour))

    def rank_3d(self, f3d: Features3D) -> Ranking:
        """The 3D ranking of one frame's shape descriptors (label under the calibrated thresholds)."""
        return self.calibration.relabel(self.shape_index.rank(f3d.shape))


def check_colour_layout(models: Sequence[tuple[str, ObjectModel]], cfg: OcularConfig, store: ObjectStore) -> None:
    """Raise ``ValueError`` naming the first object whose learned colour histograms the configured ``colour``
    histogram cannot be compared with: another number of bins (``colour.hue_bins`` ...) or another
    ``colour.space``, with the keys whose learned value differs (from the parameters saved with the object) and its
    file. The store is not changed: the object comes back when the configuration does."""
    want, configured = colour_bins(cfg.colour), dataclasses.asdict(cfg.colour)
    for name, model in models:
        learned = model.params.get("colour") if isinstance(model.params, dict) else None
        learned = learned if isinstance(learned, dict) else {}
        lengths = sorted({int(v.colour.size) for v in model.views})
        if lengths in ([], [want]) and learned.get("space", cfg.colour.space) == cfg.colour.space:
            continue
        keys = [f"colour.{k}: learned {learned[k]!r}, configured {v!r}" for k, v in configured.items()
                if k in learned and learned[k] != v]
        why = f" ({'; '.join(keys)})" if keys else ""
        raise ValueError(
            f"object '{name}' ({store.path_for(name)}) was learned with colour histograms of "
            f"{' / '.join(map(str, lengths))} bins{why}; the configuration's have {want}: colour scores cannot "
            f"compare them. Run with the colour settings it was learned with, or delete it "
            f"(`{delete_command(name, store.directory)}`) and learn it again: the tree refuses this store until "
            "then (its file is unchanged)")


def check_orb_descriptor(models: Sequence[tuple[str, ObjectModel]], cfg: OcularConfig, store: ObjectStore) -> None:
    """Raise ``ValueError`` naming the first object learned under another ``orb.descriptor`` than the configured one
    (from the parameters saved with it; an object saved before the key existed was learned with ORB's), and its
    file: both descriptors are 32 bytes compared by Hamming distance, so a mix would match without an error, at
    chance. The store is not changed: the object comes back when the configuration does."""
    want = cfg.orb.descriptor
    for name, model in models:
        learned = model.params.get("orb") if isinstance(model.params, dict) else None
        kind = learned.get("descriptor", "orb") if isinstance(learned, dict) else "orb"
        if kind != want and model.views:
            raise ValueError(
                f"object '{name}' ({store.path_for(name)}) was learned with orb.descriptor: learned {kind!r}, "
                f"configured {want!r}: its keypoint descriptors cannot be compared with this configuration's. Run "
                f"with orb.descriptor {kind!r}, or delete it (`{delete_command(name, store.directory)}`) and learn "
                "it again: the tree refuses this store until then (its file is unchanged)")
