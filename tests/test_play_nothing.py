"""``ocular play`` on a bag with nothing it can play: refused at once, saying why, and a ``--loop`` whose pass
publishes nothing stops. Before: a bag of /tf only (tf2_msgs has no wheel: the topic is skipped) failed with
"KeyError: '/tf'" (rosbags reads every connection when given none), and ``--loop`` on a bag without messages
reopened it forever (139 passes in 4.8 s, nothing published, nothing said)."""

from __future__ import annotations

import importlib.util
import sqlite3
import threading
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels (rclpy) are not installed")

from ros_support import DOMAIN_ID, listener_node

from ocular_skill.bag.common import BagError, typestore
from ocular_skill.bag.writer import BagWriter
from ocular_skill.types import Skeleton

pytestmark = pytest.mark.ros

SKELETON = Skeleton(joints={"head": np.array([0.0, 0.0, 1.0]), "torso": np.array([0.0, 0.3, 1.0])},
                    confidence={"head": 1.0, "torso": 1.0})


def _skeleton_bag(path: Path, **options) -> Path:
    with BagWriter(path, **options) as w:
        for i in range(3):
            w.write_skeletons([SKELETON], 1.0 + i * 0.1)
    return path


def _play_bounded(path: Path, seconds: float = 5.0) -> None:
    """Construct and play ``path`` with ``loop`` on a node of this test's domain; a loop that never ends on its own
    is stopped after ``seconds`` (the test then fails: no BagError)."""
    from ocular_skill.ros.play import BagPlayer

    with listener_node("play_nothing") as (_, node, _executor):
        player = BagPlayer(node, path, loop=True)
        stop = threading.Event()
        timer = threading.Timer(seconds, stop.set)
        timer.start()
        try:
            player.play(stop)
        finally:
            timer.cancel()
            player.close()


@pytest.mark.skipif(importlib.util.find_spec("tf2_msgs") is not None, reason="tf2_msgs is installed: /tf plays")
def test_a_bag_whose_every_topic_is_skipped_is_refused_naming_why(tmp_path, monkeypatch, capsys):
    from ocular_skill.cli import main

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    bag = _skeleton_bag(tmp_path / "tf_only", skeleton_format="tf_openni")
    assert main(["play", "--loop", "--delay", "0", str(bag)]) == 2
    err = capsys.readouterr().err
    assert f"{bag}: nothing to play: every topic is skipped (/tf: message type tf2_msgs/msg/TFMessage" in err, err
    assert "KeyError" not in err


def test_a_bag_without_messages_is_refused_not_looped_forever(tmp_path, monkeypatch, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ocular_skill.cli import main

    bag = tmp_path / "empty"
    writer = Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    writer.add_connection("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", typestore=typestore())
    writer.close()
    with pytest.raises(BagError, match="nothing to play: no message on /camera/color/camera_info"):
        _play_bounded(bag)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    assert main(["play", "--delay", "0", str(bag)]) == 2
    assert "nothing to play: no message on /camera/color/camera_info" in capsys.readouterr().err


def test_a_loop_whose_pass_publishes_nothing_stops_saying_so(tmp_path):
    """A bag whose metadata counts messages its storage no longer holds (here: an sqlite3 bag's rows deleted):
    the first pass publishes nothing, and the loop stops there instead of reopening the bag forever."""
    bag = _skeleton_bag(tmp_path / "stale", storage="sqlite3")
    (db,) = bag.glob("*.db3")
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM messages")
    con.close()
    with pytest.raises(BagError, match=r"pass 1 published no message: none of the 3 message\(s\) on "
                                       r"/body_tracking_data could be read; stopped looping"):
        _play_bounded(bag)
