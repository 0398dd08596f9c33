"""Plugin mode: the skill inside a host's own tree on the host's node (as py_trees_ros hands the node to
behaviours with ``setup(node=...)``), fed by ``ocular play`` in a second process. The host tree is a Selector of
a higher-priority branch ("Charging", active over a window of bag time) and the skill."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import py_trees
import pytest

rclpy = pytest.importorskip("rclpy")

from py_trees.common import Status  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_support import DOMAIN_ID, Process, small_bag, spin_until, venv_bin  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from ocular_skill.config import LearningConfig, OcularConfig  # noqa: E402
from ocular_skill.store import ObjectStore  # noqa: E402

# Real-time ROS processes: their timing depends on the machine's load, so a run is retried twice before it fails.
pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.flaky(reruns=2)]

CHARGING = (8.0, 8.8)
"""Bag seconds during which the host's higher-priority branch runs: the person shows the learned object from
8.2 s, so the skill would answer in this window if it were ticked."""


class Charging(py_trees.behaviour.Behaviour):
    """The host's higher-priority branch: RUNNING while the host clock is inside ``CHARGING``, else FAILURE."""

    def __init__(self) -> None:
        super().__init__("Charging")
        self.node: Any = None
        self.ticks_running = 0

    def setup(self, **kwargs: Any) -> None:
        self.node = kwargs["node"]

    def update(self) -> Status:
        t = self.node.get_clock().now().nanoseconds * 1e-9
        if CHARGING[0] <= t < CHARGING[1]:
            self.ticks_running += 1
            return Status.RUNNING
        return Status.FAILURE


def test_host_tree_with_the_skill_on_one_node(tmp_path: Path):
    from ocular_skill.ros.skill import RosSkill, create_ros_subtree

    bag = small_bag()
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    host = rclpy.create_node("robot", context=ctx, parameter_overrides=[Parameter("use_sim_time", value=True)])
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(host)
    answers: list[tuple[float, str]] = []
    events: list[dict] = []
    config = OcularConfig(learning=LearningConfig(views=2))
    skill = create_ros_subtree(config, ObjectStore(tmp_path / "objects"),
                               publish=lambda d: answers.append((host.get_clock().now().nanoseconds * 1e-9, d.label)))
    charging = Charging()
    root = py_trees.composites.Selector("Robot", memory=False, children=[charging, skill])
    tree = py_trees.trees.BehaviourTree(root)
    play = None
    try:
        with pytest.raises(KeyError, match="needs node="):
            skill.setup()  # a host that forgets the node is told so
        tree.setup(node=host)
        assert isinstance(skill, RosSkill) and skill.node is host
        topics = skill.publisher.topics()
        assert topics["object"] == "/robot/ocular/object" and topics["markers"] == "/robot/ocular/markers"
        host.create_subscription(String, "/robot/ocular/event", lambda m: events.append(json.loads(m.data)), 100)
        host.create_timer(1 / 30, tree.tick)  # ROS time: ticks follow the bag's /clock
        play = Process([venv_bin("ocular"), "play", str(bag), "--clock", "--delay", "1"], tmp_path / "play.log")
        assert spin_until(executor, lambda: play.proc.poll() is not None, 90.0, step=0.01), "ocular play hung"
        assert play.proc.returncode == 0, play.output()
        spin_until(executor, lambda: False, 0.5, step=0.01)
        learned = [e["name"] for e in events if e["event"] == "learn_finished"]
        assert learned == ["object_1"], events
        assert charging.ticks_running > 0  # the higher-priority branch ran (24 ticks at 30 Hz, fewer under load) ...
        during = [a for a in answers if CHARGING[0] + 0.05 < a[0] < CHARGING[1]]
        assert not during, f"the skill answered while pre-empted: {during}"  # ... and the skill was not ticked
        after = [label for t, label in answers if t >= CHARGING[1]]
        assert "object_1" in after, answers  # it answers again once the host lets it
        assert skill.ticks.ticks > 10 and skill.source.frames > 20  # (360 frames; far fewer ticks under load)
    finally:
        if play is not None:
            play.stop()
        tree.shutdown()  # RosSkill.shutdown: everything it created on the host node is released
        assert skill.node is None and not skill.source.listening
        host.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)


class _Fixed(py_trees.behaviour.Behaviour):
    def __init__(self, status: Status) -> None:
        super().__init__(f"Fixed{status.name}")
        self.status_to_return = status

    def update(self) -> Status:
        return self.status_to_return


@pytest.mark.parametrize("status", [Status.RUNNING, Status.SUCCESS, Status.FAILURE])
@pytest.mark.parametrize("parent", [py_trees.composites.Selector, py_trees.composites.Sequence])
def test_every_tick_is_timed_under_any_composite(parent, status):
    """A composite stops iterating a child's tick generator once the child yields itself with a deciding status,
    so code after ``yield from`` in ``tick()`` never runs: every tick must still be counted."""
    from ocular_skill.behaviours.base import OcularContext
    from ocular_skill.ros.clock import RosClock
    from ocular_skill.ros.skill import RosSkill
    from ocular_skill.ros.source import RosFrameSource

    config = OcularConfig()
    context = OcularContext(config=config, clock=RosClock(), source=RosFrameSource(config))
    skill = RosSkill(_Fixed(status), context)
    tree = py_trees.trees.BehaviourTree(parent("Host", memory=False, children=[skill]))
    for _ in range(10):
        tree.tick()
    assert skill.status == status and skill.ticks.ticks == 10
