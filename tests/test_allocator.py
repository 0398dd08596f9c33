"""The malloc tuning of ocular_skill.allocator, in fresh processes (it acts once per process)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

CODE = "from ocular_skill import allocator; print(allocator.tune(), allocator.tune())"


def run(code: str, **env: str) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in ("OCULAR_MALLOC_TUNING", "MALLOC_MMAP_THRESHOLD_",
                                                                "MALLOC_TRIM_THRESHOLD_")}
    out = subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True,
                         check=True, timeout=120)
    return out.stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_tune_sets_the_thresholds_once_per_process():
    assert run(CODE) == "tuned tuned"


def test_the_user_and_the_environment_win():
    assert run(CODE, OCULAR_MALLOC_TUNING="0") == "off off"
    assert run(CODE, MALLOC_TRIM_THRESHOLD_="1000000") == "environment environment"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_building_a_behaviour_tunes_the_process():
    code = ("from ocular_skill import allocator; from ocular_skill.behaviours.gesture import Gesture; "
            "before = allocator._state; Gesture(); print(before, allocator._state)")
    assert run(code) == "None tuned"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="malloc_trim is glibc's")
def test_release_hands_freed_heap_pages_back():
    # 100 MB of 64 KB blocks (heap, below the mmap threshold) of which every 20th stays: the free ones sit between
    # live blocks, so only malloc_trim returns them; resident anonymous memory must drop by most of the freed 95 MB
    code = ("import re\n"
            "from ocular_skill import allocator\n"
            "def anon(): return int(re.search(r'RssAnon:\\s+(\\d+)', open('/proc/self/status').read()).group(1))\n"
            "blocks = [bytearray(b'x' * 65536) for _ in range(1600)]\n"
            "kept = blocks[::20]; del blocks\n"
            "before = anon(); ok = allocator.release(); after = anon()\n"
            "print(ok, (before - after) // 1024)")
    ok, freed_mb = run(code).split()
    assert ok == "True" and int(freed_mb) >= 60
