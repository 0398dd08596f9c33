"""Node types by name, for building behaviour trees from YAML without eval or import paths.

A tree file names its nodes by registered type (``type: Sequence``, ``type: Gesture``); this module maps those
names to factories plus the parameters (:class:`~ocular_skill.behaviours.base.Param`) and remappable
blackboard keys each type declares, so :mod:`ocular_skill.tree.loader` can validate a file before building it.

Registering a behaviour (what behaviour authors write)::

    from ocular_skill.tree.registry import register
    from ocular_skill.behaviours.base import OcularBehaviour, Param

    @register("Gesture")
    class Gesture(OcularBehaviour):
        PARAMS = {"hold": Param(float, 0.5, "seconds the pose must be held")}
        KEYS = {"skeleton": "r", "gesture": "w"}

An :class:`~ocular_skill.behaviours.base.OcularBehaviour` subclass is built as
``cls(name=..., context=..., remap=..., **params)`` with only the params the file sets (the class fills its own
defaults). Any other ``py_trees`` behaviour class may be registered too: it may declare ``PARAMS`` (and must
then accept them as keywords), it gets ``context=`` only if its ``__init__`` names a ``context`` parameter, and
subclasses of ``py_trees.decorators.Decorator`` / ``py_trees.composites.Composite`` get ``child=`` /
``children=``. Anything else is registered with :func:`register_factory`::

    register_factory("Wait", make_wait, {"seconds": Param(float, REQUIRED, "how long")})

where the factory is called as ``factory(name=..., context=..., **params)`` with every declared param (defaults
filled in), plus ``child=`` (``kind=DECORATOR``), ``children=`` (``kind=COMPOSITE``) and ``remap=`` (when
``keys`` are declared). A param whose default is :data:`REQUIRED` must be set in the file. A param type with a
``from_yaml(value, what)`` classmethod (e.g. :class:`BlackboardKey`) is parsed by it instead of
:func:`~ocular_skill.yamlsupport.coerce`.

Where types come from, loaded once and lazily on the first :func:`get` / :func:`names`:

1. the built-ins of this module (py_trees composites, decorators and a few safe behaviours, see
   :func:`builtin_names`) and the clock-aware ones of :mod:`ocular_skill.tree.decorators`;
2. the ocular behaviours: every module of the ``ocular_skill.behaviours`` package is imported and registers
   itself with :func:`register`;
3. third-party behaviours from the entry-point group ``ocular_skill.behaviours``: an entry point may load a
   behaviour class (registered under the entry point's name unless it registered itself) or a module whose
   import registers its classes. In a third party's ``pyproject.toml``::

       [project.entry-points."ocular_skill.behaviours"]
       WaveHello = "ocular_wave.behaviours:WaveHello"
       ocular_wave = "ocular_wave.behaviours"

A module or entry point that fails to import is recorded in :func:`load_errors` (with a warning) and named in
the error of any lookup that misses; it never takes the built-ins down.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
import operator
import pkgutil
import re
import threading
import types
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import ComparisonExpression, OneShotPolicy, ParallelPolicy, Status

from ocular_skill.behaviours.base import ACCESS, OcularBehaviour, OcularContext, Param
from ocular_skill.yamlsupport import closest, coerce

ENTRY_POINT_GROUP = "ocular_skill.behaviours"
BEHAVIOUR_PACKAGE = "ocular_skill.behaviours"
CORE_MODULES = ("ocular_skill.tree.decorators",)  # clock-aware built-ins; must load even if others fail

LEAF, DECORATOR, COMPOSITE = "leaf", "decorator", "composite"
Kind = Literal["leaf", "decorator", "composite"]


class _Required:
    """The default of a parameter that a tree file must set."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


class RegistryError(ValueError):
    """A registration that cannot be accepted (duplicate name, not a behaviour, bad declaration)."""


class UnknownTypeError(LookupError):
    """A lookup of a name nobody registered; ``suggestion`` is the closest registered name, if any."""

    def __init__(self, message: str, name: str, suggestion: str | None) -> None:
        super().__init__(message)
        self.name, self.suggestion = name, suggestion

    def __str__(self) -> str:
        return str(self.args[0])


