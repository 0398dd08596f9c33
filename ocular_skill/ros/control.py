"""What a person or another node tells the skill over ROS: the next object's name, forget, list, learning on/off.

========================= ===================== ==============================================================
``<prefix>/label``         ``std_msgs/String``   names the next object learned (blackboard ``pending_label``)
``<prefix>/forget``        ``std_msgs/String``   deletes one object, or every one with ``*``; the outcome is an
                                                 event (``forgotten`` / ``forget_failed``) on ``<prefix>/event``
``<prefix>/list``          ``std_srvs/Trigger``  ``message``: JSON list of ``{"name", "views"}``, sorted by name
``<prefix>/set_learning``  ``std_srvs/SetBool``  sets blackboard ``learning_enabled`` (``trees/ocular_supervised.yaml``
                                                 learns only while it is true)
========================= ===================== ==============================================================

While the skill is not active (a lifecycle node inactive, a plugin not listening) ``label`` and ``forget`` are refused
with a logged warning: the event publisher of a lifecycle node is disabled then, so a forget would delete learned
objects with no outcome the caller could see, and a label would wait unseen for a later learning cycle. ``list``
and ``set_learning`` answer as services do, active or not.
"""

from __future__ import annotations

import json
import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.common import Access
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from ocular_skill.behaviours.base import OcularContext, is_strict
from ocular_skill.ros.publisher import topic
from ocular_skill.ros.stats import Throttle

log = logging.getLogger(__name__)

LEARNING_ENABLED_KEY = "learning_enabled"
"""The blackboard key (under the skill's namespace) ``~/set_learning`` writes."""


def learned_objects(store: Any) -> list[dict[str, Any]]:
    """``[{"name": ..., "views": n}, ...]`` sorted by name."""
    return [{"name": name, "views": len(model.views)} for name, model in store.items()]


class RosControl:
    """Subscriptions and services of :mod:`ocular_skill.ros.control` on a node, acting on ``context``."""

    def __init__(self, context: OcularContext, prefix: str = "~", active: Callable[[], bool] | None = None) -> None:
        self.context = context
        self.prefix = prefix
        self._active = active if active is not None else (lambda: True)
        """Whether the skill is active (``label`` and ``forget`` are refused otherwise); None: always."""
        self.node: Any = None
        self._entities: list[tuple[str, Any]] = []
        self._client: py_trees.blackboard.Client | None = None
        self.dropped: Counter[str] = Counter()
        """Inputs whose callback raised, by topic or service name (``label``, ``forget``, ``list``, ...)."""
        self.throttle = Throttle(context.config.ros.warn_period)

    def attach(self, node: Any) -> None:
        self.node = node
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        p = self.prefix
        self._client = py_trees.blackboard.Client(name=f"ocular_ros_control{self.context.namespace}",
                                                  namespace=self.context.namespace)
        for key in ("pending_label", LEARNING_ENABLED_KEY):
            self._client.register_key(key=key, access=Access.WRITE)
        self._entities = [
            ("subscription", node.create_subscription(String, topic(p, "label"), self._guard("label", self.on_label),
                                                      qos)),
            ("subscription", node.create_subscription(String, topic(p, "forget"),
                                                      self._guard("forget", self.on_forget), qos)),
            ("service", node.create_service(Trigger, topic(p, "list"), self._guard("list", self.on_list))),
            ("service", node.create_service(SetBool, topic(p, "set_learning"),
                                            self._guard("set_learning", self.on_set_learning))),
        ]

    def _guard(self, name: str, callback: Callable[..., Any]) -> Callable[..., Any]:
        """``callback`` with a catch-all: an unexpected exception is counted in :attr:`dropped` and logged
        (throttled) instead of ending the executor's spin, and a service answers ``success=False`` with the
        error; strict mode re-raises it (as :meth:`~ocular_skill.behaviours.base.OcularBehaviour.update`)."""

        def guarded(*args: Any) -> Any:
            try:
                return callback(*args)
            except Exception as exc:
                if is_strict():
                    raise
                self.dropped[name] += 1
                what = f"{type(exc).__name__}: {exc}"
                if self.throttle.ready(name, time.monotonic()):
                    suppressed = self.throttle.suppressed.pop(name, 0)
                    more = f" ({suppressed} more since the last warning)" if suppressed else ""
                    self._logger().warning(f"{topic(self.prefix, name)}: dropped: {what}{more}")
                if len(args) == 2:  # a service: (request, response)
                    response = args[1]
                    response.success, response.message = False, f"internal error: {what}"
                    return response
                return None

        return guarded

    def detach(self) -> None:
        node, self.node = self.node, None
        if node is not None:
            for kind, entity in self._entities:
                (node.destroy_subscription if kind == "subscription" else node.destroy_service)(entity)
        self._entities = []
        if self._client is not None:
            self._client.unregister(clear=False)
            self._client = None

    def _writer(self) -> py_trees.blackboard.Client:
        if self._client is None:  # the callbacks exist only between attach() and detach()
            raise RuntimeError("ros control: not attached (no blackboard client)")
        return self._client

    def _logger(self) -> Any:
        return self.node.get_logger() if self.node is not None else log

    # -- callbacks ---------------------------------------------------------------------------------------------
    def _refused_inactive(self, name: str, request: str) -> bool:
        if self._active():
            return False
        self._logger().warning(f"{topic(self.prefix, name)}: '{request}' refused: the skill is not active (its "
                               "outcome could not be published); send it again once the node is active")
        return True

    def on_label(self, msg: String) -> None:
        name = msg.data.strip()
        if self._refused_inactive("label", name):
            return
        if not name:
            self._logger().warning("label: empty name ignored")
            return
        self._writer().set("pending_label", name, overwrite=True)  # the learning cycle checks and consumes it
        self._logger().info(f"the next object learned will be called '{name}'")

    def on_forget(self, msg: String) -> None:
        request = msg.data.strip()
        if self._refused_inactive("forget", request):
            return  # nothing learned is deleted unseen
        store = self.context.store
        if store is None:
            self.context.emit("forget_failed", request=request, reason="the skill is not set up (no store)")
            return
        names = store.names() if request == "*" else [request]
        forgotten, missing = [], []
        for name in names:
            try:
                store.delete(name)
                forgotten.append(name)
            except KeyError:
                missing.append(name)
            except (OSError, ValueError) as exc:
                self.context.emit("forget_failed", request=name, reason=f"{type(exc).__name__}: {exc}")
        if missing:
            known = ", ".join(store.names()) or "none"
            self.context.emit("forget_failed", request=request, reason=f"no such object (known: {known})")
        if forgotten or request == "*":
            self.context.emit("forgotten", names=forgotten)
            self._logger().info(f"forgot {len(forgotten)} object(s): {', '.join(forgotten) or 'none'}")

    def on_list(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        store = self.context.store
        if store is None:
            response.success, response.message = False, "the skill is not set up (no store)"
            return response
        response.success = True
        response.message = json.dumps(learned_objects(store))
        return response

    def on_set_learning(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self._writer().set(LEARNING_ENABLED_KEY, bool(request.data), overwrite=True)
        response.success = True
        response.message = f"{self.context.namespace}/{LEARNING_ENABLED_KEY} = {bool(request.data)}"
        return response
