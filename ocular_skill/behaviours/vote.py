"""Vote: fuse the per-frame predictions of the three cues over the last frames into one decision."""

from __future__ import annotations

import math

from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour
from ocular_skill.perception.calibration import Calibration
from ocular_skill.perception.vote import Vote as VoteCore
from ocular_skill.tree.registry import register
from ocular_skill.types import Ranking
from ocular_skill.vocabulary import CUES


@register("Vote")
class Vote(OcularBehaviour):
    """Sliding-window weighted vote (:class:`ocular_skill.perception.vote.Vote`, ``config.vote``) over the predictions.

    Each new prediction (a stamp newer than that cue's last) is added once; the decision is written every tick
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
        self.vote = VoteCore(self.context.config.vote, self.context.config.matching)
        self._last: dict[str, float] = dict.fromkeys(CUES, -math.inf)  # stamp of each cue's last prediction
        self._session: float | None = None

    def step(self) -> Status:
        vote = self.vote
        session = self.read_as("session_start", float)
        if session != self._session:
            vote.reset()
            self._last = dict.fromkeys(CUES, -math.inf)
            self._session = session
            self.write("decision", None)  # the last session's answer is not this one's
        last = self._last
        for cue in CUES:
            prediction = self.read_as(f"prediction_{cue}", Ranking)
            if prediction is None:
                continue
            stamp = getattr(prediction, "stamp", None)
            if stamp is None:
                return self.fail(f"prediction_{cue} has no stamp")
            if stamp > last[cue]:
                # the ranking's (name, score) pairs as they are: add() reads pairs or a mapping into its own dict
                vote.add(cue, prediction.label, stamp, prediction.scores)  # type: ignore[arg-type]
                last[cue] = stamp
        if len(vote) == 0:
            return self.fail("no predictions yet")
        texture = self.read("texture") if self.context.config.vote.adaptive else None
        calibration = self.read_as("calibration", Calibration)
        decision = vote.decide(texture, calibration)
        self.write("decision", decision)
        return self.succeed("{} ({:.2f}): {}", decision.label, decision.confidence, decision.reason)
