"""Calibration of the cues from the learned views themselves: fusion weights and per-object acceptance thresholds.

Global constants (``matching.colour_min_score``, ``vote.min_confidence``) cannot suit every object: a white box and a
white cup give each other high colour similarities, a texture-poor object gets ORB scores near 0 even from its own
views. The only data about an object the skill has are its learned views, so every threshold and weight here is
measured on them by cross-validation over the views:

Held-out and impostor views (:mod:`~ocular_skill.perception.held_out`): every learned view ranked by a recogniser
rebuilt without it, or without its object.

From the held-out scores (:func:`calibrate`):

- Fusion weights ``w_c`` per cue (:attr:`Calibration.weights`): the point of the simplex grid (step 0.1) over the
  cues with held-out scores whose fused score ``F(o) = sum_c w_c s_c(o)`` ranks the held-out views best: most
  views whose true object has the highest ``F``. Ties (common with few objects, where every cue ranks every view
  right) go to the fewest open-set errors the vote would make with those weights: held-out views it would reject
  (below their object's threshold or ahead of the runner-up by less than ``vote.min_margin``) plus impostor
  views it would accept; then to the impostors' larger mean distance below the level of the object they
  would be taken for; then to the direction of the cues' held-out accuracy (nearest). Every single cue is a
  corner of the grid, so on the held-out views the fusion is never worse than the best cue alone (the
  principled form of FR031's texture-adaptive weights: a cue that ranks held-out views badly gets little weight).
- Acceptance thresholds per object, for every cue and for the fusion of every subset of cues
  (:attr:`Calibration.cue_thresholds`, :attr:`Calibration.fused_thresholds`): ``vote.calibration_slack`` times
  the median score a held-out view of that object gets for it: what an empty hand or a never-learned object
  scores for its nearest learned object is judged against that object's own level. An object without held-out views
  (one view learned) has ``vote.calibration_slack`` times the highest score an impostor view gets for it: the
  level of the learned object most like it stands in for its own (LM-O, 1 view, vote over 5 frames: fused macro
  F1 0.85 with the global rule, 0.92 with these; the open set's unknown 0.93 -> 0.71, known rejected 0.20 -> 0.10).

Colour levels of objects learned from one view (:attr:`Calibration.colour_levels`). Such an object's fused
threshold stands on what other objects score for it, and the relative margin (``vote.min_margin``) rejects the
object itself whenever a look-alike scores close. Colour is an absolute similarity (ORB's and 3D's scores are
shares of votes), so it also gets a level of its own for the colour cue alone:
``vote.calibration_slack`` x max(the highest colour score an impostor view gets for it, the median colour score
of its own synthetic sightings); the vote takes it (:meth:`~ocular_skill.perception.vote.Vote.decide`) only when
its window-mean colour score reaches that level and its fused score its fused threshold, with no relative margin
(a tie still rejects). An object with real held-out views has no colour level: its rule, and so any store of
objects with at least 2 views, is unchanged. ``ocular bench accuracy --dataset /work/shared/data/lmo --protocol
open --views 1,5,10 --window 5``, 1 view, fused, without -> with: unseen->unknown 0.755 -> 0.797, known rejected
0.127 -> 0.034, macro F1 0.887 -> 0.922 (``--seed 1``: 0.482 -> 0.563, 0.074 -> 0.026; ``--seed 2``: 0.495 ->
0.647, 0.089 -> 0.029); the same without ``--protocol`` (same session): macro F1 0.924 -> 0.949; 5 and 10 views
identical; ``ocular demo --quiet --views 1``: unknown frames answered unknown 240 -> 300 of 300. Cost: CORe50
across sessions (``--dataset /work/shared/data/core50 --protocol cross --views 1``) macro F1 0.156 -> 0.131,
top-1 0.239 both. The rule was picked among three variants on the LM-O splits above (seeds 0-2), so its gain
there is an optimistic figure.

ORB floors of objects with real held-out views (:attr:`Calibration.floors`), for a calibration whose weights give
ORB nothing: then colour alone decides, and a never-learned object of the right colour is taken for the learned
one whatever ORB says (LM-O, ``--seed 1``: can and glue frames answered ``eggbox``). ORB vetoes it: the winner's
window-mean ORB score must reach ``min(the lowest ORB score a real held-out view of it gets, SIGHTING_FLOOR x the
median ORB score of its held-out views' synthetic sightings)``. The second term is what a view seen under other
conditions than learning's scores: ``ocular demo`` learns with the arm stretched and recognises near the body,
where striped_can's ORB is 0.13-0.26 against 0.27 for its lowest held-out view (the real minimum alone rejected
104 of its 150 frames); an object without such sightings (a store from before them) gets no floor. ``ocular
bench accuracy --dataset /work/shared/data/lmo --protocol open --views 1,5,10 --window 5`` fused, at 5 / 10 views
(1 view unchanged: nothing real to hold out), before -> after: ``--seed 1`` unseen->unknown 0.750 -> 0.888 /
0.652 -> 0.813, known rejected 0.034 -> 0.035 / 0.020 -> 0.020; ``--seed 2`` 0.787 -> 0.923 / 0.744 -> 0.901,
0.037 -> 0.038 / 0.019 -> 0.019; ``--seed 0`` and the same session (no calibration there gives ORB nothing)
unchanged; the ``ocular demo`` runs too (every learned object's recall 1.00). SIGHTING_FLOOR was picked on those
LM-O splits and the demo, so the gain there is an optimistic figure: LM-O's unseen->unknown is the same for
0.4-0.7 (its real held-out views decide; 0.3: ``--seed 1`` 5 views 0.849), the demo's striped_can keeps its
frames up to about 0.5.

Colour floors of objects with real held-out views (``Calibration.floors["colour"]``), whatever the weights: the
winner's window-mean colour score must reach ``min((1 - vote.min_margin) x the highest colour score an impostor view
gets for it, the lowest colour score a real held-out view of it gets)``. A never-learned object that looks like a
learned one scores for it about what the learned object most like it does (LM-O's can, glue and eggbox), so a winner
whose colour the nearest impostor beats by more than the vote's relative margin is unknown; the second term keeps
what the object's own views score (glue: held-out 0.33-0.73 of colour, best impostor 0.69; without that term
``--seed 0`` 5 views rejects 11 more glue frames, known rejected 0.048 -> 0.052). ``ocular bench accuracy --dataset
/work/shared/data/lmo --protocol open --views 1,5,10 --window 5`` fused, 5 / 10 views (1 view: no real held-out
views, unchanged), unseen->unknown and known rejected before -> after, on seeds the rule was not chosen on:
``--seed 3`` 0.959 -> 0.971 / 0.900 -> 0.933, 0.042 -> 0.042 / 0.024 -> 0.027; ``--seed 4`` 0.928 -> 0.964 / 0.843
-> 0.913, 0.041 -> 0.041 / 0.026 -> 0.032; ``--seed 5`` 0.969 -> 0.983 / 0.911 -> 0.943, 0.047 -> 0.047 / 0.028 ->
0.034; ``--seed 6`` 0.954 -> 0.955 / 0.947 -> 0.952, 0.048 -> 0.048 / 0.023 -> 0.025; ``--seed 7`` (can, eggbox or
glue unseen in four splits of five) 0.585 -> 0.621 / 0.511 -> 0.586, 0.023 -> 0.023 / 0.017 -> 0.020; mean over
seeds 0-5 0.941 -> 0.960 / 0.888 -> 0.930, 0.042 -> 0.042 / 0.024 -> 0.028 (macro F1 up or equal in every one); the
same session, CORe50 and the ``ocular demo`` runs unchanged. The form was chosen on seeds 0-2 (r11's 0.9 x the
impostor maximum, there ``--seed 0`` 5 views 0.048 -> 0.052 rejected, capped by the real minimum as the ORB floor
is; ``1 - min_margin`` is that 0.9 with the default margin); seeds 3-7 were measured after.

One learned object (the weights): ORB's and 3D's scores are shares of votes between the learned objects, and with one
there is no other: every descriptor within ``matching.max_hamming`` (3D: any) votes for it, whatever the query, and no
impostor view shows that. No absolute distance stands in for the missing competitor on real crops: one LM-O object's 5
views learned, the median query of another object has 62 % of its ORB descriptors within Hamming 32 of them, one of its
own 66 % (64: 99.0 / 99.3 %). So while the held-out scores cover one object, colour (an absolute similarity) gets all
the weight. ``ocular bench accuracy --dataset /work/shared/data/lmo --protocol open --unseen 7 --splits 3 --views 1,5
--window 5`` fused, 5 / 1 views, before -> after: unseen->unknown 0.532 -> 0.913 / 0.848 -> 0.965 (colour alone's),
known rejected 0.000 -> 0.000 / 0.049 -> 0.197 (glue 1.00 -> 0.51, below ``matching.colour_min_score``); 2 or more
objects unchanged.

Synthetic sightings (:mod:`~ocular_skill.perception.sightings`): an object learned from one view keeps
re-renderings of its crop (``ObjectModel.sightings``, made by the learning cycle and ``ocular bench accuracy``):
its held-out views for the weights, never for a cue's or a fused threshold nor for the open set, which is
judged at real levels only (a sighting of the crop itself scores too high; only the colour level above takes
their median colour score, and it is never below what an impostor scores); with sightings alone, ties go to
the configured weights' direction. Without any, the configured weights apply; with one object learned from one
view and no sightings :meth:`Calibration.empty` leaves the global rule (with its sightings, its colour level is
``vote.calibration_slack`` x their median alone: no impostor exists yet). The grid is rated with array
operations (:class:`_Table`).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ocular_skill.allocator import release
from ocular_skill.config import OcularConfig, VoteConfig
from ocular_skill.perception.held_out import HeldOut, _Model, held_out_scores, impostor_scores
from ocular_skill.types import UNKNOWN, Ranking
from ocular_skill.vocabulary import CUES

GRID_STEP = 0.1
"""Resolution of the weight search over the simplex of cues."""
SIGHTING_FLOOR = 0.5
"""ORB floor: this x the median ORB score of an object's held-out views' sightings (module doc)."""


def cue_key(cues: Iterable[str]) -> str:
    """The name of a set of cues, in :data:`CUES` order joined by "+" (e.g. ``"orb+colour"``)."""
    chosen = set(cues)
    return "+".join(c for c in CUES if c in chosen)


@dataclass(frozen=True)
class Calibration:
    """Fusion weights and per-object thresholds measured on held-out learned views (module doc).

    ``weights``: cue -> weight (sum 1; empty = use the configured weights). ``cue_thresholds``: cue -> object ->
    least score of that cue for that object. ``fused_thresholds``: :func:`cue_key` of the active cues -> object ->
    least fused score. ``accuracy``: per cue and ``"fused"``, the held-out views ranked right (top-1).
    ``n_held_out``: held-out views used; ``n_impostors``: views ranked by an index without their object;
    ``n_sightings``: synthetic sightings used as held-out views. ``colour_levels``: object -> least window-mean
    colour score, for the objects without real held-out views (learned from one view; module doc). ``floors``:
    cue -> object -> least window-mean score of that cue for an object with real held-out views to be taken
    (module doc).
    """

    weights: dict[str, float] = field(default_factory=dict)
    cue_thresholds: dict[str, dict[str, float]] = field(default_factory=dict)
    fused_thresholds: dict[str, dict[str, float]] = field(default_factory=dict)
    accuracy: dict[str, float] = field(default_factory=dict)
    n_held_out: int = 0
    n_impostors: int = 0
    n_sightings: int = 0
    colour_levels: dict[str, float] = field(default_factory=dict)
    floors: dict[str, dict[str, float]] = field(default_factory=dict)

    @classmethod
    def empty(cls) -> Calibration:
        """No calibration: the configured weights and the global thresholds apply."""
        return cls()

    @property
    def calibrated(self) -> bool:
        return bool(self.weights)

    def weights_for(self, active: Iterable[str]) -> dict[str, float] | None:
        """Weights over the ``active`` cues renormalised to sum 1, or None when not calibrated (or all are 0)."""
        if not self.weights:
            return None
        w = {c: self.weights.get(c, 0.0) for c in active}
        total = sum(w.values())
        return {c: v / total for c, v in w.items()} if total > 0 else None

    def fused_threshold(self, obj: str, active: Iterable[str]) -> float | None:
        """The least fused score for ``obj`` with these cues active; None when not calibrated for it."""
        return self.fused_thresholds.get(cue_key(active), {}).get(obj)

    def relabel(self, ranking: Ranking) -> Ranking:
        """``ranking`` with its label UNKNOWN when its object scores below that object's calibrated threshold
        for the cue; the cue's own global rule has already decided (this can only turn a label into UNKNOWN)."""
        if ranking.label == UNKNOWN:
            return ranking
        tau = self.cue_thresholds.get(ranking.cue, {}).get(ranking.label)
        if tau is None:
            return ranking
        score = dict(ranking.scores).get(ranking.label, 0.0)
        if score + 1e-9 >= tau:
            return ranking
        return dataclasses.replace(ranking, label=UNKNOWN)

    def summary(self) -> dict[str, Any]:
        """A JSON-able digest (weights, held-out accuracy, thresholds) for reports."""
        return {
            "weights": dict(self.weights),
            "accuracy": dict(self.accuracy),
            "n_held_out": self.n_held_out,
            "n_impostors": self.n_impostors,
            "n_sightings": self.n_sightings,
            "cue_thresholds": {c: dict(t) for c, t in self.cue_thresholds.items()},
            "fused_thresholds": {k: dict(t) for k, t in self.fused_thresholds.items()},
            "colour_levels": dict(self.colour_levels),
            "floors": {c: dict(t) for c, t in self.floors.items()},
        }


