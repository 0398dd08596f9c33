"""The sub-linear searches (issue 12): the ORB inverted file and the 3D KD-forest against the exact searches, and
the incremental rebuild after a store change."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from ocular_skill.config import MatchingConfig
from ocular_skill.perception import match2d as m2
from ocular_skill.perception import orb_index
from ocular_skill.perception.match2d import OrbIndex
from ocular_skill.perception.match3d import ShapeIndex
from ocular_skill.perception.orb_index import Vocabulary
from ocular_skill.types import UNKNOWN

CFG = MatchingConfig()
EXACT = dataclasses.replace(CFG, orb_matcher="bruteforce")


def _objects(n_obj: int, per_view: int, views: int, seed: int) -> dict[str, list[np.ndarray]]:
    """Objects whose views share each object's own "features" (a view: its base descriptors with 0-6 bits flipped)."""
    rng = np.random.default_rng(seed)
    out = {}
    for o in range(n_obj):
        base = rng.integers(0, 256, (per_view, 32), dtype=np.uint8)
        out[f"obj{o:02d}"] = [_noisy(base, rng) for _ in range(views)]
    return out


def _noisy(desc: np.ndarray, rng: np.random.Generator, max_bits: int = 6) -> np.ndarray:
    bits = np.unpackbits(desc, axis=1)
    for row in bits:
        row[rng.choice(256, int(rng.integers(0, max_bits + 1)), replace=False)] ^= 1
    return np.packbits(bits, axis=1)


def test_inverted_file_agrees_with_the_exact_search():
    views = _objects(12, 150, 5, seed=1)  # 9 000 descriptors: above the exact-search threshold
    ivf, exact = OrbIndex.build(views, CFG), OrbIndex.build(views, EXACT)
    assert ivf.backend == "ivf" and ivf.n_words > 16 and exact.backend == "bruteforce"
    rng = np.random.default_rng(2)
    for name in ("obj00", "obj05", "obj11"):
        query = _noisy(views[name][0][:120], rng)
        r_ivf, r_exact = ivf.rank(query), exact.rank(query)
        assert r_ivf.label == r_exact.label == name
        assert r_ivf.best_score >= 0.9 * r_exact.best_score
        pairs, ref = ivf.search(query), exact.search(query)
        found = pairs.best >= 0
        assert np.mean(found) > 0.9
        assert np.all(pairs.d_best[found] >= ref.d_best[found])  # candidates are a subset: never nearer than exact
    noise = np.random.default_rng(3).integers(0, 256, (150, 32), dtype=np.uint8)
    assert ivf.rank(noise).label == UNKNOWN


def test_a_store_change_reindexes_only_what_changed():
    views = _objects(10, 150, 5, seed=4)
    first = OrbIndex.build(views, CFG)
    more = dict(views, new=_objects(1, 150, 5, seed=5)["obj00"])
    second = OrbIndex.build(more, CFG, previous=first)
    fresh_vocab = dataclasses.replace(OrbIndex.build(more, CFG), _matchers=[None] * 11)
    assert second._entries[0].train is first._entries[0].train  # the unchanged object was not stacked again
    assert second._ivf.vocabulary is first._ivf.vocabulary  # 7 500 -> 8 250 descriptors: no retraining
    query = _noisy(more["new"][2][:100], np.random.default_rng(6))
    assert second.rank(query).label == "new"
    assert fresh_vocab.rank(query).label == "new"
    # the same arrays give the same answer whether indexed incrementally or afresh with that vocabulary
    ref = OrbIndex.build(more, dataclasses.replace(CFG, orb_matcher="bruteforce"))
    assert second.rank(query).label == ref.rank(query).label


def _filed_rows(ivf: Any) -> list[list[tuple[int, bytes]]]:
    """Per leaf, the (object, descriptor) rows filed under it in the file and its tail, in a canonical order."""
    files = [f for f in (ivf, ivf.tail) if f is not None]
    out = []
    for leaf in range(len(ivf.count)):
        rows = []
        for f in files:
            start, count = int(f.start[leaf]), int(f.count[leaf])
            rows += [(int(f.objects[f.owner[r]]), f.desc64[r].tobytes()) for r in range(start, start + count)]
        out.append(sorted(rows))
    return out


