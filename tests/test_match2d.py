"""ORB and colour matching against learned views: unit behaviour, then real data (box, LM-O, CORe50)."""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np
import pytest

from ocular_skill.config import MatchingConfig, OcularConfig
from ocular_skill.perception.colour_index import ColourIndex, colour_similarity
from ocular_skill.perception.features2d import colour_histogram, extract_orb
from ocular_skill.perception.match2d import OrbIndex, distinctive_scores
from ocular_skill.types import UNKNOWN

CFG = MatchingConfig()
FLANN = dataclasses.replace(CFG, orb_matcher="flann_lsh")
BF = dataclasses.replace(CFG, orb_matcher="bruteforce")


def _rand(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, 32), dtype=np.uint8)


def _flip(desc: np.ndarray, bits: int, seed: int) -> np.ndarray:
    """A copy of ``desc`` with exactly ``bits`` distinct bits flipped in every row."""
    rng = np.random.default_rng(seed)
    out = desc.copy()
    for row in out:
        for b in rng.choice(256, bits, replace=False):
            row[b // 8] ^= np.uint8(1 << (b % 8))
    return out


def _names(r) -> list[str]:
    return [n for n, _ in r.scores]


# ------------------------------------------------------------------------------------------------------ ORB
def test_flann_and_bruteforce_agree_on_a_toy_set():
    views = {name: [_rand(100, 10 * i + v) for v in range(2)] for i, name in enumerate("abc")}
    query = _flip(views["b"][1][:80], 6, seed=99)
    flann, bf = OrbIndex.build(views, FLANN), OrbIndex.build(views, BF)
    assert flann.backends == ("flann_lsh",) * 3 and bf.backends == ("bruteforce",) * 3
    rf, rb = flann.rank(query), bf.rank(query)
    assert rf.label == rb.label == "b"
    assert rf.best_score == pytest.approx(rb.best_score, abs=0.05)
    assert rb.best_score == pytest.approx(1.0)
    # the nearest distance into "b" is exact (6 bits) wherever LSH found it, and LSH finds nearly all
    kf, kb = flann.knn(query)[:, 1, 0], bf.knn(query)[:, 1, 0]
    assert np.all(kb == 6)
    assert np.mean(kf == 6) >= 0.95


def test_score_aggregates_over_all_views_not_only_the_last():
    learned_first = _rand(60, 1)
    views = {"a": [learned_first, _rand(60, 2), _rand(60, 3)], "b": [_rand(60, 4), _rand(60, 5), _rand(60, 6)]}
    query = _flip(learned_first, 8, seed=7)  # seen in "a"'s FIRST view only; view 3 was learned last
    for cfg in (FLANN, BF):
        r = OrbIndex.build(views, cfg).rank(query)
        assert r.label == "a" and r.best_score == pytest.approx(1.0)
        last_only = OrbIndex.build({k: v[-1:] for k, v in views.items()}, cfg).rank(query)
        assert last_only.label == UNKNOWN and last_only.best_score == 0.0  # what keeping the last view did


def test_several_views_of_the_same_feature_do_not_fail_the_ratio_test():
    """The same feature in two views of one object is not ambiguous (the classic 2-NN test would reject it)."""
    base = _rand(50, 1)
    views = {"a": [_flip(base, 4, 2), _flip(base, 5, 3)], "b": [_rand(50, 4)]}
    assert OrbIndex.build(views, BF).rank(_flip(base, 3, 5)).label == "a"


def test_ratio_test_rejects_matches_ambiguous_between_objects():
    q = _rand(40, 1)
    # each query descriptor is 10 bits from "a" and 11 from "b": 10 / 11 > 0.8
    ambiguous = {"a": [_flip(q, 10, 2)], "b": [_flip(q, 11, 3)]}
    r = OrbIndex.build(ambiguous, BF).rank(q)
    assert r.label == UNKNOWN and all(s == 0.0 for _, s in r.scores)
    clear = {"a": [_flip(q, 10, 2)], "b": [_flip(q, 30, 3)]}  # 10 / 30 < 0.8
    assert OrbIndex.build(clear, BF).rank(q).label == "a"
    strict = dataclasses.replace(BF, ratio=0.3)  # 10 / 30 is not below 0.3
    assert OrbIndex.build(clear, strict).rank(q).label == UNKNOWN


def test_matches_farther_than_max_hamming_are_discarded():
    q = _rand(40, 1)
    views = {"a": [_flip(q, 70, 2)], "b": [_rand(40, 3)]}
    assert OrbIndex.build(views, BF).rank(q).best_score == 0.0
    loose = dataclasses.replace(BF, max_hamming=80)
    assert OrbIndex.build(views, loose).rank(q).label == "a"


def test_unknown_below_min_score_and_without_margin():
    a, b = _rand(100, 1), _rand(100, 2)
    views = {"a": [a], "b": [b], "c": [_rand(100, 3)]}
    query = np.concatenate([_flip(a[:3], 4, 5), _rand(97, 6)])  # 3 % of the query matches "a"
    r = OrbIndex.build(views, BF).rank(query)
    assert r.label == UNKNOWN and r.scores[0] == ("a", pytest.approx(0.03))
    assert OrbIndex.build(views, dataclasses.replace(BF, orb_min_score=0.02)).rank(query).label == "a"
    tie = np.concatenate([_flip(a[:20], 4, 5), _flip(b[:20], 4, 6)])
    r = OrbIndex.build(views, BF).rank(tie)
    assert r.label == UNKNOWN and r.scores[0][1] == r.scores[1][1] == pytest.approx(0.5)
    ahead = np.concatenate([_flip(a[:30], 4, 5), _flip(b[:10], 4, 6)])
    assert OrbIndex.build(views, BF).rank(ahead).label == "a"
    no_margin = dataclasses.replace(BF, min_margin=0.7)  # (0.75 - 0.25) / 0.75 < 0.7
    assert OrbIndex.build(views, no_margin).rank(ahead).label == UNKNOWN


def test_a_lead_of_few_votes_is_not_evidence_enough():
    a, b = _rand(100, 1), _rand(100, 2)
    views = {"a": [a], "b": [b]}
    few = np.concatenate([_flip(a[:4], 4, 5), _flip(b[:2], 4, 6), _rand(34, 7)])  # 4 vs 2 votes of 40
    r = OrbIndex.build(views, BF).rank(few)
    assert r.scores[0] == ("a", pytest.approx(0.1)) and r.scores[1] == ("b", pytest.approx(0.05))
    assert r.label == UNKNOWN  # (4 - 2) / sqrt(6) = 0.82 < orb_min_evidence 1.0, though 50 % ahead
    assert OrbIndex.build(views, dataclasses.replace(BF, orb_min_evidence=0.0)).rank(few).label == "a"
    more = np.concatenate([_flip(a[:8], 4, 5), _flip(b[:2], 4, 6), _rand(30, 7)])  # (8 - 2) / sqrt(10) = 1.9
    assert OrbIndex.build(views, BF).rank(more).label == "a"
    assert OrbIndex.build(views, dataclasses.replace(BF, orb_min_evidence=2.0)).rank(more).label == UNKNOWN


def test_scores_list_every_object_sorted_and_in_unit_range():
    views = {n: [_rand(80, i)] for i, n in enumerate(["zeta", "alpha", "mid", "empty"])}
    views["empty"] = [np.zeros((0, 32), np.uint8)]
    r = OrbIndex.build(views, CFG).rank(_flip(views["mid"][0], 5, 1))
    assert r.cue == "orb" and r.label == "mid"
    assert sorted(_names(r)) == ["alpha", "empty", "mid", "zeta"]
    s = [v for _, v in r.scores]
    assert s == sorted(s, reverse=True) and all(0.0 <= v <= 1.0 for v in s)
    assert _names(r)[1:] == ["alpha", "empty", "zeta"]  # ties (all 0) ordered by name


def test_empty_query_and_empty_index_are_unknown_without_crashing():
    views = {"a": [_rand(10, 1)], "b": [_rand(10, 2)]}
    for cfg in (FLANN, BF):
        index = OrbIndex.build(views, cfg)
        for empty in (np.zeros((0, 32), np.uint8), np.array([])):
            r = index.rank(empty)
            assert r.label == UNKNOWN and r.scores == (("a", 0.0), ("b", 0.0))
        r = OrbIndex.build({}, cfg).rank(_rand(10, 3))
        assert r.label == UNKNOWN and r.scores == ()
        r = OrbIndex.build({"a": [], "b": [np.zeros((0, 32), np.uint8)]}, cfg).rank(_rand(10, 3))
        assert r.label == UNKNOWN and r.scores == (("a", 0.0), ("b", 0.0))


def test_tiny_training_sets_with_flann_configured():
    """One or two learned descriptors: FLANN LSH would assert (k > size); the index still answers exactly."""
    a, b = _rand(1, 1), _rand(2, 2)
    index = OrbIndex.build({"a": [a], "b": [b]}, FLANN)
    assert index.backends == ("bruteforce", "bruteforce")
    assert index.rank(_flip(a, 3, 3)).label == "a"
    assert index.rank(_flip(b, 3, 4)).label == "b"


def test_single_object_index_accepts_close_matches():
    a = _rand(100, 1)
    index = OrbIndex.build({"a": [a]}, FLANN)
    assert index.rank(_flip(a, 5, 2)).label == "a"
    assert index.rank(_rand(100, 3)).label == UNKNOWN  # random descriptors are ~128 bits away


def test_bad_descriptors_are_rejected_with_the_object_named():
    with pytest.raises(ValueError, match=r"object 'a' view 1.*Nx32 uint8"):
        OrbIndex.build({"a": [_rand(3, 1), np.zeros((3, 32), np.float32)]}, CFG)
    with pytest.raises(ValueError, match="sequence of per-view arrays"):
        OrbIndex.build({"a": _rand(3, 1)}, CFG)
    with pytest.raises(ValueError, match="orb_matcher"):
        OrbIndex.build({}, dataclasses.replace(CFG, orb_matcher="l2"))
    with pytest.raises(ValueError, match=r"query.*Nx32"):
        OrbIndex.build({"a": [_rand(3, 1)]}, CFG).rank(np.zeros((3, 64), np.uint8))


def test_distinctive_scores_directly():
    inf = np.inf
    # 3 keypoints x 2 objects x (nearest, second): kp0 clearly "a", kp1 ambiguous, kp2 nothing found
    knn = np.array([[[10, 12], [40, 50]], [[20, 22], [21, 30]], [[inf, inf], [inf, inf]]], np.float32)
    np.testing.assert_allclose(distinctive_scores(knn, 0.8, 64), [1 / 3, 0.0])
    assert distinctive_scores(np.zeros((0, 2, 2), np.float32), 0.8, 64).tolist() == [0.0, 0.0]


# --------------------------------------------------------------------------------------------------- colour
def _hist(*mass: tuple[int, float], bins: int = 8) -> np.ndarray:
    h = np.zeros(bins, np.float32)
    for i, m in mass:
        h[i] = m
    return h


@pytest.mark.parametrize("metric", ["bhattacharyya", "chi2", "intersection"])
def test_colour_similarity_bounds(metric):
    views = np.array([_hist((0, 0.5), (1, 0.5)), _hist((5, 1.0)), _hist((0, 0.5), (2, 0.5)), np.zeros(8)])
    s = colour_similarity(_hist((0, 0.5), (1, 0.5)).astype(np.float64), views, metric)
    assert s[0] == pytest.approx(1.0) and s[1] == pytest.approx(0.0) and s[3] == 0.0
    assert 0.0 < s[2] < 1.0


def test_colour_index_takes_the_best_view_and_decides():
    views = {
        "red": [_hist((0, 1.0)), _hist((0, 0.5), (1, 0.5))],
        "blue": [_hist((6, 1.0))],
        "green": [_hist((3, 0.7), (4, 0.3))],
    }
    index = ColourIndex.build(views, CFG)
    r = index.rank(_hist((0, 0.5), (1, 0.5)))  # identical to red's SECOND view
    assert r.cue == "colour" and r.label == "red" and r.scores[0] == ("red", pytest.approx(1.0))
    assert sorted(_names(r)) == ["blue", "green", "red"]
    assert index.rank(_hist((7, 1.0))).label == UNKNOWN  # nothing similar: below colour_min_score
    assert index.rank(np.zeros(8, np.float32)).label == UNKNOWN
    assert all(s == 0.0 for _, s in index.rank(np.zeros(8, np.float32)).scores)
    between = index.rank(_hist((0, 0.5), (6, 0.5)))  # as close to red as to blue
    assert between.label == UNKNOWN and between.scores[0][1] == pytest.approx(between.scores[1][1])
    unnormalised = index.rank(_hist((0, 5.0), (1, 5.0)))  # histograms are compared after normalising
    assert unnormalised.label == "red" and unnormalised.best_score == pytest.approx(1.0)


def test_colour_index_empty_and_bad_inputs():
    r = ColourIndex.build({}, CFG).rank(_hist((0, 1.0)))
    assert r.label == UNKNOWN and r.scores == ()
    r = ColourIndex.build({"a": []}, CFG).rank(_hist((0, 1.0)))
    assert r.label == UNKNOWN and r.scores == (("a", 0.0),)
    with pytest.raises(ValueError, match=r"object 'b' view 0.*has 4 bins, the index has 8"):
        ColourIndex.build({"a": [_hist((0, 1.0))], "b": [np.ones(4)]}, CFG)
    with pytest.raises(ValueError, match=r"query.*4 bins"):
        ColourIndex.build({"a": [_hist((0, 1.0))]}, CFG).rank(np.ones(4))
    with pytest.raises(ValueError, match="non-negative"):
        ColourIndex.build({"a": [-_hist((0, 1.0))]}, CFG)
    with pytest.raises(ValueError, match="colour_metric"):
        ColourIndex.build({}, dataclasses.replace(CFG, colour_metric="emd"))
    good = [_hist((0, 1.0)), _hist((1, 1.0)), _hist((2, 1.0))]
    for bad, why in ((np.full(8, np.nan), "finite"), (np.ones((2, 4)), "1-D"), ([0.5] * 8, "1-D"),
                     (np.zeros(0), "non-empty")):  # checked all at once, still named by object and view
        with pytest.raises(ValueError, match=rf"object 'b' view 2: .*{why}"):
            ColourIndex.build({"a": good, "b": [*good[:2], bad]}, CFG)


def test_colour_index_built_at_once_equals_view_by_view():
    rng = np.random.default_rng(3)
    views = {f"o{i}": [rng.random(8).astype(np.float32) * (i % 3) for _ in range(i % 4)] for i in range(9)}
    index = ColourIndex.build(views, CFG)
    rows = [h / h.sum() if h.sum() > 0 else h for hs in views.values() for h in (x.astype(np.float64) for x in hs)]
    assert np.array_equal(index._hists, np.array(rows, np.float64))
    assert index._owner.tolist() == [k for k, hs in enumerate(views.values()) for _ in hs]


# ------------------------------------------------------------------------------------------------ real data
def _rgb(path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None, path
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


@pytest.mark.shared_data
@pytest.mark.parametrize("matcher", ["bruteforce", "flann_lsh"])
def test_box_is_found_in_the_cluttered_scene_and_noise_is_unknown(shared_data, matcher):
    cfg = OcularConfig()
    mcfg = dataclasses.replace(cfg.matching, orb_matcher=matcher)
    pairs = shared_data.path("images", "feature-pairs")
    learned = {"box": _rgb(pairs / "box.png")}
    for name in ("astronaut", "camera", "coffee", "chelsea", "brick"):
        learned[name] = _rgb(shared_data.path("images", f"{name}.png"))
    for name in ("graf1", "leuven1", "bikes1"):
        learned[name] = _rgb(pairs / f"{name}_400px.png")
    index = OrbIndex.build({k: [extract_orb(im, None, cfg.orb).descriptors] for k, im in learned.items()}, mcfg)
    scene = extract_orb(_rgb(pairs / "box_in_scene.png"), None, cfg.orb).descriptors
    r = index.rank(scene)
    # measured: box 0.052 of the scene's 250 keypoints, the best distractor 0.020
    assert r.scores[0][0] == "box"
    assert r.scores[0][1] >= 2 * r.scores[1][1]
    assert len(r.scores) == len(learned)
    noise = np.random.default_rng(0).integers(0, 256, (128, 128, 3), dtype=np.uint8)
    q = extract_orb(noise, None, cfg.orb).descriptors
    assert len(q) > 100  # noise is full of corners, yet none of them matches a learned image
    rn = index.rank(q)
    assert rn.label == UNKNOWN and rn.best_score < mcfg.orb_min_score / 2


@dataclasses.dataclass
class _CueResult:
    """Per query: truth index and the per-object scores of each cue; accuracy / decision figures."""

    names: list[str]
    truth: list[int] = dataclasses.field(default_factory=list)
    orb: list[np.ndarray] = dataclasses.field(default_factory=list)
    colour: list[np.ndarray] = dataclasses.field(default_factory=list)
    orb_labels: list[str] = dataclasses.field(default_factory=list)
    colour_labels: list[str] = dataclasses.field(default_factory=list)

    def top1(self, cue: str) -> float:
        both = [o + c for o, c in zip(self.orb, self.colour, strict=True)]
        scores = {"orb": self.orb, "colour": self.colour, "orb+colour": both}[cue]
        return float(np.mean([s.max() > 0 and int(np.argmax(s)) == t for s, t in zip(scores, self.truth, strict=True)]))

    def decided(self, cue: str) -> tuple[float, float]:
        """(share right, share wrong) of the cue's labels; the rest is unknown."""
        labels = self.orb_labels if cue == "orb" else self.colour_labels
        right = np.mean([lab == self.names[t] for lab, t in zip(labels, self.truth, strict=True)])
        wrong = np.mean([lab not in (UNKNOWN, self.names[t]) for lab, t in zip(labels, self.truth, strict=True)])
        return float(right), float(wrong)

    def line(self, tag: str) -> str:
        (orr, ow), (cr, cw) = self.decided("orb"), self.decided("colour")
        return (f"{tag:28s} n={len(self.truth):3d}  top1 orb {self.top1('orb'):.3f} colour {self.top1('colour'):.3f} "
                f"orb+colour {self.top1('orb+colour'):.3f} | decided orb {orr:.3f} right {ow:.3f} wrong, "
                f"colour {cr:.3f} right {cw:.3f} wrong")


def _recognise(cfg: OcularConfig, learned: dict[str, list[tuple[np.ndarray, np.ndarray | None]]],
               queries: list[tuple[str, np.ndarray, np.ndarray | None]]) -> _CueResult:
    oi = OrbIndex.build({k: [extract_orb(c, m, cfg.orb).descriptors for c, m in vs] for k, vs in learned.items()},
                        cfg.matching)
    ci = ColourIndex.build({k: [colour_histogram(c, m, cfg.colour) for c, m in vs] for k, vs in learned.items()},
                           cfg.matching)
    res = _CueResult(list(learned))
    for name, crop, mask in queries:
        q, h = extract_orb(crop, mask, cfg.orb).descriptors, colour_histogram(crop, mask, cfg.colour)
        res.truth.append(res.names.index(name))
        res.orb.append(oi.scores(q))
        res.colour.append(ci.scores(h))
        res.orb_labels.append(oi.rank(q).label)
        res.colour_labels.append(ci.rank(h).label)
    return res


@functools.lru_cache(maxsize=1)
def _lmo(root: str):
    from ocular_skill.evaluation.datasets import lmo

    views = lmo.read_manifest(root)
    min_side = OcularConfig().roi.crop_min_side
    return views, {(v.object, v.view): lmo.load_view(v, min_side) for v in views}


@pytest.mark.shared_data
@pytest.mark.slow
def test_lmo_multi_view_recognition_beats_chance(shared_data):
    """8 texture-poor LM-O objects, chance 1/8. Learn 1, 5, 10 views per object spread over azimuth, query every
    other view. Measured (shipped config): ORB top-1 0.208 / 0.544 / 0.568, colour 0.895 / 0.935 / 0.931,
    orb+colour (score sum) 0.903 / 0.950 / 0.958. From ONE view ORB cannot recognise other viewpoints of
    texture-poor objects (its few decided labels are mostly wrong: 0.081 right, 0.227 wrong), so its decisions
    are only checked from 5 views on."""
    from ocular_skill.evaluation.datasets import lmo

    cfg = OcularConfig()
    views, crops = _lmo(str(shared_data.path("lmo")))
    res = {}
    for n in (1, 5, 10):
        learned, queries = lmo.learn_query_split(views, n)
        res[n] = _recognise(
            cfg,
            {k: [crops[(v.object, v.view)] for v in vs] for k, vs in learned.items()},
            [(v.object, *crops[(v.object, v.view)]) for v in queries],
        )
        print(res[n].line(f"LM-O learn {n:2d} views"))
    chance = 1 / 8
    assert res[1].top1("orb") >= chance + 0.04
    assert res[5].top1("orb") >= 0.45 and res[10].top1("orb") >= 0.48
    assert res[10].top1("orb") >= res[1].top1("orb") + 0.25  # every view counts, not only the last
    for n, floor in ((1, 0.85), (5, 0.88), (10, 0.88)):
        assert res[n].top1("colour") >= floor
    for n in (5, 10):
        assert res[n].top1("orb+colour") >= max(0.92, res[n].top1("colour"))
        orb_right, orb_wrong = res[n].decided("orb")
        assert orb_right >= 0.2 and orb_right >= 3 * orb_wrong  # measured 0.300 / 0.061 and 0.356 / 0.035
        col_right, col_wrong = res[n].decided("colour")
        assert col_right >= 0.8 and col_wrong <= 0.06


@pytest.mark.shared_data
def test_core50_cross_session_recognition(shared_data):
    """Learn each CORe50 object from its first session (35 objects, one or two frames each), query its frames from
    later sessions: new background and lighting, a hand over the object, no mask. Measured: ORB top-1 0.159 (7 of
    44; chance 0.029), but its scores stay below orb_min_score, so it answers unknown instead of guessing; the
    colour of the whole crop is dominated by background and hand (top-1 0.068, chance level), which is why the
    skill masks the crop to the 3D ROI before taking the histogram."""
    from ocular_skill.evaluation.datasets import core50

    cfg = OcularConfig()
    root = shared_data.path("core50")
    frames = core50.read_manifest(root)
    learned, queries = core50.cross_session_split(frames)
    min_side = cfg.roi.crop_min_side
    res = _recognise(
        cfg,
        {f"{k}": [(core50.load_crop(f, min_side), None) for f in fs] for k, fs in learned.items()},
        [(f"{f.object_id}", core50.load_crop(f, min_side), None) for f in queries],
    )
    print(res.line("CORe50 first session -> later"))
    assert len(res.names) == 35 and len(res.truth) == 44
    chance = 1 / len(res.names)
    assert res.top1("orb") >= 3 * chance
    _, orb_wrong = res.decided("orb")
    assert orb_wrong <= 0.1  # weak evidence gives unknown, not a confident wrong object


# ------------------------------------------------------------------------------------- dataset readers
def test_lmo_reader_errors_name_file_and_row(tmp_path):
    from ocular_skill.evaluation.datasets import lmo

    header = "object,view,rgb_path,mask_path,view_azimuth_deg_objframe,visib_fract\n"
    (tmp_path / "MANIFEST.csv").write_text(header + "ape,8,ape/rgb/8.png,ape/mask/8.png,10.0,0.9\n"
                                           "ape,x,ape/rgb/9.png,ape/mask/9.png,20.0,0.9\n")
    with pytest.raises(ValueError, match=r"MANIFEST\.csv:3: bad row"):
        lmo.read_manifest(tmp_path)
    (tmp_path / "MANIFEST.csv").write_text(header + "ape,8,ape/rgb/8.png,ape/mask/8.png,10.0,0.9\n")
    (view,) = lmo.read_manifest(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"MANIFEST\.csv:2: cannot read crop .*8\.png"):
        lmo.load_view(view)
    (tmp_path / "ape" / "rgb").mkdir(parents=True)
    (tmp_path / "ape" / "mask").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "ape" / "rgb" / "8.png"), np.zeros((40, 30, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "ape" / "mask" / "8.png"), np.zeros((40, 31), np.uint8))
    with pytest.raises(ValueError, match=r"MANIFEST\.csv:2: mask .* is \(31, 40\), crop is \(30, 40\)"):
        lmo.load_view(view)
    cv2.imwrite(str(tmp_path / "ape" / "mask" / "8.png"), np.full((40, 30), 7, np.uint8))
    crop, mask = lmo.load_view(view, min_side=128)
    assert crop.shape == (171, 128, 3) and mask.shape == (171, 128) and set(np.unique(mask)) == {255}
    (tmp_path / "MANIFEST.csv").write_text("object,view\nape,8\n")
    with pytest.raises(ValueError, match=r"MANIFEST\.csv:1: missing column"):
        lmo.read_manifest(tmp_path)


def test_spread_over_azimuth_is_even_and_deterministic():
    from pathlib import Path

    from ocular_skill.evaluation.datasets import lmo

    views = [lmo.LmoView("o", i, Path("c"), Path("m"), az, 0.0, 1.0, Path("M"), i + 2)
             for i, az in enumerate(range(-180, 180, 10))]  # 36 views, 10 degrees apart
    picked = lmo.spread_over_azimuth(views[::-1], 4)
    assert [v.azimuth_deg for v in picked] == [-180, -90, 0, 90]
    learned, queries = lmo.learn_query_split(views, 4)
    assert len(learned["o"]) == 4 and len(queries) == 32
    with pytest.raises(ValueError, match="n must be >= 1"):
        lmo.spread_over_azimuth(views, 0)


def test_core50_reader_errors_name_file_and_row(tmp_path):
    from ocular_skill.evaluation.datasets import core50

    (tmp_path / "objects.csv").write_text("object_id,name,category_id,category\n2,plug_adapter2,1,plug_adapter\n")
    header = "path,session,object,frame,has_depth,width,height,modality,bbox350_xmin,bbox350_ymin,bbox350_xmax," \
             "bbox350_ymax\n"
    (tmp_path / "MANIFEST.csv").write_text(header + "a.png,4,2,5,0,128,128,color,1,2,129,130\n"
                                           "b.png,4,9,5,0,128,128,color,1,2,129,130\n")
    with pytest.raises(ValueError, match=r"MANIFEST\.csv:3: bad row \(object 9 is not in objects\.csv\)"):
        core50.read_manifest(tmp_path)
    (tmp_path / "MANIFEST.csv").write_text(header + "a.png,4,2,5,0,350,350,color,300,2,400,130\n")
    assert core50.read_manifest(tmp_path)[0].box == (300, 2, 350, 130)  # partly off the frame: clipped
    (tmp_path / "MANIFEST.csv").write_text(header + "a.png,4,2,5,0,350,350,color,348,2,400,130\n")
    with pytest.raises(ValueError, match=r"MANIFEST\.csv:2: bad row \(box .* keeps less than"):
        core50.read_manifest(tmp_path)
    (tmp_path / "MANIFEST.csv").write_text(header + "a.png,4,2,5,0,350,350,color,10,20,110,140\n"
                                           "d.png,4,2,5,1,128,128,depth,1,2,129,130\n")
    (frame,) = core50.read_manifest(tmp_path)  # depth rows are skipped
    assert (frame.name, frame.category, frame.session, frame.box) == ("plug_adapter2", "plug_adapter", 4,
                                                                       (10, 20, 110, 140))
    with pytest.raises(FileNotFoundError, match=r"MANIFEST\.csv:2: cannot read frame"):
        core50.load_crop(frame)
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((350, 350, 3), np.uint8))
    assert core50.load_crop(frame).shape == (120, 100, 3)
    assert core50.load_crop(frame, min_side=128).shape == (154, 128, 3)


@pytest.mark.shared_data
def test_real_manifests_load(shared_data):
    from ocular_skill.evaluation.datasets import core50, lmo

    views = lmo.read_manifest(shared_data.path("lmo"))
    assert len(views) == 700 and len(lmo.by_object(views)) == 8
    crop, mask = lmo.load_view(views[0])
    assert crop.dtype == np.uint8 and crop.shape[:2] == mask.shape and mask.max() == 255
    frames = core50.read_manifest(shared_data.path("core50"))
    assert len(frames) == 79 and len({f.object_id for f in frames}) == 35
    assert all(core50.load_crop(f).shape[2] == 3 for f in frames[:5])
