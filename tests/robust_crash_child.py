"""The process the SIGKILL crash test kills: a zygote that imports the skill once, then forks one child per trial.

Protocol (one line each way per trial): the test writes ``KIND TRIAL STORE_DIR ACK_FILE`` on stdin; the zygote
forks a child, answers ``pid PID``, and once the child is gone ``exit STATUS`` (the raw ``waitpid`` status). The
child appends to ACK_FILE, with one unbuffered write per line: ``ready`` when it starts working, then ``committed
NAME FIRST_STAMP`` after each commit that returned (so the object is on disk). KIND:

- ``learn``: the whole skill (create_subtree) learning from synthetic frames: the arm stretched and brought back
  again and again, the objects named ``obj_0`` .. ``obj_3`` in turn through ``pending_label`` (so commits replace
  existing files, the riskier write), two views 0.1 s apart, on a clock that starts at TRIAL x 1000 s.
- ``store``: the store alone, committing, extending and deleting views of larger objects as fast as it can (to
  be killed inside a write far more often).

Forking from a zygote makes a trial cost a fork, not a Python start with OpenCV and Open3D imports.
"""

from __future__ import annotations

import os
import sys
import traceback
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Access

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import ocular_skill.perception.pipeline  # noqa: F401 (OpenCV and Open3D, imported once, before any fork)
from ocular_skill import create_subtree
from ocular_skill.clock import ManualClock
from ocular_skill.config import LearningConfig, OcularConfig
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import ViewDescriptors
from tests.robust_scene import person, scene

NAMES = ("obj_0", "obj_1", "obj_2", "obj_3")
VIEWS = 2


def _ack(fd: int, line: str) -> None:
    os.write(fd, (line + "\n").encode())


def learn(trial: int, store_dir: str, ack: int) -> None:
    config = OcularConfig(learning=LearningConfig(views=VIEWS, view_interval=0.1, timeout=5.0))
    clock, source = ManualClock(trial * 1000.0), LatestFrameSource()
    root = create_subtree(config=config, store=ObjectStore(store_dir), clock=clock, source=source)
    py_trees.trees.setup(root)
    labeller = py_trees.blackboard.Client(name="labeller", namespace="/ocular")
    labeller.register_key("pending_label", access=Access.WRITE)
    hand = person(0.7, 0.0).joints["right_hand"]
    seen = 0
    _ack(ack, "ready")
    for i in range(10**6):
        t = trial * 1000.0 + i / 30.0
        clock.set(t)
        phase = i % 24  # 16 ticks stretched (learn: debounce, two views, commit), 8 ticks back (recognise)
        if phase == 16:
            labeller.set("pending_label", NAMES[(i // 24 + trial) % len(NAMES)])
        reach = 0.7 if phase < 16 else 0.25
        source.set(scene(hand if reach == 0.7 else person(reach, t).joints["right_hand"], t, seed=i // 24 % 4,
                         noise=i + 1), person(reach, t))
        root.tick_once()
        events = root.ocular_context.events
        for _, kind, data in list(events)[seen:]:
            if kind == "learn_finished":
                model = root.ocular_context.store.get(data["name"])
                _ack(ack, f"committed {data['name']} {model.views[0].stamp!r}")
        seen = len(events)


def _view(rng: np.random.Generator, stamp: float) -> ViewDescriptors:
    colour = rng.random(128).astype(np.float32)
    return ViewDescriptors(orb=rng.integers(0, 256, (250, 32), dtype=np.uint8), colour=colour / colour.sum(),
                           shape=rng.random((150, 33)).astype(np.float32), shape_kind="fpfh", n_points=900,
                           stamp=stamp)


def store_loop(trial: int, store_dir: str, ack: int) -> None:
    store = ObjectStore(store_dir)
    store.load_all()
    rng = np.random.default_rng(trial)
    _ack(ack, "ready")
    for i in range(10**6):
        name, stamp = NAMES[(i + trial) % len(NAMES)], trial * 1000.0 + i
        store.commit(ObjectModel(name, views=[_view(rng, stamp + k / 10) for k in range(VIEWS)]))
        _ack(ack, f"committed {name} {stamp!r} store")


def main() -> None:
    for line in sys.stdin:
        kind, trial, store_dir, ack_path = line.split()
        pid = os.fork()
        if pid == 0:  # the child: work until killed
            ack = os.open(ack_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            try:
                (learn if kind == "learn" else store_loop)(int(trial), store_dir, ack)
            except BaseException:
                traceback.print_exc()
            os._exit(3)  # only when the work failed: the test sees a status that is not a SIGKILL
        print(f"pid {pid}", flush=True)
        _, status = os.waitpid(pid, 0)
        print(f"exit {status}", flush=True)


if __name__ == "__main__":
    main()
