"""The ``ocular`` command line: one module per subcommand, each with ``register(subparsers)``.

A subcommand module adds its parser with ``set_defaults(func=...)``; ``func(args) -> int`` is the exit code.
Errors the user can fix (bad file, bad name) are printed as one line on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = ("demo", "replay", "synth", "play", "tree", "objects", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ocular", description="On-line learning and recognition of hand-held objects (py_trees skill)."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


class UserError(Exception):
    """An error caused by the user's input: printed as ``ocular: <message>``, exit code 2."""


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"ocular: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
