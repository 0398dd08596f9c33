"""The standalone ROS 2 node ``ocular``: a managed (lifecycle) node that ticks the skill on live topics.

Transitions (``lifecycle_msgs`` services ``~/change_state``, ``~/get_state``, as Nav2's servers):

- **configure**: the config (ROS parameters over ``config_file``, see :mod:`ocular_skill.ros.params`), the object
  store (``store.directory``, loaded) and the tree file (``tree``); creates the publishers, the control topics and
  services and the 1 Hz ``/diagnostics`` timer. A bad parameter, config or tree file fails the transition with
  the reason logged (naming the parameter) and the node stays unconfigured.
- **activate**: the input subscriptions and the tick timer at ``ros.rate_hz`` on the node's clock (so with
  ``use_sim_time`` a ``/clock`` replay is deterministic). A tick that overruns its period is counted; missed
  periods are skipped by the timer, never queued. When ``/clock`` jumps back (``ocular play --loop --clock``, a
  simulator reset) the timer keeps firing: rcl's jump callback restarts its period, so the first tick on the new
  time base comes one period after the jump, and the skill restarts its run there
  (:mod:`ocular_skill.behaviours.timebase`; ``tests/test_ros_clock_back.py``).
- **deactivate**: stops ticking and unsubscribes; a learning cycle in progress aborts with nothing written (its
  ``learn_aborted`` event is still published, reason "node deactivated").
- **cleanup** / **shutdown**: release the tree, the store and everything created on the node.

A transition not available from the current state (activate while unconfigured, a second configure, ...) is
refused: ``~/change_state`` answers ``success=False``, a ``trigger_*`` call returns ``FAILURE``, the node logs a
warning naming the transition and the state, and stays up in that state (rclpy's own service callback raised
out of the executor's spin and ended the process: ros2/rclpy#1209, fixed by #1319 after Jazzy).

``autostart`` (default true) walks the node to active at start-up, so ``ros2 run ocular_skill ocular_node``
(or the ``ocular_node`` console script) just works. SIGINT ends it cleanly: the tree is stopped (a learning cycle
aborts, the store on disk is as it was after the last commit) and the node destroyed.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from ocular_skill.collector import freeze_setup, thaw
from ocular_skill.ros.node_cli import check_arguments
from ocular_skill.ros.params import ConfigParameters
from ocular_skill.ros.skill import RosSkill, create_ros_subtree
from ocular_skill.store import ObjectStore
from ocular_skill.tree.behaviour_tree import LeanBehaviourTree

NODE_NAME = "ocular"


class OcularNode(LifecycleNode):
    """The managed node (see the module doc). ``autostart`` is read from the parameter unless given."""

    def __init__(self, node_name: str = NODE_NAME, *, autostart: bool | None = None, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = ConfigParameters(self)
        self.params.declare_node_parameters()
        self.skill: RosSkill | None = None
        self.tree: LeanBehaviourTree | None = None
        self._frozen = False  # collector.freeze_setup() after configure, thawed when the tree is released
        self.store: ObjectStore | None = None
        self.config: Any = None
        self._timer: Any = None
        self.error: str | None = None
        """Why the last configure failed (None when it did not)."""
        service = getattr(self, "_service_change_state", None)  # None without the communication interface
        if service is not None:
            self._rclpy_change_state = service.callback
            service.callback = self._on_change_state
        start = autostart if autostart is not None else self._autostart_parameter()
        if start:
            self.start()

    def _autostart_parameter(self) -> bool:
        try:
            return bool(self.params.node_value("autostart"))
        except ValueError as exc:
            self.get_logger().error(str(exc))
            return False

    def start(self) -> bool:
        """configure then activate; False (with the reason logged) when either fails."""
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            return False
        return self.trigger_activate() == TransitionCallbackReturn.SUCCESS

    # -- transition requests -----------------------------------------------------------------------------------
    def _unavailable(self, *, transition_id: int = 0, label: str = "") -> str | None:
        """Why the transition (by ``label`` if given, as rclpy resolves a request, else by id) cannot be taken
        from the current state; None when it can."""
        available = self._state_machine.available_transitions  # (id, label, start id, start, goal id, goal)
        if any(t[1] == label if label else t[0] == transition_id for t in available):
            return None
        state = self._state_machine.current_state[1]
        if label:
            what = f"'{label}'"
        else:
            known = {t[0]: t[1] for t in self._state_machine.transition_graph}
            what = f"{transition_id} ('{known[transition_id]}')" if transition_id in known else f"{transition_id}"
        offered = ", ".join(f"{t[1]} ({t[0]})" for t in available) or "none"
        return f"transition {what} refused: not available from state '{state}' (available: {offered})"

    def _on_change_state(self, request: Any, response: Any) -> Any:
        """``~/change_state``: rclpy's callback for an available transition, else ``success=False``."""
        why = self._unavailable(transition_id=request.transition.id, label=request.transition.label)
        if why is not None:
            self.get_logger().warning(f"~/change_state: {why}")
            response.success = False
            return response
        return self._rclpy_change_state(request, response)

    def _trigger(self, label: str, trigger: Any) -> TransitionCallbackReturn:
        why = self._unavailable(label=label)
        if why is not None:
            self.get_logger().warning(f"trigger_{label}: {why}")
            return TransitionCallbackReturn.FAILURE
        result: TransitionCallbackReturn = trigger()
        return result

    def trigger_configure(self) -> TransitionCallbackReturn:
        return self._trigger("configure", super().trigger_configure)

    def trigger_cleanup(self) -> TransitionCallbackReturn:
        return self._trigger("cleanup", super().trigger_cleanup)

    def trigger_activate(self) -> TransitionCallbackReturn:
        return self._trigger("activate", super().trigger_activate)

    def trigger_deactivate(self) -> TransitionCallbackReturn:
        return self._trigger("deactivate", super().trigger_deactivate)

    def trigger_shutdown(self) -> TransitionCallbackReturn:
        return self._trigger("shutdown", super().trigger_shutdown)

    # -- transitions ------------------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.error = None
        try:
            self.config = self.params.load()  # its topic names checked too, as a runtime set is
            tree_path = self.params.tree_file()
            self.store = ObjectStore(self.config.store.directory)
            self.skill = create_ros_subtree(self.config, self.store, tree=tree_path, prefix="~",
                                            listen_on_setup=False)
            self.tree = LeanBehaviourTree(self.skill)
            self.tree.setup(node=self)  # every behaviour's setup: loads the store, builds the indexes
            self._frozen = freeze_setup()  # no full collection of what setup built inside a tick (collector)
        except Exception as exc:
            self.error = f"configure failed: {exc}"
            if self.context.ok():  # else SIGINT during start-up shut rclpy down: nothing to report
                self.get_logger().error(self.error)
            self._release("node configure failed")
            return TransitionCallbackReturn.FAILURE
        n = len(self.store)
        self.get_logger().info(f"configured: tree {tree_path}, store {self.store.directory} ({n} objects), "
                               f"ticking at {self.config.ros.rate_hz:g} Hz once active")
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # activates the lifecycle publishers first
        skill = self.skill
        if skill is None:  # the lifecycle activates only a configured node
            raise RuntimeError("activate before configure: no skill")
        skill.listen()
        self._timer = self.create_timer(1.0 / self.config.ros.rate_hz, self._tick)
        self.get_logger().info(f"active: listening on {', '.join(skill.source.topics.values())}")
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_ticking("node deactivated")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release("node cleaned up")
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release("node shutting down")
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release("node error: a transition failed")
        return TransitionCallbackReturn.SUCCESS

    # -- ticking ----------------------------------------------------------------------------------------------
    def _tick(self) -> None:
        if self.tree is not None:
            self.tree.tick()

    def _stop_ticking(self, reason: str) -> None:
        """Stop the timer and the tree; ``reason`` is the ``learn_aborted`` reason of a cycle in progress."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if self.skill is not None:
            self.skill.unlisten(reason)  # stops the tree: a learning cycle aborts, nothing half-written

    def _release(self, reason: str) -> None:
        self._stop_ticking(reason)
        if self.tree is not None:
            self.tree.shutdown()  # RosSkill.shutdown releases publishers, services, timers on this node
        elif self.skill is not None:
            self.skill.shutdown()
        if self.skill is not None:
            from ocular_skill.tree.loader import release_tree

            release_tree(self.skill)  # blackboard clients, so a later configure can build the tree again
        self.skill, self.tree, self.store = None, None, None
        if self._frozen:
            self._frozen = False
            thaw()
            gc.collect()  # the released tree is cyclic garbage: freed now, not at some later full collection

    def close(self) -> None:
        """Stop and release everything, then destroy the node (SIGINT and tests)."""
        self._release("node shutting down")
        self.destroy_node()


class _Interrupts:
    """SIGINT while the node runs: a KeyboardInterrupt the first time (the clean shutdown of :func:`main`), ignored
    from then on. Two in quick succession (``kill -INT -- -PGID`` on ``timeout ... ocular_node``: timeout forwards
    its own) raised a second KeyboardInterrupt inside the shutdown: a traceback and exit 130 or death by the signal.
    A shutdown takes well under a second and every store write is atomic, so a forced exit would save little;
    SIGTERM (rclpy's handler) and SIGKILL still end a hung one.

    Installed before ``rclpy.init``: rclpy's own SIGINT handler (it shuts the context down, waking the executor)
    chains to this one. Not installed when SIGINT is ignored at start (a background job of a script): rclpy's
    handler alone then ends the spin (ExternalShutdownException), and no KeyboardInterrupt is ever raised."""

    def __init__(self) -> None:
        self.stopping = False
        self._told = False
        self.installed = signal.getsignal(signal.SIGINT) is signal.default_int_handler
        if self.installed:
            signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum: int, frame: Any) -> None:
        if not self.stopping:
            self.stopping = True
            raise KeyboardInterrupt
        if not self._told:  # os.write: safe wherever the handler interrupts the main thread (a print may not be)
            self._told = True
            os.write(2, b"ocular_node: SIGINT during the shutdown ignored (shutting down cleanly)\n")

    def stop(self) -> None:
        """The shutdown has begun (whatever began it, SIGTERM too): ignore SIGINT from now on."""
        self.stopping = True

    def ignore(self) -> None:
        """After rclpy's shutdown, for the rest of the process: a Python handler is reset to the default one while
        the interpreter finalises, ``SIG_IGN`` is kept."""
        if self.installed:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def main(argv: list[str] | None = None) -> int:
    """``ocular_node [--ros-args ...]``: run the node until SIGINT (``-h``/``--help``, an argument outside
    ``--ros-args``: the usage or an error, exit 0 or 2, ROS not started: :mod:`ocular_skill.ros.node_cli`). The
    process's entry point: once the node ran, SIGINT stays ignored after it returns (:class:`_Interrupts`)."""
    args = list(sys.argv if argv is None else argv)
    code = check_arguments(args)
    if code is not None:
        return code
    interrupts = _Interrupts()
    rclpy.init(args=args)
    node: OcularNode | None = None
    executor: SingleThreadedExecutor | None = None
    # one thread: each pass of rclpy's executor runs the due timers (the tick) before the subscriptions, so a flood
    # of messages cannot delay the tick by more than one message per topic, and DDS keeps ros.qos_depth messages
    # per topic while a tick runs (the intake is cheap: see RosFrameSource). rclpy's MultiThreadedExecutor(2)
    # starved the tick to 0-20 Hz under a 300 Hz flood: its spinning thread re-submitted the subscriptions of the
    # busy callback group to the thread pool (up to ~1000 tasks queued ahead of the tick's), and the three Python
    # threads' contention for the GIL stretched each tick 3-10 times (issue 8).
    # One try from the node's start to the spin's end: a SIGINT as soon as the node says it is active (before the
    # executor exists) is the same clean shutdown as one while spinning.
    try:
        node = OcularNode()  # autostart configures and activates here, before spinning
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # SIGINT (or SIGTERM) during start-up or while spinning: the clean shutdown below, exit 0
    except Exception:
        if rclpy.ok():  # else SIGINT / SIGTERM shut the context down under a transition or the executor's wait
            raise
    finally:
        interrupts.stop()  # a further SIGINT cannot interrupt the release below
        if node is not None:
            node.close()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
        interrupts.ignore()
    return 0


if __name__ == "__main__":
    sys.exit(main())