# --------------------------------------------------------------------------------------------------------------
# Safe value types for parameters
# --------------------------------------------------------------------------------------------------------------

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
assert set(Operator.__args__) == set(OPERATORS)  # type: ignore[attr-defined]


def coerce_param(spec: Param, value: Any, what: str) -> Any:
    """Validate one param value against its declaration: ``from_yaml`` types parse it, others use ``coerce``."""
    parser = getattr(spec.type, "from_yaml", None)
    if parser is not None:
        return parser(value, what)
    return coerce(value, spec.type, what)


# --------------------------------------------------------------------------------------------------------------
# Node types
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NodeType:
    """A registered node type: how to build it and what it accepts."""

    name: str
    kind: Kind
    factory: Callable[..., Behaviour]
    params: Mapping[str, Param] = field(default_factory=dict)
    keys: Mapping[str, str] = field(default_factory=dict)
    doc: str = ""
    origin: str = ""
    min_children: int = 0
    fill_defaults: bool = True  # pass declared defaults to the factory (False: the class fills its own)
    pass_context: bool = True
    target: Any = None  # the registered class or factory, to recognise a repeated identical registration

    @property
    def required(self) -> list[str]:
        return [p for p, spec in self.params.items() if spec.default is REQUIRED]

    def create(
        self,
        name: str,
        context: OcularContext,
        params: Mapping[str, Any] | None = None,
        remap: Mapping[str, str] | None = None,
        children: list[Behaviour] | None = None,
    ) -> Behaviour:
        """Build one node from already validated ``params`` (those the file set) and built ``children``."""
        params = dict(params or {})
        missing = [p for p in self.required if p not in params]
        if missing:
            raise ValueError(f"{self.name}: missing required parameter(s) {', '.join(missing)}")
        kwargs: dict[str, Any] = {}
        if self.fill_defaults:
            kwargs.update({p: spec.default for p, spec in self.params.items()})
        kwargs.update(params)
        children = list(children or [])
        if self.kind == DECORATOR:
            if len(children) != 1:
                raise ValueError(f"{self.name}: a decorator takes exactly one child, got {len(children)}")
            kwargs["child"] = children[0]
        elif self.kind == COMPOSITE:
            kwargs["children"] = children
        elif children:
            raise ValueError(f"{self.name}: a leaf behaviour takes no children")
        if self.keys:
            kwargs["remap"] = dict(remap or {})
        elif remap:
            raise ValueError(f"{self.name}: declares no blackboard keys to remap")
        if self.pass_context:
            kwargs["context"] = context
        return self.factory(name=name, **kwargs)


def _kind_of(cls: type) -> Kind:
    if issubclass(cls, py_trees.decorators.Decorator):
        return DECORATOR
    if issubclass(cls, py_trees.composites.Composite):
        return COMPOSITE
    return LEAF


def _class_node_type(name: str, cls: type, origin: str, doc: str | None) -> NodeType:
    if not (isinstance(cls, type) and issubclass(cls, Behaviour)):
        raise RegistryError(f"cannot register {cls!r} as '{name}': not a py_trees Behaviour subclass")
    params = getattr(cls, "PARAMS", {}) or {}
    keys = getattr(cls, "KEYS", {}) or {}
    for pname, spec in params.items():
        if not isinstance(spec, Param):
            raise RegistryError(f"{cls.__qualname__}.PARAMS['{pname}'] must be a Param, got {spec!r}")
    ocular = issubclass(cls, OcularBehaviour)
    for key, access in keys.items():
        if access not in ACCESS:
            raise RegistryError(f"{cls.__qualname__}.KEYS['{key}'] must be one of {', '.join(ACCESS)}, got {access!r}")
    if keys and not ocular and "remap" not in inspect.signature(cls).parameters:
        raise RegistryError(f"{cls.__qualname__} declares KEYS but its __init__ takes no 'remap'")
    kind = _kind_of(cls)
    return NodeType(
        name=name,
        kind=kind,
        factory=cls,
        params=dict(params),
        keys=dict(keys),
        doc=doc if doc is not None else (inspect.getdoc(cls) or "").split("\n", 1)[0],
        origin=origin or f"{cls.__module__}.{cls.__qualname__}",
        min_children=1 if kind == COMPOSITE else 0,
        fill_defaults=not ocular,
        pass_context=ocular or "context" in inspect.signature(cls).parameters,
        target=cls,
    )


