"""Message classes by type name, for either ``rosbags``' typestore or rclpy's generated Python packages.

The builders of this package take a :data:`~ocular_skill.messages.names.MessageFactory` and pass every field
of a message explicitly (``rosbags`` classes have no defaults), with values both class families accept: numpy
arrays for arrays, Python ``int``/``float``/``str``/``bool`` for scalars.
"""

from __future__ import annotations

import importlib
from typing import Any

from ocular_skill.messages.names import MessageFactory
from ocular_skill.messages.stamps import split_ns


def split_type_name(name: str) -> tuple[str, str, str]:
    """``sensor_msgs/msg/Image`` (or ``sensor_msgs/Image``) -> (``sensor_msgs``, ``msg``, ``Image``)."""
    parts = name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type name must be 'package/msg/Name', got {name!r}")
    return parts[0], parts[1], parts[2]


def python_message_class(name: str) -> Any:
    """The rclpy (rosidl-generated) class of ``package/msg/Name``, imported from the ``package.msg`` module.

    Raises ``LookupError`` naming the type when its package is not installed (e.g. ``tf2_msgs`` has no wheel)."""
    package, kind, type_name = split_type_name(name)
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError as exc:
        raise LookupError(f"message type {name}: Python package '{package}' is not installed ({exc})") from None
    cls = getattr(module, type_name, None)
    if cls is None:
        raise LookupError(f"message type {name}: '{package}.{kind}' has no '{type_name}'")
    return cls


def header(factory: MessageFactory, stamp_ns: int, frame_id: str) -> Any:
    """A ``std_msgs/Header``."""
    sec, nanosec = split_ns(stamp_ns)
    return factory("std_msgs/msg/Header")(
        stamp=factory("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec), frame_id=frame_id
    )
