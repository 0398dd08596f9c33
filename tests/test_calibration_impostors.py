"""Impostor views in the calibration: folds over objects, thresholds for objects learned from one view, the
open-set criterion of the weights, the array rating, and a thresholds-only calibration in the vote."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import OcularConfig, VoteConfig
from ocular_skill.perception.calibration import _rating, _Table, calibrate, cue_key
from ocular_skill.perception.held_out import HeldOut, impostor_scores
from ocular_skill.perception.pipeline import StoreIndex
from ocular_skill.perception.vote import Vote
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import UNKNOWN, Ranking, ViewDescriptors


def _view(hue: int, k: int, main: float = 0.9) -> ViewDescriptors:
    colour = np.zeros(128, np.float32)
    colour[hue] = main
    colour[(hue + 1 + k) % 128] = 1 - main
    orb = np.random.default_rng(hue * 100 + k).integers(0, 256, (40, 32), dtype=np.uint8)
    return ViewDescriptors(orb=orb, colour=colour, shape=np.zeros((0, 33), np.float32), shape_kind="fpfh",
                           n_points=0, stamp=float(k))


class _Recorder:
    """A stand-in recogniser: scores every object it holds 0.5 in colour, records what each fold held."""

    def __init__(self, log: list) -> None:
        self.log = log
        self.held: list[str] = []

    def refresh(self, store) -> bool:
        self.held = [name for name, _ in store.items()]
        self.log.append(sorted(self.held))
        return True

    def rank_2d(self, f2d):
        scores = tuple((name, 0.5) for name in self.held)
        return Ranking("orb", UNKNOWN, scores), Ranking("colour", UNKNOWN, scores)

    def rank_3d(self, f3d):
        return Ranking("shape", UNKNOWN, ())


def test_impostor_folds_leave_objects_out_and_rank_a_few_of_their_views() -> None:
    models = [(n, ObjectModel(n, views=[_view(h, k) for k in range(v)]))
              for n, h, v in (("a", 1, 6), ("b", 9, 1), ("c", 20, 3))]
    log: list = []
    cfg = OcularConfig()
    capped = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_max_views=4))
    imp = impostor_scores(models, lambda: _Recorder(log), capped, lambda v: v.stamp, lambda v: None)
    assert log == [["b", "c"], ["a", "c"], ["a", "b"]]  # K = min(5 folds, 3 objects): each object left out once
    # ceil(4 / 3) = 2 views of each left-out object, spread over its views; one-view objects give their view
    assert [(h.object, sorted(h.scores["colour"])) for h in imp] == [
        ("a", ["b", "c"]), ("a", ["b", "c"]), ("b", ["a", "c"]), ("c", ["a", "b"]), ("c", ["a", "b"])]
    assert impostor_scores(models[:1], lambda: _Recorder([]), cfg, lambda v: v, lambda v: None) == []
    off = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_folds=0))
    assert impostor_scores(models, lambda: _Recorder([]), off, lambda v: v, lambda v: None) == []


def test_one_view_objects_get_slack_times_their_best_impostor() -> None:
    """Without held-out views there are no weights (the configured ones apply, 0.6 / 0.4 for ORB / colour) and
    each object's threshold is 0.7 x the highest fused score a view of another object gets for it."""
    impostors = [
        HeldOut("A", {"orb": {"B": 0.1, "C": 0.0}, "colour": {"B": 0.6, "C": 0.3}}),  # B: 0.06 + 0.24 = 0.30
        HeldOut("C", {"orb": {"A": 0.2, "B": 0.0}, "colour": {"A": 0.5, "B": 0.4}}),  # A: 0.32, B: 0.16
        HeldOut("B", {"orb": {"A": 0.0, "C": 0.0}, "colour": {"A": 0.2, "C": 0.5}}),  # A: 0.08, C: 0.20
    ]
    cal = calibrate([], VoteConfig(), impostors)
    assert cal.weights == {} and not cal.calibrated and cal.n_impostors == 3 and cal.n_held_out == 0
    assert cal.fused_thresholds[cue_key(["orb", "colour"])] == pytest.approx(
        {"A": 0.7 * 0.32, "B": 0.7 * 0.30, "C": 0.7 * 0.20})
    assert cal.cue_thresholds["colour"] == pytest.approx({"A": 0.35, "B": 0.42, "C": 0.35})
    assert cal.fused_threshold("B", ["colour"]) == pytest.approx(0.42)
    assert calibrate([], VoteConfig(), []) == calibrate([], VoteConfig())