# Types registered by importable code (module-level register()/register_factory(): the ocular behaviours, the
# clock-aware decorators, entry points). Every Registry sees them; a Registry's own registrations are private.
_DECLARED: dict[str, NodeType] = {}
_BUILTINS: dict[str, NodeType] = {}
_LOCK = threading.RLock()  # one lock for all tables: loading imports modules that register while it is held


def _same(a: NodeType, b: NodeType) -> bool:
    return a.target is not None and a.target is b.target and a.kind == b.kind


def _add(table: dict[str, NodeType], node_type: NodeType, *others: Mapping[str, NodeType]) -> None:
    name = node_type.name
    if not isinstance(name, str) or not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name):
        raise RegistryError(f"node type names are identifiers like 'Gesture', got {name!r}")
    for existing_table in (table, *others):
        existing = existing_table.get(name)
        if existing is not None:
            if _same(existing, node_type):
                return  # the same class registered again (module re-import, entry point of a self-registrar)
            raise RegistryError(
                f"node type '{name}' is already registered by {existing.origin}; cannot register {node_type.origin}"
            )
    table[name] = node_type


class Registry:
    """Node types by name: the built-ins, everything registered by importable code, and its own registrations.

    The module-level :func:`register` / :func:`register_factory` / :func:`get` / :func:`names` use the default
    registry; separate instances exist so tests and tools can add types without affecting anyone else.
    """

    def __init__(
        self,
        entry_point_group: str | None = ENTRY_POINT_GROUP,
        behaviour_package: str | None = BEHAVIOUR_PACKAGE,
    ) -> None:
        self.entry_point_group = entry_point_group
        self.behaviour_package = behaviour_package
        self._own: dict[str, NodeType] = {}
        self._errors: dict[str, str] = {}
        self._failed_names: dict[str, str] = {}  # entry point name -> its error, for a precise lookup message
        self._loaded = False

    # -- registration -----------------------------------------------------------------------------------
    def register(self, name: str, *, doc: str | None = None) -> Callable[[type], type]:
        """Class decorator registering a behaviour class as node type ``name`` in this registry only."""

        def decorate(cls: type) -> type:
            self.add(_class_node_type(name, cls, "", doc))
            return cls

        return decorate

    def register_factory(
        self,
        name: str,
        factory: Callable[..., Behaviour],
        params: Mapping[str, Param] | None = None,
        *,
        kind: Kind = LEAF,
        keys: Mapping[str, str] | None = None,
        doc: str = "",
        min_children: int | None = None,
    ) -> None:
        """Register a factory as node type ``name`` in this registry only (see the module doc)."""
        self.add(_factory_node_type(name, factory, params, kind, keys, doc, min_children))

    def add(self, node_type: NodeType) -> None:
        with _LOCK:
            _add(self._own, node_type, _BUILTINS, _DECLARED)

    # -- lookup -----------------------------------------------------------------------------------------
    def get(self, name: str) -> NodeType:
        """The node type called ``name``; :class:`UnknownTypeError` (with a did-you-mean) if there is none."""
        self.load()
        for table in (_BUILTINS, _DECLARED, self._own):
            if name in table:
                return table[name]
        if name in self._failed_names:
            raise UnknownTypeError(f"node type '{name}' is unavailable: {self._failed_names[name]}", name, None)
        suggestion = closest(name, self.names())
        message = f"unknown node type '{name}'"
        if suggestion:
            message += f" (did you mean '{suggestion}'?)"
        if self._errors:
            message += "; note, these failed to load: " + "; ".join(f"{k}: {v}" for k, v in self._errors.items())
        raise UnknownTypeError(message, name, suggestion)

    def names(self) -> list[str]:
        self.load()
        return sorted({*_BUILTINS, *_DECLARED, *self._own})

    def __contains__(self, name: object) -> bool:
        self.load()
        return name in _BUILTINS or name in _DECLARED or name in self._own

    def load_errors(self) -> dict[str, str]:
        """What failed to load (module or entry point -> error), after loading if not done yet."""
        self.load()
        return dict(self._errors)

    # -- lazy loading -----------------------------------------------------------------------------------
    def load(self) -> None:
        """Import the clock-aware built-ins, the ocular behaviour modules and the entry points, once."""
        with _LOCK:
            if self._loaded:
                return
            self._loaded = True
            for module in CORE_MODULES:
                self._import(module)
            if self.behaviour_package:
                self._import_package(self.behaviour_package)
            if self.entry_point_group:
                self._load_entry_points(self.entry_point_group)

    def _fail(self, what: str, exc: BaseException) -> None:
        message = f"{type(exc).__name__}: {exc}"
        self._errors[what] = message
        warnings.warn(f"ocular_skill.tree.registry: {what} failed to load: {message}", RuntimeWarning, stacklevel=4)

    def _import(self, module: str) -> types.ModuleType | None:
        try:
            return importlib.import_module(module)
        except Exception as exc:
            self._fail(f"module {module}", exc)
            return None

    def _import_package(self, package: str) -> None:
        pkg = self._import(package)
        if pkg is None or not hasattr(pkg, "__path__"):
            return
        for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
            if not info.name.startswith("_"):
                self._import(f"{package}.{info.name}")

    def _load_entry_points(self, group: str) -> None:
        try:
            entry_points = importlib.metadata.entry_points(group=group)
        except Exception as exc:
            self._fail(f"entry point group '{group}'", exc)
            return
        for ep in sorted(entry_points, key=lambda e: e.name):
            label = f"entry point '{ep.name} = {ep.value}'"
            dist = getattr(getattr(ep, "dist", None), "name", None)
            if dist:
                label += f" (from {dist})"
            try:
                loaded = ep.load()
                if isinstance(loaded, types.ModuleType):
                    continue  # importing it registered its classes
                if isinstance(loaded, type) and issubclass(loaded, Behaviour):
                    if not any(t.target is loaded for t in (*_DECLARED.values(), *self._own.values())):
                        _add(_DECLARED, _class_node_type(ep.name, loaded, label, None), _BUILTINS, self._own)
                    continue
                raise RegistryError(f"loaded {loaded!r}, expected a py_trees Behaviour subclass or a module")
            except Exception as exc:
                self._fail(label, exc)
                self._failed_names[ep.name] = f"{label} failed to load: {type(exc).__name__}: {exc}"


