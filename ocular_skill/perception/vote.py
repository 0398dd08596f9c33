"""The decision over the last frames: the thesis' "system output", extended to three cues.

The 2014 OCULAR system kept the last 30 per-frame predictions of its 2D and its 3D matcher and answered
``argmax_obj  w2d * freq2d(obj) + w3d * freq3d(obj)`` with ``w2d = 0.6``, ``w3d = 0.4``. Here every cue of
:data:`~ocular_skill.types.CUES` keeps its own window, because 3D runs at a lower rate than 2D:

- ``n_c``: predictions in cue ``c``'s window (at most ``window``; the oldest is dropped first), unknowns included.
- ``freq_c(o) = count_c(o) / n_c``: share of cue ``c``'s buffered predictions that named object ``o``.
  :data:`~ocular_skill.types.UNKNOWN` counts in ``n_c`` (a window of unknowns gives every object a low
  frequency) but is never a candidate object.
- Active cues ``A = {c : n_c > 0}``. A cue without predictions drops out of the fusion entirely.
- Normalised weights ``v_c = w_c / sum_{c' in A} w_c'`` for ``c`` in ``A`` (``w_c`` = ``VoteConfig.weight_<c>``).
- Fused score ``S(o) = sum_{c in A} v_c * freq_c(o)``, a weighted mean of frequencies, so in [0, 1].

With only ``orb`` and ``shape`` active at 0.6 / 0.4 the weights already sum to 1, ``v = w``, and ``S`` is the
thesis formula exactly. Scaling all weights by the same factor changes nothing.

Adaptive weights (``VoteConfig.adaptive``, requirement FR031): texture-poor objects give ORB few keypoints, so
ORB rarely names them even when they are in the hand. With ``texture[o]`` = mean ORB keypoints per stored view
of ``o`` and ``K = textured_keypoints``:

- ``t_o = min(1, texture[o] / K)``
- ``w_orb(o) = t_o * w_orb``
- ``w_c(o) = w_c + (1 - t_o) * w_orb * w_c / (w_colour + w_shape)`` for ``c`` in (colour, shape): the weight
  taken from ORB goes to colour and shape in proportion to their configured weights (nowhere if both are 0).

The object's total weight is unchanged; ``t_o = 1`` gives the configured weights, ``t_o = 0`` gives ORB none.
``S(o)`` then uses ``v_c(o) = w_c(o) / sum_{c' in A} w_c'(o)``, so every object's score is still a weighted
mean of its frequencies in [0, 1] (0 if its active weights sum to 0). Objects not in ``texture`` use the
configured weights; without ``adaptive`` the texture values are ignored (its objects are still listed in
``Decision.scores``, at 0 if no cue named them).

Score fusion (``VoteConfig.fusion: scores``, the default). A label throws away how sure a cue was; with score
fusion every prediction also carries its cue's scores for every object (``Ranking.scores``), and:

- ``m_c(o)``: mean of cue ``c``'s scores for ``o`` over its window (a prediction without scores counts as 1 for
  its label and 0 for every other object); active cues and their window sizes as above.
- Weights ``v_c``: from the :class:`~ocular_skill.perception.calibration.Calibration` of the learned views when
  there is one (weights that rank held-out learned views best, renormalised over the active cues), else the
  configured (or adaptive) ones normalised as above.
- ``S(o) = sum_{c in A} v_c * m_c(o)``, in [0, 1].
- Acceptance: the winner's ``S`` must reach its own calibrated threshold for these active cues
  (:meth:`~ocular_skill.perception.calibration.Calibration.fused_threshold`: a share of what held-out views of
  it score; for an object learned from one view, a share of what views of the other learned objects score for
  it). A calibration without weights (every object learned from one view) carries thresholds computed with the
  configured weights. Without a threshold (no calibration, or a single object learned) it must reach
  ``sum_{c in A} v_c * min_c``, the weighted mean of the cues' own global thresholds (``matching.orb_min_score``,
  ``colour_min_score``, ``shape_min_score``): the fused score of a query just at every cue's threshold.
- Margin: the winner must lead the runner-up by ``min_margin`` times its own score (scores of different cues
  have different ranges, so the lead is relative). ``min_confidence`` is not used.
- A winner learned from one view (one with a
  :attr:`~ocular_skill.perception.calibration.Calibration.colour_levels` entry: no real held-out views) is judged
  by its colour instead of the margin whenever the colour cue is active: its window-mean colour score ``m_colour``
  must reach its colour level as well as ``S`` its fused threshold, and any lead over the runner-up will do (a
  tie still rejects). LM-O, 1 view, window 5, open set: unseen->unknown 0.755 -> 0.797 and known rejected 0.127
  -> 0.034 (the calibration module's doc has the command and the other figures). Objects with real held-out
  views keep the margin.
- A winner with real held-out views must also reach its cue floors
  (:attr:`~ocular_skill.perception.calibration.Calibration.floors`): its window-mean ORB score (when the weights
  give ORB nothing) and colour score at least the floor of that cue, for the cues active (the calibration
  module's doc has why and the figures).

Confidence fusion (``VoteConfig.fusion: confidence``, opt-in): score fusion as above, except that with two or more
active cues and calibrated weights the winner is ranked by ``S'(o) = sum_c v_c k_c n_c(o)``: ``n_c`` cue ``c``'s
window means min-max normalised over the candidates, ``k_c`` in [0, 1] how sure that cue is on this query
(:func:`_confident`: the peakedness of its own scores), so a cue that finds nothing distinctive (ORB on an unseen
side: votes spread thin) has little say and one with a clear peak more. Acceptance is unchanged and stays on the raw
``S`` the thresholds were calibrated on (the winner's raw ``S`` against its threshold, its colour level and floors);
only the tie and the relative margin are judged on ``S'``. With TEBLID descriptors and ``matching.ratio`` 0.85
(issue 11) CORe50 cross-session top-1 from one view went 0.32 -> 0.42 and LM-O stayed level (0.39 with the
profile since ORB sees only the mask's box, 83f09b2); with the stock ORB
descriptors CORe50 falls (0.24 -> 0.19), hence opt-in (README, the cross-session profile's
row of "Accuracy", has the figures and commands). The decision's ``confidence`` is the winner's raw ``S`` (what
``recognition.decisive_confidence`` and the published answer see); its ``scores`` are ``S'``.

Decision (comparisons allow ``1e-9`` of float rounding, so a score exactly at a threshold passes):

- no predictions, fewer than ``min_frames`` in all windows together, or only unknowns: UNKNOWN;
- winner (highest ``S``; equal scores sort by name) below ``min_confidence``: UNKNOWN;
- winner ahead of the runner-up (0 if there is none) by less than ``min_margin``, or tied with it: UNKNOWN
  (with score fusion, a one-view winner: tied with it, or below its colour level);
- winner below one of its cue floors (score fusion, calibrated): UNKNOWN;
- else the winner, with ``confidence = S(winner)``.

(With score fusion, "below ``min_confidence``" reads "below the winner's acceptance threshold" and the margin is
relative, as described above.)
"""

