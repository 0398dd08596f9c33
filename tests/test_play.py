"""`ocular play`: a synthetic bag published on its topics, received by an rclpy subscriber in the test."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels (rclpy) are not installed")

from ros_support import DOMAIN_ID, listener_node, spin_until, tiny_bag  # one domain per test process

from ocular_skill.messages import decode_color, header_ns, skeletons_from_markers
from ocular_skill.session import Truth
from ocular_skill.types import JOINTS, CameraIntrinsics

pytestmark = pytest.mark.ros

K = CameraIntrinsics(fx=60.0, fy=60.0, cx=31.5, cy=23.5, width=64, height=48)
N = 30
T0 = 5.0
COLOR, DEPTH, INFO, SKELETON, TRUTH = (
    "/camera/color/image_raw", "/camera/depth/image_raw", "/camera/color/camera_info", "/body_tracking_data",
    "/ocular/ground_truth",
)


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return tiny_bag(tmp_path_factory.mktemp("play") / "session.mcap", N, T0,
                    lambda i: Truth("cup", "learn" if i < N // 2 else "recognise"))


@pytest.fixture
def ros():
    """(context, node, executor) in this test's domain; torn down afterwards."""
    with listener_node("play_listener") as ros:
        yield ros


def listen(node, received: dict[str, list]) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    for topic, cls in ((COLOR, Image), (TRUTH, String), (SKELETON, MarkerArray), ("/clock", Clock)):
        received[topic] = []
        node.create_subscription(cls, topic, received[topic].append, qos)


@pytest.mark.parametrize("field_copy", [False, True], ids=["recorded_bytes", "field_copy"])
def test_play_publishes_every_message_in_order_with_the_clock(bag, ros, field_copy):
    from ocular_skill.ros.play import BagPlayer

    ctx, node, executor = ros
    import rclpy

    received: dict[str, list] = {}
    listen(node, received)
    player_node = rclpy.create_node("ocular_play_test", context=ctx)
    try:
        player = BagPlayer(player_node, bag, rate=2.0, clock=True, field_copy=field_copy)
        assert player.topics == sorted([COLOR, DEPTH, INFO, SKELETON, TRUTH])
        assert player.stats.converted_topics == (player.topics if field_copy else [])
        pubs = [player._publishers[t] for t in (COLOR, TRUTH, SKELETON)] + [player._clock_pub]
        assert spin_until(executor, lambda: all(p.get_subscription_count() >= 1 for p in pubs), 20.0), "no discovery"
        result: dict = {}
        thread = threading.Thread(target=lambda: result.update(stats=player.play()), daemon=True)
        thread.start()
        assert spin_until(executor, lambda: not thread.is_alive() and len(received[COLOR]) == N, 30.0)
        assert player.wait_for_acks(10.0) == []  # the listener's reliable readers took everything
        last_ns = round((T0 + (N - 1) / 30) * 1e9)  # /clock keeps only the newest: wait for the last one
        spin_until(executor, lambda: len(received[TRUTH]) == N and len(received[SKELETON]) == N and received["/clock"]
                   and received["/clock"][-1].clock.nanosec == last_ns % 10**9, 5.0)
        player.close()
    finally:
        player_node.destroy_node()
    stats = result["stats"]
    assert stats.published == {COLOR: N, DEPTH: N, INFO: N, SKELETON: N, TRUTH: N}
    assert stats.wall_seconds >= 0.9 * stats.bag_seconds / 2.0  # paced at rate 2, not as fast as possible
    images = received[COLOR]
    assert [header_ns(m) for m in images] == [round((T0 + i / 30) * 1e9) for i in range(N)]
    for i, m in enumerate(images):
        np.testing.assert_array_equal(decode_color(m), np.full((48, 64, 3), i, np.uint8))
    assert [json.loads(m.data)["gesture"] for m in received[TRUTH]] == ["learn"] * (N // 2) + ["recognise"] * (N // 2)
    (s,) = skeletons_from_markers(received[SKELETON][-1]).skeletons
    assert s.user_id == 1 and s.joints["head"][2] == pytest.approx(2.0 + 0.01 * JOINTS.index("head"))
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in received["/clock"]]
    assert len(clock) >= N and clock == sorted(clock)
    assert clock[0] == round(T0 * 1e9) and clock[-1] == last_ns


@pytest.mark.flaky(reruns=2)  # a real second process: its pace depends on the machine's load
def test_ocular_play_in_a_second_process(bag, ros):
    """The CLI as the node tests use it: a real second process, only the colour topic, faster than real time."""
    _, node, executor = ros
    received: dict[str, list] = {}
    listen(node, received)
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-c", "import sys; from ocular_skill.cli import main; sys.exit(main())",
           "play", str(bag), "--rate", "4", "--delay", "0", "--wait", "30", "--topics", COLOR]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert spin_until(executor, lambda: proc.poll() is not None and len(received[COLOR]) == N, 60.0)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f"Published {N} messages" in out and f"{COLOR}: {N}" in out
    assert "no subscriber" not in err  # --wait, not a fixed sleep, let discovery finish before the first message
    assert "not every message acknowledged" not in err  # --wait-acked (default 5 s): nothing left in flight at exit
    assert received[TRUTH] == []  # not asked for


