"""Option choices the parser needs, as plain constants: building the parser (``ocular --help``, every command's
start) imports no OpenCV or NumPy-heavy module for them. Each equals its source's (tests/test_cli_review.py
checks): :data:`PROTOCOLS` is ``ocular_skill.evaluation.accuracy_splits.PROTOCOLS``, :data:`METHODS`
``ocular_skill.perception.foreground.METHODS``."""

from __future__ import annotations

PROTOCOLS: tuple[str, ...] = ("same", "cross", "open")
"""``ocular bench accuracy --protocol``: same session, cross session, open set."""

METHODS: tuple[str, ...] = ("grabcut", "centre", "none")
"""``ocular bench accuracy --foreground``: the mask for crops without mask or depth."""