def _factory_node_type(
    name: str,
    factory: Callable[..., Behaviour],
    params: Mapping[str, Param] | None,
    kind: Kind,
    keys: Mapping[str, str] | None,
    doc: str,
    min_children: int | None,
    origin: str | None = None,
) -> NodeType:
    if not callable(factory):
        raise RegistryError(f"factory for '{name}' is not callable: {factory!r}")
    if kind not in (LEAF, DECORATOR, COMPOSITE):
        raise RegistryError(f"kind of '{name}' must be one of leaf, decorator, composite; got {kind!r}")
    params = dict(params or {})
    for pname, spec in params.items():
        if not isinstance(spec, Param):
            raise RegistryError(f"param '{pname}' of '{name}' must be a Param, got {spec!r}")
    return NodeType(
        name=name,
        kind=kind,
        factory=factory,
        params=params,
        keys=dict(keys or {}),
        doc=doc,
        origin=origin or f"{getattr(factory, '__module__', '?')}.{getattr(factory, '__qualname__', repr(factory))}",
        min_children=(1 if kind == COMPOSITE else 0) if min_children is None else min_children,
        target=factory,
    )


# --------------------------------------------------------------------------------------------------------------
# The default registry and the functions behaviour modules use
# --------------------------------------------------------------------------------------------------------------

