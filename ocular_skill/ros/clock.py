"""The skill's clock in a ROS node: the node's clock (ROS time, so ``use_sim_time`` with ``/clock`` works)."""

from __future__ import annotations

from typing import Any


def node_seconds(node: Any) -> float:
    """``node``'s clock (ROS time) in seconds; 0.0 without a node (a source or publisher not attached yet)."""
    return node.get_clock().now().nanoseconds * 1e-9 if node is not None else 0.0


class RosClock:
    """:class:`~ocular_skill.clock.Clock` over an rclpy node's clock, bound when the skill is set up with the node.

    Reading it before :meth:`bind` raises: a skill must not tick on some other time base by accident."""

    def __init__(self) -> None:
        self._clock: Any = None

    def bind(self, node: Any) -> None:
        self._clock = node.get_clock()

    @property
    def bound(self) -> bool:
        return self._clock is not None

    def now(self) -> float:
        if self._clock is None:
            raise RuntimeError("RosClock is not bound to a node yet: set the tree up with setup(node=...) first")
        return self._clock.now().nanoseconds * 1e-9
