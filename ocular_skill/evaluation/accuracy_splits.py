"""The learn/query splits of ``ocular bench accuracy``'s protocols (``same``, ``cross``, ``open``; see
:mod:`ocular_skill.evaluation.accuracy`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ocular_skill.evaluation.datasets.samples import Dataset

PROTOCOLS = ("same", "cross", "open")


# ----------------------------------------------------------------------------------------------------- splits
@dataclass(frozen=True)
class Split:
    """What one run learns (object -> sample indices) and queries (sample indices), and which objects are
    unseen (not learned: their queries' right answer is unknown)."""

    name: str
    learn: dict[str, list[int]]
    queries: list[int]
    unseen: frozenset[str] = frozenset()


def spread(indices: Sequence[int], n: int, key: Callable[[int], Any]) -> list[int]:
    """``n`` of ``indices`` evenly spread in ``key`` order (deterministic): every len/n-th; all if fewer."""
    if n <= 0:
        raise ValueError(f"views must be >= 1, got {n}")
    ordered = sorted(indices, key=key)
    if n >= len(ordered):
        return ordered
    return [ordered[(i * len(ordered)) // n] for i in range(n)]


def _by_object(dataset: Dataset, usable: Mapping[int, Any]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for i, s in enumerate(dataset.samples):
        if i in usable:
            out.setdefault(s.object, []).append(i)
    return out


def make_splits(
    dataset: Dataset,
    usable: Mapping[int, Any],
    protocol: str,
    views: int,
    *,
    unseen: int = 2,
    splits: int = 5,
    seed: int = 0,
) -> list[Split]:
    """The runs of ``protocol`` with ``views`` learned views per object (module doc), over the usable samples.

    ``open``: ``splits`` seeded draws of ``unseen`` objects to leave unlearned, all different (every one of the
    C(objects, unseen) sets when there are fewer)."""
    samples = dataset.samples
    objects = _by_object(dataset, usable)

    def order(i: int) -> tuple[Any, ...]:
        s = samples[i]
        return (s.session, s.order, s.view)

    if protocol == "same":
        learn = {o: spread(ix, views, order) for o, ix in objects.items()}
        taken = {i for ix in learn.values() for i in ix}
        return [Split("same", learn, sorted(i for ix in objects.values() for i in ix if i not in taken))]
    if protocol == "open":
        names = sorted(objects)
        if not 1 <= unseen < len(names):
            raise ValueError(f"open set needs 1 <= unseen < objects ({len(names)}), got unseen {unseen}")
        rng = np.random.default_rng(seed)
        out: list[Split] = []
        drawn: set[frozenset[str]] = set()
        while len(out) < min(splits, math.comb(len(names), unseen)):
            hidden = frozenset(str(x) for x in rng.choice(names, size=unseen, replace=False))
            if hidden in drawn:  # a repeated draw would count one split twice in the mean and spread
                continue
            drawn.add(hidden)
            k = len(out)
            learn = {o: spread(objects[o], views, order) for o in names if o not in hidden}
            taken = {i for ix in learn.values() for i in ix}
            queries = sorted(i for ix in objects.values() for i in ix if i not in taken)
            out.append(Split(f"open{k}:{'+'.join(sorted(hidden))}", learn, queries, hidden))
        return out
    if protocol == "cross":
        sessions = {o: sorted({samples[i].session for i in ix}, key=_session_key) for o, ix in objects.items()}
        if dataset.learn_session is not None:
            ls = dataset.learn_session
            learn = {o: spread([i for i in ix if samples[i].session == ls], views, order)
                     for o, ix in objects.items() if ls in sessions[o]}
            hidden = frozenset(o for o in objects if o not in learn)
            queries = sorted(i for ix in objects.values() for i in ix if samples[i].session != ls)
            return [Split(f"cross:learn {ls}", learn, queries, hidden)]
        rounds = max((len(v) for v in sessions.values()), default=0)
        out = []
        for r in range(rounds):
            learn, queries = {}, []
            for o, ix in objects.items():
                ls = sessions[o][r % len(sessions[o])]
                learn[o] = spread([i for i in ix if samples[i].session == ls], views, order)
                queries += [i for i in ix if samples[i].session != ls]
            out.append(Split(f"cross{r}", learn, sorted(queries)))
        return out
    raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")


def no_queries_reason(dataset: Dataset, usable: Mapping[int, Any], protocol: str, views: int) -> str:
    """Why ``make_splits(dataset, usable, protocol, views)`` left no view to query (for a run whose splits all
    have empty queries): every view learned, or no other session to query."""
    objects = _by_object(dataset, usable)
    if not objects:
        return "no usable views"
    if protocol == "cross":
        if dataset.learn_session is not None:
            return f"every usable view is of the learning session {dataset.learn_session!r}"
        return ("every object was seen in one session only; cross learns from one session and queries the "
                "others")
    counts = sorted({len(ix) for ix in objects.values()})
    many = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    each = "the object has" if len(objects) == 1 else "each object has"
    return f"{each} only {many} usable view(s), all learned with {views} per object"


def _session_key(session: str) -> tuple[int, Any]:
    return (0, int(session)) if session.isdigit() else (1, session)
