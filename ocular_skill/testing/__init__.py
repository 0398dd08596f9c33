"""Test your own tree against recordings: ``replay(source, tree=...)`` and a pytest plugin.

::

    from ocular_skill.testing import replay

    result = replay("kitchen.mcap", tree="my_robot.yaml", labels=["mug"])
    learned = result.learned_at("mug")
    assert learned is not None
    answer = result.first_answer("mug", after=learned)
    assert answer is not None and answer.t - learned < 1.0

``replay`` runs the replay driver ``ocular replay`` runs (:mod:`ocular_skill.replay.driver`) and returns its
:class:`~ocular_skill.replay.driver.ReplayResult`: the timeline, the events, the published answers with their
times, the evaluation when the source has ground truth, and helpers (``first_answer``, ``answer_at``,
``learned``, ``learned_at``). The pytest plugin (:mod:`ocular_skill.testing.plugin`, loaded automatically once
the package is installed) adds the fixtures ``ocular_store``, ``ocular_clock``, ``ocular_session``,
``ocular_blackboard``, ``ocular_bags`` and ``ocular_bag``, and the option ``--ocular-bags DIR``.

Everything is imported on first use, so the plugin costs nothing in test runs that do not use it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = [
    "HALF_KINECT",
    "SMALL_SESSION",
    "Answer",
    "Event",
    "EventKind",
    "RenderedSession",
    "ReplayResult",
    "frames_until",
    "learning_matched",
    "replay",
    "small_session",
]

_WHERE = {
    "replay": "ocular_skill.testing.runner",
    "frames_until": "ocular_skill.testing.runner",
    "RenderedSession": "ocular_skill.testing.sessions",
    "small_session": "ocular_skill.testing.sessions",
    "SMALL_SESSION": "ocular_skill.testing.sessions",
    "HALF_KINECT": "ocular_skill.testing.sessions",
    "ReplayResult": "ocular_skill.replay.driver",
    "Answer": "ocular_skill.replay.driver",
    "learning_matched": "ocular_skill.session",
    "Event": "ocular_skill.events",
    "EventKind": "ocular_skill.events",
}

if TYPE_CHECKING:
    from ocular_skill.events import Event, EventKind
    from ocular_skill.replay.driver import Answer, ReplayResult
    from ocular_skill.session import learning_matched
    from ocular_skill.testing.runner import frames_until, replay
    from ocular_skill.testing.sessions import HALF_KINECT, SMALL_SESSION, RenderedSession, small_session


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        import importlib

        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ocular_skill.testing' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
