"""The binary vocabulary and the inverted file behind the "ivf" ORB search of :mod:`ocular_skill.perception.match2d`.

:class:`Vocabulary` (a two-level binary vocabulary trained by :func:`k_majority`, as DBoW2/FBoW build for ORB) and
:class:`_InvertedFile` (every learned descriptor of every object filed under its leaf), which answers
:class:`NearestPairs` for the distinctive score; see the ``match2d`` module docstring for the search and its
measurements.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, cast

import cv2
import numpy as np

from ocular_skill.perception.features2d import ORB_DESCRIPTOR_BYTES

_LEAF_SIZE = 48
"""Stored descriptors per vocabulary leaf the automatic vocabulary size aims at."""

_MAX_FINE = 64
"""Fine words per coarse word at most."""

_MAX_COARSE = 256
"""Coarse words at most."""

_VOCAB_SAMPLE = 16
"""Training rows per vocabulary leaf (at most)."""

_COARSE_PROBES = 3
"""Coarse words whose fine words are searched for a query descriptor's leaves."""

_VOCAB_ITERATIONS = 4
"""k-majority iterations when training a vocabulary."""

_RETRAIN_BUDGET = 3_000_000
"""Most Hamming distances a vocabulary retraining may cost inside a store refresh (~15 ms on one core)."""

_MAX_CANDIDATES = 1536
"""Candidates per query descriptor at most: leaves are searched nearest first until this many were compared
(the first leaf always), which bounds a query's cost when it falls among many near-identical descriptors."""

_TAIL_SHARE = 8
"""A store change files the objects learned since the inverted file was last built or merged in its tail
(:meth:`_InvertedFile.with_tail`, which sorts the tail's rows only) while the tail holds at most 1 / this of the
file's rows; beyond, the tail is merged into the file (:meth:`_InvertedFile.updated`, a copy of the store), once
per 1 / this of the store learned. A query searches the same candidates either way (the tail costs it one more
gather per leaf list), and the tree's background rebuild (:mod:`~ocular_skill.perception.index_rebuild`) builds
one file afresh, without a tail, once the store holds 1.5 times the descriptors its vocabulary was trained on."""

_FAR = 1 << 20
"""A distance no Hamming distance reaches (marks a missing fine word in :meth:`Vocabulary._nearest_slots`)."""


class NearestPairs(NamedTuple):
    """What the distinctive score needs per query descriptor, from any search: ``best`` the index (into the
    index's ``objects``) of the object holding its nearest learned descriptor (-1: none found), ``d_best`` that
    Hamming distance and ``d_other`` the distance to the nearest descriptor of any *other* object (inf: none
    found; with one object there is none). float32 distances, inf where missing."""

    best: np.ndarray
    d_best: np.ndarray
    d_other: np.ndarray


def _no_pairs(n: int) -> NearestPairs:
    return NearestPairs(np.full(n, -1, np.int64), np.full(n, np.inf, np.float32), np.full(n, np.inf, np.float32))


def _nearest_rows(rows: np.ndarray, words: np.ndarray) -> np.ndarray:
    """Index of the nearest word (Hamming) of every row; (0,) for no rows."""
    if len(rows) == 0:
        return np.zeros(0, np.int64)
    _, idx = cv2.batchDistance(rows, words, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=1)
    return idx[:, 0].astype(np.int64)


def k_majority(rows: np.ndarray, n_words: int, rng: np.random.Generator,
               iterations: int = _VOCAB_ITERATIONS) -> np.ndarray:
    """(C, 32) uint8 binary words for ``rows``, C <= ``n_words``: k-majority, the binary k-means of DBoW2/FBoW
    (assign each row to its nearest word by Hamming distance, then each word's bits become its rows' majority).
    The initial words are distinct rows drawn with ``rng``; ties of the majority give 0 (deterministic)."""
    distinct = np.unique(rows, axis=0)
    if len(distinct) <= n_words:
        return np.ascontiguousarray(distinct)
    words = np.ascontiguousarray(distinct[np.sort(rng.choice(len(distinct), n_words, replace=False))])
    for _ in range(iterations):
        owner = _nearest_rows(rows, words)
        order = np.argsort(owner, kind="stable")
        counts = np.bincount(owner, minlength=len(words))
        sums = _bit_sums(np.take(rows, order, axis=0), owner[order], len(words))
        used = np.flatnonzero(counts)
        words[used] = np.packbits(2 * sums[used] > counts[used, None], axis=1)
    return words


