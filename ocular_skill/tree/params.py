"""Parameter declarations of node types: :class:`Param`, the :data:`REQUIRED` default and :func:`coerce_param`.

Every node type a tree file can name declares its parameters as ``name -> Param(type, default, doc)``; the YAML
loader checks and coerces a file's ``params:`` against them before anything is built. A param type with a
``from_yaml(value, what)`` classmethod (e.g. :class:`~ocular_skill.tree.conditions.BlackboardKey`) is parsed by
it instead of :func:`~ocular_skill.yamlsupport.coerce`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ocular_skill.yamlsupport import coerce


@dataclass(frozen=True)
class Param:
    """A declared behaviour parameter: its type (a typing hint), default and what it does; ``config`` names the
    config key (``section.field``) it overrides when set, whose section's own checks then hold it too."""

    type: Any
    default: Any
    doc: str
    config: str | None = None


class _Required:
    """The default of a parameter that a tree file must set."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


def coerce_param(spec: Param, value: Any, what: str) -> Any:
    """Validate one param value against its declaration: ``from_yaml`` types parse it, others use ``coerce``."""
    parser = getattr(spec.type, "from_yaml", None)
    if parser is not None:
        return parser(value, what)
    return coerce(value, spec.type, what)
