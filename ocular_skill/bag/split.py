"""Reading a split MCAP bag (``ros2 bag record --max-bag-size`` / ``--max-bag-duration``: several .mcap files)
whose recording was interrupted: its last file cut short (no summary, no footer) and often no ``metadata.yaml``.

rosbags opens a bag directory only whole (every file complete, the metadata written), so one cut file would lose
the complete ones too. :class:`SplitMcap` reads the files one after the other, in recording order: each complete
file with rosbags, a cut one with the stream salvage (:class:`~ocular_skill.bag.salvage.TruncatedMcap`), and
offers the part of ``rosbags.highlevel.AnyReader`` the bag reader uses, as ``TruncatedMcap`` does.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from ocular_skill.bag.salvage import _REPORTED, SalvagedConnection, SalvagedTopic, TruncatedMcap

log = logging.getLogger("ocular_skill.bag.salvage")


def recording_order(directory: Path, files: list[Path]) -> list[Path]:
    """``files`` in the order they were recorded: as ``metadata.yaml`` lists them when it can be read, else by the
    number rosbag2 ends each name with (``bag_2.mcap`` before ``bag_10.mcap``)."""
    try:
        import yaml

        info = yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        listed = [Path(name).name for name in info["relative_file_paths"]]
    except Exception:  # no metadata (the recording was killed), or unreadable: the names tell
        listed = []
    rank = {name: i for i, name in enumerate(listed)}

    def number(path: Path) -> tuple[int, int, str]:
        found = re.search(r"(\d+)$", path.stem)
        return rank.get(path.name, len(rank)), int(found.group(1)) if found else -1, path.name

    return sorted(files, key=number)


class SplitMcap:
    """The readable files of a split MCAP bag, in recording order (see the module doc)."""

    def __init__(self, path: Path, parts: list[tuple[Path, Any]], typestore: Any) -> None:
        self.path = path
        self.parts = parts  # (file, an opened AnyReader or a TruncatedMcap)
        self._typestore = typestore
        self.readers: list[Any] = []  # the rosbag2 metadata of the whole bag is not read (missing or refused)
        counts: dict[tuple[str, str], int] = {}
        for _, part in parts:
            for c in part.connections:
                counts[(c.topic, c.msgtype)] = counts.get((c.topic, c.msgtype), 0) + c.msgcount
        self.connections = [SalvagedConnection(i, topic, msgtype, n)
                            for i, ((topic, msgtype), n) in enumerate(sorted(counts.items()), start=1)]
        self.topics = {c.topic: SalvagedTopic(c.msgtype, c.msgcount) for c in self.connections}
        self.message_count = sum(counts.values())
        spans = [(part.start_time, part.end_time) for _, part in parts if part.message_count]
        self.start_time = min((a for a, _ in spans), default=0)
        self.end_time = max((b for _, b in spans), default=0)

    def messages(self, connections: Iterable[Any] = ()) -> Iterator[tuple[Any, int, bytes]]:
        """(connection, log time ns, raw CDR) of the wanted connections, file after file."""
        wanted = {(c.topic, c.msgtype): c for c in (list(connections) or self.connections)}
        for _, part in self.parts:
            mine = [c for c in part.connections if (c.topic, c.msgtype) in wanted]
            if mine:
                for conn, logtime, raw in part.messages(connections=mine):
                    yield wanted[(conn.topic, conn.msgtype)], logtime, raw

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """With the first complete file's types (its own message definitions), else the ROS 2 typestore."""
        for _, part in self.parts:
            if isinstance(part, AnyReader):
                return part.deserialize(raw, msgtype)
        return self._typestore.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        for _, part in self.parts:
            part.close()


def salvage_split(directory: Path, files: list[Path], typestore: Any) -> SplitMcap | None:
    """The files of the split bag ``directory`` read one by one, when rosbags refused the whole and at least one
    file could not be opened alone (cut short) or ``metadata.yaml`` is missing; else None (rosbags' error
    stands). Logs a warning naming each file cut and where its readable part stops."""
    parts: list[tuple[Path, Any]] = []
    cut: list[TruncatedMcap] = []
    for f in recording_order(directory, files):
        reader = AnyReader([f], default_typestore=typestore)
        try:
            reader.open()
        except Exception:  # cut short (or refused for another reason): its readable beginning
            try:
                salvaged = TruncatedMcap(f, typestore)
            except Exception:  # not even the beginning of an MCAP file
                continue
            cut.append(salvaged)
            parts.append((f, salvaged))
            continue
        parts.append((f, reader))
    if not cut and (directory / "metadata.yaml").exists():
        for _, part in parts:
            part.close()
        return None
    bag = SplitMcap(directory, parts, typestore)
    if bag.message_count == 0:
        bag.close()
        return None
    seen = (directory.resolve(), tuple((f.name, f.stat().st_size) for f, _ in parts))
    if seen not in _REPORTED:  # a BagReader opens the bag more than once: one warning
        _REPORTED.add(seen)  # type: ignore[arg-type]
        for c in cut:
            state = "cannot be opened alone" if c.complete else "is truncated (an interrupted recording?)"
            log.warning("%s: split bag: %s %s: reading its %d messages up to %s", directory, c.path.name, state,
                        c.message_count, c.stopped)
        log.warning("%s: split bag read file by file (%s): %d messages in all, from %s",
                    directory, "no metadata.yaml" if not (directory / "metadata.yaml").exists() else
                    "rosbags refused it whole", bag.message_count, ", ".join(f.name for f, _ in parts))
    return bag
