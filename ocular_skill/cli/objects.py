"""``ocular objects``: list, inspect and delete learned objects (and single views) in an object store."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import unicodedata
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ocular_skill.cli import UserError
from ocular_skill.config import StoreConfig
from ocular_skill.store import ObjectModel, ObjectStore, StoreChangedError
from ocular_skill.storeio import delete_command


def register(subparsers: argparse._SubParsersAction) -> None:
    default = StoreConfig().directory
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--store", metavar="DIR", default=default,
                        help=f"object store directory (default: {default}, the config's store.directory)")
    parser = subparsers.add_parser(
        "objects", help="list, show and delete learned objects",
        description="Inspect and edit the object store: one .npz of descriptors (never images) per object.",
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    p = actions.add_parser("list", parents=[common], help="one line per object, and any file that was skipped")
    p.set_defaults(func=cmd_list)

    p = actions.add_parser("show", parents=[common], help="an object's metadata and per-view figures")
    p.add_argument("name", metavar="NAME")
    p.set_defaults(func=cmd_show)

    p = actions.add_parser("delete", parents=[common],
                           help="delete an object and its file (or an unreadable file `list` shows as skipped)")
    p.add_argument("name", metavar="NAME", help="an object name, or the file name of a skipped file (x.npz)")
    p.add_argument("--force", action="store_true",
                   help="also delete a skipped file the system could not read (permissions, an I/O error): it may "
                        "be a valid object")
    p.set_defaults(func=cmd_delete)

    p = actions.add_parser("delete-view", parents=[common],
                           help="delete one view of an object (0-based, as `show` numbers them)")
    p.add_argument("name", metavar="NAME")
    p.add_argument("index", metavar="INDEX", type=int)
    p.set_defaults(func=cmd_delete_view)


@contextlib.contextmanager
def _quiet_store_log() -> Iterator[None]:
    """The commands print the skipped files themselves: keep the store's log warnings from repeating them."""
    logger = logging.getLogger("ocular_skill.store")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _open(args: argparse.Namespace) -> ObjectStore:
    store = ObjectStore(args.store)
    try:
        with _quiet_store_log():
            store.load_all()
    except OSError as exc:
        raise UserError(f"cannot read object store {store.directory}: {exc}") from None
    return store


def _skipped_file(store: ObjectStore, name: str) -> tuple[Path, str] | None:
    """The skipped file ``name`` refers to (as an object name or as the file's own name), with its reason."""
    candidates = {name}
    with contextlib.suppress(ValueError):
        candidates.add(store.path_for(name).name)
    for path, reason in store.skipped:
        if path.name in candidates or str(path) == name:
            return path, reason
    return None


def _model(store: ObjectStore, name: str) -> ObjectModel:
    """The object called ``name``, or a UserError saying why not (invalid name, skipped file, unknown)."""
    try:
        path = store.path_for(name)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    for skipped, reason in store.skipped:
        if skipped == path:
            why = reason if path in store.unreadable else f"could not be read: {reason}"
            raise UserError(f"object file {path} {why} ({_removal_hint(store, path)})")
    try:
        return store.get(name)
    except KeyError as exc:
        raise UserError(exc.args[0]) from None


def _print_skipped(store: ObjectStore) -> None:
    unreadable = store.unreadable
    skipped = [(p, r) for p, r in store.skipped if p not in unreadable]
    if skipped:
        print(f"skipped {len(skipped)} file(s) that are not readable object files:")
        for path, reason in skipped:
            print(f"  {path}: {reason}" + (f" ({_removal_hint(store, path)})" if _is_directory(path) else ""))
        if not all(_is_directory(path) for path, _ in skipped):
            print(f"  (remove a skipped file with `{delete_command('FILE.npz', store.directory)}`)")
    denied = [(p, r) for p, r in store.skipped if p in unreadable]
    if denied:
        print(f"skipped {len(denied)} file(s) the system could not read (permissions, an I/O error): they may be "
              "valid objects:")
        for path, reason in denied:
            print(f"  {path}: {reason}")
        print(f"  (fix their permissions or the disk and they load again; "
              f"`{delete_command('FILE.npz', store.directory, force=True)}` deletes one regardless)")


def _is_directory(path: Path) -> bool:
    """A directory (not a link to one): `ocular objects delete` never removes a directory, since it may hold
    anything; a link, pipe or device named like an object file is only unlinked."""
    return path.is_dir() and not path.is_symlink()


