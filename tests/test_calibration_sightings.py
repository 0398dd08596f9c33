"""Synthetic sightings of a one-view object's crop (perception/sightings.py) and their part in the calibration: held
out for the weights, never a threshold; the benchmark hands them to the recogniser for one-view objects only."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import OcularConfig, VoteConfig
from ocular_skill.perception.calibration import calibrate
from ocular_skill.perception.held_out import HeldOut
from ocular_skill.perception.pipeline import StoreIndex
from ocular_skill.perception.sightings import sighting, sighting_scores, synthetic_sightings
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import UNKNOWN, Ranking, Sighting, ViewDescriptors


def _crop(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A textured 96x96 crop (coloured squares on noise) and a centred square mask."""
    rng = np.random.default_rng(seed)
    crop = rng.integers(0, 80, (96, 96, 3), dtype=np.uint8)
    for _ in range(12):
        y, x = rng.integers(10, 80, 2)
        crop[y:y + 10, x:x + 10] = rng.integers(100, 256, 3, dtype=np.uint8)
    mask = np.zeros((96, 96), np.uint8)
    mask[16:80, 16:80] = 255
    return crop, mask


def test_a_sighting_keeps_the_size_changes_the_pixels_and_occludes_part_of_the_mask() -> None:
    crop, mask = _crop()
    img, m = sighting(crop, mask, np.random.default_rng(3))
    assert img.shape == crop.shape and img.dtype == np.uint8 and m.shape == mask.shape and m.dtype == np.uint8
    assert set(np.unique(m)) <= {0, 255}
    assert not np.array_equal(img, crop)
    assert 0 < (m > 0).sum() < (mask > 0).sum() * 1.6  # warped and partly occluded, never the whole crop
    _, wm = sighting(crop, None, np.random.default_rng(3))  # no mask: the whole crop, then occluded
    assert (wm == 0).any() and (wm > 0).mean() > 0.3


def test_sightings_are_seeded_and_described_with_the_configured_cues() -> None:
    crop, mask = _crop()
    cfg = OcularConfig()
    a = synthetic_sightings(crop, mask, cfg, 3, seed=7)
    b = synthetic_sightings(crop, mask, cfg, 3, seed=7)
    c = synthetic_sightings(crop, mask, cfg, 3, seed=8)
    assert len(a) == 3
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.orb, y.orb) and np.array_equal(x.colour, y.colour)
    assert any(not np.array_equal(x.colour, z.colour) for x, z in zip(a, c, strict=True))
    assert all(len(f.orb) > 0 and f.colour.shape == (128,) and abs(float(f.colour.sum()) - 1) < 1e-4 for f in a)
    assert synthetic_sightings(crop, mask, cfg, 0) == []
    with pytest.raises(ValueError, match="crop must be"):
        synthetic_sightings(crop[:, :, 0], mask, cfg, 1)
    with pytest.raises(ValueError, match="mask must be"):
        synthetic_sightings(crop, mask[:10], cfg, 1)


def _view(hue: int) -> ViewDescriptors:
    colour = np.zeros(128, np.float32)
    colour[hue] = 1.0
    orb = np.random.default_rng(hue).integers(0, 256, (30, 32), dtype=np.uint8)
    return ViewDescriptors(orb=orb, colour=colour, shape=np.zeros((0, 33), np.float32), shape_kind="fpfh",
                           n_points=0, stamp=0.0)


class _Recorder:
    """A stand-in recogniser: ORB names the query's object (its ``stamp`` says which), colour scores all 0.5."""

    def __init__(self, log: list) -> None:
        self.log = log
        self.held: list[str] = []

    def refresh(self, store) -> bool:
        self.held = sorted(name for name, _ in store.items())
        self.log.append(self.held)
        return True

    def rank_2d(self, f2d):
        orb = tuple((n, 1.0 if n == f2d else 0.0) for n in self.held)
        return Ranking("orb", UNKNOWN, orb), Ranking("colour", UNKNOWN, tuple((n, 0.5) for n in self.held))


