"""A short soak (issue 8): the whole skill learning and recognising in turn for 1,500 ticks (50 s of 30 Hz input,
7 learning cycles that replace stored objects, recognition of three objects), resident memory sampled every 25
ticks. After the warm-up it must stay flat: a robust (Theil-Sen) slope under 1.5 MB per 1000 ticks and under 6 MB
between the first and the last quarter. The long soak (100,000 ticks) is ``benchmarks/soak.py``."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SOAK = Path(__file__).resolve().parent.parent / "benchmarks" / "soak.py"
TICKS, SAMPLE, WARMUP = 1500, 25, 0.3
MAX_SLOPE = 1.5 * 2**20 / 1000  # bytes per tick
MAX_GROWTH = 6 * 2**20  # bytes


def _soak_module():
    spec = importlib.util.spec_from_file_location("ocular_soak", SOAK)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def flat(result, warmup: float = WARMUP) -> tuple[bool, str]:
    slope, growth = result.slope_bytes_per_tick(warmup), result.quarter_growth(warmup)
    why = f"slope {slope * 1000 / 2**20:+.2f} MB/1000 ticks, quarter growth {growth / 2**20:+.1f} MB"
    return slope < MAX_SLOPE and growth < MAX_GROWTH, why


@pytest.fixture(scope="module")
def soak():
    return _soak_module().run_soak(TICKS, sample=SAMPLE)


def test_memory_stays_flat_while_learning_and_recognising(soak):
    ok, why = flat(soak)
    assert ok, why
    assert soak.events.get("learn_finished", 0) >= 5, soak.events  # it did learn, again and again...
    assert soak.events.get("answer", 0) >= 10, soak.events  # ...and answered
    assert soak.objects == 3 and "learn_aborted" not in soak.events


def test_the_measure_sees_a_leak_of_a_frame_a_second(soak):
    """The same samples with a leak of one 640x480 colour image per 30 ticks added: the criterion must fail."""
    import dataclasses

    leak = 640 * 480 * 3 / 30  # bytes per tick
    leaky = dataclasses.replace(soak, samples=[(i, r + int(i * leak)) for i, r in soak.samples])
    ok, why = flat(leaky)
    assert not ok, why
