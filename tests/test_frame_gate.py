"""FrameGate: when the source's newest frame may be used, and why not (fresh, frozen, stale, off the clock, in the
future), without py_trees."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ocular_skill.clock import CLOCK_HINT, CLOCK_OFFSET
from ocular_skill.frame_gate import OFF_CLOCK_FRAMES, FrameGate
from ocular_skill.types import CameraIntrinsics, RGBDFrame

K = CameraIntrinsics(fx=50.0, fy=50.0, cx=32.0, cy=24.0, width=64, height=48)
MAX_AGE = 0.5
RATE = 30.0


def live(seed: int, stamp: float) -> RGBDFrame:
    """A frame of a live camera: its own noise."""
    rng = np.random.default_rng(seed)
    return RGBDFrame(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), rng.random((48, 64), dtype=np.float32), K,
                     stamp)


def restamped(frame: RGBDFrame, stamp: float) -> RGBDFrame:
    """What a frozen driver publishes: the same pixels (new arrays), a new stamp."""
    return RGBDFrame(frame.color.copy(), frame.depth.copy(), frame.intrinsics, stamp)


def test_a_fresh_frame_is_admitted_as_it_is():
    gate = FrameGate()
    for i in range(5):
        frame = live(i, i / RATE)
        assert gate.admit(frame, i / RATE + 0.01, MAX_AGE, True) is frame
        assert gate.repeats == 0 and gate.off_clock == 0
    frame = live(9, 1.0)  # stamped a little ahead (clocks slightly apart): fine up to max_age
    assert gate.admit(frame, 1.0 - MAX_AGE, MAX_AGE, True) is frame


def test_repeated_pixels_under_a_new_stamp_keep_the_first_stamp():
    gate = FrameGate()
    first = live(1, 1.0)
    assert gate.admit(first, 1.0, MAX_AGE, True) is first
    again = restamped(first, 1.1)
    admitted = gate.admit(again, 1.1, MAX_AGE, True)
    assert admitted is not None and admitted.stamp == 1.0 and admitted.color is again.color
    assert gate.repeats == 1 and gate.first_stamp == 1.0
    admitted = gate.admit(again, 1.15, MAX_AGE, True)  # the same message again: still the first stamp, not counted
    assert admitted is not None and admitted.stamp == 1.0 and gate.repeats == 1
    admitted = gate.admit(restamped(first, 1.2), 1.2, MAX_AGE, True)
    assert admitted is not None and admitted.stamp == 1.0 and gate.repeats == 2


def test_a_freeze_fails_after_max_age_and_is_reported_once():
    gate = FrameGate()
    first = live(1, 1.0)
    gate.admit(first, 1.0, MAX_AGE, True)
    results, news = [], []
    for i in range(1, 31):  # one second of the driver re-stamping it at 30 Hz
        t = 1.0 + i / RATE
        results.append(gate.admit(restamped(first, t), t, MAX_AGE, True))
        news.append(gate.newly_frozen)
    failed = [i for i, r in enumerate(results) if r is None]
    assert failed and failed == list(range(failed[0], 30))  # fails from max_age on, every frame after
    assert all(r is not None and r.stamp == 1.0 for r in results[:failed[0]])
    assert news.count(True) == 1 and news[failed[0]] is True  # the first failure of the freeze only
    assert gate.reason == ("camera frozen: 30 frames with new stamps repeat the pixels of the frame stamped 1.000, "
                           "1.00 s ago (max 0.50 s): a driver re-stamping its last image?")


def test_a_freeze_ends_with_new_pixels_and_the_next_one_is_reported_again():
    gate = FrameGate()
    frozen = live(1, 1.0)
    gate.admit(frozen, 1.0, MAX_AGE, True)
    assert gate.admit(restamped(frozen, 2.0), 2.0, MAX_AGE, True) is None and gate.newly_frozen
    back = live(2, 2.1)
    assert gate.admit(back, 2.1, MAX_AGE, True) is back and gate.repeats == 0 and gate.first_stamp == 2.1
    assert gate.admit(restamped(back, 3.0), 3.0, MAX_AGE, True) is None
    assert gate.newly_frozen and gate.reason.startswith("camera frozen: 1 frames") and "stamped 2.100" in gate.reason


def test_new_frames_each_far_off_the_clock_say_so_after_off_clock_frames():
    gate = FrameGate()
    offset = CLOCK_OFFSET + 1.0  # a bag played without --clock: every frame this far behind
    reasons = []
    for i in range(OFF_CLOCK_FRAMES + 1):
        t = 100.0 + i / RATE
        assert gate.admit(live(i, t - offset), t, MAX_AGE, True) is None and not gate.newly_frozen
        reasons.append(gate.reason)
    plain = f"newest frame is stale: {offset:.2f} s old (max 0.50 s)"
    assert reasons[:OFF_CLOCK_FRAMES - 1] == [plain] * (OFF_CLOCK_FRAMES - 1)
    assert reasons[OFF_CLOCK_FRAMES - 1:] == [f"{plain}: so is every new frame ({CLOCK_HINT})"] * 2
    assert gate.off_clock == OFF_CLOCK_FRAMES + 1
    fresh = live(99, 101.0)
    assert gate.admit(fresh, 101.0, MAX_AGE, True) is fresh and gate.off_clock == 0


def test_a_frame_late_once_or_a_stopped_camera_gives_no_clock_hint():
    gate = FrameGate()
    late = live(1, 10.0 - CLOCK_OFFSET - 0.5)
    assert gate.admit(late, 10.0, MAX_AGE, True) is None and gate.off_clock == 1
    on_time = live(2, 10.03)
    assert gate.admit(on_time, 10.04, MAX_AGE, True) is on_time and gate.off_clock == 0
    for i in range(1, 4 * OFF_CLOCK_FRAMES):  # the camera stopped: the same frame, older each tick
        assert gate.admit(on_time, 10.04 + i, MAX_AGE, True) is None
        assert gate.reason.startswith("newest frame is stale:") and CLOCK_HINT not in gate.reason
    assert gate.off_clock == 0


def test_without_detect_frozen_a_stopped_camera_gives_no_clock_hint_either():
    """The "new frame" test does not depend on detect_frozen: the same frame, older each tick, is no new frame."""
    gate = FrameGate()
    stopped = live(1, 10.0)
    assert gate.admit(stopped, 10.01, MAX_AGE, False) is stopped
    for i in range(1, 4 * OFF_CLOCK_FRAMES):  # the camera stopped at 10.0; the clock goes on past CLOCK_OFFSET
        assert gate.admit(stopped, 10.01 + i * MAX_AGE, MAX_AGE, False) is None
        assert gate.reason.startswith("newest frame is stale:") and CLOCK_HINT not in gate.reason
    assert gate.off_clock == 0 and gate.repeats == 0


def test_a_frame_stamped_in_the_future_is_refused():
    gate = FrameGate()
    assert gate.admit(live(1, 12.0), 10.0, MAX_AGE, True) is None and not gate.newly_frozen
    assert gate.reason == ("newest frame is stamped 2.00 s in the future: do the clock and the frame stamps use the "
                           "same time base (ROS time vs monotonic), or did the clock jump back (a looped bag, a "
                           "simulator reset) before the camera's frames did?")


def test_a_nan_stamp_is_stale():
    gate = FrameGate()
    assert gate.admit(live(1, math.nan), 10.0, MAX_AGE, True) is None
    assert gate.reason == "newest frame is stale: nan s old (max 0.50 s)"
    assert gate.admit(live(1, math.nan), 10.0, MAX_AGE, False) is None and gate.reason.startswith("newest frame is")


@pytest.mark.parametrize("max_age", [0.25, 2.0])
def test_max_age_is_the_one_passed_in(max_age: float):
    gate = FrameGate()
    frame = live(1, 10.0)
    assert (gate.admit(frame, 10.0 + 1.0, max_age, True) is None) == (max_age < 1.0)


def test_without_detect_frozen_repeated_pixels_are_new_frames():
    gate = FrameGate()
    first = live(1, 1.0)
    for i in range(60):  # two seconds of exactly repeating pixels (a simulated camera, no noise model)
        t = 1.0 + i / RATE
        frame = restamped(first, t)
        assert gate.admit(frame, t, MAX_AGE, False) is frame
    assert gate.repeats == 0
    assert gate.admit(first, 3.0, MAX_AGE, False) is None and gate.reason.startswith("newest frame is stale: 2.00 s")
    assert not gate.newly_frozen


def test_a_stale_or_future_failure_after_a_freeze_is_no_new_freeze():
    """FrameIntake emits camera_frozen whenever newly_frozen is True after a failure: a stale or future frame after
    a reported freeze must not say it again."""
    for after in (lambda: live(2, 1.0), lambda: live(3, 10.0)):  # new pixels, stale; stamped in the future
        gate = FrameGate()
        frozen = live(1, 1.0)
        gate.admit(frozen, 1.0, MAX_AGE, True)
        assert gate.admit(restamped(frozen, 2.0), 2.0, MAX_AGE, True) is None and gate.newly_frozen
        assert gate.admit(after(), 2.0, MAX_AGE, True) is None and not gate.newly_frozen, gate.reason


def test_a_stale_frame_on_the_clock_breaks_an_off_clock_run():
    gate = FrameGate()
    t = 100.0
    for i in range(OFF_CLOCK_FRAMES - 1):
        gate.admit(live(i, t - CLOCK_OFFSET - 1.0), t, MAX_AGE, True)
        t += 1 / 30
    gate.admit(live(50, t - MAX_AGE - 0.1), t, MAX_AGE, True)  # stale, but not off the clock: the run ends
    assert gate.off_clock == 0
    gate.admit(live(51, t - CLOCK_OFFSET - 1.0), t + 0.03, MAX_AGE, True)
    assert CLOCK_HINT not in gate.reason


def test_exactly_max_age_old_is_fresh_and_exactly_clock_offset_old_is_not_off_the_clock():
    gate = FrameGate()
    frame = live(1, 10.0)
    assert gate.admit(frame, 10.5, 0.5, True) is frame
    gate = FrameGate()
    for i in range(OFF_CLOCK_FRAMES + 1):
        gate.admit(live(i, 10.0 + i), 10.0 + i + CLOCK_OFFSET, 0.5, True)
    assert gate.off_clock == 0
