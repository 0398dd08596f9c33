"""The skill's py_trees behaviours, one module per concept, each thin over the pure core it names.

=====================  ==============================================================================
module                 node types (registered with :func:`ocular_skill.tree.registry.register`)
=====================  ==============================================================================
``intake``             ``FrameIntake``: the source's newest frame and skeleton onto the blackboard
``gesture``            ``Gesture``: LEARN / RECOGNISE and the held hand (``perception.gesture``)
``roi``                ``Roi3D``, ``Roi2D``: the box around the hand and its colour crop (``perception.roi``)
``descriptors``        ``Descriptors2D``, ``Descriptors3D`` (rate-limited): ORB + colour, PFH/FPFH
``learning``           ``LearningCycle``: timed multi-view learning (``perception.learning``)
``recognition``        ``Recognise``: per-cue rankings against the store (``perception.pipeline``)
``vote``               ``Vote``: the decision over the last frames (``perception.vote``)
``publish``            ``PublishResult``: the answer, about once a second and early when decisive
=====================  ==============================================================================

Importing this package is cheap: the modules that need OpenCV / Open3D descriptors import
:mod:`ocular_skill.perception.pipeline` in ``setup()``. Every behaviour is an
:class:`~ocular_skill.behaviours.base.OcularBehaviour`: it reads and writes only its declared ``KEYS`` (under the
context's namespace), reads time only from ``context.clock``, keeps its per-run state in ``reset()`` and its
resources in ``prepare()``, and reports bad input as FAILURE with a reason (see
:mod:`ocular_skill.behaviours.base`).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING

from ocular_skill.behaviours.base import OcularContext

if TYPE_CHECKING:
    from ocular_skill.store import ObjectStore


def ensure_store(context: OcularContext) -> ObjectStore:
    """The context's object store, created from ``config.store.directory`` if it has none yet.

    Called from the ``prepare()`` of the behaviours that use the store, so every behaviour of one skill instance
    shares the same :class:`~ocular_skill.store.ObjectStore` (and a learning commit is seen by recognition).
    """
    if context.store is None:
        from ocular_skill.store import ObjectStore

        context.store = ObjectStore(context.config.store.directory)
    return context.store


def perception() -> ModuleType:
    """:mod:`ocular_skill.perception.pipeline`, imported on first use (it pulls in OpenCV and Open3D)."""
    return importlib.import_module("ocular_skill.perception.pipeline")
