"""Fresh indexes for a store that outgrew its incremental ones (issue 12): when, inline without a worker, in a
background thread with one (installed on the refresh after it ends, which a replay's settle makes deterministic),
and what a failing or superseded rebuild leaves."""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from ocular_skill.config import OcularConfig
from ocular_skill.perception import index_rebuild
from ocular_skill.perception.calibration_worker import CalibrationWorker
from ocular_skill.perception.features2d import OrbFeatures
from ocular_skill.perception.index_rebuild import IndexRebuild, outgrown
from ocular_skill.perception.match2d import OrbIndex
from ocular_skill.perception.match3d import ShapeIndex
from ocular_skill.perception.store_index import Features2D, Features3D, StoreIndex
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import ViewDescriptors

WAIT = 60.0  # seconds: bound on every wait for a rebuild (it takes well under a second here)
ORB_ROWS, SHAPE_ROWS, VIEWS = 400, 150, 4  # per view: 1 600 ORB descriptors and 600 histograms per object

# calibration off: these tests are about the indexes (a worker is passed only to make the rebuild a background one)
CFG = dataclasses.replace(OcularConfig(), vote=dataclasses.replace(OcularConfig().vote, calibration_folds=0))


@pytest.fixture()
def worker() -> Iterator[CalibrationWorker]:
    """A worker that is never started (calibration is off in CFG): given, the StoreIndex rebuilds in the background."""
    w = CalibrationWorker()
    yield w
    w.close()


def _object(seed: int) -> list[ViewDescriptors]:
    """Views sharing the object's own ORB "features" and shape histograms, each slightly perturbed."""
    rng = np.random.default_rng(seed)
    orb = rng.integers(0, 256, (ORB_ROWS, 32), dtype=np.uint8)
    shape = rng.dirichlet(np.full(33, 0.3), SHAPE_ROWS) * 600
    views = []
    for k in range(VIEWS):
        flips = np.zeros((ORB_ROWS, 32), np.uint8)
        flips[np.arange(ORB_ROWS), rng.integers(0, 32, ORB_ROWS)] = 1 << rng.integers(0, 8, ORB_ROWS).astype(np.uint8)
        hist = np.abs(shape + rng.normal(0, 2.0, shape.shape)).astype(np.float16)
        colour = np.full(128, 1 / 128, np.float32)
        views.append(ViewDescriptors(orb=orb ^ flips, colour=colour, shape=hist, shape_kind="fpfh",
                                     n_points=SHAPE_ROWS, stamp=float(k)))
    return views


def _commit(store: ObjectStore, k: int) -> None:
    store.commit(ObjectModel(f"obj{k:02d}", views=_object(k)))


def _queries(store: ObjectStore) -> list[tuple[Features2D, Features3D]]:
    out = []
    for _, model in store.items():
        v = model.views[0]
        orb = OrbFeatures(np.zeros((len(v.orb[::3]), 2), np.float32), v.orb[::3])
        out.append((Features2D(orb, v.colour), Features3D(np.asarray(v.shape[::2], np.float32), "fpfh", 75)))
    return out


def _same_rankings(index: StoreIndex, store: ObjectStore) -> None:
    """Whichever of ``index``'s ORB and 3D indexes was just rebuilt ranks as a StoreIndex built from scratch over
    ``store`` does (what setup would give); the other may be the incremental one."""
    fresh = StoreIndex(CFG)
    fresh.refresh(store)
    orb_fresh = index.orb_index.vocabulary_trained_on() == sum(index.orb_index.n_descriptors)
    shape_fresh = index.shape_index.segment_rows()[0] == 0
    assert orb_fresh or shape_fresh
    for f2d, f3d in _queries(store):
        assert not orb_fresh or index.rank_orb(f2d) == fresh.rank_orb(f2d)
        assert not shape_fresh or index.rank_3d(f3d) == fresh.rank_3d(f3d)


