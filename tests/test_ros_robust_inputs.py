"""The lifecycle node in-process under bad input streams (issue 8, node items): a camera that changes resolution
mid-run, a CameraInfo that arrives late, a second person on the skeleton topic. One rclpy context, a
single-threaded executor, a feeder publishing synthetic frames and /clock (sim time), loopback only, every wait
bounded; retried twice (the node's timer and the executor run in real time)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from py_trees.common import Status  # noqa: E402
from ros_support import FrameMessages, NodeHarness, frame_messages, restamped  # noqa: E402

from ocular_skill.types import CameraIntrinsics  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.flaky(reruns=2)]

SMALL = CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
# the 1-object, 2-view synthetic session: recognise with the object 1.6-2.6 s, learn 3.4-7.4 s
RECOGNISE = range(50, 76)
LEARN = range(96, 150)
PERIOD_NS = 33_333_333
WARN = DiagnosticStatus.WARN


class Sessions:
    """Frames of the synthetic session at full and half resolution, rendered once, restamped on demand."""

    def __init__(self) -> None:
        from ocular_skill.sim.session import generate_session

        self.full = generate_session(objects=1, views=2)
        self.half = generate_session(objects=1, views=2, intrinsics=SMALL)
        self._cache: dict[tuple[str, int], FrameMessages] = {}

    def get(self, size: str, i: int, stamp_ns: int) -> FrameMessages:
        key = (size, i)
        if key not in self._cache:
            self._cache[key] = frame_messages((self.full if size == "full" else self.half).frame(i))
        return restamped(self._cache[key], stamp_ns)


@pytest.fixture(scope="module")
def sessions() -> Sessions:
    return Sessions()


class Harness(NodeHarness):
    """The node under test, a feeder (camera + /clock) and a listener, spun by one executor; stamps advance by
    one camera period per frame fed."""

    def __init__(self, tmp_path: Path) -> None:
        super().__init__(tmp_path, feeder="ocular_robust_feeder")
        self.stamp_ns = 10_000_000_000

    def start(self, **params: Any) -> Any:
        """The node, started, once its subscriptions matched the feeder."""
        node = super().start(**params)
        self.wait_matched()
        return node

    def next_stamp(self) -> int:
        self.stamp_ns += PERIOD_NS
        return self.stamp_ns

    def feed(self, m: FrameMessages, *, info: bool = True, markers: bool = True) -> None:
        """Publish one frame's messages (CameraInfo and skeleton unless told not to) and its /clock; returns once
        the node ticked after it (bounded)."""
        n = self.ticks()
        if info:
            self.camera.info.publish(m.camera_info)
        self.camera.color.publish(m.color)
        self.camera.depth.publish(m.depth)
        if markers:
            self.camera.markers.publish(m.markers)
        self.camera.publish_clock(m.stamp_ns)
        assert self.spin(lambda: self.ticks() > n, 2.0), "the node stopped ticking"

    def blackboard(self, key: str) -> Any:
        import py_trees

        return py_trees.blackboard.Blackboard.storage.get(f"/ocular/{key}")

    def diagnostics(self) -> dict[str, Any]:
        """The node's /diagnostics statuses now, by name: (level, message, values)."""
        return {s.name: (s.level, s.message, {kv.key: kv.value for kv in s.values})
                for s in self.node.skill.diagnostic_statuses()}


@pytest.fixture
def ros(tmp_path: Path) -> Any:
    h = Harness(tmp_path)
    yield h
    h.close()


def _learn(ros: Harness, sessions: Sessions) -> None:
    for i in LEARN:
        ros.feed(sessions.get("full", i, ros.next_stamp()))
        if any(e["event"] == "learn_finished" for e in ros.events):
            return
    raise AssertionError(f"the node did not learn the object: {ros.events}")


