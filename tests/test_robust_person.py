"""Which person of a skeleton stream is tracked (issue 8, a second person on the skeleton topic):
:class:`~ocular_skill.messages.skeletons.PersonTracker` and FrameSync's use of it."""

from __future__ import annotations

import numpy as np

from ocular_skill.messages.skeletons import PERSON_LOST_AFTER_NS, PersonTracker
from ocular_skill.types import Skeleton

MS = 1_000_000


def body(x: float, z: float, user_id: int, stamp_ns: int = 0) -> Skeleton:
    """A person whose torso is at (x, 0.1, z)."""
    torso = np.array([x, 0.1, z])
    return Skeleton(joints={"torso": torso, "head": torso + (0.0, -0.5, 0.0), "right_hand": torso + (0.0, 0.0, -0.3)},
                    stamp=stamp_ns / 1e9, user_id=user_id)


def test_the_person_tracked_first_stays_when_a_nearer_one_arrives():
    tracker = PersonTracker("closest")
    first, _ = tracker.choose([body(0.0, 2.0, 1)], 0)
    assert first is not None and first.user_id == 1
    for k in range(1, 30):  # a bystander 0.5 m nearer, beside them, in the same arrays
        chosen, skip = tracker.choose([body(0.9, 1.5, 2), body(0.01 * k, 2.0, 1)], k * 33 * MS)
        assert not skip and chosen is not None and chosen.user_id == 1


def test_the_tracked_person_is_followed_by_position_when_the_tracker_renumbers_them():
    tracker = PersonTracker("closest")
    tracker.choose([body(0.0, 2.0, 1), body(1.0, 2.5, 2)], 0)
    chosen, _ = tracker.choose([body(1.0, 2.5, 2), body(0.05, 2.0, 7)], 33 * MS)  # re-found as body 7
    assert chosen is not None and chosen.user_id == 7


def test_a_person_unseen_for_a_second_is_forgotten():
    tracker = PersonTracker("closest")
    tracker.choose([body(0.0, 2.5, 1)], 0)
    chosen, _ = tracker.choose([body(1.0, 1.5, 2), body(3.0, 2.5, 1)], PERSON_LOST_AFTER_NS + 1)
    assert chosen is not None and chosen.user_id == 2  # chosen afresh: the nearest


def test_with_two_trackers_a_lone_other_body_is_skipped_not_taken():
    tracker = PersonTracker("closest")
    tracker.several_sources = True
    tracker.choose([body(0.0, 2.0, 1)], 0)
    for k in range(1, 20):  # the second tracker calls its body 1 too
        theirs, skip = tracker.choose([body(0.9, 1.6, 1)], k * 33 * MS + 5 * MS)
        assert theirs is None and skip
        ours, skip = tracker.choose([body(0.0, 2.0, 1)], (k + 1) * 33 * MS)
        assert ours is not None and not skip and ours.joints["torso"][0] == 0.0


def test_one_tracker_a_lone_body_is_the_person_even_after_a_jump():
    """A recording from one tracker: a lone body is taken (a re-initialised skeleton is still the person)."""
    tracker = PersonTracker("closest")
    tracker.choose([body(0.0, 2.0, 1)], 0)
    chosen, skip = tracker.choose([body(0.9, 1.6, 2)], 33 * MS)
    assert chosen is not None and chosen.user_id == 2 and not skip
    nobody, skip = tracker.choose([], 66 * MS)
    assert nobody is None and not skip


def test_one_array_stamped_an_hour_ahead_does_not_make_every_later_one_a_person_lost():
    """max() kept the tracker's stamp an hour ahead: each later array looked like the person unseen for an hour,
    so the nearest body (a bystander) was taken on every one. The next array on time takes its stamp back."""
    tracker = PersonTracker("closest")
    for k in range(60):
        if k == 20:
            tracker.choose([body(0.0, 2.0, 1)], k * 33 * MS + 3600 * 1_000_000_000)
        people = [body(0.0, 2.0, 1)] + ([body(0.9, 1.5, 2)] if k >= 30 else [])
        chosen, skip = tracker.choose(people, k * 33 * MS)
        assert not skip and chosen is not None and chosen.user_id == 1, k


def test_an_array_late_within_the_lost_time_keeps_the_newest_stamp():
    """An array 0.9 s late (out of order, within PERSON_LOST_AFTER_NS) does not move the tracker's stamp back: the
    next array is 33 ms after the newest, so a lone body 0.6 m away is out of reach (another tracker's)."""
    tracker = PersonTracker("closest")
    tracker.several_sources = True
    tracker.choose([body(0.0, 2.0, 1)], 1000 * MS)
    late, _ = tracker.choose([body(0.0, 2.0, 1)], 100 * MS)
    assert late is not None and late.user_id == 1
    other, skip = tracker.choose([body(0.6, 2.0, 1)], 1033 * MS)
    assert other is None and skip


def test_a_person_unseen_for_longer_than_the_lost_time_is_chosen_afresh_after_a_glitch_too():
    tracker = PersonTracker("closest")
    tracker.choose([body(0.0, 2.5, 1)], 0)
    tracker.choose([body(0.0, 2.5, 1)], 3600 * 1_000_000_000)  # one array stamped an hour ahead
    tracker.choose([body(0.0, 2.5, 1)], 33 * MS)
    assert tracker.choose([], 500 * MS) == (None, False)  # then nobody in view for 1.5 s
    chosen, _ = tracker.choose([body(1.0, 1.5, 2), body(0.0, 2.5, 1)], 33 * MS + PERSON_LOST_AFTER_NS + 1)
    assert chosen is not None and chosen.user_id == 2  # chosen afresh: the nearest
