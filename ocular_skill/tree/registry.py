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
``from_yaml(value, what)`` classmethod (e.g. :class:`~ocular_skill.tree.conditions.BlackboardKey`) is parsed by
it instead of :func:`~ocular_skill.yamlsupport.coerce` (see :mod:`ocular_skill.tree.params`).

Where types come from (the built-ins with this module; the others once and lazily, on the first :func:`get` /
:func:`names`):

1. the built-ins of :mod:`ocular_skill.tree.builtins` (py_trees composites, decorators and a few safe
   behaviours, the clock-aware ``Timeout`` and ``Timer`` among them; see :func:`builtin_names`);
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
import pkgutil
import re
import threading
import types
import warnings
from collections.abc import Callable, Mapping

from py_trees.behaviour import Behaviour

from ocular_skill.tree.builtins import BUILTINS as _BUILTINS
from ocular_skill.tree.conditions import OPERATORS, BlackboardKey, Condition, Operator
from ocular_skill.tree.nodetype import (
    COMPOSITE,
    DECORATOR,
    LEAF,
    Kind,
    NodeType,
    RegistryError,
    class_node_type,
    factory_node_type,
)
from ocular_skill.tree.params import REQUIRED, Param, coerce_param
from ocular_skill.vocabulary import closest

__all__ = [  # the registry's own names, and those it re-exports for behaviour authors and the loader
    "BEHAVIOUR_PACKAGE", "COMPOSITE", "DECORATOR", "ENTRY_POINT_GROUP", "LEAF", "OPERATORS", "REGISTRY",
    "REQUIRED", "BlackboardKey", "Condition", "Kind", "NodeType", "Operator", "Param", "Registry",
    "RegistryError", "UnknownTypeError", "builtin_names", "coerce_param", "get", "load_errors", "names",
    "register", "register_factory",
]

ENTRY_POINT_GROUP = "ocular_skill.behaviours"
BEHAVIOUR_PACKAGE = "ocular_skill.behaviours"


class UnknownTypeError(LookupError):
    """A lookup of a name nobody registered; ``suggestion`` is the closest registered name, if any."""

    def __init__(self, message: str, name: str, suggestion: str | None) -> None:
        super().__init__(message)
        self.name, self.suggestion = name, suggestion

    def __str__(self) -> str:
        return str(self.args[0])


# Types registered by importable code (module-level register()/register_factory(): the ocular behaviours, entry
# points). Every Registry sees them; a Registry's own registrations are private.
_DECLARED: dict[str, NodeType] = {}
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
            self.add(class_node_type(name, cls, "", doc))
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
        self.add(factory_node_type(name, factory, params, kind, keys, doc, min_children))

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
        """Import the ocular behaviour modules and the entry points, once."""
        with _LOCK:
            if self._loaded:
                return
            self._loaded = True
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
                        _add(_DECLARED, class_node_type(ep.name, loaded, label, None), _BUILTINS, self._own)
                    continue
                raise RegistryError(f"loaded {loaded!r}, expected a py_trees Behaviour subclass or a module")
            except Exception as exc:
                self._fail(label, exc)
                self._failed_names[ep.name] = f"{label} failed to load: {type(exc).__name__}: {exc}"



# --------------------------------------------------------------------------------------------------------------
# The default registry and the functions behaviour modules use
# --------------------------------------------------------------------------------------------------------------

REGISTRY = Registry()


def register(name: str, *, doc: str | None = None) -> Callable[[type], type]:
    """Class decorator: register a behaviour class as node type ``name`` for every registry."""

    def decorate(cls: type) -> type:
        with _LOCK:
            _add(_DECLARED, class_node_type(name, cls, "", doc), _BUILTINS)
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
        _add(_DECLARED, factory_node_type(name, factory, params, kind, keys, doc, min_children), _BUILTINS)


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
    """The node types of :mod:`ocular_skill.tree.builtins` (always available)."""
    return sorted(_BUILTINS)
