"""The object store (the thesis' "data parser"): learned objects on disk, one crash-safe ``.npz`` per object.

What is kept is descriptors only (ORB, colour histogram, 3D descriptors and a few figures per view), never
images: nothing a person showed the camera can be reconstructed from the store.

File names
    An object's file is its name with ``%`` and the characters Windows/FAT forbid (``<>:"|?*``) escaped as
    ``%XX`` (UTF-8 hex), plus ``.npz``: ``milk.npz``, ``what%3F.npz``. Names are NFC-normalised and checked by
    :func:`sanitise_name` (no separators, no leading dot, no control characters, at most 100 characters).

File format (version :data:`FORMAT_VERSION`), read with ``np.load(allow_pickle=False)`` so loading a file can
never execute code:

- ``format_version``: 0-d integer array.
- ``meta``: 1-D uint8 array, the UTF-8 bytes of a JSON object ``{"format": "ocular_skill.object", "name",
  "created", "updated", "params", "views": [{"shape_kind", "n_points", "stamp"}, ...]}``.
- per view ``i``: ``orb_i`` (Nx32 uint8), ``colour_i`` (1-D float), ``shape_i`` (MxD float); dtypes are kept.

Crash safety
    Every change rewrites the object's whole file at once: a temp file ``.<file>.<random>.tmp`` in the same
    directory is written, flushed and fsynced, ``os.replace``-d onto the target, then the directory is fsynced.
    A crash at any point leaves either the previous file or the new one, never a mix. Temp files a crash left
    behind are ignored by :meth:`ObjectStore.load_all` and removed once older than :data:`STALE_TEMP_SECONDS`
    (younger ones may belong to another process writing right now).

Loading
    ``ObjectStore(directory)`` does not touch the disk (cheap, like a py_trees behaviour's ``__init__``); the
    first access loads the directory, and :meth:`ObjectStore.load_all` (re)loads it explicitly, replacing what
    is in memory. A file that cannot be read (corrupt, truncated, foreign, wrong version, name disagreeing with
    its file name) is skipped and reported with its path and reason; it never stops the others loading. Each
    skipped file is logged once per store, however often the store is reloaded (every behaviour that needs the
    store reloads it at setup). :meth:`ObjectStore.remove_skipped` deletes such a file.

Unicode normalisation
    Names are NFC on disk and on lookup. A file whose name is in another normalisation (``e`` + combining accent,
    as files copied from macOS are) is renamed to the NFC name when it is loaded, so a later delete or commit
    acts on the one file; when the NFC file exists as well, the other one is skipped as a duplicate. If the
    rename fails (a read-only store) the file is used under its own name.

One process should write a store at a time; another process's changes are seen after ``load_all()``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import logging
import math
import os
import tempfile
import threading
import time
import unicodedata
import zipfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.config import StoreConfig
from ocular_skill.types import ViewDescriptors
from ocular_skill.vocabulary import ORB_DESCRIPTOR_BYTES, SHAPE_DESCRIPTOR_BINS

log = logging.getLogger(__name__)

FORMAT = "ocular_skill.object"
"""The ``format`` field of every object file's metadata."""

FORMAT_VERSION = 1
"""The file format this module writes and reads."""

SUFFIX = ".npz"
MAX_NAME_LENGTH = 100
"""Longest object name, in characters."""

MAX_FILE_NAME_BYTES = 200
"""Longest file name (UTF-8 bytes; leaves room for the temp-file affixes under the usual 255-byte limit)."""

STALE_TEMP_SECONDS = 600.0
"""Temp files older than this are taken as left by a crash and removed on load."""

ORB_BYTES = ORB_DESCRIPTOR_BYTES
SHAPE_DIMS = SHAPE_DESCRIPTOR_BINS
"""Descriptor length of each 3D descriptor kind."""

_ESCAPED = frozenset('%<>:"|?*')
_TEMP_SUFFIX = ".tmp"


