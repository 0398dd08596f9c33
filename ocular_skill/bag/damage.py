"""Reading past the damaged parts of a bag (a bad sector, a partial copy, a chunk overwritten).

rosbags reads a bag as one stream: the first record it cannot read ends it with an exception, so one damaged
MCAP chunk or sqlite page would lose the whole bag (and the reader's first pass reads the whole bag before any
image). :func:`readable_messages` reads instead:

- an indexed MCAP bag (its summary is whole: the bag opened) chunk by chunk from the summary's chunk index, as
  rosbags does, leaving out each chunk that cannot be read or decodes to fewer messages than the index counts
  (a chunk is all or nothing: its messages are decompressed together);
- anything else (sqlite3, an MCAP without a chunk index, a salvaged one) with rosbags' reader, stopping at the
  damage: a sqlite query cannot step over a malformed page.

A chunk read whole can still hold a damaged message: nothing checks an uncompressed chunk's bytes (``ros2 bag
record``'s fastwrite preset). :func:`decoded_messages` decodes the messages read and tells one that does not decode
as damage too, when others of its topic do (its first two, or its only one, not decoding is a wrong message type:
BagError).

Each part lost is told as a :class:`Damage` (file, where in it, the log-time range and the messages lost) to a
callback; the bag reader counts the messages among its skips and logs a warning.
"""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ocular_skill.bag.common import BagError
from ocular_skill.messages.stamps import fmt_ns

SKIP_DAMAGED = "message in a damaged part of the bag"
"""The skip reason (:attr:`BagReader.skipped`) of the messages lost to damage, counted one per message."""


@dataclass(frozen=True)
class Damage:
    """A part of a bag that could not be read: ``where`` in ``file``, the log times ``start_ns``..``end_ns`` it
    held (None: not known; ``end_ns`` None: to the end), the messages lost there by topic (of the topics being
    read), and the storage's error."""

    file: str
    where: str
    start_ns: int | None
    end_ns: int | None
    lost: tuple[tuple[str, int], ...]
    error: str

    @property
    def count(self) -> int:
        """Messages lost."""
        return sum(n for _, n in self.lost)

    @property
    def key(self) -> tuple[str, str, int | None, tuple[tuple[str, int], ...]]:
        """The same damage met again (by a second read of the same topics): one warning."""
        return self.file, self.where, self.start_ns, self.lost

    def describe(self) -> str:
        if self.start_ns is None:
            span = ""
        elif self.end_ns == self.start_ns:
            span = f" (log time {fmt_ns(self.start_ns)})"
        elif self.end_ns is None:
            span = f" (log time {fmt_ns(self.start_ns)} to the end)"
        else:
            span = f" (log time {fmt_ns(self.start_ns)} to {fmt_ns(self.end_ns)})"
        lost = ", ".join(f"{n} x {topic}" for topic, n in self.lost) or "no message of the topics read"
        return f"{self.file} is damaged: {self.where}{span} is unreadable ({self.error}); lost: {lost}"


def _error(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:160]}{'...' if len(text) > 160 else ''}" if text else type(exc).__name__


def _short(expected: Counter[str], got: Counter[str]) -> tuple[tuple[str, int], ...]:
    return tuple((topic, n - got[topic]) for topic, n in sorted(expected.items()) if got[topic] < n)


def readable_messages(
    reader: Any, conns: Sequence[Any], on_damage: Callable[[Damage], None], files: str
) -> Iterator[tuple[Any, int, bytes]]:
    """(connection, log time ns, raw) of ``conns`` in log order, like ``reader.messages``, going on past damage
    where the storage allows (see the module doc); ``files`` names the storage for damage found elsewhere. Fewer
    messages than the bag's index counts, without a read error, is told as damage too."""
    told: list[Damage] = []

    def tell(damage: Damage) -> None:
        told.append(damage)
        on_damage(damage)

    counts: Counter[str] = Counter()
    expected: Counter[str] = Counter()
    for c in conns:
        expected[c.topic] += c.msgcount
    chunked = _chunk_plan(reader, conns)
    last: int | None = None
    try:
        for conn, logtime, raw in _chunk_messages(chunked, tell) if chunked else reader.messages(connections=conns):
            counts[conn.topic] += 1
            last = logtime
            yield conn, logtime, raw
    except BagError:  # a damage told in strict mode
        raise
    except Exception as exc:  # rosbags raises many types (ReaderError, sqlite3/apsw, zstd, struct, ...)
        where = f"the rest of the file after log time {fmt_ns(last)}" if last is not None else "the whole file"
        tell(Damage(files, where, None, None, _short(expected, counts), _error(exc)))
        return
    short = _short(expected, counts)
    if short and not told:  # a damaged record read as another?
        text = ", ".join(f"{t}: {n} in the bag's index, {counts[t]} read" for t, n in expected.items() if counts[t] < n)
        tell(Damage(files, "somewhere", None, None, short, f"no read error; {text}"))


