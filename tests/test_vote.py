"""The sliding-window weighted vote: thesis formula, window, unknown handling, thresholds, adaptive weights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import VoteConfig, load_config
from ocular_skill.perception.vote import CuePart, Decision, Vote
from ocular_skill.types import CUES, UNKNOWN

U = UNKNOWN


def feed(vote: Vote, cue: str, *runs: tuple[str, int], start: float = 0.0, rate: float = 30.0) -> float:
    """Add ``count`` predictions of ``label`` for every (label, count) run, in order; returns the next stamp."""
    t = start
    for label, count in runs:
        for _ in range(count):
            vote.add(cue, label, t)
            t += 1.0 / rate
    return t


BASE = VoteConfig(min_confidence=0.4, fusion="labels", window=30)
"""The worked examples below use the thesis' label fusion over 30 frames, with the threshold at 0.4 (the shipped
defaults: score fusion, window 15, threshold 0.5)."""


def cfg(**kw: object) -> VoteConfig:
    return dataclasses.replace(BASE, **kw)


def test_thesis_worked_example() -> None:
    """30 orb predictions (18 A, 9 B, 3 unknown) and 15 shape predictions (6 A, 9 B), weights 0.6 / 0.4.

    Only orb and shape are active and 0.6 + 0.4 = 1, so the weights are used as they are (thesis formula):
      A = 0.6 * 18/30 + 0.4 * 6/15 = 0.36 + 0.16 = 0.52
      B = 0.6 *  9/30 + 0.4 * 9/15 = 0.18 + 0.24 = 0.42
    A wins; 0.52 >= min_confidence 0.40 and the margin 0.10 equals min_margin 0.10 (at the threshold passes).
    """
    vote = Vote(BASE)
    feed(vote, "orb", ("A", 18), ("B", 9), (U, 3))
    feed(vote, "shape", ("A", 6), ("B", 9), rate=15.0)
    d = vote.decide()
    assert d.label == "A"
    assert d.confidence == pytest.approx(0.52)
    assert d.scores == pytest.approx({"A": 0.52, "B": 0.42})
    assert UNKNOWN not in d.scores
    assert d.n_frames == 45
    assert d.parts["orb"] == CuePart("orb", "A", pytest.approx(0.6), 30, pytest.approx(0.6))
    assert d.parts["shape"] == CuePart("shape", "B", pytest.approx(0.6), 15, pytest.approx(0.4))
    assert d.parts["colour"] == CuePart("colour", UNKNOWN, 0.0, 0, 0.0)
    assert set(d.parts) == set(CUES)
    assert d.decisive(0.5) and not d.decisive(0.8)
    assert d.stamp == pytest.approx(29 / 30)


def test_window_drops_oldest_per_cue() -> None:
    """Window 30: B then 29 A gives A = 29/30; the 31st prediction (A) evicts the B, so A = 30/30.

    The shape window is independent: its 2 predictions stay while orb's window turns over.
    """
    vote = Vote(cfg(min_margin=0.0))
    feed(vote, "orb", ("B", 1), ("A", 29))
    assert vote.decide().scores == pytest.approx({"A": 29 / 30, "B": 1 / 30})
    vote.add("orb", "A", 2.0)
    d = vote.decide()
    assert d.scores == pytest.approx({"A": 1.0})
    assert d.parts["orb"].n == 30
    feed(vote, "shape", ("B", 2))
    feed(vote, "orb", ("A", 40), start=3.0)
    d = vote.decide()
    assert (d.parts["orb"].n, d.parts["shape"].n) == (30, 2)
    # A = 0.6 * 30/30 + 0.4 * 0/2 = 0.6 ; B = 0.6 * 0 + 0.4 * 2/2 = 0.4
    assert d.scores == pytest.approx({"A": 0.6, "B": 0.4})
    assert len(vote) == 32


def test_unknown_heavy_window_is_unknown() -> None:
    """30 orb predictions, 10 A and 20 unknown: A = 10/30 = 0.33 < 0.40 -> UNKNOWN (unknowns count in n)."""
    vote = Vote(BASE)
    feed(vote, "orb", ("A", 10), (U, 20))
    d = vote.decide()
    assert d.label == UNKNOWN and d.confidence == 0.0
    assert d.scores == pytest.approx({"A": 1 / 3})
    assert d.reason == "best 'A' 0.33 < 0.40"
    assert d.parts["orb"].label == UNKNOWN and d.parts["orb"].frequency == pytest.approx(2 / 3)
    assert not d.decisive(0.0)


def test_score_at_min_confidence_passes() -> None:
    """12 A of 30 gives A = 12/30 = 0.40, exactly min_confidence: decided (float rounding tolerated)."""
    vote = Vote(BASE)
    feed(vote, "orb", ("A", 12), (U, 18))
    d = vote.decide()
    assert d.label == "A" and d.confidence == pytest.approx(0.4)
    vote.add("orb", U, 2.0)  # evicts an A: 11/30 = 0.37 < 0.40
    assert vote.decide().reason == "best 'A' 0.37 < 0.40"


def test_unknown_never_wins() -> None:
    """Unknown is the most frequent label (20 of 30) yet the answer is A (10/30) when thresholds allow it."""
    vote = Vote(cfg(min_confidence=0.0, min_margin=0.0))
    feed(vote, "orb", ("A", 10), (U, 20))
    d = vote.decide()
    assert d.label == "A" and d.confidence == pytest.approx(1 / 3)


def test_only_unknowns() -> None:
    vote = Vote(cfg(min_confidence=0.0, min_margin=0.0))
    feed(vote, "orb", (U, 30))
    feed(vote, "shape", (U, 10))
    d = vote.decide()
    assert d.label == UNKNOWN and d.scores == {} and d.reason == "only unknown predictions"


def test_margin_rule() -> None:
    """Worked example (A 0.52, B 0.42, margin 0.10) with min_margin 0.15 -> UNKNOWN."""
    vote = Vote(cfg(min_margin=0.15))
    feed(vote, "orb", ("A", 18), ("B", 9), (U, 3))
    feed(vote, "shape", ("A", 6), ("B", 9))
    d = vote.decide()
    assert d.label == UNKNOWN
    assert d.reason == "'A' 0.52 vs 'B' 0.42: margin 0.10 < 0.15"
    assert d.scores == pytest.approx({"A": 0.52, "B": 0.42})


def test_tie_is_unknown_even_without_margin() -> None:
    vote = Vote(cfg(min_margin=0.0, min_confidence=0.0))
    feed(vote, "orb", ("A", 5), ("B", 5))
    d = vote.decide()
    assert d.label == UNKNOWN and d.reason == "'A' 0.50 vs 'B' 0.50: tie"


def test_min_frames() -> None:
    """4 predictions < min_frames 5 -> UNKNOWN even though all say A; the 5th decides."""
    vote = Vote(BASE)
    d = vote.decide()
    assert d.label == UNKNOWN and d.reason == "no predictions yet" and d.n_frames == 0 and d.stamp is None
    feed(vote, "orb", ("A", 2))
    feed(vote, "shape", ("A", 2))
    d = vote.decide()
    assert d.label == UNKNOWN and d.reason == "4 predictions < min_frames 5" and d.n_frames == 4
    vote.add("colour", "A", 1.0)
    d = vote.decide()
    assert d.label == "A" and d.confidence == pytest.approx(1.0) and d.n_frames == 5


def test_three_cues_weights_normalised() -> None:
    """Weights 0.6 / 0.4 / 0.4 over three active cues sum to 1.4, so v = 3/7, 2/7, 2/7.

    orb 10: 8 A, 2 B; colour 10: 5 A, 5 B; shape 5: 1 A, 4 B.
      A = (0.6 * 0.8 + 0.4 * 0.5 + 0.4 * 0.2) / 1.4 = (0.48 + 0.20 + 0.08) / 1.4 = 0.76 / 1.4 = 0.542857
      B = (0.6 * 0.2 + 0.4 * 0.5 + 0.4 * 0.8) / 1.4 = (0.12 + 0.20 + 0.32) / 1.4 = 0.64 / 1.4 = 0.457143
    Margin 0.0857: UNKNOWN at min_margin 0.10, A at 0.05. Weights x10 give the same scores.
    """

    def run(c: VoteConfig) -> Decision:
        vote = Vote(c)
        feed(vote, "orb", ("A", 8), ("B", 2))
        feed(vote, "colour", ("A", 5), ("B", 5))
        feed(vote, "shape", ("A", 1), ("B", 4))
        return vote.decide()

    expected = {"A": 0.76 / 1.4, "B": 0.64 / 1.4}
    d = run(BASE)
    assert d.scores == pytest.approx(expected)
    assert d.label == UNKNOWN and d.reason == "'A' 0.54 vs 'B' 0.46: margin 0.09 < 0.10"
    assert d.parts["orb"].weight == pytest.approx(3 / 7) and d.parts["colour"].weight == pytest.approx(2 / 7)
    d = run(cfg(min_margin=0.05))
    assert d.label == "A" and d.confidence == pytest.approx(0.76 / 1.4)
    d = run(cfg(weight_orb=6.0, weight_colour=4.0, weight_shape=4.0))
    assert d.scores == pytest.approx(expected)


def test_cue_without_entries_drops_out() -> None:
    """orb 10: 7 A, 3 B; colour 10: 4 A, 6 B; shape has nothing, so its 0.4 is not in the denominator.

      A = (0.6 * 0.7 + 0.4 * 0.4) / (0.6 + 0.4) = 0.42 + 0.16 = 0.58
      B = (0.6 * 0.3 + 0.4 * 0.6) / 1.0       = 0.18 + 0.24 = 0.42
    (Dividing by all three weights, 1.4, would give A = 0.414 and B = 0.30 instead.)
    """
    vote = Vote(BASE)
    feed(vote, "orb", ("A", 7), ("B", 3))
    feed(vote, "colour", ("A", 4), ("B", 6))
    d = vote.decide()
    assert d.scores == pytest.approx({"A": 0.58, "B": 0.42})
    assert d.label == "A" and d.confidence == pytest.approx(0.58)
    assert d.parts["shape"].n == 0 and d.parts["shape"].weight == 0.0


def test_zero_weight_cue_alone_decides_nothing() -> None:
    vote = Vote(cfg(weight_colour=0.0))
    feed(vote, "colour", ("A", 10))
    d = vote.decide()
    assert d.label == UNKNOWN and "no weighted cue" in d.reason and d.scores == {"A": 0.0}


def _adaptive_votes(c: VoteConfig) -> Vote:
    """book is textured (ORB sees it), mug texture-poor (ORB says unknown, colour and shape see it)."""
    vote = Vote(c)
    feed(vote, "orb", ("book", 27), (U, 3))
    feed(vote, "colour", ("book", 4), ("mug", 16))
    feed(vote, "shape", ("book", 2), ("mug", 8))
    return vote


ADAPTIVE = {"weight_orb": 0.5, "weight_colour": 0.25, "weight_shape": 0.25}


def test_adaptive_weights_flip_decision() -> None:
    """Weights 0.5 / 0.25 / 0.25 (sum 1), textured_keypoints 100, book 200 keypoints, mug 0.

    freq: orb book 27/30 = 0.9, mug 0; colour book 0.2, mug 0.8; shape book 0.2, mug 0.8.
    Fixed weights:   book = 0.5*0.9 + 0.25*0.2 + 0.25*0.2 = 0.55 ; mug = 0 + 0.25*0.8 + 0.25*0.8 = 0.40 -> book
    Adaptive: book t = min(1, 200/100) = 1 -> configured weights, 0.55 again.
              mug t = 0 -> w_orb = 0; colour = shape = 0.25 + 1 * 0.5 * 0.25/0.5 = 0.5
              mug = 0.5*0.8 + 0.5*0.8 = 0.80 -> mug (margin 0.25)
    """
    texture = {"book": 200.0, "mug": 0.0}
    fixed = _adaptive_votes(cfg(**ADAPTIVE)).decide(texture)
    assert fixed.label == "book" and fixed.scores == pytest.approx({"book": 0.55, "mug": 0.40})
    adaptive = _adaptive_votes(cfg(adaptive=True, **ADAPTIVE)).decide(texture)
    assert adaptive.label == "mug" and adaptive.scores == pytest.approx({"book": 0.55, "mug": 0.80})


def test_adaptive_partial_texture_and_missing_objects() -> None:
    """mug with 50 keypoints: t = 0.5 -> w_orb = 0.25, colour = shape = 0.25 + 0.5*0.5*0.5 = 0.375 (sum 1).

      mug = 0.25*0 + 0.375*0.8 + 0.375*0.8 = 0.60 ; book absent from texture -> configured weights, 0.55.
    Margin 0.05 < 0.10 -> UNKNOWN. Without texture both use the configured weights (mug 0.40).
    """
    vote = _adaptive_votes(cfg(adaptive=True, **ADAPTIVE))
    assert vote.weights_for("mug", {"mug": 50}) == pytest.approx({"orb": 0.25, "colour": 0.375, "shape": 0.375})
    d = vote.decide({"mug": 50})
    assert d.scores == pytest.approx({"book": 0.55, "mug": 0.60})
    assert d.label == UNKNOWN and d.reason == "'mug' 0.60 vs 'book' 0.55: margin 0.05 < 0.10"
    assert vote.decide(None).scores == pytest.approx({"book": 0.55, "mug": 0.40})
    assert vote.decide({"mug": np.float32(0.0)}).label == "mug"  # numpy numbers are accepted


def test_adaptive_normalises_over_active_cues() -> None:
    """Thesis weights 0.6 / 0.4 (colour 0.4) but no colour predictions; mug has no keypoints.

    mug weights: orb 0, colour 0.4 + 0.6*0.4/0.8 = 0.7, shape 0.7; active orb+shape -> shape alone (0.7/0.7).
    orb 30: 30 unknown; shape 10: 7 mug, 3 cup.  mug = 7/10 = 0.70; cup (not in texture) = 0.4*0.3/1.0 = 0.12.
    """
    vote = Vote(cfg(adaptive=True))
    feed(vote, "orb", (U, 30))
    feed(vote, "shape", ("mug", 7), ("cup", 3))
    d = vote.decide({"mug": 0})
    assert d.scores == pytest.approx({"mug": 0.70, "cup": 0.12})
    assert d.label == "mug"
    assert Vote(cfg()).weights_for("mug", {"mug": 0}) == {"orb": 0.6, "colour": 0.4, "shape": 0.4}


def test_known_objects_from_texture_listed() -> None:
    vote = Vote(cfg(adaptive=True))
    feed(vote, "orb", ("A", 10))
    d = vote.decide({"A": 300, "B": 300})
    assert d.scores == pytest.approx({"A": 1.0, "B": 0.0}) and d.label == "A"
    assert d.reason == "'A' 1.00 vs 'B' 0.00"


def test_reset() -> None:
    vote = Vote(BASE)
    feed(vote, "orb", ("A", 10))
    assert vote.decide().label == "A"
    vote.reset()
    assert len(vote) == 0 and vote.decide().reason == "no predictions yet"


def test_bad_input_raises() -> None:
    vote = Vote(BASE)
    with pytest.raises(ValueError, match=r"'sift'.*orb, colour, shape"):
        vote.add("sift", "A", 0.0)
    with pytest.raises(ValueError, match="'2d'"):
        vote.counts("2d")
    with pytest.raises(ValueError, match="label"):
        vote.add("orb", "", 0.0)
    with pytest.raises(ValueError, match="stamp"):
        vote.add("orb", "A", float("nan"))
    with pytest.raises(ValueError, match=r"texture\['A'\]"):
        vote.decide({"A": -1.0})
    with pytest.raises(TypeError, match="VoteConfig"):
        Vote({"window": 30})  # type: ignore[arg-type]
    assert len(vote) == 0


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"window": 0}, "window"),
        ({"weight_orb": -0.1}, "weight_orb"),
        ({"weight_orb": 0.0, "weight_colour": 0.0, "weight_shape": 0.0}, "at least one"),
        ({"textured_keypoints": 0}, "textured_keypoints"),
        ({"min_confidence": 1.5}, "min_confidence"),
        ({"min_margin": -0.1}, "min_margin"),
        ({"min_frames": 91}, "min_frames"),
    ],
)
def test_config_validation(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cfg(**kw)


def test_config_validation_through_yaml(tmp_path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("vote:\n  window: 0\n")
    with pytest.raises(ValueError, match=r"vote\.window"):
        load_config(path)


def test_label_fusion_default_needs_more_than_one_cue():
    """Default weights normalise to orb 0.6/1.4 = 0.43, colour and shape 0.29 each: with label fusion ORB alone
    (0.43) stays below the 0.5 threshold, so an unknown object that only ORB mistakes for 'A' is not reported;
    ORB + shape (0.71) is."""
    vote = Vote(VoteConfig(fusion="labels"))
    for i in range(30):
        vote.add("orb", "A", i / 30)
        vote.add("colour", UNKNOWN, i / 30)
    for i in range(15):
        vote.add("shape", "B", i / 15)
    assert vote.decide().label == UNKNOWN
    vote.reset()
    for i in range(30):
        vote.add("orb", "A", i / 30)
        vote.add("colour", UNKNOWN, i / 30)
        vote.add("shape", "A", i / 30)
    d = vote.decide()
    assert d.label == "A" and d.confidence == pytest.approx(1.0 / 1.4)


# ------------------------------------------------------------------------------------------- score fusion
SCORES = VoteConfig(fusion="scores", min_margin=0.1, min_frames=1)
"""Score fusion with the default weights (orb 0.6, colour 0.4, shape 0.4) and thresholds."""


def test_score_fusion_means_each_cues_scores_over_its_window() -> None:
    """Two orb frames (A 0.2 / B 0.1, then A 0.4 / B 0.0) and one colour frame (A 0.5, B 0.9):
    m_orb = {A 0.3, B 0.05}, m_colour = {A 0.5, B 0.9}; weights 0.6 / 0.4 over the two active cues:
      S(A) = 0.6 * 0.3 + 0.4 * 0.5 = 0.38,  S(B) = 0.6 * 0.05 + 0.4 * 0.9 = 0.39.
    B wins by 0.01 < 0.1 x 0.39: unknown on the relative margin. A third orb frame (A 0.6) makes
    m_orb(A) = 0.4, S(A) = 0.44 vs S(B) = 0.6 * 0.1 / 3 + 0.36 = 0.38: A leads by 0.06 >= 0.044."""
    vote = Vote(SCORES)
    vote.add("orb", "A", 0.0, {"A": 0.2, "B": 0.1})
    vote.add("orb", UNKNOWN, 0.1, {"A": 0.4, "B": 0.0})
    vote.add("colour", "B", 0.1, (("B", 0.9), ("A", 0.5)))
    d = vote.decide()
    assert d.scores == pytest.approx({"A": 0.38, "B": 0.39})
    assert d.label == UNKNOWN and "margin" in d.reason
    vote.add("orb", "A", 0.2, {"A": 0.6, "B": 0.0})
    d = vote.decide()
    assert d.scores == pytest.approx({"A": 0.44, "B": 0.38})
    assert d.label == "A" and d.confidence == pytest.approx(0.44)
    assert vote.mean_scores("orb") == pytest.approx({"A": 0.4, "B": 0.1 / 3})
    assert d.parts["orb"].weight == pytest.approx(0.6) and d.parts["colour"].weight == pytest.approx(0.4)


def test_score_fusion_uncalibrated_threshold_is_the_cues_own_weighted() -> None:
    """Without a calibration the winner needs sum v_c min_c: orb 0.6 x 0.05 + colour 0.4 x 0.5 = 0.23 with both
    cues active (matching defaults); colour alone needs 0.5."""
    vote = Vote(SCORES)
    vote.add("orb", "A", 0.0, {"A": 0.05, "B": 0.0})
    vote.add("colour", "A", 0.0, {"A": 0.44, "B": 0.1})  # S(A) = 0.03 + 0.176 = 0.206 < 0.23
    d = vote.decide()
    assert d.label == UNKNOWN and "< 0.23" in d.reason
    vote.reset()
    vote.add("colour", "A", 0.0, {"A": 0.5, "B": 0.1})
    assert vote.decide().label == "A"  # colour alone: 0.5 >= 0.5
    vote.reset()
    vote.add("colour", "A", 0.0, {"A": 0.49, "B": 0.1})
    assert vote.decide().label == UNKNOWN


def test_prediction_without_scores_counts_for_its_label() -> None:
    """An old-style prediction (label only) is score 1 for its label: with label fusion's test window it agrees."""
    vote = Vote(SCORES)
    feed(vote, "orb", ("A", 3), (U, 1))
    assert vote.mean_scores("orb") == pytest.approx({"A": 0.75})
    assert vote.decide().label == "A"


