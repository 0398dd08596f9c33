"""PublishResult: tell the world what is in the hand, twice a second and as soon as the vote is sure."""

from __future__ import annotations

import math
from dataclasses import dataclass

from py_trees.common import Status

from ocular_skill.behaviours.base import BehaviourFailure, OcularBehaviour
from ocular_skill.events import EventKind
from ocular_skill.perception.publish_schedule import PublishSchedule
from ocular_skill.perception.vote import Decision
from ocular_skill.tree.registry import register


@dataclass(frozen=True)
class PublishedResult:
    """One published answer: ``label`` (an object or ``unknown``), its ``confidence``, the clock ``time`` it was
    published, why (``trigger``: "period" or "early") and the full ``decision``."""

    label: str
    confidence: float
    time: float
    trigger: str
    decision: Decision


@register("PublishResult")
class PublishResult(OcularBehaviour):
    """Publish the vote's decision with ``context.publish(decision)`` and a ``context.emit("answer", ...)``.

    When: ``config.recognition.publish_period`` seconds after the session started (the thesis answered about
    once a second) and then every period after the previous answer; and, with ``config.recognition.publish_early``,
    at once when the decision is decisive (an object at >= ``decisive_confidence``) and names another label than
    the last answer, which beats the thesis' one-second latency. "unknown" is published too: it is an answer. A
    new recognition session (``session_start`` changed) restarts the schedule and forgets the last answer
    (:class:`~ocular_skill.perception.publish_schedule.PublishSchedule`).

    The period is 0.5 s by default (was 1 s): in ``ocular demo`` the vote is mostly right before the object's
    recognise interval begins (the person is still bringing it in), so the first answer inside the interval was the
    next periodic one; the mean latency from an interval's start to the first correct published answer fell
    0.74 -> 0.32 s with the per-frame decisions unchanged (fused F1 0.98) and one wrong published answer either
    way (of 22, then 50, published inside the intervals).

    SUCCESS every tick with a decision (feedback: what was published, or when the next answer is due);
    FAILURE without one (or when ``session_start`` is not a time, or the ``context.publish`` hook raised).
    ``answer`` events carry ``name``, ``confidence`` and ``trigger``.

    Blackboard:
        * ``decision`` [r]: :class:`~ocular_skill.perception.vote.Decision`
        * ``session_start`` [r]: start time of the recognition session
        * ``result`` [w]: :class:`PublishedResult`, the last answer published

    Parameters: none (``config.recognition``).
    """

    KEYS = {"decision": "r", "session_start": "r", "result": "w"}

    def configure(self) -> None:
        cfg = self.context.config.recognition
        if not (math.isfinite(cfg.publish_period) and cfg.publish_period > 0):
            raise ValueError(f"PublishResult: recognition.publish_period must be > 0 seconds, got {cfg.publish_period}")
        if not 0.0 <= cfg.decisive_confidence <= 1.0:
            raise ValueError(f"PublishResult: recognition.decisive_confidence must be in [0, 1], "
                             f"got {cfg.decisive_confidence}")

    def reset(self) -> None:
        self.schedule = PublishSchedule()

    def step(self) -> Status:
        cfg = self.context.config.recognition
        now = self.clock_now()  # a jump back restarts the run (behaviours.timebase): a new schedule
        schedule = self.schedule
        schedule.start_session(self.read_as("session_start", float), now, cfg.publish_period)
        decision = self.require("decision", Decision, "no decision yet")
        trigger = schedule.due(now, decision, cfg.publish_early, cfg.decisive_confidence)
        if trigger is None:
            return self.succeed("next answer in {:.2f} s", schedule.next_due - now)
        if self.context.publish is not None:
            try:
                self.context.publish(decision)
            except Exception as exc:  # the outside world (a ROS publisher) failing: retried next tick
                raise BehaviourFailure(f"publish hook failed: {type(exc).__name__}: {exc}") from exc
        result = PublishedResult(decision.label, float(decision.confidence), now, trigger, decision)
        self.write("result", result)
        self.context.emit(EventKind.ANSWER, name=decision.label, confidence=float(decision.confidence), trigger=trigger)
        schedule.published(decision.label, now, cfg.publish_period)
        return self.succeed("published {} ({:.2f}, {})", decision.label, decision.confidence, trigger)
