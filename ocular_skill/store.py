"""The object store (the thesis' "data parser"): learned objects on disk, one crash-safe ``.npz`` per object.

What is kept is descriptors only (ORB, colour histogram, 3D descriptors and a few figures per view), never
images: nothing a person showed the camera can be reconstructed from the store.

File names and the file format are :mod:`ocular_skill.storefile`'s (its names are re-exported here); the file
system steps (temp files, directory fsyncs) :mod:`ocular_skill.storeio`'s.

Crash safety
    Every change rewrites the object's whole file at once: a temp file ``.<file>.<random>.tmp`` in the same
    directory is written, flushed and fsynced, ``os.replace``-d onto the target, then the directory is fsynced
    where the file system can (a directory fsync failing after the replace is logged, not raised: the change is made).
    A crash at any point leaves either the previous file or the new one, never a mix. Temp files a crash left
    behind are ignored by :meth:`ObjectStore.load_all` and removed once older than :data:`STALE_TEMP_SECONDS`
    (younger ones may belong to another process writing right now).

Loading
    ``ObjectStore(directory)`` does not touch the disk (cheap, like a py_trees behaviour's ``__init__``); the
    first access loads the directory, and :meth:`ObjectStore.load_all` (re)loads it explicitly, replacing what
    is in memory. A file that cannot be read (corrupt, truncated, foreign, wrong version, name disagreeing with
    its file name) is skipped and reported with its path and reason; it never stops the others loading. Each
    skipped file is logged once per store, however often the store is reloaded (every behaviour that needs the
    store reloads it at setup). :meth:`ObjectStore.remove_skipped` deletes such a file, but one the system could
    not read (an ``OSError``: permissions, an I/O error; :attr:`ObjectStore.unreadable`) only with ``force``: it
    may be a valid object, back once its permissions or the disk are fixed. Its name stays taken
    (case-insensitively): :meth:`~ObjectStore.next_free_name` passes over it, and writing an object of that name
    raises ``FileExistsError`` naming the file and why it was skipped, writing nothing.

Unicode normalisation
    Names are NFC on disk and on lookup. A file whose name is in another normalisation (``e`` + combining accent,
    as files copied from macOS are) is renamed to the NFC name when it is loaded, so a later delete or commit
    acts on the one file; when the NFC file exists as well, the other one is skipped as a duplicate. If the
    rename fails (a read-only store) the file is used under its own name.

Other processes
    Another process's changes are seen after ``load_all()``. A change never undoes one made by another process
    since the load: under an advisory lock (``fcntl.flock`` on the directory), each write or delete
    checks that the object's file is still the one loaded (inode, size, times) and otherwise raises
    :class:`StoreChangedError` (a ``FileExistsError``), changing nothing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import threading
import time
import unicodedata
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.config import StoreConfig
from ocular_skill.storefile import (
    FORMAT,
    FORMAT_VERSION,
    MAX_FILE_NAME_BYTES,
    MAX_NAME_LENGTH,
    ORB_BYTES,
    SHAPE_DIMS,
    SHAPE_DTYPE,
    SUFFIX,
    ObjectModel,
    StoreFormatError,
    _check_view,
    _json_params,
    compact_view,
    encode_model,
    file_name,
    read_model,
    sanitise_name,
    utc_now,
)
from ocular_skill.storeio import TEMP_SUFFIX as _TEMP_SUFFIX
from ocular_skill.storeio import FileStamp, StoreChangedError, changed_error, delete_command, stamp, write_lock
from ocular_skill.storeio import check_directory as _check_directory
from ocular_skill.storeio import create_temp as _create_temp
from ocular_skill.storeio import fold as _fold
from ocular_skill.storeio import fsync_directory as _fsync_directory
from ocular_skill.storeio import settle as _settle
from ocular_skill.types import ViewDescriptors

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_FILE_NAME_BYTES",
    "MAX_NAME_LENGTH",
    "ORB_BYTES",
    "SHAPE_DIMS",
    "SHAPE_DTYPE",
    "STALE_TEMP_SECONDS",
    "SUFFIX",
    "ObjectModel",
    "ObjectStore",
    "StoreChangedError",
    "StoreFormatError",
    "compact_view",
    "encode_model",
    "file_name",
    "read_model",
    "sanitise_name",
    "utc_now",
]

log = logging.getLogger(__name__)

STALE_TEMP_SECONDS = 600.0
"""Temp files older than this are taken as left by a crash and removed on load."""

_MAX_REASON = 400
"""A skip reason is cut to this many characters (a hostile file's could be megabytes, and each is logged)."""


# -- writing -------------------------------------------------------------------------------------------------
def _write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to ``fd`` (a seam for crash tests)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _replace_file(path: Path, data: bytes) -> None:
    """Atomically make ``path`` hold ``data``: temp file in the same directory, fsync, ``os.replace``. An error
    naming no file (``ENOSPC``, ``EIO`` from a write, fsync or close) is raised naming ``path``."""
    fd, tmp = _create_temp(path)
    try:
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, f"{exc.strerror} (writing the object file; its previous version, if any, is "
                                     "kept)", str(path)) from exc
        raise