def _removal_hint(store: ObjectStore, path: Path) -> str:
    """How to remove the skipped ``path``: ``ocular objects delete`` for a file, by hand for a directory; for a file
    the system could not read, how to get it back first (``--force`` deletes it)."""
    if _is_directory(path):
        return "a directory, which ocular never deletes: move it out of the store or remove it by hand"
    if path in store.unreadable:
        return (f"it may be a valid object: fix its permissions or the disk and run again; "
                f"`{delete_command(path.name, store.directory, force=True)}` deletes it regardless")
    return f"remove it with `{delete_command(path.name, store.directory)}`"


def _columns(text: str) -> int:
    """Terminal columns ``text`` takes: wide characters (CJK, emoji) two, combining marks none."""
    return sum(0 if unicodedata.combining(c) else 2 if unicodedata.east_asian_width(c) in "WF" else 1 for c in text)


def cmd_list(args: argparse.Namespace) -> int:
    store = _open(args)
    d = store.directory
    if not d.exists():
        print(f"no objects: store {d} does not exist yet (it is created when the first object is learned)")
        return 0
    items = store.items()
    if not items:
        print(f"no objects in store {d}")
    else:
        print(f"{len(items)} object(s) in store {d}:")
        width = max(len("NAME"), *(_columns(n) for n, _ in items))
        print(f"  {'NAME':<{width}}  VIEWS  MEAN KEYPOINTS  CREATED")
        for name, m in items:
            pad = " " * (width - _columns(name))
            print(f"  {name}{pad}  {m.n_views:>5}  {m.mean_keypoints:>14.1f}  {m.created}")
    _print_skipped(store)
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    store = _open(args)
    m = _model(store, args.name)
    print(f"object   {m.name}")
    print(f"file     {store.path_for(m.name)}")
    print(f"created  {m.created}")
    print(f"updated  {m.updated}")
    print(f"views    {m.n_views} (mean {m.mean_keypoints:.1f} ORB keypoints per view)")
    lines = [f"{key} = {value}" for key, value in _flatten(m.params)] or ["(none)"]
    print("params   " + "\n         ".join(lines))
    if m.views:
        print(f"  {'VIEW':>4}  {'KEYPOINTS':>9}  {'COLOUR BINS':>16}  {'3D DESCRIPTORS':>14}  {'POINTS':>6}  STAMP")
        for i, v in enumerate(m.views):
            bins = f"{v.colour.shape[0]} ({int(np.count_nonzero(v.colour))} used)"
            shape3d = f"{v.shape.shape[0]} {v.shape_kind}"
            print(f"  {i:>4}  {v.n_keypoints:>9}  {bins:>16}  {shape3d:>14}  {v.n_points:>6}  {v.stamp:.3f}")
    return 0


def _flatten(params: dict, prefix: str = "") -> list[tuple[str, str]]:
    """Nested params as sorted (``section.key``, JSON value) pairs, for one line each."""
    out = []
    for key, value in sorted(params.items()):
        if isinstance(value, dict) and value:
            out += _flatten(value, f"{prefix}{key}.")
        else:
            out.append((f"{prefix}{key}", json.dumps(value)))
    return out


def cmd_delete(args: argparse.Namespace) -> int:
    store = _open(args)
    found = _skipped_file(store, args.name)
    if found is not None:
        path, reason = found
        if _is_directory(path):
            raise UserError(f"cannot delete {path}: {_removal_hint(store, path)}")
        if path in store.unreadable and not args.force:
            raise UserError(f"not deleted: {path} {reason}: {_removal_hint(store, path)}")
        try:
            store.remove_skipped(path, force=args.force)
        except StoreChangedError as exc:  # says what and what to do
            raise UserError(str(exc)) from None
        except OSError as exc:
            raise UserError(f"cannot delete {path}: {exc}") from None
        print(f"deleted unreadable object file {path} (it was skipped: {reason})")
        return 0
    m = _model(store, args.name)
    path = store.path_for(m.name)
    try:
        store.delete(m.name)
    except StoreChangedError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot delete {path}: {exc}") from None
    print(f"deleted object '{m.name}' ({m.n_views} view(s)): removed {path}")
    return 0


def cmd_delete_view(args: argparse.Namespace) -> int:
    store = _open(args)
    m = _model(store, args.name)
    try:
        updated = store.delete_view(m.name, args.index)
    except IndexError as exc:
        raise UserError(exc.args[0]) from None
    except StoreChangedError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot rewrite {store.path_for(m.name)}: {exc}") from None
    later = " (later views moved down by one)" if args.index < updated.n_views else ""
    print(f"deleted view {args.index} of object '{m.name}': {updated.n_views} view(s) left{later}")
    return 0
