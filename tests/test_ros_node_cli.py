"""``ocular_node``'s command line: ``--help`` and arguments outside ``--ros-args`` are handled before ROS starts (a
forgotten ``--ros-args`` silently ran a node on the default store with every setting at its default)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels (rclpy) are not installed")

from ros_support import ros_env, venv_bin

from ocular_skill.ros import node as node_module
from ocular_skill.ros.params import NODE_PARAMETERS, PARAMETER_FILE, config_fields

pytestmark = pytest.mark.ros


class Started(Exception):
    """rclpy.init was reached (the node would have started)."""


@pytest.fixture
def no_ros(monkeypatch):
    """rclpy.init raises :class:`Started` with its arguments: a test sees whether (and with what) ROS would start."""

    def init(*args, **kwargs):
        raise Started(kwargs.get("args"))

    monkeypatch.setattr(node_module.rclpy, "init", init)


@pytest.mark.parametrize("argv", [["--help"], ["-h"], ["--help", "-p", "store.directory:=/tmp/x"],
                                  ["--ros-args", "--help"]], ids=["help", "h", "help_with_p", "after_ros_args"])
def test_help_prints_the_usage_and_the_parameters_without_starting_ros(no_ros, capsys, argv):
    assert node_module.main(["ocular_node", *argv]) == 0
    out = capsys.readouterr().out
    assert "usage: ocular_node [-h] [--ros-args" in out and "--ros-args -p store.directory:=" in out
    assert "--params-file" in out and "README" in out and "ros2 param describe" in out
    for p in NODE_PARAMETERS:  # the node's own parameters and every config parameter, with its one-line doc
        assert f"  {p.name} " in out and p.doc in out, p.name
    for f in config_fields():
        assert f"  {f.name} " in out and f.doc in out, f.name


@pytest.mark.parametrize(("argv", "named"), [
    (["-p", "store.directory:=/tmp/x"], "-p store.directory:=/tmp/x"),  # rcl takes the second for a remap rule
    (["store.directory:=/tmp/x"], "store.directory:=/tmp/x"),
    (["--verbose"], "--verbose"),
    (["--ros-args", "-p", "learning.views:=3", "--", "extra"], "extra"),
], ids=["p_without_ros_args", "bare_assignment", "flag", "after_double_dash"])
def test_an_argument_outside_ros_args_is_an_error_naming_it(no_ros, capsys, argv, named):
    assert node_module.main(["ocular_node", *argv]) == 2
    err = capsys.readouterr().err
    assert f"ocular_node: error: not a ROS argument (outside --ros-args): {named}" in err, err
    assert "ocular_node --ros-args -p name:=value" in err and "ocular_node --help" in err


def test_invalid_ros_arguments_are_an_error_not_a_traceback(no_ros, capsys, tmp_path):
    assert node_module.main(["ocular_node", "--ros-args", "-p", "nonsense"]) == 2
    err = capsys.readouterr().err
    assert "ocular_node: error: invalid ROS arguments: Couldn't parse parameter override rule: '-p nonsense'" in err
    assert " at /" not in err  # rcl's source locations left out
    assert node_module.main(["ocular_node", "--ros-args", "--params-file", str(tmp_path / "missing.yaml")]) == 2
    assert "invalid ROS arguments: Couldn't parse params file" in capsys.readouterr().err
    assert node_module.main(["ocular_node", "--ros-args", "--frobnicate"]) == 2
    assert "ocular_node: error: unknown ROS argument(s) after --ros-args: --frobnicate" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    [],
    ["--ros-args", "-p", "store.directory:=/tmp/x", "-p", "use_sim_time:=true"],
    # what launch_ros passes a (lifecycle) node: remaps of its name and namespace, a parameter file, all in --ros-args
    ["--ros-args", "-r", "__node:=ocular", "-r", "__ns:=/robot", "--params-file", str(PARAMETER_FILE),
     "-p", "autostart:=false", "--log-level", "info", "--"],
    ["--ros-args", "--remap", "__node:=a", "--ros-args", "--param", "tree:=x.yaml"],
], ids=["none", "parameters", "launch", "two_ros_args"])
def test_ros_arguments_reach_rclpy_init_unchanged(no_ros, argv):
    with pytest.raises(Started) as started:
        node_module.main(["ocular_node", *argv])
    assert started.value.args[0] == ["ocular_node", *argv]


def test_the_console_script_help_exits_at_once(tmp_path: Path):
    """The walkthrough's command: usage, exit 0, no node (nothing configured, no store created)."""
    store = tmp_path / "x"
    proc = subprocess.run([venv_bin("ocular_node"), "--help", "-p", f"store.directory:={store}"], env=ros_env(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: ocular_node") and "configured:" not in proc.stdout + proc.stderr
    assert not store.exists()
    proc = subprocess.run([venv_bin("ocular_node"), "-p", f"store.directory:={store}"], env=ros_env(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not a ROS argument" in proc.stderr, proc.stderr
    assert "configured:" not in proc.stdout + proc.stderr and not store.exists()
