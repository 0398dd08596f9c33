"""Feeding the vote: each cue's prediction taken once, one recognition session at a time.

The cues write their latest prediction where the vote finds it (the tree's blackboard) and keep it there between
frames, so whoever feeds :class:`~ocular_skill.perception.vote.Vote` sees the same prediction on many ticks; the
3D cue runs at a lower rate than the 2D cues, so each cue has its own last stamp. A prediction is added only when
its stamp is newer than that cue's last one, and a new recognition session (another ``session_start``) empties
the vote and forgets the stamps: the last session's object is not this one's. Any loop driving the vote (the tree's
:class:`~ocular_skill.behaviours.vote.Vote`, a direct pipeline) needs this bookkeeping, so it lives here, beside
the vote, without py_trees.
"""

from __future__ import annotations

import math

from ocular_skill.perception.vote import Vote
from ocular_skill.types import Ranking
from ocular_skill.vocabulary import CUES


class VoteFeed:
    """Adds each stamped cue prediction to ``vote`` once, and empties it when the recognition session changes.

    ``session`` is the ``session_start`` the vote's windows belong to (None before the first one); ``last`` the
    stamp of each cue's last prediction added this session (-inf: none yet).
    """

    def __init__(self, vote: Vote) -> None:
        self.vote = vote
        self.session: float | None = None
        self.last: dict[str, float] = dict.fromkeys(CUES, -math.inf)

    def start_session(self, session: float | None) -> bool:
        """Follow ``session`` (the session's start time): True when it is another one than the vote's, which is
        then emptied and every cue's last stamp forgotten (the caller's decision is stale); False otherwise."""
        if session == self.session:
            return False
        self.vote.reset()
        self.last = dict.fromkeys(CUES, -math.inf)
        self.session = session
        return True

    def offer(self, cue: str, prediction: Ranking) -> bool:
        """Add ``cue``'s ``prediction`` (a :class:`~ocular_skill.types.Ranking` with a ``stamp``) to the vote if its
        stamp is newer than that cue's last one; an older or the same one is ignored (it was added already).

        False when the prediction has no stamp (nothing added: it could not be taken only once), else True."""
        stamp = getattr(prediction, "stamp", None)
        if stamp is None:
            return False
        last = self.last
        if stamp > last[cue]:
            # the ranking's (name, score) pairs as they are: add() reads pairs or a mapping into its own dict
            self.vote.add(cue, prediction.label, stamp, prediction.scores)  # type: ignore[arg-type]
            last[cue] = stamp
        return True