def test_outgrown_when_the_exact_tail_reaches_a_quarter_of_the_forest_or_the_store_outgrows_the_vocabulary() -> None:
    cfg = CFG.matching
    objs = {f"obj{k:02d}": _object(k) for k in range(10)}
    orb = {n: [v.orb for v in vs] for n, vs in objs.items()}
    shape = {n: [np.asarray(v.shape) for v in vs] for n, vs in objs.items()}
    names = list(objs)
    rows = VIEWS * SHAPE_ROWS  # 3D histograms per object

    def first(views: dict[str, list[np.ndarray]], n: int) -> dict[str, list[np.ndarray]]:
        return {name: views[name] for name in names[:n]}

    o, s = OrbIndex.build(first(orb, 4), cfg), ShapeIndex.build(first(shape, 8), cfg)
    assert s.segment_rows() == (0, 8 * rows) and o.vocabulary_trained_on() == 4 * VIEWS * ORB_ROWS
    assert outgrown(o, s) == (False, False)  # (ORB, 3D)
    s9 = ShapeIndex.build(first(shape, 9), cfg, previous=s)
    assert s9.segment_rows() == (rows, 8 * rows) and outgrown(o, s9) == (False, False)  # 600 < a quarter of 4 800
    s10 = ShapeIndex.build(shape, cfg, previous=s9)
    assert s10.segment_rows() == (2 * rows, 8 * rows)
    assert outgrown(o, s10) == (False, True)  # 1 200: a quarter, and >= 1 024
    small = ShapeIndex.build(first(shape, 1), cfg)  # 600 rows: exact, too few for a forest, and not outgrown
    assert small.segment_rows() == (rows, 0) and outgrown(o, small) == (False, False)
    two = ShapeIndex.build(first(shape, 2), cfg, previous=small)
    assert outgrown(o, two) == (False, True)  # 1 200 exact rows: a forest pays

    o5 = OrbIndex.build(first(orb, 5), cfg, previous=o)  # 1.25 x the descriptors: the vocabulary is kept
    assert o5.vocabulary_trained_on() == o.vocabulary_trained_on() and outgrown(o5, s) == (False, False)
    o6 = OrbIndex.build(first(orb, 6), cfg, previous=o5)  # 1.5 x
    assert o6.vocabulary_trained_on() == o.vocabulary_trained_on() and outgrown(o6, s) == (True, False)
    o18 = OrbIndex.build({**orb, **{f"x{k}": orb[n] for k, n in enumerate(names[:8])}}, cfg, previous=o,
                         train_vocabulary=False)  # 4.5 x: trained in the build unless told not to
    assert o18.vocabulary_trained_on() == o.vocabulary_trained_on() and outgrown(o18, s) == (True, False)
    one = OrbIndex.build(first(orb, 1), cfg)
    assert one.backend == "bruteforce" and outgrown(one, s) == (False, False)  # too few for the inverted file
    untrained = OrbIndex.build(orb, cfg, previous=one, train_vocabulary=False)
    assert untrained.backend == "bruteforce" and untrained.vocabulary_trained_on() is None
    assert outgrown(untrained, s) == (True, False)
    assert OrbIndex.build(orb, cfg, previous=one).backend == "ivf"
    fixed = dataclasses.replace(cfg, orb_words=64)  # a configured vocabulary size is never retrained
    assert outgrown(OrbIndex.build(orb, fixed, previous=OrbIndex.build(first(orb, 2), fixed)), s) == (False, False)


def test_without_a_worker_the_refresh_indexes_afresh_at_once(tmp_path: Path) -> None:
    store, index = ObjectStore(tmp_path), StoreIndex(CFG)
    for k in range(6):
        _commit(store, k)
        rebuilds = index.rebuilds
        index.refresh(store)
        assert not any(outgrown(index.orb_index, index.shape_index))
        if index.rebuilds > rebuilds:
            _same_rankings(index, store)
    assert index.rebuilds >= 2 and index.shape_index.segment_rows()[0] <= index.shape_index.segment_rows()[1]


