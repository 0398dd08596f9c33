"""Vote: fuse the per-frame predictions of the three cues over the last frames into one decision."""

from __future__ import annotations

from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour
from ocular_skill.perception.calibration import Calibration
from ocular_skill.perception.vote import Vote as VoteCore
from ocular_skill.perception.vote_feed import VoteFeed
from ocular_skill.tree.registry import register
from ocular_skill.types import Ranking
from ocular_skill.vocabulary import CUES

_PREDICTIONS = tuple((cue, f"prediction_{cue}") for cue in CUES)
"""Each cue with its prediction's (logical) blackboard key, named once rather than on every tick."""


@register("Vote")
class Vote(OcularBehaviour):
    """Sliding-window weighted vote (:class:`ocular_skill.perception.vote.Vote`, ``config.vote``) over the predictions.

    Each new prediction (a stamp newer than that cue's last) is added once
    (:class:`~ocular_skill.perception.vote_feed.VoteFeed`); the decision is written every tick
    (UNKNOWN is a decision too). With ``config.vote.adaptive`` the weights follow each object's ``texture``
    (mean ORB keypoints per stored view, written by :class:`~ocular_skill.behaviours.recognition.Recognise`); with
    score fusion (``config.vote.fusion``) each prediction's scores count and ``calibration`` gives the weights and
    per-object thresholds.
    The buffer is reset whenever ``session_start`` changes, i.e. when recognition is (re-)entered. FAILURE
    when the session has no prediction yet, a prediction is not a Ranking or ``session_start`` not a time.

    Blackboard:
        * ``prediction_orb``, ``prediction_colour``, ``prediction_shape`` [r]:
          :class:`~ocular_skill.types.Ranking` with a ``stamp`` (or None)
        * ``texture`` [r]: object name -> mean ORB keypoints per view
        * ``calibration`` [r]: :class:`~ocular_skill.perception.calibration.Calibration` (or None: uncalibrated)
        * ``session_start`` [r]: start time of the recognition session
        * ``decision`` [w]: :class:`~ocular_skill.perception.vote.Decision`

    Parameters: none (``config.vote``).
    """

    KEYS = {
        "prediction_orb": "r",
        "prediction_colour": "r",
        "prediction_shape": "r",
        "texture": "r",
        "calibration": "r",
        "session_start": "r",
        "decision": "w",
    }

    def reset(self) -> None:
        self.feed = VoteFeed(VoteCore(self.context.config.vote, self.context.config.matching))

    @property
    def vote(self) -> VoteCore:
        """The vote the predictions are fed to (its windows and decision)."""
        return self.feed.vote

    def step(self) -> Status:
        feed = self.feed
        if feed.start_session(self.read_as("session_start", float)):
            self.write("decision", None)  # the last session's answer is not this one's
        for cue, key in _PREDICTIONS:
            prediction = self.read_as(key, Ranking)
            if prediction is not None and not feed.offer(cue, prediction):
                return self.fail(f"{key} has no stamp")
        vote = feed.vote
        if len(vote) == 0:
            return self.fail("no predictions yet")
        texture = self.read("texture") if self.context.config.vote.adaptive else None
        calibration = self.read_as("calibration", Calibration)
        decision = vote.decide(texture, calibration)
        self.write("decision", decision)
        return self.succeed("{} ({:.2f}): {}", decision.label, decision.confidence, decision.reason)
