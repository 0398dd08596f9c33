"""``ocular synth OUT.mcap``: render the built-in synthetic session into a rosbag2 (MCAP) bag.

OUT is the bag's directory, as for ``ros2 bag record -o OUT``: ``OUT/metadata.yaml`` and the MCAP file
``OUT/<name of OUT>.mcap`` (ros2 bag names it ``OUT_0.mcap``); ``ocular replay`` / ``play`` and ``ros2 bag``
take OUT. Its parent directory must exist (as for ``ocular tree render -o``: a mistyped path is not created).
The bag's MCAP chunks are zstd-compressed by default (``--compression none`` writes faster and replays faster;
the default 65 s session is 3016 MB uncompressed, 2109 MB compressed, 1.43x: its rendered sensor noise
compresses poorly)."""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from ocular_skill.cli import Interrupted, UserError
from ocular_skill.cli.tree import require_output_directory


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="render the built-in synthetic session (person + objects) into a bag")
    p.add_argument("out", type=Path, help="output bag: a new rosbag2 bag directory OUT holding metadata.yaml and "
                                          "OUT/<name>.mcap (x.mcap/x.mcap.mcap; replay, play and ros2 bag "
                                          "take OUT); its parent directory must exist")
    add_session_options(p)
    p.add_argument("--compression", choices=("zstd", "none"), default="zstd",
                   help="MCAP chunk compression (default zstd: 1.43x smaller on this noisy rendered session, "
                        "2109 instead of 3016 MB at the defaults; read by rosbags and ros2 bag)")
    p.set_defaults(func=_main)


def add_session_options(p: argparse.ArgumentParser) -> None:
    """Options shared by ``synth`` and ``demo``."""
    p.add_argument("--objects", type=int, default=3, help="distinct objects to learn and recognise (default 3)")
    p.add_argument("--views", type=int, default=5, help="views per object the learning script allows (default 5)")
    p.add_argument("--seed", type=int, default=0, help="random seed; the same seed renders the same session")


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def write_synthetic_bag(
    out: Path, objects: int, views: int, seed: int, *, quiet: bool = False, compression: str = "zstd"
) -> int:
    """Render the session and write it (MCAP, chunks compressed with ``compression``); returns the number of frames."""
    from ocular_skill.bag.common import BagError
    from ocular_skill.bag.writer import write_session
    from ocular_skill.sim.session import generate_session

    try:
        script = generate_session(objects=objects, views=views, seed=seed)
    except ValueError as exc:
        raise UserError(f"cannot generate the session: {exc}") from None
    if not quiet:
        print(f"Rendering {script.duration:.0f} s of RGB-D frames at 30 Hz: a person learns {_n(objects, 'object')} "
              f"({_n(views, 'view')} each), then shows them again, an empty hand and an unknown object.")
    start = time.monotonic()
    try:
        n = write_session(out, script.frames(), compression=compression)
    except BagError as exc:  # cannot create the bag directory (permissions, a read-only file system ...)
        raise UserError(str(exc)) from None
    if not quiet:
        files = sorted(f for f in out.iterdir() if f.is_file())
        size = sum(f.stat().st_size for f in files)
        print(f"Wrote {n} frames ({size / 1e6:.0f} MB, compression {compression}) in "
              f"{time.monotonic() - start:.1f} s to the bag directory {out}: {', '.join(f.name for f in files)}.")
    return n


def _main(args: argparse.Namespace) -> int:
    if args.out.exists():
        raise UserError(f"{args.out} exists already; remove it or choose another name")
    require_output_directory(args.out)
    try:
        write_synthetic_bag(args.out, args.objects, args.views, args.seed, compression=args.compression)
    except KeyboardInterrupt:
        # the writer closed the bag on the way out: a valid bag of the first frames that replay would take for a
        # whole session. The directory is this run's own (it did not exist), so it goes.
        if args.out.is_dir():
            shutil.rmtree(args.out, ignore_errors=True)
            print(f"ocular: interrupted: removed the unfinished bag {args.out}", file=sys.stderr)
            raise Interrupted from None
        raise
    return 0