def test_sighting_scores_rank_the_sightings_of_one_view_objects_against_every_view() -> None:
    def seen(name: str, n: int) -> list:
        return [Sighting(np.zeros((0, 32), np.uint8), np.zeros(128, np.float32)) for _ in range(n)]

    models = [("a", ObjectModel("a", views=[_view(1)], sightings=seen("a", 3))),
              ("b", ObjectModel("b", views=[_view(9), _view(10)], sightings=seen("b", 3))),
              ("c", ObjectModel("c", views=[_view(20)], sightings=seen("c", 1)))]
    owner = {id(s): name for name, m in models for s in m.sightings}
    log: list = []
    cfg = OcularConfig()
    capped = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_max_views=2))
    # the recorder reads a query as its object's name
    held = sighting_scores(models, lambda: _Recorder(log), capped, lambda s: owner[id(s)])
    assert log == [["a", "b", "c"]]  # one recogniser over every learned view, the sightings' sources included
    # b has 2 views (it has real held-out views): its sightings are not used; a's are capped at 2
    assert [(h.object, h.synthetic, h.scores["orb"]["a"]) for h in held] == [
        ("a", True, 1.0), ("a", True, 1.0), ("c", True, 0.0)]
    bare = [(name, dataclasses.replace(m, sightings=[])) for name, m in models]
    assert sighting_scores(bare, lambda: _Recorder([]), cfg, lambda s: owner[id(s)]) == []


def test_sightings_set_the_weights_but_the_thresholds_stay_the_impostors() -> None:
    """ORB ranks every sighting right and colour none: the weights lean to ORB (the configured 0.6 is among those
    that rank all right), while each object's threshold is still 0.7 x the highest score an impostor gets for it
    (a sighting of its own crop is too easy a query)."""
    sightings = [HeldOut("A", {"orb": {"A": 0.5, "B": 0.1}, "colour": {"A": 0.4, "B": 0.9}}, synthetic=True),
                 HeldOut("B", {"orb": {"A": 0.0, "B": 0.4}, "colour": {"A": 0.8, "B": 0.5}}, synthetic=True)]
    impostors = [HeldOut("C", {"orb": {"A": 0.2, "B": 0.1}, "colour": {"A": 0.5, "B": 0.6}})]
    vc = VoteConfig()
    cal = calibrate(sightings, vc, impostors)
    assert cal.calibrated and cal.weights["orb"] > 0.5 and cal.accuracy["orb"] == 1.0 and cal.accuracy["colour"] == 0
    assert cal.n_sightings == 2 and cal.n_held_out == 0 and cal.summary()["n_sightings"] == 2
    assert cal.cue_thresholds["orb"] == pytest.approx({"A": 0.7 * 0.2, "B": 0.7 * 0.1})
    w = cal.weights
    assert cal.fused_thresholds["orb+colour"] == pytest.approx(
        {"A": 0.7 * (w["orb"] * 0.2 + w["colour"] * 0.5), "B": 0.7 * (w["orb"] * 0.1 + w["colour"] * 0.6)})
    real = calibrate([dataclasses.replace(h, synthetic=False) for h in sightings], vc, impostors)
    assert real.cue_thresholds["orb"] == pytest.approx({"A": 0.35, "B": 0.28})  # real views: their median


def test_one_view_colour_level_takes_its_sightings_median_colour_or_the_impostors_if_higher() -> None:
    """The colour level of an object learned from one view is 0.7 x max(its sightings' median colour score for it,
    the highest colour score an impostor gets for it): A's sightings (0.9, 0.5, 0.6: median 0.6) are above its
    impostor (0.3); B's single sighting (0.2) is below its impostor (0.45); C has only its impostor."""
    sightings = [HeldOut("A", {"orb": {"A": 0.5, "B": 0.1}, "colour": {"A": c, "B": 0.2}}, synthetic=True)
                 for c in (0.9, 0.5, 0.6)]
    sightings.append(HeldOut("B", {"orb": {"A": 0.0, "B": 0.4}, "colour": {"A": 0.3, "B": 0.2}}, synthetic=True))
    impostors = [HeldOut("C", {"orb": {"A": 0.2, "B": 0.1}, "colour": {"A": 0.3, "B": 0.45}}),
                 HeldOut("A", {"orb": {"C": 0.2}, "colour": {"C": 0.5}})]
    cal = calibrate(sightings, VoteConfig(), impostors)
    assert cal.colour_levels == pytest.approx({"A": 0.7 * 0.6, "B": 0.7 * 0.45, "C": 0.7 * 0.5})
    assert calibrate(sightings, VoteConfig()).colour_levels == pytest.approx({"A": 0.42, "B": 0.14})
    # the same views as real held-out views: no object is learned from one view, so none has a colour level
    real = calibrate([dataclasses.replace(h, synthetic=False) for h in sightings], VoteConfig(), impostors[:1])
    assert real.colour_levels == {}


