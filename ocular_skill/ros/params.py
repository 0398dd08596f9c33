"""ROS parameters of the node, generated from the config dataclasses (one source of truth).

Every leaf of :class:`~ocular_skill.config.OcularConfig` is a ROS parameter named ``section.key``
(``learning.views``, ``roi.half_size``, ``ros.rate_hz``, ...), with the dataclass' inline comment as its
description; the node adds three of its own (:data:`NODE_PARAMETERS`). ``config/ocular_ros.yaml`` is this
module's :func:`render_parameter_file` output (``python -m ocular_skill.ros.params --write``; a test keeps the
two equal).

Layering, at every configure: the dataclass defaults, then ``config_file`` (a partial ocular YAML; empty: the
shipped ``config/ocular.yaml``), then the ROS parameters (launch parameter file, ``--ros-args -p``, ``ros2 param
set``). Core parameters are declared at the first configure with the file's values as defaults, so ``ros2
param get`` shows what the skill runs with; on a later configure a parameter still holding the previous file's
value follows the (possibly changed) file, one set by hand keeps its value. Values are checked by the same
coercion and invariants as the YAML loader; a bad one fails configure with a :class:`ParameterError` naming the
parameter, and so does a parameter given for the skill that names none of its parameters (a misspelt key,
``learning.veiws`` or ``tree_file``).
Configure also checks the topic names, the ``tree`` file and the ``config_file``
(:mod:`~ocular_skill.ros.param_checks`).
``ros2 param set`` while the node runs is checked the same way, by the same functions, against the other
parameters' current values and refused with that message (:meth:`ConfigParameters.check_set`): a topic name rclpy
would refuse, a tree file that is missing or not YAML, a config file the loader refuses (or one under which a
parameter set by hand breaks an invariant). Each is checked under the config file the next configure loads (a
``config_file`` set and not configured yet included). An accepted value takes effect at the next configure.
Parameters whose invariants tie them together are checked one at a time unless set atomically.
rclpy is imported only to declare and set parameters (``rcl_interfaces``, ``rclpy.parameter``) and to check topic
names; the rest works on anything with rclpy's ``Node`` parameter methods.
"""

from __future__ import annotations

import argparse
import array
import ast
import dataclasses
import functools
import inspect
import json
import re
import sys
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ocular_skill import config as config_module
from ocular_skill.config import OcularConfig
from ocular_skill.paths import DEFAULT_CONFIG_FILE, share_dir
from ocular_skill.ros import param_checks
from ocular_skill.vocabulary import closest, did_you_mean
from ocular_skill.yamlsupport import YamlError, build_dataclass

PARAMETER_FILE = share_dir() / "config" / "ocular_ros.yaml"
"""The shipped ROS parameter file (every parameter at its default)."""


@dataclass(frozen=True)
class NodeParameter:
    """A parameter of the node itself (not of the skill's config)."""

    name: str
    default: Any
    doc: str


NODE_PARAMETERS = (
    NodeParameter("autostart", True, "walk through configure and activate by itself at start-up"),
    NodeParameter("tree", "", "behaviour tree YAML file the node ticks (empty: the shipped trees/ocular.yaml)"),
    NodeParameter("config_file", "", "ocular config YAML under the ROS parameters (empty: config/ocular.yaml)"),
)
"""Node parameters, declared when the node is created (before configure)."""

RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")
"""The undotted parameters rclpy declares on every node itself (Jazzy)."""


class ParameterError(ValueError):
    """A ROS parameter with a value the skill cannot use; the message names the parameter."""


@dataclass(frozen=True)
class ConfigField:
    """One leaf of the config: ROS name ``section.key``, its type hint, default and inline comment."""

    name: str
    section: str
    key: str
    type: Any
    default: Any
    doc: str
    section_doc: str


def _inline_comments() -> dict[tuple[str, str], str]:
    """(class name, field) -> the inline comment after the field in ocular_skill/config.py."""
    source = inspect.getsource(config_module)
    lines = source.splitlines()
    out: dict[tuple[str, str], str] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.ClassDef):
            for stmt in node.body:
                if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
                    if stmt.end_lineno is None:  # ast.parse sets it on every statement
                        raise ValueError(f"config.py: no end line for {node.name}.{stmt.target.id}")
                    m = re.search(r"#\s*(.*)$", lines[stmt.end_lineno - 1])
                    out[(node.name, stmt.target.id)] = m.group(1).strip() if m else ""
    return out


