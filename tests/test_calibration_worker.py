"""The store calibration in a background worker process: same answer as inline, never in the tick, survives a dead
worker, dies with its parent, and replays wait for it (so they stay deterministic)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from ocular_skill.config import OcularConfig
from ocular_skill.perception.calibration_worker import CalibrationWorker
from ocular_skill.perception.store_index import StoreIndex
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import ViewDescriptors

WAIT = 60.0  # seconds: bound on every wait for the worker (it answers in well under a second here)


def _view(rng: np.random.Generator, hue: int, k: int) -> ViewDescriptors:
    colour = np.zeros(128, np.float32)
    colour[hue], colour[(hue + k) % 128] = 0.9, 0.1
    return ViewDescriptors(orb=rng.integers(0, 256, (40, 32), dtype=np.uint8), colour=colour,
                           shape=np.zeros((0, 33), np.float32), shape_kind="fpfh", n_points=0, stamp=float(k))


def _commit(store: ObjectStore, rng: np.random.Generator, name: str, hue: int, views: int = 4) -> None:
    store.commit(ObjectModel(name, views=[_view(rng, hue, k) for k in range(1, views + 1)]))


def _follow(index: StoreIndex, store: ObjectStore) -> None:
    """What the tree's ticks do after a commit: refresh (ask the worker), wait for it, refresh (install)."""
    index.refresh(store)
    assert index.settle(WAIT)
    index.refresh(store)


def _kill(worker: CalibrationWorker) -> None:
    """SIGKILL the worker's process and wait until the worker sees it gone."""
    pid = worker.pid
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    deadline = time.monotonic() + WAIT
    while worker.pid is not None and time.monotonic() < deadline:
        time.sleep(0.01)


@pytest.fixture()
def worker() -> Iterator[CalibrationWorker]:
    w = CalibrationWorker()
    yield w
    w.close()


def test_worker_answers_what_inline_calibration_gives(tmp_path: Path, worker: CalibrationWorker) -> None:
    rng = np.random.default_rng(0)
    store = ObjectStore(tmp_path)
    for name, hue in (("red", 3), ("blue", 60), ("green", 30)):
        _commit(store, rng, name, hue)
    inline = StoreIndex(OcularConfig())
    inline.refresh(store)
    assert inline.calibration.calibrated and inline.calibration_serial == 1

    background = StoreIndex(OcularConfig(), worker=worker)
    assert background.refresh(store)  # the indexes at once ...
    assert not background.calibration.calibrated  # ... the calibration not yet: it is the worker's
    assert background.settle(WAIT)
    assert not background.calibrating
    assert not background.refresh(store)  # the store did not change: this only installs the answer
    assert background.calibration == inline.calibration
    assert background.calibration_serial == 1 and background.calibration_error is None
    assert worker.started == 1 and worker.pid is not None and worker.pid != os.getpid()
    # the child reports its peak RSS with the answer (what ocular bench speed adds to the tree process's own)
    assert worker.child_peak_rss_mb is not None and worker.child_peak_rss_mb > 30  # it imports numpy and OpenCV
    if sys.platform.startswith("linux"):
        status = Path(f"/proc/{worker.pid}/status").read_text()
        hwm_mb = int(next(line.split()[1] for line in status.splitlines() if line.startswith("VmHWM"))) / 1024
        assert abs(hwm_mb - worker.child_peak_rss_mb) < 2


def test_the_one_view_colour_levels_cross_the_process_boundary(tmp_path: Path, worker: CalibrationWorker) -> None:
    """Objects learned from one view get colour levels (the vote's one-view rule): the worker's calibration
    carries them as the inline one has them; "grey" has real held-out views and none."""
    rng = np.random.default_rng(5)
    store = ObjectStore(tmp_path)
    for name, hue in (("red", 3), ("blue", 60), ("green", 30)):
        _commit(store, rng, name, hue, views=1)
    _commit(store, rng, "grey", 90, views=3)
    inline = StoreIndex(OcularConfig())
    inline.refresh(store)
    assert set(inline.calibration.colour_levels) == {"red", "blue", "green"}
    background = StoreIndex(OcularConfig(), worker=worker)
    _follow(background, store)
    assert background.calibration_serial == 1 and background.calibration_error is None
    assert background.calibration.colour_levels == inline.calibration.colour_levels
    assert background.calibration == inline.calibration


