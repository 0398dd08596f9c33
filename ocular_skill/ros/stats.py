"""What the node reports in ``/diagnostics``: tick timing, per-topic reception, drops and throttled warnings.

Pure Python (no rclpy): the ROS layer feeds it times in seconds and turns :meth:`TickStats.report` and
:meth:`TopicStats.report` into ``diagnostic_msgs``. Tick durations are wall time (what the CPU spent); topic
ages and stalls are on the node's clock, so a paused ``/clock`` replay reports no stall. Each message's offset
(the node's clock at arrival minus its header stamp) tells a time-base mismatch from latency
(:mod:`~ocular_skill.messages.time_base`).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from ocular_skill.clock import CLOCK_OFFSET
from ocular_skill.messages.pairing import STAMP_JUMP_BACK

TICKS_KEPT = 300
"""Tick durations kept for the percentile (10 s at 30 Hz)."""
INTERVALS_KEPT = 200
"""Stamp intervals kept per topic to estimate the publisher's period."""
MAX_REASONS = 20
"""Distinct drop reasons kept per topic; further new ones count as :data:`OTHER_REASONS` (a flood of messages,
each with its own error text, must not grow the node's memory or its diagnostics)."""
OTHER_REASONS = "other reasons"
MAX_THROTTLE_KEYS = 256
"""Keys a :class:`Throttle` remembers; beyond them those quiet for a period are forgotten, and while all are recent
new keys are suppressed (counted under :data:`THROTTLE_OVERFLOW`)."""
THROTTLE_OVERFLOW = "too many distinct warnings"
CLOCK_OFFSET_SUSTAINED = 1.0
"""Seconds of node time over which every message of a topic must be more than
:data:`~ocular_skill.clock.CLOCK_OFFSET` off the node's clock to count as another time base: a backlog
an executor delivers at once after a stall, one frame stamped far ahead or an on-change CameraInfo sent long ago
are not."""
CLOCKLESS_MESSAGES = 30
"""Messages far off a node clock that reads 0 (``use_sim_time`` and no ``/clock``: node time does not advance, so
:data:`CLOCK_OFFSET_SUSTAINED` can never pass) that count as another time base too (1 s at 30 Hz)."""


class Throttle:
    """At most one message per key every ``period`` seconds (keys like ``(topic, reason)``)."""

    def __init__(self, period: float) -> None:
        self.period = float(period)
        self._last: dict[object, float] = {}
        self.suppressed: Counter[object] = Counter()

    def ready(self, key: object, now: float) -> bool:
        """True (and remember ``now``) when ``key`` was not let through in the last ``period`` seconds."""
        last = self._last.get(key)
        if last is not None and now - last < self.period and now >= last:
            self.suppressed[key] += 1
            return False
        if last is None and len(self._last) >= MAX_THROTTLE_KEYS:
            self._forget_quiet(now)
            if len(self._last) >= MAX_THROTTLE_KEYS:
                self.suppressed[THROTTLE_OVERFLOW] += 1
                return False
        self._last[key] = now
        return True

    def _forget_quiet(self, now: float) -> None:
        """Drop the keys not let through in the last period (they would pass again anyway)."""
        self._last = {k: t for k, t in self._last.items() if 0.0 <= now - t < self.period}
        for k in [k for k in self.suppressed if k not in self._last and k != THROTTLE_OVERFLOW]:
            del self.suppressed[k]


@dataclass(frozen=True)
class TickReport:
    """Tick timing: the rate over the last ``window`` seconds, durations over the last :data:`TICKS_KEPT` ticks."""

    rate_hz: float
    target_hz: float
    ticks: int
    mean_ms: float
    p95_ms: float
    max_ms: float
    overruns: int
    overruns_recent: int


