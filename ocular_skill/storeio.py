"""The object store's file system steps (:mod:`ocular_skill.store`): temp files, directory fsyncs, name folding,
and the guard against another process's change (an advisory lock, and a check that a file is the one loaded).

Messages are logged as the store's (``ocular_skill.store``), where the store's own warnings are.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import secrets
import shlex
import stat
import time
import unicodedata
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows: no advisory locks
    fcntl = None  # type: ignore[assignment]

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


def delete_command(file: str, directory: Path, force: bool = False) -> str:
    """The ``ocular objects delete`` command removing ``file`` from the store ``directory``, ready to paste into a
    shell (names with spaces or quotes quoted; ``--`` before one that starts with ``-``; ``--force`` for a file the
    system could not read)."""
    name, store = shlex.quote(file), shlex.quote(str(directory))
    options = f"--store {store}" + (" --force" if force else "")
    if file.startswith("-"):  # an option to the parser, but after "--"
        return f"ocular objects delete {options} -- {name}"
    return f"ocular objects delete {name} {options}"


# -- writers in other processes ------------------------------------------------------------------------------
FileStamp = tuple[int, int, int]
"""What tells a file's versions apart: inode, size and mtime in ns (a replace gives a new inode; not the ctime,
which a chmod changes too)."""

LOCK_TIMEOUT = 10.0
"""Seconds a change waits for another process's change of the same store to finish."""


class StoreChangedError(FileExistsError):
    """An object's file on disk is not the one loaded: another process changed or deleted it since the load."""


def stamp(path: Path) -> FileStamp | None:
    """``path``'s :data:`FileStamp` (the entry itself, not what a link points to); None when it is not there."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return st.st_ino, st.st_size, st.st_mtime_ns


def changed_error(name: str, path: Path, now: FileStamp | None, action: str) -> StoreChangedError:
    """The error for a change of object ``name`` refused because ``path`` is not the file loaded."""
    what = "deleted" if now is None else "changed"
    return StoreChangedError(
        f"object '{name}' not {action}: {path} was {what} by another process since the store was loaded (this "
        "change would undo that one). Nothing was changed: load the store again (for `ocular objects`, run the "
        "command again) to act on what is there now")


@contextlib.contextmanager
def write_lock(directory: Path, timeout: float | None = None) -> Iterator[None]:
    """Hold an exclusive advisory lock (``fcntl.flock``) on the store ``directory`` itself (no lock file to leave
    behind) while a change checks the file on disk and replaces or deletes it, so two processes' changes cannot
    interleave. Waits up to ``timeout`` (default :data:`LOCK_TIMEOUT`) s, then ``TimeoutError``. Without
    ``fcntl`` or ``O_DIRECTORY`` (Windows), or where the directory cannot be locked (a file system without
    locks), the change goes on unlocked: the check of the file alone still refuses most lost updates."""
    if fcntl is None or not hasattr(os, "O_DIRECTORY"):
        yield
        return
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        log.debug("object store: cannot open %s to lock it (%s); changing it unlocked", directory, exc)
        yield
        return
    try:
        deadline = time.monotonic() + (LOCK_TIMEOUT if timeout is None else timeout)
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    raise TimeoutError(f"object store {directory} is being changed by another process (it holds "
                                       "the store's lock); nothing was changed: try again") from None
                time.sleep(0.02)
            except OSError as exc:  # e.g. a file system without flock: go on unlocked
                log.debug("object store: cannot lock %s (%s); changing it unlocked", directory, exc)
                break
        yield
    finally:
        os.close(fd)  # releases the lock