# -- the store -----------------------------------------------------------------------------------------------
class ObjectStore:
    """Learned objects in ``directory`` (``~`` expanded; default :class:`StoreConfig`'s), one file each.

    Reads come from memory; every change is written to disk immediately and atomically before memory changes,
    so a failed write leaves both the file and the in-memory model as they were. :attr:`version` increments on
    every change (and every load), so a matcher rebuilds its index once per change, not per frame.
    """

    def __init__(self, directory: str | Path | None = None, now: Callable[[], str] = utc_now) -> None:
        self._directory = Path(directory if directory is not None else StoreConfig().directory).expanduser()
        self._now = now
        self._models: dict[str, ObjectModel] = {}
        self._files: dict[str, Path] = {}  # the file each model was read from (differs from path_for if not NFC)
        self._skipped: list[tuple[Path, str]] = []
        self._stamps: dict[Path, FileStamp | None] = {}  # each file (object or skipped) as loaded or last written
        self._reported: set[tuple[Path, str]] = set()  # skipped files already logged
        self._unreadable: frozenset[Path] = frozenset()  # skipped files the system could not read (OSError)
        self._loaded = False
        self._version = 0
        self._lock = threading.RLock()

    def __repr__(self) -> str:
        state = f"{len(self._models)} objects" if self._loaded else "not loaded"
        return f"ObjectStore({str(self._directory)!r}, {state})"

    # -- loading ---------------------------------------------------------------------------------------------
    @property
    def directory(self) -> Path:
        return self._directory

    @property
    def skipped(self) -> list[tuple[Path, str]]:
        """Files the last load skipped, with why (loads the store if it was not yet)."""
        self._ensure_loaded()
        return list(self._skipped)

    @property
    def unreadable(self) -> frozenset[Path]:
        """The skipped files the system could not read (an ``OSError``: permissions, an I/O error), not files of
        another format: maybe valid objects, which a fix of the permissions or the disk brings back."""
        self._ensure_loaded()
        return self._unreadable

    @property
    def version(self) -> int:
        """Increments on every change of the store's content (loads included)."""
        self._ensure_loaded()
        return self._version

    def load_all(self) -> list[tuple[Path, str]]:
        """(Re)load every ``*.npz`` in the directory, replacing what is in memory; return the skipped files.

        A missing directory is an empty store. Each unreadable file is reported as ``(path, reason)`` and
        skipped; stale temp files left by a crash are removed; a file named in another Unicode normalisation is
        renamed to its NFC name (see the module doc). Raises ``NotADirectoryError`` if the path, or a directory
        above it, exists but is not a directory (nothing could ever be stored there).
        """
        with self._lock:
            models: dict[str, ObjectModel] = {}
            files: dict[str, Path] = {}
            skipped: list[tuple[Path, str]] = []
            unreadable: set[Path] = set()
            stamps: dict[Path, FileStamp | None] = {}
            d = self._directory
            _check_directory(d)
            if d.is_dir():
                self._remove_stale_temps()
                for path in sorted(d.iterdir()):
                    if path.name.startswith(".") or path.suffix != SUFFIX:
                        continue
                    stamps[path] = stamp(path)  # before the read: a change during it makes a write refuse
                    if not path.is_file():
                        skipped.append((path, "not a regular file"))
                        continue
                    try:
                        model = read_model(path)
                    except StoreFormatError as exc:
                        skipped.append((path, str(exc)))
                        continue
                    except OSError as exc:  # EACCES, EIO: not the file's fault; it may be a valid object
                        skipped.append((path, f"could not be read: {exc}"))
                        unreadable.add(path)
                        continue
                    except Exception as exc:  # whatever a hostile file provokes, the other files still load
                        skipped.append((path, f"unreadable ({type(exc).__name__}: {exc})"))
                        continue
                    if model.name in models:  # the same name in two normalisations: keep the NFC-named file
                        keep, drop = (path, files[model.name]) if path.name == file_name(model.name) \
                            else (files[model.name], path)
                        skipped.append((drop, f"a second file for object {model.name!r} (its name in another "
                                              f"Unicode normalisation); the object is read from {keep}"))
                        if keep is not path:
                            continue
                    models[model.name], files[model.name] = model, path
                self._canonicalise(models, files, skipped, stamps)
            skipped = [(p, r if len(r) <= _MAX_REASON else f"{r[:_MAX_REASON]}...") for p, r in skipped]
            for path, reason in skipped:
                if (path, reason) not in self._reported:
                    self._reported.add((path, reason))
                    log.warning("object store: skipped %s: %s", path, reason)
            self._models, self._files, self._skipped, self._loaded = models, files, skipped, True
            self._unreadable = frozenset(unreadable)
            self._stamps = stamps
            self._version += 1
            return list(skipped)

    def _canonicalise(self, models: dict[str, ObjectModel], files: dict[str, Path],
                      skipped: list[tuple[Path, str]], stamps: dict[Path, FileStamp | None]) -> None:
        """Rename files whose names are not NFC to their NFC name (a second file of the same object is skipped)."""
        for name, path in list(files.items()):
            canonical = self.path_for(name)
            if path.name == canonical.name:
                continue
            if os.path.lexists(canonical):  # e.g. an unreadable NFC file: neither may overwrite the other
                skipped.append((path, f"object {name!r} belongs in {canonical.name!r}, which exists too"))
                del models[name], files[name]
                continue
            try:
                os.rename(path, canonical)
                _settle(self._directory)
                files[name], stamps[canonical] = canonical, stamp(canonical)
                log.info("object store: renamed %s to its NFC name %s", path, canonical.name)
            except OSError as exc:  # read-only store: use the file where it is
                log.info("object store: cannot rename %s to its NFC name (%s); using it as it is", path, exc)

    def _remove_stale_temps(self) -> None:
        cutoff = time.time() - STALE_TEMP_SECONDS  # file ages are wall-clock by nature, not behaviour timing
        for path in self._directory.glob(f".*{SUFFIX}.*{_TEMP_SUFFIX}"):
            with contextlib.suppress(OSError):
                if path.is_file() and path.stat().st_mtime < cutoff:
                    path.unlink()
                    log.info("object store: removed temp file %s left by an interrupted write", path)

    def _ensure_loaded(self) -> None:
        if not self._loaded:
            self.load_all()

    # -- reading ---------------------------------------------------------------------------------------------
    def names(self) -> list[str]:
        """Object names, sorted."""
        self._ensure_loaded()
        return sorted(self._models)

    def items(self) -> list[tuple[str, ObjectModel]]:
        """(name, model) pairs sorted by name (a snapshot: later changes replace models, not mutate them)."""
        self._ensure_loaded()
        with self._lock:
            return sorted(self._models.items())

    def get(self, name: str) -> ObjectModel:
        """The model called ``name``; ``KeyError`` naming it and the known objects."""
        self._ensure_loaded()
        key = unicodedata.normalize("NFC", name) if isinstance(name, str) else name
        try:
            return self._models[key]
        except (KeyError, TypeError):
            known = ", ".join(sorted(self._models)) or "none"
            raise KeyError(f"no object {name!r} in store {self._directory} (known: {known})") from None

    def __contains__(self, name: object) -> bool:
        self._ensure_loaded()
        return isinstance(name, str) and unicodedata.normalize("NFC", name) in self._models

    def __len__(self) -> int:
        self._ensure_loaded()
        return len(self._models)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def path_for(self, name: str) -> Path:
        """The file object ``name`` is (or would be) stored in; ``ValueError`` for an invalid name."""
        return self._directory / file_name(name)

    def next_free_name(self, prefix: str = "object_") -> str:
        """``<prefix>1``, ``<prefix>2``, ...: the first neither in the store nor a file in its directory (both
        case-insensitively): a file the load skipped (a newer format version, unreadable) keeps its name."""
        self._ensure_loaded()
        taken = {n.casefold() for n in self._models}
        on_disk = {_fold(entry) for entry in self._entries()}
        i = 1
        while f"{prefix}{i}".casefold() in taken or _fold(file_name(f"{prefix}{i}")) in on_disk:
            i += 1
        return sanitise_name(f"{prefix}{i}")

    def _entries(self) -> list[str]:
        """The names in the store directory (none when it does not exist yet)."""
        try:
            return os.listdir(self._directory)
        except (FileNotFoundError, NotADirectoryError):
            return []

    def check_writable(self, name: str) -> None:
        """Raise the ``FileExistsError`` a commit of ``name`` would raise when its file is not the object loaded
        from it (:meth:`_check_not_foreign`, :meth:`_check_unchanged`): a learning cycle refuses such a name before
        it takes any view."""
        self._ensure_loaded()
        self._check_not_foreign(name)
        self._check_unchanged(name, "written")

    def _check_unchanged(self, name: str, action: str) -> None:
        """:class:`StoreChangedError` when loaded object ``name``'s file was changed or deleted on disk since it
        was loaded or last written here (by another process: writing over it would undo that change)."""
        own = self._files.get(name)
        if own is not None and (now := stamp(own)) != self._stamps.get(own):
            raise changed_error(name, own, now, action)

    def _check_not_foreign(self, name: str) -> None:
        """``FileExistsError`` when writing object ``name`` would replace a file that is not its loaded one: a
        file the load skipped, or one another process wrote since; its data would be lost."""
        target, own = file_name(name), self._files.get(name)
        entries = self._entries()
        if own is not None and own.name == target and target in entries:
            return  # its own file, and the file system tells the other spellings apart: none is replaced
        at_risk = [e for e in entries if _fold(e) == _fold(target) and (own is None or e != own.name)]
        if not at_risk:
            return
        path = self._directory / at_risk[0]
        why = next((f"skipped at load: {r}" for p, r in self._skipped if p == path),
                   "not loaded: it appeared after the store was loaded")
        fix = "fix its permissions or the disk (it may be a valid object) or move it away" \
            if path in self._unreadable else \
            f"move that file away or remove it (`{delete_command(path.name, self._directory)}`)"
        raise FileExistsError(f"object '{name}' not written: {path} exists and is not that object ({why}); "
                              f"writing would destroy it. Nothing was written: {fix} first")

    # -- writing ---------------------------------------------------------------------------------------------
    def create(self, name: str, params: dict[str, Any] | None = None) -> ObjectModel:
        """Create (and write) an object without views; ``ValueError`` if the name is invalid or taken."""
        with self._lock:
            self._ensure_loaded()
            name = sanitise_name(name)
            if name in self._models:
                raise ValueError(f"object '{name}' already exists in store {self._directory}")
            now = self._now()
            return self._write(ObjectModel(name=name, created=now, updated=now, views=[], params=params or {}))

    def commit(self, model: ObjectModel) -> ObjectModel:
        """Write a complete object at once (creating or replacing it); return the model as stored.

        The learning cycle calls this only when all its views are captured, so nothing is ever half-learned
        on disk. Empty ``created`` is set to now; ``updated`` always is.
        """
        if not isinstance(model, ObjectModel):
            raise ValueError(f"commit expects an ObjectModel, got {type(model).__name__}")
        with self._lock:
            self._ensure_loaded()
            now = self._now()
            name = sanitise_name(model.name)
            created = model.created or (self._models[name].created if name in self._models else now)
            return self._write(dataclasses.replace(model, name=name, created=created, updated=now,
                                                   views=list(model.views)))

    def add_view(self, name: str, view: ViewDescriptors) -> ObjectModel:
        """Append a view to an existing object and write it; return the updated model."""
        with self._lock:
            model = self.get(name)
            _check_view(view, f"object '{model.name}' new view")
            # the sightings are per view, view-major, as many for each as its view count gave: no longer so
            return self._write(dataclasses.replace(model, views=[*model.views, view], updated=self._now(),
                                                   sightings=[]))

    def delete_view(self, name: str, index: int) -> ObjectModel:
        """Remove view ``index`` (0-based; later views move down) and write; return the updated model.

        ``IndexError`` naming the object and the valid range. Removing the last view leaves an empty object.
        """
        with self._lock:
            model = self.get(name)
            n = len(model.views)
            if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= index < n:
                valid = f"0..{n - 1}" if n else "none: it has no views"
                raise IndexError(f"object '{model.name}' has {n} view(s); view index {index!r} is not valid "
                                 f"(valid: {valid})")
            views = [v for i, v in enumerate(model.views) if i != index]
            # the sightings are per view (view-major): which ones were this view's is not kept
            return self._write(dataclasses.replace(model, views=views, updated=self._now(), sightings=[]))

    def delete(self, name: str) -> ObjectModel:
        """Delete an object and its file; return the deleted model. ``KeyError`` if there is none."""
        with self._lock:
            model = self.get(name)
            path = self._files.get(model.name, self.path_for(model.name))
            with write_lock(self._directory):
                if (now := stamp(path)) is not None and now != self._stamps.get(path):  # gone: the goal is reached
                    raise changed_error(model.name, path, now, "deleted")
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
            del self._models[model.name]
            self._files.pop(model.name, None)
            self._stamps.pop(path, None)
            self._version += 1
            _settle(self._directory)
            return model

    def _write(self, model: ObjectModel) -> ObjectModel:
        """Validate, encode and atomically write ``model``, then make it the in-memory one."""
        clash = [n for n in self._models if n != model.name and n.casefold() == model.name.casefold()]
        if clash:
            raise ValueError(f"object name '{model.name}' differs from existing '{clash[0]}' only in case; "
                             "on case-insensitive file systems they would share one file")
        model = dataclasses.replace(model, params=_json_params(model.params, f"object '{model.name}'"),
                                    views=[compact_view(v) if isinstance(v, ViewDescriptors) else v
                                           for v in model.views])
        data = encode_model(model)
        path = self.path_for(model.name)
        if not self._directory.is_dir():
            self._directory.mkdir(parents=True, exist_ok=True)
            _fsync_directory(self._directory.parent)
        with write_lock(self._directory):  # another process's change cannot come between the checks and the write
            self._check_not_foreign(model.name)
            self._check_unchanged(model.name, "written")
            _replace_file(path, data)
            self._stamps[path] = stamp(path)
        old = self._files.get(model.name)
        if old is not None and old != path:  # the object's file had a non-NFC name: the new file replaces it
            with contextlib.suppress(OSError):  # the new file is in place: a leftover is skipped as a duplicate
                old.unlink()
        self._models[model.name], self._files[model.name] = model, path
        self._version += 1
        _settle(self._directory)
        return model

    def remove_skipped(self, path: str | Path, force: bool = False) -> tuple[Path, str]:
        """Delete a file the last load skipped (given by path or file name); return it with the reason it was
        skipped. ``KeyError`` naming the skipped files when ``path`` is not one of them; ``PermissionError``, deleting
        nothing, for one the system could not read (:attr:`unreadable`) unless ``force``."""
        with self._lock:
            self._ensure_loaded()
            wanted = Path(path)
            for i, (skipped, reason) in enumerate(self._skipped):
                if wanted == skipped or (wanted.parent == Path(".") and wanted.name == skipped.name):
                    if skipped in self._unreadable and not force:
                        raise PermissionError(f"not deleted: {skipped} was skipped because it {reason}, not for its "
                                              "format: it may be a valid object (fix its permissions or the disk); "
                                              "force=True deletes it regardless")
                    with write_lock(self._directory):
                        if (now := stamp(skipped)) is not None and now != self._stamps.get(skipped):
                            raise changed_error(skipped.name, skipped, now, "deleted")  # it may be an object now
                        with contextlib.suppress(FileNotFoundError):
                            skipped.unlink()
                    _settle(self._directory)
                    del self._skipped[i]
                    return skipped, reason
            known = ", ".join(p.name for p, _ in self._skipped) or "none"
            raise KeyError(f"{path} is not a file the store skipped (skipped: {known})")