def test_one_view_colour_levels_are_slack_times_the_best_impostor_colour() -> None:
    """An object without real held-out views gets a colour level, 0.7 x the highest colour score (not the fused
    one) an impostor view gets for it; A has real held-out views and none, whatever its impostors score."""
    held = [HeldOut("A", {"orb": {"A": 0.6, "B": 0.1, "C": 0.0}, "colour": {"A": 0.8, "B": 0.3, "C": 0.2}}),
            HeldOut("A", {"orb": {"A": 0.4, "B": 0.0, "C": 0.1}, "colour": {"A": 0.7, "B": 0.2, "C": 0.1}})]
    impostors = [HeldOut("A", {"orb": {"B": 0.9, "C": 0.0}, "colour": {"B": 0.5, "C": 0.3}}),
                 HeldOut("B", {"orb": {"A": 0.2, "C": 0.3}, "colour": {"A": 0.9, "C": 0.6}}),
                 HeldOut("C", {"orb": {"A": 0.1, "B": 0.0}, "colour": {"A": 0.4, "B": 0.4}})]
    cal = calibrate(held, VoteConfig(), impostors)
    assert cal.colour_levels == pytest.approx({"B": 0.7 * 0.5, "C": 0.7 * 0.6})
    assert cal.summary()["colour_levels"] == cal.colour_levels
    assert calibrate(held, VoteConfig(calibration_slack=0.5), impostors).colour_levels == pytest.approx(
        {"B": 0.25, "C": 0.3})
    assert calibrate(held, VoteConfig()).colour_levels == {}  # no impostors, no sightings: no level
    no_colour = [HeldOut(h.object, {"orb": h.scores["orb"]}) for h in impostors]
    assert calibrate([], VoteConfig(), no_colour).colour_levels == {}


def test_held_out_thresholds_take_precedence_over_impostors() -> None:
    held = [HeldOut("A", {"colour": {"A": 0.8, "B": 0.1}}), HeldOut("A", {"colour": {"A": 0.6, "B": 0.2}})]
    impostors = [HeldOut("A", {"colour": {"B": 0.5}}), HeldOut("B", {"colour": {"A": 0.3}})]
    cal = calibrate(held, VoteConfig(), impostors)
    assert cal.cue_thresholds["colour"] == pytest.approx({"A": 0.7 * 0.7, "B": 0.7 * 0.5})


def test_open_set_errors_decide_between_weightings_that_rank_equally() -> None:
    """Colour and shape both rank the held-out views of A and B right, so every weighting does; but a view of B
    ranked without B scores shape 1.0 for A (shape scores are shares of votes: with one object left, all go to
    it) and colour 0.1. Equal weights give it 0.55 >= A's threshold 0.7 x 0.75: taken for A; colour alone gives
    0.1: rejected. The calibration picks the weights under which the vote makes no open-set error."""
    held = [HeldOut("A", {"colour": {"A": 0.5, "B": 0.1}, "shape": {"A": 1.0, "B": 0.0}}),
            HeldOut("A", {"colour": {"A": 0.5, "B": 0.1}, "shape": {"A": 1.0, "B": 0.0}}),
            HeldOut("B", {"colour": {"A": 0.1, "B": 0.5}, "shape": {"A": 0.0, "B": 1.0}}),
            HeldOut("B", {"colour": {"A": 0.1, "B": 0.5}, "shape": {"A": 0.0, "B": 1.0}})]
    vc = VoteConfig(weight_colour=0.5, weight_shape=0.5)
    assert calibrate(held, vc).weights == {"colour": pytest.approx(0.5), "shape": pytest.approx(0.5)}
    impostors = [HeldOut("B", {"colour": {"A": 0.1}, "shape": {"A": 1.0}})]
    cal = calibrate(held, vc, impostors)
    assert cal.accuracy["fused"] == pytest.approx(1.0)
    shape = cal.weights["shape"]
    assert 0.1 * (1 - shape) + shape < 0.7 * (0.5 * (1 - shape) + shape)  # the impostor is below A's threshold
    assert cal.fused_thresholds[cue_key(["colour", "shape"])]["A"] > 0.1 * (1 - shape) + shape


