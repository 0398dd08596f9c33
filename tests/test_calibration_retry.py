"""A calibration the worker's death lost (the OOM killer, a user's kill) is asked for again, after a backoff on the
index's clock, a bounded number of times; the tick never waits for it and a replay retries on the next tick."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from test_calibration_worker import WAIT, _commit

from ocular_skill.clock import ManualClock
from ocular_skill.config import OcularConfig
from ocular_skill.perception.calibration_worker import CalibrationAnswer, CalibrationWorker
from ocular_skill.perception.store_index import CALIBRATION_RETRIES, StoreIndex
from ocular_skill.store import ObjectStore

DIED = "the calibration worker process exited (signal 9)"


@pytest.fixture()
def worker() -> Iterator[CalibrationWorker]:
    w = CalibrationWorker()
    yield w
    w.close()


def test_a_request_killed_mid_calibration_is_retried_after_the_backoff(tmp_path: Path,
                                                                       worker: CalibrationWorker) -> None:
    """SIGKILL the child while it calibrates a new store: no second commit is needed for the store to be calibrated
    (before: "failed: ... exited (signal 9)" for as long as the tree ticked)."""
    rng = np.random.default_rng(3)
    store = ObjectStore(tmp_path)
    for i in range(8):
        _commit(store, rng, f"o{i}", 7 * i, views=8)
    clock = ManualClock()
    index = StoreIndex(OcularConfig(), worker=worker, clock=clock)
    index.refresh(store)  # setup: asks the worker
    deadline = time.monotonic() + WAIT
    while worker.pid is None and time.monotonic() < deadline:
        time.sleep(0.001)
    os.kill(worker.pid or 0, signal.SIGKILL)  # ~0.5 s of calibration ahead of it: killed before it answers
    assert worker.settle(index._channel, WAIT)
    index.refresh(store)
    assert index.calibration_serial == 0 and index.calibration_error == DIED
    assert index.calibration_state() == f"failed: {DIED}; retry 1 of {CALIBRATION_RETRIES} in 1.0 s"
    clock.advance(0.5)
    index.refresh(store)
    assert not index.calibrating  # the backoff has not passed
    clock.advance(0.6)
    t0 = time.monotonic()
    index.refresh(store)  # submits again, and returns at once
    assert time.monotonic() - t0 < 0.5
    assert index.calibrating and index.calibration_retries == 1
    assert index.calibration_state() == f"measuring (retry 1 of {CALIBRATION_RETRIES} after: {DIED})"
    assert worker.settle(index._channel, WAIT)
    index.refresh(store)
    inline = StoreIndex(OcularConfig())
    inline.refresh(store)
    assert index.calibration_error is None and index.calibration == inline.calibration
    assert index.calibration_state() == f"ready ({inline.calibration.n_held_out} held-out views; after 1 retry)"
    assert worker.started == 2


class _DyingWorker:
    """A worker whose child dies on every request (one too big for the machine's memory)."""

    def __init__(self) -> None:
        self.submitted: list[int] = []
        self._answer: CalibrationAnswer | None = None

    def channel(self) -> int:
        return 1

    def forget(self, channel: int) -> None:
        pass

    def submit(self, channel: int, config: Any, models: list[tuple[str, Any]], version: int) -> None:
        self.submitted.append(version)
        self._answer = CalibrationAnswer(version, None, DIED, worker_died=True)

    def busy(self, channel: int) -> bool:
        return False

    def take(self, channel: int) -> CalibrationAnswer | None:
        answer, self._answer = self._answer, None
        return answer

    def settle(self, channel: int, timeout: float | None = None) -> bool:
        return True


def _two_objects_dying_worker(tmp_path: Path) -> tuple[Any, ObjectStore, _DyingWorker, ManualClock, StoreIndex]:
    """(rng, a store of two objects, a worker that dies on every request, the index's clock, the index)."""
    rng = np.random.default_rng(4)
    store = ObjectStore(tmp_path)
    for name, hue in (("red", 3), ("blue", 60)):
        _commit(store, rng, name, hue)
    dying, clock = _DyingWorker(), ManualClock()
    return rng, store, dying, clock, StoreIndex(OcularConfig(), worker=cast(CalibrationWorker, dying), clock=clock)


def test_retries_are_bounded_and_back_off_and_a_new_version_starts_afresh(tmp_path: Path) -> None:
    rng, store, dying, clock, index = _two_objects_dying_worker(tmp_path)
    index.refresh(store)
    submitted_at = []  # tick numbers
    for tick in range(1, 3001):  # 100 s of ticks at 30 Hz
        clock.advance(1 / 30)
        before = len(dying.submitted)
        index.refresh(store)
        if len(dying.submitted) > before:
            submitted_at.append(tick)
    assert len(dying.submitted) == 1 + CALIBRATION_RETRIES
    # 1, 2 then 4 s after each failure, which the tick after the submit takes
    gaps = np.diff([0, *submitted_at]) - 1
    assert np.abs(gaps - [30, 60, 120]).max() <= 1, gaps
    assert index.calibration_state() == f"failed: {DIED} (retried {CALIBRATION_RETRIES} times)"

    _commit(store, rng, "green", 30)  # a new version: a new request with retries of its own
    index.refresh(store)
    clock.advance(1 / 30)
    index.refresh(store)  # takes the failure
    assert index.calibration_state() == f"failed: {DIED}; retry 1 of {CALIBRATION_RETRIES} in 1.0 s"
    before = len(dying.submitted)
    assert index.settle(WAIT)  # what a replay does after every tick: a due retry goes at once, not after 1 s
    assert len(dying.submitted) == before + 1 and dying.submitted[-1] == store.version


def test_the_recognisers_index_retries_on_the_skills_injected_clock(tmp_path: Path) -> None:
    """Recognise builds its index with the context's clock, so a replay's backoff runs on the recording's time."""
    from ocular_skill.behaviours.base import OcularContext
    from ocular_skill.behaviours.recognition import Recognise

    clock = ManualClock(5.0)
    context = OcularContext(config=OcularConfig(), clock=clock, store=ObjectStore(tmp_path))
    recognise = Recognise(context=context)
    try:
        recognise.setup()
        assert recognise.store_index.clock is clock
    finally:
        recognise.blackboard.unregister(clear=True)
        context.settle(WAIT)


def test_a_retry_due_when_the_store_changes_is_not_sent_for_the_old_objects(tmp_path: Path) -> None:
    """The worker died, then the store was emptied before the backoff passed: the new version's (inline, empty)
    calibration stands and the deleted objects' request is not sent again under it (final review)."""
    _, store, dying, clock, index = _two_objects_dying_worker(tmp_path)
    index.refresh(store)  # submits the first version
    clock.advance(0.1)
    index.refresh(store)  # takes the death: a retry due in 1 s
    assert "retry 1 of" in index.calibration_state()
    store.delete("red")
    store.delete("blue")
    index.refresh(store)  # a new version without models: calibrated in the tick, nothing to submit
    sent = len(dying.submitted)
    clock.advance(2.0)
    index.refresh(store)
    assert index.settle(WAIT)
    assert len(dying.submitted) == sent and index.calibration_state() == "none"
