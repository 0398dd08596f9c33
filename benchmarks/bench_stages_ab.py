"""The per-frame stage functions of another checkout against this tree's, on the inputs the speed session gives them.

A stage change (issue 12) is judged by two questions: does it give the same answers, and is it faster? The
end-to-end ``ocular bench speed`` answers the second only to within the machine's run-to-run spread, so this
script compares the functions themselves, in one process: it replays the first ``--frames`` frames of the
speed bench's session (:func:`~ocular_skill.evaluation.speed.run_scale`; a store of 10 objects x 10 views, or
``--objects``) with this tree, keeps a sample of the inputs of each stage function, then calls the base
checkout's function and this tree's on each kept input, checks that the outputs are equal (arrays bit for bit,
NaN included) and times both, alternating which goes first from round to round::

    git worktree add /tmp/base <commit>
    taskset -c 0 .venv/bin/python benchmarks/bench_stages_ab.py --base /tmp/base

The base's modules are loaded from their files under other names (``base_roi`` ...), so they use this tree's
config and types, and the base's methods are called on this tree's objects: the comparison holds for changes
inside the functions compared, not for what they call on those objects (the base's ``_InvertedFile.pairs``
calls this tree's ``Vocabulary.probe``, for example). Times are
CPU time per call (``time.process_time``), with the garbage collector off and glibc malloc tuned as the tree
tunes it; a call right after another on the same input finds warmer caches than a tick does, so the ratio is the
figure to read, not the absolute milliseconds.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import sys
import time
import types
from collections.abc import Callable, Sequence
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.allocator import tune
from ocular_skill.perception import features2d, features3d, match3d, orb_index, pipeline, roi

STAGES = ("roi", "features2d", "features3d", "match3d", "orb_index")
"""The modules (``ocular_skill/perception/<name>.py``) whose functions are compared."""


def load_base(root: Path) -> dict[str, types.ModuleType]:
    """The base checkout's stage modules, each under the name ``base_<name>``."""
    out = {}
    for name in STAGES:
        path = root / "ocular_skill" / "perception" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(f"base_{name}", path)
        if spec is None or spec.loader is None:
            raise SystemExit(f"bench_stages_ab: cannot load {path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        out[name] = module
    return out


def same(a: Any, b: Any) -> bool:
    """Equal outputs: arrays by dtype and value (NaN equal to NaN), tuples and dataclasses field by field."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f")))
    if is_dataclass(a) and not isinstance(a, type):
        return type(a).__name__ == type(b).__name__ and all(
            same(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


class Capture:
    """Keeps every ``every``-th call's arguments of a stage function, at most ``limit`` of them."""

    def __init__(self, every: int, limit: int) -> None:
        self.every, self.limit, self.calls = every, limit, 0
        self.kept: list[tuple[Any, ...]] = []

    def wrap(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn``, keeping the arguments of the calls :meth:`keep` selects."""

        def kept(*args: Any) -> Any:
            self.keep(args)
            return fn(*args)

        return kept

    def keep(self, args: tuple[Any, ...]) -> None:
        self.calls += 1
        if self.calls % self.every == 0 and len(self.kept) < self.limit:
            self.kept.append(tuple(np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in args))


WRAPPED = (("roi_3d", roi, "_roi_3d", 7, 150), ("extract_orb", pipeline, "extract_orb", 5, 200),
           ("shape_descriptors", pipeline, "shape_descriptors", 3, 200),
           ("shape_search", match3d.ShapeIndex, "search", 3, 200),
           ("orb_pairs", orb_index._InvertedFile, "pairs", 3, 300))
"""(name, module or class, attribute, keep every n-th call, at most): the stage functions whose inputs are kept,
where the tree looks them up."""


def capture(frames: int, objects: int) -> dict[str, Capture]:
    """Replay ``frames`` frames of the speed session into a store of ``objects`` objects with each stage function
    of :data:`WRAPPED` wrapped to keep its inputs."""
    from ocular_skill.evaluation.speed import run_scale

    kept: dict[str, Capture] = {}
    originals = []
    for name, owner, attribute, every, limit in WRAPPED:
        original = getattr(owner, attribute)
        kept[name] = Capture(every, limit)
        originals.append((owner, attribute, original))
        setattr(owner, attribute, kept[name].wrap(original))
    try:
        run_scale(objects, 10, frames=frames, timer="cpu")
    finally:
        for owner, attribute, original in originals:
            setattr(owner, attribute, original)
    return kept


def compare(name: str, inputs: Sequence[tuple[Any, ...]], base: Callable[..., Any], new: Callable[..., Any],
            rounds: int) -> None:
    """Print how many inputs give other outputs, and both functions' median and mean CPU ms per call."""
    if not inputs:  # e.g. the ORB inverted file before the session has learned enough for one
        print(f"{name:18s} {0:6d}  (not called in these frames)", flush=True)
        return
    differ = sum(not same(base(*args), new(*args)) for args in inputs)
    times: dict[str, list[float]] = {"base": [], "new": []}
    now = time.process_time
    for r in range(rounds):
        for args in inputs:
            for which in (("base", "new") if r % 2 == 0 else ("new", "base")):
                fn = base if which == "base" else new
                t0 = now()
                fn(*args)
                times[which].append((now() - t0) * 1000.0)
    b, n = np.asarray(times["base"]), np.asarray(times["new"])
    ratio = n.mean() / b.mean() if b.mean() > 0 else float("nan")
    print(f"{name:18s} {len(inputs):6d} {differ:7d} {np.median(b):9.3f} {b.mean():9.3f} {np.median(n):9.3f} "
          f"{n.mean():9.3f} {ratio:7.2f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, required=True, help="root of the checkout to compare with")
    ap.add_argument("--frames", type=int, default=3000, help="session frames to replay for the inputs")
    ap.add_argument("--rounds", type=int, default=5, help="timed calls per input and function")
    ap.add_argument("--objects", type=int, default=10, help="objects in the store (as ocular bench speed)")
    args = ap.parse_args()
    base = load_base(args.base)
    kept = capture(args.frames, args.objects)
    tune()
    gc.collect()
    gc.disable()
    print(f"base {args.base}, {args.objects} objects x 10 views, {args.frames} frames, {args.rounds} rounds; "
          "CPU ms per call")
    print(f"{'stage':18s} {'inputs':>6s} {'differ':>7s} {'base p50':>9s} {'mean':>9s} {'new p50':>9s} {'mean':>9s} "
          f"{'new/base':>7s}")
    compare("roi_3d", kept["roi_3d"].kept, base["roi"]._roi_3d, roi._roi_3d, args.rounds)
    compare("extract_orb", kept["extract_orb"].kept, base["features2d"].extract_orb, features2d.extract_orb,
            args.rounds)
    compare("shape_descriptors", kept["shape_descriptors"].kept, base["features3d"].shape_descriptors,
            features3d.shape_descriptors, args.rounds)
    compare("shape_search", kept["shape_search"].kept, base["match3d"].ShapeIndex.search, match3d.ShapeIndex.search,
            args.rounds)
    compare("orb_pairs", kept["orb_pairs"].kept, base["orb_index"]._InvertedFile.pairs,
            orb_index._InvertedFile.pairs, args.rounds)


if __name__ == "__main__":
    main()