from __future__ import annotations

import math
import numbers
from collections import Counter, deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

from ocular_skill.config import MatchingConfig, VoteConfig
from ocular_skill.perception.calibration import Calibration
from ocular_skill.types import UNKNOWN, Ranking
from ocular_skill.vocabulary import CUES

EPS = 1e-9
"""Tolerance of the threshold comparisons (scores are sums of float products)."""


@dataclass(frozen=True)
class CuePart:
    """One cue's window at decision time.

    ``label``: its most frequent label (may be UNKNOWN; ties go to the alphabetically first), ``frequency``: that
    label's share of the window, ``n``: predictions in the window, ``weight``: the cue's configured weight
    normalised over the active cues (0 if it has no predictions; adaptive mode adjusts it per object).
    """

    cue: str
    label: str
    frequency: float
    n: int
    weight: float


@dataclass(frozen=True)
class Decision:
    """The vote's answer.

    ``label`` is an object or UNKNOWN; ``confidence`` the winner's fused score in [0, 1] (0 when UNKNOWN: the
    best object's score is still in ``scores``); ``scores`` every candidate object's fused score; ``parts``
    one :class:`CuePart` per cue; ``n_frames`` the predictions in all windows together; ``reason`` why (in
    words, e.g. ``"best 'cup' 0.31 < 0.40"``); ``stamp`` the newest prediction's stamp (None if none).
    """

    label: str
    confidence: float
    scores: dict[str, float] = field(default_factory=dict)
    parts: dict[str, CuePart] = field(default_factory=dict)
    n_frames: int = 0
    reason: str = ""
    stamp: float | None = None

    @classmethod
    def unknown(
        cls,
        reason: str,
        *,
        scores: Mapping[str, float] | None = None,
        parts: Mapping[str, CuePart] | None = None,
        n_frames: int = 0,
        stamp: float | None = None,
    ) -> Decision:
        """An UNKNOWN decision with confidence 0 and the reason in words."""
        return cls(UNKNOWN, 0.0, dict(scores or {}), dict(parts or {}), n_frames, reason, stamp)

    @property
    def is_unknown(self) -> bool:
        return self.label == UNKNOWN

    def decisive(self, threshold: float) -> bool:
        """True when an object won with at least ``threshold`` confidence (e.g. to publish early)."""
        return self.label != UNKNOWN and self.confidence >= threshold - EPS


