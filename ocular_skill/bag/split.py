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
from itertools import pairwise
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from ocular_skill.bag.common import BagError
from ocular_skill.bag.salvage import _REPORTED, SalvagedConnection, SalvagedTopic, TruncatedMcap

log = logging.getLogger("ocular_skill.bag.salvage")
MCAP_MAGIC = b"\x89MCAP0\r\n"
OVERLAP_NS = 100_000_000
"""How far a split file's first log time may fall before the previous file's last: rosbag2 writes messages in the
order they arrive, so a split bag's files follow each other but for the jitter of receive times across topics;
more is two recordings."""


def _listed(directory: Path) -> list[str]:
    """The file names ``metadata.yaml`` lists, [] when it is missing (the recording was killed) or unreadable."""
    try:
        import yaml

        info = yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return [Path(name).name for name in info["relative_file_paths"]]
    except Exception:
        return []


def split_names(directory: Path, files: list[Path]) -> bool:
    """Whether ``files`` are named as one split bag's: all listed in its ``metadata.yaml``, or (without one) rosbag2's
    names, a common stem and ``_<n>`` (``rec_0.mcap``, ``rec_1.mcap``); ``kitchen.mcap`` and ``office.mcap`` are
    two recordings."""
    if set(_listed(directory)) >= {f.name for f in files}:
        return True
    found = [re.fullmatch(r"(.*)_(\d+)", f.stem) for f in files]
    return all(found) and len({m.group(1) for m in found if m}) == 1 and len({int(m.group(2)) for m in found if m}) \
        == len(files)


def recording_order(directory: Path, files: list[Path]) -> list[Path]:
    """``files`` in the order they were recorded: as ``metadata.yaml`` lists them when it can be read, else by the
    number rosbag2 ends each name with (``bag_2.mcap`` before ``bag_10.mcap``)."""
    rank = {name: i for i, name in enumerate(_listed(directory))}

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


def _not_mcap(f: Path) -> str | None:
    """Why ``f`` is not an MCAP file at all (empty, or not starting with MCAP's magic: zeroed by a bad copy, another
    format), else None."""
    try:
        with open(f, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if not head:
        return "is empty (0 bytes: the recording stopped as it opened it?)"
    return None if head == MCAP_MAGIC else f"is not an MCAP file (it starts {head[:8]!r}, not MCAP's magic)"


def _overlap(parts: list[tuple[Path, Any]]) -> str | None:
    """The first two consecutive files whose log times overlap (two recordings, not one split), described."""
    spans = [(f, part.start_time, part.end_time - 1) for f, part in parts if part.message_count]
    for (f0, a0, b0), (f1, a1, b1) in pairwise(spans):
        if a1 + OVERLAP_NS < b0:
            return (f"{f0.name} (log time {a0 / 1e9:.3f} to {b0 / 1e9:.3f} s) and {f1.name} ({a1 / 1e9:.3f} to "
                    f"{b1 / 1e9:.3f} s) overlap")
    return None


def salvage_split(directory: Path, files: list[Path], typestore: Any) -> SplitMcap | None:
    """The files of the split bag ``directory`` read one by one, when rosbags refused the whole and at least one
    file could not be opened alone (cut short) or ``metadata.yaml`` is missing; else None (rosbags' error
    stands). Logs a warning naming each file cut and where its readable part stops, and each file left out (not
    MCAP). Several files not named as one split bag's (:func:`split_names`), or whose log times overlap, are
    separate recordings: BagError naming them."""
    names = ", ".join(f.name for f in files)
    if not split_names(directory, files):
        raise BagError(f"{directory}: holds {len(files)} .mcap files not named as one split bag's (<name>_<n>.mcap) "
                       f"and no metadata.yaml listing them: {names}; separate recordings? Read each file on its own")
    parts: list[tuple[Path, Any]] = []
    cut: list[TruncatedMcap] = []
    left_out: list[str] = []
    for f in recording_order(directory, files):
        why = _not_mcap(f)
        if why:
            left_out.append(f"{f.name} {why}")
            continue
        reader = AnyReader([f], default_typestore=typestore)
        try:
            reader.open()
        except Exception:  # cut short (or refused for another reason): its readable beginning
            try:
                salvaged = TruncatedMcap(f, typestore)
            except Exception:  # not even the beginning of an MCAP file
                left_out.append(f"{f.name} cannot be read")
                continue
            cut.append(salvaged)
            parts.append((f, salvaged))
            continue
        parts.append((f, reader))
    if not cut and not left_out and (directory / "metadata.yaml").exists():
        for _, part in parts:
            part.close()
        return None
    overlap = _overlap(parts)
    if overlap:
        for _, part in parts:
            part.close()
        raise BagError(f"{directory}: its .mcap files {names} are not one split bag: {overlap} (separate "
                       "recordings? Read each file on its own)")
    bag = SplitMcap(directory, parts, typestore)
    if bag.message_count == 0:
        bag.close()
        return None
    seen = (directory.resolve(), tuple((f.name, f.stat().st_size) for f in files))
    if seen not in _REPORTED:  # a BagReader opens the bag more than once: one warning
        _REPORTED.add(seen)  # type: ignore[arg-type]
        for text in left_out:
            log.warning("%s: split bag: %s: left out", directory, text)
        for c in cut:
            state = "cannot be opened alone" if c.complete else "is truncated (an interrupted recording?)"
            log.warning("%s: split bag: %s %s: reading its %d messages up to %s", directory, c.path.name, state,
                        c.message_count, c.stopped)
        log.warning("%s: split bag read file by file (%s): %d messages in all, from %s",
                    directory, "no metadata.yaml" if not (directory / "metadata.yaml").exists() else
                    "rosbags refused it whole", bag.message_count, ", ".join(f.name for f, _ in parts))
    return bag