REGISTRY = Registry()


def register(name: str, *, doc: str | None = None) -> Callable[[type], type]:
    """Class decorator: register a behaviour class as node type ``name`` for every registry."""

    def decorate(cls: type) -> type:
        with _LOCK:
            _add(_DECLARED, _class_node_type(name, cls, "", doc), _BUILTINS)
        return cls

    return decorate


def register_factory(
    name: str,
    factory: Callable[..., Behaviour],
    params: Mapping[str, Param] | None = None,
    *,
    kind: Kind = LEAF,
    keys: Mapping[str, str] | None = None,
    doc: str = "",
    min_children: int | None = None,
) -> None:
    """Register ``factory`` as node type ``name`` for every registry (see the module doc for the call)."""
    with _LOCK:
        _add(_DECLARED, _factory_node_type(name, factory, params, kind, keys, doc, min_children), _BUILTINS)


def get(name: str) -> NodeType:
    """The node type called ``name`` in the default registry."""
    return REGISTRY.get(name)


def names() -> list[str]:
    """Every registered node type name (sorted)."""
    return REGISTRY.names()


def load_errors() -> dict[str, str]:
    """Modules / entry points that failed to load into the default registry, with their errors."""
    return REGISTRY.load_errors()


def builtin_names() -> list[str]:
    """The node types defined in this module (always available)."""
    return sorted(_BUILTINS)


# --------------------------------------------------------------------------------------------------------------
# Built-ins: py_trees composites, decorators and safe behaviours
# --------------------------------------------------------------------------------------------------------------


def _builtin(name: str, kind: Kind, params: Mapping[str, Param] | None = None, doc: str = "") -> Callable:
    def decorate(factory: Callable[..., Behaviour]) -> Callable[..., Behaviour]:
        _add(_BUILTINS, _factory_node_type(name, factory, params, kind, None, doc, None, origin=f"built-in {name}"))
        return factory

    return decorate


_MEMORY = Param(bool, REQUIRED, "true: resume at the child that was RUNNING; false: restart at the first child")


@_builtin("Sequence", COMPOSITE, {"memory": _MEMORY}, "tick children in order until one does not succeed")
def _sequence(name: str, context: OcularContext, children: list[Behaviour], memory: bool) -> Behaviour:
    return py_trees.composites.Sequence(name=name, memory=memory, children=children)


@_builtin("Selector", COMPOSITE, {"memory": _MEMORY}, "tick children in order until one does not fail")
def _selector(name: str, context: OcularContext, children: list[Behaviour], memory: bool) -> Behaviour:
    return py_trees.composites.Selector(name=name, memory=memory, children=children)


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
                near = closest(child_name, by_name)
                hint = f" (did you mean '{near}'?)" if near else ""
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
    _plain_decorator(_name, getattr(py_trees.decorators, _name), _doc)

_KEY = Param(BlackboardKey, REQUIRED, "blackboard key (relative keys live under the skill's namespace)")
_OP = Param(Operator, "==", "comparison operator: ==, !=, <, <=, >, >=, in, not in")
_VALUE = Param(Any, REQUIRED, "the value the blackboard variable is compared with (right-hand side)")


@dataclass(frozen=True)
class Condition:
    """``blackboard[key] <op> value``: a condition a tree file can state without code. Missing key: False."""

    key: BlackboardKey
    op: str
    value: Any

    def __post_init__(self) -> None:
        if self.op not in OPERATORS:
            raise ValueError(f"unknown operator {self.op!r}; use one of {', '.join(OPERATORS)}")

    def check(self, blackboard: py_trees.blackboard.Client, namespace: str) -> bool:
        try:
            lhs = blackboard.get(self.key.absolute(namespace))
        except KeyError:
            return False
        return OPERATORS[self.op](lhs, self.value)

    def __str__(self) -> str:
        return f"{self.key} {self.op} {self.value!r}"


@_builtin("EternalGuard", DECORATOR, {"key": _KEY, "op": _OP, "value": _VALUE},
          "tick the child only while blackboard[key] <op> value holds (checked every tick)")