def decoded_messages(
    reader: Any, conns: Sequence[Any], on_damage: Callable[[Damage], None], files: str, bag: Any
) -> Iterator[tuple[Any, int, Any]]:
    """(connection, log time ns, message) of :func:`readable_messages`, decoded with ``reader.deserialize``. A
    message that does not decode is damage (told, left out) once another of its connection decoded, or when the
    next one does; its connection's first two, or its only one, not decoding is BagError naming ``bag``, the
    topic, the log time and the error (the bag's type does not fit its data: every message would fail)."""
    decoded: set[tuple[str, str]] = set()
    pending: dict[tuple[str, str], tuple[Any, int, Exception]] = {}

    def damaged(conn: Any, logtime: int, exc: Exception) -> None:
        on_damage(Damage(files, f"a {conn.msgtype} message", logtime, logtime, ((conn.topic, 1),), _error(exc)))

    def mismatch(conn: Any, logtime: int, exc: Exception) -> BagError:
        return BagError(f"{bag}: topic {conn.topic}: message at log time {fmt_ns(logtime)} is not a valid "
                        f"{conn.msgtype}: {exc}")

    for conn, logtime, raw in readable_messages(reader, conns, on_damage, files):
        key = (conn.topic, conn.msgtype)
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # rosbags raises several types for bad CDR (ValueError, struct.error, ...)
            if key in decoded:
                damaged(conn, logtime, exc)
            elif key in pending:
                raise mismatch(*pending[key]) from None
            else:
                pending[key] = (conn, logtime, exc)
            continue
        if key in pending:
            damaged(*pending.pop(key))
        decoded.add(key)
        yield conn, logtime, msg
    for first in pending.values():
        raise mismatch(*first)


Plan = list[tuple[Any, dict[int, Any]]]
"""The MCAP storage files of a bag in order, each with its channel id -> the connection asked for."""


def _chunk_plan(reader: Any, conns: Sequence[Any]) -> Plan | None:
    """How to read ``conns`` chunk by chunk: the bag's indexed MCAP files (rosbags' readers) in order, or None
    when the bag is not only such files (sqlite3, no chunk index, each message compressed, a salvaged bag)."""
    try:
        from rosbags.rosbag2.storage_mcap import McapReader
    except ImportError:  # another rosbags layout: no chunk-wise reading
        return None
    wanted = {(c.topic, c.msgtype): c for c in conns}
    plan: Plan = []
    for bag in getattr(reader, "readers", None) or [None]:
        storage = getattr(bag, "storage", None)
        if storage is None or getattr(getattr(storage, "metadata", None), "compression_mode", "") == "message":
            return None
        for part in getattr(storage, "storages", None) or [storage]:
            indexed = getattr(part, "chunks", None) and getattr(part, "bio", None) is not None
            if not isinstance(part, McapReader) or not indexed:
                return None  # not an MCAP file, no chunk index (or another rosbags layout): read as rosbags reads
            plan.append((part, {x.id: wanted[(x.topic, x.msgtype)] for x in part.connections
                                if (x.topic, x.msgtype) in wanted}))
    return plan or None


def _chunk_messages(plan: Plan, on_damage: Callable[[Damage], None]) -> Iterator[tuple[Any, int, bytes]]:
    """Every readable chunk's messages in log order, file by file (as rosbags reads a split bag: one file after
    the other)."""
    from rosbags.rosbag2.storage_mcap import msgsrc

    for part, channel_map in plan:
        sources = [_chunk(part, chunk, channel_map, msgsrc, on_damage) for chunk in part.chunks
                   if any(chunk.channel_count.get(i) for i in channel_map)]
        for msg in heapq.merge(*sources, key=lambda m: (m.timestamp, m.offset)):
            if msg.offset:  # not msgsrc's marker of a chunk's start time
                yield msg.connection, msg.timestamp, msg.data


def _chunk(part: Any, chunk: Any, channel_map: dict[int, Any], msgsrc: Any,
           on_damage: Callable[[Damage], None]) -> Iterator[Any]:
    """One chunk's messages (rosbags' ``msgsrc``: a marker at its start time first, the chunk read when the merge
    reaches it). A chunk that cannot be read, or holds fewer of the messages than its index entry counts (damaged
    compressed data can decode to garbage without an error), is told to ``on_damage``."""
    expected: Counter[str] = Counter()
    for i, conn in channel_map.items():
        expected[conn.topic] += chunk.channel_count.get(i, 0)
    got: Counter[str] = Counter()
    try:
        for msg in msgsrc(chunk, channel_map, chunk.message_start_time, chunk.message_end_time + 1, part.bio):
            if msg.offset:
                got[msg.connection.topic] += 1
            yield msg
    except Exception as exc:
        error = _error(exc)
    else:
        if not _short(expected, got):
            return
        error = f"{sum(got.values())} of its {sum(expected.values())} messages of these topics decode"
    where = f"the chunk at byte {chunk.chunk_start_offset} ({chunk.chunk_length} bytes)"
    on_damage(Damage(str(Path(part.path)), where, chunk.message_start_time, chunk.message_end_time,
                     _short(expected, got), error))
