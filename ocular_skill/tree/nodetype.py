"""Node types: what a tree file's ``type:`` stands for, and how one node of it is built.

A :class:`NodeType` holds a factory (a behaviour class or a function), its kind (leaf, decorator, composite),
its declared params (:class:`~ocular_skill.tree.params.Param`) and remappable blackboard keys.
:func:`class_node_type` and :func:`factory_node_type` check a declaration and make one; the tables of
registered types are :mod:`ocular_skill.tree.registry`'s.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import py_trees
from py_trees.behaviour import Behaviour

from ocular_skill.behaviours.base import ACCESS, OcularBehaviour, OcularContext, cleared_keys_problem
from ocular_skill.tree.params import REQUIRED, Param

LEAF: Final = "leaf"
DECORATOR: Final = "decorator"
COMPOSITE: Final = "composite"
Kind = Literal["leaf", "decorator", "composite"]


class RegistryError(ValueError):
    """A registration that cannot be accepted (duplicate name, not a behaviour, bad declaration)."""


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


def class_node_type(name: str, cls: type, origin: str, doc: str | None) -> NodeType:
    """The node type of behaviour class ``cls`` (its ``PARAMS`` and ``KEYS`` checked); see the registry doc."""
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
    problem = cleared_keys_problem(cls) if issubclass(cls, OcularBehaviour) else None
    if problem is not None:
        raise RegistryError(problem)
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


def factory_node_type(
    name: str,
    factory: Callable[..., Behaviour],
    params: Mapping[str, Param] | None,
    kind: Kind,
    keys: Mapping[str, str] | None,
    doc: str,
    min_children: int | None,
    origin: str | None = None,
) -> NodeType:
    """The node type of ``factory`` with the declared ``params`` and ``keys`` checked."""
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
