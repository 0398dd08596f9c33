"""The held-out calibration of a store in a low-priority worker process, so a learning commit never stalls the tick.

:func:`~ocular_skill.perception.calibration.calibrate_index` ranks every held-out learned view against indexes
rebuilt without it: about 1.3 s of CPU at 10 objects x 10 views and 24 s at 100 (issue 12). Run in the tick that
sees the store change, it freezes the skill for that long. :class:`CalibrationWorker` runs it instead in one child
process per Python process (started on first use, ``nice`` 19 so it only takes CPU the tick leaves, killed with
its parent), shared by every :class:`~ocular_skill.perception.store_index.StoreIndex` of the process. Meanwhile
the index keeps ranking with the calibration it had: a new object is judged by the global thresholds until its
own are measured, which on this machine takes about as long as the CPU time above.

Protocol: a :class:`StoreIndex` :meth:`submits <CalibrationWorker.submit>` ``(config, models, version)`` under its
channel; only the newest request of a channel waits (a burst of commits calibrates once, for the last). A thread of
this process sends it to the child and blocks, GIL released, for the answer, which :meth:`~CalibrationWorker.take`
hands back on a later tick. The child mirrors each channel's models: a request carries the store's object names
and only the models that are not the very objects sent before (a store replaces a model it changes, never edits
it), so a commit sends one object rather than the whole store, whose pickling holds the GIL on the tick's core.
The request's header (names, how many models follow) and each model it carries go as messages of their own: a
first request of 100 objects x 10 views pickles ~16 MB, which as one message was held whole in each process at
once; one model at a time holds ~0.2 MB (the parent's peak RSS after that first calibration 156 -> 141 MB, the
tree's process in ``ocular bench speed --objects 100`` 250 -> 223 MB). A model that cannot be pickled leaves the
child waiting mid-request: it is stopped, and the next request starts a new one.
:meth:`~CalibrationWorker.settle` waits for a channel's answer: the replay driver calls it after every tick, so a
replay applies each calibration on the tick after the commit, on every run alike (deterministic), while a robot's
tick never waits. A child that dies (killed, out of memory) answers with an error naming its exit status
(``worker_died``); the next request starts a new one, sent every model again (a :class:`StoreIndex` re-submits
the request the death lost, a bounded number of times).

The child is ``python -m ocular_skill.perception.calibration_worker FD``: it imports the recogniser only (OpenCV,
not Open3D: ~0.3 s and ~55 MB) and serves requests on the socket ``FD`` until its parent closes it.
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import os
import subprocess
import sys
import threading
import traceback
from collections import OrderedDict
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any, ClassVar

from ocular_skill.allocator import peak_rss_mb
from ocular_skill.child_process import child_connection, start_child
from ocular_skill.perception.calibration import Calibration


@dataclass(frozen=True)
class CalibrationAnswer:
    """What the worker answered for one request: the ``calibration`` of store ``version``, or an ``error``;
    ``worker_died``: the error is the child's death (killed, out of memory), not the request's, so asking again
    (a new child) may succeed."""

    version: int
    calibration: Calibration | None
    error: str | None = None
    worker_died: bool = False


@dataclass(frozen=True)
class _Request:
    channel: int
    version: int
    config: Any
    models: list[tuple[str, Any]]


class CalibrationWorker:
    """One calibration child process serving many channels (one per :class:`StoreIndex`). Thread-safe.

    ``CalibrationWorker.shared()`` is the process's worker; tests may make their own and :meth:`close` it.
    """

    _shared: ClassVar[CalibrationWorker | None] = None
    _shared_lock: ClassVar[threading.Lock] = threading.Lock()

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._pending: OrderedDict[int, _Request] = OrderedDict()  # channel -> newest request not yet sent
        self._busy: int | None = None  # the channel whose request the child is computing
        self._answers: dict[int, CalibrationAnswer] = {}
        self._mirrors: dict[int, dict[str, Any]] = {}  # channel -> the models the current child holds, by name
        self._forgotten: list[int] = []  # channels whose mirror the child is to drop with the next request
        self._gone: set[int] = set()  # channels forgotten while their request was with the serving thread
        self.sent_models = 0  # models pickled to a child (the rest of each request were already there)
        self.child_peak_rss_mb: float | None = None  # the highest peak RSS a child reported with an answer
        self._channels = itertools.count(1)
        self._closed = False
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self._thread: threading.Thread | None = None
        self.started = 0  # child processes started (a restart after a crash counts)
        self._pid = os.getpid()  # a forked copy of this process must not use this worker's thread and child

    @classmethod
    def shared(cls) -> CalibrationWorker:
        """The worker of this process, created on first use (and anew in a forked child) and closed at exit."""
        with cls._shared_lock:
            if cls._shared is None or cls._shared._closed or cls._shared._pid != os.getpid():
                cls._shared = cls()
                atexit.register(cls._shared.close)
            return cls._shared

    def channel(self) -> int:
        """A new channel number (one per client)."""
        return next(self._channels)

    def submit(self, channel: int, config: Any, models: list[tuple[str, Any]], version: int) -> None:
        """Ask for the calibration of ``models`` (a store's items at ``version``); replaces the channel's waiting
        request, if any, and any answer not yet taken."""
        with self._cond:
            if self._closed:
                raise RuntimeError("the calibration worker is closed")
            self._pending.pop(channel, None)
            self._pending[channel] = _Request(channel, version, config, list(models))
            self._answers.pop(channel, None)
            if self._thread is None:
                self._thread = threading.Thread(target=self._serve, name="ocular-calibration", daemon=True)
                self._thread.start()
            self._cond.notify_all()

    def busy(self, channel: int) -> bool:
        """Whether a request of ``channel`` waits or is being computed."""
        with self._cond:
            return channel in self._pending or self._busy == channel

    def take(self, channel: int) -> CalibrationAnswer | None:
        """The channel's answer, once (None while it is still being computed, or when nothing was asked)."""
        with self._cond:
            return self._answers.pop(channel, None)

    def settle(self, channel: int, timeout: float | None = None) -> bool:
        """Wait until the channel's request is answered; False if ``timeout`` seconds passed first."""
        with self._cond:
            return self._cond.wait_for(lambda: channel not in self._pending and self._busy != channel, timeout)

    def forget(self, channel: int) -> None:
        """Drop the channel's waiting request and answer (its client is gone)."""
        with self._cond:
            self._pending.pop(channel, None)
            self._answers.pop(channel, None)
            if self._mirrors.pop(channel, None) is not None:
                self._forgotten.append(channel)
            if self._busy == channel:  # its request may create the mirror after this: _serve drops it then
                self._gone.add(channel)

    def close(self) -> None:
        """Stop the child (a calibration in progress is abandoned) and the thread; idempotent."""
        with self._cond:
            self._closed = True
            self._pending.clear()
            self._cond.notify_all()
            proc, conn = self._proc, self._conn
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if conn is not None:
            conn.close()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=10)

    @property
    def pid(self) -> int | None:
        """The running child's process id (None before the first request or after it died)."""
        proc = self._proc
        return proc.pid if proc is not None and proc.poll() is None else None

    # -- the thread that talks to the child ------------------------------------------------------------------

    def _serve(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._closed or bool(self._pending))
                if self._closed:
                    return
                channel, request = self._pending.popitem(last=False)
                self._busy = channel
            answer = self._ask(request)
            with self._cond:
                self._busy = None
                if channel in self._gone:  # forgotten meanwhile: no answer, and the child drops its mirror
                    self._gone.discard(channel)
                    if self._mirrors.pop(channel, None) is not None:
                        self._forgotten.append(channel)
                elif channel not in self._pending and not self._closed:  # a newer request makes this one stale
                    self._answers[channel] = answer
                self._cond.notify_all()

    def _ask(self, request: _Request) -> CalibrationAnswer:
        try:
            conn = self._connection()
            with self._cond:  # forget() runs on other threads
                mirror = self._mirrors.setdefault(request.channel, {})
                forgotten, self._forgotten = self._forgotten, []
            names = [name for name, _ in request.models]
            changed = [(name, model) for name, model in request.models if mirror.get(name) is not model]
            try:
                conn.send((request.channel, request.version, request.config, names, len(changed), forgotten))
            except BaseException:
                with self._cond:
                    self._forgotten.extend(forgotten)
                raise
            try:
                for item in changed:  # one message each: neither process holds the whole request pickled
                    conn.send(item)
            except (EOFError, OSError):
                raise  # the child is gone: reaped below, with its exit status
            except BaseException:
                self._reap()  # the child waits for the rest of the request: a new one starts with the next
                raise
            self.sent_models += len(changed)
            mirror.update(changed)  # what the child now holds, kept alive here so identity stays meaningful
            for name in set(mirror) - set(names):
                del mirror[name]
            version, calibration, error, peak_mb = conn.recv()
            if peak_mb is not None:
                self.child_peak_rss_mb = max(peak_mb, self.child_peak_rss_mb or 0.0)
            return CalibrationAnswer(version, calibration, error)
        except (EOFError, OSError) as exc:
            status = self._reap()
            reason = "closed" if self._closed else f"exited ({status})" if status else f"failed: {exc}"
            return CalibrationAnswer(request.version, None, f"the calibration worker process {reason}",
                                     worker_died=not self._closed)
        except Exception as exc:  # e.g. a model that cannot be pickled: say so, keep serving
            return CalibrationAnswer(request.version, None, f"calibration request failed: {type(exc).__name__}: {exc}")

    def _connection(self) -> Connection:
        if self._conn is not None and self._proc is not None and self._proc.poll() is None:
            return self._conn
        self._reap()
        self._proc, self._conn = start_child(__name__)
        with self._cond:  # a new child holds no models yet
            self._mirrors.clear()
            self._forgotten.clear()
        self.started += 1
        return self._conn

    def _reap(self) -> str:
        """Close the connection to a dead (or to be replaced) child; its exit status as words ("" if none)."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if conn is not None:
            with contextlib.suppress(OSError):
                conn.close()
        if proc is None:
            return ""
        if proc.poll() is None:
            proc.kill()
        rc = proc.wait(timeout=10)
        return f"signal {-rc}" if rc < 0 else f"status {rc}"


def _child_main(fd: int) -> int:
    """The child: lowest priority, die with the parent, answer requests until the parent hangs up."""
    with contextlib.suppress(OSError, AttributeError):
        os.nice(19)
    conn = child_connection(fd)
    from ocular_skill.perception.calibration import calibrate_index
    from ocular_skill.perception.store_index import StoreIndex

    mirrors: dict[int, dict[str, Any]] = {}  # channel -> name -> model, as the parent's mirror of this child
    while True:
        try:
            channel, version, config, names, count, forgotten = conn.recv()
            changed = [conn.recv() for _ in range(count)]
        except EOFError:
            return 0
        for gone in forgotten:
            mirrors.pop(gone, None)
        mirror = mirrors.setdefault(channel, {})
        mirror.update(changed)
        for name in set(mirror) - set(names):
            del mirror[name]
        try:
            answer: tuple[int, Calibration | None, str | None] = (
                version, calibrate_index(StoreIndex(config), [(name, mirror[name]) for name in names]), None)
        except Exception as exc:
            detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
            answer = (version, None, f"calibration failed: {detail}")
        try:
            conn.send((*answer, peak_rss_mb()))
        except OSError:
            return 0


if __name__ == "__main__":
    sys.exit(_child_main(int(sys.argv[1])))
