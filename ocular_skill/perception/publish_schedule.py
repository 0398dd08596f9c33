"""When to publish the vote's answer: once a period, and at once when the vote is sure of a new object.

The thesis answered about once a second; answering only on a period makes the person wait for it even when the
vote is already sure. So an answer is due ``period`` seconds after the recognition session started, then every
period after the previous answer, and, with early publishing, as soon as the decision is decisive (an object at
the decisive confidence) and names another label than the last answer (the same object again waits for its
period). A new session (another ``session_start``) restarts the schedule and forgets the last answer. Times are
the caller's clock readings and the settings are passed in on every call (the configuration may change between
calls), so any loop publishing decisions (the tree's :class:`~ocular_skill.behaviours.publish.PublishResult`, a
direct pipeline) keeps the same schedule without py_trees.
"""

from __future__ import annotations

import math

from ocular_skill.clock import TIME_EPS
from ocular_skill.perception.vote import Decision

PERIOD = "period"
"""The trigger of an answer due because its period passed."""

EARLY = "early"
"""The trigger of an answer published before its period: a decisive decision naming a new label."""


class PublishSchedule:
    """The publishing schedule of one recognition session at a time.

    ``session``: the ``session_start`` it follows (None: none, or not started yet); ``next_due``: the clock time the
    next periodic answer is due (inf before :meth:`start_session` first ran); ``last_label``: the label of the last
    answer published in this session (None: none yet).
    """

    def __init__(self) -> None:
        self.session: float | None = None
        self.next_due = math.inf
        self.last_label: str | None = None
        self._started = False

    def start_session(self, session: float | None, now: float, period: float) -> None:
        """Follow ``session`` (its start time, or None when unknown) at clock time ``now``: on the first call and
        whenever it is another session, the schedule restarts with the first answer due ``period`` seconds after
        the session's start (after ``now`` without one) and no answer published yet."""
        if session != self.session or not self._started:
            self.session, self.last_label, self._started = session, None, True
            self.next_due = (session if session is not None else now) + period

    def due(self, now: float, decision: Decision, publish_early: bool, decisive_confidence: float) -> str | None:
        """Whether ``decision`` is to be published at ``now``: :data:`PERIOD` when the next periodic answer is due
        (within :data:`~ocular_skill.clock.TIME_EPS`), else :data:`EARLY` when ``publish_early`` and the decision is
        decisive (:meth:`~ocular_skill.perception.vote.Decision.decisive` at ``decisive_confidence``) and names
        another label than the last answer, else None (wait until :attr:`next_due`)."""
        if now >= self.next_due - TIME_EPS:
            return PERIOD
        if publish_early and decision.decisive(decisive_confidence) and decision.label != self.last_label:
            return EARLY
        return None

    def published(self, label: str, now: float, period: float) -> None:
        """An answer naming ``label`` was published at ``now``: the next periodic one is due ``period`` later."""
        self.last_label, self.next_due = label, now + period
