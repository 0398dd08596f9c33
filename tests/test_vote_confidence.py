"""``vote.fusion: confidence``: every cue's window-mean scores min-max normalised and scaled by how sure that cue is
on this query (vote._confident), fused with the calibrated weights; acceptance still on the raw fused score."""

from __future__ import annotations

import math

import pytest

from ocular_skill.config import VoteConfig, load_config
from ocular_skill.perception.calibration import Calibration, calibrates
from ocular_skill.perception.vote import Vote, _confident
from ocular_skill.types import UNKNOWN

FLAT_ORB = {"A": 0.0, "B": 0.3, "C": 0.25, "D": 0.25}  # votes spread over three objects: ORB is unsure
PEAKED_COLOUR = {"A": 0.9, "B": 0.3, "C": 0.1, "D": 0.1}  # one object stands out
CAL = Calibration(weights={"orb": 0.9, "colour": 0.1}, fused_thresholds={"orb+colour": dict.fromkeys("ABCD", 0.05)})


def test_confident_orb_by_entropy_squared() -> None:
    assert _confident("orb", {"A": 0.3, "B": 0.0, "C": 0.0}, "ABC") == {"A": 1.0, "B": 0.0, "C": 0.0}
    assert _confident("orb", {"A": 0.1, "B": 0.1}, "AB") == {"A": 0.0, "B": 0.0}  # all alike: nothing to say
    p = [0.3 / 0.8, 0.25 / 0.8, 0.25 / 0.8]
    sure = (1 + sum(x * math.log(x) for x in p) / math.log(4)) ** 2
    got = _confident("orb", FLAT_ORB, "ABCD")
    assert got == pytest.approx({"A": 0.0, "B": sure, "C": sure * 0.25 / 0.3, "D": sure * 0.25 / 0.3})
    assert _confident("shape", FLAT_ORB, "ABCD") == got  # 3D scores are shares of votes too
    assert _confident("orb", {"A": 0.2}, "AB") == {"A": 1.0, "B": 0.0}  # an object not scored counts 0
    assert _confident("orb", {"A": 0.4}, "A") == {"A": 0.4}  # one candidate: unchanged


def test_confident_colour_by_root_of_the_peaks_z() -> None:
    alone = _confident("colour", {"A": 0.8, "B": 0.2, "C": 0.2, "D": 0.2}, "ABCD")
    assert alone == pytest.approx({"A": 1.0, "B": 0.0, "C": 0.0, "D": 0.0})  # z = 1: one object alone
    v = list(PEAKED_COLOUR.values())
    mean = sum(v) / 4
    sd = math.sqrt(sum((x - mean) ** 2 for x in v) / 4)
    sure = math.sqrt((0.9 - mean) / (sd * math.sqrt(3)))
    assert _confident("colour", PEAKED_COLOUR, "ABCD") == pytest.approx(
        {"A": sure, "B": sure * 0.2 / 0.8, "C": 0.0, "D": 0.0})


def test_an_unsure_cue_gets_little_say() -> None:
    """Raw scores with ORB weighted 0.9 follow ORB's spread votes (B); confidence fusion follows colour's peak."""
    raw, sure = Vote(VoteConfig(min_frames=1)), Vote(VoteConfig(fusion="confidence", min_frames=1))
    for vote in (raw, sure):
        vote.add("orb", "B", 0.0, FLAT_ORB)
        vote.add("colour", "A", 0.0, PEAKED_COLOUR)
    assert raw.decide(calibration=CAL).label == "B"
    d = sure.decide(calibration=CAL)
    o, c = _confident("orb", FLAT_ORB, "ABCD"), _confident("colour", PEAKED_COLOUR, "ABCD")
    assert d.label == "A"
    assert d.scores == pytest.approx({k: 0.9 * o[k] + 0.1 * c[k] for k in "ABCD"})


def test_acceptance_stays_on_the_raw_fused_score() -> None:
    """The calibrated thresholds were measured on raw fused scores, so the winner's raw score must reach them."""
    vote = Vote(VoteConfig(fusion="confidence", min_frames=1))
    vote.add("orb", "B", 0.0, FLAT_ORB)
    vote.add("colour", "A", 0.0, PEAKED_COLOUR)  # raw S(A) = 0.9 x 0 + 0.1 x 0.9 = 0.09
    strict = Calibration(weights=CAL.weights, fused_thresholds={"orb+colour": {"A": 0.095}})
    d = vote.decide(calibration=strict)
    assert d.label == UNKNOWN
    assert "0.09 < 0.10" in d.reason
    loose = Calibration(weights=CAL.weights, fused_thresholds={"orb+colour": {"A": 0.09}})
    assert vote.decide(calibration=loose).label == "A"


def test_one_cue_or_no_calibration_is_plain_score_fusion() -> None:
    for cues in (("colour",), ("orb", "colour")):
        got, want = Vote(VoteConfig(fusion="confidence", min_frames=1)), Vote(VoteConfig(min_frames=1))
        for vote in (got, want):
            for cue in cues:
                vote.add(cue, "A", 0.0, FLAT_ORB if cue == "orb" else PEAKED_COLOUR)
        calibrations = (CAL, None) if len(cues) == 1 else (None,)  # no calibration: the configured weights, raw
        for cal in calibrations:
            assert got.decide(calibration=cal) == want.decide(calibration=cal)


def test_config(tmp_path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("vote:\n  fusion: confidence\n")
    cfg = load_config(path)
    assert cfg.vote.fusion == "confidence" and calibrates(cfg)
    with pytest.raises(ValueError, match="'confidence'"):
        VoteConfig(fusion="confident")  # type: ignore[arg-type]


CAL_ABC = Calibration(weights={"orb": 0.9, "colour": 0.1}, fused_thresholds={"orb+colour": dict.fromkeys("ABC", 0.05)})


def _decide_abc(orb: dict[str, float], colour: dict[str, float]):
    """The confidence fusion's decision on one ORB and one colour prediction (both naming A) under CAL_ABC."""
    vote = Vote(VoteConfig(fusion="confidence", min_frames=1))
    vote.add("orb", "A", 0.0, orb)
    vote.add("colour", "A", 0.0, colour)
    return vote.decide(calibration=CAL_ABC)


def test_the_decisions_confidence_is_the_raw_fused_score():
    """S' ranks; the confidence published (and recognition.decisive_confidence) stays on the raw scale."""
    d = _decide_abc({"A": 0.06, "B": 0.0, "C": 0.0}, {"A": 0.8, "B": 0.4, "C": 0.35})
    assert d.label == "A" and d.scores["A"] > 0.99
    assert d.confidence == pytest.approx(0.9 * 0.06 + 0.1 * 0.8) and not d.decisive(0.7)


def test_every_cue_flat_is_a_tie_not_nothing_named():
    vote = Vote(VoteConfig(fusion="confidence", min_frames=1))
    vote.add("orb", "A", 0.0, {"A": 0.6, "B": 0.6})
    vote.add("colour", "A", 0.0, {"A": 0.9, "B": 0.9})
    d = vote.decide(calibration=CAL)
    assert d.label == UNKNOWN and "tie" in d.reason


def test_the_relative_margin_is_judged_on_the_confidence_scores():
    """S'(A) - S'(B) = 0.015: below 0.1 x S'(A) = 0.020 (unknown), though above 0.1 x the raw S(A) = 0.013."""
    d = _decide_abc({"A": 0.06, "B": 0.053, "C": 0.0}, {"A": 0.8, "B": 0.79, "C": 0.1})
    assert d.label == UNKNOWN and "margin" in d.reason
