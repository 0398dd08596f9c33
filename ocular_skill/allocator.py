"""glibc malloc tuned for the tick: fixed mmap and trim thresholds, so per-frame temporaries reuse the heap.

glibc serves an allocation above ``M_MMAP_THRESHOLD`` (128 KB at start) with a fresh ``mmap`` and unmaps it on
free; the threshold rises dynamically to the largest such block freed so far (up to 32 MB), and free memory at
the top of the heap beyond ``M_TRIM_THRESHOLD`` goes back to the system. The matchers' per-frame temporaries are a
few MB, so whether each frame pays for fresh zeroed pages depended on what the process had freed before: a
change that only made the ORB vocabulary's training temporaries smaller (172cf81) left the threshold low, and
``OrbIndex.rank`` on 205 query descriptors went from 2.0 to 5.4-6.1 ms on 4 of 8 queries, the same index bit for
bit. Measured with ``taskset -c 0 ocular bench speed --objects 10 --timer cpu`` (HEAD a87e401, same run): tick
p95 21.7 -> 14.7 ms, matching p95 13.1 -> 6.4 ms, peak RSS 237 -> 236 MB with ``MALLOC_MMAP_THRESHOLD_=32 MB``
and ``MALLOC_TRIM_THRESHOLD_=128 MB``; the mmap threshold alone made it worse (p95 31.9 ms: freed heap was
trimmed and faulted in again).

:func:`tune` sets the same two values with ``mallopt`` once per process (the behaviours call it when built).
Nothing happens off glibc, when the environment already sets either ``MALLOC_*_THRESHOLD_`` variable (the
user's choice wins), or with ``OCULAR_MALLOC_TUNING=0``.

:func:`release` is the other direction, for batch work between its steps: ``malloc_trim(0)`` hands every free
page of the heap back to the system. The calibration worker calls it between its folds, each of which builds an
index of the store and drops the previous one: freed index memory otherwise stays resident (fragmented below
live blocks), and the worker's peak at 100 objects x 10 views was 153 MB instead of 137 (issue 12).
:func:`peak_rss_mb` is what such figures are read with.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import sys

MMAP_THRESHOLD = 32 * 1024 * 1024
"""Bytes: allocations below this come from the heap (glibc's own upper bound for the dynamic threshold)."""

TRIM_THRESHOLD = 128 * 1024 * 1024
"""Bytes of free memory at the top of the heap kept for the next frames instead of returned to the system."""

_M_TRIM_THRESHOLD = -1  # mallopt parameter numbers of glibc's malloc.h
_M_MMAP_THRESHOLD = -3

_ENV_OFF = "OCULAR_MALLOC_TUNING"
_ENV_GLIBC = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")

_state: str | None = None


def tune() -> str:
    """Set the thresholds once per process; returns what happened: "tuned", "off" (``OCULAR_MALLOC_TUNING=0``),
    "environment" (glibc variables already set), "unavailable" (not glibc) or "failed" (mallopt refused)."""
    global _state
    if _state is not None:
        return _state
    if os.environ.get(_ENV_OFF, "").strip().lower() in ("0", "false", "no", "off"):
        _state = "off"
    elif any(name in os.environ for name in _ENV_GLIBC):
        _state = "environment"
    else:
        _state = _mallopt()
    return _state


def release() -> bool:
    """Return the heap's free pages to the system (glibc ``malloc_trim(0)``); False off glibc or when nothing was
    returned. Costs a walk of the heap (milliseconds at a few hundred MB): call it between batch steps, never per
    tick (the next tick would fault its temporaries in again)."""
    trim = _libc_function("malloc_trim")
    if trim is None:
        return False
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return bool(trim(0))


def peak_rss_mb() -> float | None:
    """This process's peak resident memory so far, MB: Linux's ``VmHWM``, since ``ru_maxrss`` also counts the
    forked copy of the parent a child was before its ``exec`` (a calibration worker child measured 57 MB there
    and 72 MB by ``ru_maxrss``); elsewhere ``ru_maxrss``; None where neither exists."""
    with contextlib.suppress(OSError, StopIteration, ValueError), open("/proc/self/status") as status:
        return int(next(line.split()[1] for line in status if line.startswith("VmHWM:"))) / 1024.0
    try:
        import resource
    except ImportError:
        return None
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kilobytes (bytes on macOS)
    return kb / (1024.0 * 1024.0) if sys.platform == "darwin" else kb / 1024.0


_libc: list[ctypes.CDLL | None] = []  # loaded once: find_library runs ldconfig in a forked child


def _libc_function(name: str) -> ctypes._CFuncPtr | None:  # type: ignore[name-defined]
    if not _libc:
        try:
            _libc.append(ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6"))
        except OSError:
            _libc.append(None)
    return getattr(_libc[0], name, None)


def _mallopt() -> str:
    mallopt = _libc_function("mallopt")
    if mallopt is None:
        return "unavailable"
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    return "tuned" if ok else "failed"
