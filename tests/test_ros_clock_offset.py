"""The node when the camera's stamps and its clock disagree (a bag played without ``--clock`` into a node without
``use_sim_time``): the input topics' /diagnostics WARN saying what to check, one throttled log warning per topic,
FrameIntake's stale message the same hint; a node with use_sim_time and no /clock says its clock is at 0; a replay
on the bag's /clock with use_sim_time warns about nothing. In
process, loopback only, every wait bounded (the harness of ``test_ros_robust_inputs``)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from test_ros_robust_inputs import RECOGNISE, WARN, Harness, Sessions  # noqa: E402

from ocular_skill.ros.stats import CLOCK_OFFSET_SUSTAINED  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.flaky(reruns=2)]

INPUTS = ("colour", "depth", "camera_info", "skeleton")


@pytest.fixture(scope="module")
def sessions() -> Sessions:
    return Sessions()


@pytest.fixture
def ros(tmp_path: Path) -> Iterator[Harness]:
    h = Harness(tmp_path)
    yield h
    h.close()


def test_frames_stamped_far_behind_the_wall_clock_warn_what_to_check(ros: Harness, sessions: Sessions, capfd):
    ros.start(use_sim_time=False)  # the node on the wall clock, the "bag" stamped from 10 s
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < CLOCK_OFFSET_SUSTAINED + 0.5:  # every message 1.8e9 s off for 1.5 s
        ros.feed(sessions.get("full", RECOGNISE[i % len(RECOGNISE)], ros.next_stamp()))
        i += 1
    diagnostics = ros.diagnostics()
    for kind in INPUTS:
        level, message, values = diagnostics[f"ocular: input {kind}"]
        assert level == WARN and message.startswith("messages stamped 1.8e9 s behind the node's clock (use_sim_time"), \
            (kind, message)
        assert float(values["clock_offset_s"]) > 1e9
    _, tree, _ = diagnostics["ocular: tree"]
    assert "stale" in tree and "so is every new frame (use_sim_time" in tree, tree
    err = capfd.readouterr().err
    said = [line for line in err.splitlines() if "messages stamped 1.8e9 s behind the node's clock" in line]
    topics = "/camera/color/image_raw, /camera/depth/image_raw, /camera/color/camera_info, /body_tracking_data"
    assert len(said) == 1 and f"{topics}: messages stamped" in said[0], err  # one line for all, throttled
    ros.diagnostics()
    assert "messages stamped" not in capfd.readouterr().err


def test_a_replay_on_its_clock_with_use_sim_time_warns_about_no_time_base(ros: Harness, sessions: Sessions, capfd):
    node = ros.start()  # use_sim_time, /clock published with each frame (ocular play --clock)
    for i in RECOGNISE:  # 0.87 s of stamps and sim time, then as long again
        ros.feed(sessions.get("full", i, ros.next_stamp()))
    for i in RECOGNISE:
        ros.feed(sessions.get("full", i, ros.next_stamp()))
    assert node.skill.source.frames >= 40
    diagnostics = ros.diagnostics()
    for kind in INPUTS:
        level, message, values = diagnostics[f"ocular: input {kind}"]
        assert "node's clock" not in message and values["clock_offset_s"] == "n/a", (kind, message)
        assert level == DiagnosticStatus.OK or kind == "camera_info", (kind, message)  # (CameraInfo: the first
        # frames come before it, "no CameraInfo yet")
    assert "use_sim_time" not in diagnostics["ocular: tree"][1]
    assert "node's clock" not in capfd.readouterr().err


def test_use_sim_time_without_a_clock_says_the_clock_is_at_zero(ros: Harness, sessions: Sessions, capfd):
    ros.start()  # use_sim_time, and the "bag" is played without --clock: the node's clock stays at 0, no tick
    for k in range(45):
        ros.camera.publish(sessions.get("full", RECOGNISE[k % len(RECOGNISE)], ros.next_stamp()), clock=False)
        ros.spin(lambda: False, 0.03)
    source = ros.node.skill.source
    assert ros.spin(lambda: source.stats["colour"].received >= 40, 5.0), source.stats["colour"].received
    level, message, _ = ros.diagnostics()["ocular: input colour"]
    assert level == WARN and message.startswith("messages stamped 11.") and "ahead of the node's clock (the node's " \
        "clock is at 0: use_sim_time is set but no /clock came; play the bag with --clock?)" in message, message
    assert "the node's clock is at 0" in capfd.readouterr().err
