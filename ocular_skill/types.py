"""Core data types shared by every stage: RGB-D frames, skeletons, descriptors and rankings.

Conventions (used everywhere in the package):
- Camera optical frame: x right, y down, z forward, metres.
- Colour images are RGB (not OpenCV's BGR), HxWx3 uint8.
- Depth images are HxW float32 metres; NaN or 0 means "no data".
- Times are seconds (float) on the injected clock (see :mod:`ocular_skill.clock`).
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ocular_skill.vocabulary import CUES as CUES  # re-exported; the recognition cues are defined in vocabulary

UNKNOWN = "unknown"
"""Label returned by matchers and the vote when no object wins clearly."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the depth-registered colour camera (from ``sensor_msgs/CameraInfo``)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if not all(np.isfinite(v) and abs(v) <= 1e6 for v in (self.fx, self.fy, self.cx, self.cy)):
            raise ValueError(f"camera intrinsics must be finite pixels (at most 1e6), got fx={self.fx}, fy={self.fy}, "
                             f"cx={self.cx}, cy={self.cy}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"camera intrinsics: focal lengths must be > 0, got fx={self.fx}, fy={self.fy}")
        if not (self.width > 0 and self.height > 0):
            raise ValueError(f"camera intrinsics: image size must be > 0, got {self.width}x{self.height}")

    @classmethod
    def from_matrix(cls, k: Any, width: int, height: int) -> CameraIntrinsics:
        """Build from a 3x3 K matrix (or its 9 row-major values, as in CameraInfo.k)."""
        m = np.asarray(k, dtype=float).reshape(3, 3)
        return cls(float(m[0, 0]), float(m[1, 1]), float(m[0, 2]), float(m[1, 2]), int(width), int(height))

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project Nx3 camera-frame points to Nx2 pixel coordinates (u, v); z must be > 0."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        z = p[:, 2]
        return np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1)

    def backproject(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Back-project pixel coordinates with depth z (metres) to Nx3 camera-frame points."""
        z = np.asarray(z, dtype=float)
        x = (np.asarray(u, dtype=float) - self.cx) * z / self.fx
        y = (np.asarray(v, dtype=float) - self.cy) * z / self.fy
        return np.stack([x, y, z], axis=-1)

    def depth_to_points(self, depth: np.ndarray) -> np.ndarray:
        """Back-project a whole HxW depth image to an HxWx3 organised cloud (NaN where no data)."""
        d = np.asarray(depth, dtype=np.float32)
        if d.shape != (self.height, self.width):
            raise ValueError(f"depth image is {d.shape[1]}x{d.shape[0]}, intrinsics are {self.width}x{self.height}")
        d = np.where(np.isfinite(d) & (d > 0), d, np.nan)
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        return self.backproject(u, v, d).astype(np.float32)


@dataclass
class RGBDFrame:
    """One registered colour + depth frame with its intrinsics and stamp."""

    color: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    stamp: float

    def __post_init__(self) -> None:
        c, d, k = self.color, self.depth, self.intrinsics
        if not isinstance(c, np.ndarray) or c.ndim != 3 or c.shape[2] != 3 or c.dtype != np.uint8:
            raise ValueError(f"RGBDFrame.color must be HxWx3 uint8, got {getattr(c, 'shape', type(c))}")
        if not isinstance(d, np.ndarray) or d.ndim != 2:
            raise ValueError(f"RGBDFrame.depth must be HxW, got {getattr(d, 'shape', type(d))}")
        if c.shape[:2] != d.shape:
            raise ValueError(f"RGBDFrame colour is {c.shape[1]}x{c.shape[0]} but depth is {d.shape[1]}x{d.shape[0]}")
        if (k.height, k.width) != d.shape:
            raise ValueError(f"RGBDFrame images are {d.shape[1]}x{d.shape[0]}, intrinsics say {k.width}x{k.height}")
        if not np.issubdtype(d.dtype, np.floating):
            raise ValueError(f"RGBDFrame.depth must be float metres, got {d.dtype} (16UC1 millimetres: divide by "
                             "1000 first)")
        if d.dtype != np.float32:
            self.depth = d.astype(np.float32)


# Canonical joint names (NITE / openni_tracker style, the person's own left/right).
JOINTS = (
    "head",
    "neck",
    "torso",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_foot",
)


@dataclass
class Skeleton:
    """A tracked person: canonical joint name -> xyz in the camera optical frame, with confidences in [0, 1]."""

    joints: dict[str, np.ndarray]
    confidence: dict[str, float] = field(default_factory=dict)
    stamp: float = 0.0
    user_id: int = 0

    def __post_init__(self) -> None:
        for name, xyz in list(self.joints.items()):
            a = np.asarray(xyz, dtype=float).reshape(-1)
            if a.shape != (3,):
                raise ValueError(f"Skeleton joint '{name}' must have 3 coordinates, got {a.shape}")
            self.joints[name] = a

    def get(self, name: str, min_confidence: float = 0.0) -> np.ndarray | None:
        """The joint's position if present, finite and at least ``min_confidence`` confident (a NaN confidence is
        not), else None."""
        xyz = self.joints.get(name)
        if xyz is None or not np.all(np.isfinite(xyz)):
            return None
        if not self.confidence.get(name, 1.0) >= min_confidence:  # a NaN confidence is no confidence
            return None
        return xyz


@dataclass
class ViewDescriptors:
    """Everything recognition keeps of one view of an object: descriptors only, never pixels.

    - ``orb``: Nx32 uint8 ORB descriptors of the masked 2D crop (N may be 0).
    - ``colour``: 1-D float32 colour histogram of the masked pixels, summing to 1 (all zeros if no pixels).
    - ``shape``: MxD float32 per-point 3D descriptors (D=125 for PFH, 33 for FPFH; M may be 0).
    - ``shape_kind``: "pfh" or "fpfh".
    - ``n_points``: points in the 3D ROI after filtering and downsampling.
    """

    orb: np.ndarray
    colour: np.ndarray
    shape: np.ndarray
    shape_kind: str
    n_points: int
    stamp: float = 0.0

    @property
    def n_keypoints(self) -> int:
        return int(self.orb.shape[0])


@dataclass(frozen=True)
class Sighting:
    """The 2D descriptors of one synthetic sighting of an object's learned view (its crop re-rendered as another
    sighting would show it, :mod:`ocular_skill.perception.sightings`): ``orb`` Nx32 uint8, ``colour`` the 1-D
    histogram. Kept with the object, for the calibration (a one-view object's weights, held-out views' ORB
    floors); never matched."""

    orb: np.ndarray
    colour: np.ndarray


@dataclass(frozen=True)
class Ranking:
    """One cue's answer for one frame: objects sorted by score (best first) and the decided label.

    ``label`` is the best object, or :data:`UNKNOWN` when its score is below the cue's threshold or not
    clearly ahead of the second best. ``scores`` holds (name, score) for every known object.
    """

    cue: str
    label: str
    scores: tuple[tuple[str, float], ...] = ()

    @property
    def best_score(self) -> float:
        return self.scores[0][1] if self.scores else 0.0


def decide_ranking(cue: str, names: Sequence[str], scores: Sequence[float] | np.ndarray, min_score: float,
                   min_margin: float) -> Ranking:
    """Every object ranked by score (best first, ties by name); the label is :data:`UNKNOWN` unless the best is
    clear: above zero, at least ``min_score``, strictly ahead of the second and by ``min_margin`` x best.

    The one decision rule of every cue, so ORB, colour and 3D say "unknown" on the same grounds."""
    order = sorted(range(len(names)), key=lambda i: (-float(scores[i]), names[i]))
    ranked = tuple((names[i], float(scores[i])) for i in order)
    if not ranked:
        return Ranking(cue, UNKNOWN, ())
    best = ranked[0][1]
    second = ranked[1][1] if len(ranked) > 1 else 0.0
    if best <= 0.0 or best < min_score or best == second or (best - second) < min_margin * best:
        return Ranking(cue, UNKNOWN, ranked)
    return Ranking(cue, ranked[0][0], ranked)


class ScoreRow(Mapping[str, float]):
    """One cue's score of every object for one query, as a read-only mapping name -> score held in a names tuple
    (sorted, shared by every row over the same objects) and a float64 array: about 1 KB at 100 objects where a
    dict takes 7 KB. The calibration keeps one per held-out view and cue (1 200 views x 3 cues at 100 objects x 10
    views: their dicts were 25 of the worker process's MB, issue 12)."""

    __slots__ = ("_names", "_values")
    _shared: ClassVar[dict[tuple[str, ...], tuple[str, ...]]] = {}
    _SHARED_MAX: ClassVar[int] = 64  # distinct object sets remembered (a store's changes make new ones)

    def __init__(self, scores: Mapping[str, float] | Iterable[tuple[str, float]]) -> None:
        pairs = sorted(scores.items() if isinstance(scores, Mapping) else scores)
        names = tuple(n for n, _ in pairs)
        if len(set(names)) != len(names):
            raise ValueError(f"ScoreRow: object names must be unique, got {list(names)}")
        shared = self._shared
        if names not in shared and len(shared) >= self._SHARED_MAX:
            shared.clear()
        self._names = shared.setdefault(names, names)
        self._values = np.array([v for _, v in pairs], np.float64)

    def __getitem__(self, name: str) -> float:
        i = bisect.bisect_left(self._names, name)
        if i == len(self._names) or self._names[i] != name:
            raise KeyError(name)
        return float(self._values[i])

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def items(self) -> Any:  # zip of the two arrays: Mapping's default looks every name up
        return zip(self._names, self._values.tolist(), strict=True)

    def __repr__(self) -> str:
        return f"ScoreRow({dict(self.items())!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (ScoreRow, (list(self.items()),))
