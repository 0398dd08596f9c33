"""Scoring ``ocular bench accuracy``'s answers: confusion matrix, per-object and macro F1, top-1, the open-set
rates, and the per-split spread (see :mod:`ocular_skill.evaluation.accuracy`)."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ocular_skill.evaluation.scoring import class_scores, confusion_matrix
from ocular_skill.types import UNKNOWN


# ---------------------------------------------------------------------------------------------------- answers
@dataclass
class Answers:
    """Per modality, one entry per query: the true class, the answer, the best-scored object (None: nothing
    scored) and the split it came from; plus the seconds spent ranking and voting."""

    true: list[str] = field(default_factory=list)
    split: list[int] = field(default_factory=list)
    predicted: dict[str, list[str]] = field(default_factory=dict)
    top1: dict[str, list[str | None]] = field(default_factory=dict)
    seconds: float = 0.0
    learned: set[str] = field(default_factory=set)
    calibrations: list[dict[str, Any]] = field(default_factory=list)



# -------------------------------------------------------------------------------------------------- scoring
def _rates(true: Sequence[str], pred: Sequence[str]) -> dict[str, float | None]:
    known = [p for t, p in zip(true, pred, strict=True) if t != UNKNOWN]
    unseen = [p for t, p in zip(true, pred, strict=True) if t == UNKNOWN]
    return {
        "unknown_rate": sum(p == UNKNOWN for p in pred) / len(pred) if pred else None,
        "known_rejected": sum(p == UNKNOWN for p in known) / len(known) if known else None,
        "unseen_unknown": sum(p == UNKNOWN for p in unseen) / len(unseen) if unseen else None,
    }


def score(true: Sequence[str], pred: Sequence[str], top1: Sequence[str | None],
          learned: Sequence[str]) -> dict[str, Any]:
    """Confusion matrix, per-object precision/recall/F1, macro F1 (with and without unknown), top-1, rates.

    A figure with nothing to count (0/0: precision of a label never answered, recall of one never true, F1 of
    one neither; every figure when there are no queries) is None, as the rates are, not 0."""
    names = sorted(set(learned))
    extra = sorted({p for p in pred if p not in names and p != UNKNOWN} | {t for t in true if t not in names
                                                                          and t != UNKNOWN})
    labels = [*names, *extra, UNKNOWN]
    m = confusion_matrix(true, pred, labels)
    per = class_scores(m, labels)

    def mean_f1(keys: Sequence[str]) -> float | None:
        vals = [per[k].f1 for k in keys if not per[k].f1_undefined]
        return sum(vals) / len(vals) if vals else None

    known = [(t, b) for t, b in zip(true, top1, strict=True) if t != UNKNOWN]
    return {
        "macro_f1": mean_f1(names),
        "macro_f1_with_unknown": mean_f1([*names, UNKNOWN]),
        "top1": sum(t == b for t, b in known) / len(known) if known else None,
        **_rates(true, pred),
        "n_queries": len(true),
        "per_object": {k: {"precision": None if per[k].precision_undefined else per[k].precision,
                           "recall": None if per[k].recall_undefined else per[k].recall,
                           "f1": None if per[k].f1_undefined else per[k].f1,
                           "support": per[k].support} for k in labels},
        "confusion": m.tolist(),
        "labels": labels,
    }


def _spread(values: Sequence[float | None]) -> dict[str, float] | None:
    v = [x for x in values if x is not None]
    if not v:
        return None
    return {"mean": statistics.fmean(v), "std": statistics.pstdev(v) if len(v) > 1 else 0.0,
            "min": min(v), "max": max(v)}


def results_for(answers: Answers, views: int, modalities: Sequence[str], n_splits: int) -> list[dict[str, Any]]:
    """One result row per modality (pooled), with per-split spread when there are several splits."""
    rows = []
    n = len(answers.true)
    for mod in modalities:
        pred, top1 = answers.predicted.get(mod, []), answers.top1.get(mod, [])
        row: dict[str, Any] = {"views": views, "modality": mod,
                               **score(answers.true, pred, top1, sorted(answers.learned)),
                               "ms_per_query": 1e3 * answers.seconds / n if n else None}
        if n_splits > 1:
            per_split = []
            for k in range(n_splits):
                sel = [j for j in range(n) if answers.split[j] == k]
                if not sel:
                    continue
                t = [answers.true[j] for j in sel]
                p = [pred[j] for j in sel]
                b = [top1[j] for j in sel]
                learned = sorted({x for x in t if x != UNKNOWN})
                s = score(t, p, b, learned)
                per_split.append({k2: s[k2] for k2 in ("macro_f1", "macro_f1_with_unknown", "top1", "unknown_rate",
                                                        "known_rejected", "unseen_unknown")})
            row["splits"] = per_split
            row["spread"] = {k2: _spread([s[k2] for s in per_split]) for k2 in per_split[0]} if per_split else {}
        rows.append(row)
    return rows
