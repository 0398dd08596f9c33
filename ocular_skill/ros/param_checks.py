"""The checks of the node's parameters beyond a value's type and the config's invariants: topic names, the tree file
and the config file. One function per check, called by configure and by a runtime ``ros2 param set``
(:class:`~ocular_skill.ros.params.ConfigParameters`), so a value a set accepts is one the next configure accepts.

Every problem is a :class:`~ocular_skill.ros.params.ParameterError` naming the parameter. A file is read through
:func:`~ocular_skill.yamlsupport.load_marked`: a regular UTF-8 file of at most
:data:`~ocular_skill.yamlsupport.MAX_FILE_BYTES` (64 kB), which bounds what a set of ``tree`` or ``config_file``
costs the executor (a set runs in its thread, between ticks). Measured on one core with ``time.process_time``:
``load_config(DEFAULT_CONFIG_FILE)`` takes 20-27 ms of CPU (the shipped config is 12,437 bytes), ``load_marked``
of 64 kB of dense YAML (a list of short lists) 730 ms; a ``config_file`` set of a copy of the shipped config (load
and check of every parameter) 27-46 ms (medians of 15 ``set_parameters`` on an in-process node, 5 runs), a set of
a config parameter 5-8 ms (the file is not read again unless it changed on disk). Wall time was 4-5 times that on
a core shared with other work (load average 5.5: 104 ms and 3.1 s). The tree file is parsed, not built: building it
registers blackboard clients beside the running tree's (a key written exclusively would clash) and depends on the
config of the next configure; configure builds it and names a bad node.
"""

from __future__ import annotations

from pathlib import Path

from ocular_skill.config import OcularConfig, RosConfig, load_config
from ocular_skill.paths import DEFAULT_CONFIG_FILE, DEFAULT_TREE_FILE
from ocular_skill.yamlsupport import YamlError, load_marked

TOPIC_PARAMETERS = ("color_topic", "depth_topic", "camera_info_topic", "skeleton_topic")
"""The ``ros.*`` parameters that are topic names the node subscribes to."""


def _error(parameter: str, message: str) -> ValueError:
    from ocular_skill.ros.params import ParameterError  # params imports this module

    return ParameterError(f"parameter '{parameter}': {message}")


def check_topic_names(ros: RosConfig, node_name: str, namespace: str, prefix: str = "") -> None:
    """Each ``ros.*_topic`` is a valid ROS topic name once expanded on the node ``node_name`` in ``namespace``
    (a relative name, ``~``, substitutions): else activate would fail inside rclpy."""
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    for key in TOPIC_PARAMETERS:
        name = getattr(ros, key)
        try:
            validate_full_topic_name(expand_topic_name(name, node_name, namespace))
        except Exception as exc:  # rclpy raises ValueError or InvalidTopicNameException
            reason = str(exc).split(", at /")[0].replace("\n", " ")
            raise _error(f"{prefix}ros.{key}", f"{name!r} is not a valid topic name ({reason})") from None


def _path(value: str, default: Path, parameter: str) -> Path:
    """The file a ``tree`` / ``config_file`` value names (empty: ``default``), checked to be one."""
    path = Path(value).expanduser() if value else default
    if not path.is_file():
        raise _error(parameter, f"{path} is not a file")
    return path


def tree_file(value: str, parameter: str = "tree") -> Path:
    """The tree file the ``tree`` value names (empty: the shipped ``trees/ocular.yaml``), checked to exist and
    parse as a YAML mapping; what its nodes are is configure's (it builds the tree)."""
    path = _path(value, DEFAULT_TREE_FILE, parameter)
    try:
        data = load_marked(path)
    except YamlError as exc:
        raise _error(parameter, str(exc)) from None
    if not isinstance(data, dict):
        what = "empty" if data is None else f"a {type(data).__name__}, not a mapping"
        raise _error(parameter, f"{path}: not a tree file ({what}; expected root: and optionally subtrees:)")
    return path


def config_file(value: str, parameter: str = "config_file") -> OcularConfig:
    """The config the ``config_file`` value names (empty: the shipped ``config/ocular.yaml``), loaded by
    :func:`~ocular_skill.config.load_config` (its message names the file, line and key)."""
    path = _path(value, DEFAULT_CONFIG_FILE, parameter)
    try:
        return load_config(path)
    except YamlError as exc:
        raise _error(parameter, str(exc)) from None
