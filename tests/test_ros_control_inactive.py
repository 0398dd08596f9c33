"""``~/forget`` and ``~/label`` while the node is inactive: refused with a logged reason (the lifecycle event
publisher is disabled then, so a forget used to delete objects with its outcome event dropped). Every wait bounded."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_support import DOMAIN_ID, spin_until  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from ocular_skill.store import ObjectStore  # noqa: E402

pytestmark = pytest.mark.ros


class Rig:
    def __init__(self, tmp_path: Path) -> None:
        from ocular_skill.ros.node import OcularNode

        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        self.store_dir = tmp_path / "objects"
        ObjectStore(self.store_dir).create("cup")
        self.node = OcularNode(context=self.ctx, autostart=False,
                               parameter_overrides=[Parameter("store.directory", value=str(self.store_dir))])
        self.user = rclpy.create_node("ocular_test_user_inactive", context=self.ctx)
        self.events: list[dict] = []
        self.user.create_subscription(String, "/ocular/event", lambda m: self.events.append(json.loads(m.data)), 50)
        self.forget = self.user.create_publisher(String, "/ocular/forget", 10)
        self.label = self.user.create_publisher(String, "/ocular/label", 10)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.user)

    def spin(self, condition: Any, timeout: float) -> bool:
        return spin_until(self.executor, condition, timeout)

    def names(self) -> list[str]:
        return ObjectStore(self.store_dir).names()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.close()
        self.user.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    r = Rig(tmp_path)
    try:
        yield r
    finally:
        r.close()


def test_forget_and_label_while_inactive_are_refused_and_logged(rig, capfd):
    rig.node.trigger_configure()
    assert rig.node._state_machine.current_state[1] == "inactive"
    assert rig.spin(lambda: rig.forget.get_subscription_count() > 0 and rig.label.get_subscription_count() > 0, 10.0)
    rig.forget.publish(String(data="cup"))
    rig.label.publish(String(data="mug"))
    err: list[str] = []
    assert rig.spin(lambda: bool(err.append(capfd.readouterr().err))
                    or all(f"'{x}' refused" in "".join(err) for x in ("cup", "mug")), 5.0), "".join(err)
    assert not rig.events and rig.names() == ["cup"]  # nothing learned is deleted unseen
    bb = rig.node.skill.control._client
    assert not bb.exists("pending_label")
    rig.node.trigger_activate()
    assert rig.node._state_machine.current_state[1] == "active"
    rig.forget.publish(String(data="cup"))
    assert rig.spin(lambda: any(e["event"] == "forgotten" for e in rig.events), 5.0)
    assert rig.names() == []


def test_the_refusal_names_the_topic_and_the_request(rig, capfd):
    rig.node.trigger_configure()
    assert rig.spin(lambda: rig.forget.get_subscription_count() > 0, 10.0)
    capfd.readouterr()
    rig.forget.publish(String(data="cup"))
    err: list[str] = []
    assert rig.spin(lambda: bool(err.append(capfd.readouterr().err) or "refused" in "".join(err)), 5.0)
    text = "".join(err)
    assert "~/forget: 'cup' refused: the skill is not active" in text, text
    assert rig.names() == ["cup"]
