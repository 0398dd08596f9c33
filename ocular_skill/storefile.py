"""The object store's file format: object names, file names and the ``.npz`` an object is saved as.

File names
    An object's file is its name with ``%`` and the characters Windows/FAT forbid (``<>:"|?*``) escaped as
    ``%XX`` (UTF-8 hex), plus ``.npz``: ``milk.npz``, ``what%3F.npz``. Names are NFC-normalised and checked by
    :func:`sanitise_name` (no separators, no leading dot, no control characters, at most 100 characters).

File format (version :data:`FORMAT_VERSION`), read with ``np.load(allow_pickle=False)`` so loading a file can
never execute code:

- ``format_version``: 0-d integer array.
- ``meta``: 1-D uint8 array, the UTF-8 bytes of a JSON object ``{"format": "ocular_skill.object", "name",
  "created", "updated", "params", "views": [{"shape_kind", "n_points", "stamp"}, ...]}``.
- per view ``i``: ``orb_i`` (Nx32 uint8), ``colour_i`` (1-D float), ``shape_i`` (MxD float); dtypes are kept,
  except that 3D descriptors are kept in memory and written as :data:`SHAPE_DTYPE` (float16; older files' float32
  ones load as float16 too, see :func:`compact_view`). Any float dtype reads, so older and newer files load alike.
- optionally, ``"sightings": K`` in ``meta`` and per sighting ``j``: ``sighting_orb_j`` (Nx32 uint8) and
  ``sighting_colour_j`` (1-D float): the 2D descriptors of synthetic sightings of the object's learned views
  (:class:`~ocular_skill.types.Sighting`), the same number of each view's, view-major. A file without them is an
  object without sightings.

:mod:`ocular_skill.store` (which re-exports these names) writes such files crash-safely and keeps them in memory.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import re
import unicodedata
import zipfile
import zlib
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.types import Sighting, ViewDescriptors
from ocular_skill.vocabulary import ORB_DESCRIPTOR_BYTES, SHAPE_DESCRIPTOR_BINS

FORMAT = "ocular_skill.object"
"""The ``format`` field of every object file's metadata."""

FORMAT_VERSION = 1
"""The file format this module writes and reads."""

SUFFIX = ".npz"
MAX_NAME_LENGTH = 100
"""Longest object name, in characters."""

MAX_FILE_NAME_BYTES = 200
"""Longest file name (UTF-8 bytes; leaves room for the temp-file affixes under the usual 255-byte limit)."""


ORB_BYTES = ORB_DESCRIPTOR_BYTES
SHAPE_DIMS = SHAPE_DESCRIPTOR_BINS
"""Descriptor length of each 3D descriptor kind."""

SHAPE_DTYPE = np.dtype(np.float16)
"""dtype of the stored 3D descriptors (issue 12: half of float32's memory, in the store, in what the calibration
worker is sent, and on disk). FPFH bins are <= 200 (each 11-bin part sums to 200) and PFH's <= 100, far inside
float16's range; its rounding is at most 1/2048 of a value. The 3D index and the queries stay float32/float64."""

_SHAPE_MAX = float(np.finfo(np.float16).max)

_ESCAPED = frozenset('%<>:"|?*')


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
    sightings: list[Sighting] = field(default_factory=list)
    """Synthetic sightings of the learned views, the same number of each, view-major (calibration input only)."""

    @property
    def n_views(self) -> int:
        return len(self.views)

    @property
    def mean_keypoints(self) -> float:
        """Mean ORB keypoints per view (0.0 without views): how textured the object is, for adaptive weights."""
        if not self.views:
            return 0.0
        return sum(v.n_keypoints for v in self.views) / len(self.views)  # np.mean of a list: 20 us an object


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


