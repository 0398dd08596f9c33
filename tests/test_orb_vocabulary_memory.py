"""The ORB vocabulary's training (issue 12, peak RSS): k-majority sums its rows' bits a chunk of rows at a time,
without widening them to 64-bit integers, and still gives the majority words of a plain implementation."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from ocular_skill.perception import orb_index
from ocular_skill.perception.orb_index import _nearest_rows, k_majority


def _plain_k_majority(rows: np.ndarray, n_words: int, seed: int, iterations: int) -> np.ndarray:
    """The same algorithm written directly: per word, each bit set when more than half its rows have it."""
    rng = np.random.default_rng(seed)
    distinct = np.unique(rows, axis=0)
    words = distinct[np.sort(rng.choice(len(distinct), n_words, replace=False))].copy()
    bits = np.unpackbits(rows, axis=1).astype(np.int64)
    for _ in range(iterations):
        owner = _nearest_rows(rows, words)
        for w in range(len(words)):
            mine = bits[owner == w]
            if len(mine):
                words[w] = np.packbits(2 * mine.sum(axis=0) > len(mine))
    return words


@pytest.mark.parametrize("chunk", [7, 4096])  # 7: every word's rows span several chunks
def test_k_majority_gives_the_plain_majority_words(chunk: int, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(orb_index, "_SUM_CHUNK", chunk)
    rows = np.random.default_rng(1).integers(0, 256, (3000, 32), dtype=np.uint8)
    got = k_majority(rows, 24, np.random.default_rng(2), iterations=3)
    np.testing.assert_array_equal(got, _plain_k_majority(rows, 24, seed=2, iterations=3))


def test_k_majority_peak_memory_stays_under_2_bytes_per_row_bit():
    rows = np.random.default_rng(3).integers(0, 256, (16384, 32), dtype=np.uint8)
    tracemalloc.start()
    try:
        k_majority(rows, 64, np.random.default_rng(4), iterations=2)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # the bits are unpacked and summed a chunk of rows at a time: ~1.3 bytes per row bit here (4 096 of the 16 384
    # rows as uint8 bits and uint32 sums, np.unique's copies); all rows at once, the bits, their sorted copy and
    # that copy as uint32 took ~6 (and ~13 when uint16 bits were widened to uint64 sums)
    assert peak < 2 * rows.size * 8, f"{peak / 2**20:.1f} MB for {rows.shape[0]} rows"
