"""What the bag reader and writer share: the error, topic names, the typestore, opening a bag."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from ocular_skill.messages.names import DEFAULT_TOPICS as DEFAULT_TOPICS
from ocular_skill.messages.names import TopicNames

BagTopics = TopicNames
"""Topic names of a bag (:class:`~ocular_skill.messages.names.TopicNames`; the ROS node uses the same defaults)."""


class BagError(Exception):
    """A bag that cannot be read or written as asked; the message names the bag (or file), topic and stamp."""


_TYPESTORE: Any = None


def typestore() -> Any:
    """The ROS 2 Jazzy typestore used for writing (and for reading bags without embedded definitions)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def storage_files(path: Path) -> list[Path]:
    """The storage files of a bag directory (the path itself for a bare file)."""
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3", ".zstd"))
        return files or [path]
    return [path]


def where_file(path: Path) -> str:
    return ", ".join(str(p) for p in storage_files(path))


def open_any(path: Path) -> AnyReader:
    """An opened ``AnyReader``; :class:`BagError` for a missing, corrupt or truncated bag."""
    shown = str(path) if str(path).isprintable() else repr(str(path))
    try:
        exists = path.exists()
    except (OSError, ValueError) as exc:  # a name over the file system's limit, a loop of links
        raise BagError(f"{shown}: cannot open: {getattr(exc, 'strerror', None) or exc}") from None
    if not exists or "\0" in str(path):
        raise BagError(f"{shown}: no such bag (expected a rosbag2 directory or a .mcap/.db3 file)")
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # rosbags raises many types (ReaderError, sqlite3, struct, zstd, YAML) for bad files
        from ocular_skill.bag.salvage import salvage  # an MCAP recording cut short: read what is readable

        salvaged = salvage(path, typestore(), exc)
        if salvaged is not None:
            return salvaged  # type: ignore[return-value]
        raise BagError(f"{where_file(path)}: not a readable rosbag2 bag (corrupt or truncated?): {exc}") from None
    return reader


def topic_list(reader: AnyReader) -> str:
    return ", ".join(f"{t} ({info.msgtype}, {info.msgcount})" for t, info in sorted(reader.topics.items())) or "none"