def test_score_fusion_with_a_calibration() -> None:
    """Calibrated weights replace the configured ones (renormalised over the active cues) and the winner's own
    threshold for the active cues replaces the fallback."""
    from ocular_skill.perception.calibration import Calibration

    cal = Calibration(
        weights={"orb": 0.2, "colour": 0.8, "shape": 0.0},
        fused_thresholds={"orb+colour": {"A": 0.5, "B": 0.2}, "colour": {"A": 0.6}},
    )
    vote = Vote(SCORES)
    vote.add("orb", "A", 0.0, {"A": 0.5, "B": 0.0})
    vote.add("colour", "A", 0.0, {"A": 0.5, "B": 0.1})  # S(A) = 0.2 x 0.5 + 0.8 x 0.5 = 0.5, S(B) = 0.08
    d = vote.decide(calibration=cal)
    assert d.scores == pytest.approx({"A": 0.5, "B": 0.08})
    assert d.label == "A" and d.parts["colour"].weight == pytest.approx(0.8)
    tighter = Calibration(weights=cal.weights, fused_thresholds={"orb+colour": {"A": 0.51}})
    d = vote.decide(calibration=tighter)
    assert d.label == UNKNOWN and "calibrated threshold" in d.reason
    vote.reset()
    vote.add("colour", "A", 0.0, {"A": 0.55, "B": 0.1})  # colour alone: A's own colour threshold 0.6
    assert vote.decide(calibration=cal).label == UNKNOWN
    # an object without a calibrated threshold falls back to the weighted cue thresholds (colour 0.5)
    vote.reset()
    vote.add("colour", "B", 0.0, {"A": 0.1, "B": 0.55})
    assert vote.decide(calibration=cal).label == "B"
    # label fusion ignores the calibration
    labels = Vote(VoteConfig(fusion="labels", min_frames=1))
    labels.add("colour", "A", 0.0, {"A": 0.01})
    assert labels.decide(calibration=tighter).label == "A"


