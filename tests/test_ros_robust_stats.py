"""The node's diagnostics bookkeeping stays bounded under a flood of messages that each fail differently (issue 8,
flooding topics): drop reasons and throttled warnings keep a fixed number of keys, totals stay exact."""

from __future__ import annotations

from ocular_skill.ros.stats import (
    MAX_REASONS,
    MAX_THROTTLE_KEYS,
    OTHER_REASONS,
    THROTTLE_OVERFLOW,
    Throttle,
    TopicStats,
)


def test_drop_reasons_are_bounded_and_counted_exactly():
    st = TopicStats("/body_tracking_data", stall_timeout=1.0)
    for i in range(10_000):  # e.g. markers whose malformed confidence text differs in every message
        st.drop(f"marker {i} has malformed confidence text 'confidence=x{i}'")
    st.drop("marker 0 has malformed confidence text 'confidence=x0'")  # a kept reason still counts as itself
    assert len(st.dropped) == MAX_REASONS + 1 and st.dropped[OTHER_REASONS] == 10_000 - MAX_REASONS
    assert st.dropped["marker 0 has malformed confidence text 'confidence=x0'"] == 2
    assert sum(st.dropped.values()) == 10_001


def test_throttle_remembers_a_bounded_number_of_keys():
    th = Throttle(period=5.0)
    passed = sum(th.ready(("/t", f"reason {i}"), now=100.0 + i * 1e-3) for i in range(5000))  # 5 s of 1 kHz
    assert passed == MAX_THROTTLE_KEYS and len(th._last) <= MAX_THROTTLE_KEYS
    assert th.suppressed[THROTTLE_OVERFLOW] == 5000 - MAX_THROTTLE_KEYS
    assert len(th.suppressed) == 1
    # a period later the quiet keys are forgotten: new warnings pass again, the memory stays bounded
    assert th.ready(("/t", "later"), now=200.0) and len(th._last) == 1
    assert th.ready(("/t", "reason 0"), now=200.0) and not th.ready(("/t", "reason 0"), now=201.0)
    assert th.suppressed[("/t", "reason 0")] == 1