def test_camera_changing_resolution_mid_run(ros, sessions):
    """640x480, then 320x240 with a period where colour is already 320x240 but depth still 640x480, then
    640x480 again: the node keeps ticking, says why it drops the frames whose sizes disagree, works on the
    half-size frames and recognises the learned object again after."""
    node = ros.start(**{"learning.views": 2})
    _learn(ros, sessions)
    source = node.skill.source
    for i in RECOGNISE[:6]:  # the driver switches: colour and CameraInfo first, depth a few frames later
        stamp = ros.next_stamp()
        half, full = sessions.get("half", i, stamp), sessions.get("full", i, stamp)
        ros.feed(FrameMessages(stamp, half.color, full.depth, half.camera_info, half.markers))
    assert source.stats["colour"].dropped.get("colour and depth sizes differ", 0) >= 3, source.stats["colour"].dropped
    level, message, values = ros.diagnostics()["ocular: input colour"]
    assert level == WARN and "dropped (most: colour and depth sizes differ)" in message, message
    assert int(values["dropped: colour and depth sizes differ"]) >= 3, values
    intake_ok = 0
    for i in RECOGNISE[6:]:  # both at 320x240 now
        ros.feed(sessions.get("half", i, ros.next_stamp()))
        frame = ros.blackboard("frame")
        intake_ok += frame is not None and frame.color.shape[:2] == (240, 320)
    assert intake_ok >= 10, "the tree never worked on the half-size frames"
    ros.objects.clear()
    for _ in range(3):  # back to 640x480: the object is named again
        for i in RECOGNISE:
            ros.feed(sessions.get("full", i, ros.next_stamp()))
        if "object_1" in ros.objects:
            break
    assert "object_1" in ros.objects, (ros.objects, ros.events[-5:])


def test_camera_info_arriving_late(ros, sessions):
    """Frames before any CameraInfo are dropped with that reason in /diagnostics (the node keeps ticking), and
    processed once a CameraInfo arrives, even if it comes only once (an on-change publisher)."""
    node = ros.start()
    source = node.skill.source
    for i in RECOGNISE[:8]:
        ros.feed(sessions.get("full", i, ros.next_stamp()), info=False)
    assert source.frames == 0 and ros.blackboard("frame") is None
    assert source.stats["camera_info"].dropped.get("no CameraInfo yet", 0) >= 5, source.stats["camera_info"].dropped
    level, message, _ = ros.diagnostics()["ocular: input camera_info"]
    assert level == WARN and "dropped (most: no CameraInfo yet)" in message, message
    m = sessions.get("full", RECOGNISE[8], ros.next_stamp())
    ros.feed(m)  # the one CameraInfo, then frames without it
    for i in RECOGNISE[9:16]:
        ros.feed(sessions.get("full", i, ros.next_stamp()), info=False)
    assert source.frames >= 5
    frame = ros.blackboard("frame")
    assert frame is not None and frame.stamp > m.stamp_ns / 1e9 - 1e-6
    level, message, _ = ros.diagnostics()["ocular: input camera_info"]
    assert "stalled" not in message


BYSTANDER = np.array([0.8, 0.0, -0.4])
"""Where the second person stands from the first: beside them and 0.4 m nearer the camera."""


def bystander(of: Any, stamp_ns: int, user_id: int) -> Any:
    """A second person beside and nearer than ``of`` (a Skeleton), the right arm stretched out: LEARN if taken."""
    from tests.robust_scene import person

    p = person(0.7, stamp_ns / 1e9)
    shift = of.joints["torso"] + BYSTANDER - p.joints["torso"]
    return type(p)(joints={k: v + shift for k, v in p.joints.items()}, stamp=p.stamp, user_id=user_id)


def _markers(skeletons: list[Any], stamp_ns: int) -> Any:
    from ros_support import FRAME_ID

    from ocular_skill.messages.factory import python_message_class
    from ocular_skill.messages.skeletons import marker_array_message

    return marker_array_message(python_message_class, skeletons, stamp_ns, FRAME_ID)


def _tracked_torsos(ros: Harness) -> np.ndarray | None:
    skeleton = ros.blackboard("skeleton")
    return None if skeleton is None else skeleton.joints["torso"]


