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


BAD_FILES = {
    "passwd.txt": "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n",
    "list.yaml": "- a\n- b\n",
    "unknown_key.yaml": "vote:\n  windw: 3\n",
    "bad_topic.yaml": "ros:\n  color_topic: camera/color image\n",  # the parameter follows the file: refused
}


@pytest.mark.parametrize(("name", "value", "message"), [
    ("ros.color_topic", "camera/color image", "parameter 'ros.color_topic': 'camera/color image' is not a valid "
                                              "topic name"),
    ("ros.depth_topic", "/camera/depth/{bad}", "unknown substitution: {bad}"),
    ("tree", "{tmp}/missing.yaml", "parameter 'tree': {tmp}/missing.yaml is not a file"),
    ("tree", "{tmp}", "parameter 'tree': {tmp} is not a file"),
    ("tree", "{tmp}/passwd.txt", "parameter 'tree': {tmp}/passwd.txt: not a tree file (a str, not a mapping"),
    ("tree", "{tmp}/list.yaml", "not a tree file (a list, not a mapping"),
    ("config_file", "/nonexistent/ocular.yaml", "parameter 'config_file': /nonexistent/ocular.yaml is not a file"),
    ("config_file", "{tmp}/passwd.txt", "parameter 'config_file': {tmp}/passwd.txt:1: a config file must be a "
                                        "mapping of sections"),
    ("config_file", "{tmp}/unknown_key.yaml",
     "unknown_key.yaml:2:3: unknown key 'config.vote.windw' (did you mean 'window'?)"),
    ("config_file", "{tmp}/bad_topic.yaml", "parameter 'ros.color_topic': 'camera/color image' is not a valid topic"),
], ids=["topic-space", "topic-substitution", "tree-missing", "tree-directory", "tree-text",
        "tree-list", "config-missing", "config-text", "config-unknown-key", "config-bad-topic"])
def test_a_value_the_next_configure_refuses_is_refused_at_once_with_its_message(node, tmp_path, name, value,
                                                                                 message):
    """Topic names, the tree file and the config file were checked by configure only: a set was accepted, and the
    next configure (a lifecycle manager's cleanup + configure, a respawn) failed. Now refused by the same check,
    with the message configure gives for that value (a node started with it fails configure with it)."""
    from ocular_skill.ros.node import OcularNode

    for file, text in BAD_FILES.items():
        (tmp_path / file).write_text(text)
    value, message = value.replace("{tmp}", str(tmp_path)), message.replace("{tmp}", str(tmp_path))
    before = node.get_parameter(name).value
    result = _set(node, name, value)
    assert not result.successful and message in result.reason, result.reason
    assert node.get_parameter(name).value == before
    node.trigger_deactivate()
    node.trigger_cleanup()
    node.trigger_configure()
    assert node.error is None and node._state_machine.current_state[1] == "inactive"
    fresh = OcularNode("ocular_fresh", context=node.context, parameter_overrides=[
        Parameter("store.directory", value=str(tmp_path / "objects")), Parameter(name, value=value)])
    try:  # the same value given at start-up: configure fails with the message the set was refused with
        assert fresh._state_machine.current_state[1] == "unconfigured"
        assert fresh.error is not None and result.reason in fresh.error, (result.reason, fresh.error)
    finally:
        fresh.close()


def test_a_config_file_is_checked_with_the_parameters_set_by_hand(node, tmp_path):
    """A new config_file is checked with the values the next configure would use: a parameter set by hand keeps
    its value (here it breaks the file's skeleton.max_depth), one still at the old file's value follows the file."""
    assert _set(node, "skeleton.min_depth", 2.5).successful  # < the configured max_depth 3.0
    shallow = tmp_path / "shallow.yaml"
    shallow.write_text("skeleton:\n  max_depth: 2.0\n")
    result = _set(node, "config_file", str(shallow))
    assert not result.successful and "min_depth < max_depth" in result.reason, result.reason
    assert _set(node, "skeleton.min_depth", 1.5).successful
    assert _set(node, "config_file", str(shallow)).successful
    node.trigger_deactivate()
    node.trigger_cleanup()
    node.trigger_configure()
    assert node.error is None and node.config.skeleton.max_depth == 2.0 and node.config.skeleton.min_depth == 1.5