def test_array_rating_counts_ties_and_missing_cues_as_the_rule_says() -> None:
    held = [HeldOut("A", {"orb": {"A": 0.3, "B": 0.3}, "colour": {"A": 0.9, "B": 0.1}}),  # tie in ORB
            HeldOut("B", {"orb": {"A": 0.0, "B": 0.0}, "colour": {"A": 0.2, "B": 0.7}}),  # ORB all zero
            HeldOut("A", {"colour": {"A": 0.4, "B": 0.6}})]  # no ORB: colour alone decides (wrong)
    table = _Table.of(held, ["orb", "colour"])
    assert _rating(table, {"orb": 1.0, "colour": 0.0})[0] == pytest.approx(0.0)  # tie, zero, no weighted cue
    assert _rating(table, {"orb": 0.0, "colour": 1.0})[0] == pytest.approx(2 / 3)
    assert _rating(table, {"orb": 0.5, "colour": 0.5})[0] == pytest.approx(2 / 3)


def test_vote_applies_a_thresholds_only_calibration_with_the_configured_weights() -> None:
    from ocular_skill.perception.calibration import Calibration

    cal = Calibration(fused_thresholds={"orb+colour": {"A": 0.2}})
    vote = Vote(VoteConfig(min_frames=1, window=1))
    vote.add("orb", "A", 0.0, {"A": 0.0, "B": 0.0})
    vote.add("colour", "A", 0.0, {"A": 0.55, "B": 0.1})  # S(A) = 0.4 x 0.55 = 0.22 (configured 0.6 / 0.4)
    assert vote.decide().label == UNKNOWN  # the fallback: 0.6 x 0.05 + 0.4 x 0.5 = 0.23
    d = vote.decide(calibration=cal)
    assert d.label == "A" and d.parts["orb"].weight == pytest.approx(0.6) and "0.22" in d.reason


def test_store_index_of_one_view_objects_has_impostor_thresholds(tmp_path) -> None:
    store = ObjectStore(tmp_path)
    for name, hue in (("red", 3), ("blue", 60), ("green", 30)):
        store.commit(ObjectModel(name, views=[_view(hue, 0)]))
    index = StoreIndex(OcularConfig())
    index.refresh(store)
    cal = index.calibration
    assert not cal.calibrated and cal.n_held_out == 0 and cal.n_impostors == 3
    assert set(cal.fused_thresholds[cue_key(["orb", "colour"])]) == {"red", "blue", "green"}


def test_calibration_is_the_same_from_a_refreshed_or_a_fresh_index(tmp_path) -> None:
    """The benchmark calibrates through its refreshed index, the background worker through a fresh one: with an
    inverted file (more than 6144 ORB descriptors in every fold, so a vocabulary is trained) both must give the same
    calibration, i.e. the folds never borrow the refreshed index's vocabulary."""
    from ocular_skill.perception.calibration import calibrate_index

    rng = np.random.default_rng(3)
    store = ObjectStore(tmp_path)
    for k, name in enumerate(("a", "b", "c", "d", "e", "f")):
        proto = rng.integers(0, 256, (600, 32), dtype=np.uint8)
        views = []
        for v in range(4):
            noisy = proto ^ np.packbits(rng.random((600, 256)) < 0.15, axis=1)  # ~38 of 256 bits flipped
            base = _view(10 * k + 3, v)
            views.append(dataclasses.replace(base, orb=np.ascontiguousarray(noisy[rng.permutation(600)[:450]])))
        store.commit(ObjectModel(name, views=views))
    cfg = OcularConfig()
    refreshed = StoreIndex(dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_folds=0)))
    refreshed.refresh(store)
    assert refreshed.orb_index.backend == "ivf"
    refreshed.cfg = cfg
    models = store.items()
    fresh = calibrate_index(StoreIndex(cfg), models)
    assert calibrate_index(refreshed, models) == fresh
    # an index whose ORB vocabulary was trained on other descriptors altogether changes nothing either
    from ocular_skill.perception.match2d import OrbIndex

    junk = rng.integers(0, 256, (12000, 32), dtype=np.uint8)
    refreshed.orb_index = OrbIndex.build({"x": [junk]}, cfg.matching)
    assert refreshed.orb_index.backend == "ivf"
    assert calibrate_index(refreshed, models) == fresh
