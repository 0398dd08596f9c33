"""``ros2 param set`` on the running node: a value the next configure would refuse is refused at once with
configure's message (the on-set-parameters callback); a good one is accepted and takes effect at the next configure.
In-process node, no spinning needed (set_parameters is a direct call)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402
from ros_support import DOMAIN_ID  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def node(tmp_path: Path) -> Iterator[Any]:
    from ocular_skill.ros.node import OcularNode

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    n = OcularNode(context=ctx, parameter_overrides=[Parameter("store.directory", value=str(tmp_path / "objects"))])
    try:
        yield n
    finally:
        n.close()
        rclpy.try_shutdown(context=ctx)


def _set(node: Any, name: str, value: Any) -> Any:
    return node.set_parameters([Parameter(name, value=value)])[0]


@pytest.mark.parametrize(("name", "value", "message"), [
    ("vote.window", -3, "vote.window must be >= 1, got -3"),
    ("ros.rate_hz", "fast", "parameter 'ros.rate_hz': expected a number, got 'fast'"),
    ("learning.views", "five", "parameter 'learning.views': expected an integer"),
    ("autostart", "yes", "parameter 'autostart': expected true or false"),
], ids=["invariant", "wrong-type", "not-an-integer", "node-parameter"])
def test_a_bad_value_set_while_running_is_refused_with_configures_message(node, name, value, message):
    assert node._state_machine.current_state[1] == "active"
    before = node.get_parameter(name).value
    result = _set(node, name, value)
    assert not result.successful and message in result.reason, result.reason
    assert node.get_parameter(name).value == before  # refused: the parameter keeps its value
    node.trigger_deactivate()
    node.trigger_cleanup()
    node.trigger_configure()  # the reviewer's lifecycle manager: cleanup + configure now succeeds
    assert node.error is None and node._state_machine.current_state[1] == "inactive"


def test_a_good_value_is_accepted_and_taken_at_the_next_configure(node):
    result = _set(node, "ros.rate_hz", 5.0)
    assert result.successful, result.reason
    assert node.config.ros.rate_hz == 30.0  # as documented: not before the next configure
    node.trigger_deactivate()
    node.trigger_cleanup()
    node.trigger_configure()
    assert node.error is None and node.config.ros.rate_hz == 5.0


def test_values_checked_against_the_others_current_values(node):
    """A value fine alone is checked with every other parameter as it is now (skeleton.min_depth < max_depth),
    including one set before it and not configured yet."""
    assert _set(node, "skeleton.max_depth", 2.0).successful
    result = _set(node, "skeleton.min_depth", 2.5)  # < the configured 3.0, not < the 2.0 just set
    assert not result.successful and "min_depth < max_depth" in result.reason, result.reason
    assert _set(node, "skeleton.min_depth", 1.5).successful


def test_a_cross_section_rule_is_refused_and_the_node_keeps_answering(node):
    """learning.min_keypoints > orb.nfeatures breaks a rule across sections (checked when the whole config is
    built): refused with its reason, not an exception out of the callback (which ends the executor's spin)."""
    result = _set(node, "learning.min_keypoints", 100000)
    assert not result.successful and "is more than orb.nfeatures" in result.reason, result.reason
    assert node.get_parameter("learning.min_keypoints").value != 100000
    assert _set(node, "ros.rate_hz", 5.0).successful  # still answering


def test_any_exception_in_the_check_is_a_refusal(node, monkeypatch):
    def boom(changes: Any) -> None:
        raise RuntimeError("unexpected")

    monkeypatch.setattr(node.params, "check_set", boom)
    result = _set(node, "ros.rate_hz", 5.0)
    assert not result.successful and "RuntimeError: unexpected" in result.reason, result.reason
