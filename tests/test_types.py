"""The shared decision rule of every cue (types.decide_ranking) and the compact score rows (types.ScoreRow)."""

from __future__ import annotations

import pickle

import pytest

from ocular_skill.types import UNKNOWN, ScoreRow, decide_ranking


def test_best_clearly_ahead_wins_and_every_object_is_ranked():
    r = decide_ranking("orb", ["a", "b", "c"], [0.2, 0.6, 0.1], min_score=0.1, min_margin=0.1)
    assert r.label == "b" and [n for n, _ in r.scores] == ["b", "a", "c"] and r.cue == "orb"


def test_unknown_below_threshold_within_margin_on_a_tie_and_when_empty():
    assert decide_ranking("shape", ["a", "b"], [0.05, 0.0], 0.1, 0.0).label == UNKNOWN  # below min_score
    assert decide_ranking("shape", ["a", "b"], [0.5, 0.48], 0.1, 0.1).label == UNKNOWN  # 0.02 < 0.1 x 0.5
    assert decide_ranking("colour", ["b", "a"], [0.5, 0.5], 0.1, 0.0).label == UNKNOWN  # exact tie, no margin
    assert decide_ranking("orb", [], [], 0.1, 0.1) == decide_ranking("orb", [], [], 0.0, 0.0)
    assert decide_ranking("orb", [], [], 0.1, 0.1).label == UNKNOWN


def test_score_row_is_a_read_only_mapping_of_the_scores_it_was_given() -> None:
    ranking = decide_ranking("orb", ["b", "a", "c"], [0.2, 0.7, 0.1], 0.0, 0.0)
    row = ScoreRow(ranking.scores)
    assert dict(row) == {"a": 0.7, "b": 0.2, "c": 0.1} == dict(row.items())
    assert row["b"] == 0.2 and row.get("z", -1.0) == -1.0 and "c" in row and "z" not in row and len(row) == 3
    assert list(row) == ["a", "b", "c"]  # sorted by name, whatever the ranking's order
    with pytest.raises(KeyError):
        row["z"]
    assert ScoreRow({"a": 1.0}) == {"a": 1.0}  # Mapping equality with a dict
    assert pickle.loads(pickle.dumps(row)) == row


def test_score_rows_over_the_same_objects_share_one_names_tuple() -> None:
    one, two = ScoreRow({"x": 1.0, "y": 0.5}), ScoreRow([("y", 0.1), ("x", 0.2)])
    assert one._names is two._names
    with pytest.raises(ValueError, match="unique"):
        ScoreRow([("x", 1.0), ("x", 0.5)])


def test_a_joint_with_a_nan_confidence_is_not_confident():
    import numpy as np

    from ocular_skill.types import Skeleton

    skeleton = Skeleton(joints={"right_hand": np.array([0.1, 0.0, 1.2])},
                        confidence={"right_hand": float("nan")})
    assert skeleton.get("right_hand", min_confidence=0.5) is None
    assert skeleton.get("right_hand") is None  # not even at the default 0: nothing says it is a joint at all
    skeleton.confidence["right_hand"] = 0.5
    assert skeleton.get("right_hand", min_confidence=0.5) is not None
    skeleton.confidence["right_hand"] = 0.2
    assert skeleton.get("right_hand", min_confidence=0.5) is None
    del skeleton.confidence["right_hand"]  # no confidence given: confident
    assert skeleton.get("right_hand", min_confidence=0.5) is not None
