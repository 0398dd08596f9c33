"""Plugin mode: the skill inside a robot's own tree process, on the host's node.

py_trees_ros hands the tree's node to every behaviour as ``setup(node=...)``. :func:`create_ros_subtree` returns
the skill wrapped in a :class:`RosSkill` decorator which, in that ``setup``, attaches the frame source
(subscriptions), the result publisher, the control topics and services and a 1 Hz ``/diagnostics`` timer to the
host node, and binds the skill's clock to the node's clock::

    skill = create_ros_subtree(config=load_config("my.yaml"))           # topics under ~/ocular/...
    root = py_trees.composites.Selector("Robot", memory=False, children=[battery_low, skill])
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(node=host_node)                                          # what py_trees_ros' BehaviourTree does
    host_node.create_timer(1 / 30, tree.tick)

The standalone node (:mod:`ocular_skill.ros.node`) is this same decorator over the same subtree in a node of its
own, with ``prefix="~"`` and the subscriptions switched by its lifecycle instead of at setup.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from ocular_skill.behaviours.base import OcularBehaviour, OcularContext, is_strict
from ocular_skill.behaviours.learning import stop_with_reason
from ocular_skill.config import OcularConfig
from ocular_skill.perception.learning import LearningProgress
from ocular_skill.ros import outgoing
from ocular_skill.ros.clock import RosClock
from ocular_skill.ros.control import RosControl, learned_objects
from ocular_skill.ros.publisher import RosResultPublisher
from ocular_skill.ros.source import RosFrameSource
from ocular_skill.ros.stats import Throttle, TickStats
from ocular_skill.tree.decorators import LeanDecorator

DIAGNOSTICS_PERIOD = 1.0
"""Seconds between ``/diagnostics`` messages (wall time, so a paused ``/clock`` still reports)."""


class RosSkill(LeanDecorator):
    """The skill's subtree on a ROS node: ticks its child and wires it to topics (see the module doc).

    Status is the child's. ``listen_on_setup`` (plugin mode) subscribes in ``setup``; the lifecycle node passes
    False and calls :meth:`listen` / :meth:`unlisten` on activate / deactivate. ``shutdown()`` releases
    everything it created on the node. Tick timing (wall time around the child's tick) is counted here, so the
    diagnostics are the same in both modes; ``config.ros.rate_hz`` is the period an overrun is measured against.
    """

    def __init__(self, child: py_trees.behaviour.Behaviour, context: OcularContext, *, prefix: str = "~/ocular",
                 name: str = "OcularRos", listen_on_setup: bool = True, diagnostics: bool = True) -> None:
        super().__init__(name=name, child=child)
        if not isinstance(context.clock, RosClock):
            raise TypeError("RosSkill: the context's clock must be an ocular_skill.ros.clock.RosClock")
        if not isinstance(context.source, RosFrameSource):
            raise TypeError("RosSkill: the context's source must be an ocular_skill.ros.source.RosFrameSource")
        self.context = context
        self.source: RosFrameSource = context.source
        self.clock: RosClock = context.clock
        self.prefix = prefix
        self.listen_on_setup = listen_on_setup
        self.diagnostics = diagnostics
        self.publisher = RosResultPublisher(context.namespace, prefix)
        self.control = RosControl(context, prefix, active=lambda: self.state == "active")
        self.ticks = TickStats(context.config.ros.rate_hz)
        self.node: Any = None
        self.state = "unconfigured"
        self._diag_pub: Any = None
        self._diag_timer: Any = None
        self._tick_start: float | None = None
        self._wall_throttle = Throttle(context.config.ros.warn_period)
        """Warnings of this decorator (outputs, diagnostics), keyed on wall time; the source's own is on node time."""
        self._user_publish = context.publish
        self._user_hook = context.event_hook
        self._counted: dict[py_trees.behaviour.Behaviour, tuple[int, int]] = {}
        """Each ocular behaviour's (failures, exceptions) at the previous ``<node>: tree`` status."""
        self._counted_ticks = 0
        """``self.ticks.ticks`` then."""

    # -- setup / shutdown ---------------------------------------------------------------------------------------
    def setup(self, **kwargs: Any) -> None:
        node = kwargs.get("node")
        if node is None:
            raise KeyError(f"{self.name}: setup() needs node=<rclpy Node> (py_trees_ros passes its node; "
                           "call tree.setup(node=my_node))")
        if self.node is not None and self.node is not node:
            raise RuntimeError(f"{self.name}: already set up on node '{self.node.get_name()}'")
        if self.node is None:
            self.attach(node)
        if self.listen_on_setup:
            self.listen()

    def attach(self, node: Any) -> None:
        """Publishers, control inputs, diagnostics and the clock on ``node`` (no subscriptions yet)."""
        self.node = node
        self.clock.bind(node)
        self.source.attach(node)
        self.publisher.attach(node)
        self.publisher.exact_ns = self.source.stamp_ns_of
        self.control.attach(node)
        self.context.publish = self._publish
        self.context.event_hook = self._on_event
        if self.diagnostics:
            self._diag_pub = node.create_publisher(
                outgoing.DiagnosticArray, "/diagnostics", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
            self._diag_timer = node.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.state = "inactive"

    def listen(self) -> None:
        """Subscribe to the input topics; the skill is active from now."""
        self.source.listen()
        self.ticks = TickStats(self.context.config.ros.rate_hz)
        self.state = "active"

    def unlisten(self, reason: str | None = None) -> None:
        """Stop the tree (a learning cycle aborts, nothing is written, its ``learn_aborted`` reason ``reason`` if
        given) and unsubscribe."""
        if reason is None:
            self.stop(Status.INVALID)  # LearningCycle.terminate(INVALID) aborts a cycle in progress
        else:
            stop_with_reason(self, reason)
        self.source.unlisten()
        if self.node is not None:
            self.state = "inactive"

    def shutdown(self) -> None:
        """Release everything created on the node (py_trees calls this from ``BehaviourTree.shutdown``)."""
        self.unlisten("the tree was shut down")
        node, self.node = self.node, None
        if node is not None:
            if self._diag_timer is not None:
                node.destroy_timer(self._diag_timer)
            if self._diag_pub is not None:
                node.destroy_publisher(self._diag_pub)
        self._diag_timer = self._diag_pub = None
        self.control.detach()
        self.publisher.detach()
        self.source.detach()
        self.context.publish, self.context.event_hook = self._user_publish, self._user_hook
        self.state = "unconfigured"

    # -- hooks into the skill -----------------------------------------------------------------------------------
    def _publish(self, decision: Any) -> None:
        self.publisher.publish_decision(decision)
        if self._user_publish is not None:
            self._user_publish(decision)

    def _on_event(self, t: float, kind: str, data: dict[str, Any]) -> None:
        self.publisher.publish_event(t, kind, data)
        if self._user_hook is not None:
            self._user_hook(t, kind, data)

    # -- tick -----------------------------------------------------------------------------------------------------
    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        self._tick_start = time.monotonic()
        yield from super().tick()

    def _tick_once(self) -> None:
        self._tick_start = time.monotonic()
        super()._tick_once()

    def update(self) -> Status:
        """Publish the tick's outputs and record its timing. Recorded here, not after ``yield from`` in
        :meth:`tick`: a host's composite stops iterating this generator once it yields a deciding status, and
        ``Decorator.tick`` always runs ``update()`` before that."""
        try:
            self._publish_outputs()
        finally:
            start = self._tick_start if self._tick_start is not None else time.monotonic()
            self._tick_start = None
            self.ticks.record(start, time.monotonic() - start)
        return self.decorated.status

    def _publish_outputs(self) -> None:
        self.publisher.frame_id = self.source.frame_id
        try:
            self.publisher.after_tick()
        except Exception as exc:  # a drawing or publishing bug must not stop the skill (strict mode: it does)
            if self.node is not None and not self.node.context.ok():
                return  # shutting down: SIGINT shut the context down while this tick ran (its publishers are gone)
            if is_strict():
                raise
            self.feedback_message = f"outputs not published: {type(exc).__name__}: {exc}"
            if self._wall_throttle.ready(("outputs", type(exc).__name__), time.monotonic()):
                self.node.get_logger().warning(f"{self.name}: {self.feedback_message}")

    # -- diagnostics ----------------------------------------------------------------------------------------------
    def diagnostic_statuses(self) -> list[Any]:
        """The ``/diagnostics`` statuses now: tick, one per input topic, the skill, the tree."""
        node_name = self.node.get_name() if self.node is not None else "ocular"
        now = self.clock.now() if self.clock.bound else 0.0
        if self.state == "active":
            self.source.check_stalls(now)
        statuses = [outgoing.tick_status(node_name, self.ticks.report(time.monotonic()), self.state,
                                         self.source.frames, self.source.superseded)]
        for kind, report in self.source.reports(now).items():
            statuses.append(outgoing.topic_status(node_name, kind, report, self.state))
        store = self.context.store
        objects = [(o["name"], o["views"]) for o in learned_objects(store)] if store is not None else []
        learning = None
        progress = self.publisher.read("learning")
        if isinstance(progress, LearningProgress) and progress.state == "capturing":
            learning = f"learning '{progress.name}' {progress.captured}/{progress.total}"
        statuses.append(outgoing.skill_status(node_name, objects, self.publisher.last_answer, learning,
                                              calibration_state(self.context.background)))
        statuses.append(self.tree_status(node_name))
        return statuses

    def tree_status(self, node_name: str) -> outgoing.DiagnosticStatus:
        """``<node>: tree`` (:func:`~ocular_skill.ros.outgoing.tree_status`): this decorator and every behaviour
        under it as the last tick left them, the failures and exceptions counted since the previous call. Read
        from the behaviours' own state here, at 1 Hz: the tick's only part is the counting in
        ``OcularBehaviour.update``."""
        ticks = self.ticks.ticks - self._counted_ticks
        if ticks < 0:  # listen() restarted the tick count
            ticks = self.ticks.ticks
        self._counted_ticks = self.ticks.ticks
        nodes = list(walk(self))
        index = {id(node): i for i, node in enumerate(nodes)}
        rows: list[outgoing.BehaviourReport] = []
        counted: dict[py_trees.behaviour.Behaviour, tuple[int, int]] = {}
        for node in nodes:
            if isinstance(node, OcularBehaviour):  # it counts its failures (py_trees' own nodes do not)
                before = self._counted.get(node, (0, 0))
                counted[node] = (node.failures, node.exceptions)
                rows.append(outgoing.BehaviourReport(
                    node.name, node.status.name, node.feedback_message, node.failures - before[0],
                    node.exceptions - before[1], node.last_exception, node.last_failure))
            else:
                rows.append(outgoing.BehaviourReport(node.name, node.status.name, str(node.feedback_message)))
        self._counted = counted
        tip = self.tip()
        hidden = [index[id(t)] for t in hidden_failures(nodes)]
        return outgoing.tree_status(node_name, rows, ticks, self.state, index.get(id(tip)), hidden)

    def publish_diagnostics(self) -> None:
        if self._diag_pub is None:
            return
        header = Header()
        header.stamp = self.node.get_clock().now().to_msg()
        msg = outgoing.diagnostic_array(header, self.diagnostic_statuses())  # a bug here is not hidden
        try:
            self._diag_pub.publish(msg)
        except Exception as exc:
            if not self.node.context.ok():
                return  # shutting down: the publisher's context is gone
            if is_strict():
                raise
            self.feedback_message = f"diagnostics not published: {type(exc).__name__}: {exc}"
            if self._wall_throttle.ready(("diagnostics", type(exc).__name__), time.monotonic()):
                self.node.get_logger().warning(f"{self.name}: {self.feedback_message}")


def walk(root: py_trees.behaviour.Behaviour) -> Iterator[py_trees.behaviour.Behaviour]:
    """``root`` and its descendants in tree order, each parent before its children (py_trees' ``iterate()``
    gives the children first; a status reads top-down, as the tree is drawn)."""
    yield root
    for child in root.children:
        yield from walk(child)


def hidden_failures(nodes: list[py_trees.behaviour.Behaviour]) -> Iterator[py_trees.behaviour.Behaviour]:
    """Where a decorator turned its child's FAILURE into another status (perception under ``FailureIsSuccess``),
    the child's tip: the failure the root's status does not show."""
    for node in nodes:
        if (isinstance(node, py_trees.decorators.Decorator) and node.decorated.status == Status.FAILURE
                and node.status != Status.FAILURE):
            tip = node.decorated.tip()
            if tip is not None:
                yield tip


def calibration_state(background: list[Any]) -> str:
    """The store calibration's state (``StoreIndex.calibration_state``) of the skill's background work."""
    return "; ".join(w.calibration_state() for w in background if hasattr(w, "calibration_state"))


def create_ros_subtree(
    config: OcularConfig | None = None,
    store: Any = None,
    *,
    tree: str | Path | None = None,
    namespace: str = "/ocular",
    prefix: str = "~/ocular",
    listen_on_setup: bool = True,
    diagnostics: bool = True,
    publish: Any = None,
    skeleton_source: str | None = None,
) -> RosSkill:
    """The skill for a host node: the default subtree (or the YAML ``tree`` file) in a :class:`RosSkill`.

    Set it up with the host tree: ``tree.setup(node=host_node)``. ``publish`` is also called with each answer
    (besides ``<prefix>/object``); ``store`` defaults to ``config.store.directory``; ``skeleton_source`` to
    ``config.skeleton.source`` (the tree's intake chooses by the config: pass one only to match a tree's own)."""
    from ocular_skill.tree.loader import load_tree
    from ocular_skill.tree.subtree import build_subtree

    config = config if config is not None else OcularConfig()
    context = OcularContext(config=config, clock=RosClock(), store=store,
                            source=RosFrameSource(config, skeleton_source=skeleton_source), publish=publish,
                            namespace=namespace)
    root = load_tree(tree, context) if tree is not None else build_subtree(context)
    skill = RosSkill(root, context, prefix=prefix, listen_on_setup=listen_on_setup, diagnostics=diagnostics)
    skill.ocular_context = context  # type: ignore[attr-defined]
    return skill