_SUM_CHUNK = 4096
"""Rows unpacked to bits at a time by :func:`_bit_sums`."""


def _bit_sums(rows: np.ndarray, owner: np.ndarray, n_words: int) -> np.ndarray:
    """(n_words, 256) uint32: per word, how many of its rows have each bit set; ``rows`` sorted by ``owner``.

    The bits are unpacked and summed :data:`_SUM_CHUNK` rows at a time: ``np.add.reduceat`` with a uint32 result
    converts its whole input to uint32 first, and unpacking every sampled row at once took 4 + 1 + 1 bytes per row
    bit: 40 of the 58 MB of temporaries training the vocabulary of 92 objects x 10 views (32 768 sampled rows)
    allocated, which set the tree process's peak RSS while the store loads (issue 12)."""
    sums = np.zeros((n_words, rows.shape[1] * 8), np.uint32)
    for a in range(0, len(rows), _SUM_CHUNK):
        own = owner[a : a + _SUM_CHUNK]
        first = np.flatnonzero(np.r_[True, own[1:] != own[:-1]])  # each word's first row in the chunk
        sums[own[first]] += np.add.reduceat(np.unpackbits(rows[a : a + _SUM_CHUNK], axis=1), first, axis=0,
                                            dtype=np.uint32)
    return sums


_warmed_up = False


def warm_up() -> None:
    """Train and use a tiny vocabulary once per process, so the first real training (the store's first inverted
    file, built by the refresh after the commit that crosses :data:`_IVF_MIN_DESCRIPTORS`, inside a tick) does
    not also pay numpy's and OpenCV's first-use costs (``np.unique`` imports ``numpy.ma``): measured on one core,
    the first training of 8 298 descriptors 29 -> 19 ms (a later one 15 ms); the warm-up costs ~14 ms at setup."""
    global _warmed_up
    if _warmed_up:
        return
    rows = np.random.default_rng(0).integers(0, 256, (256, ORB_DESCRIPTOR_BYTES), dtype=np.uint8)
    Vocabulary.train(rows, 16).assign(rows)
    _warmed_up = True


def _pow2(x: float, lo: int, hi: int) -> int:
    return int(min(hi, max(lo, 2 ** round(math.log2(max(x, 1.0))))))