def test_an_updated_inverted_file_is_the_one_built_afresh():
    """Adding (amid the others' order), replacing and removing objects files only their rows, and the inverted
    file (with its tail) then holds and answers exactly what one built from scratch over the same objects does."""
    views = _objects(10, 150, 5, seed=7)
    index = OrbIndex.build(views, CFG)
    extra = _objects(3, 150, 5, seed=8)
    steps = [
        dict(views, obj04b=extra["obj00"]),  # sorts between obj04 and obj05: later owners shift
        {**{k: v for k, v in views.items() if k != "obj02"}, "obj04b": extra["obj00"]},  # removed
        {**{k: v for k, v in views.items() if k != "obj02"}, "obj04b": extra["obj00"], "obj07": extra["obj01"],
         "aaa": extra["obj02"]},  # replaced, and added first
        {**{k: v for k, v in views.items() if k != "obj02"}, "obj04b": extra["obj00"], "obj07": extra["obj01"],
         "aaa": extra["obj02"], "obj05b": _objects(1, 150, 5, seed=10)["obj00"]},  # added after a merge: a tail
    ]
    rng = np.random.default_rng(9)
    tails = []
    for step in steps:
        step = dict(sorted(step.items()))  # the store's order
        updated = OrbIndex.build(step, CFG, previous=index)
        assert updated._ivf.vocabulary is index._ivf.vocabulary  # no retraining: the update path
        afresh = m2._InvertedFile(updated._ivf.vocabulary, [e.train for e in updated._entries],
                                  [e.leaves for e in updated._entries])
        assert _filed_rows(updated._ivf) == _filed_rows(afresh)
        tails.append(updated._ivf.tail is not None)
        for name in ("obj00", "obj04b", "obj09", "aaa"):
            if name in step:
                query = _noisy(step[name][1][:100], rng)
                got, want = updated._ivf.pairs(query, 3, CFG.orb_probes), afresh.pairs(query, 3, CFG.orb_probes)
                for a, b in zip(got, want, strict=True):
                    np.testing.assert_array_equal(a, b)
                assert updated.rank(query).label == name
        index = updated
    assert tails == [True, False, False, True]  # an addition goes to the tail; a removal or replacement merges


