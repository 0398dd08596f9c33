"""Topic-name options for subcommands that read bags (``ocular replay``): one per topic, defaults of
:class:`~ocular_skill.messages.names.TopicNames`. Not a subcommand (``cli/__init__.py`` does not list it)."""

from __future__ import annotations

import argparse
from dataclasses import fields, replace

from ocular_skill.cli import UserError
from ocular_skill.messages.names import DEFAULT_TOPICS, TopicNames

_WHAT = {
    "color": "colour sensor_msgs/Image (rgb8/bgr8/rgba8/bgra8)",
    "depth": "depth sensor_msgs/Image registered to colour (16UC1 mm / 32FC1 m)",
    "camera_info": "sensor_msgs/CameraInfo of the colour camera",
    "skeleton": "visualization_msgs/MarkerArray (Azure Kinect) or tf2_msgs/TFMessage skeleton",
    "tf": "TF (joint frames when the skeleton topic is absent)",
    "tf_static": "static TF",
    "truth": "std_msgs/String ground-truth JSON",
}


def add_topic_options(p: argparse.ArgumentParser) -> None:
    """``--color-topic``, ``--depth-topic``, ... (``--<field>-topic`` for every :class:`TopicNames` field)."""
    group = p.add_argument_group("topics")
    for f in fields(TopicNames):
        flag = f"--{f.name.replace('_', '-')}-topic"
        group.add_argument(flag, dest=f"{f.name}_topic", default=getattr(DEFAULT_TOPICS, f.name), metavar="TOPIC",
                           help=f"{_WHAT[f.name]} (default: %(default)s)")


def topics_from_args(args: argparse.Namespace) -> TopicNames:
    """The :class:`TopicNames` the options give; a name that is not a ROS topic name is a :class:`UserError`."""
    values = {f.name: getattr(args, f"{f.name}_topic") for f in fields(TopicNames)}
    for name, topic in values.items():
        if not topic.startswith("/") or any(c.isspace() for c in topic):
            raise UserError(f"--{name.replace('_', '-')}-topic must be an absolute topic name like /camera/x, "
                            f"got {topic!r}")
    return replace(DEFAULT_TOPICS, **values)