def test_only_the_outgrown_index_is_rebuilt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A fresh 3D forest the store has not outgrown would double its memory (35 MB at 100 objects) for nothing."""
    import ocular_skill.perception.store_index as store_index

    store, index = ObjectStore(tmp_path), StoreIndex(CFG)
    monkeypatch.setattr(store_index, "outgrown", lambda orb, shape: (False, False))
    for k in range(5):
        _commit(store, k)
        index.refresh(store)
    exact, _ = index.shape_index.segment_rows()
    assert index.rebuilds == 0 and exact > 0 and index.orb_index.vocabulary_trained_on() is not None
    monkeypatch.setattr(store_index, "outgrown", lambda orb, shape: (True, False))
    _commit(store, 5)
    index.refresh(store)
    assert index.rebuilds == 1 and index.orb_index.vocabulary_trained_on() == 6 * VIEWS * ORB_ROWS  # trained afresh
    assert index.shape_index.segment_rows()[0] == exact + VIEWS * SHAPE_ROWS  # the incremental 3D index, kept


def test_with_a_worker_the_rebuild_runs_off_the_tick_and_the_refresh_after_it_installs(
        tmp_path: Path, worker: CalibrationWorker) -> None:
    store, index = ObjectStore(tmp_path), StoreIndex(CFG, worker=worker)
    for k in range(4):
        _commit(store, k)
        index.refresh(store)
        assert index._rebuild is None or not index._rebuild.started  # never beside the tick that asked for it
        assert index.settle(WAIT)  # what a replay does after every tick: starts it and waits
        if any(outgrown(index.orb_index, index.shape_index)):  # the incremental indexes until the next refresh
            assert index.refresh(store) is False  # the same store: only the fresh indexes are installed
            assert not any(outgrown(index.orb_index, index.shape_index))
            _same_rankings(index, store)
    assert index.rebuilds >= 1 and index.rebuild_error is None and worker.started == 0


def test_the_first_refresh_indexes_the_store_as_setup_always_did(tmp_path: Path, worker: CalibrationWorker) -> None:
    """With a worker, setup's refresh still trains the vocabulary at once (else every tick until the rebuild would
    search the whole store exactly: ~250 ms a frame at 100 objects)."""
    store = ObjectStore(tmp_path)
    for k in range(6):
        _commit(store, k)
    index = StoreIndex(CFG, worker=worker)
    index.refresh(store)
    assert index.orb_index.backend == "ivf" and index._rebuild is None
    assert not any(outgrown(index.orb_index, index.shape_index))


def test_on_a_robot_the_next_tick_starts_the_rebuild_and_a_later_one_installs_it(
        tmp_path: Path, worker: CalibrationWorker) -> None:
    store, index = ObjectStore(tmp_path), StoreIndex(CFG, worker=worker)
    for k in range(3):
        _commit(store, k)
        index.refresh(store)
        job = index._rebuild
        if job is not None:
            break
    assert job is not None and not job.started
    index.refresh(store)  # the next tick (no settle on a robot)
    assert job.started and job.wait(WAIT)
    index.refresh(store)
    assert index.rebuilds == 1 and index._rebuild is None and not any(outgrown(index.orb_index, index.shape_index))


def test_a_rebuild_for_an_older_store_is_dropped_and_a_failing_one_keeps_the_indexes(
        tmp_path: Path, worker: CalibrationWorker, monkeypatch: pytest.MonkeyPatch) -> None:
    store, index = ObjectStore(tmp_path), StoreIndex(CFG, worker=worker)
    for k in range(4):
        _commit(store, k)
        index.refresh(store)
    assert index.settle(WAIT)
    orb, shape = index.orb_index, index.shape_index
    assert index.version is not None
    stale = IndexRebuild(index.version - 1, {}, {}, CFG.matching)  # of the store before the last commit
    index._rebuild = stale
    assert index.settle(WAIT) and not index.refresh(store)
    assert index.orb_index is orb and index.shape_index is shape and index._rebuild is None

    release = threading.Event()

    def failing(*_: object) -> tuple[OrbIndex, ShapeIndex]:
        release.wait(WAIT)
        raise MemoryError("no room for a second forest")

    monkeypatch.setattr(index_rebuild, "fresh_indexes", failing)
    _commit(store, 4)
    index.refresh(store)
    assert index._rebuild is not None  # outgrown again: a rebuild runs
    assert not index.settle(0.05)  # a bounded wait says it has not finished
    rebuilds, orb, shape = index.rebuilds, index.orb_index, index.shape_index
    release.set()
    assert index.settle(WAIT)
    assert index.refresh(store) is False  # never raises out of the tick
    assert index.rebuild_error == "MemoryError: no room for a second forest" and index.rebuilds == rebuilds
    assert index.calibration_state() == "none; index rebuild failed: MemoryError: no room for a second forest"
    assert index.orb_index is orb and index.shape_index is shape


def test_forgetting_an_object_then_learning_another_keeps_recognising(tmp_path: Path) -> None:
    """The 3D forest kept across store changes still holds a forgotten object's rows after the next change (this
    raised KeyError in ShapeIndex.build, so every later refresh, and Recognise with it, failed)."""
    store, index = ObjectStore(tmp_path), StoreIndex(CFG)
    for k in range(6):
        _commit(store, k)
    index.refresh(store)
    forest = index.shape_index._base
    assert index.shape_index.backend == "kdtree"
    store.delete("obj01")
    index.refresh(store)
    _commit(store, 6)
    assert index.refresh(store)
    assert index.shape_index._base is forest and "obj01" in index.shape_index._dead  # kept, the rows left out
    for (f2d, f3d), (name, _) in zip(_queries(store), store.items(), strict=True):
        assert index.rank_3d(f3d).label == name and index.rank_orb(f2d).label == name
