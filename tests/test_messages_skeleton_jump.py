"""A skeleton tracker whose stamps jump back while the camera keeps its own (the tracker restarted with a new time
base): its skeletons can never be associated with a frame, so live pairing drops each one with a counted reason on
the skeleton stream, instead of the skeleton history silently holding them (or evicting them at once, being the
oldest by stamp) while every frame goes without a skeleton. A camera and tracker restarting together (a looped
bag, a sim reset) and a stalled camera are not that."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest

from ocular_skill.config import SyncConfig
from ocular_skill.messages.pairing import STAMP_JUMP_BACK
from ocular_skill.types import JOINTS, CameraIntrinsics, Skeleton

pytestmark = pytest.mark.ros  # the ROS 2 Jazzy message classes

MS = 1_000_000
S = 1_000_000_000
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)
PERSON = Skeleton(joints={n: np.array([0.0, 0.0, 1.5]) for n in JOINTS}, confidence={n: 1.0 for n in JOINTS},
                  stamp=0.0, user_id=1)


def stream(start_ns: int, n: int) -> list[int]:
    return [start_ns + i * 33 * MS for i in range(n)]


class Live:
    """A live FrameSync (bounded histories, jump_back) fed small messages; skips recorded with their stream."""

    def __init__(self) -> None:
        pytest.importorskip("sensor_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
        from ocular_skill.messages import FrameSync, camera_info_message, color_message, depth_message
        from ocular_skill.messages import python_message_class as f

        self.skips: list[tuple[str, str, int, str]] = []
        self.sync = FrameSync(SyncConfig(), history=60, jump_back=STAMP_JUMP_BACK,
                              on_skip=lambda reason, stream, stamp, detail: self.skips.append(
                                  (reason, stream, stamp, detail)))
        self.sync.add_camera_info(camera_info_message(f, K, 0, "cam"))
        self._f, self._color, self._depth = f, color_message, depth_message
        self.rng = np.random.default_rng(5)
        self.frames: list[Any] = []

    def image(self, stamp_ns: int) -> None:
        f = self._f
        self.frames += self.sync.add_image("depth", self._depth(
            f, self.rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), stamp_ns, "cam"))
        self.frames += self.sync.add_image("colour", self._color(
            f, self.rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), stamp_ns, "cam"))

    def skipped(self, reason: str) -> list[tuple[str, str, int, str]]:
        return [s for s in self.skips if s[0] == reason]


def test_skeletons_stamped_far_behind_the_camera_are_dropped_each_once_with_the_reason():
    from ocular_skill.messages.pairing import SKIP_SKELETON_TIME_BASE

    live = Live()
    camera = stream(100 * S, 150)  # 5 s
    tracker = camera[:60] + stream(5 * S, 90)  # the tracker restarts after 2 s: its stamps start again at 5 s
    for c, t in zip(camera, tracker, strict=True):
        live.sync.add_skeleton(t, PERSON)
        live.image(c)
    after = [g for g in live.frames if g.stamp_ns > camera[60] + round(SyncConfig().skeleton_max_age * S)]
    assert len(after) > 60 and all(g.skeleton is None for g in after)  # never associated again, as before
    dropped = live.skipped(SKIP_SKELETON_TIME_BASE)
    assert {s[1] for s in dropped} == {"skeleton"}
    assert sorted(s[2] for s in dropped) == tracker[60:]  # each once
    assert re.fullmatch(r"stamped 5\.0+ s, 96\.9\d\d s before the camera's frame stamped 101\.9\d+ s",
                        dropped[0][3])  # both time bases, and how far apart


def test_a_camera_and_tracker_restarting_together_lose_no_skeleton():
    """A looped bag: the tracker's first array of the new pass may come before the camera's first image of it."""
    from ocular_skill.messages.pairing import SKIP_SKELETON_TIME_BASE

    live = Live()
    for s in stream(10 * S, 90) + stream(10 * S, 90):  # 3 s, twice
        live.sync.add_skeleton(s, PERSON)
        live.image(s)
    assert not live.skipped(SKIP_SKELETON_TIME_BASE)
    second = live.frames[95:]
    assert len(second) > 80 and all(g.skeleton is not None for g in second)


def test_skeletons_while_the_camera_stalls_are_not_another_time_base():
    from ocular_skill.messages.pairing import SKIP_SKELETON_TIME_BASE

    live = Live()
    for s in stream(10 * S, 30):
        live.sync.add_skeleton(s, PERSON)
        live.image(s)
    for s in stream(11 * S, 90):  # 3 s without an image; the tracker goes on
        live.sync.add_skeleton(s, PERSON)
    for s in stream(14 * S, 30):
        live.sync.add_skeleton(s, PERSON)
        live.image(s)
    assert not live.skipped(SKIP_SKELETON_TIME_BASE)
    assert all(g.skeleton is not None for g in live.frames[31:])


def test_a_bag_keeps_its_skeletons_whatever_their_stamps():
    """A bag's side topics are read before its images (no jump_back): nothing is judged against the camera."""
    pytest.importorskip("sensor_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from ocular_skill.messages import FrameSync, camera_info_message, color_message, depth_message
    from ocular_skill.messages import python_message_class as f

    sync = FrameSync(SyncConfig())
    sync.add_camera_info(camera_info_message(f, K, 0, "cam"))
    for s in stream(5 * S, 30):
        sync.add_skeleton(s, PERSON)
    rng = np.random.default_rng(6)
    for s in stream(100 * S, 30):
        sync.add_image("depth", depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), s, "cam"))
        sync.add_image("colour", color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "cam"))
    assert not [r for r in sync.skipped if r.startswith("skeleton")]


