"""Output paths the commands write after a long run (``--report``, ``--json``, ``--plots``, ``--store``): checked
before the run starts, so a mistyped or unwritable one is a one-line error up front, not a traceback after minutes
of work; and a write that still fails at the end (disk full) is one ``ocular:`` line after the results printed.

The checks create nothing: a missing directory is judged by the nearest one above it that exists, where a probe
file is made and removed at once (the only reliable test of writing: as root, ``os.access`` says yes to
``/proc``)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ocular_skill.cli import UserError


def _probe(directory: Path, what: str) -> None:
    """UserError unless a file can be created in the existing ``directory``."""
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=".ocular-write-check-")
    except OSError as exc:
        raise UserError(f"{what}: cannot write in {directory}: {exc.strerror or exc}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)


def _check_creatable(path: Path, what: str) -> None:
    """UserError unless the missing ``path`` can be created: the nearest existing directory above it is one, and
    can be written in."""
    for parent in Path(os.path.abspath(path)).parents:
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise UserError(f"{what}: cannot be created: {parent} is not a directory")
            _probe(parent, what)
            return


def check_output_directory(path: Path | None, option: str) -> None:
    """For an option naming a directory to write files in (``--report``, ``--plots``, ``--store``): UserError
    ``<option> <path>: ...`` unless it is a writable directory or can be created as one."""
    if path is None:
        return
    what = f"{option} {path}"
    if os.path.lexists(path):
        if not path.is_dir():
            raise UserError(f"{what}: exists and is not a directory")
        _probe(path, what)
    else:
        _check_creatable(path, what)


def check_output_file(path: Path | None, option: str) -> None:
    """For an option naming one file to write (``--json``): UserError ``<option> <path>: ...`` unless it is a
    writable file or can be created as one (its directory too, if missing)."""
    if path is None:
        return
    what = f"{option} {path}"
    if path.is_dir():
        raise UserError(f"{what}: is a directory; give a file name (e.g. {path / 'results.json'})")
    if path.is_file():
        try:
            with open(path, "r+b"):  # opened for writing without truncating it
                pass
        except OSError as exc:
            raise UserError(f"{what}: cannot be written: {exc.strerror or exc}") from None
    elif not os.path.lexists(path):  # a device or pipe (/dev/null) is left to the write
        _check_creatable(path, what)


def check_store_directory(path: Path | None) -> None:
    """``--store DIR`` for a run that may learn: a missing store must be creatable (the store makes it at the first
    commit; found only then, every learning cycle would end 'commit failed'). An existing one is the store's to
    judge (a read-only one can still be replayed against)."""
    if path is not None and not os.path.lexists(path):
        _check_creatable(path, f"--store {path}")


@contextlib.contextmanager
def writing(option: str, path: Path) -> Iterator[None]:
    """Turn an ``OSError`` writing the output of ``option`` (after the run, its results printed) into one line."""
    try:
        yield
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot write: {exc}") from None


def write_text(option: str, path: Path, text: str) -> Path:
    """Write ``text`` to the file ``path`` named by ``option`` (its directory created), an ``OSError`` a
    UserError."""
    with writing(option, path):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return path
