"""The object store's file system steps (:mod:`ocular_skill.store`): temp files, directory fsyncs, name folding.

Messages are logged as the store's (``ocular_skill.store``), where the store's own warnings are.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import secrets
import stat
import unicodedata
from pathlib import Path

log = logging.getLogger("ocular_skill.store")

TEMP_SUFFIX = ".tmp"
"""A temp file is ``.<file>.<random>.tmp`` beside the file it will replace."""


FSYNC_UNSUPPORTED = frozenset({errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP})
"""What a directory fsync raises where the file system cannot do it (some FUSE, 9p, vboxsf, drvfs mounts)."""


def fsync_directory(directory: Path) -> None:
    """Make a rename/unlink in ``directory`` durable (no-op where directories cannot be opened, e.g. Windows, or
    the file system does not support fsyncing them: :data:`FSYNC_UNSUPPORTED`)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in FSYNC_UNSUPPORTED:
            raise
    finally:
        os.close(fd)


def settle(directory: Path) -> None:
    """:func:`fsync_directory` after a rename/unlink that took place: the change is made whatever the fsync says,
    so a failure is logged, never raised (the caller would report a change as not made that is)."""
    try:
        fsync_directory(directory)
    except OSError as exc:
        log.warning("object store: cannot fsync directory %s after a change (%s); the change is made but may not "
                    "survive a power loss", directory, exc)


def create_temp(path: Path) -> tuple[int, str]:
    """A new temp file ``.<file>.<random>.tmp`` beside ``path``, opened for writing, with the mode a new file gets
    (0o666 less the umask; not ``mkstemp``'s 0o600, which would lock the other users sharing a store out) or,
    replacing a file, that file's permissions."""
    try:
        mode: int | None = stat.S_IMODE(os.stat(path).st_mode) & 0o777
    except OSError:
        mode = None
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | getattr(os, "O_NOFOLLOW", 0)
    for _ in range(100):
        tmp = str(path.parent / f".{path.name}.{secrets.token_hex(4)}{TEMP_SUFFIX}")
        try:
            fd = os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        if mode is not None and hasattr(os, "fchmod"):
            with contextlib.suppress(OSError):  # some mounts refuse chmod: the new file's mode is kept
                os.fchmod(fd, mode)
        return fd, tmp
    raise FileExistsError(f"no free temp file name beside {path}")


def fold(file: str) -> str:
    """A file name as a case- or normalisation-insensitive file system compares it (NFC, case-folded)."""
    return unicodedata.normalize("NFC", file).casefold()


def check_directory(d: Path) -> None:
    """``NotADirectoryError`` when ``d`` or a directory above it exists as something else than a directory."""
    if d.exists():
        if not d.is_dir():
            raise NotADirectoryError(f"object store {d} exists but is not a directory")
        return
    for parent in d.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(f"object store {d} cannot be created: {parent} is a file, not a directory")
            return