class TickStats:
    """Durations of the timer's ticks and how many overran the period (they are counted, never queued)."""

    def __init__(self, target_hz: float, window: float = 1.0) -> None:
        self.target_hz = float(target_hz)
        self.period = 1.0 / self.target_hz
        self.window = float(window)
        self.recent: deque[tuple[float, float]] = deque(maxlen=TICKS_KEPT)  # (start, duration)
        self.ticks = 0
        self.overruns = 0
        self.since: float | None = None

    def record(self, start: float, duration: float) -> bool:
        """One tick that started at wall time ``start`` and took ``duration`` s; True when it overran."""
        if self.since is None:
            self.since = start
        self.ticks += 1
        self.recent.append((start, duration))
        overran = duration > self.period
        if overran:
            self.overruns += 1
        return overran

    def report(self, now: float) -> TickReport:
        """Rate and overruns over the last ``window`` s before ``now`` (shorter right after the start)."""
        recent = list(self.recent)  # a snapshot (atomic under the GIL): a host's tick may append meanwhile
        span = min(self.window, now - self.since) if self.since is not None else 0.0
        last = [d for s, d in recent if s >= now - span]
        rate = len(last) / span if span > 0 else 0.0
        d = np.asarray([dur for _, dur in recent], dtype=float) * 1e3
        return TickReport(
            rate_hz=rate, target_hz=self.target_hz, ticks=self.ticks,
            mean_ms=float(d.mean()) if d.size else 0.0,
            p95_ms=float(np.percentile(d, 95)) if d.size else 0.0,
            max_ms=float(d.max()) if d.size else 0.0,
            overruns=self.overruns, overruns_recent=sum(1 for x in last if x > self.period),
        )


@dataclass(frozen=True)
class TopicReport:
    """One input topic: messages received, expected from their stamps, drops by reason, age and stall."""

    topic: str
    received: int
    expected: int | None
    dropped: dict[str, int]
    age: float | None
    stalled: bool
    superseded: int = 0
    """Messages received but never decoded: a newer one came before the tree needed one (not an error)."""
    clock_offset: float | None = None
    """The node's clock minus the header stamp of the last message, when every message for
    :data:`CLOCK_OFFSET_SUSTAINED` s was that far off (another time base), else None."""
    clock_zero: bool = False
    """The node's clock read 0 when the last message came (``use_sim_time`` and no ``/clock`` yet)."""