class StoreFormatError(ValueError):
    """A file in the store directory is not a readable object file of this format (the reason says why)."""


# -- names ---------------------------------------------------------------------------------------------------
def sanitise_name(name: str) -> str:
    """The canonical (NFC-normalised) form of an object name; ``ValueError`` naming it if it cannot be one.

    Rejected: non-strings, empty names, leading/trailing whitespace, ``/`` or ``\\``, ``.``/``..`` and any
    leading dot (hidden files, and the temp-file namespace), control/format characters (NUL, newlines, bidi
    overrides, ...), more than :data:`MAX_NAME_LENGTH` characters, or a file name over
    :data:`MAX_FILE_NAME_BYTES` bytes.
    """
    if not isinstance(name, str):
        raise ValueError(f"object name must be a string, got {type(name).__name__} {name!r}")
    canonical = unicodedata.normalize("NFC", name)
    if not canonical:
        raise ValueError("object name must not be empty")
    if canonical != canonical.strip():
        raise ValueError(f"object name {name!r} must not start or end with whitespace")
    if "/" in canonical or "\\" in canonical or (os.altsep and os.altsep in canonical):
        raise ValueError(f"object name {name!r} must not contain a path separator ('/' or '\\')")
    if canonical.startswith("."):
        raise ValueError(f"object name {name!r} must not start with '.' (no '.', '..' or hidden files)")
    bad = [c for c in canonical if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Zl", "Zp")]
    if bad:
        raise ValueError(f"object name {name!r} must not contain control characters (found {bad[0]!r})")
    if len(canonical) > MAX_NAME_LENGTH:
        raise ValueError(f"object name {name!r} is {len(canonical)} characters long, at most {MAX_NAME_LENGTH}")
    if len(_escape(canonical).encode("utf-8")) + len(SUFFIX) > MAX_FILE_NAME_BYTES:
        raise ValueError(f"object name {name!r} makes a file name over {MAX_FILE_NAME_BYTES} bytes")
    return canonical


def _escape(name: str) -> str:
    return "".join("".join(f"%{b:02X}" for b in c.encode("utf-8")) if c in _ESCAPED else c for c in name)


def file_name(name: str) -> str:
    """The file name an object is stored under (see the module doc); ``ValueError`` for an invalid name."""
    return _escape(sanitise_name(name)) + SUFFIX


def utc_now() -> str:
    """The current UTC time as ISO-8601 with seconds (``2024-05-01T12:00:00+00:00``), for created/updated."""
    return datetime.now(UTC).isoformat(timespec="seconds")


# -- the model -----------------------------------------------------------------------------------------------
@dataclass
class ObjectModel:
    """One learned object: its views' descriptors and the parameters they were computed with.

    ``created``/``updated`` are ISO-8601 UTC strings (empty until the store first writes the object);
    ``params`` is JSON (e.g. the relevant config sections as dicts), so tuples come back as lists. Treat a
    model from the store as read-only: change objects through :class:`ObjectStore`, which replaces the model.
    """

    name: str
    created: str = ""
    updated: str = ""
    views: list[ViewDescriptors] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def n_views(self) -> int:
        return len(self.views)

    @property
    def mean_keypoints(self) -> float:
        """Mean ORB keypoints per view (0.0 without views): how textured the object is, for adaptive weights."""
        if not self.views:
            return 0.0
        return float(np.mean([v.n_keypoints for v in self.views]))


def _check_view(view: Any, where: str) -> None:
    """Raise ``ValueError`` (naming ``where``) unless ``view`` is a well-formed :class:`ViewDescriptors`."""
    if not isinstance(view, ViewDescriptors):
        raise ValueError(f"{where}: expected ViewDescriptors, got {type(view).__name__}")
    orb, colour, shape = view.orb, view.colour, view.shape
    if not isinstance(orb, np.ndarray) or orb.dtype != np.uint8 or orb.ndim != 2 or orb.shape[1] != ORB_BYTES:
        raise ValueError(f"{where}: orb must be an Nx{ORB_BYTES} uint8 array, got {_describe(orb)}")
    if not isinstance(colour, np.ndarray) or colour.ndim != 1 or not np.issubdtype(colour.dtype, np.floating):
        raise ValueError(f"{where}: colour must be a 1-D float array, got {_describe(colour)}")
    if not isinstance(shape, np.ndarray) or shape.ndim != 2 or not np.issubdtype(shape.dtype, np.floating):
        raise ValueError(f"{where}: shape must be an MxD float array, got {_describe(shape)}")
    if view.shape_kind not in SHAPE_DIMS:
        raise ValueError(f"{where}: shape_kind must be one of {sorted(SHAPE_DIMS)}, got {view.shape_kind!r}")
    if shape.shape[0] and shape.shape[1] != SHAPE_DIMS[view.shape_kind]:
        raise ValueError(f"{where}: {view.shape_kind} descriptors have {SHAPE_DIMS[view.shape_kind]} values, "
                         f"shape is {shape.shape}")
    if not (np.all(np.isfinite(colour)) and np.all(np.isfinite(shape))):
        raise ValueError(f"{where}: colour and shape descriptors must be finite (found NaN or inf)")
    if isinstance(view.n_points, bool) or not isinstance(view.n_points, int | np.integer) or view.n_points < 0:
        raise ValueError(f"{where}: n_points must be an integer >= 0, got {view.n_points!r}")
    if isinstance(view.stamp, bool) or not isinstance(view.stamp, float | int | np.number) \
            or not math.isfinite(float(view.stamp)):
        raise ValueError(f"{where}: stamp must be a finite number, got {view.stamp!r}")


def _describe(a: Any) -> str:
    return f"{a.dtype} array of shape {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__


def _json_params(params: Any, where: str) -> dict[str, Any]:
    """``params`` as it will read back from JSON (tuples become lists); ``ValueError`` if not JSON."""
    if not isinstance(params, dict):
        raise ValueError(f"{where}: params must be a dict, got {type(params).__name__}")
    try:
        return json.loads(json.dumps(params, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: params must be JSON-serialisable (no NaN): {exc}") from None


# -- encoding ------------------------------------------------------------------------------------------------
def encode_model(model: ObjectModel) -> bytes:
    """The ``.npz`` bytes of ``model`` (validated first, so a bad model never reaches the disk)."""
    name = sanitise_name(model.name)
    meta: dict[str, Any] = {
        "format": FORMAT,
        "name": name,
        "created": model.created,
        "updated": model.updated,
        "params": _json_params(model.params, f"object '{name}'"),
        "views": [],
    }
    arrays: dict[str, np.ndarray] = {"format_version": np.array(FORMAT_VERSION, dtype=np.int64)}
    for i, view in enumerate(model.views):
        _check_view(view, f"object '{name}' view {i}")
        meta["views"].append({"shape_kind": view.shape_kind, "n_points": int(view.n_points),
                              "stamp": float(view.stamp)})
        arrays[f"orb_{i}"] = view.orb
        arrays[f"colour_{i}"] = view.colour
        arrays[f"shape_{i}"] = view.shape
    arrays["meta"] = np.frombuffer(json.dumps(meta, allow_nan=False).encode("utf-8"), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy stubs: a key could be allow_pickle
    return buf.getvalue()


def read_model(path: str | Path) -> ObjectModel:
    """Read one object file; :class:`StoreFormatError` (or ``OSError``) saying why it is not a valid one.

    Also checks that the stored name is the one the file name says (a renamed or copied file is refused).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
            if magic not in (b"PK\x03\x04", b"PK\x05\x06"):  # zip signatures (a file, an empty archive)
                raise StoreFormatError("not an .npz archive (no zip signature)" if magic else "empty file")
            f.seek(0)
            archive = np.load(f, allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise StoreFormatError("not an .npz archive")
            with archive:
                arrays = {key: archive[key] for key in archive.files}
    except StoreFormatError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, zlib.error) as exc:
        raise StoreFormatError(f"unreadable .npz ({type(exc).__name__}: {exc})") from None
    return _decode(arrays, path)


def _decode(arrays: dict[str, np.ndarray], path: Path) -> ObjectModel:
    if "format_version" not in arrays:
        raise StoreFormatError("not an ocular_skill object file (no 'format_version' array)")
    fv = arrays["format_version"]
    if fv.shape != () or not np.issubdtype(fv.dtype, np.integer):
        raise StoreFormatError(f"'format_version' must be a 0-d integer, got {_describe(fv)}")
    if int(fv) != FORMAT_VERSION:
        raise StoreFormatError(f"format version {int(fv)}; this ocular_skill reads version {FORMAT_VERSION}")
    raw = arrays.get("meta")
    if raw is None or raw.dtype != np.uint8 or raw.ndim != 1:
        raise StoreFormatError("missing or malformed 'meta' array (UTF-8 JSON bytes expected)")
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise StoreFormatError(f"'meta' is not UTF-8 JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise StoreFormatError(f"'meta' is not {FORMAT} metadata")
    for key, kind in (("name", str), ("created", str), ("updated", str), ("params", dict), ("views", list)):
        if not isinstance(meta.get(key), kind):
            raise StoreFormatError(f"metadata field '{key}' missing or not a {kind.__name__}")
    try:
        expected_file = file_name(meta["name"])
    except ValueError as exc:
        raise StoreFormatError(f"stored name is invalid: {exc}") from None
    actual_file = unicodedata.normalize("NFC", path.name)
    if expected_file != actual_file:
        raise StoreFormatError(f"stored name {meta['name']!r} belongs in {expected_file!r}, not {actual_file!r}")
    n = len(meta["views"])
    wanted = {"format_version", "meta"} | {f"{cue}_{i}" for i in range(n) for cue in ("orb", "colour", "shape")}
    missing, extra = sorted(wanted - set(arrays)), sorted(set(arrays) - wanted)
    if missing:
        raise StoreFormatError(f"missing arrays {', '.join(missing)} for {n} views")
    if extra:
        raise StoreFormatError(f"unexpected arrays {', '.join(extra)}")
    views = []
    for i, vm in enumerate(meta["views"]):
        if not isinstance(vm, dict) or not {"shape_kind", "n_points", "stamp"} <= set(vm):
            raise StoreFormatError(f"view {i} metadata must have shape_kind, n_points and stamp")
        view = ViewDescriptors(orb=arrays[f"orb_{i}"], colour=arrays[f"colour_{i}"], shape=arrays[f"shape_{i}"],
                               shape_kind=vm["shape_kind"], n_points=vm["n_points"], stamp=vm["stamp"])
        try:
            _check_view(view, f"view {i}")
        except ValueError as exc:
            raise StoreFormatError(str(exc)) from None
        view.stamp = float(view.stamp)
        views.append(view)
    return ObjectModel(name=meta["name"], created=meta["created"], updated=meta["updated"], views=views,
                       params=meta["params"])


# -- writing -------------------------------------------------------------------------------------------------
def _write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to ``fd`` (a seam for crash tests)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _fsync_directory(directory: Path) -> None:
    """Make a rename/unlink in ``directory`` durable (no-op where directories cannot be opened, e.g. Windows)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _replace_file(path: Path, data: bytes) -> None:
    """Atomically make ``path`` hold ``data``: temp file in the same directory, fsync, ``os.replace``."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=_TEMP_SUFFIX, dir=path.parent)
    try:
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


# -- the store -----------------------------------------------------------------------------------------------
def _check_directory(d: Path) -> None:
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
        self._reported: set[tuple[Path, str]] = set()  # skipped files already logged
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
            d = self._directory
            _check_directory(d)
            if d.is_dir():
                self._remove_stale_temps()
                for path in sorted(d.iterdir()):
                    if path.name.startswith(".") or path.suffix != SUFFIX:
                        continue
                    if not path.is_file():
                        skipped.append((path, "not a regular file"))
                        continue
                    try:
                        model = read_model(path)
                    except (StoreFormatError, OSError) as exc:
                        skipped.append((path, str(exc)))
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
                self._canonicalise(models, files, skipped)
            for path, reason in skipped:
                if (path, reason) not in self._reported:
                    self._reported.add((path, reason))
                    log.warning("object store: skipped %s: %s", path, reason)
            self._models, self._files, self._skipped, self._loaded = models, files, skipped, True
            self._version += 1
            return list(skipped)

    def _canonicalise(self, models: dict[str, ObjectModel], files: dict[str, Path],
                      skipped: list[tuple[Path, str]]) -> None:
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
                _fsync_directory(self._directory)
                files[name] = canonical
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
        """``<prefix>1``, ``<prefix>2``, ...: the first not in the store (case-insensitively)."""
        self._ensure_loaded()
        taken = {n.casefold() for n in self._models}
        i = 1
        while f"{prefix}{i}".casefold() in taken:
            i += 1
        return sanitise_name(f"{prefix}{i}")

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
            return self._write(dataclasses.replace(model, views=[*model.views, view], updated=self._now()))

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
            return self._write(dataclasses.replace(model, views=views, updated=self._now()))

    def delete(self, name: str) -> ObjectModel:
        """Delete an object and its file; return the deleted model. ``KeyError`` if there is none."""
        with self._lock:
            model = self.get(name)
            with contextlib.suppress(FileNotFoundError):  # already gone on disk: the goal is reached
                self._files.get(model.name, self.path_for(model.name)).unlink()
            del self._models[model.name]
            self._files.pop(model.name, None)
            self._version += 1
            _fsync_directory(self._directory)
            return model

    def _write(self, model: ObjectModel) -> ObjectModel:
        """Validate, encode and atomically write ``model``, then make it the in-memory one."""
        clash = [n for n in self._models if n != model.name and n.casefold() == model.name.casefold()]
        if clash:
            raise ValueError(f"object name '{model.name}' differs from existing '{clash[0]}' only in case; "
                             "on case-insensitive file systems they would share one file")
        model = dataclasses.replace(model, params=_json_params(model.params, f"object '{model.name}'"))
        data = encode_model(model)
        path = self.path_for(model.name)
        if not self._directory.is_dir():
            self._directory.mkdir(parents=True, exist_ok=True)
            _fsync_directory(self._directory.parent)
        _replace_file(path, data)
        old = self._files.get(model.name)
        if old is not None and old != path:  # the object's file had a non-NFC name: the new file replaces it
            with contextlib.suppress(FileNotFoundError):
                old.unlink()
        self._models[model.name], self._files[model.name] = model, path
        self._version += 1
        _fsync_directory(self._directory)
        return model

    def remove_skipped(self, path: str | Path) -> tuple[Path, str]:
        """Delete a file the last load skipped (given by path or file name); return it with the reason it was
        skipped. ``KeyError`` naming the skipped files when ``path`` is not one of them."""
        with self._lock:
            self._ensure_loaded()
            wanted = Path(path)
            for i, (skipped, reason) in enumerate(self._skipped):
                if wanted == skipped or (wanted.parent == Path(".") and wanted.name == skipped.name):
                    with contextlib.suppress(FileNotFoundError):
                        skipped.unlink()
                    _fsync_directory(self._directory)
                    del self._skipped[i]
                    return skipped, reason
            known = ", ".join(p.name for p, _ in self._skipped) or "none"
            raise KeyError(f"{path} is not a file the store skipped (skipped: {known})")
