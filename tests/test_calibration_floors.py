"""Cue floors of objects with real held-out views: the ORB floor from real held-out views and their synthetic
sightings (when the weights give ORB nothing), the colour floor from impostors, the vote's veto, the held-out
views' sightings ranked in their own fold, and how many sightings each learned view keeps."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import OcularConfig, VoteConfig
from ocular_skill.perception.calibration import SIGHTING_FLOOR, Calibration, calibrate
from ocular_skill.perception.held_out import HeldOut, held_out_scores
from ocular_skill.perception.pipeline import sightings_per_view, wants_sightings
from ocular_skill.perception.vote import Vote
from ocular_skill.store import ObjectModel
from ocular_skill.types import UNKNOWN, Ranking, Sighting, ViewDescriptors

# ORB ranks every held-out view wrong, colour every one right: the weights give ORB nothing
HELD = [HeldOut("A", {"orb": {"A": 0.2, "B": 0.9}, "colour": {"A": 0.9, "B": 0.2}}),
        HeldOut("A", {"orb": {"A": 0.3, "B": 0.8}, "colour": {"A": 0.8, "B": 0.1}}),
        HeldOut("B", {"orb": {"A": 0.9, "B": 0.1}, "colour": {"A": 0.1, "B": 0.9}}),
        HeldOut("B", {"orb": {"A": 0.8, "B": 0.2}, "colour": {"A": 0.2, "B": 0.7}})]
SEEN = [HeldOut("A", {"orb": {"A": v, "B": 0.0}, "colour": {"A": 0.5, "B": 0.0}}, True) for v in (0.1, 0.3, 0.5)] + [
    HeldOut("B", {"orb": {"A": 0.0, "B": v}, "colour": {"A": 0.0, "B": 0.5}}, True) for v in (0.4, 0.6)]
IMPOSTORS = [HeldOut("A", {"orb": {"B": 0.9}, "colour": {"B": 0.5}}),
             HeldOut("B", {"orb": {"A": 0.9}, "colour": {"A": 0.6}})]


def test_orb_floor_is_the_lower_of_the_real_minimum_and_a_share_of_the_sightings_median() -> None:
    """A: min(real 0.2, 0.5 x median 0.3) = 0.15; B: min(real 0.1, 0.5 x 0.5) = 0.1. The held-out sightings set
    no threshold and rate no weights; without them, no ORB floor."""
    cal = calibrate(HELD, VoteConfig(), IMPOSTORS, SEEN)
    assert cal.weights["orb"] == pytest.approx(0.0) and SIGHTING_FLOOR == 0.5
    assert cal.floors["orb"] == pytest.approx({"A": 0.15, "B": 0.1})
    assert cal.summary()["floors"] == cal.floors
    without = calibrate(HELD, VoteConfig(), IMPOSTORS)
    assert "orb" not in without.floors  # no sightings: nothing says what a view seen otherwise scores
    assert dataclasses.replace(without, floors={}) == dataclasses.replace(cal, floors={})
    assert calibrate(HELD, VoteConfig(), (), SEEN).floors == {"orb": pytest.approx({"A": 0.15, "B": 0.1})}


def test_colour_floor_is_the_best_impostor_less_the_vote_margin_capped_by_the_real_minimum() -> None:
    """A: min((1 - min_margin 0.1) x impostor 0.6, real 0.8) = 0.54; B: min(0.9 x 0.5, real 0.7) = 0.45. An
    impostor as close as the object's own views leaves the lowest real held-out view its floor; no impostors or
    no real held-out views, no colour floor."""
    assert calibrate(HELD, VoteConfig(), IMPOSTORS, SEEN).floors["colour"] == pytest.approx({"A": 0.54, "B": 0.45})
    wide = calibrate(HELD, VoteConfig(min_margin=0.2), IMPOSTORS).floors["colour"]
    assert wide == pytest.approx({"A": 0.48, "B": 0.4})
    close = calibrate(HELD, VoteConfig(), [*IMPOSTORS, HeldOut("B", {"colour": {"A": 0.95}})])
    assert close.floors["colour"] == pytest.approx({"A": 0.8, "B": 0.45})  # 0.9 x 0.95 is above A's real 0.8
    assert "colour" not in calibrate(HELD, VoteConfig(), (), SEEN).floors
    sightings_only = [HeldOut(h.object, h.scores, True) for h in HELD]
    assert "colour" not in calibrate(sightings_only, VoteConfig(), IMPOSTORS).floors


def test_no_orb_floor_when_orb_has_weight_and_none_for_one_view_objects() -> None:
    right = [HeldOut(h.object, {c: {o: 1.0 - v for o, v in h.scores[c].items()} for c in ("orb", "colour")})
             for h in HELD]  # now ORB ranks them right, colour wrong
    assert calibrate(right, VoteConfig(), IMPOSTORS, SEEN).weights["orb"] > 0
    assert "orb" not in calibrate(right, VoteConfig(), IMPOSTORS, SEEN).floors
    one_view = [HeldOut("C", {"orb": {"C": 0.9}, "colour": {"C": 0.9}}, True)]  # a one-view object's sightings
    cal = calibrate(HELD + one_view, VoteConfig(), IMPOSTORS + [HeldOut("A", {"colour": {"C": 0.9}})], SEEN)
    assert set(cal.floors["colour"]) == {"A", "B"} and set(cal.floors["orb"]) == {"A", "B"}


def _vote(orb: dict[str, float] | None, colour: dict[str, float]) -> Vote:
    vote = Vote(VoteConfig(min_frames=1, window=1))
    if orb is not None:
        vote.add("orb", "A", 0.0, orb)
    vote.add("colour", "A", 0.0, colour)
    return vote


def test_the_vote_rejects_a_winner_below_its_floors() -> None:
    cal = Calibration(weights={"orb": 0.0, "colour": 1.0, "shape": 0.0},
                      fused_thresholds={"orb+colour": {"A": 0.1, "B": 0.1}, "colour": {"A": 0.1, "B": 0.1}},
                      floors={"orb": {"A": 0.15}, "colour": {"A": 0.5}})
    d = _vote({"A": 0.1, "B": 0.0}, {"A": 0.9, "B": 0.1}).decide(calibration=cal)
    assert d.label == UNKNOWN and "orb 0.10 < 0.15 (its orb floor)" in d.reason
    assert _vote({"A": 0.2, "B": 0.0}, {"A": 0.9, "B": 0.1}).decide(calibration=cal).label == "A"
    assert _vote(None, {"A": 0.9, "B": 0.1}).decide(calibration=cal).label == "A"  # ORB not active: no ORB floor
    d = _vote({"A": 0.2, "B": 0.0}, {"A": 0.45, "B": 0.04}).decide(calibration=cal)
    assert d.label == UNKNOWN and "its colour floor" in d.reason
    assert _vote({"A": 0.1, "B": 0.0}, {"A": 0.9, "B": 0.1}).decide(
        calibration=dataclasses.replace(cal, floors={})).label == "A"


def _view(k: int) -> ViewDescriptors:
    return ViewDescriptors(orb=np.zeros((4, 32), np.uint8), colour=np.zeros(128, np.float32),
                           shape=np.zeros((0, 33), np.float32), shape_kind="fpfh", n_points=0, stamp=float(k))


class _Recorder:
    """A stand-in recogniser: scores every object it holds 0.5; records, per sighting ranked, the view it is of
    (its ORB bytes) and the stamps of the views of "a" it held."""

    def __init__(self, log: list) -> None:
        self.log = log
        self.a: list[float] = []
        self.held: list[str] = []

    def refresh(self, store) -> bool:
        models = dict(store.items())
        self.held = sorted(models)
        self.a = [v.stamp for v in models["a"].views]
        return True

    def rank_2d(self, f2d):
        if isinstance(f2d, Sighting):
            self.log.append((int(f2d.orb[0, 0]), sorted(self.a)))
        scores = tuple((name, 0.5) for name in self.held)
        return Ranking("orb", UNKNOWN, scores), Ranking("colour", UNKNOWN, scores)

    def rank_3d(self, f3d):
        return Ranking("shape", UNKNOWN, ())


def test_held_out_sightings_are_ranked_in_the_fold_that_holds_out_their_view() -> None:
    """Two sightings per view of a (view-major); b has none: each sighting is ranked by the index of the fold
    that held out its view, so without that view; without a list to fill, none is ranked."""
    seen = [Sighting(np.full((1, 32), i, np.uint8), np.zeros(128, np.float32)) for i in range(4) for _ in range(2)]
    models = [("a", ObjectModel("a", views=[_view(k) for k in range(4)], sightings=seen)),
              ("b", ObjectModel("b", views=[_view(k) for k in range(2)]))]
    log: list = []
    out: list[HeldOut] = []
    held = held_out_scores(models, lambda: _Recorder(log), OcularConfig(), lambda v: v, lambda v: None, out)
    assert len(held) == 6 and not any(h.synthetic for h in held)
    assert [h.object for h in out] == ["a"] * 8 and all(h.synthetic for h in out)
    assert sorted(i for i, _ in log) == [0, 0, 1, 1, 2, 2, 3, 3]
    assert all(float(i) not in stamps and len(stamps) == 3 for i, stamps in log)
    log.clear()
    assert len(held_out_scores(models, lambda: _Recorder(log), OcularConfig(), lambda v: v, lambda v: None)) == 6
    assert log == []


def test_calibration_sightings_are_spread_over_the_views() -> None:
    cfg = OcularConfig()
    assert [sightings_per_view(cfg, n) for n in (1, 3, 5, 10, 20)] == [8, 3, 2, 1, 1]
    assert [wants_sightings(cfg, n) for n in (1, 3, 5)] == [8, 9, 10]
    off = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_folds=0))
    assert sightings_per_view(off, 5) == 0 and wants_sightings(off, 1) == 0
