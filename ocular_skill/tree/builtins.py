"""The built-in node types: py_trees composites, decorators and a few safe behaviours, always available.

They wrap py_trees classes so a tree file sets only plain-data params (no callables, no import paths):
composites (``Sequence``, ``Selector``, ``Parallel``), decorators (``Retry``, ``Repeat``, ``OneShot``, the
status converters, ``EternalGuard`` on a :class:`~ocular_skill.tree.conditions.Condition`,
``StatusToBlackboard``) and leaves (``Success``, ``Failure``, ``Running``, ``TickCounter`` and the blackboard
checks and writes), and the clock-aware :class:`Timeout` (decorator) and :class:`Timer` (leaf): py_trees' own
read ``time.monotonic()`` / ``time.time()``, which a replayed session cannot control, so these read the
context's clock (``OcularContext.clock``) and a replay driving a :class:`~ocular_skill.clock.ManualClock` gets
the same statuses at the same stamps every run. :data:`BUILTINS` is the table :mod:`ocular_skill.tree.registry`
serves them from.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Literal

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import OneShotPolicy, ParallelPolicy, Status

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.clock import CLOCK_BACK_TOLERANCE, Clock
from ocular_skill.tree.composites import Selector, Sequence
from ocular_skill.tree.conditions import BlackboardKey, Condition, Operator, comparison, refuse_nan
from ocular_skill.tree.decorators import DECORATORS
from ocular_skill.tree.nodetype import COMPOSITE, DECORATOR, LEAF, Kind, NodeType, RegistryError, factory_node_type
from ocular_skill.tree.params import REQUIRED, Param
from ocular_skill.vocabulary import did_you_mean

BUILTINS: dict[str, NodeType] = {}
"""The built-in node types by name (filled when this module is imported)."""


def _builtin(name: str, kind: Kind, params: Mapping[str, Param] | None = None, doc: str = "") -> Callable:
    def decorate(factory: Callable[..., Behaviour]) -> Callable[..., Behaviour]:
        if name in BUILTINS:
            raise RegistryError(f"built-in node type '{name}' is defined twice")
        BUILTINS[name] = factory_node_type(name, factory, params, kind, None, doc, None, origin=f"built-in {name}")
        return factory

    return decorate


_MEMORY = Param(bool, REQUIRED, "true: resume at the child that was RUNNING; false: restart at the first child")


@_builtin("Sequence", COMPOSITE, {"memory": _MEMORY}, "tick children in order until one does not succeed")
def _sequence(name: str, context: OcularContext, children: list[Behaviour], memory: bool) -> Behaviour:
    return Sequence(name=name, memory=memory, children=children)


@_builtin("Selector", COMPOSITE, {"memory": _MEMORY}, "tick children in order until one does not fail")
def _selector(name: str, context: OcularContext, children: list[Behaviour], memory: bool) -> Behaviour:
    return Selector(name=name, memory=memory, children=children)


ParallelPolicyName = Literal["success_on_all", "success_on_one", "success_on_selected"]


@_builtin(
    "Parallel",
    COMPOSITE,
    {
        "policy": Param(ParallelPolicyName, "success_on_all", "when the parallel succeeds"),
        "synchronise": Param(
            bool | None, None, "skip children that already succeeded (default true; not for success_on_one)"
        ),
        "selected": Param(list[str], (), "names of the children that must succeed (success_on_selected only)"),
    },
    "tick all children every tick",
)
def _parallel(
    name: str,
    context: OcularContext,
    children: list[Behaviour],
    policy: str,
    synchronise: bool | None,
    selected: list[str],
) -> Behaviour:
    if policy != "success_on_selected" and selected:
        raise ValueError(f"Parallel: 'selected' only applies to policy success_on_selected, not {policy}")
    if policy == "success_on_one":
        if synchronise:
            raise ValueError("Parallel: 'synchronise' does not apply to policy success_on_one")
        chosen: ParallelPolicy.Base = ParallelPolicy.SuccessOnOne()
    elif policy == "success_on_all":
        chosen = ParallelPolicy.SuccessOnAll(synchronise=True if synchronise is None else synchronise)
    else:
        if not selected:
            raise ValueError("Parallel: policy success_on_selected needs 'selected': a list of child names")
        by_name: dict[str, list[Behaviour]] = {}
        for child in children:
            by_name.setdefault(child.name, []).append(child)
        picked = []
        for child_name in selected:
            matches = by_name.get(child_name, [])
            if not matches:
                hint = did_you_mean(child_name, by_name)
                raise ValueError(
                    f"Parallel: selected child '{child_name}' is not a child{hint}; children: {', '.join(by_name)}"
                )
            if len(matches) > 1:
                raise ValueError(f"Parallel: selected child name '{child_name}' is ambiguous (several children)")
            picked.append(matches[0])
        chosen = ParallelPolicy.SuccessOnSelected(
            children=picked, synchronise=True if synchronise is None else synchronise
        )
    return py_trees.composites.Parallel(name=name, policy=chosen, children=children)


def _positive(what: str, value: int) -> int:
    if value < 1:
        raise ValueError(f"{what} must be at least 1, got {value}")
    return value


@_builtin("Retry", DECORATOR, {"num_failures": Param(int, REQUIRED, "failures allowed before failing")},
          "re-run a failing child up to num_failures times")
def _retry(name: str, context: OcularContext, child: Behaviour, num_failures: int) -> Behaviour:
    return py_trees.decorators.Retry(name=name, child=child, num_failures=_positive("Retry.num_failures", num_failures))


@_builtin("Repeat", DECORATOR, {"num_success": Param(int, REQUIRED, "successes needed before succeeding")},
          "re-run a succeeding child until it succeeded num_success times")
def _repeat(name: str, context: OcularContext, child: Behaviour, num_success: int) -> Behaviour:
    return py_trees.decorators.Repeat(name=name, child=child, num_success=_positive("Repeat.num_success", num_success))


@_builtin(
    "OneShot",
    DECORATOR,
    {"policy": Param(Literal["on_completion", "on_successful_completion"], "on_successful_completion",
                     "on_completion: once, whatever the result; on_successful_completion: until it succeeds")},
    "run the child to completion once, then keep reporting that result",
)
def _oneshot(name: str, context: OcularContext, child: Behaviour, policy: str) -> Behaviour:
    chosen = OneShotPolicy.ON_COMPLETION if policy == "on_completion" else OneShotPolicy.ON_SUCCESSFUL_COMPLETION
    return py_trees.decorators.OneShot(name=name, child=child, policy=chosen)


def _plain_decorator(name: str, cls: type[py_trees.decorators.Decorator], doc: str) -> None:
    def factory(name: str, context: OcularContext, child: Behaviour) -> Behaviour:
        return cls(name=name, child=child)

    factory.__qualname__ = f"_{name}"
    _builtin(name, DECORATOR, {}, doc)(factory)


for _name, _doc in (
    ("Inverter", "swap SUCCESS and FAILURE"),
    ("RunningIsFailure", "report RUNNING as FAILURE"),
    ("RunningIsSuccess", "report RUNNING as SUCCESS"),
    ("FailureIsSuccess", "report FAILURE as SUCCESS"),
    ("FailureIsRunning", "report FAILURE as RUNNING"),
    ("SuccessIsFailure", "report SUCCESS as FAILURE"),
    ("SuccessIsRunning", "report SUCCESS as RUNNING"),
):
    _plain_decorator(_name, DECORATORS[_name], _doc)  # py_trees' own, with a lean tick

_KEY = Param(BlackboardKey, REQUIRED, "blackboard key (relative keys live under the skill's namespace)")
_OP = Param(Operator, "==", "comparison operator: ==, !=, <, <=, >, >=, in, not in")
_VALUE = Param(Any, REQUIRED, "the value the blackboard variable is compared with (right-hand side)")


@_builtin("EternalGuard", DECORATOR, {"key": _KEY, "op": _OP, "value": _VALUE},
          "tick the child only while blackboard[key] <op> value holds (checked every tick)")
def _eternal_guard(name: str, context: OcularContext, child: Behaviour, key: BlackboardKey, op: str,
                   value: Any) -> Behaviour:
    key = BlackboardKey.from_yaml(key, "EternalGuard.key")
    refuse_nan(value, "EternalGuard.value")
    condition = Condition(key, op, value)
    namespace = context.namespace

    def guard(blackboard: py_trees.blackboard.Client) -> bool:
        return condition.check(blackboard, namespace)

    node = py_trees.decorators.EternalGuard(
        name=name, child=child, condition=guard, blackboard_keys=[BlackboardKey(key.base).absolute(namespace)]
    )
    node.guard_condition = condition  # type: ignore[attr-defined]  # for inspection and display
    return node


def _whole_key(value: Any, what: str, verb: str) -> BlackboardKey:
    """A key a node writes or removes: no ``.attribute`` part (py_trees would set an attribute of the value there,
    raising mid-tick while the variable does not exist, or writing into a frozen result)."""
    key = BlackboardKey.from_yaml(value, what)
    if key.base != str(key):
        raise ValueError(f"{what}: cannot {verb} an attribute ('{key}'); name the key")
    return key


@_builtin("StatusToBlackboard", DECORATOR, {"key": _KEY}, "write the child's status to a blackboard key")
def _status_to_blackboard(name: str, context: OcularContext, child: Behaviour, key: BlackboardKey) -> Behaviour:
    key = _whole_key(key, "StatusToBlackboard.key", "write to")
    return py_trees.decorators.StatusToBlackboard(name=name, child=child, variable_name=key.absolute(context.namespace))


def _constant(name: str, cls: type[Behaviour], doc: str) -> None:
    def factory(name: str, context: OcularContext) -> Behaviour:
        return cls(name=name)

    factory.__qualname__ = f"_{name}"
    _builtin(name, LEAF, {}, doc)(factory)


for _name, _doc in (("Success", "always SUCCESS"), ("Failure", "always FAILURE"), ("Running", "always RUNNING")):
    _constant(_name, getattr(py_trees.behaviours, _name), _doc)


@_builtin(
    "TickCounter",
    LEAF,
    {"duration": Param(int, REQUIRED, "ticks to stay RUNNING"),
     "completion_status": Param(Literal["success", "failure"], "success", "the status after that")},
    "RUNNING for a number of ticks, then SUCCESS or FAILURE",
)
def _tick_counter(name: str, context: OcularContext, duration: int, completion_status: str) -> Behaviour:
    status = Status.SUCCESS if completion_status == "success" else Status.FAILURE
    return py_trees.behaviours.TickCounter(name=name, duration=duration, completion_status=status)


@_builtin("CheckBlackboardVariableExists", LEAF, {"key": _KEY}, "SUCCESS if the key exists, else FAILURE")
def _check_exists(name: str, context: OcularContext, key: BlackboardKey) -> Behaviour:
    key = BlackboardKey.from_yaml(key, "CheckBlackboardVariableExists.key")
    return py_trees.behaviours.CheckBlackboardVariableExists(name=name, variable_name=key.absolute(context.namespace))


@_builtin("WaitForBlackboardVariable", LEAF, {"key": _KEY}, "RUNNING until the key exists, then SUCCESS")
def _wait_exists(name: str, context: OcularContext, key: BlackboardKey) -> Behaviour:
    key = BlackboardKey.from_yaml(key, "WaitForBlackboardVariable.key")
    return py_trees.behaviours.WaitForBlackboardVariable(name=name, variable_name=key.absolute(context.namespace))


@_builtin("CheckBlackboardVariableValue", LEAF, {"key": _KEY, "op": _OP, "value": _VALUE},
          "SUCCESS if blackboard[key] <op> value, else FAILURE (also when the key is missing)")
def _check_value(name: str, context: OcularContext, key: BlackboardKey, op: str, value: Any) -> Behaviour:
    check = comparison(context.namespace, key, op, value, "CheckBlackboardVariableValue")
    return py_trees.behaviours.CheckBlackboardVariableValue(name=name, check=check)


@_builtin("WaitForBlackboardVariableValue", LEAF, {"key": _KEY, "op": _OP, "value": _VALUE},
          "RUNNING until blackboard[key] <op> value, then SUCCESS")
def _wait_value(name: str, context: OcularContext, key: BlackboardKey, op: str, value: Any) -> Behaviour:
    check = comparison(context.namespace, key, op, value, "WaitForBlackboardVariableValue")
    return py_trees.behaviours.WaitForBlackboardVariableValue(name=name, check=check)


@_builtin(
    "SetBlackboardVariable",
    LEAF,
    {"key": _KEY, "value": Param(Any, REQUIRED, "the value to write (plain YAML data)"),
     "overwrite": Param(bool, True, "false: leave an existing value alone")},
    "write a value to the blackboard; SUCCESS",
)
def _set_variable(name: str, context: OcularContext, key: BlackboardKey, value: Any, overwrite: bool) -> Behaviour:
    key = _whole_key(key, "SetBlackboardVariable.key", "write to")
    if callable(value):
        raise ValueError("SetBlackboardVariable.value must be plain data, not a callable")
    return py_trees.behaviours.SetBlackboardVariable(
        name=name, variable_name=key.absolute(context.namespace), variable_value=value, overwrite=overwrite
    )


@_builtin("UnsetBlackboardVariable", LEAF, {"key": _KEY}, "remove a key from the blackboard; SUCCESS")
def _unset_variable(name: str, context: OcularContext, key: BlackboardKey) -> Behaviour:
    key = _whole_key(key, "UnsetBlackboardVariable.key", "unset")
    return py_trees.behaviours.UnsetBlackboardVariable(name=name, key=key.absolute(context.namespace))


del _name, _doc


# -- clock-aware time (the context's clock, not py_trees' wall clock). Deadlines are inclusive: a node with
# duration 2.0 entered at t=10 reacts on the first tick at t >= 12.


def _duration(value: float, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{what}: duration must be a number of seconds, got {value!r}")
    if not (math.isfinite(value) and value >= 0):  # NaN would never time out, inf never fire
        raise ValueError(f"{what}: duration must be a finite number >= 0 seconds, got {value}")
    return float(value)


class _Timed:
    """The timing of :class:`Timeout` and :class:`Timer` on the injected clock: ``duration`` seconds from entry. A
    reading more than :data:`~ocular_skill.clock.CLOCK_BACK_TOLERANCE` below the last one is a new time base (a looped
    bag, a simulator reset: as the ocular behaviours take it, :mod:`~ocular_skill.behaviours.timebase`), and the
    timing starts again from it instead of waiting for the clock to climb back."""

    clock: Clock
    duration: float
    finish_time: float
    _floor: float

    def _start(self) -> None:
        now = self.clock.now()
        self.finish_time, self._floor = now + self.duration, now - CLOCK_BACK_TOLERANCE

    def _now(self) -> float:
        now = self.clock.now()
        if now < self._floor:
            self.finish_time = now + self.duration
        self._floor = now - CLOCK_BACK_TOLERANCE
        return now


class Timeout(_Timed, py_trees.decorators.Decorator):
    """Fail (and cancel the child) if the child is still RUNNING ``duration`` seconds after entry.

    Otherwise reflects the child's status. The clock starts in :meth:`initialise`, i.e. each time the decorator
    is entered afresh (a parent restarting it, or the previous run having finished), and again when the clock goes
    back (:class:`_Timed`).
    """

    PARAMS: ClassVar[dict[str, Param]] = {
        "duration": Param(float, REQUIRED, "seconds the child may stay RUNNING before this fails"),
    }

    def __init__(self, name: str, child: Behaviour, duration: float, clock: Clock) -> None:
        super().__init__(name=name, child=child)
        self.duration = _duration(duration, f"Timeout '{name}'")
        self.clock = clock
        self.finish_time = self._floor = 0.0

    def initialise(self) -> None:
        self._start()
        self.feedback_message = ""

    def update(self) -> Status:
        now = self._now()
        if self.decorated.status == Status.RUNNING and now >= self.finish_time:
            self.feedback_message = f"timed out after {self.duration:g} s"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.finish_time - now:.3f} s left"
        else:
            self.feedback_message = "child finished before the timeout"
        return self.decorated.status


class Timer(_Timed, py_trees.behaviour.Behaviour):
    """RUNNING until ``duration`` seconds after entry, then SUCCESS: a pause on the injected clock (started again
    when the clock goes back, :class:`_Timed`)."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "duration": Param(float, REQUIRED, "seconds to stay RUNNING"),
    }

    def __init__(self, name: str, duration: float, clock: Clock) -> None:
        super().__init__(name=name)
        self.duration = _duration(duration, f"Timer '{name}'")
        self.clock = clock
        self.finish_time = self._floor = 0.0

    def initialise(self) -> None:
        self._start()
        self.feedback_message = ""

    def update(self) -> Status:
        if self._now() >= self.finish_time:
            self.feedback_message = f"{self.duration:g} s elapsed"
            return Status.SUCCESS
        self.feedback_message = "waiting"
        return Status.RUNNING


@_builtin("Timeout", DECORATOR, Timeout.PARAMS,
          "fail if the child is still RUNNING after duration seconds (context clock)")
def _timeout(name: str, context: OcularContext, child: Behaviour, duration: float) -> Timeout:
    return Timeout(name=name, child=child, duration=duration, clock=context.clock)


@_builtin("Timer", LEAF, Timer.PARAMS, "RUNNING for duration seconds (context clock), then SUCCESS")
def _timer(name: str, context: OcularContext, duration: float) -> Timer:
    return Timer(name=name, duration=duration, clock=context.clock)