def test_play_errors_name_the_problem(bag, tmp_path, monkeypatch, capsys):
    from ocular_skill.cli import main

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    assert main(["play", str(bag), "--topics", "/nope", "--delay", "0"]) == 2
    assert "topic '/nope' is not in the bag" in capsys.readouterr().err
    assert main(["play", str(bag), "--rate", "0", "--delay", "0"]) == 2
    assert "play rate must be a finite number > 0" in capsys.readouterr().err
    assert main(["play", str(tmp_path / "missing.mcap"), "--delay", "0"]) == 2
    assert "no such bag" in capsys.readouterr().err
    assert main(["play", str(bag), "--wait", "-1"]) == 2
    assert "--wait must be a finite number of seconds >= 0, got -1" in capsys.readouterr().err
    assert main(["play", str(bag), "--wait-acked", "nan"]) == 2
    assert "--wait-acked must be a finite number of seconds >= 0, got nan" in capsys.readouterr().err


def test_play_a_truncated_bag_plays_what_is_readable(bag, tmp_path, monkeypatch, capsys):
    """A recording cut short (here: its MCAP summary lost; this small bag is one chunk) is played up to the cut;
    a file with nothing readable is exit 2 naming it."""
    from ocular_skill.cli import main

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    cut = tmp_path / "cut.mcap"
    (recorded,) = bag.glob("*.mcap") if bag.is_dir() else [bag]
    data = recorded.read_bytes()
    cut.write_bytes(data[: len(data) * 99 // 100])
    assert main(["play", str(cut), "--rate", "20", "--delay", "0"]) == 0
    out = capsys.readouterr().out
    published = int(out.split("Published ")[1].split()[0])
    assert published == 5 * N, out
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(data[:40])
    assert main(["play", str(junk), "--delay", "0"]) == 2
    assert "not a readable rosbag2 bag" in capsys.readouterr().err


def test_player_environment_adds_only_what_the_user_did_not_set():
    import xml.etree.ElementTree as ET

    from ocular_skill.ros.play import FASTDDS_PROFILE, player_environment

    profile = str(FASTDDS_PROFILE)
    assert player_environment({}) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                                      "FASTRTPS_DEFAULT_PROFILES_FILE": profile}
    assert player_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "localhost"}) == {
        "FASTRTPS_DEFAULT_PROFILES_FILE": profile}
    assert player_environment({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}) == {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert player_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) == {}  # to a robot: no profile unasked
    # the profile sets transports only: no peers, locators or discovery settings that could reach past the range
    tags = {el.tag.split("}")[-1] for el in ET.parse(FASTDDS_PROFILE).iter()}
    assert not tags & {"initialPeersList", "metatrafficUnicastLocatorList", "metatrafficMulticastLocatorList",
                       "discovery_config", "defaultUnicastLocatorList", "interfaceWhiteList"}, tags


def test_the_cli_does_not_import_rclpy():
    import ast

    import ocular_skill.cli.play as cli_play

    tree = ast.parse(Path(cli_play.__file__).read_text())
    modules = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    modules |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not {m for m in modules if m.split(".")[0] == "rclpy"}, modules


def test_player_node_restores_the_environment(monkeypatch):
    from ocular_skill.ros.play import player_node

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with player_node("ocular_play_env_test") as node:
        assert node.get_name() == "ocular_play_env_test" and node.context.ok()
        assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ  # set only while rclpy and the node started
    assert not node.context.ok()


def test_wait_for_subscribers_names_the_topics_nobody_listens_to(bag, ros):
    from ocular_skill.ros.play import BagPlayer

    ctx, node, executor = ros
    import rclpy

    received: dict[str, list] = {}
    listen(node, received)  # colour, truth, skeleton and /clock: nobody subscribes to depth
    player_node = rclpy.create_node("ocular_play_wait_test", context=ctx)
    try:
        player = BagPlayer(player_node, bag, topics=[COLOR, DEPTH])
        assert spin_until(executor, lambda: player._publishers[COLOR].get_subscription_count() > 0, 20.0)
        start = time.monotonic()
        assert player.wait_for_subscribers(0.5) == [DEPTH]
        assert time.monotonic() - start >= 0.5
        player.close()
    finally:
        player_node.destroy_node()


LISTENER = f"""
TOPIC = {COLOR!r}
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
rclpy.init()
node = rclpy.create_node("play_ack_listener")
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(Image, TOPIC, lambda m: None, qos)
node.create_subscription(Clock, "/clock", lambda m: None, qos)
rclpy.spin(node)
"""


def test_wait_for_acks_names_the_topics_a_stopped_subscriber_did_not_acknowledge(bag, ros):
    """A reliable subscriber in a process that is stopped acknowledges nothing: the player waits out its timeout
    and names the topics, ``/clock`` too (``ocular play`` warns with them); once the subscriber runs again everything
    is acknowledged."""
    import signal

    import rclpy
    from ros_support import ros_env

    from ocular_skill.ros.play import BagPlayer

    ctx, _, executor = ros
    listener = subprocess.Popen([sys.executable, "-c", LISTENER], env=ros_env(), stdout=subprocess.DEVNULL)
    player_node = rclpy.create_node("ocular_play_ack_test", context=ctx)
    try:
        player = BagPlayer(player_node, bag, rate=20.0, clock=True, topics=[COLOR])
        pubs = (player._publishers[COLOR], player._clock_pub)
        assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs), 30.0), \
            "the listener was never discovered"
        os.kill(listener.pid, signal.SIGSTOP)
        assert player.play().published == {COLOR: N}
        start = time.monotonic()
        assert player.wait_for_acks(1.0) == [COLOR, "/clock"]
        assert time.monotonic() - start >= 0.9
        os.kill(listener.pid, signal.SIGCONT)
        assert player.wait_for_acks(20.0) == []
        player.close()
    finally:
        os.kill(listener.pid, signal.SIGCONT)
        listener.kill()
        listener.communicate(timeout=10)
        player_node.destroy_node()
