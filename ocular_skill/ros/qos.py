"""The input subscriptions' QoS: a profile by reliability name (``ros.*_qos``) and whether a topic's publishers are
all latched (moved from :mod:`ocular_skill.ros.source`)."""

from __future__ import annotations

from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

RELIABILITY = {
    "reliable": ReliabilityPolicy.RELIABLE,
    "best_effort": ReliabilityPolicy.BEST_EFFORT,
    "best_available": ReliabilityPolicy.BEST_AVAILABLE,
}


def qos_profile(reliability: str, depth: int,
                durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """A keep-last subscription profile with the named reliability (volatile unless told otherwise)."""
    try:
        policy = RELIABILITY[reliability]
    except KeyError:
        raise ValueError(f"QoS reliability must be one of {', '.join(RELIABILITY)}, got {reliability!r}") from None
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=policy, durability=durability)


def latched_only(publishers: list[Any]) -> bool:
    """Whether every publisher of a topic (``get_publishers_info_by_topic``) is transient-local (latched), and there
    is one: only then may a subscription be transient-local too (a volatile publisher never matches one)."""
    return bool(publishers) and all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
