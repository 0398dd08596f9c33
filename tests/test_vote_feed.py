"""VoteFeed: each cue's prediction added to the vote once (by its stamp, per cue), the vote emptied per session."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from ocular_skill.config import VoteConfig
from ocular_skill.perception.vote import Vote
from ocular_skill.perception.vote_feed import VoteFeed
from ocular_skill.types import Ranking


@dataclass(frozen=True)
class Stamped(Ranking):
    """A ranking with the stamp of its frame (the tree's StampedRanking, without importing the behaviours)."""

    stamp: float = 0.0


def stamped(cue: str, label: str, stamp: float, score: float = 0.9) -> Stamped:
    return Stamped(cue, label, ((label, score),), stamp)


def feed(**cfg: object) -> VoteFeed:
    return VoteFeed(Vote(VoteConfig(**cfg)))  # type: ignore[arg-type]


def test_a_prediction_is_added_once_and_only_newer_ones_after_it() -> None:
    f = feed()
    cup = stamped("orb", "cup", 1.0)
    assert f.offer("orb", cup) and f.offer("orb", cup)  # the same prediction on two ticks
    assert f.vote.counts("orb") == {"cup": 1} and f.last["orb"] == 1.0
    assert f.offer("orb", stamped("orb", "box", 0.5))  # older than the last: ignored
    assert f.offer("orb", stamped("orb", "box", 1.0))  # as old as the last: ignored
    assert f.vote.counts("orb") == {"cup": 1}
    assert f.offer("orb", stamped("orb", "box", 1.5))
    assert f.vote.counts("orb") == {"cup": 1, "box": 1} and f.last["orb"] == 1.5


def test_each_cue_has_its_own_last_stamp() -> None:
    f = feed()
    f.offer("orb", stamped("orb", "cup", 2.0))
    assert f.offer("shape", stamped("shape", "cup", 1.0))  # 3D runs slower: older than ORB's, new for shape
    assert len(f.vote) == 2 and f.last == {"orb": 2.0, "colour": -math.inf, "shape": 1.0}


def test_a_prediction_without_a_stamp_is_refused_and_not_added() -> None:
    f = feed()
    assert not f.offer("colour", Ranking("colour", "cup", (("cup", 0.9),)))
    assert len(f.vote) == 0 and f.last["colour"] == -math.inf


def test_the_scores_reach_the_vote() -> None:
    f = feed(fusion="scores")
    f.offer("colour", Stamped("colour", "cup", (("cup", 0.8), ("box", 0.2)), 1.0))
    f.offer("colour", Stamped("colour", "cup", (("cup", 0.6), ("box", 0.4)), 2.0))
    assert f.vote.mean_scores("colour") == pytest.approx({"cup": 0.7, "box": 0.3})


def test_a_prediction_the_vote_refuses_leaves_its_cue_stamp_as_it_was() -> None:
    f = feed()
    with pytest.raises(ValueError, match="stamp must be a finite number"):
        f.offer("orb", stamped("orb", "cup", math.inf))
    assert f.last["orb"] == -math.inf and len(f.vote) == 0
    assert f.offer("orb", stamped("orb", "cup", 1.0)) and len(f.vote) == 1  # a later good one is still taken


def test_a_new_session_empties_the_vote_and_forgets_the_stamps() -> None:
    f = feed()
    assert not f.start_session(None)  # no session yet, as before the first: nothing to forget
    assert f.start_session(0.0) and f.session == 0.0
    assert not f.start_session(0.0)  # the same session on the next tick
    cup = stamped("orb", "cup", 1.0)
    f.offer("orb", cup)
    assert not f.start_session(0.0) and len(f.vote) == 1
    assert f.start_session(5.0) and f.session == 5.0
    assert len(f.vote) == 0 and f.last["orb"] == -math.inf
    assert f.offer("orb", cup) and len(f.vote) == 1  # the same stamp counts again in the new session
    assert f.start_session(None) and len(f.vote) == 0  # the session ended