def test_a_one_view_winner_needs_its_colour_level_and_no_margin() -> None:
    """A (learned from one view: it has a colour level) is judged by its window-mean colour score against that
    level instead of by the relative margin; a tie still rejects, and so does its fused threshold; B (real held-out
    views: no colour level) keeps the margin, and so does A while the colour cue has no predictions."""
    from ocular_skill.perception.calibration import Calibration

    thresholds = {"orb+colour": {"A": 0.3, "B": 0.3}, "orb": {"A": 0.3}}
    cal = Calibration(weights={"orb": 0.5, "colour": 0.5}, fused_thresholds=thresholds, colour_levels={"A": 0.6})
    plain = dataclasses.replace(cal, colour_levels={})
    vote = Vote(SCORES)
    vote.add("orb", "A", 0.0, {"A": 0.4, "B": 0.5})
    vote.add("colour", "A", 0.0, {"A": 0.6, "B": 0.45})  # S(A) = 0.5, S(B) = 0.475: lead 0.025 < 0.1 x 0.5
    assert vote.decide(calibration=plain).label == UNKNOWN  # the margin
    d = vote.decide(calibration=cal)  # colour 0.6 is A's level exactly: taken with its lead of 0.025
    assert d.label == "A" and d.confidence == pytest.approx(0.5) and "colour 0.60 >= 0.60" in d.reason
    d = vote.decide(calibration=dataclasses.replace(cal, colour_levels={"A": 0.61}))
    assert d.label == UNKNOWN and "one-view colour level" in d.reason  # just below its level
    vote.reset()
    vote.add("orb", "A", 0.0, {"A": 0.9, "B": 0.1})
    vote.add("colour", "A", 0.0, {"A": 0.5, "B": 0.1})  # S(A) = 0.7, a clear lead, but colour 0.5 < 0.6
    assert vote.decide(calibration=plain).label == "A"
    assert vote.decide(calibration=cal).label == UNKNOWN
    d = vote.decide(calibration=dataclasses.replace(cal, fused_thresholds={}))  # the global fallback threshold too
    assert d.label == UNKNOWN and "one-view colour level" in d.reason
    vote.reset()
    vote.add("orb", "A", 0.0, {"A": 0.5, "B": 0.25})
    vote.add("colour", "A", 0.0, {"A": 0.75, "B": 1.0})  # S(A) = S(B) = 0.625 exactly, A's colour above 0.6
    d = vote.decide(calibration=cal)
    assert d.label == UNKNOWN and d.reason.endswith(": tie")
    vote.reset()
    vote.add("orb", "A", 0.0, {"A": 0.0, "B": 0.4})
    vote.add("colour", "A", 0.0, {"A": 0.9, "B": 0.62})  # B 0.51 vs A 0.45: lead 0.06 >= 0.051
    assert vote.decide(calibration=cal).label == "B"
    vote.reset()
    vote.add("orb", "A", 0.0, {"A": 0.0, "B": 0.4})
    vote.add("colour", "A", 0.0, {"A": 0.92, "B": 0.58})  # B 0.49 vs A 0.46: lead 0.03 < 0.049
    assert vote.decide(calibration=cal).label == UNKNOWN  # B has no colour level: the margin
    vote.reset()
    vote.add("orb", "A", 0.0, {"A": 0.5, "B": 0.1})  # no colour predictions: A by the margin (0.4 >= 0.05)
    assert vote.decide(calibration=cal).label == "A"
    vote.add("colour", "A", 1.0, {"A": 0.4, "B": 0.0})  # now colour is active, and 0.4 < 0.6
    assert vote.decide(calibration=cal).label == UNKNOWN
    vote.reset()
    vote.add("orb", "A", 0.0, {"A": 0.2, "B": 0.19})
    vote.add("colour", "A", 0.0, {"A": 0.7, "B": 0.0})  # S(A) = 0.45 above its colour level, lead 0.355
    tight = dataclasses.replace(cal, fused_thresholds={"orb+colour": {"A": 0.46}})
    assert vote.decide(calibration=cal).label == "A"
    d = vote.decide(calibration=tight)
    assert d.label == UNKNOWN and "calibrated threshold" in d.reason
    labels = Vote(VoteConfig(fusion="labels", min_frames=1))  # label fusion has no colour level
    labels.add("colour", "A", 0.0, {"A": 0.1})
    assert labels.decide(calibration=cal).label == "A"