def test_store_index_calibrates_from_its_sightings(tmp_path) -> None:
    """The product's path: a StoreIndex over one-view objects with sightings gets calibrated weights; without, the
    configured ones (no weights) apply."""
    crops = [_crop(s) for s in range(3)]
    cfg = OcularConfig()
    cfg = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_sightings=3))
    from ocular_skill.perception.features2d import colour_histogram, extract_orb

    store = ObjectStore(tmp_path / "store")
    bare = ObjectStore(tmp_path / "bare")
    for k, (crop, mask) in enumerate(crops):
        orb, colour = extract_orb(crop, mask, cfg.orb), colour_histogram(crop, mask, cfg.colour)
        view = ViewDescriptors(orb=orb.descriptors, colour=colour, shape=np.zeros((0, 33), np.float32),
                               shape_kind="fpfh", n_points=0, stamp=0.0)
        bare.commit(ObjectModel(f"o{k}", views=[view]))
        store.commit(ObjectModel(f"o{k}", views=[view], sightings=synthetic_sightings(crop, mask, cfg, 3, seed=k)))
    plain = StoreIndex(cfg)
    plain.refresh(bare)
    assert not plain.calibration.calibrated and plain.calibration.n_sightings == 0
    index = StoreIndex(cfg)
    index.refresh(ObjectStore(tmp_path / "store"))  # read back from the files: the sightings are stored
    assert index.calibration.calibrated and index.calibration.n_sightings == 9
    assert set(index.calibration.weights) == {"orb", "colour"}
    assert index.calibration.cue_thresholds == plain.calibration.cue_thresholds  # the impostors' levels, both


def test_with_sightings_alone_ties_go_to_the_configured_weights() -> None:
    """Both cues rank every sighting right: nothing tells them apart, and the open set cannot be judged at the
    sightings' own level, so the weights stay the configured ones (0.6 / 0.4); the same scores as real held-out
    views let the open-set criterion and the cues' held-out accuracy (equal: 0.5 / 0.5) decide instead."""
    held = [HeldOut("A", {"orb": {"A": 0.5, "B": 0.1}, "colour": {"A": 0.9, "B": 0.5}}, synthetic=True),
            HeldOut("B", {"orb": {"A": 0.1, "B": 0.4}, "colour": {"A": 0.5, "B": 0.8}}, synthetic=True)]
    impostors = [HeldOut("C", {"orb": {"A": 0.3, "B": 0.0}, "colour": {"A": 0.4, "B": 0.4}})]
    vc = VoteConfig()
    cal = calibrate(held, vc, impostors)
    assert cal.weights == {"orb": pytest.approx(0.6), "colour": pytest.approx(0.4)}
    other = calibrate(held, dataclasses.replace(vc, weight_orb=0.2, weight_colour=0.8), impostors)
    assert other.weights == {"orb": pytest.approx(0.2), "colour": pytest.approx(0.8)}
    real = calibrate([dataclasses.replace(h, synthetic=False) for h in held], vc, impostors)
    assert real.weights != cal.weights


def test_in_a_mixed_store_the_open_set_is_judged_at_real_levels_only() -> None:
    """Object A has real held-out views, B only sightings (of its own crop: too easy, their scores no level for a
    real sighting). An impostor that scores best for B is not judged against B's sightings (B's threshold is the
    impostors' own), so how B's sightings score under each cue, as long as they rank right, changes nothing:
    judged at their levels, the first pair would favour ORB and the second colour."""

    def calibrated(orb: float, colour: float) -> object:
        held = [HeldOut("A", {"orb": {"A": 0.6, "B": 0.2}, "colour": {"A": 0.5, "B": 0.3}}),
                HeldOut("A", {"orb": {"A": 0.5, "B": 0.1}, "colour": {"A": 0.4, "B": 0.3}})]
        held += [HeldOut("B", {"orb": {"A": 0.1, "B": orb}, "colour": {"A": 0.2, "B": colour}}, synthetic=True)] * 2
        impostors = [HeldOut("C", {"orb": {"A": 0.1, "B": 0.4}, "colour": {"A": 0.1, "B": 0.2}})]
        return calibrate(held, VoteConfig(), impostors)

    first, second = calibrated(0.9, 0.3), calibrated(0.45, 0.9)
    assert first.weights == second.weights
    assert first.cue_thresholds == second.cue_thresholds and first.fused_thresholds == second.fused_thresholds