_MIN_SCORE = {"orb": "orb_min_score", "colour": "colour_min_score", "shape": "shape_min_score"}
"""Each cue's global threshold in :class:`MatchingConfig`: the uncalibrated acceptance of score fusion."""


class Vote:
    """Sliding-window weighted vote over the per-frame predictions of every cue.

    ``matching`` gives the cues' global thresholds that score fusion falls back on without a calibration
    (default: :class:`MatchingConfig`'s defaults).
    """

    def __init__(self, cfg: VoteConfig, matching: MatchingConfig | None = None) -> None:
        if not isinstance(cfg, VoteConfig):
            raise TypeError(f"Vote needs a VoteConfig, got {type(cfg).__name__}")
        if matching is not None and not isinstance(matching, MatchingConfig):
            raise TypeError(f"Vote: matching must be a MatchingConfig, got {type(matching).__name__}")
        self.cfg = cfg
        self.matching = matching if matching is not None else MatchingConfig()
        self._windows: dict[str, deque[tuple[str, float, dict[str, float] | None]]] = {
            c: deque(maxlen=cfg.window) for c in CUES
        }
        self._summaries: dict[str, _Summary] = {}  # per cue, until its window changes (add, reset)

    def add(self, cue: str, label: str, stamp: float, scores: Mapping[str, float] | None = None) -> None:
        """Append one per-frame prediction of ``cue`` (``label`` may be UNKNOWN) with, for score fusion, the cue's
        score of every object (``Ranking.scores`` as a mapping or pairs); the oldest beyond ``window`` goes."""
        window = self._windows.get(cue)
        if window is None:
            raise ValueError(f"vote: unknown cue {cue!r}; known cues: {', '.join(CUES)}")
        if not isinstance(label, str) or not label:
            raise ValueError(f"vote: {cue} prediction label must be a non-empty string, got {label!r}")
        if isinstance(stamp, bool) or not isinstance(stamp, numbers.Real) or not math.isfinite(stamp):
            raise ValueError(f"vote: {cue} prediction stamp must be a finite number of seconds, got {stamp!r}")
        window.append((label, float(stamp), None if scores is None else _check_scores(cue, scores)))
        self._summaries.pop(cue, None)

    def add_ranking(self, ranking: Ranking, stamp: float) -> None:
        """Append a cue's :class:`~ocular_skill.types.Ranking` (its label and its scores) at ``stamp``."""
        if not isinstance(ranking, Ranking):
            raise ValueError(f"vote: expected a Ranking, got {type(ranking).__name__}")
        self.add(ranking.cue, ranking.label, stamp, dict(ranking.scores))

    def reset(self) -> None:
        """Forget every prediction (e.g. when a new object is brought into the hand)."""
        for window in self._windows.values():
            window.clear()
        self._summaries.clear()

    def __len__(self) -> int:
        """Predictions in all windows together."""
        return sum(len(w) for w in self._windows.values())

    def counts(self, cue: str) -> dict[str, int]:
        """Label -> count in ``cue``'s window (UNKNOWN included)."""
        if cue not in self._windows:
            raise ValueError(f"vote: unknown cue {cue!r}; known cues: {', '.join(CUES)}")
        return dict(Counter(label for label, _, _ in self._windows[cue]))

    def mean_scores(self, cue: str) -> dict[str, float]:
        """Object -> mean score over ``cue``'s window (score fusion's ``m_c``; a prediction without scores counts
        1 for its label); every object any prediction scored or named appears."""
        if cue not in self._windows:
            raise ValueError(f"vote: unknown cue {cue!r}; known cues: {', '.join(CUES)}")
        return dict(self._summary(cue).means)

    def _summary(self, cue: str) -> _Summary:
        """``cue``'s window digested for :meth:`decide`, computed once per change of that window: a cue that
        predicts at a lower rate (3D) is not summed again on every tick."""
        summary = self._summaries.get(cue)
        if summary is not None:
            return summary
        window = self._windows[cue]
        n = len(window)
        if not n:
            summary = _Summary(Counter(), (UNKNOWN, 0), None, {})
            self._summaries[cue] = summary
            return summary
        labels, stamps, scored = zip(*window, strict=True)
        counts = Counter(labels)
        dicts: Sequence[dict[str, float]] = scored if None not in scored else [
            ({} if label == UNKNOWN else {label: 1.0}) if scores is None else scores
            for label, scores in zip(labels, scored, strict=True)
        ]
        sums: dict[str, float] = {}
        names = dicts[0].keys()
        if all([d.keys() == names for d in dicts]):
            # the common case, every prediction scored the same objects: each object's sum in window order,
            # as the general loop below adds them, without a dict lookup and store per score
            for obj in names:
                total = 0.0
                for d in dicts:
                    total += d[obj]
                sums[obj] = total
        else:
            get = sums.get
            for d in dicts:
                for obj, v in d.items():
                    sums[obj] = get(obj, 0.0) + v
        summary = _Summary(
            counts=counts,
            top=min(counts.items(), key=lambda kv: (-kv[1], kv[0])),
            stamp=max(stamps),
            means={obj: v / n for obj, v in sums.items()},
        )
        self._summaries[cue] = summary
        return summary

    def weights_for(self, obj: str, texture: Mapping[str, float] | None = None) -> dict[str, float]:
        """Un-normalised weight per cue for ``obj``: configured, or adapted to its texture (see module doc)."""
        cfg = self.cfg
        base: dict[str, float] = {c: float(getattr(cfg, f"weight_{c}")) for c in CUES}
        if not cfg.adaptive or texture is None or obj not in texture:
            return base
        t = min(1.0, float(texture[obj]) / cfg.textured_keypoints)
        moved = (1.0 - t) * base["orb"]
        others = base["colour"] + base["shape"]
        out = dict(base)
        out["orb"] = t * base["orb"]
        if others > 0:
            for c in ("colour", "shape"):
                out[c] = base[c] + moved * base[c] / others
        return out

    def decide(self, texture: Mapping[str, float] | None = None, calibration: Calibration | None = None) -> Decision:
        """Fuse the windows into one :class:`Decision`; ``texture`` (object -> mean ORB keypoints per view) is used
        only in adaptive mode, ``calibration`` (weights and per-object thresholds) only with score fusion."""
        cfg = self.cfg
        if texture is not None:
            _check_texture(texture)
        if calibration is not None and not isinstance(calibration, Calibration):
            raise ValueError(f"vote: calibration must be a Calibration, got {type(calibration).__name__}")
        summaries = {c: self._summary(c) for c in self._windows}
        counts = {c: summary.counts for c, summary in summaries.items()}
        n = {c: len(w) for c, w in self._windows.items()}
        total = sum(n.values())
        stamps = [summary.stamp for summary in summaries.values() if summary.stamp is not None]
        stamp = max(stamps) if stamps else None  # the first of the newest, as over all stamps in cue order
        active = [c for c in CUES if n[c] > 0]
        scoring = cfg.fusion != "labels"
        calibrated = calibration.weights_for(active) if scoring and calibration is not None else None

        config_sum = sum(float(getattr(cfg, f"weight_{c}")) for c in active)
        parts: dict[str, CuePart] = {}
        for c in CUES:
            if n[c] == 0:
                parts[c] = CuePart(c, UNKNOWN, 0.0, 0, 0.0)
                continue
            label, count = summaries[c].top
            if calibrated is not None:
                weight = calibrated[c]
            else:
                weight = float(getattr(cfg, f"weight_{c}")) / config_sum if config_sum > 0 else 0.0
            parts[c] = CuePart(c, label, count / n[c], n[c], weight)

        if total == 0:
            return Decision.unknown("no predictions yet", parts=parts)
        if total < cfg.min_frames:
            return Decision.unknown(
                f"{total} predictions < min_frames {cfg.min_frames}", parts=parts, n_frames=total, stamp=stamp
            )

        if scoring:
            means = {c: summaries[c].means for c in active}
            objects = {obj for c in active for obj in means[c]}
        else:
            means = {c: {obj: k / n[c] for obj, k in counts[c].items()} for c in active}
            objects = {label for c in active for label in counts[c]}
        objects.discard(UNKNOWN)
        if texture is not None:
            objects |= set(texture) - {UNKNOWN}  # known objects that no cue named score 0
        scores: dict[str, float] = {}
        shared = calibrated if calibrated is not None else (
            self.weights_for("", None) if not cfg.adaptive or texture is None else None
        )  # the same weights for every object (None: adaptive, per object)
        shared_sum = sum(shared[c] for c in active) if shared is not None else 0.0
        for obj in sorted(objects):
            if shared is None:
                w = self.weights_for(obj, texture)
                wsum = sum(w[c] for c in active)
            else:
                w, wsum = shared, shared_sum
            scores[obj] = sum([w[c] * means[c].get(obj, 0.0) for c in active]) / wsum if wsum > 0 else 0.0
        raw = scores  # what the calibrated thresholds were measured on
        if cfg.fusion == "confidence" and len(active) > 1 and calibrated is not None and shared_sum > 0:
            sure = {c: _confident(c, means[c], sorted(objects)) for c in active}
            scores = {obj: sum([calibrated[c] * sure[c][obj] for c in active]) / shared_sum for obj in sorted(objects)}

        ranked = sorted(scores.items(), key=lambda kv: (-kv[1], kv[0]))
        if not ranked or ranked[0][1] <= EPS:
            why = "only unknown predictions" if not any(counts[c][UNKNOWN] < n[c] for c in active) else (
                "every cue scores the candidates alike (confidence fusion): tie"
                if scores is not raw and max(raw.values(), default=0.0) > EPS  # each k_c n_c = 0, not "none named"
                else f"no weighted cue named an object (active cues: {', '.join(active)})"
            )
            return Decision.unknown(why, scores=scores, parts=parts, n_frames=total, stamp=stamp)
        best, best_score = ranked[0]
        confidence = raw.get(best, 0.0)  # reported and published on the raw scale the thresholds were measured on
        second, second_score = ranked[1] if len(ranked) > 1 else ("", 0.0)
        lead = best_score - second_score
        vs = f"{best!r} {best_score:.2f} vs {second!r} {second_score:.2f}" if second else f"{best!r} {best_score:.2f}"
        if scoring:
            need, source = self._acceptance(best, active, texture, calibration, calibrated)
            need_lead, margin_what = cfg.min_margin * best_score, f"{cfg.min_margin:.2f} x {best_score:.2f}"
        else:
            need, source = cfg.min_confidence, ""
            need_lead, margin_what = cfg.min_margin, f"{cfg.min_margin:.2f}"
        if confidence < need - EPS:
            return Decision.unknown(
                f"best {best!r} {confidence:.2f} < {need:.2f}{source}",
                scores=scores, parts=parts, n_frames=total, stamp=stamp,
            )
        if second and lead <= EPS:
            return Decision.unknown(f"{vs}: tie", scores=scores, parts=parts, n_frames=total, stamp=stamp)
        level = calibration.colour_levels.get(best) if scoring and calibration is not None else None
        if level is not None and "colour" in active:  # learned from one view: its colour level, no margin
            colour = summaries["colour"].means.get(best, 0.0)
            if colour < level - EPS:
                return Decision.unknown(
                    f"{vs}: colour {colour:.2f} < {level:.2f} (its one-view colour level)",
                    scores=scores, parts=parts, n_frames=total, stamp=stamp,
                )
            return Decision(best, confidence, scores, parts, total, f"{vs} (colour {colour:.2f} >= {level:.2f})",
                            stamp)
        if lead < need_lead - EPS:
            return Decision.unknown(
                f"{vs}: margin {lead:.2f} < {margin_what}",
                scores=scores, parts=parts, n_frames=total, stamp=stamp,
            )
        for cue, floor in (calibration.floors.items() if scoring and calibration is not None else ()):
            level, mean = floor.get(best), summaries[cue].means.get(best, 0.0) if cue in summaries else 0.0
            if level is not None and cue in active and mean < level - EPS:
                return Decision.unknown(
                    f"{vs}: {cue} {mean:.2f} < {level:.2f} (its {cue} floor)",
                    scores=scores, parts=parts, n_frames=total, stamp=stamp,
                )
        return Decision(best, confidence, scores, parts, total, vs, stamp)

    def _acceptance(
        self,
        obj: str,
        active: Sequence[str],
        texture: Mapping[str, float] | None,
        calibration: Calibration | None,
        calibrated: Mapping[str, float] | None,
    ) -> tuple[float, str]:
        """Score fusion: the least fused score ``obj`` needs with these cues active, and where it comes from."""
        if calibration is not None:
            tau = calibration.fused_threshold(obj, active)
            if tau is not None:
                return tau, f" (its calibrated threshold, {'+'.join(active)})"
        w = calibrated if calibrated is not None else self.weights_for(obj, texture)
        wsum = sum(w[c] for c in active)
        if wsum <= 0:
            return 0.0, ""
        floor = sum(w[c] * float(getattr(self.matching, _MIN_SCORE[c])) for c in active) / wsum
        return floor, " (the cues' own thresholds, weighted)"


