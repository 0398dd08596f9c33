"""The ``ocular`` command line: one module per subcommand, each with ``register(subparsers)``.

A subcommand module adds its parser with ``set_defaults(func=...)``; ``func(args) -> int`` is the exit code.
Errors the user can fix (bad file, bad name) are printed as one line on stderr with exit code 2; Ctrl-C at any
point exits 130 with one line, no traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading
from collections.abc import Iterator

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


class Interrupted(KeyboardInterrupt):
    """Ctrl-C whose consequences the command has said already (what was interrupted, what was kept): exit 130
    without another line."""


_sigint_seen = False


def _on_sigint(signum: int, frame: object) -> None:
    """Python's own SIGINT behaviour (raise KeyboardInterrupt), remembering that it happened: an interrupt that
    lands inside an extension module's import surfaces as ``ImportError: initialization failed``, and would then
    be reported as that module's failure."""
    global _sigint_seen
    _sigint_seen = True
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigint_noted() -> Iterator[None]:
    """:func:`_on_sigint` for the run, where SIGINT has Python's default handler (not where it is ignored, as in
    a background job, nor off the main thread); restored afterwards."""
    global _sigint_seen
    _sigint_seen = False
    previous = None
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous = signal.signal(signal.SIGINT, _on_sigint)
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold Ctrl-C back until the block ends, then raise it: for a tree's building and setup, which import
    extension modules. Open3D interrupted mid-import raises ``ImportError: initialization failed`` and, half
    initialised, makes the process exit 1 whatever exit code ``main`` returns (its memory check at exit). Only
    where :func:`main` handles SIGINT; elsewhere the block runs as it is."""
    if signal.getsignal(signal.SIGINT) is not _on_sigint:
        yield
        return
    pending: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, _on_sigint)
    if pending:
        _on_sigint(signal.SIGINT, None)


def main(argv: list[str] | None = None) -> int:
    with _sigint_noted():
        try:
            args = build_parser().parse_args(argv)  # inside: importing the commands takes a moment to interrupt
            return int(args.func(args) or 0)
        except UserError as exc:
            if _sigint_seen:  # the error is the interrupt's doing (e.g. a setup cut short by it)
                print("ocular: interrupted", file=sys.stderr)
                return 130
            print(f"ocular: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:
            if not isinstance(exc, Interrupted):
                print("ocular: interrupted", file=sys.stderr)
            return 130
        except Exception:
            if _sigint_seen:
                print("ocular: interrupted", file=sys.stderr)
                return 130
            raise


if __name__ == "__main__":
    sys.exit(main())
