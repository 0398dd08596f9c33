"""A helper process of this package: ``python -m <module> FD``, talking over a socket pair as a
:class:`multiprocessing.connection.Connection`.

Started with :mod:`subprocess` rather than :mod:`multiprocessing`, so it works from any process (a daemonic
``multiprocessing`` worker, as ``ocular bench speed`` runs each scale in, may not start children of its own) and
imports only what its module imports. Used by the calibration worker and by the benchmark's camera process.

The parent owns the child's shutdown: the child runs in a process group of its own and ignores SIGINT, so a
terminal's Ctrl-C (SIGINT to the whole foreground group) reaches the parent alone, which then stops the child,
instead of also raising ``KeyboardInterrupt`` in the child and printing its traceback over the parent's exit. The
child exits when its connection closes (EOF) and is SIGKILLed if its parent dies first.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
from multiprocessing.connection import Connection
from pathlib import Path


def start_child(module: str) -> tuple[subprocess.Popen[bytes], Connection]:
    """Start ``python -m module FD`` (this interpreter, this package importable, stdin and stdout closed) and
    return it with this side of the connection; the child serves :func:`child_connection` ``(FD)``."""
    ours, theirs = socket.socketpair()
    package_root = str(Path(__file__).resolve().parents[1])  # the child imports this very package
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH", "")) if p)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", module, str(theirs.fileno())], pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, env=env, close_fds=True,
            process_group=0,  # not in the terminal's foreground group: Ctrl-C is the parent's to handle
        )
    except BaseException:
        ours.close()
        raise
    finally:
        theirs.close()
    return proc, Connection(ours.detach())


def child_connection(fd: int) -> Connection:
    """In the child: the connection to the parent on ``fd``, after making this process ignore SIGINT (the parent
    stops it) and SIGTTOU, and die with its parent. SIGTTOU: the child is in a background process group, so under
    ``stty tostop`` its first write to the terminal (a warning on the stderr it shares) would stop it, and its
    parent would wait for an answer that never comes; ignored, the write goes through."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGTTOU"):
        signal.signal(signal.SIGTTOU, signal.SIG_IGN)
    die_with_parent()
    return Connection(fd)


def die_with_parent() -> None:
    """Linux: SIGKILL this process when its parent dies (a killed node leaves no child behind)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
