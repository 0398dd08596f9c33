"""Colour/depth pairing by header stamp, CameraInfo and skeleton association: frames from image streams.

The same rules for a recorded bag (:class:`~ocular_skill.bag.reader.BagReader`) and live topics (the ROS node):

- the frame stamp is the colour stamp; colour and depth are paired one-to-one by nearest stamp within
  ``sync.pair_tolerance`` (a message that has a nearer partner, or none within the tolerance, is skipped; live,
  one waiting :data:`PENDING_SPAN` behind the newest of its stream too); an image stamped exactly 0 beside images
  of its stream stamped far from 0 is skipped (:data:`SKIP_ZERO_STAMP`);
- a frame uses the newest CameraInfo stamped no later than the frame + ``pair_tolerance`` (drivers stamp it with
  the image; ``on_change`` publishers send it once); frames before the first CameraInfo are skipped;
- the skeleton is the newest sample at or before the frame (never a future one), none when it is older than
  ``sync.skeleton_max_age``; of several people the one :func:`~ocular_skill.messages.skeletons.select_person`
  picks (``sync.person``) when nobody is tracked, then that person as long as the tracker sees them
  (:class:`~ocular_skill.messages.skeletons.PersonTracker`); with ``people.several_sources`` (the node sets it
  when a second publisher is on the skeleton topic) a body frame of only other people is skipped;
- live (``jump_back``), a skeleton sample stamped far behind the camera's time base (more than ``jump_back`` before
  its newest image on arrival and before the next frame not stamped ``jump_back`` after the one before it: one
  frame stamped far ahead judges nothing) is skipped as :data:`SKIP_SKELETON_TIME_BASE`: the tracker restarted on
  a new time base while the camera kept its own. When the camera's stamps jump back, pairing restarts
  and the old time base's CameraInfo, skeletons and tracked person are forgotten.

Per-message problems are skips, counted in :attr:`FrameSync.skipped` by reason (the ``SKIP_*`` texts) and passed to
the ``on_skip`` hook with the stream (``colour``, ``depth``, ``camera_info``, ``skeleton``), the stamp and a detail. A
frame whose CameraInfo is invalid is a ``colour`` skip (:data:`SKIP_BAD_CAMERA_INFO`, one per frame lost): the invalid
CameraInfo message itself is the caller's to count, once, with :meth:`FrameSync.add_camera_info`'s reason. An
unsupported encoding raises :class:`~ocular_skill.messages.names.MessageError` (it would hit every message).
Pairing holds a colour until it is sure no nearer depth can follow (one frame period of latency live). Depth in
another frame than colour (by ``frame_id``: not registered to it?) is paired with one warning
(:func:`~ocular_skill.messages.registration.unregistered_depth`) to the ``on_warn`` hook, else this module's logger.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

from ocular_skill.clock import CLOCK_OFFSET
from ocular_skill.config import SyncConfig
from ocular_skill.messages.camera_info import intrinsics_or_reason
from ocular_skill.messages.history import StampHistory
from ocular_skill.messages.images import (
    ImageKind,
    ImageLayout,
    color_array,
    depth_array,
    image_layout,
    image_problem,
    unsupported_encoding,
)
from ocular_skill.messages.names import MessageError
from ocular_skill.messages.registration import unregistered_depth
from ocular_skill.messages.skeletons import MarkerBodies, PersonTracker, skeletons_from_markers
from ocular_skill.messages.stamps import fmt_ns, header_ns
from ocular_skill.types import CameraIntrinsics, RGBDFrame, Skeleton

SKIP_COLOR_BACKWARDS = "colour: header stamp went backwards or repeated"
SKIP_DEPTH_BACKWARDS = "depth: header stamp went backwards or repeated"
SKIP_STAMPS_JUMPED = "header stamps jumped back: pairing restarted (a restarted camera driver, a looped bag?)"
STAMP_JUMP_BACK = CLOCK_OFFSET
"""Seconds a live image stream's stamp may step back and still be a late message (dropped); a larger step back is
a new time base (a restarted driver, ``ocular play --loop``, the frames after one stamped far in the future), and
pairing starts again from it instead of dropping every later frame as "went backwards". The clock's
:data:`~ocular_skill.clock.CLOCK_OFFSET`: "another time base" means the same in pairing and on the clock."""
SKIP_COLOR_DATA = "colour: size, step and data length disagree"
SKIP_DEPTH_DATA = "depth: size, step and data length disagree"
SKIP_COLOR_UNPAIRED = "colour: no depth within pair_tolerance"
SKIP_DEPTH_UNPAIRED = "depth: no colour within pair_tolerance"
SKIP_SIZE_MISMATCH = "colour and depth sizes differ"
SKIP_ZERO_STAMP = "image header stamp is 0 (a driver not yet synced to its clock?)"
"""An image stamped exactly 0 next to an image of its stream stamped more than :data:`ZERO_GAP_NS` later (the one
before it, or else the one after it, held until it comes; several in a row stamped 0 are held as one and skipped
together): taken, it would make the time base start at 0 (a bag's first frame at 0 put every later time 1.7e9 s after
it) or restart live pairing for one frame. A stream whose time base starts at 0 (a simulation, a synthetic bag)
keeps its first frame."""
ZERO_GAP_NS = round(STAMP_JUMP_BACK * 1e9)
"""Stamps further than this from 0 make an image stamped 0 beside them a glitch (as a live stream's jump back)."""
PENDING_SPAN = 0.5
"""Seconds of stamps (live, by default) an image waits for its partner behind the newest of its own stream before it
is given up as unpaired: a bound on memory when one stream dies (60 queued 1280x720 colour images were 160 MB). Not a
multiple of ``pair_tolerance``: what it must cover is the other stream arriving late (depth registration,
transport), which the tolerance says nothing about. The live source waits ``max(PENDING_SPAN, intake.max_age)``:
a frame paired that late is stale to the tree anyway, and one paired sooner is not."""
SKIP_COLOR_WAITED = "colour: no depth came in time (given up for newer colour)"
SKIP_DEPTH_WAITED = "depth: no colour came in time (given up for newer depth)"
"""Live: an image given up after ``pending_span`` (:data:`PENDING_SPAN`) without a partner (the other stream
stalled or far behind);
the live source counts it as superseded, not dropped: the other stream is the one to blame (its stall is reported)."""
SKIP_NO_CAMERA_INFO = "no CameraInfo yet"
SKIP_BAD_CAMERA_INFO = "CameraInfo invalid"
SKIP_CAMERA_INFO_SIZE = "CameraInfo size differs from the images"
SKIP_OTHER_PERSON = "skeleton: only people other than the one tracked"
SKIP_SKELETON_TIME_BASE = "skeleton: stamped far before the camera's images (a tracker restarted on its own time base?)"
"""Live: a skeleton stamped more than :data:`STAMP_JUMP_BACK` (or ``skeleton_max_age``) before the camera's newest
image when it came and before the next frame paired after it (not one stamped far ahead of the frame before it):
it can never be a frame's skeleton."""

Stream = Literal["colour", "depth", "camera_info", "skeleton"]
SkipHook = Callable[[str, Stream, int, str], None]
"""``on_skip(reason, stream, stamp_ns, detail)``; it may raise to make skips errors (a strict reader)."""
WarnHook = Callable[[str], None]
"""``on_warn(text)``: a problem that is not a skip (frames are still made), told once per :class:`FrameSync`."""

DEFAULT_SYNC = SyncConfig()

T = TypeVar("T")
log = logging.getLogger(__name__)


def seconds_to_ns(seconds: float) -> int:
    return round(seconds * 1e9)


def fmt_gap(ns: int) -> str:
    """``13.3 ms``, ``1.500 s``: the distance between two stamps as a skip's detail prints it (the stamps themselves
    are :func:`~ocular_skill.messages.stamps.fmt_ns`, after the word "stamped", so neither reads as the other)."""
    ns = abs(ns)
    return f"{ns / 1e6:.1f} ms" if ns < 999_950_000 else f"{ns / 1e9:.3f} s"


class StampPairer(Generic[T]):
    """One-to-one nearest-stamp pairing of two streams (colour, depth) within a tolerance, in arrival order.

    :meth:`add` returns the pairs that became certain; :meth:`flush` ends the streams. ``max_pending`` (live use)
    bounds each queue: beyond it the oldest message is given up as unpaired. ``jump_back_ns`` (live use): a stamp
    more than that before its stream's previous one restarts pairing from it (:meth:`_restart`); None (a bag): it
    is dropped like any stamp going backwards. ``max_span_ns`` (live use): a message stamped more than that before
    the newest of its stream is given up as unpaired too (:data:`PENDING_SPAN`)."""

    def __init__(self, tolerance_ns: int, on_skip: SkipHook, max_pending: int | None = None,
                 jump_back_ns: int | None = None, max_span_ns: int | None = None) -> None:
        self.tol = tolerance_ns
        self.on_skip = on_skip
        self.max_pending = max_pending
        self.max_span_ns = max_span_ns
        self.jump_back_ns = jump_back_ns
        self.restarts = 0
        """Times the stamps jumped back and pairing restarted."""
        self.queues: dict[str, deque[tuple[int, T]]] = {"colour": deque(), "depth": deque()}
        self.last = {"colour": -1, "depth": -1}

    def add(self, kind: ImageKind, stamp_ns: int, item: T) -> list[tuple[T, T]]:
        """Queue one message (skipped when its stamp is not after the previous of its stream)."""
        if self.jump_back_ns is not None and self.last[kind] - stamp_ns > self.jump_back_ns:
            self._restart(kind, stamp_ns)
        if stamp_ns <= self.last[kind]:
            reason = SKIP_COLOR_BACKWARDS if kind == "colour" else SKIP_DEPTH_BACKWARDS
            last = self.last[kind]
            detail = (f"{fmt_gap(last - stamp_ns)} before the previous one, stamped {fmt_ns(last)}" if stamp_ns < last
                      else f"the previous one was stamped the same, {fmt_ns(last)}")
            self.on_skip(reason, kind, stamp_ns, detail)
            return []
        self.last[kind] = stamp_ns
        q = self.queues[kind]
        q.append((stamp_ns, item))
        out = self._drain(done=False)
        if self.max_pending is not None and len(q) > self.max_pending:
            stamp, _ = q.popleft()
            other = "depth" if kind == "colour" else "colour"
            reason = SKIP_COLOR_UNPAIRED if kind == "colour" else SKIP_DEPTH_UNPAIRED
            self.on_skip(reason, kind, stamp, f"no {other} arrived")
        span = self.max_span_ns
        while span is not None and q and stamp_ns - q[0][0] > span:
            stamp, _ = q.popleft()
            reason = SKIP_COLOR_WAITED if kind == "colour" else SKIP_DEPTH_WAITED
            self.on_skip(reason, kind, stamp, f"the newest {kind} stamped {fmt_ns(stamp_ns)}, more than "
                         f"{fmt_gap(span)} later")
        return out

    def clear(self) -> None:
        """Forget the queued messages, uncounted (the subscriptions went: nothing is lost in the streams)."""
        for q in self.queues.values():
            q.clear()

    def _restart(self, kind: ImageKind, stamp_ns: int) -> None:
        """A new time base at ``stamp_ns``: queued messages stamped after it (the old time base's) are given up as
        unpaired, and each stream's "previous stamp" is what remains queued of it (so the other stream's first
        message of the new time base is taken too)."""
        self.restarts += 1
        last = self.last[kind]
        back = f"{fmt_gap(last - stamp_ns)} before the previous one, stamped {fmt_ns(last)}"
        self.on_skip(SKIP_STAMPS_JUMPED, kind, stamp_ns, f"stamped {fmt_ns(stamp_ns)}, {back}")
        for k, q in self.queues.items():
            kept = [(s, m) for s, m in q if s <= stamp_ns]
            for s, _ in q:
                if s > stamp_ns:
                    self.on_skip(SKIP_COLOR_UNPAIRED if k == "colour" else SKIP_DEPTH_UNPAIRED, k, s,  # type: ignore[arg-type]
                                 "the stamps jumped back")
            self.queues[k] = deque(kept)
            self.last[k] = kept[-1][0] if kept else -1

    def flush(self) -> list[tuple[T, T]]:
        """End of both streams: the remaining certain pairs; the rest is skipped as unpaired."""
        return self._drain(done=True)

    def _drain(self, done: bool) -> list[tuple[T, T]]:
        cq, dq, tol, skip = self.queues["colour"], self.queues["depth"], self.tol, self.on_skip
        out: list[tuple[T, T]] = []
        while cq and dq:
            (cs, c), (ds, d) = cq[0], dq[0]
            if cs < ds - tol:
                cq.popleft()
                skip(SKIP_COLOR_UNPAIRED, "colour", cs,
                     f"nearest depth stamped {fmt_ns(ds)}, {fmt_gap(ds - cs)} later (pair_tolerance {fmt_gap(tol)})")
                continue
            if ds < cs - tol:
                dq.popleft()
                skip(SKIP_DEPTH_UNPAIRED, "depth", ds,
                     f"nearest colour stamped {fmt_ns(cs)}, {fmt_gap(cs - ds)} later (pair_tolerance {fmt_gap(tol)})")
                continue
            gap = abs(cs - ds)
            # a later colour can only be nearer to d when c is before d (and a later depth when d is before c)
            if cs < ds:
                if len(cq) < 2 and not done:
                    return out
                if len(cq) >= 2 and abs(cq[1][0] - ds) < gap:
                    cq.popleft()
                    skip(SKIP_COLOR_UNPAIRED, "colour", cs, "the depth has a nearer colour")
                    continue
            if ds < cs:
                if len(dq) < 2 and not done:
                    return out
                if len(dq) >= 2 and abs(cs - dq[1][0]) < gap:
                    dq.popleft()
                    skip(SKIP_DEPTH_UNPAIRED, "depth", ds, "the colour has a nearer depth")
                    continue
            cq.popleft()
            dq.popleft()
            out.append((c, d))
        if done:
            for cs, _ in cq:
                skip(SKIP_COLOR_UNPAIRED, "colour", cs, "no depth left")
            for ds, _ in dq:
                skip(SKIP_DEPTH_UNPAIRED, "depth", ds, "no colour left")
            cq.clear()
            dq.clear()
        return out


@dataclass
class _Pending:
    msg: Any
    layout: ImageLayout


@dataclass
class SyncedFrame:
    """A paired RGB-D frame and the skeleton associated with it (None: nobody tracked, or too old)."""

    frame: RGBDFrame
    skeleton: Skeleton | None
    stamp_ns: int
    """The colour header stamp, exact (``frame.stamp`` is seconds as a float)."""
    frame_id: str = ""
    """The colour image's ``header.frame_id`` (the optical frame of the frame's pixels and points)."""


class FrameSync:
    """Frames from Image, CameraInfo and skeleton messages by the rules of the module docstring.

    Feed the side streams (:meth:`add_camera_info`, :meth:`add_markers` / :meth:`add_skeleton`) and the images
    (:meth:`add_image`, which returns the frames that became complete); :meth:`flush` at the end of a recording.
    ``history`` bounds the CameraInfo and skeleton histories and the pairing queues for live streams (None: keep
    all, for a bag whose side topics are read first; with it, queued images also span at most ``pending_span``
    seconds of stamps, :data:`PENDING_SPAN` by default); ``jump_back`` (seconds, live streams: :data:`STAMP_JUMP_BACK`)
    restarts pairing when an image stream's stamps step back further (None: such images are dropped); ``on_warn``
    takes the warnings that are not skips (default: this module's logger)."""

    def __init__(
        self, sync: SyncConfig = DEFAULT_SYNC, *, on_skip: SkipHook | None = None, history: int | None = None,
        jump_back: float | None = None, pending_span: float = PENDING_SPAN, on_warn: WarnHook | None = None,
    ) -> None:
        self.sync = sync
        self.tol_ns = seconds_to_ns(sync.pair_tolerance)
        self.skeleton_max_age_ns = seconds_to_ns(sync.skeleton_max_age)
        self.skipped: Counter[str] = Counter()
        """Messages/frames skipped so far, by reason (``SKIP_*``)."""
        self._hook = on_skip
        self._warn: WarnHook = on_warn or log.warning
        self._registration_warned = False
        self.pairer: StampPairer[_Pending] = StampPairer(
            self.tol_ns, self._skip, max_pending=history,
            jump_back_ns=None if jump_back is None else seconds_to_ns(jump_back),
            max_span_ns=None if history is None else seconds_to_ns(pending_span))
        self.infos: StampHistory[CameraIntrinsics | str] = StampHistory(history)
        self.skeletons: StampHistory[Skeleton | None] = StampHistory(history)
        self._behind_ns = None if jump_back is None else max(seconds_to_ns(jump_back), self.skeleton_max_age_ns)
        self._behind: deque[int] = deque(maxlen=history)
        """Stamps of skeleton samples that came far behind the camera's newest image, for the next frame to judge."""
        self._jump_ns = None if jump_back is None else seconds_to_ns(jump_back)
        self._paired_ns = -1
        """Stamp of the last frame paired (-1: none yet), to tell a frame stamped far ahead of it."""
        self.people = PersonTracker(sync.person)
        """Which body of the marker arrays is the person (see the module doc)."""
        self._zero: dict[str, _Pending | None] = {"colour": None, "depth": None}
        """An image stamped 0 of each stream, held until the stream's next image tells whether it was a glitch."""
        self._zeros_before = {"colour": 0, "depth": 0}
        """Images stamped 0 that came before the held one (the same glitch, or repeats of its stamp)."""

    def _skip(self, reason: str, stream: Stream, stamp_ns: int, detail: str = "") -> None:
        if self._hook is not None:
            self._hook(reason, stream, stamp_ns, detail)
        self.skipped[reason] += 1

    # -- side streams ---------------------------------------------------------------------------------------

    def add_camera_info(self, msg: Any) -> CameraIntrinsics | str:
        """Record a CameraInfo (its intrinsics, or why they are invalid: frames using it are skipped, as ``colour``
        skips; counting the bad message itself is the caller's)."""
        got = intrinsics_or_reason(msg)
        self.infos.add(header_ns(msg), got)
        return got

    def add_skeleton(self, stamp_ns: int, skeleton: Skeleton | None) -> None:
        """Record one tracker sample (None: nobody tracked at ``stamp_ns``)."""
        self._add_skeleton(stamp_ns, skeleton, stamped=True)

    def _add_skeleton(self, stamp_ns: int, skeleton: Skeleton | None, stamped: bool) -> None:
        """Record a sample; a stamped one far behind the camera's newest image waits for the next frame to tell a
        tracker on another time base (skipped then) from a camera about to restart with it (a looped bag)."""
        camera = max(self.pairer.last.values())
        if stamped and self._behind_ns is not None and camera >= 0 and camera - stamp_ns > self._behind_ns:
            self._behind.append(stamp_ns)
        self.skeletons.add(stamp_ns, skeleton)

    def _judge_pairs(self, pairs: list[tuple[_Pending, _Pending]]) -> None:
        """Judge the waiting samples against the first of ``pairs`` not stamped more than ``jump_back`` after the
        frame paired before it: a sample that came between the halves of one frame stamped far ahead is behind that
        frame only, so the next one (back on the camera's time base, or the camera's new one) judges it."""
        prev, jump, limit = self._paired_ns, self._jump_ns, self._behind_ns
        for c, _ in pairs:
            frame_ns = header_ns(c.msg)
            if self._behind and jump is not None and limit is not None and (prev < 0 or frame_ns - prev <= jump):
                self._judge_behind(frame_ns, limit)
            prev = frame_ns
        self._paired_ns = prev

    def _judge_behind(self, frame_ns: int, limit_ns: int) -> None:
        """Skip the samples that came far behind the camera and are so before the frame paired after them too."""
        for stamp in self._behind:
            if frame_ns - stamp > limit_ns:
                frame = f"the camera's frame stamped {fmt_ns(frame_ns)}"
                self._skip(SKIP_SKELETON_TIME_BASE, "skeleton", stamp,
                           f"stamped {fmt_ns(stamp)}, {fmt_gap(frame_ns - stamp)} before {frame}")
        self._behind.clear()

    def add_markers(self, msg: Any, receive_ns: int) -> MarkerBodies:
        """Record an Azure Kinect MarkerArray (an empty one, which has no header, at ``receive_ns``); raises
        :class:`MessageError` for a malformed one."""
        bodies = skeletons_from_markers(msg)
        stamp = receive_ns if bodies.stamp_ns is None else bodies.stamp_ns
        person, others_only = self.people.choose(bodies.skeletons, stamp)
        if others_only:
            ids = ", ".join(str(s.user_id) for s in bodies.skeletons)
            self._skip(SKIP_OTHER_PERSON, "skeleton", stamp, f"bodies {ids}, none near the tracked person's torso")
        else:
            self._add_skeleton(stamp, person, stamped=bodies.stamp_ns is not None)  # an empty array: at receipt
        return bodies

    # -- images ---------------------------------------------------------------------------------------------

    def add_image(self, kind: ImageKind, msg: Any) -> list[SyncedFrame]:
        """Queue a colour or depth Image; the frames completed by it. Unsupported encoding: MessageError."""
        stamp = header_ns(msg)
        layout = image_layout(msg, kind)
        if layout is None:
            raise MessageError(unsupported_encoding(msg, kind), stamp)
        problem = image_problem(msg, layout)
        if problem is not None:
            self._skip(SKIP_COLOR_DATA if kind == "colour" else SKIP_DEPTH_DATA, kind, stamp, problem)
            return []
        item = _Pending(msg, layout)
        held, self._zero[kind] = self._zero[kind], None
        if stamp == 0 and self.pairer.last[kind] <= ZERO_GAP_NS:
            self._zero[kind] = item  # the stream's first, or near the ones before: its next image tells
            self._zeros_before[kind] += held is not None  # several stamped 0: the newest is held, for them all
            return []
        if stamp == 0:
            self._skip(SKIP_ZERO_STAMP, kind, 0, f"the {kind} image before it stamped {fmt_ns(self.pairer.last[kind])}")
            return []
        out: list[SyncedFrame] = []
        if held is not None and stamp > ZERO_GAP_NS:
            for _ in range(self._zeros_before[kind] + 1):
                self._skip(SKIP_ZERO_STAMP, kind, 0, f"the next {kind} image stamped {fmt_ns(stamp)}")
            self._zeros_before[kind] = 0
        elif held is not None:
            out = self._add_held_zero(kind, held)  # a time base that starts at 0 (a simulation)
        return out + self._add(kind, stamp, item)

    def _add_held_zero(self, kind: ImageKind, held: _Pending) -> list[SyncedFrame]:
        """The held image stamped 0, a frame like any other; the ones stamped 0 before it repeat its stamp."""
        for _ in range(self._zeros_before[kind]):
            self._skip(SKIP_COLOR_BACKWARDS if kind == "colour" else SKIP_DEPTH_BACKWARDS, kind, 0,
                       f"the next {kind} image was stamped the same, 0 (the newest is kept)")
        self._zeros_before[kind] = 0
        return self._add(kind, 0, held)

    def _add(self, kind: ImageKind, stamp: int, item: _Pending) -> list[SyncedFrame]:
        restarts = self.pairer.restarts
        pairs = self.pairer.add(kind, stamp, item)
        if self.pairer.restarts != restarts:  # a new time base: the CameraInfo and skeletons of the old one go
            self._new_time_base(stamp)
        if pairs and self._jump_ns is not None:
            self._judge_pairs(pairs)
        return self._frames(pairs)

    def _new_time_base(self, stamp_ns: int) -> None:
        """Forget the CameraInfo and skeleton samples stamped after ``stamp_ns`` and the tracked person (chosen
        afresh); the camera's newest CameraInfo is kept, re-stamped ``stamp_ns`` (an on-change publisher sends it
        once: a glitch frame stamped 0 must not lose it)."""
        newest = self.infos.values[-1] if self.infos.values else None
        self.infos.drop_after(stamp_ns + self.tol_ns)
        if newest is not None and (not self.infos.values or self.infos.values[-1] is not newest):
            self.infos.add(stamp_ns, newest)
        self.skeletons.drop_after(stamp_ns)
        self.people.reset()

    def drop_pending(self) -> None:
        """Forget the images waiting for a partner, uncounted (a live source that stopped listening)."""
        self.pairer.clear()
        self._zero = {"colour": None, "depth": None}
        self._zeros_before = {"colour": 0, "depth": 0}

    def flush(self) -> list[SyncedFrame]:
        """End of the recording: the last frames (unpaired messages are skipped)."""
        out: list[SyncedFrame] = []
        for kind in ("colour", "depth"):
            held, self._zero[kind] = self._zero[kind], None
            if held is not None:  # the stream's last image: nothing after it says it was a glitch
                out += self._add_held_zero(kind, held)
        return out + self._frames(self.pairer.flush())

    def _frames(self, pairs: list[tuple[_Pending, _Pending]]) -> list[SyncedFrame]:
        return [f for f in (self._frame(c, d) for c, d in pairs) if f is not None]

    def skeleton_at(self, stamp_ns: int) -> Skeleton | None:
        """The newest skeleton at or before ``stamp_ns`` unless older than ``skeleton_max_age`` (a fresh copy)."""
        found = self.skeletons.at_or_before(stamp_ns)
        if found is None or found[1] is None or stamp_ns - found[0] > self.skeleton_max_age_ns:
            return None
        s = found[1]
        return Skeleton(joints=dict(s.joints), confidence=dict(s.confidence), stamp=s.stamp, user_id=s.user_id)

    def _frame(self, c: _Pending, d: _Pending) -> SyncedFrame | None:
        cm, dm = c.msg, d.msg
        stamp = header_ns(cm)
        if (cm.width, cm.height) != (dm.width, dm.height):
            detail = f"colour {cm.width}x{cm.height}, depth {dm.width}x{dm.height} (depth must be registered)"
            self._skip(SKIP_SIZE_MISMATCH, "colour", stamp, detail)
            return None
        if not self._registration_warned:
            problem = unregistered_depth(str(cm.header.frame_id), str(dm.header.frame_id))
            if problem is not None:
                self._registration_warned = True
                self._warn(problem)
        found = self.infos.at_or_before(stamp + self.tol_ns)
        if found is None:
            first = "none received"
            if self.infos.stamps:
                info = self.infos.stamps[0]
                first = f"first CameraInfo stamped {fmt_ns(info)}, {fmt_gap(info - stamp)} after the frame"
            self._skip(SKIP_NO_CAMERA_INFO, "camera_info", stamp, first)
            return None
        info_stamp, intrinsics = found
        if isinstance(intrinsics, str):  # the CameraInfo itself is counted where it arrives (add_camera_info's caller)
            self._skip(SKIP_BAD_CAMERA_INFO, "colour", stamp, f"CameraInfo stamped {fmt_ns(info_stamp)}: {intrinsics}")
            return None
        if (intrinsics.width, intrinsics.height) != (cm.width, cm.height):
            detail = f"CameraInfo {intrinsics.width}x{intrinsics.height}, images {cm.width}x{cm.height}"
            self._skip(SKIP_CAMERA_INFO_SIZE, "camera_info", info_stamp, detail)
            return None
        color = color_array(cm, c.layout)
        depth = depth_array(dm, d.layout)
        frame = RGBDFrame(color, depth, intrinsics, stamp / 1e9)
        return SyncedFrame(frame, self.skeleton_at(stamp), stamp, str(cm.header.frame_id))
