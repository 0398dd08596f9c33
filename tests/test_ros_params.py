"""ROS parameters generated from the config dataclasses: the shipped file, names, checks (no DDS traffic)."""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import pytest
import yaml

from ocular_skill.config import OcularConfig
from ocular_skill.ros.params import (
    NODE_PARAMETERS,
    PARAMETER_FILE,
    ParameterError,
    config_fields,
    config_from_values,
    render_parameter_file,
)


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_shipped_parameter_file_is_the_generated_one():
    """config/ocular_ros.yaml == render_parameter_file() (regenerate: python -m ocular_skill.ros.params --write)."""
    assert PARAMETER_FILE.read_text() == render_parameter_file()


def test_parameter_file_names_every_config_leaf_with_its_default():
    params = _flatten(yaml.safe_load(PARAMETER_FILE.read_text())["/**"]["ros__parameters"])
    cfg = OcularConfig()
    expected = {}
    for section in dataclasses.fields(cfg):
        for f in dataclasses.fields(getattr(cfg, section.name)):
            value = getattr(getattr(cfg, section.name), f.name)
            expected[f"{section.name}.{f.name}"] = list(value) if isinstance(value, tuple) else value
    expected.update({p.name: p.default for p in NODE_PARAMETERS})
    assert params == expected
    for name, value in params.items():  # floats stay floats in the file, so rcl types them as doubles
        assert type(value) is type(expected[name]), name
    assert config_from_values({k: v for k, v in params.items() if "." in k}) == cfg


def test_every_parameter_has_a_description():
    missing = [f.name for f in config_fields() if not f.doc]
    assert not missing, f"config fields without an inline comment: {missing}"


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"vote.window": "thirty"}, "parameter 'vote.window': expected an integer, got 'thirty'"),
        ({"vote.window": 0}, "vote.window must be >= 1"),
        ({"roi.half_size": [0.1, 0.1]}, "parameter 'roi.half_size': expected 3 values"),
        ({"shape.descriptor": "shot"}, "parameter 'shape.descriptor': expected one of 'pfh', 'fpfh'"),
        ({"ros.rate_hz": -1.0}, "ros.rate_hz must be a finite number in (0, 1000]"),
        ({"ros.rate_hz": 1e9}, "ros.rate_hz must be a finite number in (0, 1000]"),
        ({"ros.qos_depth": 0}, "ros.qos_depth must be a finite number in [1, 1000]"),
        ({"ros.qos_depth": 10**6}, "ros.qos_depth must be a finite number in [1, 1000]"),
        ({"ros.stall_timeout": 0.0}, "ros.stall_timeout must be a finite number > 0"),
        ({"ros.color_topic": " "}, "ros.color_topic must name a topic"),
        ({"learning.viewz": 3}, "unknown parameter 'learning.viewz'"),
        ({"gesture.learn_enter": True}, "parameter 'gesture.learn_enter': expected a number, got True"),
    ],
)
def test_bad_values_name_the_parameter(values, message):
    with pytest.raises(ParameterError) as err:
        config_from_values(values)
    assert message in str(err.value)


def test_values_are_coerced_as_in_yaml():
    cfg = config_from_values({"roi.half_size": [1, 1, 1], "learning.views": 2.0, "ros.qos_depth": 3})
    assert cfg.roi.half_size == (1.0, 1.0, 1.0) and isinstance(cfg.roi.half_size[0], float)
    assert cfg.learning.views == 2 and isinstance(cfg.learning.views, int)
    assert cfg.ros.qos_depth == 3 and cfg.vote == OcularConfig().vote


def test_ros_topic_defaults_are_the_bag_readers():
    """The node listens where replay reads: the same default topic names."""
    from ocular_skill.bag.reader import BagTopics

    t, r = BagTopics(), OcularConfig().ros
    assert (r.color_topic, r.depth_topic, r.camera_info_topic, r.skeleton_topic) == (
        t.color, t.depth, t.camera_info, t.skeleton)


