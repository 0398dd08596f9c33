"""``ocular_node``'s command line, checked before ROS starts: ``-h``/``--help`` prints the usage and every parameter
(from :mod:`ocular_skill.ros.params`, so the list follows the config), and an argument outside ``--ros-args`` is an
error naming it. rclpy ignores such arguments, so a forgotten ``--ros-args`` (``ocular_node -p store.directory:=...``)
ran a node on the default store with every setting at its default."""

from __future__ import annotations

import ast
import json
import sys
from typing import Any

from ocular_skill.ros.params import NODE_PARAMETERS, config_fields, to_ros_value

PROG = "ocular_node"
HELP_FLAGS = ("-h", "--help")
HINT = (f"ROS arguments go after --ros-args: {PROG} --ros-args -p name:=value [--params-file FILE] "
        f"(see {PROG} --help)")


def outside_ros_args(argv: list[str]) -> list[str]:
    """The arguments of ``argv`` (program name first) outside every ``--ros-args ... [--]`` region, as rcl splits
    them. rcl takes a bare ``name:=value`` among them for a (deprecated) remap rule; here it is not a ROS
    argument either: a parameter given that way is never set."""
    out, inside = [], False
    for arg in argv[1:]:
        if arg == "--ros-args":
            inside = True
        elif inside and arg == "--":
            inside = False
        elif not inside:
            out.append(arg)
    return out


def _value(v: Any) -> str:
    """A default as it is written after ``-p name:=`` (YAML)."""
    v = to_ros_value(v)
    if isinstance(v, str):
        return v if v else "''"
    return json.dumps(v)


def usage() -> str:
    """The ``--help`` text."""
    lines = [
        f"usage: {PROG} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...] [--]]",
        "",
        "The ROS 2 node 'ocular' of ocular_skill: a managed (lifecycle) node that learns and recognises objects held",
        "in a person's hand from an RGB-D camera and a body tracker, ticking a behaviour tree on live topics until",
        "SIGINT. With autostart (default) it configures and activates by itself.",
        "",
        "Every setting is a ROS parameter, given after --ros-args (an argument before it is an error), e.g.",
        f"  {PROG} --ros-args -p store.directory:=/data/objects -p ros.color_topic:=/k4a/rgb/image_raw",
        f"  {PROG} --ros-args --params-file config/ocular_ros.yaml -p use_sim_time:=true",
        "Layering at configure: the defaults below, then config_file, then the ROS parameters. The README's",
        "'Running on a robot' section has the parameter table; on a running node: ros2 param describe /ocular NAME.",
        "",
        "node parameters (name (default): description):",
    ]
    lines += [f"  {p.name} ({_value(p.default)}): {p.doc}" for p in NODE_PARAMETERS]
    section = None
    for f in config_fields():
        if f.section != section:
            section = f.section
            lines += ["", f"{section}: {f.section_doc}"]
        lines.append(f"  {f.name} ({_value(f.default)}): {f.doc}")
    return "\n".join(lines) + "\n"


def _listed(text: str) -> list[str]:
    """The arguments of rclpy's ``UnknownROSArgsError`` message (a list's repr: ``['--help']``)."""
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return [text]
    return [str(v) for v in value] if isinstance(value, list) else [text]


def _error(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def check_arguments(argv: list[str]) -> int | None:
    """The exit code when ``argv`` (program name first) is not for a node: 0 after printing the usage for
    ``-h``/``--help``, 2 after an error naming an argument outside ``--ros-args`` or invalid ROS arguments (rcl's
    reason, without its source locations); None when the node is to start with ``argv``."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.utilities import remove_ros_args

    rest = outside_ros_args(argv)
    if any(a in HELP_FLAGS for a in rest):
        print(usage(), end="")
        return 0
    if rest:
        return _error(f"not a ROS argument (outside --ros-args): {' '.join(rest)}\n{HINT}")
    try:
        remove_ros_args(argv)  # parses the ROS arguments as rclpy.init will (a params file is read)
    except _rclpy.UnknownROSArgsError as exc:
        unknown = _listed(str(exc))
        if any(a in HELP_FLAGS for a in unknown):
            print(usage(), end="")
            return 0
        return _error(f"unknown ROS argument(s) after --ros-args: {' '.join(unknown)}\n{HINT}")
    except _rclpy.RCLInvalidROSArgsError as exc:
        reason = str(exc).split(", at /")[0].removeprefix("Failed to parse ROS arguments: ")
        return _error(f"invalid ROS arguments: {reason}")
    return None