@dataclass(frozen=True)
class _Summary:
    """One cue's window as :meth:`Vote.decide` uses it: label counts, the most frequent label and its count (ties
    to the alphabetically first; (UNKNOWN, 0) when empty), the newest stamp (None when empty), the mean scores."""

    counts: Counter[str]
    top: tuple[str, int]
    stamp: float | None
    means: dict[str, float]


def _confident(cue: str, means: Mapping[str, float], objects: Sequence[str]) -> dict[str, float]:
    """``fusion: confidence``: one cue's window-mean scores ``s`` over the ``K = len(objects)`` candidates, min-max
    normalised and scaled by how sure the cue is on this query. ORB and 3D (shares of votes): by ``(1 - H / log K)
    ** 2``, ``H`` the entropy of ``s / sum(s)`` (1: every vote on one object, 0: spread evenly, as on an unseen
    side). Colour (a similarity every object gets some of): by ``sqrt(z)``, ``z = (max s - mean s) / (sd(s)
    sqrt(K - 1))`` in [0, 1] (1: one object stands out alone, 0: all alike). Fewer than 2 candidates: unchanged."""
    v = [means.get(obj, 0.0) for obj in objects]
    k = len(v)
    if k < 2:
        return dict(zip(objects, v, strict=True))
    hi, lo = max(v), min(v)
    if hi - lo <= EPS:
        return dict.fromkeys(objects, 0.0)
    if cue == "colour":
        mean = sum(v) / k
        sd = math.sqrt(sum([(x - mean) ** 2 for x in v]) / k)
        sure = math.sqrt(max(0.0, (hi - mean) / (sd * math.sqrt(k - 1)))) if sd > 0 else 0.0
    else:
        total = sum(v)
        h = -sum([x / total * math.log(x / total) for x in v if x > 0]) if total > 0 else math.log(k)
        sure = max(0.0, 1.0 - h / math.log(k)) ** 2
    return {obj: min(1.0, sure * (x - lo) / (hi - lo)) for obj, x in zip(objects, v, strict=True)}