@pytest.mark.parametrize("how", ["one array", "second publisher"])
def test_a_second_person_on_the_skeleton_topic_is_ignored(ros, sessions, how):
    """The person tracked first stays the person: a bystander who steps in nearer with an outstretched arm, in
    the tracker's arrays (two bodies) or from a second tracker publishing on the same topic, neither takes the
    gesture nor starts learning; a second tracker's arrays of only the bystander are counted as dropped."""
    from visualization_msgs.msg import MarkerArray

    node = ros.start()
    other = ros.feeder.create_publisher(MarkerArray, "/body_tracking_data", 10)
    assert ros.spin(lambda: other.get_subscription_count() > 0, 10.0)
    seen: list[np.ndarray] = []
    person_torso = None
    for k, i in enumerate(RECOGNISE):
        m = sessions.get("full", i, ros.next_stamp())
        item = sessions.full.frame(i)
        person_torso = item.skeleton.joints["torso"]
        if k >= 4:  # the bystander arrives
            if how == "one array":
                m.markers = _markers([item.skeleton, bystander(item.skeleton, m.stamp_ns, user_id=2)], m.stamp_ns)
            else:  # the second tracker calls its body 1 too, and publishes after the first
                ros.camera.markers.publish(m.markers)
                m.markers = _markers([bystander(item.skeleton, m.stamp_ns, user_id=1)], m.stamp_ns)
        ros.feed(m)
        torso = _tracked_torsos(ros)
        if torso is not None:
            seen.append(torso)
            assert np.linalg.norm(torso - person_torso) < 0.2, f"frame {i}: the tracked skeleton is another body"
    assert len(seen) >= 15
    gesture = ros.blackboard("gesture")
    assert gesture is not None and gesture.held == "recognise", gesture
    assert not [e for e in ros.events if e["event"] == "learn_started"], ros.events
    dropped = node.skill.source.stats["skeleton"].dropped
    if how == "second publisher":
        assert dropped.get("skeleton: only people other than the one tracked", 0) >= 10, dropped
        level, message, _ = ros.diagnostics()["ocular: input skeleton"]
        assert level == WARN and "only people other than the one tracked" in message, message
    else:
        assert not dropped, dropped
    other.destroy()


def test_a_frozen_driver_restamping_its_image_is_dropped_and_reported(ros, sessions):
    """The same pixels under new stamps (colour and depth) are dropped as repeats, counted with the reason in
    /diagnostics, and the tree's frame turns stale after intake.max_age while the node keeps ticking."""
    from ocular_skill.ros.source import SKIP_REPEATED_PIXELS

    node = ros.start()
    for i in RECOGNISE[:4]:
        ros.feed(sessions.get("full", i, ros.next_stamp()))
    for _ in range(24):  # 0.8 s of the driver re-stamping frame RECOGNISE[4]
        ros.feed(sessions.get("full", RECOGNISE[4], ros.next_stamp()))
    dropped = node.skill.source.stats["colour"].dropped
    assert dropped.get(SKIP_REPEATED_PIXELS, 0) >= 20, dropped
    level, message, values = ros.diagnostics()["ocular: input colour"]
    assert level == WARN and f"dropped (most: {SKIP_REPEATED_PIXELS})" in message, message
    assert int(values[f"dropped: {SKIP_REPEATED_PIXELS}"]) == dropped[SKIP_REPEATED_PIXELS], values
    intake = next(n for n in node.skill.iterate() if n.name == "FrameIntake")
    assert intake.feedback_message.startswith("newest frame is stale"), intake.feedback_message
    for i in RECOGNISE[5:10]:  # the driver recovers
        ros.feed(sessions.get("full", i, ros.next_stamp()))
    assert ros.blackboard("frame") is not None


def test_with_detect_frozen_off_repeated_pixels_are_new_frames(ros, sessions):
    """A simulated camera without a noise model repeats its pixels while it works: with ``intake.detect_frozen``
    off the node neither drops them nor lets the tree's frame go stale."""
    from ocular_skill.ros.source import SKIP_REPEATED_PIXELS

    node = ros.start(**{"intake.detect_frozen": False})
    for _ in range(24):  # 0.8 s of the same pixels, more than intake.max_age
        stamp = ros.next_stamp()
        ros.feed(sessions.get("full", RECOGNISE[4], stamp))
    assert SKIP_REPEATED_PIXELS not in node.skill.source.stats["colour"].dropped
    intake = next(n for n in node.skill.iterate() if n.name == "FrameIntake")
    assert intake.status == Status.SUCCESS, intake.feedback_message
    assert ros.blackboard("frame").stamp == pytest.approx(stamp / 1e9)
