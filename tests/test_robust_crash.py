"""SIGKILL at random moments while the skill learns into a store (issue 8): whatever moment the process dies, the
store afterwards loads every file (nothing skipped), every object is whole (all its views), and every commit that
had returned before the kill is there (nothing lost). ~40 trials, bounded to well under a minute."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ocular_skill.store import ObjectStore

CHILD = Path(__file__).with_name("robust_crash_child.py")
TRIALS = 30
VIEWS = 2  # as robust_crash_child.VIEWS


def _acks(path: Path) -> list[list[str]]:
    return [line.split() for line in path.read_text().splitlines()] if path.exists() else []


def _wait_for(path: Path, word: str, timeout: float) -> None:
    """Until the child's ack file has a line starting with ``word`` (``ready``, ``committed``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(a[:1] == [word] for a in _acks(path)):
            return
        time.sleep(0.01)
    raise AssertionError(f"the child never acknowledged {word!r}: "
                         f"{path.read_text() if path.exists() else 'no ack file'}")


@pytest.fixture(scope="module")
def zygote():
    proc = subprocess.Popen([sys.executable, str(CHILD)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, bufsize=1)
    yield proc
    proc.stdin.close()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()


def test_sigkill_at_random_moments_loses_nothing(zygote, tmp_path):
    store_dir = tmp_path / "objects"
    rng = np.random.default_rng(8)
    committed: dict[str, float] = {}  # name -> first view stamp of the latest commit acknowledged before a kill
    total_commits = learned = 0
    t0 = time.monotonic()
    for trial in range(TRIALS):
        kind = "store" if trial % 2 else "learn"
        ack = tmp_path / f"ack_{trial}.txt"
        zygote.stdin.write(f"{kind} {trial + 1} {store_dir} {ack}\n")
        zygote.stdin.flush()
        pid = int(zygote.stdout.readline().split()[1])
        _wait_for(ack, "ready", timeout=60)
        if trial % 4 < 2:  # half the trials of each kind are killed after their first commit: on a loaded machine a
            _wait_for(ack, "committed", timeout=60)  # child is slow, and kills all before it would test nothing
        time.sleep(float(rng.uniform(0.0, 0.4 if kind == "store" else 1.8)))
        os.kill(pid, signal.SIGKILL)
        status = int(zygote.stdout.readline().split()[1])
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, (
            f"trial {trial} ({kind}) ended by itself with status {status}: {zygote.stderr.readline()}")
        for words in _acks(ack):
            if words[0] == "committed":
                committed[words[1]] = float(words[2])
                total_commits += 1
                learned += kind == "learn"
        # the store as the next process finds it
        store = ObjectStore(store_dir)
        skipped = store.load_all()
        assert skipped == [], f"trial {trial} ({kind}): {skipped}"
        for name, model in store.items():
            assert model.n_views == VIEWS, f"trial {trial}: {name} has {model.n_views} views"
            assert len({v.stamp for v in model.views}) == VIEWS
        for name, stamp in committed.items():
            assert name in store, f"trial {trial}: committed {name} is gone"
            assert store.get(name).views[0].stamp >= stamp, f"trial {trial}: {name} went back to an older version"
    assert total_commits >= TRIALS and learned >= 3, "the kills came too early to test anything"
    leftovers = [p.name for p in store_dir.iterdir() if p.name.startswith(".")]
    print(f"{TRIALS} kills in {time.monotonic() - t0:.1f} s, {total_commits} commits acknowledged before them "
          f"({learned} by learning cycles), "
          f"{len(leftovers)} temp files left by kills mid-write (ignored, removed once stale)")