def test_a_later_commit_supersedes_the_answer_for_an_older_store(tmp_path: Path, worker: CalibrationWorker) -> None:
    rng = np.random.default_rng(1)
    store = ObjectStore(tmp_path)
    _commit(store, rng, "red", 3)
    _commit(store, rng, "blue", 60)
    index = StoreIndex(OcularConfig(), worker=worker)
    index.refresh(store)
    _commit(store, rng, "green", 30)  # before the first answer was taken
    _follow(index, store)
    assert set(index.calibration.cue_thresholds["colour"]) == {"red", "blue", "green"}
    assert index.calibration_serial == 1  # the answer for the two-object store was never installed
    inline = StoreIndex(OcularConfig())
    inline.refresh(store)
    assert index.calibration == inline.calibration


def test_the_worker_is_sent_only_the_models_that_changed(tmp_path: Path, worker: CalibrationWorker) -> None:
    """The child mirrors the store: a commit sends the one new (or replaced) model, a delete none, and every
    answer is still the inline calibration of the whole store; a new child is sent everything again."""
    rng = np.random.default_rng(7)
    store = ObjectStore(tmp_path)
    for name, hue in (("red", 3), ("blue", 60), ("green", 30)):
        _commit(store, rng, name, hue)
    index = StoreIndex(OcularConfig(), worker=worker)

    def follow_and_compare(sent: int) -> None:
        before = worker.sent_models
        _follow(index, store)
        assert worker.sent_models - before == sent
        inline = StoreIndex(OcularConfig())
        inline.refresh(store)
        assert index.calibration_error is None and index.calibration == inline.calibration

    follow_and_compare(3)
    _commit(store, rng, "grey", 90)
    follow_and_compare(1)
    _commit(store, rng, "red", 10, views=6)  # replaced: a new model under a known name
    follow_and_compare(1)
    store.delete("blue")
    follow_and_compare(0)
    assert set(index.calibration.cue_thresholds["colour"]) == {"red", "green", "grey"}

    _kill(worker)
    _commit(store, rng, "white", 120)
    before = worker.sent_models
    _follow(index, store)
    if index.calibration_error is not None:  # the request went to the dead child: asked again, of a new one
        before = worker.sent_models
        _follow(index, store)
    assert worker.sent_models - before == len(store)  # a new child holds nothing: the whole store
    assert worker.started == 2
    inline = StoreIndex(OcularConfig())
    inline.refresh(store)
    assert index.calibration_error is None and index.calibration == inline.calibration


def test_a_channel_forgotten_while_its_request_is_served_leaves_no_mirror(tmp_path: Path,
                                                                          worker: CalibrationWorker) -> None:
    """A StoreIndex collected (forget) at any moment of its request's service: the worker keeps no models of it
    and tells the child to drop its copy with the next request."""
    rng = np.random.default_rng(8)
    store = ObjectStore(tmp_path)
    for i in range(6):
        _commit(store, rng, f"o{i}", 11 * i, views=6)
    for delay in (0.0, 0.0005, 0.002, 0.01, 0.05):
        channel = worker.channel()
        worker.submit(channel, OcularConfig(), store.items(), store.version)
        time.sleep(delay)
        worker.forget(channel)
        assert worker.settle(channel, WAIT)
        assert channel not in worker._mirrors, f"forgotten {delay} s after submit, its mirror stayed"
        assert worker.take(channel) is None
    index = StoreIndex(OcularConfig(), worker=worker)  # the worker still serves, and the child drops the copies
    _follow(index, store)
    assert index.calibration_error is None and index.calibration.calibrated
    assert worker._forgotten == [] and set(worker._mirrors) == {index._channel}


def test_a_dead_worker_is_reported_and_replaced(tmp_path: Path, worker: CalibrationWorker) -> None:
    """SIGKILL the worker process: the index says why it has no new calibration, keeps the one it had, and asks
    again, of a new worker, without another store change (tests/test_calibration_retry.py: when and how often)."""
    rng = np.random.default_rng(2)
    store = ObjectStore(tmp_path)
    _commit(store, rng, "red", 3)
    _commit(store, rng, "blue", 60)
    index = StoreIndex(OcularConfig(), worker=worker)
    _follow(index, store)
    first = index.calibration
    assert first.calibrated

    _kill(worker)
    _commit(store, rng, "green", 30, views=30)
    _follow(index, store)
    if index.calibration_error is not None:  # the request went to the dead worker
        assert "exited (signal 9)" in index.calibration_error
        assert index.calibration is first
        _follow(index, store)  # settle() submits the due retry at once, as in a replay
    assert index.calibration_error is None
    assert "green" in index.calibration.cue_thresholds["colour"]
    assert worker.started == 2


