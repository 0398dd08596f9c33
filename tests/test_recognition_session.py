"""RecognitionSession: when a recognition session starts and which of a tick's descriptors are new to it (no tree)."""

from __future__ import annotations

import math

from ocular_skill.perception.recognition_session import (
    CALIBRATION_LANDED,
    COLOUR,
    ORB,
    SESSION_GOES_ON,
    SESSION_STARTED,
    SHAPE,
    RecognitionSession,
)

GAP = 0.5


def started(t: float = 1.0, version: int = 1, serial: int = 1) -> RecognitionSession:
    """A session started by a tick at ``t`` on the frame stamped ``t``."""
    session = RecognitionSession()
    assert session.tick(t, t, version, serial, GAP) == SESSION_STARTED
    return session


def test_the_first_tick_starts_a_session_on_its_frame_and_the_next_goes_on():
    session = RecognitionSession()
    assert session.tick(1.0, 0.98, 3, 1, GAP) == SESSION_STARTED
    assert session.floor == 0.98 and session.version == 3 and session.last_tick == 1.0
    assert session.tick(1.03, 1.01, 3, 1, GAP) == SESSION_GOES_ON
    assert session.floor == 0.98 and session.last_tick == 1.03


def test_a_gap_over_max_gap_starts_a_new_session_and_forgets_what_was_ranked():
    session = started(1.0)
    assert session.admit(1.0, 1.0, 1.0, 1.0) == ORB | COLOUR | SHAPE
    assert session.tick(1.5, 1.5, 1, 1, GAP) == SESSION_GOES_ON  # exactly max_gap: the same session
    assert session.tick(2.01, 2.0, 1, 1, GAP) == SESSION_STARTED
    assert session.floor == 2.0
    assert session.last_orb == session.last_2d == session.last_3d == -math.inf


def test_max_gap_is_the_one_passed_on_each_tick():
    session = started(1.0)
    assert session.tick(1.4, 1.4, 1, 1, 0.5) == SESSION_GOES_ON
    assert session.tick(1.8, 1.8, 1, 1, 0.3) == SESSION_STARTED


def test_a_store_version_change_starts_a_new_session():
    session = started(1.0, version=1)
    assert session.tick(1.03, 1.03, 2, 1, GAP) == SESSION_STARTED
    assert session.version == 2 and session.floor == 1.03


def test_a_new_calibration_is_said_once_within_a_session_and_taken_with_a_new_one():
    session = started(1.0, serial=1)
    assert session.tick(1.03, 1.03, 1, 2, GAP) == CALIBRATION_LANDED
    assert session.tick(1.06, 1.06, 1, 2, GAP) == SESSION_GOES_ON
    assert session.tick(1.09, 1.09, 2, 3, GAP) == SESSION_STARTED  # the session start hands it out
    assert session.tick(1.12, 1.12, 2, 3, GAP) == SESSION_GOES_ON


def test_the_session_ends_when_a_tick_does_not_recognise():
    session = started(1.0)
    session.end()
    assert session.last_tick is None
    assert session.tick(1.03, 1.03, 1, 1, GAP) == SESSION_STARTED  # at once after: a new session all the same


def test_descriptors_older_than_the_sessions_first_frame_are_refused():
    session = started(3.0)
    assert session.admit(2.9, 3.0, 2.95, 3.0) == COLOUR  # ORB and 3D of the frame before the session's first
    assert session.admit(3.0, 3.0, 3.0, 3.0) == ORB | SHAPE  # the first frame's own are this session's


def test_orb_handed_over_a_tick_late_is_admitted_once():
    session = started(3.0)
    assert session.admit(None, 3.0, None, 3.0) == COLOUR  # interleaved: no ORB on this tick
    assert session.admit(3.0, 3.1, None, 3.1) == ORB | COLOUR  # the frame before's, a tick late
    assert session.last_orb == 3.0 and session.last_2d == 3.1
    assert session.admit(3.0, 3.1, None, 3.1) == 0  # a slow camera: the same frame, the same ORB again
    assert session.admit(3.1, 3.1, None, 3.1) == ORB  # the frame shown again, its ORB handed over now


def test_orb_of_a_later_frame_than_the_2d_features_is_refused():
    session = started(3.0)
    assert session.admit(3.5, 3.1, None, 3.1) == COLOUR  # an earlier time base's, left from before the clock went back
    assert session.last_orb == -math.inf


def test_3d_of_a_later_frame_is_refused_and_new_3d_admitted_once():
    session = started(3.0)
    assert session.admit(None, None, 3.2, 3.1) == 0
    assert session.admit(None, None, 3.1, 3.1) == SHAPE
    assert session.admit(None, None, 3.1, 3.2) == 0  # rate-limited 3D: the same descriptors on a later tick
    assert session.last_3d == 3.1


def test_colour_only_of_a_newer_frame():
    session = started(3.0)
    assert session.admit(None, 3.0, None, 3.0) == COLOUR
    assert session.admit(None, 3.0, None, 3.0) == 0
    assert session.admit(None, 3.1, None, 3.1) == COLOUR
