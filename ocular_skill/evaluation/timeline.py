"""The timeline of a replayed session: one :class:`TimelineRecord` per frame (ground truth, the skill's gesture
mode, the vote's decision, every cue's per-frame prediction, learning progress, published answers), gathered by
the replay driver into a :class:`Timeline` and scored by :func:`ocular_skill.evaluation.scoring.evaluate`.

On disk (``timeline.json``, :meth:`Timeline.save_json` / :meth:`Timeline.load_json`) it is one JSON object
``{"format": "ocular_skill.timeline", "version": 1, "learned": [names], "records": [one object per record]}``,
written one record per line so that it diffs well. Every record and file is checked on the way in; a malformed
one raises :class:`TimelineError` saying where and what.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, overload

from ocular_skill.vocabulary import GESTURE_MODES as GESTURES  # the skill's and the ground truth's gesture modes

TIMELINE_FORMAT = "ocular_skill.timeline"
TIMELINE_VERSION = 1


class TimelineError(ValueError):
    """A timeline (record, file or its contents) is malformed; the message says where and what."""


def _check_name(value: Any, what: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise TimelineError(f"{what} must be a non-empty string or null, got {value!r}")
    return value


def _check_number(value: Any, what: str, *, optional: bool = False) -> float | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        kind = "a finite number or null" if optional else "a finite number"
        raise TimelineError(f"{what} must be {kind}, got {value!r}")
    return float(value)


@dataclass
class TimelineRecord:
    """What happened at one replayed frame (:mod:`~ocular_skill.evaluation.scoring` says how each field is scored).

    ``t``: seconds since the session started. ``truth_object``: the object in the hand (None = empty hand; an
    object the skill never learned keeps its own name). ``truth_gesture``: "learn" / "recognise" / "none", or
    None when the session has no ground truth. ``mode``: the skill's gesture mode. ``fused``: the vote's decision
    label (UNKNOWN included), None = no decision. ``orb`` / ``colour`` / ``shape``: each cue's per-frame
    prediction made on this frame's tick, None when there was none (3D and, interleaved, ORB describe a frame on
    one tick and are matched on the next: their prediction is of the frame before). ``learning``: the object
    being learned, if any; ``views``: views of it captured so far. ``published``: the answer published at this
    frame, if any; ``confidence``: the decision's confidence, if any.
    """

    t: float
    truth_object: str | None
    truth_gesture: str | None
    mode: str
    fused: str | None = None
    orb: str | None = None
    colour: str | None = None
    shape: str | None = None
    learning: str | None = None
    views: int = 0
    published: str | None = None
    confidence: float | None = None

    def __post_init__(self) -> None:
        self.t = _check_number(self.t, "t")  # type: ignore[assignment]
        for name in ("truth_object", "fused", "orb", "colour", "shape", "learning", "published"):
            _check_name(getattr(self, name), name)
        if self.truth_gesture is not None and self.truth_gesture not in GESTURES:
            allowed = ", ".join(GESTURES)
            raise TimelineError(f"truth_gesture must be one of {allowed} or null, got {self.truth_gesture!r}")
        if self.mode not in GESTURES:
            raise TimelineError(f"mode must be one of {', '.join(GESTURES)}, got {self.mode!r}")
        if isinstance(self.views, bool) or not isinstance(self.views, numbers.Integral) or self.views < 0:
            raise TimelineError(f"views must be an integer >= 0, got {self.views!r}")
        self.views = int(self.views)
        self.confidence = _check_number(self.confidence, "confidence", optional=True)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any, where: str = "record") -> TimelineRecord:
        """Build from a JSON object; every key is required except the defaulted ones. Errors name ``where``."""
        if not isinstance(data, Mapping):
            raise TimelineError(f"{where} must be a JSON object, got {type(data).__name__}")
        known = [f.name for f in fields(cls)]
        extra = [k for k in data if k not in known]
        if extra:
            raise TimelineError(f"{where}: unknown field(s) {', '.join(map(repr, extra))}; known: {', '.join(known)}")
        missing = [k for k in ("t", "truth_object", "truth_gesture", "mode") if k not in data]
        if missing:
            raise TimelineError(f"{where}: missing field(s) {', '.join(missing)}")
        try:
            return cls(**data)
        except TimelineError as exc:
            raise TimelineError(f"{where}.{exc}") from None


@dataclass
class Timeline:
    """Every frame's record, in time order, plus the objects the skill learned (its names, in learning order)."""

    records: list[TimelineRecord] = field(default_factory=list)
    learned: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Iterator[TimelineRecord]:
        """The records in time order: ``for r in result.timeline`` (the README calls it every frame's record)."""
        return iter(self.records)

    @overload
    def __getitem__(self, index: int) -> TimelineRecord: ...
    @overload
    def __getitem__(self, index: slice) -> list[TimelineRecord]: ...
    def __getitem__(self, index: int | slice) -> TimelineRecord | list[TimelineRecord]:
        return self.records[index]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": TIMELINE_FORMAT,
            "version": TIMELINE_VERSION,
            "learned": list(self.learned),
            "records": [r.to_dict() for r in self.records],
        }

    @classmethod
    def from_dict(cls, data: Any, source: str = "timeline") -> Timeline:
        """Build from :meth:`to_dict`'s form; a malformed part raises :class:`TimelineError` naming ``source``."""
        if not isinstance(data, Mapping):
            raise TimelineError(f"{source}: must be a JSON object, got {type(data).__name__}")
        if data.get("format") != TIMELINE_FORMAT:
            raise TimelineError(f"{source}: not an ocular timeline (format is {data.get('format')!r}, "
                                f"expected {TIMELINE_FORMAT!r})")
        if data.get("version") != TIMELINE_VERSION:
            raise TimelineError(f"{source}: timeline version {data.get('version')!r} is not supported "
                                f"(this code reads version {TIMELINE_VERSION})")
        learned = data.get("learned")
        if not isinstance(learned, list):
            raise TimelineError(f"{source}: 'learned' must be a list of names, got {type(learned).__name__}")
        for i, name in enumerate(learned):
            if not isinstance(name, str) or not name:
                raise TimelineError(f"{source}: learned[{i}] must be a non-empty string, got {name!r}")
        records = data.get("records")
        if not isinstance(records, list):
            raise TimelineError(f"{source}: 'records' must be a list, got {type(records).__name__}")
        out = [TimelineRecord.from_dict(r, f"{source}: records[{i}]") for i, r in enumerate(records)]
        timeline = cls(out, list(learned))
        try:
            check_order(timeline)
        except TimelineError as exc:
            raise TimelineError(f"{source}: {exc}") from None
        return timeline

    def save_json(self, path: str | Path) -> Path:
        """Write as JSON, one record per line (diffable, still one JSON document); returns the path."""
        path = Path(path)
        head = json.dumps({k: v for k, v in self.to_dict().items() if k != "records"}, allow_nan=False)
        lines = [json.dumps(r.to_dict(), allow_nan=False) for r in self.records]
        body = ",\n  ".join(lines)
        text = head[:-1] + (f', "records": [\n  {body}\n]}}\n' if lines else ', "records": []}\n')
        path.write_text(text, encoding="utf-8")
        return path

    @classmethod
    def load_json(cls, path: str | Path) -> Timeline:
        """Read a file written by :meth:`save_json`; raises FileNotFoundError or :class:`TimelineError`."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise FileNotFoundError(f"timeline file not found: {path}") from None
        except UnicodeDecodeError as exc:
            raise TimelineError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TimelineError(f"{path}: not valid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
        return cls.from_dict(data, str(path))


def check_order(timeline: Timeline) -> None:
    """Raise :class:`TimelineError` unless the records' times never decrease."""
    for i in range(1, len(timeline.records)):
        if timeline.records[i].t < timeline.records[i - 1].t:
            raise TimelineError(f"records[{i}].t = {timeline.records[i].t} is earlier than records[{i - 1}].t = "
                                f"{timeline.records[i - 1].t}: records must be in time order")
