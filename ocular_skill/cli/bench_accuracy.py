"""``ocular bench accuracy``: recognition accuracy on a dataset through the skill's own recogniser and vote.

Registered by :mod:`ocular_skill.cli.bench`; the work is :mod:`ocular_skill.evaluation.accuracy`.
"""

from __future__ import annotations

import argparse
import json
import sys
import typing
from pathlib import Path

from ocular_skill.cli import UserError
from ocular_skill.cli.outputs import check_output_directory, check_output_file, write_text, writing
from ocular_skill.config import OcularConfig, load_config
from ocular_skill.vocabulary import did_you_mean
from ocular_skill.yamlsupport import YamlError, loads_marked


def _views(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"expected integers >= 1, got {text!r}")
    return values


def apply_sets(cfg: OcularConfig, sets: typing.Sequence[str]) -> OcularConfig:
    """``section.key=value`` overrides, values read as the project's YAML reads them, applied together over ``cfg``
    and checked once, as the keys of a config file are (the ROS node's parameters go through the same
    :func:`~ocular_skill.ros.params.config_from_values`)."""
    from ocular_skill.ros.params import ParameterError, config_fields, config_from_values

    names = {f.name for f in config_fields(cfg)}
    values: dict[str, typing.Any] = {}
    for item in sets:
        key, eq, raw = item.partition("=")
        if not eq or key not in names:
            raise UserError(f"--set {item}: expected SECTION.KEY=VALUE with a known key{did_you_mean(key, names)}")
        try:
            values[key] = loads_marked(raw, f"--set {key}")
        except YamlError as exc:
            raise UserError(f"--set {item}: {exc.message}") from None
    if not values:
        return cfg
    try:
        return config_from_values(values, cfg)
    except ParameterError as exc:
        raise UserError(f"--set {' '.join(sets)}: {exc}") from None


def register_accuracy(sub: argparse._SubParsersAction) -> None:
    from ocular_skill.cli.choices import METHODS, PROTOCOLS  # not their sources': those import OpenCV

    p = sub.add_parser(
        "accuracy",
        help="recognition accuracy on LM-O, CORe50 or any MANIFEST.csv dataset (same / cross / open set)",
        description="Learn N views per object of a dataset into a temporary store, rank every query with the tree's "
        "recogniser and decide with its vote, and report per modality (orb, colour, 2d, 3d, fused) the confusion "
        "matrix, per-object precision/recall/F1, macro F1 with and without unknown, top-1, unknown rate and time "
        "per query. DIR holds a MANIFEST.csv: LM-O's, CORe50's or the generic one (README).",
    )
    p.add_argument("--dataset", type=Path, required=True, metavar="DIR", help="dataset folder with a MANIFEST.csv")
    p.add_argument("--views", type=_views, default=[1, 5, 10], help="learned views per object (default 1,5,10)")
    p.add_argument("--protocol", choices=PROTOCOLS, default="same",
                   help="same session (default), cross session, or open set")
    p.add_argument("--window", type=int, default=1,
                   help="vote over the last W queries of one object and session in view order (default 1)")
    p.add_argument("--unseen", type=int, default=2, help="open set: objects left unlearned per split (default 2)")
    p.add_argument("--splits", type=int, default=5, help="open set: seeded random splits (default 5)")
    p.add_argument("--seed", type=int, default=0, help="open set: seed of the splits (default 0)")
    p.add_argument("--foreground", choices=METHODS, default="grabcut",
                   help="mask for crops without mask or depth (default grabcut; none: the whole crop)")
    p.add_argument("--config", type=Path, default=None, help="a partial config YAML (default: built-in defaults)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (repeatable), e.g. --set vote.fusion=labels")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the figures as JSON to OUT")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write confusion and F1 plots to DIR")
    caching = p.add_mutually_exclusive_group()  # --no-cache with --cache DIR: which one was meant?
    caching.add_argument("--cache", type=Path, default=None, metavar="DIR",
                         help="descriptor cache folder (default: ocular-accuracy-cache in the temp dir)")
    caching.add_argument("--no-cache", action="store_true", help="describe every sample afresh, store nothing")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_accuracy)


def _accuracy(args: argparse.Namespace) -> int:
    from ocular_skill.evaluation.accuracy import run_accuracy
    from ocular_skill.evaluation.accuracy_describe import default_cache
    from ocular_skill.evaluation.accuracy_report import format_report, write_plots
    from ocular_skill.evaluation.datasets.manifest import open_dataset

    if args.window < 1:
        raise UserError(f"--window must be >= 1, got {args.window}")
    if args.splits < 1:
        raise UserError(f"--splits must be >= 1, got {args.splits}")
    check_output_file(args.json, "--json")
    check_output_directory(args.plots, "--plots")
    try:
        config = apply_sets(load_config(args.config), args.set)
    except (YamlError, OSError) as exc:
        raise UserError(str(exc)) from None
    try:
        dataset = open_dataset(args.dataset)
    except (OSError, ValueError) as exc:
        raise UserError(str(exc)) from None
    if not dataset.samples:
        raise UserError(f"{args.dataset}: no usable rows ({len(dataset.skipped)} skipped)"
                        + "".join(f"\n  {s}" for s in dataset.skipped[:10]))
    cache = None if args.no_cache else (args.cache or default_cache())

    def progress(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    try:
        report = run_accuracy(dataset, config, views=args.views, protocol=args.protocol, window=args.window,
                              unseen=args.unseen, splits=args.splits, seed=args.seed, foreground=args.foreground,
                              cache=cache, progress=progress)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    print(format_report(report))
    if args.json is not None:
        write_text("--json", args.json, json.dumps(report.to_json(), indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    if args.plots is not None:
        with writing("--plots", args.plots):
            paths = write_plots(report, args.plots)
        for path in paths:
            print(f"wrote {path}")
    return 0