@dataclass(frozen=True)
class Vocabulary:
    """A two-level binary vocabulary (a vocabulary tree of depth 2, as DBoW2/FBoW build for ORB): ``coarse``
    (C1, 32) words, and under each up to C2 ``fine`` words (C1, C2, 32; ``valid`` marks the real ones). A
    descriptor's leaf is its nearest fine word under its nearest coarse word, numbered ``j * C2 + k``, so filing
    one costs C1 + C2 distances instead of C1 x C2. ``trained_on``: stored descriptors it was trained for."""

    coarse: np.ndarray
    fine: np.ndarray
    valid: np.ndarray
    trained_on: int

    @property
    def n_leaves(self) -> int:
        return int(self.fine.shape[0] * self.fine.shape[1])

    @classmethod
    def train(cls, desc: np.ndarray, n_leaves: int) -> Vocabulary:
        """Train on ``desc`` (all stored descriptors; a fixed-seed sample of at most :data:`_VOCAB_SAMPLE` rows
        per leaf is used) for about ``n_leaves`` leaves (C2 = sqrt, powers of 2)."""
        rng = np.random.default_rng(0)
        c2 = _pow2(math.sqrt(n_leaves), 2, _MAX_FINE)
        c1 = _pow2(n_leaves / c2, 1, _MAX_COARSE)
        sample = desc
        if len(desc) > _VOCAB_SAMPLE * c1 * c2:
            sample = desc[np.sort(rng.choice(len(desc), _VOCAB_SAMPLE * c1 * c2, replace=False))]
        coarse = k_majority(sample, c1, rng)
        owner = _nearest_rows(sample, coarse)
        fine = np.zeros((len(coarse), c2, ORB_DESCRIPTOR_BYTES), np.uint8)
        valid = np.zeros((len(coarse), c2), bool)
        for j in range(len(coarse)):
            words = k_majority(sample[owner == j], c2, rng) if np.any(owner == j) else coarse[j : j + 1]
            fine[j, : len(words)] = words
            valid[j, : len(words)] = True
        return cls(coarse, fine, valid, len(desc))

    def assign(self, rows: np.ndarray) -> np.ndarray:
        """The leaf of every row (int64)."""
        j = _nearest_rows(rows, self.coarse)
        leaf = np.zeros(len(rows), np.int64)
        c2 = self.fine.shape[1]
        for w in np.unique(j):
            sel = np.flatnonzero(j == w)
            leaf[sel] = w * c2 + _nearest_rows(rows[sel], self.fine[w, self.valid[w]])
        return leaf

    def probe(self, query: np.ndarray, coarse_probes: int, probes: int) -> np.ndarray:
        """(N, p) leaves nearest each query descriptor, nearest first: the ``probes`` nearest fine words under its
        ``coarse_probes`` nearest coarse words (p = ``probes``, fewer when fewer leaves exist)."""
        j, d, slot = self._nearest_slots(query, coarse_probes, probes)
        return self._leaves(j, _sorted_slots(d, slot))

    def _nearest_slots(self, query: np.ndarray, coarse_probes: int,
                       probes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`probe` before its sort: (N, p1) int32 nearest coarse words, (N, p1 * C2) int32 distances to their
        fine words (:data:`_FAR` for no word) and (N, p) slots of the ``probes`` nearest (in no particular order)."""
        c1, c2 = self.fine.shape[:2]
        p1 = min(coarse_probes, c1)
        _, nearest = cv2.batchDistance(query, self.coarse, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=p1)
        j = cast(np.ndarray, nearest)  # (N, p1) int32 indices of the nearest coarse words
        fine64 = self.fine.view(np.uint64)  # (C1, C2, 4)
        x = np.take(fine64, j, axis=0) ^ np.ascontiguousarray(query).view(np.uint64)[:, None, None, :]
        d = _hamming_rows(np.bitwise_count(x)).astype(np.int32)  # (N, p1, C2)
        d[~np.take(self.valid, j, axis=0)] = _FAR
        d = d.reshape(len(query), p1 * c2)
        p = min(probes, int(self.valid.sum()), p1 * c2)
        slot = np.argpartition(d, p - 1, axis=1)[:, :p] if p < p1 * c2 else np.tile(np.arange(p1 * c2), (len(query), 1))
        return j, d, slot

    def _leaves(self, j: np.ndarray, slot: np.ndarray) -> np.ndarray:
        """The leaf numbers of ``slot`` (slots under the coarse words ``j``, as :meth:`_nearest_slots` gives)."""
        c2 = self.fine.shape[1]
        return np.take_along_axis(j, slot // c2, axis=1) * c2 + slot % c2


def _sorted_slots(d: np.ndarray, slot: np.ndarray) -> np.ndarray:
    """``slot`` (rows of slots into ``d``) sorted nearest first per row (each row on its own: a subset of rows
    sorts exactly as it does among all of them)."""
    return np.take_along_axis(slot, np.argsort(np.take_along_axis(d, slot, axis=1), axis=1), axis=1)


def _hamming_rows(bits: np.ndarray) -> np.ndarray:
    """Sum over the last axis (4 popcounts of 64-bit words, each <= 64) as uint32, without widening first."""
    v = np.ascontiguousarray(bits).view(np.uint32)[..., 0]
    s = (v & 0x00FF00FF) + ((v >> 8) & 0x00FF00FF)
    return (s & 0xFFFF) + (s >> 16)


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(s, s + n)`` for every (s, n), vectorised."""
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.arange(total, dtype=np.int64) + np.repeat(starts - offsets, lengths)


def _spliced(rows: np.ndarray, at: np.ndarray, new: np.ndarray) -> np.ndarray:
    """``rows`` with ``new[i]`` inserted before row ``at[i]`` (``at`` sorted): one copy per run between insertion
    points. ``np.insert`` builds and applies a boolean mask over every row instead: 1 500 rows into 450 000 (a
    commit at 300 objects x 10 views) take it 7.2 ms on one core here, this 3.7 ms."""
    cuts, first = np.unique(at, return_index=True)
    pieces: list[np.ndarray] = []
    prev = 0
    bounds = [*first[1:].tolist(), len(new)]
    for cut, lo, hi in zip(cuts.tolist(), first.tolist(), bounds, strict=True):
        pieces += [rows[prev:cut], new[lo:hi]]
        prev = cut
    pieces.append(rows[prev:])
    return np.concatenate(pieces)


class _InvertedFile:
    """Every learned descriptor filed under its vocabulary leaf, contiguous per leaf.

    Within a leaf the order of the descriptors does not matter (:meth:`pairs` reduces over each leaf's whole
    list, ties broken by object index), so a store change need not sort the store again. It need not copy it
    either (issue 12: splicing one object's ~1 000 rows among the 289 000 of 300 objects x 10 views copied the
    file, 10 MB, 4.3-6.2 of a commit's 22-24 ms of index update, one core): :meth:`with_tail` keeps its rows and
    files the objects learned since in a small second file, :attr:`tail`, which :meth:`pairs` searches under the
    same leaves, taking or leaving each leaf of both files together, so the answers are those of one file holding
    both. Row owners are indices into :attr:`objects` (the index's object number of each of this file's own
    objects, increasing, so the lowest owner is the lowest object), which a store change renumbers without
    touching the rows.
    """

    def __init__(self, vocabulary: Vocabulary, trains: Sequence[np.ndarray], leaves: Sequence[np.ndarray],
                 objects: Sequence[int] | None = None) -> None:
        self.vocabulary = vocabulary
        desc = np.concatenate(trains) if trains else np.zeros((0, ORB_DESCRIPTOR_BYTES), np.uint8)
        owner = np.repeat(np.arange(len(trains), dtype=np.uint32), [len(t) for t in trains])
        leaf = np.concatenate(leaves).astype(self._leaf_dtype(vocabulary)) if leaves else np.zeros(0, np.int16)
        order = np.argsort(leaf, kind="stable")  # radix sort for int16 leaf ids: linear in the store
        self._install(np.ascontiguousarray(np.take(desc, order, axis=0)).view(np.uint64), np.take(owner, order),
                      np.bincount(leaf, minlength=vocabulary.n_leaves).astype(np.int64),
                      np.arange(len(trains), dtype=np.int64) if objects is None else np.asarray(objects, np.int64))

    @staticmethod
    def _leaf_dtype(vocabulary: Vocabulary) -> type:
        return np.int16 if vocabulary.n_leaves < 2**15 else np.int32

    def _install(self, desc64: np.ndarray, owner: np.ndarray, counts: np.ndarray, objects: np.ndarray,
                 keys: tuple[int, np.ndarray] | None = None) -> None:
        self.desc64 = desc64  # (S, 4) uint64, sorted by leaf
        self.owner = owner  # (S,) uint32 index into objects of each row
        self.start = np.cumsum(counts) - counts
        self.count = counts
        self.objects = objects  # (O,) int64 the index's object number of each owner, increasing
        self._key_bits, self._own_key = _key_layout(owner) if keys is None else keys
        self.tail: _InvertedFile | None = None  # the objects filed since (with_tail), searched with these rows
        self.listed = counts  # rows per leaf in this file and its tail together

    @classmethod
    def updated(cls, previous: _InvertedFile, remap: np.ndarray, trains: Sequence[np.ndarray],
                leaves: Sequence[np.ndarray], owners: Sequence[int]) -> _InvertedFile:
        """``previous`` (same vocabulary; its :attr:`tail` is not used) after a store change, in one file, without
        sorting the store again: its rows of owner ``k`` are kept as object ``remap[k]`` (dropped where it is -1),
        and the descriptors ``trains[i]`` (leaves ``leaves[i]``) of object ``owners[i]`` are filed at the end of
        their leaves. Answers exactly what an inverted file built from scratch over the same objects answers."""
        out = cls.__new__(cls)
        out.vocabulary = vocab = previous.vocabulary
        n_leaves = vocab.n_leaves
        row_leaf: np.ndarray = np.repeat(np.arange(n_leaves, dtype=cls._leaf_dtype(vocab)), previous.count)
        new_owner = remap[previous.owner]
        desc64, owner, counts = previous.desc64, new_owner.astype(np.uint32), previous.count
        if np.any(new_owner < 0):  # objects removed or replaced: their rows go
            keep = new_owner >= 0
            desc64, owner, row_leaf = desc64[keep], owner[keep], row_leaf[keep]
            counts = np.bincount(row_leaf, minlength=n_leaves).astype(np.int64)
        if sum(len(t) for t in trains):  # objects without descriptors add no rows (_spliced needs one)
            add_leaf = np.concatenate(leaves).astype(row_leaf.dtype)
            order = np.argsort(add_leaf, kind="stable")
            add_leaf = add_leaf[order]
            add_desc = np.ascontiguousarray(np.concatenate(trains)[order]).view(np.uint64)
            add_owner = np.repeat(np.asarray(owners, np.uint32), [len(t) for t in trains])[order]
            at = np.cumsum(counts)[add_leaf]  # the end of each new row's leaf among the kept rows
            desc64, owner = _spliced(desc64, at, add_desc), _spliced(owner, at, add_owner)
            counts = counts + np.bincount(add_leaf, minlength=n_leaves)
        n_objects = int(max(remap.max(initial=-1), max(owners, default=-1))) + 1
        out._install(np.ascontiguousarray(desc64), owner, counts.astype(np.int64), np.arange(n_objects, dtype=np.int64))
        return out

    def with_tail(self, objects: np.ndarray, trains: Sequence[np.ndarray], leaves: Sequence[np.ndarray],
                  owners: Sequence[int]) -> _InvertedFile:
        """This file's rows (not copied; its :attr:`tail` is dropped) as the objects ``objects`` (the new object
        number of each of this file's owners, increasing), with the descriptors ``trains[i]`` (leaves ``leaves[i]``)
        of object ``owners[i]`` (increasing) in a new :attr:`tail`: what :meth:`updated` answers, at the cost of
        the tail's rows instead of the store's."""
        out = self.__class__.__new__(self.__class__)
        out.vocabulary = self.vocabulary
        keys = (self._key_bits, self._own_key)  # the rows' owners are the same: so are their keys
        out._install(self.desc64, self.owner, self.count, np.asarray(objects, np.int64), keys)
        if sum(len(t) for t in trains):
            out.tail = tail = _InvertedFile(self.vocabulary, trains, leaves, owners)
            out.listed = self.count + tail.count
        return out

    @property
    def rows(self) -> int:
        """Rows filed in this file and its tail."""
        return len(self.owner) + (0 if self.tail is None else len(self.tail.owner))

    def pairs(self, query: np.ndarray, coarse_probes: int, probes: int) -> NearestPairs:
        """:class:`NearestPairs` over the descriptors filed under each query descriptor's ``probes`` nearest
        leaves (nearest first, up to :data:`_MAX_CANDIDATES` candidates) in this file and its tail: exact Hamming
        distances to those candidates, no Python loop per descriptor or match.

        Only the candidate set matters (each reduction is over a query's whole set, ties broken by object index),
        so only the queries whose leaves hold more than the budget have their leaves sorted nearest first; the
        distances and the (distance, object) keys are 16-bit when the objects fit (:meth:`_key_layout`). The tail's
        candidates are reduced apart and the two answers merged by (distance, object number)."""
        n = len(query)
        files = [f for f in (self, self.tail) if f is not None and len(f.owner)]
        if n == 0 or not files:
            return _no_pairs(n)
        q = np.ascontiguousarray(query)
        vocab = self.vocabulary
        j, dist, slot = vocab._nearest_slots(q, coarse_probes, probes)
        lists = vocab._leaves(j, slot)
        lengths = self.listed[lists]  # (N, p)
        over = np.flatnonzero(lengths.sum(axis=1) > _MAX_CANDIDATES)
        taken = None
        if len(over):  # nearest leaves first until the budget, for the queries that reach it
            lists[over] = vocab._leaves(j[over], _sorted_slots(dist[over], slot[over]))
            sub = self.listed[lists[over]]
            taken = np.cumsum(sub, axis=1) - sub < _MAX_CANDIDATES
        found = [f._nearest(q, lists, over, taken) for f in files]
        out = _no_pairs(n)
        d_best = np.full(n, _NO_OTHER, np.int64)  # above any Hamming distance (<= 256): no candidate yet
        for has, d, best, _ in found:  # the nearest (distance, object) of the files (each object is in one)
            rows = np.flatnonzero(has)
            was_d, was_best = d_best[rows], out.best[rows]
            better = (d < was_d) | ((d == was_d) & (best < was_best))
            d_best[rows[better]], out.best[rows[better]] = d[better], best[better]
        has_any = d_best < _NO_OTHER
        out.d_best[has_any] = d_best[has_any]
        d_other = np.full(n, _NO_OTHER, np.uint16)
        for has, _, best, other_of in found:
            # where this file holds the nearest object, its other objects' rows compete; elsewhere all its rows do
            d_other[has] = np.minimum(d_other[has], other_of(out.best[has] == best))
        out.d_other[:] = np.where(d_other >= _NO_OTHER, np.float32(np.inf), d_other.astype(np.float32))
        return out

    def _nearest(self, q: np.ndarray, lists: np.ndarray, over: np.ndarray, taken: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray]]:
        """This file's part of :meth:`pairs` (``taken``: which leaves of the ``over`` queries are searched):
        (queries with candidates here, their nearest distance, its object number, and a function giving each such
        query's nearest distance to another object than that one where it is given True, to any object where
        False, as uint16, :data:`_NO_OTHER` for none)."""
        lengths = self.count[lists]  # (N, p)
        if taken is not None:
            lengths[over] = np.where(taken, lengths[over], 0)
        per_query = lengths.sum(axis=1)
        cand = _ranges(self.start[lists].ravel(), lengths.ravel())
        has = per_query > 0
        if len(cand) == 0:
            return has, np.zeros(0, np.int64), np.zeros(0, np.int64), lambda mine: np.zeros(0, np.uint16)
        x = np.take(self.desc64, cand, axis=0)
        np.bitwise_xor(x, np.repeat(q.view(np.uint64), per_query, axis=0), out=x)
        d = _hamming16(np.bitwise_count(x))  # uint16, <= 256
        own = np.take(self._own_key, cand)
        bits, kind = self._key_bits, self._own_key.dtype.type
        key = d.astype(kind)  # (distance << bits) | owner: the min is the nearest, then the lowest owner
        key <<= kind(bits)
        key |= own
        seg = (np.cumsum(per_query) - per_query)[has]
        nearest = np.minimum.reduceat(key, seg)
        best = nearest & kind((1 << bits) - 1)
        counts = per_query[has]

        def other_of(mine: np.ndarray) -> np.ndarray:
            local = np.where(mine, best, kind(np.iinfo(kind).max))  # no owner is the largest key value (9 spare bits)
            other = np.where(own != np.repeat(local, counts), d, np.uint16(_NO_OTHER))
            return np.minimum.reduceat(other, seg)

        return has, (nearest >> kind(bits)).astype(np.int64), self.objects[best.astype(np.int64)], other_of