def test_a_commit_files_the_new_object_in_a_tail_without_copying_the_store(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 12: a commit keeps the file's rows (the very arrays) and files only the objects learned since in the
    tail, whose rows a query searches with the file's under the same leaves and budget: the same answers as one
    file built afresh (also with a budget that cuts most queries' leaves); past the tail share it merges."""
    views = _objects(30, 150, 5, seed=11)  # 22 500 rows: three objects fit in the tail (1 / _TAIL_SHARE)
    index = OrbIndex.build(views, CFG)
    extra = _objects(3, 150, 5, seed=12)
    rng = np.random.default_rng(13)
    store = dict(views)
    for k, name in enumerate(("aab", "obj05b", "zzz")):  # first, amid, last: the file's objects renumbered
        store = dict(sorted({**store, name: extra[f"obj0{k}"]}.items()))
        updated = OrbIndex.build(store, CFG, previous=index)
        assert updated._ivf.tail is not None and updated._ivf.desc64 is index._ivf.desc64  # not copied
        assert updated._ivf.rows == sum(updated.n_descriptors)
        afresh = m2._InvertedFile(updated._ivf.vocabulary, [e.train for e in updated._entries],
                                  [e.leaves for e in updated._entries])
        assert _filed_rows(updated._ivf) == _filed_rows(afresh)
        queries = np.concatenate([_noisy(store[n][1][:60], rng) for n in ("obj00", name, "obj29")])
        for budget in (orb_index._MAX_CANDIDATES, 40):
            monkeypatch.setattr(orb_index, "_MAX_CANDIDATES", budget)
            got, want = updated._ivf.pairs(queries, 3, CFG.orb_probes), afresh.pairs(queries, 3, CFG.orb_probes)
            for a, b in zip(got, want, strict=True):
                np.testing.assert_array_equal(a, b)
        monkeypatch.undo()
        assert updated.rank(_noisy(store[name][2][:100], rng)).label == name
        index = updated
    monkeypatch.setattr(m2, "_TAIL_SHARE", 1000)  # the tail is now too big: merged
    store = dict(sorted({**store, "new": _objects(1, 150, 5, seed=14)["obj00"]}.items()))
    merged = OrbIndex.build(store, CFG, previous=index)
    assert merged._ivf.tail is None and merged._ivf.rows == sum(merged.n_descriptors)


def test_an_object_without_descriptors_in_the_tail_survives_a_later_removal() -> None:
    """An object with no ORB descriptors (a view too plain for any keypoint) goes to the tail as an empty entry; when a
    removal then merges the tail, it adds no rows instead of failing, and the index answers as one built afresh."""
    rng = np.random.default_rng(0)
    views = {f"o{k}": [rng.integers(0, 256, (500, 32), dtype=np.uint8)] for k in range(6)}
    index = OrbIndex.build(views, CFG)
    assert index.backend == "ivf"
    for change in (lambda v: {**v, "e": [np.zeros((0, 32), np.uint8)]},
                   lambda v: {k: x for k, x in v.items() if k != "o0"}):
        views = change(views)
        index = OrbIndex.build(views, CFG, previous=index)
        afresh = m2._InvertedFile(index._ivf.vocabulary, [e.train for e in index._entries],
                                  [e.leaves for e in index._entries])
        assert index.objects == tuple(views) and _filed_rows(index._ivf) == _filed_rows(afresh)


def test_vocabulary_is_deterministic_and_files_rows_under_their_nearest_words():
    rows = np.concatenate(_objects(4, 300, 2, seed=7)["obj01"])
    a, b = Vocabulary.train(rows, 64), Vocabulary.train(rows, 64)
    np.testing.assert_array_equal(a.coarse, b.coarse)
    np.testing.assert_array_equal(a.fine, b.fine)
    leaves = a.assign(rows)
    assert leaves.min() >= 0 and leaves.max() < a.n_leaves
    probe = a.probe(rows[:20], 3, 4)
    assert probe.shape == (20, 4)
    assert np.mean(probe[:, 0] == leaves[:20]) > 0.9  # a stored row's own leaf is the nearest probed one


def test_exact_threshold_is_exact():
    views = _objects(3, 100, 2, seed=8)  # 600 descriptors: below _IVF_MIN_DESCRIPTORS
    index = OrbIndex.build(views, CFG)
    assert index.backend == "bruteforce" and m2._IVF_MIN_DESCRIPTORS > 600
    query = _noisy(views["obj02"][1], np.random.default_rng(9))
    np.testing.assert_array_equal(index.scores(query), OrbIndex.build(views, EXACT).scores(query))


def _hists(rng: np.random.Generator, n: int, centre: np.ndarray) -> np.ndarray:
    h = np.abs(centre[None, :] + rng.normal(0, 0.02 * centre.max(), (n, len(centre))))
    return (100.0 * h / h.sum(axis=1, keepdims=True)).astype(np.float32)


def test_kd_forest_agrees_with_the_exact_3d_search_and_keeps_its_forest_on_a_commit():
    rng = np.random.default_rng(10)
    centres = [rng.dirichlet(np.full(33, 0.5)) * 100 for _ in range(8)]
    views = {f"s{i}": [_hists(rng, 150, c) for _ in range(2)] for i, c in enumerate(centres)}  # 2 400 rows
    kd = ShapeIndex.build(views, CFG)
    exact = ShapeIndex.build(views, dataclasses.replace(CFG, shape_checks=0))
    assert kd.backend == "kdtree" and exact.backend == "exact"
    for i in (0, 3, 7):
        query = _hists(rng, 100, centres[i])
        assert kd.rank(query).label == exact.rank(query).label == f"s{i}"
        np.testing.assert_allclose(kd.scores(query), exact.scores(query), atol=0.05)
    new_centre = rng.dirichlet(np.full(33, 0.5)) * 100
    grown = ShapeIndex.build(dict(views, fresh=[_hists(rng, 150, new_centre)]), CFG, previous=kd)
    assert grown._base is kd._base and grown._tail is not None and grown._tail.names == ("fresh",)
    assert grown.rank(_hists(rng, 80, new_centre)).label == "fresh"
    assert grown.rank(_hists(rng, 80, centres[2])).label == "s2"
    gone = {k: v for k, v in views.items() if k != "s2"}
    shrunk = ShapeIndex.build(gone, CFG, previous=kd)
    assert "s2" in shrunk._dead and shrunk.rank(_hists(rng, 80, centres[2])).label != "s2"
