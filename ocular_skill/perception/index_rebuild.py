"""Fresh ORB and 3D indexes of a store that outgrew its incremental ones, built off the tick in a thread.

A learning commit updates the indexes incrementally (:meth:`OrbIndex.build` and :meth:`ShapeIndex.build` with
``previous``) so that it costs the new object's share: the ORB vocabulary is kept though its leaves fill up, and the
3D histograms of objects learned since the KD-forest was built are searched exactly in a tail. Both searches slow
down as a session learns (issue 12, ``ocular bench speed --objects 10``, all ten objects learned in the session: the
vocabulary trained on the first objects has leaves of 111 instead of 48 descriptors, and 11 861 of 14 745 stored
histograms sit in the exact tail, 2.7 of the 3D match's 5 ms). Indexing everything afresh costs too much for a tick
(a 2-tree forest over 15 000 histograms ~20 ms, a vocabulary of 256 leaves ~40 ms), so :class:`IndexRebuild`
builds them, as setup would, in a daemon thread at the lowest CPU priority (``nice`` 19 where the OS allows it):
OpenCV releases the GIL while it trains the forest and measures Hamming distances, and the tick keeps ranking with
the incremental indexes until the fresh ones are installed. The thread starts after the tick that asked for it: at
the replay's settle after that tick, else at the next tick's refresh (on a robot it then runs in the time the
ticks leave, and may hold the GIL for up to the interpreter's switch interval, 5 ms, when a tick wants it).

:func:`outgrown` says when: the exact 3D tail holds a quarter of the forest's histograms (and at least
``_KD_MIN_ROWS``), the store holds 1.5 times the descriptors the ORB vocabulary was trained on, or enough for the
inverted file while the search is still exact because the incremental build trains no vocabulary in the tick
(``OrbIndex.build(train_vocabulary=False)``).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Mapping, Sequence

import numpy as np

from ocular_skill.config import MatchingConfig
from ocular_skill.perception.match2d import _IVF_MIN_DESCRIPTORS, OrbIndex
from ocular_skill.perception.match3d import _KD_MIN_ROWS, ShapeIndex

_VOCABULARY_GROWTH = 1.5
"""An ORB vocabulary trained on N descriptors is retrained in the background once the store holds this many times N
(its leaves then hold about this many times the descriptors a fresh vocabulary's would, and a query compares that
many times the candidates)."""

_TAIL_SHARE = 4
"""The 3D forest is rebuilt in the background once the exact tail holds 1 / this of the forest's histograms: in the
10 x 10 session (one core, p50 of the 3D match) a forest of 10 293 histograms alone took 4.2 ms, with a tail of 1 500
/ 3 000 / 4 452 histograms 4.7 / 5.3 / 6.1 ms, while a rebuild costs about 1.3 us of CPU per histogram."""


def outgrown(orb: OrbIndex, shape: ShapeIndex) -> tuple[bool, bool]:
    """(whether the ORB index, whether the 3D index) would search faster indexed afresh (module doc)."""
    tail, forest = shape.segment_rows()
    shape_stale = shape.cfg.shape_checks > 0 and tail >= max(_KD_MIN_ROWS, forest / _TAIL_SHARE)
    n_orb = sum(orb.n_descriptors)
    trained_on = orb.vocabulary_trained_on()
    untrained = orb.backend == "bruteforce" and orb.cfg.orb_matcher == "ivf" and n_orb >= _IVF_MIN_DESCRIPTORS
    grown = trained_on is not None and orb.cfg.orb_words == 0 and n_orb >= _VOCABULARY_GROWTH * trained_on
    return untrained or grown, shape_stale


def fresh_indexes(orb_views: Mapping[str, Sequence[np.ndarray]] | None,
                  shape_views: Mapping[str, Sequence[np.ndarray]] | None,
                  cfg: MatchingConfig) -> tuple[OrbIndex | None, ShapeIndex | None]:
    """The indexes a store's views get when built from scratch (what setup builds), each only if its views are given
    (None: that index is kept; rebuilding a 3D forest the store has not outgrown would double its memory for
    nothing: 35 MB at 100 objects)."""
    return (None if orb_views is None else OrbIndex.build(orb_views, cfg),
            None if shape_views is None else ShapeIndex.build(shape_views, cfg))


class IndexRebuild:
    """:func:`fresh_indexes` of one store version (of the views given), computed in a low-priority daemon thread once
    :meth:`start` ed.

    ``version`` is the store version the views are of; :meth:`result` gives the indexes once :meth:`done` (or raises
    what the build raised), :meth:`wait` starts it if need be and blocks until then (False on timeout). The thread
    is not started on creation: a tick that asks for a rebuild should not share its own remaining work with it
    (the build holds the GIL between its OpenCV calls, and the speed bench's ``--timer cpu`` is the process's CPU
    time, so it would count the build in that tick).
    """

    def __init__(self, version: int, orb_views: Mapping[str, Sequence[np.ndarray]] | None,
                 shape_views: Mapping[str, Sequence[np.ndarray]] | None, cfg: MatchingConfig) -> None:
        self.version = version
        self._done = threading.Event()
        self._result: tuple[OrbIndex | None, ShapeIndex | None] | None = None
        self._error: BaseException | None = None
        views = (None if orb_views is None else dict(orb_views), None if shape_views is None else dict(shape_views))
        self._thread = threading.Thread(target=self._run, args=(*views, cfg),
                                        name="ocular-index-rebuild", daemon=True)
        self.started = False

    def start(self) -> None:
        """Start the build (once; later calls do nothing)."""
        if not self.started:
            self.started = True
            self._thread.start()

    def _run(self, orb_views: dict[str, Sequence[np.ndarray]] | None,
             shape_views: dict[str, Sequence[np.ndarray]] | None, cfg: MatchingConfig) -> None:
        lowest_priority()
        try:
            self._result = fresh_indexes(orb_views, shape_views, cfg)
        except Exception as exc:  # handed to the tick by result(), which reports it
            self._error = exc
        finally:
            self._done.set()

    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        self.start()
        return self._done.wait(timeout)

    def result(self) -> tuple[OrbIndex | None, ShapeIndex | None]:
        """The fresh (ORB, 3D) indexes (None: not rebuilt); raises what the build raised. Only once :meth:`done`."""
        if not self._done.is_set():
            raise RuntimeError("the index rebuild has not finished")
        if self._error is not None:
            raise self._error
        if self._result is None:
            raise RuntimeError("the index rebuild finished without indexes")
        return self._result


def lowest_priority() -> None:
    """Give the calling thread ``nice`` 19 (Linux schedules threads as tasks), so it only takes CPU the tick leaves;
    nothing elsewhere (other systems read the id as a process's) or where the OS does not allow it."""
    if sys.platform != "linux":
        return
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