def test_after_a_looped_bag_restarts_the_person_tracked_stays_when_a_bystander_comes_nearer():
    """The person tracker's stamp was the old time base's newest: on the new pass every array looked like a
    person unseen for seconds, so the nearest body was taken each time, a bystander stepping nearer included."""
    pytest.importorskip("visualization_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from ocular_skill.messages import marker_array_message
    from ocular_skill.messages import python_message_class as f

    def body(x: float, z: float, user_id: int) -> Skeleton:
        torso = np.array([x, 0.1, z])
        return Skeleton(joints={"torso": torso, "head": torso + (0.0, -0.5, 0.0)}, user_id=user_id)

    live = Live()
    for s in stream(10 * S, 90):  # 3 s: the person alone
        live.sync.add_markers(marker_array_message(f, [body(0.0, 2.0, 1)], s, "cam"), receive_ns=s)
        live.image(s)
    first = len(live.frames)
    for i, s in enumerate(stream(10 * S, 60)):  # the bag loops; after 0.5 s a bystander stands nearer
        people = [body(0.0, 2.0, 1)] + ([body(0.9, 1.5, 2)] if i >= 15 else [])
        live.sync.add_markers(marker_array_message(f, people, s, "cam"), receive_ns=s)
        live.image(s)
    second = [g for g in live.frames[first:] if g.skeleton is not None]
    assert len(second) > 50 and {g.skeleton.user_id for g in second} == {1}


def glitch_frame(live: Live, stamp_ns: int, skeleton_ns: int) -> None:
    """One camera frame stamped ``stamp_ns`` (far ahead): its depth, a tracker sample on time, then its colour."""
    f = live._f
    live.sync.add_image("depth", live._depth(f, np.ones((6, 8), np.float32), stamp_ns, "cam"))
    live.sync.add_skeleton(skeleton_ns, PERSON)
    live.frames += live.sync.add_image("colour", live._color(f, np.zeros((6, 8, 3), np.uint8), stamp_ns, "cam"))


def test_a_skeleton_between_the_halves_of_one_frame_stamped_far_ahead_is_not_another_time_base():
    """The sample came after the future depth, so it is far behind the camera's newest image; judged against that
    future frame it looked like a tracker restarted on its own time base. The next frame (back on the camera's
    time base) judges it instead, and it stays the frames' skeleton."""
    from ocular_skill.messages.pairing import SKIP_SKELETON_TIME_BASE

    live = Live()
    for i, s in enumerate(stream(10 * S, 30)):
        live.sync.add_skeleton(s, PERSON)
        if i == 15:
            glitch_frame(live, s + 3600 * S, s + 5 * MS)
            continue
        live.image(s)
    assert not live.skipped(SKIP_SKELETON_TIME_BASE)
    assert all(g.skeleton is not None for g in live.frames if g.stamp_ns < 3600 * S)


def test_a_camera_stepping_far_ahead_for_good_still_tells_a_tracker_left_on_the_old_time_base():
    """The camera's clock steps an hour forward and stays there while the tracker keeps its own: the frame after
    the step judges the samples the step frame did not (each skipped once, one frame later)."""
    from ocular_skill.messages.pairing import SKIP_SKELETON_TIME_BASE

    live = Live()
    camera = stream(10 * S, 30) + stream(3610 * S, 30)
    tracker = stream(10 * S, 60)
    for i, (c, t) in enumerate(zip(camera, tracker, strict=True)):
        if i == 30:
            glitch_frame(live, c, t)
            continue
        live.sync.add_skeleton(t, PERSON)
        live.image(c)
    assert sorted(s[2] for s in live.skipped(SKIP_SKELETON_TIME_BASE)) == tracker[30:]


def test_in_a_bag_one_body_array_stamped_an_hour_ahead_does_not_hand_the_frames_to_a_bystander():
    """The bag reader passes every MarkerArray through add_markers: after one stamped an hour ahead the person
    tracker took the nearest body on every later array, a bystander included."""
    pytest.importorskip("visualization_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from ocular_skill.messages import (
        FrameSync,
        camera_info_message,
        color_message,
        depth_message,
        marker_array_message,
    )
    from ocular_skill.messages import python_message_class as f

    def body(x: float, z: float, user_id: int) -> Skeleton:
        torso = np.array([x, 0.1, z])
        return Skeleton(joints={"torso": torso, "head": torso + (0.0, -0.5, 0.0)}, user_id=user_id)

    sync = FrameSync(SyncConfig())
    sync.add_camera_info(camera_info_message(f, K, 0, "cam"))
    for i, s in enumerate(stream(10 * S, 60)):
        if i == 20:
            sync.add_markers(marker_array_message(f, [body(0.0, 2.0, 1)], s + 3600 * S, "cam"), receive_ns=s)
        people = [body(0.0, 2.0, 1)] + ([body(0.9, 1.5, 2)] if i >= 30 else [])
        sync.add_markers(marker_array_message(f, people, s, "cam"), receive_ns=s)
    rng = np.random.default_rng(7)
    frames = []
    for s in stream(10 * S, 60):
        frames += sync.add_image("depth", depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), s, "cam"))
        frames += sync.add_image("colour", color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), s, "cam"))
    frames += sync.flush()
    assert len(frames) == 60 and {g.skeleton.user_id for g in frames if g.skeleton is not None} == {1}
    assert all(g.skeleton is not None for g in frames)