def _check_sighting(sighting: Any, where: str) -> None:
    """Raise ``ValueError`` (naming ``where``) unless ``sighting`` is a well-formed :class:`Sighting`."""
    if not isinstance(sighting, Sighting):
        raise ValueError(f"{where}: expected Sighting, got {type(sighting).__name__}")
    orb, colour = sighting.orb, sighting.colour
    if not isinstance(orb, np.ndarray) or orb.dtype != np.uint8 or orb.ndim != 2 or orb.shape[1] != ORB_BYTES:
        raise ValueError(f"{where}: orb must be an Nx{ORB_BYTES} uint8 array, got {_describe(orb)}")
    if not isinstance(colour, np.ndarray) or colour.ndim != 1 or not np.issubdtype(colour.dtype, np.floating) \
            or not np.all(np.isfinite(colour)):
        raise ValueError(f"{where}: colour must be a 1-D finite float array, got {_describe(colour)}")


def compact_view(view: ViewDescriptors) -> ViewDescriptors:
    """``view`` with its 3D descriptors as :data:`SHAPE_DTYPE` (the same object when they are already, are not a
    float array, or hold a value beyond float16's range: then they are kept as they are)."""
    shape = view.shape
    if not isinstance(shape, np.ndarray) or shape.dtype == SHAPE_DTYPE or not np.issubdtype(shape.dtype, np.floating):
        return view
    if shape.size and not float(np.max(np.abs(shape))) <= _SHAPE_MAX:  # NaN fails too: _check_view names it
        return view
    return dataclasses.replace(view, shape=shape.astype(SHAPE_DTYPE))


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
    for j, sighting in enumerate(model.sightings):
        _check_sighting(sighting, f"object '{name}' sighting {j}")
        arrays[f"sighting_orb_{j}"] = sighting.orb
        arrays[f"sighting_colour_{j}"] = sighting.colour
    if model.sightings:
        meta["sightings"] = len(model.sightings)
    arrays["meta"] = np.frombuffer(json.dumps(meta, allow_nan=False).encode("utf-8"), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy stubs: a key could be allow_pickle
    with zipfile.ZipFile(buf) as archive:
        try:
            check_members(archive.infolist())  # the loader's rule: what it would refuse is never written
        except StoreFormatError as exc:
            raise ValueError(f"object '{name}' cannot be stored, the store would not load it back: {exc}") from None
    return buf.getvalue()


# -- reading -------------------------------------------------------------------------------------------------
_MEMBER = re.compile(r"(orb|colour|shape|sighting_orb|sighting_colour)_(0|[1-9][0-9]*)\.npy|meta\.npy")
"""The arrays an object file may hold (besides ``format_version.npy``, read first)."""

_VIEW_CUES = ("orb", "colour", "shape")
_SIGHTING_CUES = ("sighting_orb", "sighting_colour")

_NPY_HEADER = 4096
"""Room for an array's ``.npy`` header (numpy writes 128 bytes for these arrays)."""

_MAX_MEMBER_BYTES = {
    "format_version": _NPY_HEADER + 8,
    # JSON of ~70 bytes a view and the descriptor params (~2 kB): 4 MiB is some 60 000 views (60 x learning.views'
    # cap of 1000), and parses in a fraction of a second whatever it holds
    "meta": _NPY_HEADER + 4 * 2**20,
    # orb.nfeatures <= 10 000 (config's cap), doubled by orb.mirror_views, 32 bytes each: 640 kB; 4x room
    "orb": _NPY_HEADER + 4 * 2 * 10_000 * ORB_BYTES,
    # colour space lab: lightness_bins <= 256 x chroma_bins ** 2 <= 64 ** 2, + grey_bins <= 256, float64: 8.4 MB
    "colour": _NPY_HEADER + (256 * 64**2 + 256) * 8,
    # shape.max_descriptors 0 (every point) without a voxel grid: a descriptor per depth pixel, of a 1024 x 1024
    # depth image (Azure Kinect's largest), PFH's 125 bins as float32 (older files): 524 MB
    "shape": _NPY_HEADER + 1024 * 1024 * 125 * 4,
}
"""Largest plausible uncompressed size of each kind of array (``sighting_orb``/``sighting_colour`` as ``orb``/
``colour``): a member beyond is refused before any of it is decompressed, and :func:`encode_model` refuses to
write one (see :func:`check_members`)."""

_COMPRESSION = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
"""The member compressions numpy writes (``np.savez``, ``np.savez_compressed``). Deflate expands at most ~1030
times; bzip2 and lzma, which zipfile would also read, far more."""


def _listing(names: list[str], most: int = 10) -> str:
    """``a, b, c`` (at most ``most`` names, then how many more): a skip reason stays short."""
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def check_members(infos: list[zipfile.ZipInfo]) -> None:
    """``StoreFormatError`` unless an archive's directory is one an object file can have: the rule both the loader
    (before decompressing anything but ``format_version``) and :func:`encode_model` (before anything is written)
    apply, so the store never writes what it would refuse to read.

    Every member is an object file's array (:data:`_MEMBER`), stored or deflated (:data:`_COMPRESSION`), at most its
    kind's largest size (:data:`_MAX_MEMBER_BYTES`), and the views' and sightings' arrays are complete: orb, colour
    and shape of views 0..n-1, both arrays of sightings 0..k-1. So a file costs at most what n views and k sightings
    of the largest kinds hold, and no more than deflate's ~1000 x its size; what it holds is not bounded by a
    ratio, as sparse colour histograms legitimately compress some 200 times (lab 256 x 64 x 64 bins).
    """
    members = {info.filename: info for info in infos}
    extra = sorted(m.removesuffix(".npy") for m in members if m != "format_version.npy" and not _MEMBER.fullmatch(m))
    if extra:
        raise StoreFormatError(f"unexpected arrays {_listing(extra)}")
    indices: dict[str, set[int]] = {cue: set() for cue in (*_VIEW_CUES, *_SIGHTING_CUES)}
    for member, info in members.items():
        if info.compress_type not in _COMPRESSION:
            raise StoreFormatError(f"array {member.removesuffix('.npy')!r} uses zip compression method "
                                   f"{info.compress_type}, not numpy's (stored or deflated)")
        found = _MEMBER.fullmatch(member)
        cue = found.group(1) if found and found.group(1) else member.removesuffix(".npy")
        kind = cue.removeprefix("sighting_")
        if info.file_size > _MAX_MEMBER_BYTES[kind]:
            raise StoreFormatError(f"array {member.removesuffix('.npy')!r} would decompress to {info.file_size} "
                                   f"bytes, more than any {kind} array can hold ({_MAX_MEMBER_BYTES[kind]})")
        if found and found.group(2):
            indices[cue].add(int(found.group(2)))
    for what, cues in (("views", _VIEW_CUES), ("sightings", _SIGHTING_CUES)):
        every = set().union(*(indices[cue] for cue in cues))
        missing = sorted(f"{cue}_{i}" for cue in cues for i in every - indices[cue])
        if missing:
            raise StoreFormatError(f"missing arrays {_listing(missing)} of the {what} the file holds")
        if every and max(every) != len(every) - 1:
            raise StoreFormatError(f"the file's {what} are numbered up to {max(every)}, but there are {len(every)}")


def read_model(path: str | Path) -> ObjectModel:
    """Read one object file; :class:`StoreFormatError` (or ``OSError``) saying why it is not a valid one.

    Also checks that the stored name is the one the file name says (a renamed or copied file is refused). The
    archive's member list is checked before anything is decompressed (:func:`check_members`), so a foreign file or
    a zip bomb costs no more than its directory to refuse.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
            if magic not in (b"PK\x03\x04", b"PK\x05\x06"):  # zip signatures (a file, an empty archive)
                raise StoreFormatError("not an .npz archive (no zip signature)" if magic else "empty file")
            f.seek(0)
            with zipfile.ZipFile(f) as archive:
                arrays = _read_arrays(archive)
    except StoreFormatError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, zlib.error) as exc:
        raise StoreFormatError(f"unreadable .npz ({type(exc).__name__}: {exc})") from None
    return _decode(arrays, path)


def _read_arrays(archive: zipfile.ZipFile) -> dict[str, np.ndarray]:
    """The archive's arrays by name, once its members are known to be an object file's and of plausible sizes."""
    members = {info.filename: info for info in archive.infolist()}

    def read(member: str) -> np.ndarray:
        with archive.open(members[member]) as data:
            return np.lib.format.read_array(data, allow_pickle=False)

    version = members.get("format_version.npy")
    if version is None:
        raise StoreFormatError("not an ocular_skill object file (no 'format_version' array)")
    if version.file_size > _MAX_MEMBER_BYTES["format_version"]:
        raise StoreFormatError(f"'format_version' is {version.file_size} bytes, not a 0-d integer")
    arrays = {"format_version": read("format_version.npy")}
    _check_version(arrays["format_version"])  # a newer version's file says so, whatever else it holds
    check_members(list(members.values()))
    arrays.update((m.removesuffix(".npy"), read(m)) for m in members if m != "format_version.npy")
    return arrays


def _check_version(fv: np.ndarray) -> None:
    if fv.shape != () or not np.issubdtype(fv.dtype, np.integer):
        raise StoreFormatError(f"'format_version' must be a 0-d integer, got {_describe(fv)}")
    if int(fv) != FORMAT_VERSION:
        raise StoreFormatError(f"format version {int(fv)}; this ocular_skill reads version {FORMAT_VERSION}")


def _decode(arrays: dict[str, np.ndarray], path: Path) -> ObjectModel:
    if "format_version" not in arrays:
        raise StoreFormatError("not an ocular_skill object file (no 'format_version' array)")
    _check_version(arrays["format_version"])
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
        name = sanitise_name(meta["name"])  # NFC, as names are in memory (another tool may have stored NFD)
        expected_file = file_name(name)
    except ValueError as exc:
        raise StoreFormatError(f"stored name is invalid: {exc}") from None
    actual_file = unicodedata.normalize("NFC", path.name)
    if expected_file != actual_file:
        raise StoreFormatError(f"stored name {meta['name']!r} belongs in {expected_file!r}, not {actual_file!r}")
    n = len(meta["views"])
    n_sightings = meta.get("sightings", 0)
    if isinstance(n_sightings, bool) or not isinstance(n_sightings, int) or n_sightings < 0:
        raise StoreFormatError(f"metadata field 'sightings' must be an integer >= 0, got {n_sightings!r}")
    claimed = 2 + 3 * n + 2 * n_sightings
    if claimed > 2 * len(arrays) + 16:  # not a few arrays missing: the counts are not this file's
        raise StoreFormatError(f"metadata claims {n} views and {n_sightings} sightings ({claimed} arrays), the "
                               f"file holds {len(arrays)} arrays")
    wanted = {"format_version", "meta"} | {f"{cue}_{i}" for i in range(n) for cue in ("orb", "colour", "shape")} \
        | {f"sighting_{cue}_{j}" for j in range(n_sightings) for cue in ("orb", "colour")}
    missing, extra = sorted(wanted - set(arrays)), sorted(set(arrays) - wanted)
    if missing:
        raise StoreFormatError(f"missing arrays {_listing(missing)} for {n} views and {n_sightings} sightings")
    if extra:
        raise StoreFormatError(f"unexpected arrays {_listing(extra)}")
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
        views.append(compact_view(view))
    sightings = []
    for j in range(n_sightings):
        sighting = Sighting(arrays[f"sighting_orb_{j}"], arrays[f"sighting_colour_{j}"])
        try:
            _check_sighting(sighting, f"sighting {j}")
        except ValueError as exc:
            raise StoreFormatError(str(exc)) from None
        sightings.append(sighting)
    return ObjectModel(name=name, created=meta["created"], updated=meta["updated"], views=views,
                       params=meta["params"], sightings=sightings)