@functools.cache
def _dataclass_fields() -> tuple[ConfigField, ...]:
    """:func:`config_fields` of the dataclass defaults, computed once: the comments come from parsing config.py
    and the types from ``typing.get_type_hints``, ~40 ms a call, which every ``ros2 param set`` paid twice."""
    cfg = OcularConfig()
    comments = _inline_comments()
    hints = typing.get_type_hints(OcularConfig)
    out = []
    for section in dataclasses.fields(OcularConfig):
        cls = hints[section.name]
        sub = getattr(cfg, section.name)
        sub_hints = typing.get_type_hints(cls)
        section_doc = (inspect.getdoc(cls) or "").splitlines()[0]
        for f in dataclasses.fields(cls):
            out.append(ConfigField(
                name=f"{section.name}.{f.name}", section=section.name, key=f.name, type=sub_hints[f.name],
                default=getattr(sub, f.name), doc=comments.get((cls.__name__, f.name), ""), section_doc=section_doc,
            ))
    return tuple(out)


def config_fields(cfg: OcularConfig | None = None) -> list[ConfigField]:
    """Every leaf of the config in declaration order, with ``cfg``'s values as defaults (the dataclass' if None)."""
    if cfg is None:
        return list(_dataclass_fields())
    return [dataclasses.replace(f, default=getattr(getattr(cfg, f.section), f.key)) for f in _dataclass_fields()]


def to_ros_value(value: Any) -> Any:
    """A config value as a ROS parameter value (tuples become lists)."""
    if isinstance(value, tuple | list):
        return [to_ros_value(v) for v in value]
    return value


def from_ros_value(value: Any) -> Any:
    """A ROS parameter value as plain Python (rclpy gives arrays as ``array.array`` or lists)."""
    if isinstance(value, array.array | tuple | list):
        return [from_ros_value(v) for v in value]
    return value


def type_description(tp: Any) -> str:
    """A short description of a field's type for ``ros2 param describe``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Literal:
        return "one of " + ", ".join(map(repr, args))
    if origin is tuple:
        return f"{len(args)} numbers" if args and args[-1] is not Ellipsis else "list"
    return getattr(tp, "__name__", str(tp))


def config_from_values(values: dict[str, Any], base: OcularConfig | None = None) -> OcularConfig:
    """``base`` with the ROS parameter ``values`` (``section.key`` -> value) applied, checked like the YAML loader.

    Raises :class:`ParameterError` naming the parameter for an unknown name, an ill-typed value or a value that
    breaks a section's invariants or a rule across sections."""
    base = base if base is not None else OcularConfig()
    known = {f.name: f for f in config_fields(base)}
    nested: dict[str, dict[str, Any]] = {}
    for f in known.values():
        nested.setdefault(f.section, {})[f.key] = f.default
    for name, value in values.items():
        if name not in known:
            raise ParameterError(f"unknown parameter '{name}'")
        f = known[name]
        nested[f.section][f.key] = from_ros_value(value)
    try:  # the sections' invariants, then the cross-section rules (learning.min_keypoints <= orb.nfeatures, ...)
        return build_dataclass(OcularConfig, nested, "config")
    except YamlError as whole:  # rebuilt one section at a time (in the same order), so the error names its parameter
        for section, data in nested.items():
            try:
                build_dataclass(type(getattr(base, section)), data, section)
            except YamlError as exc:
                raise ParameterError(_name_parameter(exc.message, section)) from None
        rest = whole.message[len("config: "):] if whole.message.startswith("config: ") else whole.message
        raise ParameterError(f"parameters: {rest}") from None


