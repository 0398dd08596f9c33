"""The inverted file's vectorised search (issue 12, speed) against a plain per-query implementation of the same
rule: every query's candidates are the rows of its ``probes`` nearest leaves, nearest leaf first until
``_MAX_CANDIDATES`` were taken; nearest object (ties: lowest index), its distance, nearest other object."""

from __future__ import annotations

import numpy as np
import pytest

from ocular_skill.perception import orb_index
from ocular_skill.perception.orb_index import NearestPairs, Vocabulary, _InvertedFile


def _hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.unpackbits(a[None, :] ^ b, axis=1).sum(axis=1)


def _plain_pairs(ivf: _InvertedFile, query: np.ndarray, probes: int, budget: int) -> NearestPairs:
    desc = ivf.desc64.view(np.uint8).reshape(-1, 32)
    lists = ivf.vocabulary.probe(query, 3, probes)  # nearest first
    best = np.full(len(query), -1, np.int64)
    d_best = np.full(len(query), np.inf, np.float32)
    d_other = np.full(len(query), np.inf, np.float32)
    for i, row in enumerate(lists):
        rows: list[int] = []
        for leaf in row:
            if len(rows) >= budget:
                break
            rows += range(int(ivf.start[leaf]), int(ivf.start[leaf] + ivf.count[leaf]))
        if not rows:
            continue
        d = _hamming(query[i], desc[rows])
        own = ivf.owner[rows].astype(np.int64)
        k = np.lexsort((own, d))[0]
        best[i], d_best[i] = own[k], d[k]
        others = d[own != own[k]]
        if len(others):
            d_other[i] = others.min()
    return NearestPairs(best, d_best, d_other)


def _store(n_obj: int, per_obj: int, seed: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Objects sharing a few base features each (near-duplicates: ties and crowded leaves), and queries near them
    plus random ones and exact complements of stored rows (distance 256)."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (max(4, n_obj // 3), 32), dtype=np.uint8)
    trains = []
    for _ in range(n_obj):
        rows = base[rng.integers(0, len(base), per_obj)].copy()
        flip = rng.random(rows.shape) < 0.02
        trains.append(np.where(flip, rows ^ rng.integers(1, 256, rows.shape, dtype=np.uint8), rows).astype(np.uint8))
    near = np.concatenate(trains)[rng.integers(0, n_obj * per_obj, 60)]
    near[:, :2] ^= rng.integers(0, 4, (60, 2), dtype=np.uint8)
    queries = np.concatenate([near, rng.integers(0, 256, (30, 32), dtype=np.uint8), ~trains[0][:5]])
    return trains, np.ascontiguousarray(queries)


@pytest.mark.parametrize(("n_obj", "budget"), [(6, 400), (6, 40), (200, 400), (200, 25)])
def test_pairs_are_the_plain_rule(n_obj: int, budget: int, monkeypatch: pytest.MonkeyPatch) -> None:
    # 200 objects: the keys need more than 16 bits; a small budget: most queries' leaves are sorted and cut
    monkeypatch.setattr(orb_index, "_MAX_CANDIDATES", budget)
    trains, queries = _store(n_obj, 3000 // n_obj + 20, seed=n_obj + budget)
    vocab = Vocabulary.train(np.concatenate(trains), 64)
    ivf = _InvertedFile(vocab, trains, [vocab.assign(t) for t in trains])
    assert ivf._own_key.dtype == (np.uint16 if n_obj <= 128 else np.uint32)
    got, want = ivf.pairs(queries, 3, 6), _plain_pairs(ivf, queries, 6, budget)
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype
        np.testing.assert_array_equal(g, w)
    assert np.isfinite(got.d_other).any() and (got.best >= 0).all()
    crowded = ivf.count[vocab.probe(queries, 3, 6)].sum(axis=1) > budget
    assert crowded.any()  # the budget cuts some queries' leaves (those are sorted nearest first) ...
    assert budget < 100 or (~crowded).any()  # ... and with a larger one others are taken whole, unsorted


def test_key_layout_widens_with_the_objects() -> None:
    for n_obj, kind, bits in ((1, np.uint16, 1), (128, np.uint16, 7), (129, np.uint32, 8), (2**23, np.uint32, 23),
                              (2**23 + 1, np.uint64, 24)):
        got_bits, own = orb_index._key_layout(np.array([0, n_obj - 1], np.uint32))
        assert (got_bits, own.dtype) == (bits, kind)
        assert int(own[-1]) == n_obj - 1


def test_hamming16_is_the_popcount_sum_up_to_256() -> None:
    rng = np.random.default_rng(3)
    bits = rng.integers(0, 65, (1000, 4)).astype(np.uint8)
    bits[0] = 64  # 256: every bit differs
    np.testing.assert_array_equal(orb_index._hamming16(bits), bits.sum(axis=1))
    assert orb_index._hamming16(bits).dtype == np.uint16


@pytest.mark.parametrize(("n_obj", "budget"), [(6, 400), (6, 40), (200, 400), (200, 25)])
def test_a_file_with_a_tail_answers_as_one_file(n_obj: int, budget: int, monkeypatch: pytest.MonkeyPatch) -> None:
    # near-duplicate objects (ties between objects, crowded leaves): every third object is in the tail, amid the
    # file's own in the objects' order, so the merge by (distance, object) and the shared budget are exercised
    monkeypatch.setattr(orb_index, "_MAX_CANDIDATES", budget)
    trains, queries = _store(n_obj, 3000 // n_obj + 20, seed=n_obj + budget + 1)
    vocab = Vocabulary.train(np.concatenate(trains), 64)
    leaves = [vocab.assign(t) for t in trains]
    whole = _InvertedFile(vocab, trains, leaves)
    mine = [k for k in range(n_obj) if k % 3 != 1]
    rest = [k for k in range(n_obj) if k % 3 == 1]
    file = _InvertedFile(vocab, [trains[k] for k in mine], [leaves[k] for k in mine])
    tailed = file.with_tail(np.array(mine), [trains[k] for k in rest], [leaves[k] for k in rest], rest)
    assert tailed.tail is not None and tailed.desc64 is file.desc64 and tailed.rows == len(whole.owner)
    got, want = tailed.pairs(queries, 3, 6), whole.pairs(queries, 3, 6)
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype
        np.testing.assert_array_equal(g, w)
    assert np.isfinite(got.d_other).any() and np.isin(got.best, rest).any() and np.isin(got.best, mine).any()
