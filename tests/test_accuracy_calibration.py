"""Calibration from held-out learned views: folds, weights, per-object thresholds, relabelling, the StoreIndex hook."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import OcularConfig, VoteConfig
from ocular_skill.perception.calibration import Calibration, calibrate, cue_key
from ocular_skill.perception.held_out import HeldOut, held_out_scores
from ocular_skill.perception.pipeline import StoreIndex
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import UNKNOWN, Ranking, ViewDescriptors


def _held(obj: str, **cues: dict[str, float]) -> HeldOut:
    return HeldOut(obj, dict(cues))


def test_weights_pick_the_cue_that_ranks_held_out_views_right() -> None:
    """Colour ranks all 4 held-out views right, ORB half of them (chance with 2 objects): every weighting with
    orb < 4/9 keeps all 4 right (view 2: 0.4 w_colour > 0.4 w_orb; view 4: 0.4 w_colour > 0.5 w_orb), and among
    them the one nearest the cues' reliability (held-out accuracy above chance: orb 0, colour 1) wins."""
    held = [
        _held("A", orb={"A": 0.3, "B": 0.0}, colour={"A": 0.8, "B": 0.2}),
        _held("A", orb={"A": 0.0, "B": 0.4}, colour={"A": 0.7, "B": 0.3}),
        _held("B", orb={"A": 0.0, "B": 0.2}, colour={"A": 0.1, "B": 0.9}),
        _held("B", orb={"A": 0.5, "B": 0.0}, colour={"A": 0.2, "B": 0.6}),
    ]
    cal = calibrate(held, VoteConfig())
    assert cal.accuracy["orb"] == pytest.approx(0.5) and cal.accuracy["colour"] == pytest.approx(1.0)
    assert cal.accuracy["fused"] == pytest.approx(1.0)
    assert cal.weights == {"orb": pytest.approx(0.0), "colour": pytest.approx(1.0)}
    assert "shape" not in cal.weights  # no held-out view had 3D
    # ORB right on 3 of 4 (reliability (0.75 - 0.5) / 0.5 = 0.5, colour 1): orb < 0.5 keeps all right, and of
    # those 0.3 / 0.7 is nearest the direction 0.5 : 1
    held[3] = _held("B", orb={"A": 0.0, "B": 0.5}, colour={"A": 0.2, "B": 0.6})
    cal = calibrate(held, VoteConfig())
    assert cal.accuracy["orb"] == pytest.approx(0.75)
    assert cal.weights == {"orb": pytest.approx(0.3), "colour": pytest.approx(0.7)}


def test_thresholds_are_slack_times_the_median_own_score() -> None:
    held = [
        _held("A", colour={"A": 0.6, "B": 0.1}),
        _held("A", colour={"A": 0.8, "B": 0.2}),
        _held("A", colour={"A": 1.0, "B": 0.0}),
        _held("B", colour={"A": 0.1, "B": 0.5}),
    ]
    cal = calibrate(held, VoteConfig(calibration_slack=0.5))
    assert cal.weights == {"colour": pytest.approx(1.0)}
    assert cal.cue_thresholds["colour"] == pytest.approx({"A": 0.4, "B": 0.25})
    assert cal.fused_thresholds[cue_key(["colour"])] == pytest.approx({"A": 0.4, "B": 0.25})
    assert cal.fused_threshold("A", ["colour"]) == pytest.approx(0.4)
    assert cal.fused_threshold("A", ["orb", "colour"]) is None  # not calibrated for that set of cues
    assert cal.n_held_out == 4 and cal.calibrated
    assert calibrate([], VoteConfig()) == Calibration.empty()
    assert not Calibration.empty().calibrated and Calibration.empty().weights_for(["orb"]) is None


def test_relabel_only_turns_labels_into_unknown() -> None:
    cal = Calibration(weights={"colour": 1.0}, cue_thresholds={"colour": {"A": 0.7}})
    low = Ranking("colour", "A", (("A", 0.65), ("B", 0.1)))
    assert cal.relabel(low).label == UNKNOWN and cal.relabel(low).scores == low.scores
    high = Ranking("colour", "A", (("A", 0.7), ("B", 0.1)))
    assert cal.relabel(high) is high  # exactly at the threshold passes
    unknown = Ranking("colour", UNKNOWN, (("A", 0.9),))
    assert cal.relabel(unknown) is unknown
    other = Ranking("orb", "A", (("A", 0.01),))
    assert cal.relabel(other) is other  # no orb threshold: the cue's global rule stands


def test_cue_key_orders_by_cues() -> None:
    assert cue_key(["shape", "orb"]) == "orb+shape"
    assert cue_key(("colour", "orb", "shape")) == "orb+colour+shape"


