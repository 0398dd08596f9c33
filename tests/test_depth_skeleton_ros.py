"""The node's skeleton sources (the parameter ``skeleton.source``): ``depth`` learns over colour and depth topics
alone, with no skeleton subscription; ``tf`` fails configure saying why. In-process, loopback only, bounded waits."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_support import DOMAIN_ID, Camera, frame_messages, spin_until  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from ocular_skill.behaviours.intake import skeleton_origins  # noqa: E402
from ocular_skill.session import SessionFrame  # noqa: E402

pytestmark = pytest.mark.ros

LEARN = range(96, 150)  # the 1-object, 2-view synthetic session: the arm stretched 3.4-7.4 s


class Node:
    """An OcularNode with parameters, a camera feeding it and a listener of its events, on one executor."""

    def __init__(self, tmp_path: Path, **params: Any) -> None:
        from ocular_skill.ros.node import OcularNode

        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.feeder = rclpy.create_node("ocular_depth_feeder", context=self.ctx)
        self.executor.add_node(self.feeder)
        self.camera = Camera(self.feeder)
        self.events: list[dict] = []
        self.feeder.create_subscription(String, "/ocular/event", lambda m: self.events.append(json.loads(m.data)), 50)
        overrides = {"use_sim_time": True, "store.directory": str(tmp_path / "objects"), **params}
        self.node = OcularNode(context=self.ctx, autostart=True,
                               parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.executor.add_node(self.node)

    def close(self) -> None:
        self.node.close()
        self.feeder.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def start(tmp_path: Path):
    made: list[Node] = []

    def make(**params: Any) -> Node:
        made.append(Node(tmp_path, **params))
        return made[-1]

    yield make
    for n in made:
        n.close()


def test_tf_fails_configure_and_says_why(start):
    n = start(**{"skeleton.source": "tf"})
    assert n.node._state_machine.current_state[1] == "unconfigured"
    assert "skeleton.source 'tf'" in n.node.error
    assert "tf2_msgs" in n.node.error or "does not subscribe to TF skeletons" in n.node.error


def test_depth_learns_over_image_topics_without_a_skeleton_topic(start):
    from ocular_skill.sim.session import generate_session

    n = start(**{"skeleton.source": "depth", "learning.views": 2})
    source = n.node.skill.source
    assert source.skeleton_source == "depth" and "skeleton" not in source.topics and len(source._subs) == 3
    assert skeleton_origins(n.node.skill)[0] == "depth"
    cam = n.camera
    assert spin_until(n.executor, lambda: all(p.get_subscription_count() > 0 for p in (cam.color, cam.depth,
                                                                                         cam.info)), 10.0)
    assert cam.markers.get_subscription_count() == 0
    session = generate_session(objects=1, views=2)
    for i in LEARN:
        item = session.frame(i)
        ticks = n.node.skill.ticks.ticks
        cam.publish(frame_messages(SessionFrame(item.frame, None, item.truth)))  # a camera without body tracking
        assert spin_until(n.executor, lambda t=ticks: n.node.skill.ticks.ticks > t, 2.0)
        if any(e["event"] == "view_captured" for e in n.events):
            break
    assert any(e["event"] == "learn_started" for e in n.events), n.events
    _, counts = skeleton_origins(n.node.skill)
    assert counts["depth"] > 0 and counts.get("tracker", 0) == 0