class TopicStats:
    """Reception of one input topic.

    ``expected`` is estimated from the header stamps: the span they covered divided by the publisher's period,
    taken as the 10th percentile of recent stamp intervals (robust to lost messages, which only lengthen
    intervals). ``received`` against ``expected`` shows what a lossy transport drops. A step forward longer than
    :data:`~ocular_skill.messages.pairing.STAMP_JUMP_BACK` adds only that much to the span (a paused publisher, or
    one frame stamped far ahead, is not transport loss), and a step back longer than it starts a new time base
    (a restarted driver, a looped bag) whose span adds to the old one's.

    ``clock_offset()`` is the offset (node time at arrival minus stamp) of the last message when every stamped
    message received over the last :data:`CLOCK_OFFSET_SUSTAINED` s of node time was more than
    :data:`~ocular_skill.clock.CLOCK_OFFSET` off, ahead or behind: stamps on another time base than the
    node's clock (a bag played without ``--clock``, a camera whose clock is not synced). One message on time ends
    it. A node clock at 0 (``use_sim_time`` without ``/clock``) does not advance: there :data:`CLOCKLESS_MESSAGES`
    messages far off count instead. Per message on time this costs a subtraction and two comparisons (topics arrive
    at 30 Hz and more).

    Node time goes back under ``use_sim_time`` (a bag looped with ``--loop --clock``, a simulator reset): a receipt
    time later than the ``now`` of a later call counts as that ``now`` from then on (:meth:`_not_after`), so a
    topic that stops right at the jump is stalled ``stall_timeout`` after it (not once the clock climbs back past
    its last message), no age is negative, and a run of messages far off restarts at the jump.
    """

    def __init__(self, topic: str, stall_timeout: float) -> None:
        self.topic = topic
        self.stall_timeout = float(stall_timeout)
        self.received = 0
        self.superseded = 0
        self.dropped: Counter[str] = Counter()
        self.first_stamp: float | None = None
        self.last_stamp: float | None = None
        self.span = 0.0  # seconds the stamps covered (see the class doc)
        self.bases = 0  # time bases seen (each one's first message is expected too)
        self.last_receipt: float | None = None
        self.intervals: deque[float] = deque(maxlen=INTERVALS_KEPT)
        self.offset = 0.0  # node time minus stamp of the last stamped message
        self.offset_at: float | None = None  # node time at which the last stamped message arrived
        self.offset_since: float | None = None  # arrival of the first of the run of messages far off, None: on time
        self.clockless = 0  # messages of that run that came at node time 0

    def receive(self, stamp: float | None, now: float) -> None:
        """A message with header stamp ``stamp`` (None without a header) arrived at node time ``now``."""
        self.received += 1
        self.last_receipt = now
        if stamp is None or not math.isfinite(stamp):
            return
        offset = self.offset = now - stamp
        self.offset_at = now
        if offset > CLOCK_OFFSET or offset < -CLOCK_OFFSET:
            if self.offset_since is None or self.offset_since > now:  # a run begins (or node time went back)
                self.offset_since = now
                self.clockless = 0
            if now == 0.0:
                self.clockless += 1
        else:
            self.offset_since = None
        if self.first_stamp is None:
            self.first_stamp = stamp
        if self.last_stamp is None or self.last_stamp - stamp > STAMP_JUMP_BACK:  # the first, or a new time base
            self.last_stamp = stamp
            self.bases += 1
        elif stamp > self.last_stamp:
            self.intervals.append(stamp - self.last_stamp)
            self.span += min(stamp - self.last_stamp, STAMP_JUMP_BACK)
            self.last_stamp = stamp

    def supersede(self) -> None:
        """A received message given up for a newer one before it was used (counted, not a drop)."""
        self.superseded += 1

    def drop(self, reason: str) -> None:
        if reason not in self.dropped and len(self.dropped) >= MAX_REASONS:
            reason = OTHER_REASONS
        self.dropped[reason] += 1

    def _not_after(self, now: float) -> float | None:
        """The last receipt time, taken as ``now`` from now on when it is later (node time went back: see the
        class doc)."""
        last = self.last_receipt
        if last is not None and last > now:
            last = self.last_receipt = now
        return last

    def age(self, now: float) -> float | None:
        """Seconds since the last message (None before the first; never negative)."""
        last = self._not_after(now)
        return None if last is None else now - last

    def stalled(self, now: float, since: float) -> bool:
        """No message for ``stall_timeout`` s: since the last one, or since ``since`` (when the node started
        listening; the caller's, taken as given) if none came yet."""
        last = self._not_after(now)
        ref = last if last is not None else since
        return now - ref > self.stall_timeout

    def clock_offset(self) -> float | None:
        """The last stamped message's offset from the node's clock when every stamped message was far off for
        :data:`CLOCK_OFFSET_SUSTAINED` s (see the class doc), else None. The span ends at the last *stamped*
        message: header-less ones (empty MarkerArrays) after one late message do not make it a second."""
        since, last = self.offset_since, self.offset_at
        if since is None or last is None:
            return None
        if last - since >= CLOCK_OFFSET_SUSTAINED or (last == 0.0 and self.clockless >= CLOCKLESS_MESSAGES):
            return self.offset
        return None

    def expected(self) -> int | None:
        if self.last_stamp is None or len(self.intervals) < 5:
            return None
        period = float(np.percentile(np.asarray(self.intervals), 10))
        if period <= 0:
            return None
        return round(self.span / period) + self.bases

    def report(self, now: float, since: float) -> TopicReport:
        return TopicReport(self.topic, self.received, self.expected(), dict(self.dropped), self.age(now),
                           self.stalled(now, since), self.superseded, self.clock_offset(), self.last_receipt == 0.0)
