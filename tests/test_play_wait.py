"""``ocular play --wait``: it waits for subscribers on the topics a consumer of the skill subscribes to, not on the
ground-truth topic (evaluation only: the node never subscribes to it, so every ``ocular synth`` bag cost the whole
``--wait``), unless the user names it in ``--topics``."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels (rclpy) are not installed")

from ros_support import listener_node, ros_env, spin_until, tiny_bag

from ocular_skill.messages.names import DEFAULT_TOPICS
from ocular_skill.session import Truth
from ocular_skill.types import CameraIntrinsics

pytestmark = pytest.mark.ros

K = CameraIntrinsics(fx=60.0, fy=60.0, cx=31.5, cy=23.5, width=64, height=48)
N = 10
TRUTH = DEFAULT_TOPICS.truth
CAMERA = (DEFAULT_TOPICS.color, DEFAULT_TOPICS.depth, DEFAULT_TOPICS.camera_info, DEFAULT_TOPICS.skeleton)
"""What the node subscribes to (its defaults): everything the synthetic bag holds but the truth."""


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return tiny_bag(tmp_path_factory.mktemp("play_wait") / "session.mcap", N, 5.0, lambda i: Truth("cup", "learn"))


@pytest.fixture
def consumer():
    """A node in this test's domain subscribing to the camera topics as the skill does, not to the truth."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image
    from visualization_msgs.msg import MarkerArray

    with listener_node("play_wait_consumer") as (_, node, executor):
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        received: dict[str, list] = {}
        for topic, cls in zip(CAMERA, (Image, Image, CameraInfo, MarkerArray), strict=True):
            received[topic] = []
            node.create_subscription(cls, topic, received[topic].append, qos)
        yield node, executor, received


def test_wait_for_subscribers_leaves_out_the_ground_truth_unless_named(bag, consumer):
    import rclpy

    from ocular_skill.ros.play import BagPlayer

    node, executor, _ = consumer
    player_node = rclpy.create_node("ocular_play_wait_truth_test", context=node.context)
    try:
        player = BagPlayer(player_node, bag)
        assert TRUTH in player.topics and set(CAMERA) <= set(player.topics)  # the truth is played, not waited for
        assert TRUTH not in player.wait_topics and set(CAMERA) <= set(player.wait_topics)
        assert spin_until(executor, lambda: player.wait_for_subscribers(0.0) == [], 20.0), \
            "the consumer's subscriptions were never discovered"
        player.close()
        named = BagPlayer(player_node, bag, topics=[DEFAULT_TOPICS.color, TRUTH])  # named: waited for
        assert named.wait_topics == sorted([DEFAULT_TOPICS.color, TRUTH])
        assert spin_until(executor, lambda: named.wait_for_subscribers(0.0) == [TRUTH], 20.0)
        start = time.monotonic()
        assert named.wait_for_subscribers(0.3) == [TRUTH]
        assert time.monotonic() - start >= 0.3
        named.close()
    finally:
        player_node.destroy_node()


@pytest.mark.flaky(reruns=2)  # a real second process: discovery time depends on the machine's load
def test_ocular_play_wait_does_not_wait_for_the_ground_truth(bag, consumer):
    """The walkthrough's ``ocular play BAG --wait 10`` on a synthetic bag: it starts once the camera topics are
    matched (not after 10 s), warns about nothing, and still publishes the truth."""
    _, executor, _ = consumer
    cmd = [sys.executable, "-c", "import sys; from ocular_skill.cli import main; sys.exit(main())",
           "play", str(bag), "--rate", "4", "--delay", "0", "--wait", "10"]
    start = time.monotonic()
    proc = subprocess.Popen(cmd, env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert spin_until(executor, lambda: proc.poll() is not None, 60.0)
        took = time.monotonic() - start
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "no subscriber" not in err, err
    assert f"{TRUTH}: {N}" in out and all(f"{t}: {N}" in out for t in CAMERA), out
    assert took < 10.0, f"ocular play took {took:.1f} s: it waited out --wait"


def test_the_wait_help_says_the_ground_truth_is_not_waited_for(capsys):
    from ocular_skill.cli import main

    with pytest.raises(SystemExit):
        main(["play", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"except the ground truth ({TRUTH}" in text and "unless named in --topics" in text, text