def test_shipped_fastdds_profile_gives_shared_memory_room_for_a_colour_frame():
    """config/fastdds_shm.xml: the default participant uses a shared-memory segment that holds several 640x480
    rgb8 images (the Fast DDS default of ~0.5 MB holds none) and keeps UDPv4 for other machines."""
    import xml.etree.ElementTree as ET

    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(PARAMETER_FILE.parent / "fastdds_shm.xml").getroot()
    descriptors = root.iterfind(".//f:transport_descriptor", ns)
    transports = {t.findtext("f:transport_id", namespaces=ns): t for t in descriptors}
    kinds = {tid: t.findtext("f:type", namespaces=ns) for tid, t in transports.items()}
    assert sorted(kinds.values()) == ["SHM", "UDPv4"]
    shm = next(t for t in transports.values() if t.findtext("f:type", namespaces=ns) == "SHM")
    assert int(shm.findtext("f:segment_size", namespaces=ns)) >= 4 * 640 * 480 * 3
    (participant,) = root.iterfind(".//f:participant", ns)
    assert participant.get("is_default_profile") == "true"
    used = [e.text for e in participant.iterfind(".//f:userTransports/f:transport_id", ns)]
    assert sorted(used) == sorted(transports)


@pytest.mark.ros
def test_readme_running_on_a_robot_names_every_parameter_topic_and_service():
    from ocular_skill.ros.control import RosControl
    from ocular_skill.ros.publisher import RosResultPublisher

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    section = readme.split("## Running on a robot", 1)[1].split("\n## ", 1)[0]
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \| (.*) \|$", section, re.M)}
    for f in config_fields():
        assert f"`{f.key}`" in rows.get(f.section, ""), (
            f"README 'Running on a robot': add `{f.key}` to the row of `{f.section}` in its parameter table")
    for p in NODE_PARAMETERS:
        assert f"`{p.name}`" in section, p.name
    outputs = ("object", "result", "event", "markers", "object_position", "debug_image")
    inputs = ("label", "forget", "list", "set_learning")
    for name in (*outputs, *inputs):
        assert f"`~/{name}`" in section, name
    for cls, names in ((RosResultPublisher, outputs), (RosControl, inputs)):  # and they are what the code creates
        src = inspect.getsource(cls.attach)
        for name in names:
            assert f'"{name}"' in src, (cls.__name__, name)


class _Node:
    """What ConfigParameters._refuse_unknown_overrides reads of an rclpy node: its overrides and declared names."""

    def __init__(self, overrides: dict, declared: tuple = ("use_sim_time", "start_type_description_service")):
        self._parameter_overrides, self.declared = overrides, declared

    def has_parameter(self, name: str) -> bool:
        return name in self.declared


@pytest.mark.parametrize(("prefix", "name", "hint"), [
    ("", "tree_file", "did you mean 'tree'?"), ("", "config", "did you mean 'config_file'?"),
    ("", "autostrat", "did you mean 'autostart'?"), ("", "use_sim_tme", "did you mean 'use_sim_time'?"),
    ("", "robot_model", ""), ("ocular.", "ocular.tree_file", "did you mean 'tree'?"),
])
def test_an_undotted_unknown_node_parameter_is_refused(prefix, name, hint):
    from ocular_skill.ros.params import ConfigParameters

    with pytest.raises(ParameterError) as err:
        ConfigParameters(_Node({name: "x"}), prefix)._refuse_unknown_overrides()
    assert str(err.value).startswith(f"parameter '{name}': no such parameter of the skill") and hint in str(err.value)


@pytest.mark.parametrize(("prefix", "names"), [
    ("", ["tree", "config_file", "autostart", "use_sim_time", "start_type_description_service", "learning.views",
          "qos_overrides./parameter_events.publisher.depth", "camera.fps"]),
    ("ocular.", ["ocular.tree", "ocular.learning.views", "robot_model", "tree_file", "ocular.robot_model"]),
])
def test_the_node_and_rclpy_parameters_and_a_host_s_own_pass(prefix, names):
    from ocular_skill.ros.params import ConfigParameters

    ConfigParameters(_Node(dict.fromkeys(names, 1)), prefix)._refuse_unknown_overrides()
