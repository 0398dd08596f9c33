"""The bookkeeping of a recognition session: when one starts, and which of a tick's descriptors are new to it.

Recognition ranks each frame's descriptors once per cue, and only those of the current session: a session starts on
the first recognising tick after the held gesture was something else, after a gap with no recognising tick (a
learning cycle ran instead) or after the store changed. Interleaving hands a frame's ORB features over a tick late
(stamped with their own frame), 3D descriptors come rate-limited, and a camera slower than the tick rate shows one
frame on several ticks, so each cue keeps the stamp of the last frame it ranked. Any pipeline recognising from a
stream does this; :class:`~ocular_skill.behaviours.recognition.Recognise` is that pipeline in the tree. Plain
numbers in, plain numbers out: times, stamps and the store index's counters are passed in.
"""

from __future__ import annotations

import math

SESSION_GOES_ON = 0
""":meth:`RecognitionSession.tick`: the tick continues the session and no new calibration landed."""
SESSION_STARTED = 1
""":meth:`RecognitionSession.tick`: the tick starts a new session (its predictions, texture, calibration afresh)."""
CALIBRATION_LANDED = 2
""":meth:`RecognitionSession.tick`: the session goes on, and the store index installed a new calibration."""

ORB = 1
"""Bit of :meth:`RecognitionSession.admit`: the tick's ORB features are new and of this session."""
COLOUR = 2
"""Bit of :meth:`RecognitionSession.admit`: the tick's colour histogram is of a new frame."""
SHAPE = 4
"""Bit of :meth:`RecognitionSession.admit`: the tick's 3D descriptors are new and of this session."""

_NEVER = -math.inf


class RecognitionSession:
    """One recognition session: its start, its floor, the last frame ranked per cue, the calibration it was given.

    Per recognising tick, :meth:`tick` (does it start a session, did a calibration land?) and then :meth:`admit`
    (which cues' descriptors to rank); :meth:`end` when a tick does not recognise. Descriptors older than the
    session's first frame (``floor``) are not used, nor ORB / 3D ones stamped after the tick's frame (left from
    before the clock went back: an earlier time base's). A new run (the clock went back) is a new object.
    """

    __slots__ = ("calibration_serial", "floor", "last_2d", "last_3d", "last_orb", "last_tick", "version")

    def __init__(self) -> None:
        self.last_tick: float | None = None
        """Clock time of the last recognising tick of this session; None: no session."""
        self.version: int | None = None
        """The store index version the session started on."""
        self.floor = _NEVER
        """Stamp of the session's first frame: older descriptors are not this session's."""
        self.last_orb = _NEVER
        """Stamp of the frame whose ORB features were ranked last (interleaving hands them over a tick late)."""
        self.last_2d = _NEVER
        """Stamp of the frame whose colour was ranked last."""
        self.last_3d = _NEVER
        """Stamp of the frame whose 3D descriptors were ranked last."""
        self.calibration_serial: int | None = None
        """The store index's ``calibration_serial`` of the calibration last handed out."""

    def tick(self, now: float, frame_stamp: float, version: int | None, calibration_serial: int,
             max_gap: float) -> int:
        """A recognising tick at clock time ``now`` on the frame stamped ``frame_stamp``, the store index at
        ``version`` with calibration ``calibration_serial``: :data:`SESSION_STARTED` when it starts a session (no
        session, more than ``max_gap`` seconds since the last tick, or another version: the floor is this frame and
        no cue has ranked anything), else :data:`CALIBRATION_LANDED` when the calibration changed since it was last
        handed out, else :data:`SESSION_GOES_ON`."""
        last = self.last_tick
        self.last_tick = now
        if last is None or now - last > max_gap or self.version != version:
            self.version = version
            self.floor = frame_stamp
            self.last_orb = self.last_2d = self.last_3d = _NEVER
            self.calibration_serial = calibration_serial
            return SESSION_STARTED
        if self.calibration_serial != calibration_serial:
            self.calibration_serial = calibration_serial
            return CALIBRATION_LANDED
        return SESSION_GOES_ON

    def admit(self, orb_frame: float | None, stamp_2d: float | None, stamp_3d: float | None,
              frame_stamp: float) -> int:
        """Which of this tick's descriptors to rank, as the bits :data:`ORB`, :data:`COLOUR`, :data:`SHAPE`; each
        admitted is recorded as ranked. ``stamp_2d``: the stamp of the 2D features (None: none this tick);
        ``orb_frame``: the frame their ORB features are of (None: none), admitted when newer than the last ranked
        and between the floor and ``stamp_2d``; the colour when ``stamp_2d`` is newer than the last ranked;
        ``stamp_3d``: the 3D descriptors' (None: none), admitted when newer than the last ranked and between the
        floor and ``frame_stamp``. They are recorded before the caller ranks them: should a ranking raise (a bug, in
        production mode), none of this tick's admitted descriptors is offered again (the next frame's are)."""
        new = 0
        if stamp_2d is not None:
            if orb_frame is not None and orb_frame > self.last_orb and self.floor <= orb_frame <= stamp_2d:
                self.last_orb = orb_frame
                new = ORB
            if stamp_2d > self.last_2d:
                self.last_2d = stamp_2d
                new |= COLOUR
        if stamp_3d is not None and stamp_3d > self.last_3d and self.floor <= stamp_3d <= frame_stamp:
            self.last_3d = stamp_3d
            new |= SHAPE
        return new

    def end(self) -> None:
        """The held gesture is not recognise: the next recognising tick starts a new session."""
        self.last_tick = None
