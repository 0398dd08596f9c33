"""The camera of ``ocular bench speed``: the synthetic session's frames rendered in a process of their own.

On a robot the frames come from a camera driver in another process; here the simulator stands in for it, and
rendering in the measured process would count the renderer's memory as the skill's: its noisy room backgrounds
and ray tables take about 40 MB from the first frame on (VmRSS 207 -> 247 MB rendering frame 0 at 100 objects),
more than the store's indexes of 92 objects. :class:`SessionCamera` runs
``python -m ocular_skill.evaluation.speed_camera FD`` (:func:`~ocular_skill.child_process.start_child`), which
generates the same session (objects, views, seed) and answers each frame index with that frame. Request and
answer alternate, so the camera renders only while the bench waits for the next frame, never during a tick (a
wall-clock tick is not slowed by it on a shared core), and the replay stays deterministic: the frames are the
ones :meth:`~ocular_skill.sim.session.SyntheticSession.frame` renders in process.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import subprocess
import sys
import traceback
from collections.abc import Iterator
from multiprocessing.connection import Connection
from types import TracebackType
from typing import Any

import numpy as np

from ocular_skill.child_process import child_connection, start_child

WAIT_S = 120.0
"""Longest wait for one frame (the child's start, its imports and the first frame included)."""


class SessionCamera:
    """Frames of ``generate_session(objects=..., views=..., seed=...)`` from a child process (a context manager)."""

    def __init__(self, objects: int, views: int, seed: int) -> None:
        self._args = (objects, views, seed)
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None

    def __enter__(self) -> SessionCamera:
        self._proc, self._conn = start_child(__name__)
        _off_our_cores(self._proc.pid)
        self._conn.send(self._args)
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def frames(self, n: int) -> Iterator[Any]:
        """Frames 0 .. n-1, each rendered when it is asked for."""
        for index in range(n):
            yield self.frame(index)

    def frame(self, index: int) -> Any:
        """Frame ``index`` (a :class:`~ocular_skill.sim.session.SessionFrame`)."""
        conn = self._conn
        if conn is None:
            raise RuntimeError("SessionCamera: not started (use it as a context manager)")
        conn.send(index)
        if not conn.poll(WAIT_S):
            raise RuntimeError(f"SessionCamera: no frame {index} within {WAIT_S:.0f} s")
        try:
            frame, error = conn.recv()
        except EOFError:
            raise RuntimeError(f"SessionCamera: the camera process exited ({self._status()}) before frame {index}")\
                from None
        if error is not None:
            raise RuntimeError(f"SessionCamera: frame {index}: {error}")
        return _owned(frame)

    def close(self) -> None:
        """Stop the child; idempotent."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if conn is not None:
            with contextlib.suppress(OSError):
                conn.send(None)
            conn.close()
        if proc is not None:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)

    def _status(self) -> str:
        proc = self._proc
        rc = proc.poll() if proc is not None else None
        return "still running" if rc is None else f"signal {-rc}" if rc < 0 else f"status {rc}"


def _off_our_cores(pid: int) -> None:
    """Run the camera on the cores this process may not use, if there are any (under ``taskset -c 0`` on a 2-core
    machine: core 1), as a robot's camera driver does not run on the skill's core: rendering on the tick's own core
    between two ticks left its caches to the renderer, and the same sitting measured the tree overhead 6.0 / 6.2 %
    against 5.7 / 5.8 % with the frames rendered in process (``ocular bench speed --objects 10 --timer cpu``)."""
    if not (hasattr(os, "sched_getaffinity") and hasattr(os, "sched_setaffinity")):
        return
    others = set(range(os.cpu_count() or 1)) - os.sched_getaffinity(0)
    if others:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(pid, others)


def _owned(frame: Any) -> Any:
    """``frame`` with its images in arrays of their own: unpickled, they are views into the message's bytes, at an
    address that is not 64-byte aligned (48 here), which OpenCV's and numpy's vector loops take slower paths for;
    rendered in process they are fresh arrays, and so are a camera driver's decoded images."""
    rgbd = frame.frame
    owned = dataclasses.replace(rgbd, color=np.array(rgbd.color, order="C"), depth=np.array(rgbd.depth, order="C"))
    return dataclasses.replace(frame, frame=owned)


def _child_main(fd: int) -> int:
    conn = child_connection(fd)
    from ocular_skill.sim.session import generate_session

    objects, views, seed = conn.recv()
    session = generate_session(objects=objects, views=views, seed=seed)
    while True:
        try:
            index = conn.recv()
        except EOFError:
            return 0
        if index is None:
            return 0
        try:
            answer: tuple[Any, str | None] = (session.frame(index), None)
        except Exception as exc:  # a bad index: say so, keep serving
            answer = (None, traceback.format_exception_only(type(exc), exc)[-1].strip())
        try:
            conn.send(answer)
        except OSError:
            return 0


if __name__ == "__main__":
    sys.exit(_child_main(int(sys.argv[1])))