def _check_scores(cue: str, scores: Mapping[str, float] | object) -> dict[str, float]:
    """A prediction's scores as object -> finite float in [0, 1] (pairs or a mapping)."""
    try:
        items = dict(cast(Any, scores)).items()  # any mapping or pairs: checked below
    except (TypeError, ValueError):
        raise ValueError(f"vote: {cue} scores must map object name -> score, got {type(scores).__name__}") from None
    out: dict[str, float] = {}
    for obj, value in items:
        if not isinstance(obj, str) or not obj or obj == UNKNOWN:
            raise ValueError(f"vote: {cue} scores must name learned objects, got {obj!r}")
        if type(value) is float and 0.0 <= value <= 1.0:  # a ranking's own score: the checks below all pass
            out[obj] = value if value else 0.0  # min(1.0, max(0.0, -0.0)) is 0.0
            continue
        ok = not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(value)
        if not ok or not -EPS <= value <= 1 + EPS:
            raise ValueError(f"vote: {cue} score of {obj!r} must be a finite number in [0, 1], got {value!r}")
        out[obj] = min(1.0, max(0.0, float(value)))
    return out


def _check_texture(texture: Mapping[str, float]) -> None:
    """Texture values are mean keypoint counts: finite and >= 0."""
    if not isinstance(texture, Mapping):
        raise ValueError(f"vote: texture must map object name -> mean ORB keypoints, got {type(texture).__name__}")
    for obj, value in texture.items():
        ok = not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0
        if not ok:
            raise ValueError(f"vote: texture[{obj!r}] must be a finite number of keypoints >= 0, got {value!r}")
