"""A store of ONE learned object: ORB's and 3D's scores are shares of votes between the learned objects, so with no
other object every near-enough descriptor votes for the only one, whatever the query. The calibration then gives
colour (an absolute similarity) all the weight: another object whose ORB descriptors are as near as the learned
object's own (LM-O's are: calibration module doc) is unknown unless its colour passes, and the object is still
taken."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import OcularConfig, VoteConfig
from ocular_skill.perception.calibration import HeldOut, calibrate
from ocular_skill.perception.features2d import OrbFeatures
from ocular_skill.perception.pipeline import Features2D, StoreIndex
from ocular_skill.perception.vote import Vote
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import UNKNOWN, ViewDescriptors

_PROTO = np.random.default_rng(7).integers(0, 256, (120, 32), dtype=np.uint8)


def _orb(seed: int, flip: float) -> np.ndarray:
    """The learned object's ORB descriptors with about ``flip`` x 256 bits flipped (an unseen object's are as
    near: within ``matching.max_hamming`` 64)."""
    rng = np.random.default_rng(seed)
    return np.ascontiguousarray(_PROTO ^ np.packbits(rng.random(_PROTO.shape[0] * 256).reshape(-1, 256) < flip, axis=1))


def _colour(main_bin: int, main: float, other_bin: int) -> np.ndarray:
    colour = np.zeros(128, np.float32)
    colour[main_bin] = main
    colour[other_bin] = 1.0 - main
    return colour


def _view(k: int) -> ViewDescriptors:
    return ViewDescriptors(orb=_orb(k, 0.08), colour=_colour(3, 0.9, 10 + k), shape=np.zeros((0, 33), np.float32),
                           shape_kind="fpfh", n_points=0, stamp=float(k))


def _decide(index: StoreIndex, cfg: OcularConfig, orb: list[np.ndarray], colour: np.ndarray) -> str:
    vote = Vote(cfg.vote, cfg.matching)
    for t, d in enumerate(orb):
        f2d = Features2D(OrbFeatures(np.zeros((len(d), 2), np.float32), d), colour, float(t))
        for ranking in index.rank_2d(f2d):
            vote.add_ranking(ranking, float(t))
    return vote.decide(calibration=index.calibration).label


def test_a_one_object_store_rejects_another_object_its_orb_cannot_tell_apart(tmp_path) -> None:
    cfg = OcularConfig()
    cfg = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, window=5, min_frames=1))
    store = ObjectStore(tmp_path)
    store.commit(ObjectModel("mug", views=[_view(k) for k in range(5)]))
    index = StoreIndex(cfg)
    index.refresh(store)
    # another object: ORB descriptors as near as the mug's own views' (every one votes: no other object to
    # compete), a colour half like the mug's
    other = [_orb(100 + t, 0.12) for t in range(5)]
    orb = index.rank_2d(Features2D(OrbFeatures(np.zeros((120, 2), np.float32), other[0]), _colour(3, 0.9, 11)))[0]
    assert dict(orb.scores)["mug"] > 0.9
    assert _decide(index, cfg, other, _colour(3, 0.25, 40)) == UNKNOWN
    # the mug itself, from views it was not learned from, is still taken
    assert _decide(index, cfg, [_orb(200 + t, 0.08) for t in range(5)], _colour(3, 0.9, 12)) == "mug"
    cal = index.calibration
    assert cal.n_impostors == 0 and cal.weights["colour"] == 1.0 and cal.weights["orb"] == 0.0


def test_one_object_held_out_views_give_colour_the_weight_and_two_objects_keep_the_grid() -> None:
    held = [HeldOut("A", {"orb": {"A": 1.0}, "colour": {"A": c}}) for c in (0.8, 0.9, 0.7)]
    cal = calibrate(held, VoteConfig())
    assert cal.weights == {"orb": 0.0, "colour": 1.0}
    assert cal.fused_thresholds["orb+colour"]["A"] == pytest.approx(0.7 * 0.8)
    two = held + [HeldOut("B", {"orb": {"A": 0.2, "B": 0.8}, "colour": {"A": 0.3, "B": 0.6}})]
    assert calibrate(two, VoteConfig()).weights["orb"] > 0
