"""``ocular demo``: the whole skill on the built-in synthetic session, on a machine without a camera.

Renders the synthetic session (deterministic for a seed; rendering, at ~7 ms a frame, is cheaper than reading
back a multi-gigabyte uncompressed bag, so nothing is cached on disk), replays it frame by frame through the
default YAML tree with a fresh temporary object store at maximum speed, and prints the recognition report.
``ocular synth OUT.mcap`` writes the same session as a bag for ``ocular replay``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from ocular_skill.cli import UserError
from ocular_skill.cli.replay import (
    SessionInterrupted,
    add_run_options,
    check_outputs,
    finish,
    finish_interrupted,
    note_relearned,
    parse_labels,
    run_session,
)
from ocular_skill.cli.synth import add_session_options
from ocular_skill.config import load_config
from ocular_skill.session import SessionFrame, learning_matched
from ocular_skill.sources import with_skeleton_source
from ocular_skill.yamlsupport import YamlError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="learn and recognise objects in the built-in synthetic session, then report")
    add_session_options(p)
    add_run_options(p, labels_default="the session's object names, red_box, striped_can, ...",
                    report_default="ocular-demo-report")
    p.set_defaults(func=_main, report=Path("ocular-demo-report"))  # --labels: default, the objects' own names


def _main(args: argparse.Namespace) -> int:
    from ocular_skill.sim.session import generate_session

    try:
        config = with_skeleton_source(load_config(args.config), args.skeleton)
    except YamlError as exc:
        raise UserError(str(exc)) from None
    # the session's learn stretches are long enough for --views views, so learn exactly that many; the learning
    # section checks the number as it checks learning.views from --config (load_config gives that a YamlError)
    try:
        config = learning_matched(config, args.views)
    except ValueError as exc:
        raise UserError(f"--views {args.views}: {exc}") from None
    try:
        script = generate_session(objects=args.objects, views=args.views, seed=args.seed)
    except ValueError as exc:
        raise UserError(f"cannot generate the session: {exc}") from None
    labels = parse_labels(args.labels) if args.labels else script.object_names
    check_outputs(args, config)
    note_relearned(labels, args.store, "--labels" if args.labels else "the session's name")
    names = ", ".join(script.object_names)
    intro = (
        "ocular demo: a simulated person stands 1.5 m in front of a Kinect-like RGB-D camera (640x480, 30 Hz).\n"
        f"They stretch an arm towards the camera to teach the robot each of {args.objects} objects ({names}),\n"
        f"turning it while {args.views} views are captured one second apart, then hold each near the body to have\n"
        "it recognised, then show an empty hand and an object the robot never learned.\n"
        f"The session ({script.duration:.0f} s, {script.n_frames} frames, seed {args.seed}) is rendered as it is "
        f"replayed through {args.tree}\n"
        + (f"learning into the object store {args.store}.\n" if args.store else "with a fresh, empty object store.\n")
    )
    with tempfile.TemporaryDirectory(prefix="ocular-demo-store-") as tmp:
        store_dir = args.store if args.store is not None else Path(tmp)
        frames = script.frames()
        if config.skeleton.source == "depth":  # withheld, not only ignored: the skeleton comes from depth alone
            frames = (SessionFrame(item.frame, None, item.truth) for item in frames)
        try:
            result = run_session(frames, tree=args.tree, config=config, store_dir=store_dir,
                                 speed=args.speed, total=script.n_frames, quiet=args.quiet,
                                 labels=labels, store_kept=args.store is not None,
                                 before_run=lambda: print(intro, flush=True))
        except SessionInterrupted as exc:
            finish_interrupted(exc, args.report)
            raise
    finish(result, args.report)
    return 0
