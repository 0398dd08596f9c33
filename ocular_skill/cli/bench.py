"""``ocular bench``: the skill's measured figures, one subcommand per question.

``ocular bench speed`` times every tick and stage of the default tree on the synthetic session at one or more
store sizes (:mod:`ocular_skill.evaluation.speed`). Each subcommand has a ``_register_<name>(sub)`` below,
listed in :data:`BENCHES`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ocular_skill.cli import UserError
from ocular_skill.cli.bench_accuracy import register_accuracy
from ocular_skill.cli.outputs import check_output_file, write_text
from ocular_skill.config import load_config
from ocular_skill.yamlsupport import YamlError


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"expected integers >= 1, got {text!r}")
    return values


def _register_speed(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "speed",
        help="tick and per-stage timing of the default tree at 10 to hundreds of objects (run under taskset -c 0)",
        description="Replay the synthetic session through the default tree into stores of each --objects size "
        "(objects beyond the session's 8 are pre-built synthetic ones) and report per-tick and per-stage "
        "p50/p95/max per mode, ticks over the 33 ms budget, predictions per second per cue, the floor (raw "
        "OpenCV ORB, the matchers' search, Open3D FPFH on the same inputs), the tree overhead (timed, and "
        "sampled in ticks run without the timing wrappers), commit time, "
        "decision latency, peak RSS and the scale table. Measure on one core: taskset -c 0 ocular bench speed.",
    )
    p.add_argument("--objects", type=_int_list, default=[10, 100, 300],
                   help="comma-separated store sizes (default 10,100,300); the first is reported in detail")
    p.add_argument("--views", type=int, default=10, help="views per object (default 10)")
    p.add_argument("--frames", type=int, default=None, help="replay only the first N frames (default: all)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic session (default 0)")
    p.add_argument("--timer", choices=("wall", "cpu"), default="wall",
                   help="wall time (default) or the process's CPU time (steadier on a shared machine)")
    p.add_argument("--config", type=Path, default=None, help="a partial config YAML (default: built-in defaults)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the figures as JSON to OUT")
    p.add_argument("--no-isolate", dest="isolate", action="store_false",
                   help="run every store size in this process (default: a fresh process each, for peak RSS)")
    p.set_defaults(func=_speed)


def _speed(args: argparse.Namespace) -> int:
    from ocular_skill.evaluation.speed import run_speed
    from ocular_skill.evaluation.speed_report import format_report, report_json
    from ocular_skill.session import learning_matched

    if args.frames is not None and args.frames < 1:
        raise UserError(f"--frames must be >= 1, got {args.frames}")
    check_output_file(args.json, "--json")
    try:
        config = load_config(args.config)
    except (YamlError, OSError) as exc:
        raise UserError(str(exc)) from None
    try:  # the learning section checks --views as it checks learning.views from --config (as ocular demo does)
        learning_matched(config, args.views)
    except ValueError as exc:
        raise UserError(f"--views {args.views}: {exc}") from None
    results = run_speed(args.objects, args.views, frames=args.frames, seed=args.seed, timer=args.timer,
                        config=config, isolate=args.isolate,
                        progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    print(format_report(results))
    if args.json is not None:
        write_text("--json", args.json, json.dumps(report_json(results), indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


BENCHES = (_register_speed, register_accuracy)
"""One registration function per ``ocular bench`` subcommand."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure the skill: speed (ticks, stages, scale), accuracy (datasets)")
    benches = p.add_subparsers(dest="bench", metavar="BENCH", required=True)
    for add in BENCHES:
        add(benches)
