"""Safe blackboard conditions a tree file can state without code: ``blackboard[key] <op> value``.

Three parts, each checked when the tree is built: a :class:`BlackboardKey` (a variable name, never an
expression), an operator from the fixed table :data:`OPERATORS` and a plain-data value. Comparisons of
mismatched types (``'a' < 3``) are False instead of raising mid-tick, and a missing key is False.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, get_args

import py_trees
from py_trees.common import ComparisonExpression

_KEY_RE = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*(\.[A-Za-z][A-Za-z0-9_]*)*$")


class BlackboardKey(str):
    """A blackboard variable name: ``name``, ``ns/name`` or ``/abs/name``, optionally ``.attribute`` parts.

    Relative names live under the skill's namespace (``OcularContext.namespace``), like the ocular behaviours'
    own keys. Attribute parts may not start with ``_`` so a tree cannot reach into private or dunder attributes.
    """

    @classmethod
    def from_yaml(cls, value: Any, what: str) -> BlackboardKey:
        if not isinstance(value, str) or not _KEY_RE.match(value):
            raise ValueError(
                f"{what}: expected a blackboard key like 'name', 'ns/name' or '/ns/name' (optionally "
                f"'.attribute'), got {value!r}"
            )
        return cls(value)

    def absolute(self, namespace: str) -> str:
        """The fully qualified variable name (attribute parts kept)."""
        return py_trees.blackboard.Blackboard.absolute_name(namespace, str(self))

    @property
    def base(self) -> str:
        """The key without its ``.attribute`` parts (what a blackboard client registers)."""
        return str(self).split(".", 1)[0]


def _safe(op: Callable[[Any, Any], Any]) -> Callable[[Any, Any], bool]:
    """Wrap a comparison so mismatched types (``'a' < 3``) compare False instead of raising mid-tick."""

    def compare(lhs: Any, rhs: Any) -> bool:
        try:
            return bool(op(lhs, rhs))
        except TypeError:
            return False

    compare.__name__ = getattr(op, "__name__", "compare")
    return compare


def _in(lhs: Any, rhs: Any) -> bool:
    return lhs in rhs


def _not_in(lhs: Any, rhs: Any) -> bool:
    return lhs not in rhs


OPERATORS: dict[str, Callable[[Any, Any], bool]] = {
    "==": _safe(operator.eq),
    "!=": _safe(operator.ne),
    "<": _safe(operator.lt),
    "<=": _safe(operator.le),
    ">": _safe(operator.gt),
    ">=": _safe(operator.ge),
    "in": _safe(_in),
    "not in": _safe(_not_in),
}
"""The fixed table of comparison operators a tree file may use (``blackboard value <op> value``)."""

Operator = Literal["==", "!=", "<", "<=", ">", ">=", "in", "not in"]
"""The operators as a param type (the loader checks a file's ``op:`` against it)."""
if set(get_args(Operator)) != set(OPERATORS):  # two spellings of one table: refuse to import if they drift apart
    raise ImportError(f"ocular_skill.tree.conditions: Operator {get_args(Operator)} != OPERATORS {tuple(OPERATORS)}")


def refuse_nan(value: Any, what: str) -> None:
    """ValueError for a NaN in ``value`` (or in a list, tuple or mapping of it): NaN equals nothing and orders
    against nothing, so a condition on it could never hold (``!=``: always). Shared parts are visited once."""
    todo, seen = [value], set()
    while todo:
        item = todo.pop()
        if isinstance(item, float) and math.isnan(item):
            raise ValueError(f"{what}: NaN compares unequal to everything, so this condition could never hold "
                             f"(or always, with !=); got {item}")
        if isinstance(item, (list, tuple, dict)) and id(item) not in seen:
            seen.add(id(item))
            todo.extend([*item.keys(), *item.values()] if isinstance(item, dict) else item)


@dataclass(frozen=True)
class Condition:
    """``blackboard[key] <op> value``: a condition a tree file can state without code. Missing key: False."""

    key: BlackboardKey
    op: str
    value: Any

    def __post_init__(self) -> None:
        if self.op not in OPERATORS:
            raise ValueError(f"unknown operator {self.op!r}; use one of {', '.join(OPERATORS)}")
        refuse_nan(self.value, "value")

    def check(self, blackboard: py_trees.blackboard.Client, namespace: str) -> bool:
        try:
            lhs = blackboard.get(self.key.absolute(namespace))
        except KeyError:
            return False
        return OPERATORS[self.op](lhs, self.value)

    def __str__(self) -> str:
        return f"{self.key} {self.op} {self.value!r}"


def comparison(namespace: str, key: BlackboardKey, op: str, value: Any, what: str) -> ComparisonExpression:
    """The py_trees comparison ``blackboard[key] <op> value`` for the nodes that take one; ``what`` names the
    node in errors."""
    key = BlackboardKey.from_yaml(key, f"{what}.key")
    if op not in OPERATORS:
        raise ValueError(f"{what}.op: unknown operator {op!r}; use one of {', '.join(OPERATORS)}")
    # a YAML value is never callable; the guard keeps a Python caller from passing code as the "value"
    if callable(value):
        raise ValueError(f"{what}.value must be plain data, not a callable")
    refuse_nan(value, f"{what}.value")
    return ComparisonExpression(variable=key.absolute(namespace), value=value, operator=OPERATORS[op])