def test_a_good_tree_and_config_file_are_accepted_and_taken_at_the_next_configure(node, tmp_path):
    from ocular_skill.paths import DEFAULT_TREE_FILE

    tree = tmp_path / "tree.yaml"
    tree.write_text(DEFAULT_TREE_FILE.read_text())
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("vote:\n  window: 17\nros:\n  color_topic: camera/rgb\n")
    result = node.set_parameters_atomically([Parameter("tree", value=str(tree)),
                                             Parameter("config_file", value=str(cfg))])
    assert result.successful, result.reason
    node.trigger_deactivate()
    node.trigger_cleanup()
    node.trigger_configure()
    assert node.error is None and node.config.vote.window == 17 and node.config.ros.color_topic == "camera/rgb"
    assert node.get_parameter("vote.window").value == 17  # followed the file: it held the old file's value


def _reconfigure(node: Any) -> None:
    node.trigger_deactivate()
    node.trigger_cleanup()
    node.trigger_configure()


def test_a_set_after_a_pending_config_file_is_checked_under_it(node, tmp_path):
    """A config_file set (accepted, not configured yet) is the file the next configure loads: a later set of a
    config parameter was checked under the file configured before, so learning.min_keypoints 200 was accepted
    (the configured orb.nfeatures is 250) and the next configure failed under the pending file's 100."""
    few = tmp_path / "few.yaml"
    few.write_text("orb:\n  nfeatures: 100\n")
    assert _set(node, "config_file", str(few)).successful
    result = _set(node, "learning.min_keypoints", 200)
    assert not result.successful and "200 is more than orb.nfeatures 100" in result.reason, result.reason
    assert _set(node, "learning.min_keypoints", 80).successful
    _reconfigure(node)
    assert node.error is None and node._state_machine.current_state[1] == "inactive"
    assert node.config.orb.nfeatures == 100 and node.config.learning.min_keypoints == 80


def test_a_value_a_pending_config_file_allows_is_accepted(node, tmp_path):
    """The other direction: skeleton.min_depth 3.5 is fine under a pending file with max_depth 5 (the configured
    max_depth is 3); it was refused against the configured file."""
    deep = tmp_path / "deep.yaml"
    deep.write_text("skeleton:\n  max_depth: 5.0\n")
    assert _set(node, "config_file", str(deep)).successful
    result = _set(node, "skeleton.min_depth", 3.5)
    assert result.successful, result.reason
    _reconfigure(node)
    assert node.error is None and node.config.skeleton.max_depth == 5.0 and node.config.skeleton.min_depth == 3.5


def test_a_pending_config_file_edited_on_disk_is_read_again(node, tmp_path):
    """The pending file is kept as read, not read at every set, unless it changed on disk: the next configure
    reads it again."""
    few = tmp_path / "few.yaml"
    few.write_text("orb:\n  nfeatures: 100\n")
    assert _set(node, "config_file", str(few)).successful
    few.write_text("orb:\n  nfeatures: 3000\n")  # another size: a coarse mtime alone may not tell
    result = _set(node, "learning.min_keypoints", 200)
    assert result.successful, result.reason


@pytest.mark.parametrize(("file", "text", "message"), [
    ("bad_topic.yaml", "ros:\n  color_topic: camera/color image\n",
     "parameter 'ros.color_topic': 'camera/color image' is not a valid topic name"),
    ("few.yaml", "orb:\n  nfeatures: 100\n", "200 is more than orb.nfeatures 100"),
], ids=["topic", "start-up-override"])
def test_a_config_file_set_after_a_failed_first_configure_is_checked(tmp_path, file, text, message):
    """When the first configure failed on its config file, no config parameter is declared; a new config_file was
    then only loaded, not checked with the topic names or the parameters given at start-up, and configure failed
    again. Now refused with configure's message; a good file is accepted and configures."""
    from ocular_skill.ros.node import OcularNode

    broken = tmp_path / "broken.yaml"
    broken.write_text("vote: [1\n")
    (tmp_path / file).write_text(text)
    good = tmp_path / "good.yaml"
    good.write_text("orb:\n  nfeatures: 400\n")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    n = OcularNode(context=ctx, parameter_overrides=[
        Parameter("store.directory", value=str(tmp_path / "objects")), Parameter("config_file", value=str(broken)),
        Parameter("learning.min_keypoints", value=200)])
    try:
        assert n._state_machine.current_state[1] == "unconfigured" and n.error is not None
        result = _set(n, "config_file", str(tmp_path / file))
        assert not result.successful and message in result.reason, result.reason
        assert n.get_parameter("config_file").value == str(broken)
        assert _set(n, "config_file", str(good)).successful
        n.trigger_configure()
        assert n.error is None and n._state_machine.current_state[1] == "inactive"
        assert n.config.orb.nfeatures == 400 and n.config.learning.min_keypoints == 200
    finally:
        n.close()
        rclpy.try_shutdown(context=ctx)
