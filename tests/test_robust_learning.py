"""A frozen camera during learning (issue 8, item 9): a view must come from a frame no earlier view came from."""

from __future__ import annotations

import py_trees
import pytest

from ocular_skill import create_subtree
from ocular_skill.clock import ManualClock
from ocular_skill.config import IntakeConfig, LearningConfig, OcularConfig
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from tests.robust_scene import person, scene

RATE = 30.0
REACH = 0.7  # a stretched arm: LEARN


@pytest.fixture
def skill(tmp_path):
    """The whole skill, learning 3 views 0.1 s apart (shorter than intake.max_age 0.5 s)."""
    config = OcularConfig(learning=LearningConfig(views=3, view_interval=0.1, timeout=5.0),
                          intake=IntakeConfig(max_age=0.5))
    clock, source, store = ManualClock(), LatestFrameSource(), ObjectStore(tmp_path / "objects")
    root = create_subtree(config=config, store=store, clock=clock, source=source)
    py_trees.trees.setup(root)
    return root, clock, source, store


def _run(skill, ticks: range, frame_for) -> None:
    root, clock, source, _ = skill
    for i in ticks:
        t = i / RATE
        clock.set(t)
        frame = frame_for(i, t)
        if frame is not None:
            sk = person(REACH, frame.stamp)
            source.set(frame, sk)
        root.tick_once()


def _events(root, kind: str) -> list[dict]:
    return [data for _, k, data in root.ocular_context.events if k == kind]


def test_a_frozen_camera_gives_one_view_not_several(skill):
    root, _, _, store = skill
    hand = person(REACH, 0.0).joints["right_hand"]
    frozen: dict[str, object] = {}

    def frames(i: int, t: float):
        if i < 4:  # (the gesture is debounced over ticks 0-4, the cycle starts and takes view 1 on tick 4)
            return scene(hand, t, noise=i + 1)  # a live camera: every frame its own noise
        if "frame" not in frozen:
            frozen["frame"] = scene(hand, t, noise=i + 1)  # the camera freezes on this frame...
            return frozen["frame"]
        return frozen["frame"]  # ...and it is pushed again and again (the source would keep it all the same)

    _run(skill, range(0, 16), frames)  # 4 live frames, then 12 ticks (0.4 s) frozen, within max_age
    assert _events(root, "learn_started"), "the stretched arm should have started a learning cycle"
    captured = _events(root, "view_captured")
    stamps = [e["stamp"] for e in captured]
    assert len(stamps) == len(set(stamps))
    assert not _events(root, "learn_finished") and store.names() == []
    frozen_views = [e for e in captured if e["stamp"] >= frozen["frame"].stamp]  # type: ignore[union-attr]
    assert len(frozen_views) <= 1, captured
    feedback = [n.feedback_message for n in root.iterate() if n.name == "LearningCycle"]
    assert any("waiting for a new frame" in f for f in feedback), feedback
    # the camera comes back: the cycle finishes with views of distinct frames
    _run(skill, range(16, 30), lambda i, t: scene(hand, t, noise=i + 1))
    ((_, model),) = store.items()
    assert model.n_views == 3 and len({v.stamp for v in model.views}) == 3