def _eternal_guard(name: str, context: OcularContext, child: Behaviour, key: BlackboardKey, op: str,
                   value: Any) -> Behaviour:
    key = BlackboardKey.from_yaml(key, "EternalGuard.key")
    condition = Condition(key, op, value)
    namespace = context.namespace

    def guard(blackboard: py_trees.blackboard.Client) -> bool:
        return condition.check(blackboard, namespace)

    node = py_trees.decorators.EternalGuard(
        name=name, child=child, condition=guard, blackboard_keys=[BlackboardKey(key.base).absolute(namespace)]
    )
    node.guard_condition = condition  # type: ignore[attr-defined]  # for inspection and display
    return node


@_builtin("StatusToBlackboard", DECORATOR, {"key": _KEY}, "write the child's status to a blackboard key")
def _status_to_blackboard(name: str, context: OcularContext, child: Behaviour, key: BlackboardKey) -> Behaviour:
    key = BlackboardKey.from_yaml(key, "StatusToBlackboard.key")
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


def _expression(context: OcularContext, key: BlackboardKey, op: str, value: Any, what: str) -> ComparisonExpression:
    key = BlackboardKey.from_yaml(key, f"{what}.key")
    if op not in OPERATORS:
        raise ValueError(f"{what}.op: unknown operator {op!r}; use one of {', '.join(OPERATORS)}")
    # a YAML value is never callable; the guard keeps a Python caller from passing code as the "value"
    if callable(value):
        raise ValueError(f"{what}.value must be plain data, not a callable")
    return ComparisonExpression(variable=key.absolute(context.namespace), value=value, operator=OPERATORS[op])


@_builtin("CheckBlackboardVariableValue", LEAF, {"key": _KEY, "op": _OP, "value": _VALUE},
          "SUCCESS if blackboard[key] <op> value, else FAILURE (also when the key is missing)")
def _check_value(name: str, context: OcularContext, key: BlackboardKey, op: str, value: Any) -> Behaviour:
    check = _expression(context, key, op, value, "CheckBlackboardVariableValue")
    return py_trees.behaviours.CheckBlackboardVariableValue(name=name, check=check)


@_builtin("WaitForBlackboardVariableValue", LEAF, {"key": _KEY, "op": _OP, "value": _VALUE},
          "RUNNING until blackboard[key] <op> value, then SUCCESS")
def _wait_value(name: str, context: OcularContext, key: BlackboardKey, op: str, value: Any) -> Behaviour:
    check = _expression(context, key, op, value, "WaitForBlackboardVariableValue")
    return py_trees.behaviours.WaitForBlackboardVariableValue(name=name, check=check)


@_builtin(
    "SetBlackboardVariable",
    LEAF,
    {"key": _KEY, "value": Param(Any, REQUIRED, "the value to write (plain YAML data)"),
     "overwrite": Param(bool, True, "false: leave an existing value alone")},
    "write a value to the blackboard; SUCCESS",
)
def _set_variable(name: str, context: OcularContext, key: BlackboardKey, value: Any, overwrite: bool) -> Behaviour:
    key = BlackboardKey.from_yaml(key, "SetBlackboardVariable.key")
    if callable(value):
        raise ValueError("SetBlackboardVariable.value must be plain data, not a callable")
    return py_trees.behaviours.SetBlackboardVariable(
        name=name, variable_name=key.absolute(context.namespace), variable_value=value, overwrite=overwrite
    )


@_builtin("UnsetBlackboardVariable", LEAF, {"key": _KEY}, "remove a key from the blackboard; SUCCESS")
def _unset_variable(name: str, context: OcularContext, key: BlackboardKey) -> Behaviour:
    key = BlackboardKey.from_yaml(key, "UnsetBlackboardVariable.key")
    if key.base != str(key):
        raise ValueError(f"UnsetBlackboardVariable.key: cannot unset an attribute ('{key}'); name the key")
    return py_trees.behaviours.UnsetBlackboardVariable(name=name, key=key.absolute(context.namespace))


del _name, _doc
