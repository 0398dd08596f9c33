"""What a pairing skip's detail says: the other message's stamp, labelled as a stamp, and the gap to it as a
duration with its direction (and the tolerance it exceeded). The node logged "no depth within pair_tolerance:
nearest depth 40.866666667 s", which read as a distance of 40.87 s when it was the depth's stamp."""

from __future__ import annotations

import re

import pytest

from ocular_skill.messages.pairing import (
    SKIP_COLOR_BACKWARDS,
    SKIP_COLOR_UNPAIRED,
    SKIP_DEPTH_UNPAIRED,
    SKIP_STAMPS_JUMPED,
    StampPairer,
    fmt_gap,
)

MS = 1_000_000
S = 1_000_000_000


def pairer(jump_back_ns: int | None = None) -> tuple[StampPairer[int], list[tuple[str, str, int, str]]]:
    skips: list[tuple[str, str, int, str]] = []
    return StampPairer(10 * MS, lambda reason, stream, stamp, detail: skips.append((reason, stream, stamp, detail)),
                       max_pending=60, jump_back_ns=jump_back_ns), skips


def details(skips: list[tuple[str, str, int, str]], reason: str) -> list[str]:
    return [d for r, _, _, d in skips if r == reason]


def test_unpaired_colour_and_depth_say_the_gap_to_the_nearest_stamp_and_the_tolerance():
    p, skips = pairer()
    p.add("colour", 40_853_333_333, 0)
    p.add("depth", 40_866_666_667, 0)  # 13.3 ms later: beyond the 10 ms tolerance
    assert details(skips, SKIP_COLOR_UNPAIRED) == [
        "nearest depth stamped 40.866666667 s, 13.3 ms later (pair_tolerance 10.0 ms)"]
    p.add("colour", 40_900_000_000, 0)
    p.add("colour", 40_950_000_000, 0)
    assert details(skips, SKIP_DEPTH_UNPAIRED) == [
        "nearest colour stamped 40.900000000 s, 33.3 ms later (pair_tolerance 10.0 ms)"]


def test_backwards_and_jumped_stamps_say_how_far_back():
    p, skips = pairer(jump_back_ns=S)
    for s in (100 * S, 100 * S + 33 * MS):
        p.add("colour", s, 0)
    p.add("colour", 100 * S, 0)  # 33 ms back: late
    p.add("colour", 100 * S + 33 * MS, 0)  # the same again: repeated
    assert details(skips, SKIP_COLOR_BACKWARDS) == [
        "33.0 ms before the previous one, stamped 100.033000000 s",
        "the previous one was stamped the same, 100.033000000 s"]
    p.add("colour", 10 * S, 0)  # 90 s back: a new time base
    (jumped,) = details(skips, SKIP_STAMPS_JUMPED)
    assert jumped == "stamped 10.000000000 s, 90.033 s before the previous one, stamped 100.033000000 s"


def test_gaps_read_as_durations():
    assert (fmt_gap(13_333_333), fmt_gap(999_949_999), fmt_gap(1_500_000_000)) == ("13.3 ms", "999.9 ms", "1.500 s")
    assert fmt_gap(3600 * S) == "3600.000 s" and fmt_gap(-2 * MS) == "2.0 ms"


def test_a_frame_before_the_first_camera_info_says_how_long_before():
    pytest.importorskip("sensor_msgs")
    import numpy as np

    from ocular_skill.messages import camera_info_message, color_message, depth_message, python_message_class
    from ocular_skill.messages.pairing import SKIP_NO_CAMERA_INFO, FrameSync
    from ocular_skill.types import CameraIntrinsics

    f = python_message_class
    skips: list[tuple[str, str, int, str]] = []
    sync = FrameSync(on_skip=lambda reason, stream, stamp, detail: skips.append((reason, stream, stamp, detail)))
    sync.add_camera_info(camera_info_message(f, CameraIntrinsics(5.0, 5.0, 3.5, 2.5, 8, 6), 10 * S + 500 * MS, "cam"))
    sync.add_image("depth", depth_message(f, np.ones((6, 8), np.float32), 10 * S, "cam"))
    sync.add_image("colour", color_message(f, np.zeros((6, 8, 3), np.uint8), 10 * S, "cam"))
    sync.flush()
    assert details(skips, SKIP_NO_CAMERA_INFO) == ["first CameraInfo stamped 10.500000000 s, 500.0 ms after the frame"]


def test_no_detail_prints_a_bare_stamp_where_a_distance_could_be_read():
    """Every stamp pairing.py's skip details print follows "stamped" (the rest are gaps, :func:`fmt_gap`)."""
    from pathlib import Path

    import ocular_skill.messages.pairing as pairing

    source = Path(pairing.__file__).read_text()
    found = list(re.finditer(r"\{fmt_ns\(", source))
    assert len(found) >= 7
    for m in found:
        assert re.search(r"stamped (the same, )?$", source[max(0, m.start() - 30):m.start()]), \
            source[max(0, m.start() - 60):m.end() + 30]