def _hamming16(bits: np.ndarray) -> np.ndarray:
    """(M,) uint16 sums of (M, 4) uint8 popcounts (each <= 64): the two 16-bit halves added (bytes b0 + b2 and
    b1 + b3, each <= 128, no carry), then their two bytes; 4 passes over 2 bytes a row instead of
    :func:`_hamming_rows`' 7 over 4."""
    w = bits.view(np.uint16)
    t = w[:, 0] + w[:, 1]
    d = t & np.uint16(0xFF)
    t >>= np.uint16(8)
    d += t
    return d


_NO_OTHER = 512
"""A 16-bit distance no Hamming distance reaches (no other object among a query's candidates)."""


def _key_layout(owner: np.ndarray) -> tuple[int, np.ndarray]:
    """Bits of the object index in a (distance << bits | object) key, and ``owner`` in the key's dtype: uint16
    while 9 distance bits (<= 256) and the objects fit in 16 (128 objects), else uint32 or uint64."""
    bits = max(1, int(owner.max()).bit_length()) if len(owner) else 1
    kind = np.uint16 if 9 + bits <= 16 else np.uint32 if 9 + bits <= 32 else np.uint64
    return bits, owner.astype(kind)


def _n_leaves(n_desc: int, configured: int) -> int:
    """Vocabulary leaves: ``configured`` if > 0, else one per :data:`_LEAF_SIZE` stored descriptors (at least 16):
    with lists of constant length, a query costs ``probes`` short lists plus C1 + coarse_probes x C2 word
    distances, which grow as the square root of the store."""
    return configured if configured > 0 else max(16, n_desc // _LEAF_SIZE)


def _needs_training(vocabulary: Vocabulary | None, n_desc: int, configured: int) -> bool:
    """Train a new vocabulary: none yet, or the store outgrew the one in use (x4 since it was trained) and
    training costs at most :data:`_RETRAIN_BUDGET` distances (so a refresh inside a tick stays short; a bigger
    store gets its new vocabulary at the next setup)."""
    if vocabulary is None:
        return True
    if configured > 0 or n_desc < 4 * vocabulary.trained_on:
        return False
    leaves = _n_leaves(n_desc, configured)
    c2 = _pow2(math.sqrt(leaves), 2, _MAX_FINE)
    c1 = _pow2(leaves / c2, 1, _MAX_COARSE)
    sample = min(n_desc, _VOCAB_SAMPLE * c1 * c2)
    cost = sample * (c1 + c2) * _VOCAB_ITERATIONS + n_desc * (c1 + c2)
    return cost <= _RETRAIN_BUDGET