@pytest.mark.parametrize(
    "scores, match",
    [
        ({"A": 1.5}, r"score of 'A' must be a finite number in \[0, 1\]"),
        ({"A": float("nan")}, "finite number"),
        ({UNKNOWN: 0.5}, "must name learned objects"),
        (42, "must map object name"),
    ],
)
def test_bad_scores_raise(scores: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Vote(SCORES).add("orb", "A", 0.0, scores)  # type: ignore[arg-type]


def test_add_ranking_and_bad_calibration() -> None:
    from ocular_skill.types import Ranking

    vote = Vote(SCORES)
    vote.add_ranking(Ranking("colour", "A", (("A", 0.9), ("B", 0.2))), 0.0)
    assert vote.decide().label == "A"
    with pytest.raises(ValueError, match="expected a Ranking"):
        vote.add_ranking("A", 0.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="calibration must be a Calibration"):
        vote.decide(calibration={"weights": {}})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fusion"):
        VoteConfig(fusion="mean")  # type: ignore[arg-type]


@pytest.mark.parametrize("fusion", ["scores", "labels"])
@pytest.mark.parametrize("adaptive", [False, True])
def test_window_summaries_follow_every_add_evict_and_reset(fusion: str, adaptive: bool) -> None:
    """The per-cue window digest ``decide`` reuses between ticks (issue 12) is rebuilt on every change: after each
    add (window full or not, with and without scores, same or different objects scored), each reset, and a caller
    editing what ``mean_scores`` returned, the decision is the one a fresh vote fed the same history gives."""
    rng = np.random.default_rng(5)
    config = dataclasses.replace(SCORES, window=6, fusion=fusion, adaptive=adaptive)
    vote, history = Vote(config), []
    texture = {"A": 40.0, "B": 3.0, "C": 12.0}
    for step in range(160):
        if step in (70, 71):
            vote.reset()
            history = []
        cue = CUES[int(rng.integers(len(CUES)))]
        names = [n for n in "ABC" if rng.random() < 0.7] if step % 4 else ["A", "B", "C"]
        scores = None if rng.random() < 0.2 else {n: float(rng.random()) for n in names}
        label = str(rng.choice(names)) if names and rng.random() < 0.8 else UNKNOWN
        vote.add(cue, label, step / 30.0, scores)
        history.append((cue, label, step / 30.0, scores))
        vote.mean_scores(cue).clear()  # a copy: the cached digest is not the caller's
        fresh = Vote(config)
        for args in history:
            fresh.add(*args)
        for tex in (None, texture):
            got, want = vote.decide(tex), fresh.decide(tex)
            assert got == want, step  # every field: label, confidence, scores, parts, n_frames, reason, stamp
        assert all(vote.mean_scores(c) == fresh.mean_scores(c) for c in CUES)