def _name_parameter(message: str, section: str) -> str:
    """A loader message (``vote.window: expected ...`` or ``vote: vote.window must ...``) about parameters."""
    m = re.match(rf"^unknown key '({section}\.\w+)'", message)
    if m:
        return f"unknown parameter '{m.group(1)}'"
    m = re.match(rf"^({section}\.\w+)(\[\d+\])?: (.*)$", message, re.S)
    if m:
        return f"parameter '{m.group(1)}': {m.group(3)}"
    rest = message[len(section) + 2:] if message.startswith(f"{section}: ") else message
    return f"parameters of '{section}': {rest}"


def _check_node_value(p: NodeParameter, value: Any) -> Any:
    if type(value) is not type(p.default):
        kind = "true or false" if isinstance(p.default, bool) else "a string"
        raise ParameterError(f"parameter '{p.name}': expected {kind}, got {value!r}")
    return value


class ConfigParameters:
    """The config as parameters of an rclpy node (see the module doc for the layering).

    ``prefix`` (e.g. ``"ocular."``) namespaces the parameters when the skill runs inside a host node.
    """

    def __init__(self, node: Any, prefix: str = "") -> None:
        self.node = node
        self.prefix = prefix
        self._file_values: dict[str, Any] | None = None
        self._read: dict[str, tuple[tuple[int, ...], OcularConfig]] = {}  # see _file_config
        self._loading = False

    def declare_node_parameters(self) -> None:
        """Declare ``autostart``, ``tree`` and ``config_file`` (at node creation) and install :meth:`check_set`
        as the node's on-set-parameters callback."""
        for p in NODE_PARAMETERS:
            self._declare(self.prefix + p.name, p.default, p.doc, "")
        self.node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        if self._loading:  # configure declares and sets them: it checks the whole config itself, naming the bad one
            return SetParametersResult(successful=True)
        try:
            self.check_set({p.name: p.value for p in parameters if p.value is not None})  # None: undeclared
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # a set callback must never raise: it would end the executor's spin
            return SetParametersResult(successful=False, reason=f"{type(exc).__name__}: {exc}")
        return SetParametersResult(successful=True)

    def check_set(self, changes: dict[str, Any]) -> None:
        """Raise :class:`ParameterError` (configure's message) when the parameter values ``changes`` (full names)
        would fail the next configure with the other parameters as they are: a node parameter's type; ``tree``
        and ``config_file`` by the checks of :mod:`~ocular_skill.ros.param_checks`; the config parameters (and a
        new ``config_file`` under them, with the parameters that follow the file following it) as :meth:`load`
        checks them, the topic names included. Each is checked under the config file the next configure loads: the
        new one, else one set before and still pending, else the configured one. A config parameter not declared
        yet (no configure got that far) counts with its start-up override, as configure would declare it; other
        names (the host's, rclpy's) pass. A set reads at most ``tree`` and the config file, and the latter only
        when it changed on disk since last read (each at most 64 kB: see :mod:`~ocular_skill.ros.param_checks`)."""
        node_params = {self.prefix + p.name: p for p in NODE_PARAMETERS}
        config: dict[str, Any] = {}
        for name, value in changes.items():
            if name in node_params:
                try:
                    _check_node_value(node_params[name], value)
                except ParameterError as exc:
                    raise self._prefixed(exc) from None
            elif name.startswith(self.prefix):
                config[name[len(self.prefix):]] = value
        if self.prefix + "tree" in changes:
            param_checks.tree_file(changes[self.prefix + "tree"], self.prefix + "tree")
        new_file = changes.get(self.prefix + "config_file")
        if new_file is None and not config:
            return
        # the file the next configure loads: the new one, else the one set and pending, else the one configured
        file_cfg = self._file_config(new_file if new_file is not None else self._config_file_value())
        fields = config_fields(file_cfg)
        names = {f.name for f in fields}
        config = {k: v for k, v in config.items() if k in names}  # unknown: refused by rclpy (undeclared)
        if not config and new_file is None:
            return
        overrides = getattr(self.node, "_parameter_overrides", None) or {}  # rclpy has no public getter
        file_values = {f.name: to_ros_value(f.default) for f in fields}
        values = {}
        for f in fields:
            full = self.prefix + f.name
            if f.name in config:
                value = from_ros_value(config[f.name])
            elif self.node.has_parameter(full):
                value = from_ros_value(self.node.get_parameter(full).value)
            elif full in overrides:  # not declared yet (no configure got that far): configure declares it so
                value = from_ros_value(overrides[full].value)
            else:
                continue
            values[f.name] = self._follow(f.name, value, file_values)
        self._checked(values, file_cfg)

    def _prefixed(self, exc: ParameterError) -> ParameterError:
        return ParameterError(str(exc).replace("parameter ", f"parameter {self.prefix}", 1)) if self.prefix else exc

    def _checked(self, values: dict[str, Any], base: OcularConfig) -> OcularConfig:
        """The config of the parameter ``values`` over ``base`` (the config file's), checked: by
        :func:`config_from_values` and the topic names (:func:`~ocular_skill.ros.param_checks.check_topic_names`).
        What configure runs and what a set is checked with."""
        try:
            cfg = config_from_values(values, base)
        except ParameterError as exc:
            raise self._prefixed(exc) from None
        param_checks.check_topic_names(cfg.ros, self.node.get_name(), self.node.get_namespace(), self.prefix)
        return cfg

    def _follow(self, name: str, value: Any, file_values: dict[str, Any]) -> Any:
        """``value`` of the config parameter ``name``, or the new file's when it still holds the value of the file
        loaded before (it was not set by hand) and the file changed it."""
        previous = self._file_values.get(name) if self._file_values is not None else None
        if previous is not None and value == previous and previous != file_values[name]:
            return file_values[name]
        return value

    def node_value(self, name: str) -> Any:
        """The checked value of a node parameter (``ParameterError`` naming it when ill-typed)."""
        (p,) = [p for p in NODE_PARAMETERS if p.name == name]
        return _check_node_value(p, self.node.get_parameter(self.prefix + name).value)

    def _config_file_value(self) -> str:
        return str(self.node_value("config_file")) if self.node.has_parameter(self.prefix + "config_file") else ""

    def config_file(self) -> Path:
        """The ocular YAML under the parameters: ``config_file`` or the shipped defaults."""
        value = self._config_file_value()
        return Path(value).expanduser() if value else DEFAULT_CONFIG_FILE

    def _file_config(self, value: str, fresh: bool = False) -> OcularConfig:
        """The config of the ``config_file`` value (:func:`~ocular_skill.ros.param_checks.config_file`), read again
        only when ``fresh`` or when the file changed on disk (device, inode, mtime, size) since it was last read: a
        set of a config parameter is checked under the file the next configure loads (the one set and pending
        included) without paying its load (20 ms of CPU for the shipped config) each time. The last two files read
        are kept."""
        path = Path(value).expanduser() if value else DEFAULT_CONFIG_FILE
        try:
            st = path.stat()
            key: tuple[int, ...] | None = (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)
        except (OSError, ValueError):  # missing, a NUL byte: config_file names the problem
            key = None
        cached = self._read.get(str(path))
        if not fresh and key is not None and cached is not None and cached[0] == key:
            return cached[1]
        cfg = param_checks.config_file(value, self.prefix + "config_file")
        if key is not None:
            self._read.pop(str(path), None)
            self._read[str(path)] = (key, cfg)
            while len(self._read) > 2:
                del self._read[next(iter(self._read))]
        return cfg

    def tree_file(self) -> Path:
        """The tree file of ``tree`` (empty: the shipped one), checked as a set of it is; :class:`ParameterError`
        naming the parameter."""
        return param_checks.tree_file(self.node_value("tree"), self.prefix + "tree")

    def load(self) -> OcularConfig:
        """Load ``config_file``, declare the core parameters (first time) and return the config they give, its
        topic names checked. Raises :class:`ParameterError` naming the bad parameter (the config file's problem
        under ``config_file``, with its file, line and key)."""
        file_cfg = self._file_config(self._config_file_value(), fresh=True)
        self._refuse_unknown_overrides()
        self._loading = True
        try:
            values = self._declared_values(file_cfg)
        finally:
            self._loading = False
        return self._checked(values, file_cfg)

    def _declared_values(self, file_cfg: OcularConfig) -> dict[str, Any]:
        """Declare the core parameters (first time, the file's values as defaults) and return their values."""
        file_values = {f.name: to_ros_value(f.default) for f in config_fields(file_cfg)}
        values: dict[str, Any] = {}
        for f in config_fields(file_cfg):
            full = self.prefix + f.name
            if not self.node.has_parameter(full):
                self._declare(full, file_values[f.name], f.doc, type_description(f.type))
            value = from_ros_value(self.node.get_parameter(full).value)
            followed = self._follow(f.name, value, file_values)
            if followed != value:  # still the old file's value: follow the file
                self._set(full, followed)
            values[f.name] = followed
        self._file_values = file_values
        return values

    def _refuse_unknown_overrides(self) -> None:
        """:class:`ParameterError` (with did-you-mean) for a parameter given to the node (``--params-file``,
        ``-p``, ``parameter_overrides``) that is meant for the skill but names none of its parameters: its first
        dotted part is a config section (or close to one), or it has no dot and is close to a node parameter
        (``tree_file``), or, standalone, it has no dot and is none of the node's parameters (rclpy's own, such as
        ``use_sim_time``, are). rclpy keeps such an override unused and says nothing, so a typo like
        ``learning.veiws`` or ``tree_file`` would silently run with the default."""
        overrides = getattr(self.node, "_parameter_overrides", None) or {}  # rclpy has no public getter
        fields = config_fields()
        sections = {f.section for f in fields}
        node_names = [p.name for p in NODE_PARAMETERS] + ([] if self.prefix else list(RCLPY_PARAMETERS))
        known = {f.name for f in fields} | set(node_names)
        declared = getattr(self.node, "has_parameter", lambda name: False)
        for name in sorted(overrides):
            if not name.startswith(self.prefix):
                continue  # plugin mode: the host's own parameters
            local = name[len(self.prefix):]
            head = local.split(".", 1)[0]
            if local in known:
                continue
            if "." not in local:
                if closest(local, node_names) is not None or not (self.prefix or declared(name)):
                    raise ParameterError(f"parameter '{name}': no such parameter of the skill"
                                         f"{did_you_mean(local, node_names)}")
                continue
            if head in sections or closest(head, sections) is not None:
                raise ParameterError(f"parameter '{name}': no such parameter of the skill"
                                     f"{did_you_mean(local, known)}")

    def _declare(self, name: str, default: Any, doc: str, type_doc: str) -> None:
        from rcl_interfaces.msg import ParameterDescriptor

        description = f"{doc} ({type_doc})" if type_doc else doc
        # dynamic typing: a value of the wrong type reaches configure, which names the parameter in its error
        self.node.declare_parameter(name, default, ParameterDescriptor(description=description, dynamic_typing=True))

    def _set(self, name: str, value: Any) -> None:
        from rclpy.parameter import Parameter

        self.node.set_parameters([Parameter(name, value=value)])


# -- the shipped parameter file ---------------------------------------------------------------------------------
def _yaml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    return repr(value)


def _lines() -> Iterator[str]:
    yield "# ROS 2 parameters of the ocular node, every one at its default (generated from ocular_skill/config.py"
    yield "# by `python -m ocular_skill.ros.params --write`; tests/test_ros_params.py keeps them equal)."
    yield "# Pass it with `--ros-args --params-file`; a partial copy is fine. `/**` matches any node name."
    yield "/**:"
    yield "  ros__parameters:"
    for p in NODE_PARAMETERS:
        yield f"    {p.name}: {_yaml_value(p.default)}  # {p.doc}"
    section = None
    for f in config_fields():
        if f.section != section:
            section = f.section
            yield f"    {section}:  # {f.section_doc}"
        comment = f"  # {f.doc}" if f.doc else ""
        yield f"      {f.key}: {_yaml_value(to_ros_value(f.default))}{comment}"


def render_parameter_file() -> str:
    """The text of ``config/ocular_ros.yaml``."""
    return "\n".join(_lines()) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ocular_skill.ros.params", description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"write {PARAMETER_FILE} instead of printing it")
    args = parser.parse_args(argv)
    text = render_parameter_file()
    if args.write:
        PARAMETER_FILE.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