class _Unpicklable:
    def __reduce__(self) -> tuple[object, ...]:
        raise TypeError("this model cannot be pickled")


def test_a_model_that_cannot_be_pickled_mid_request_is_an_error_and_the_next_request_is_answered(
        tmp_path: Path, worker: CalibrationWorker) -> None:
    """Models go one message each: a bad one after good ones leaves the child mid-request, so it is replaced, and
    the next request (the whole store again, to the new child) gets the inline answer."""
    rng = np.random.default_rng(5)
    store = ObjectStore(tmp_path)
    for name, hue in (("red", 3), ("blue", 60), ("green", 30)):
        _commit(store, rng, name, hue)
    models = [(name, store.get(name)) for name in store.names()]
    channel = worker.channel()
    worker.submit(channel, OcularConfig(), [*models, ("bad", _Unpicklable())], version=1)
    assert worker.settle(channel, WAIT)
    answer = worker.take(channel)
    assert answer is not None and answer.calibration is None
    assert answer.error is not None and "cannot be pickled" in answer.error
    worker.submit(channel, OcularConfig(), models, version=2)
    assert worker.settle(channel, WAIT)
    answer = worker.take(channel)
    inline = StoreIndex(OcularConfig())
    inline.refresh(store)
    assert answer is not None and answer.error is None and answer.version == 2
    assert answer.calibration == inline.calibration
    assert worker.started == 2


def test_a_killed_request_is_an_error_not_a_hang(tmp_path: Path, worker: CalibrationWorker) -> None:
    """Kill the worker while it computes: the waiting request is answered with the exit status."""
    rng = np.random.default_rng(3)
    store = ObjectStore(tmp_path)
    for i in range(12):
        _commit(store, rng, f"o{i}", 7 * i, views=10)
    index = StoreIndex(OcularConfig(), worker=worker)
    index.refresh(store)
    deadline = time.monotonic() + WAIT
    while worker.pid is None and time.monotonic() < deadline:
        time.sleep(0.001)
    os.kill(worker.pid or 0, signal.SIGKILL)
    assert index.settle(WAIT)
    index.refresh(store)
    if index.calibration_serial == 0:  # killed before it answered (the usual case)
        assert index.calibration_error is not None and "exited (signal 9)" in index.calibration_error
        assert not index.calibration.calibrated


def _parent_script(store_dir: Path, seed: int, body: str) -> str:
    """A Python script for a parent process of its own: a store of 3 objects in ``store_dir``, the shared
    ``worker`` and an ``index`` using it, then ``body`` (its own indentation removed)."""
    return textwrap.dedent(f"""
        import signal, sys, time
        import numpy as np
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_calibration_worker import _commit, _follow
        from ocular_skill.config import OcularConfig
        from ocular_skill.perception.calibration_worker import CalibrationWorker
        from ocular_skill.perception.store_index import StoreIndex
        from ocular_skill.store import ObjectStore
        store = ObjectStore({str(store_dir)!r})
        rng = np.random.default_rng({seed})
        for i in range(3):
            _commit(store, rng, f"o{{i}}", 9 * i)
        worker = CalibrationWorker.shared()
        index = StoreIndex(OcularConfig(), worker=worker)
    """) + textwrap.dedent(body)