def _grid(cues: Sequence[str]) -> list[dict[str, float]]:
    steps = round(1 / GRID_STEP)
    out = []
    for parts in itertools.product(range(steps + 1), repeat=len(cues)):
        if sum(parts) == steps:
            out.append({c: p / steps for c, p in zip(cues, parts, strict=True)})
    return out


@dataclass(frozen=True)
class _Table:
    """Held-out views as arrays, so that every weighting of the grid is rated by a few array operations:
    ``scores[c, i, o]`` is cue ``c``'s score of object ``objects[o]`` for view ``i`` (0 where it has none),
    ``has[c, i]`` whether view ``i`` has cue ``c``, ``scored[c, i, o]`` whether that cue scored that object,
    ``truth[i]`` the column of the view's own object (-1: not among the scored objects)."""

    cues: tuple[str, ...]
    objects: tuple[str, ...]
    scores: np.ndarray
    has: np.ndarray
    scored: np.ndarray
    truth: np.ndarray

    @classmethod
    def of(cls, held: Sequence[HeldOut], cues: Sequence[str]) -> _Table:
        objects = sorted({o for h in held for c in cues for o in h.scores.get(c, {})} | {h.object for h in held})
        col = {o: j for j, o in enumerate(objects)}
        scores = np.zeros((len(cues), len(held), len(objects)))
        scored = np.zeros(scores.shape, bool)
        has = np.zeros((len(cues), len(held)), bool)
        for i, h in enumerate(held):
            for k, c in enumerate(cues):
                if c in h.scores:
                    has[k, i] = True
                    for o, v in h.scores[c].items():
                        scores[k, i, col[o]] = v
                        scored[k, i, col[o]] = True
        truth = np.array([col[h.object] for h in held], np.int64).reshape(len(held))
        return cls(tuple(cues), tuple(objects), scores, has, scored, truth)

    def fused(self, weights: Mapping[str, float], rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(F, ok): ``F[i, o]`` the fused score over the cues view ``i`` has among ``weights`` (renormalised),
        ``ok[i]`` whether that is defined (its weights sum > 0 and one of those cues scored its own object)."""
        ks = [self.cues.index(c) for c in weights]
        w = np.array([weights[c] for c in weights], np.float64)
        has = self.has[ks] if rows is None else self.has[ks][:, rows]
        scores = self.scores[ks] if rows is None else self.scores[ks][:, rows]
        scored = self.scored[ks] if rows is None else self.scored[ks][:, rows]
        truth = self.truth if rows is None else self.truth[rows]
        wh = w[:, None] * has  # (C, n)
        total = wh.sum(axis=0)
        f = np.einsum("cn,cno->no", wh, scores) / np.where(total > 0, total, 1.0)[:, None]
        n = len(truth)
        own = (scored & has[:, :, None]).any(axis=0)[np.arange(n), truth] if n else np.zeros(0, bool)
        return f, (total > 0) & own


def _rating(table: _Table, weights: Mapping[str, float]) -> tuple[float, float]:
    """(share of held-out views ranked right, mean relative lead of the true object) under ``weights``: right when
    the true object's F is above 0 and above every other object's."""
    f, ok = table.fused(weights)
    if not ok.any():
        return (0.0, 0.0)
    f, truth = f[ok], table.truth[ok]
    rows = np.arange(len(truth))
    own = f[rows, truth]
    others = f.copy()
    others[rows, truth] = -np.inf
    other = np.maximum(others.max(axis=1, initial=-np.inf), 0.0) if f.shape[1] > 1 else np.zeros(len(truth))
    right = (own > 0) & (own > other)
    lead = np.where(own > 0, (own - other) / np.where(own > 0, own, 1.0), -1.0)
    return float(right.mean()), float(lead.mean())


def _medians(table: _Table, weights: Mapping[str, float], slack: float) -> dict[str, float]:
    """Per object, ``slack`` x the median fused score (under ``weights``) of its held-out views that have every
    one of those cues."""
    ks = [table.cues.index(c) for c in weights]
    rows = np.flatnonzero(table.has[ks].all(axis=0))
    if sum(weights.values()) <= 0 or not len(rows):
        return {}
    f, ok = table.fused(weights, rows)
    truth = table.truth[rows]
    own = f[np.arange(len(rows)), truth]
    out: dict[str, float] = {}
    for j in sorted(set(truth[ok].tolist()), key=lambda j: table.objects[j]):
        out[table.objects[j]] = slack * float(np.median(own[ok & (truth == j)]))
    return out


def _impostor_levels(table: _Table, weights: Mapping[str, float], slack: float) -> dict[str, float]:
    """Per object, ``slack`` x the highest fused score (under ``weights``) that a view of another object, ranked
    without its own object, gets for it (views with every one of those cues)."""
    ks = [table.cues.index(c) for c in weights]
    rows = np.flatnonzero(table.has[ks].all(axis=0))
    if sum(weights.values()) <= 0 or not len(rows):
        return {}
    f, _ = table.fused(weights, rows)
    scored = table.scored[ks][:, rows].any(axis=0)  # (n, O): objects the impostor's index held
    best = np.where(scored, f, -np.inf).max(axis=0)
    return {o: slack * float(best[j]) for j, o in enumerate(table.objects) if np.isfinite(best[j])}


def _colour_levels(held: Sequence[HeldOut], impostors: Sequence[HeldOut], slack: float) -> dict[str, float]:
    """Per object without real held-out views, ``slack`` x max(the highest colour score an impostor view gets for
    it, the median colour score of its own synthetic sightings), from whichever of the two it has (module doc)."""
    real = {h.object for h in held if not h.synthetic}
    impostor: dict[str, float] = {}
    for h in impostors:
        for obj, v in h.scores.get("colour", {}).items():
            impostor[obj] = max(float(v), impostor.get(obj, -np.inf))
    own: dict[str, list[float]] = {}
    for h in held:
        colour = h.scores.get("colour", {})
        if h.synthetic and h.object in colour:
            own.setdefault(h.object, []).append(float(colour[h.object]))
    levels = {obj: float(np.median(own[obj])) for obj in own}
    for obj, v in impostor.items():
        levels[obj] = max(v, levels.get(obj, -np.inf))
    return {obj: slack * v for obj, v in sorted(levels.items()) if obj not in real}


def _floors(held: Sequence[HeldOut], sightings: Sequence[HeldOut], impostors: Sequence[HeldOut],
            weights: Mapping[str, float], margin: float) -> dict[str, dict[str, float]]:
    """Per cue, per object with real held-out views, the least window-mean score of that cue (module doc): ORB
    (only when ``weights`` give it nothing, and only for objects whose held-out views have ``sightings``)
    min(its real held-out views' lowest, SIGHTING_FLOOR x its sightings' median); colour min(``1 - margin`` x
    the highest an impostor view gets for it, its real held-out views' lowest)."""
    def own(views: Sequence[HeldOut], cue: str) -> dict[str, list[float]]:
        out: dict[str, list[float]] = {}
        for h in views:
            row = h.scores.get(cue, {})
            if h.object in row:
                out.setdefault(h.object, []).append(float(row[h.object]))
        return out

    real = [h for h in held if not h.synthetic]
    floors: dict[str, dict[str, float]] = {}
    if weights and weights.get("orb", 1.0) <= 1e-9:
        seen = own(sightings, "orb")
        orb = {o: min(min(v), SIGHTING_FLOOR * float(np.median(seen[o]))) for o, v in own(real, "orb").items()
               if o in seen}
        if orb:
            floors["orb"] = dict(sorted(orb.items()))
    colour = own(real, "colour")
    impostor: dict[str, float] = {}
    for h in impostors:
        for o, v in h.scores.get("colour", {}).items():
            if o in colour:
                impostor[o] = max(float(v), impostor.get(o, -np.inf))
    if impostor:
        floors["colour"] = {o: min((1.0 - margin) * v, min(colour[o])) for o, v in sorted(impostor.items())}
    return floors


def _leads(f: np.ndarray, best: np.ndarray) -> np.ndarray:
    """Per row of ``f`` (rows x objects, -inf where not scored), the relative lead ``(F - F2) / F`` of column
    ``best[i]`` over the best other column (0 if there is none); -inf where ``F`` <= 0."""
    n = len(best)
    score = f[np.arange(n), best]
    others = f.copy()
    others[np.arange(n), best] = -np.inf
    second = np.maximum(others.max(axis=1, initial=-np.inf), 0.0) if f.shape[1] > 1 else np.zeros(n)
    return np.where(score > 0, (score - second) / np.where(score > 0, score, 1.0), -np.inf)


def _open_set(table: _Table, impostors: _Table, weights: Mapping[str, float], vc: VoteConfig) -> tuple[float, float]:
    """How well ``weights`` keep never-learned objects out while taking the learned ones, judged as the vote
    decides: (share of errors, separation). Errors: held-out views the vote would reject (their object's fused
    score below its threshold, ``calibration_slack`` x the median of its held-out views, or ahead of the
    runner-up by less than ``min_margin`` of it) and impostor views it would accept as the object they score
    best for; over both. Separation: the mean over impostor views of ``(m - F) / m`` (at most 1), ``F`` that
    object's fused score and ``m`` its median. (0, 0) without impostors."""
    if not len(impostors.truth):
        return 0.0, 0.0
    slack, margin = vc.calibration_slack, vc.min_margin
    own = _medians(table, weights, 1.0)
    f, ok = table.fused(weights)
    rows = np.flatnonzero(ok)
    truth = table.truth[rows]
    level = np.array([own.get(table.objects[j], np.nan) for j in truth])
    taken = (f[rows, truth] >= slack * level - 1e-9) & (_leads(f[rows], truth) >= margin - 1e-9)
    fi, _ = impostors.fused(weights)
    fi = np.where((impostors.scored & impostors.has[:, :, None]).any(axis=0), fi, -np.inf)
    win = fi.argmax(axis=1)
    level = np.array([own.get(impostors.objects[j], np.nan) for j in win])
    score = fi[np.arange(len(win)), win]
    judged = np.isfinite(level) & (level > 0) & np.isfinite(score)
    if not judged.any():
        return 0.0, 0.0
    accepted = (score >= slack * level - 1e-9) & (_leads(fi, win) >= margin - 1e-9)
    errors = (int((~taken).sum()) + int(accepted[judged].sum())) / (len(rows) + int(judged.sum()))
    return errors, float(np.minimum(1.0, (level[judged] - score[judged]) / level[judged]).mean())


def calibrate(held: Sequence[HeldOut], vc: VoteConfig, impostors: Sequence[HeldOut] = (),
              sightings: Sequence[HeldOut] = ()) -> Calibration:
    """Weights and thresholds from held-out views and impostor views (module doc); :meth:`Calibration.empty` when
    there are neither. ``sightings``: the held-out views' synthetic sightings, ranked in their view's fold (the
    ORB floors only)."""
    if not held and not impostors:
        return Calibration.empty()
    cues: list[str] = [c for c in CUES if any(c in h.scores for h in [*held, *impostors])]
    table, imp = _Table.of(held, cues), _Table.of(impostors, cues)
    real = _Table.of([h for h in held if not h.synthetic], cues)  # a sighting sets no threshold (module doc)
    slack = vc.calibration_slack
    weights: dict[str, float] = {}
    accuracy: dict[str, float] = {}
    if held:
        accuracy = {c: _rating(_Table.of([h for h in held if c in h.scores], [c]), {c: 1.0})[0]
                    for c in cues if any(c in h.scores for h in held)}
        chance = 1.0 / max(2, len({h.object for h in held}))
        reliable = np.array([max(0.0, (accuracy.get(c, 0.0) - chance) / (1.0 - chance)) for c in cues])
        judged = bool(len(real.truth))  # only sightings: no real level to judge the open set by (module doc)
        if not reliable.any() or not judged:
            reliable = np.array([max(0.0, float(getattr(vc, f"weight_{c}"))) for c in cues])
        direction = reliable / np.linalg.norm(reliable) if reliable.any() else reliable

        def key(w: dict[str, float]) -> tuple[float, float, float, float]:
            right, _ = _rating(table, w)
            errors, separation = _open_set(real, imp, w, vc) if judged else (0.0, 0.0)  # at real levels only
            v = np.array([w[c] for c in cues])
            closeness = float(v @ direction / np.linalg.norm(v)) if v.any() else 0.0
            return (round(right, 9), -round(errors, 9), round(separation, 9), closeness)

        weights = max(_grid(cues), key=key)
        if len(table.objects) < 2 and "colour" in cues:  # one object: only colour is open-set evidence (module doc)
            weights = {c: float(c == "colour") for c in cues}
        accuracy["fused"] = _rating(table, weights)[0]
    # the weights the vote will use: the calibrated ones, else the configured ones (renormalised per subset)
    use = weights or {c: float(getattr(vc, f"weight_{c}")) for c in cues}
    cue_thresholds = {c: {**_impostor_levels(imp, {c: 1.0}, slack), **_medians(real, {c: 1.0}, slack)}
                      for c in cues}
    fused_thresholds: dict[str, dict[str, float]] = {}
    for r in range(1, len(cues) + 1):
        for subset in itertools.combinations(cues, r):
            sub = {c: use[c] for c in subset}
            per = {**_impostor_levels(imp, sub, slack), **_medians(real, sub, slack)}
            if per:
                fused_thresholds[cue_key(subset)] = dict(sorted(per.items()))
    n_synthetic = sum(h.synthetic for h in held)
    return Calibration(weights, {c: dict(sorted(t.items())) for c, t in cue_thresholds.items()}, fused_thresholds,
                       accuracy, len(held) - n_synthetic, len(impostors), n_synthetic,
                       _colour_levels(held, impostors, slack), _floors(held, sightings, impostors, weights,
                                                                     vc.min_margin))


def calibrates(cfg: OcularConfig) -> bool:
    """Whether ``cfg`` calibrates at all (score fusion, either form, with ``vote.calibration_folds`` >= 2)."""
    return cfg.vote.calibration_folds >= 2 and cfg.vote.fusion != "labels"


def calibrate_index(index: Any, models: Sequence[tuple[str, _Model]]) -> Calibration:
    """The calibration of a :class:`~ocular_skill.perception.pipeline.StoreIndex` over ``models`` (the store's
    items): held-out views ranked by fresh indexes of the same class with calibration off. What
    ``StoreIndex.refresh`` calls; :meth:`Calibration.empty` when ``vote.calibration_folds`` < 2."""
    cfg: OcularConfig = index.cfg
    if not calibrates(cfg):
        return Calibration.empty()
    from ocular_skill.perception.features2d import OrbFeatures
    from ocular_skill.perception.sightings import sighting_scores
    from ocular_skill.perception.store_index import Features2D, Features3D

    off = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_folds=0))
    kind = cfg.shape.descriptor

    def f2d(view: Any) -> Any:  # a learned view or a sighting (no stamp) as the 2D query a frame would give
        orb = OrbFeatures(np.zeros((len(view.orb), 2), np.float32), view.orb)
        return Features2D(orb, view.colour, getattr(view, "stamp", 0.0))

    def f3d(view: Any) -> Any | None:
        ok = view.shape_kind == kind and view.shape.size > 0
        return Features3D(view.shape, view.shape_kind, view.n_points, view.stamp) if ok else None

    last: list[Any] = []

    def make_index() -> Any:
        """A fresh recogniser whose ORB index starts from the previous fold's (its vocabulary is kept, as the tree
        keeps it; unchanged objects keep their stacked descriptors); never from ``index`` itself, so the answer
        is the same whether or not ``index`` was refreshed (the background worker's is not). The previous fold's
        other indexes are gone by now: their memory goes back to the system first (:func:`allocator.release`)."""
        previous_orb = getattr(last[0], "orb_index", None) if last else None
        last.clear()
        release()
        fresh = type(index)(off)
        if previous_orb is not None:
            fresh.orb_index = previous_orb
        last.append(fresh)
        return fresh

    seen: list[HeldOut] = []  # the held-out views' sightings, ranked in their folds (the ORB floors)
    held = held_out_scores(models, make_index, cfg, f2d, f3d, seen)
    held += sighting_scores(models, make_index, cfg, f2d)  # objects with one view: their synthetic sightings
    impostors = impostor_scores(models, make_index, cfg, f2d, f3d)
    return calibrate(held, cfg.vote, impostors, seen)