# ------------------------------------------------------------------------------- held-out folds and the hook
def _view(rng: np.random.Generator, hue: int, k: int, main: float = 0.8) -> ViewDescriptors:
    colour = np.zeros(128, np.float32)
    colour[hue] = main
    colour[(hue + k) % 128] = 1 - main
    orb = rng.integers(0, 256, (40, 32), dtype=np.uint8)
    return ViewDescriptors(orb=orb, colour=colour, shape=np.zeros((0, 33), np.float32), shape_kind="fpfh",
                           n_points=0, stamp=float(k))


class _Recorder:
    """A stand-in recogniser recording what each fold learned and was asked."""

    def __init__(self, log: list) -> None:
        self.log = log

    def refresh(self, store) -> bool:
        self.log.append({name: len(m.views) for name, m in store.items()})
        return True

    def rank_2d(self, f2d):
        return Ranking("orb", UNKNOWN, (("a", 0.0),)), Ranking("colour", "a", (("a", float(f2d)),))

    def rank_3d(self, f3d):
        return Ranking("shape", UNKNOWN, ())


def test_folds_hold_every_view_out_once_and_never_a_single_view() -> None:
    rng = np.random.default_rng(0)
    models = [("a", ObjectModel("a", views=[_view(rng, 1, k) for k in range(4)])),
              ("b", ObjectModel("b", views=[_view(rng, 9, k) for k in range(3)])),
              ("c", ObjectModel("c", views=[_view(rng, 20, 0)]))]
    log: list = []
    cfg = OcularConfig()
    held = held_out_scores(models, lambda: _Recorder(log), cfg, lambda v: v.stamp, lambda v: None)
    assert len(log) == 4  # min(calibration_folds 5, most views 4)
    assert log[0] == {"a": 3, "b": 2, "c": 1} and log[3] == {"a": 3, "b": 3, "c": 1}
    assert sorted((h.object, h.scores["colour"]["a"]) for h in held) == [
        ("a", 0.0), ("a", 1.0), ("a", 2.0), ("a", 3.0), ("b", 0.0), ("b", 1.0), ("b", 2.0)]
    capped = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_max_views=2))
    held = held_out_scores(models, lambda: _Recorder([]), capped, lambda v: v.stamp, lambda v: None)
    assert sorted((h.object, h.scores["colour"]["a"]) for h in held) == [("a", 0.0), ("a", 1.0), ("b", 0.0),
                                                                        ("b", 1.0)]
    one = [("c", models[2][1])]
    assert held_out_scores(one, lambda: _Recorder([]), cfg, lambda v: v.stamp, lambda v: None) == []


def test_store_index_calibrates_on_refresh(tmp_path) -> None:
    """The recogniser's refresh calibrates from the store (colour separates the two objects perfectly), its 2D
    labels obey the per-object thresholds, and calibration_folds 0 or label fusion switch it off.

    Views put 0.95 of the histogram in the object's hue bin and 0.05 in another: held-out views score
    1 - sqrt(1 - 0.95) = 0.776 for their object, so its colour threshold is 0.7 x 0.776 = 0.543. A query with
    0.62 in red's bin scores 1 - sqrt(1 - sqrt(0.62 x 0.95)) = 0.517: above the global colour_min_score 0.5
    (the cue alone says red), below red's own threshold (the calibrated cue says unknown)."""
    rng = np.random.default_rng(1)
    store = ObjectStore(tmp_path)
    for name, hue in (("red", 3), ("blue", 60)):
        store.commit(ObjectModel(name, views=[_view(rng, hue, k, 0.95) for k in range(1, 5)]))
    cfg = OcularConfig()
    index = StoreIndex(cfg)
    assert not index.calibration.calibrated
    index.refresh(store)
    cal = index.calibration
    assert cal.calibrated and cal.n_held_out == 8
    assert cal.accuracy["colour"] == pytest.approx(1.0)
    assert set(cal.cue_thresholds["colour"]) == {"red", "blue"}
    assert cal.cue_thresholds["colour"]["red"] == pytest.approx(0.7 * (1 - np.sqrt(0.05)), abs=1e-6)
    from ocular_skill.perception.features2d import OrbFeatures
    from ocular_skill.perception.pipeline import Features2D

    half = np.zeros(128, np.float32)
    half[3], half[100] = 0.62, 0.38  # like red only in part
    f2d = Features2D(OrbFeatures(np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8)), half)
    raw = index.colour_index.rank(half)
    assert raw.label == "red" and dict(raw.scores)["red"] == pytest.approx(1 - np.sqrt(1 - np.sqrt(0.62 * 0.95)))
    assert index.rank_colour(f2d).label == UNKNOWN
    half[3], half[100] = 0.8, 0.2
    assert index.rank_colour(f2d).label == "red"
    for off in (dataclasses.replace(cfg.vote, calibration_folds=0), dataclasses.replace(cfg.vote, fusion="labels")):
        plain = StoreIndex(dataclasses.replace(cfg, vote=off))
        plain.refresh(store)
        assert plain.calibration == Calibration.empty()