def test_the_worker_dies_with_its_parent(tmp_path: Path) -> None:
    """A SIGKILLed parent (a killed node) leaves no calibration process behind."""
    script = _parent_script(tmp_path, 4, """
        index.refresh(store)
        index.settle(60)
        print(worker.pid, flush=True)
        time.sleep(120)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        assert _alive(child)
    finally:
        parent.kill()
        parent.wait(timeout=WAIT)
    deadline = time.monotonic() + WAIT
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(child)


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads the signal masks in /proc")
def test_the_worker_ignores_sigint_and_sigttou(tmp_path: Path, worker: CalibrationWorker) -> None:
    """Its parent stops it (SIGINT), and a write to the terminal from its background process group must not stop
    it under ``stty tostop`` (SIGTTOU): both are in the child's ignored-signal mask."""
    rng = np.random.default_rng(7)
    store = ObjectStore(tmp_path)
    _commit(store, rng, "red", 3)
    index = StoreIndex(OcularConfig(), worker=worker)
    _follow(index, store)
    assert worker.pid is not None
    status = Path(f"/proc/{worker.pid}/status").read_text()
    ignored = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn:")), 16)
    for sig in (signal.SIGINT, signal.SIGTTOU):
        assert ignored >> (sig - 1) & 1, sig.name


def test_sigint_to_the_worker_process_is_ignored(tmp_path: Path, worker: CalibrationWorker) -> None:
    """SIGINT sent to the child itself neither kills it nor stops it answering: its parent owns its shutdown."""
    rng = np.random.default_rng(5)
    store = ObjectStore(tmp_path)
    _commit(store, rng, "red", 3)
    _commit(store, rng, "blue", 60)
    index = StoreIndex(OcularConfig(), worker=worker)
    _follow(index, store)
    pid = worker.pid
    assert pid is not None
    os.kill(pid, signal.SIGINT)
    time.sleep(0.5)  # time for a KeyboardInterrupt to end the child, if it raised one
    _commit(store, rng, "green", 30)
    _follow(index, store)
    assert index.calibration_error is None and "green" in index.calibration.cue_thresholds["colour"]
    assert worker.pid == pid and worker.started == 1


def test_ctrl_c_of_the_parent_prints_no_traceback_from_the_worker(tmp_path: Path) -> None:
    """A terminal's Ctrl-C (SIGINT to the whole process group) after the worker started: the parent handles it
    and exits; the child prints no KeyboardInterrupt traceback and keeps serving until the parent stops it."""
    script = _parent_script(tmp_path, 6, """
        signal.signal(signal.SIGINT, signal.default_int_handler)
        _follow(index, store)
        pid = worker.pid
        try:
            print("ready", flush=True)
            time.sleep(60)
        except KeyboardInterrupt:
            pass
        time.sleep(0.5)  # time for the child to print a traceback and die, if the SIGINT reached it
        _commit(store, rng, "late", 50)
        _follow(index, store)
        print(index.calibration_error, worker.pid == pid, worker.started, flush=True)
        sys.exit(130)
    """)
    # a session of its own, as a terminal's foreground job is, with SIGINT at its default (not ignored)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, start_new_session=True)
    try:
        assert parent.stdout is not None
        assert parent.stdout.readline() == "ready\n"
        os.killpg(parent.pid, signal.SIGINT)
        out, err = parent.communicate(timeout=WAIT)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=WAIT)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert out == "None True 1\n" and parent.returncode == 130


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by init, counts as gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_replay_settles_background_work_after_setup_and_every_tick() -> None:
    """The replay driver waits for the context's background work after setup and after each tick."""
    from ocular_skill.replay.driver import Replayer, replay_context
    from ocular_skill.sim.session import generate_session

    calls: list[float | None] = []

    class Work:
        def settle(self, timeout: float | None) -> bool:
            calls.append(timeout)
            return True

    import py_trees

    context = replay_context()
    context.background.append(Work())
    root = py_trees.behaviours.Success(name="root")
    session = generate_session(objects=1, views=2)
    frames = [session.frame(i) for i in range(3)]
    Replayer(root, context).run(frames)
    assert len(calls) == 1 + 3 and all(t is not None and t > 0 for t in calls)


def test_replay_says_when_background_work_never_finishes() -> None:
    from ocular_skill.replay.driver import Replayer, replay_context

    class Stuck:
        def settle(self, timeout: float | None) -> bool:
            return False

    import py_trees

    context = replay_context()
    context.background.append(Stuck())
    with pytest.raises(RuntimeError, match="background work"):
        Replayer(py_trees.behaviours.Success(name="root"), context).run([])


def test_a_forked_process_gets_a_worker_of_its_own() -> None:
    """The shared worker's thread and child belong to the process that made them: a fork makes a new one."""
    shared = CalibrationWorker.shared()
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: report whether it got a different worker object, then leave at once
        os.close(read)
        os.write(write, b"1" if CalibrationWorker.shared() is not shared else b"0")
        os._exit(0)
    os.close(write)
    try:
        assert os.read(read, 1) == b"1"
    finally:
        os.close(read)
        os.waitpid(pid, 0)
    assert CalibrationWorker.shared() is shared
