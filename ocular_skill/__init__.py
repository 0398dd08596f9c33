"""ocular_skill: on-line learning and recognition of hand-held objects as a py_trees skill.

``ocular_skill.create_subtree(...)`` builds the whole skill (see :mod:`ocular_skill.tree.subtree`); it is imported
on first use, so ``import ocular_skill`` stays cheap (no py_trees, OpenCV or Open3D until then).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"
__all__ = ["__version__", "create_subtree"]

if TYPE_CHECKING:
    from ocular_skill.tree.subtree import create_subtree


def __getattr__(name: str) -> Any:
    if name == "create_subtree":
        from ocular_skill.tree.subtree import create_subtree

        return create_subtree
    raise AttributeError(f"module 'ocular_skill' has no attribute {name!r}")
