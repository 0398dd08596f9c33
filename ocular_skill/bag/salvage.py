"""Reading what is readable of an MCAP bag cut short (an interrupted ``ros2 bag record``: no summary, no footer).

rosbags' reader needs the MCAP summary at the end of the file, so a recording that was killed, lost power or
filled the disk cannot be opened at all. :class:`TruncatedMcap` streams the file from the start instead
(``mcap``'s stream reader, chunks decompressed on the way) up to the last complete record, and offers the part of
``rosbags.highlevel.AnyReader`` the bag reader uses (``topics``, ``connections``, ``messages``, ``deserialize``,
``message_count``, ``start_time``, ``end_time``, ``readers``, ``close``). :attr:`TruncatedMcap.stopped` says where
the readable part ends (log time and byte offset) and why. Messages are decoded with the ROS 2 typestore (the
standard message types the skill reads). A split bag (several .mcap files) one of whose files was cut, or without
its ``metadata.yaml``, is read file by file (:mod:`ocular_skill.bag.split`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader

if TYPE_CHECKING:
    from ocular_skill.bag.split import SplitMcap

log = logging.getLogger(__name__)
_REPORTED: set[tuple[Path, int]] = set()


@dataclass(frozen=True)
class SalvagedConnection:
    """A channel of the salvaged bag (the fields of a rosbags ``Connection`` the bag reader uses)."""

    id: int
    topic: str
    msgtype: str
    msgcount: int


@dataclass(frozen=True)
class SalvagedTopic:
    msgtype: str
    msgcount: int


class TruncatedMcap:
    """The readable beginning of an MCAP file without its summary (see the module doc)."""

    def __init__(self, path: Path, typestore: Any) -> None:
        self.path = path
        self._typestore = typestore
        self.readers: list[Any] = []  # no rosbag2 metadata: a cut recording never wrote its metadata.yaml
        self._schema_of: dict[int, int] = {}  # channel id -> schema id
        self._schemas: dict[int, str] = {}  # schema id -> message type name (sensor_msgs/msg/Image)
        counts: dict[int, int] = {}
        channels: dict[int, str] = {}  # channel id -> topic
        first = last = None
        self.stopped = "the end of the file"
        self.complete = False
        """Whether the file ends with its footer (not cut short: rosbags refused it for another reason)."""
        offset = 0
        with open(path, "rb") as f:
            try:
                for record in StreamReader(f, validate_crcs=False).records:
                    if isinstance(record, Channel):
                        channels[record.id] = record.topic
                        self._schema_of[record.id] = record.schema_id
                    elif isinstance(record, Schema):
                        self._schemas[record.id] = record.name
                    elif isinstance(record, Footer):
                        self.complete = True
                    elif isinstance(record, Message) and record.channel_id in channels:
                        counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                        first = record.log_time if first is None else min(first, record.log_time)
                        last = record.log_time if last is None else max(last, record.log_time)
                    offset = f.tell()
            except Exception as exc:  # the cut: a record read past the end (EndOfFile, a short chunk, ...)
                where = f"log time {last / 1e9:.3f} s" if last is not None else "before the first message"
                self.stopped = f"{where}, about byte {offset} of {path.stat().st_size} ({type(exc).__name__})"
        self.connections = [
            SalvagedConnection(cid, topic, self._msgtype(cid), counts.get(cid, 0))
            for cid, topic in sorted(channels.items())
        ]
        self.topics = {c.topic: SalvagedTopic(c.msgtype, c.msgcount) for c in self.connections}
        self.message_count = sum(counts.values())
        self.start_time = first or 0
        self.end_time = (last or 0) + 1  # one past the last message, as rosbags

    def _msgtype(self, channel_id: int) -> str:
        return self._schemas.get(self._schema_of.get(channel_id, 0), "")

    def messages(self, connections: Iterable[SalvagedConnection] = ()) -> Iterator[tuple[Any, int, bytes]]:
        """(connection, log time ns, raw CDR) of the wanted connections, in file order, up to the cut."""
        wanted = {c.id: c for c in connections} or {c.id: c for c in self.connections}
        left = {cid: c.msgcount for cid, c in wanted.items()}
        with open(self.path, "rb") as f:
            try:
                for record in StreamReader(f, validate_crcs=False).records:
                    if isinstance(record, Message) and left.get(record.channel_id, 0) > 0:
                        left[record.channel_id] -= 1
                        yield wanted[record.channel_id], record.log_time, record.data
                        if not any(left.values()):
                            return
            except Exception:  # the cut, as measured when opening
                return

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        return self._typestore.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        """Nothing stays open between reads."""


def salvage(path: Path, typestore: Any, error: BaseException | None = None) -> TruncatedMcap | SplitMcap | None:
    """The readable part of the MCAP bag at ``path`` (a file, or a bag directory with one .mcap file, or a split
    bag's several: :func:`salvage_split`) when it has at least one message, else None; logs a warning saying where
    the readable part stops, or, for a complete file (rosbags refused it for ``error``, e.g. a message definition
    it cannot parse), why."""
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    if len(files) > 1:
        from ocular_skill.bag.split import salvage_split

        return salvage_split(path, files, typestore)
    if len(files) != 1 or files[0].suffix != ".mcap" or not files[0].is_file():
        return None
    try:
        bag = TruncatedMcap(files[0], typestore)
    except Exception:  # not even the beginning of an MCAP file
        return None
    if bag.message_count == 0:
        return None
    seen = (files[0].resolve(), files[0].stat().st_size)
    if seen in _REPORTED:  # a BagReader opens the bag more than once: one warning
        return bag
    _REPORTED.add(seen)
    if bag.complete:  # its footer read: not the cut of an interrupted recording
        text = " ".join(str(error).split())  # rosbags' parse errors span lines
        why = f"{type(error).__name__}: {text[:200]}{'...' if len(text) > 200 else ''}" if error else "no reason given"
        log.warning("%s is complete but rosbags cannot open it (%s): reading its %d messages with the stream "
                    "reader instead", files[0], why, bag.message_count)
    else:
        log.warning("%s is truncated (an interrupted recording?): reading the %d messages up to %s", files[0],
                    bag.message_count, bag.stopped)
    return bag
