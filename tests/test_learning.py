"""The learning cycle: the pure core (ocular_skill.perception.learning) with plain numbers, then the LearningCycle
behaviour ticked alone on a hand-written blackboard (gesture, frame, ROI and descriptors set by the test)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.behaviours.learning import STOPPED_BY_PARENT, stop_with_reason
from ocular_skill.clock import TIME_EPS as EPS
from ocular_skill.clock import ManualClock
from ocular_skill.config import LearningConfig, OcularConfig
from ocular_skill.perception.gesture import GestureState
from ocular_skill.perception.learning import LearningCore
from ocular_skill.perception.roi import Roi
from ocular_skill.store import ObjectStore
from ocular_skill.types import CameraIntrinsics, RGBDFrame

FPS = 30.0


def ticks(start: float, stop: float, fps: float = FPS) -> list[float]:
    """Frame times start, start + 1/fps, ... < stop, computed like a camera's stamps (index / fps)."""
    i0 = round(start * fps)
    return [i / fps for i in range(i0, round(stop * fps))]


def run(core: LearningCore, times: list[float], usable=lambda t: True) -> list[float]:
    """Offer a view at every usable time; return the times views were taken."""
    taken = []
    for t in times:
        if core.expired(t):
            core.abort("timeout")
            break
        if core.due(t) and usable(t):
            taken.append(t)
            if core.add_view(f"view@{t:.3f}", t):
                break
    return taken


# --- the core ---------------------------------------------------------------------------------------------------


def test_views_are_spaced_by_the_interval_from_the_first_usable_frame():
    core = LearningCore(views=5, interval=1.0, timeout=30.0)
    core.start("cup", now=2.0)
    taken = run(core, ticks(2.0, 10.0))
    # first view on the start frame, then every 30 frames exactly (float stamps i/30 within EPS)
    assert taken == pytest.approx([2.0, 3.0, 4.0, 5.0, 6.0], abs=1e-9)
    assert core.complete and core.views == [f"view@{t:.3f}" for t in taken]
    core.committed()
    p = core.progress()
    assert (p.state, p.captured, p.total, p.name, p.next_due) == ("committed", 5, 5, "cup", None)
    assert p.stamps == tuple(taken)


def test_spacing_is_exact_on_float_stamps_that_land_a_few_ulps_early():
    core = LearningCore(views=3, interval=0.1, timeout=5.0)
    core.start("x", 0.0)
    # 0.1 + 0.2 accumulate rounding: 3/30 is 0.1 within an ulp, the check must not slip a frame
    assert run(core, ticks(0.0, 1.0)) == pytest.approx([0.0, 0.1, 0.2], abs=1e-9)


def test_unusable_frames_delay_a_view_and_the_next_is_spaced_from_the_delayed_one():
    core = LearningCore(views=3, interval=1.0, timeout=30.0)
    core.start("box", 0.0)
    bad = set(ticks(0.0, 0.5)) | set(ticks(1.5, 1.9))  # no valid ROI for the first 0.5 s and in 1.5..1.9 s

    taken = run(core, ticks(0.0, 10.0), usable=lambda t: t not in bad)
    assert taken == pytest.approx([0.5, 1.5 + 0.4, 2.9], abs=1e-9)
    assert np.diff(taken) == pytest.approx([1.4, 1.0], abs=1e-9)


def test_timeout_aborts_and_drops_the_views():
    core = LearningCore(views=5, interval=1.0, timeout=3.0)
    core.start("ball", 10.0)
    taken = run(core, ticks(10.0, 20.0))
    assert taken == pytest.approx([10.0, 11.0, 12.0], abs=1e-9)  # the 4th would be due at 13.0 = the deadline
    assert core.state == "aborted" and core.views == [] and not core.complete
    assert core.progress().captured == 3 and core.progress().reason == "timeout"
    assert not core.due(13.5)
    with pytest.raises(RuntimeError, match="cannot commit"):
        core.committed()


def test_deadline_is_inclusive_with_tolerance():
    core = LearningCore(views=2, interval=10.0, timeout=1.0)
    core.start("x", 0.0)
    core.add_view("v", 0.0)
    assert not core.expired(1.0 - 2 * EPS) and core.expired(1.0 - EPS / 2) and core.expired(1.0)


def test_a_new_cycle_can_start_only_when_the_last_one_ended():
    core = LearningCore(views=1, interval=0.0, timeout=1.0)
    core.start("a", 0.0)
    with pytest.raises(RuntimeError, match="still capturing 'a'"):
        core.start("b", 0.1)
    assert core.add_view("va", 0.1)
    core.committed()
    core.start("b", 0.2)
    assert core.progress().name == "b" and core.progress().captured == 0 and core.views == []
    core.abort("pre-empted")
    core.start("c", 0.3)
    assert core.capturing and core.deadline == pytest.approx(1.3)


def test_core_rejects_bad_settings_and_undue_views():
    for kwargs, match in (({"views": 0}, "views"), ({"views": 2.5}, "views"), ({"interval": -1.0}, "view_interval"),
                          ({"timeout": 0.0}, "timeout"), ({"timeout": float("nan")}, "timeout")):
        args = {"views": 3, "interval": 1.0, "timeout": 10.0, **kwargs}
        with pytest.raises(ValueError, match=match):
            LearningCore(**args)
    core = LearningCore(views=2, interval=1.0, timeout=10.0)
    with pytest.raises(RuntimeError, match="no view is due"):
        core.add_view("v", 0.0)  # idle
    core.start("x", 0.0)
    core.add_view("v", 0.0)
    with pytest.raises(RuntimeError, match="no view is due"):
        core.add_view("v", 0.5)


# --- the behaviour on a hand-written blackboard -------------------------------------------------------------------

K = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
NS = "/learn_test"


def gesture(held: str, changed: bool = False, mode: str | None = None) -> GestureState:
    return GestureState(mode or held, held, "right" if held != "none" else None, 0.5, 0.5, "test", changed)  # type: ignore[arg-type]


class Bench:
    """LearningCycle alone, with the test writing the keys the perception chain would write."""

    def __init__(self, tmp_path, learning: LearningConfig | None = None, **params):
        pytest.importorskip("ocular_skill.perception.pipeline", reason="perception (match2d/match3d) not available")
        from ocular_skill.behaviours.learning import LearningCycle
        from ocular_skill.perception.features2d import OrbFeatures
        from ocular_skill.perception.pipeline import Features2D, Features3D

        self.Features2D, self.Features3D, self.OrbFeatures = Features2D, Features3D, OrbFeatures
        cfg = OcularConfig(learning=learning or LearningConfig(views=3, view_interval=1.0, timeout=10.0))
        self.clock = ManualClock()
        self.store = ObjectStore(tmp_path / "objects")
        self.context = OcularContext(config=cfg, clock=self.clock, store=self.store, namespace=NS)
        self.node = LearningCycle(context=self.context, **params)
        self.node.setup()
        self.bb = py_trees.blackboard.Client(name="bench", namespace=NS)
        for key in ("gesture", "frame", "roi_3d", "roi_2d", "features_2d", "features_3d", "pending_label",
                    "learning"):
            self.bb.register_key(key, access=py_trees.common.Access.WRITE)
        self.rng = np.random.default_rng(0)
        self.frame = RGBDFrame(np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32), K, 0.0)

    def tick(self, t: float, held: str = "learn", valid: bool = True, fresh_3d: bool = True,
             crop: np.ndarray | None = None) -> Status:
        """One tick on a frame stamped ``t``; ``crop`` (RGB) is ``roi_2d``'s crop of it, all of it the object."""
        self.clock.set(t)
        if crop is not None:
            self.bb.set("roi_2d", Roi(points=np.zeros((0, 3), np.float32), colors=np.zeros((0, 3), np.uint8),
                                      n_points_raw=0, box_min=np.zeros(3), box_max=np.ones(3),
                                      bbox=(0, 0, crop.shape[1], crop.shape[0]), crop=crop,
                                      mask=np.full(crop.shape[:2], 255, np.uint8), scale=1.0, valid=True, stamp=t,
                                      has_crop=True))
        frame = dataclasses.replace(self.frame, stamp=t)
        self.bb.set("gesture", gesture(held))
        self.bb.set("frame", frame)
        n = 400 if valid else 0
        roi = Roi(points=self.rng.normal(0, 0.03, (n, 3)).astype(np.float32) + [0, 0, 1.2],
                  colors=np.zeros((n, 3), np.uint8), n_points_raw=n, box_min=np.zeros(3), box_max=np.ones(3),
                  bbox=(0, 0, 1, 1), crop=np.zeros((1, 1, 3), np.uint8), mask=np.zeros((1, 1), np.uint8),
                  scale=1.0, valid=valid, reason="" if valid else "only 0 points", stamp=t, has_crop=True)
        self.bb.set("roi_3d", roi)
        orb = self.OrbFeatures(np.zeros((40, 2), np.float32), self.rng.integers(0, 256, (40, 32), dtype=np.uint8))
        self.bb.set("features_2d", self.Features2D(orb, np.full(128, 1 / 128, np.float32), t) if valid else None)
        shape = self.rng.random((20, 33)).astype(np.float32)
        if fresh_3d:
            self.bb.set("features_3d", self.Features3D(shape, "fpfh", n, t) if valid else None)
        self.node.tick_once()
        return self.node.status

    def events(self, kind: str) -> list[dict]:
        return [data for _, k, data in self.context.events if k == kind]


@pytest.fixture
def bench(tmp_path):
    made = []

    def make(**kwargs) -> Bench:
        b = Bench(tmp_path / f"b{len(made)}", **kwargs)
        made.append(b)
        return b

    yield make
    for b in made:
        b.bb.unregister(clear=True)
        for client in b.node.blackboards:
            client.unregister(clear=False)


def test_idle_until_a_learn_gesture_then_views_at_the_spacing_and_one_commit(bench):
    b = bench()
    for t in ticks(0.0, 1.0):
        assert b.tick(t, held="recognise") == Status.FAILURE and b.node.feedback_message == "idle"
    statuses = {t: b.tick(t) for t in ticks(1.0, 4.0)}
    captured = [e["stamp"] for e in b.events("view_captured")]
    assert captured == pytest.approx([1.0, 2.0, 3.0], abs=1e-9)
    assert statuses[captured[-1]] == Status.SUCCESS
    assert all(s == Status.RUNNING for t, s in statuses.items() if t < captured[-1])
    assert b.store.names() == ["object_1"]
    model = ObjectStore(b.store.directory).get("object_1")  # from disk
    assert model.n_views == 3 and [v.stamp for v in model.views] == pytest.approx(captured)
    assert all(v.orb.shape == (40, 32) and v.shape.shape == (20, 33) for v in model.views)
    assert model.params["shape"]["descriptor"] == "fpfh"
    assert [e["name"] for e in b.events("learn_started")] == ["object_1"]
    assert b.events("learn_finished") == [{"name": "object_1", "views": 3, "total": 3}]
    assert b.tick(4.1) == Status.FAILURE and b.node.feedback_message == "idle"  # arm still out: no new cycle
    assert b.bb.get("learning").state == "committed"


def test_nothing_is_written_before_the_commit_and_a_timeout_writes_nothing(bench):
    b = bench(learning=LearningConfig(views=3, view_interval=1.0, timeout=2.5))
    b.tick(0.0, held="recognise")
    for t in ticks(1.0, 3.0):
        assert b.tick(t, valid=t < 1.1) == Status.RUNNING  # one view, then the ROI is lost
        assert not b.store.directory.exists()  # nothing on disk while capturing
    assert len(b.events("view_captured")) == 1
    statuses = [b.tick(t, valid=False) for t in ticks(3.0, 4.0)]
    assert statuses[0] == Status.RUNNING and Status.FAILURE in statuses
    aborted = b.events("learn_aborted")
    assert len(aborted) == 1 and aborted[0]["reason"].startswith("timeout") and aborted[0]["views"] == 1
    assert b.store.names() == [] and not b.store.directory.exists()
    assert b.bb.get("learning").state == "aborted"


def test_invalid_roi_frames_delay_views(bench):
    b = bench()
    b.tick(0.0, held="recognise")
    for t in ticks(1.0, 6.0):
        b.tick(t, valid=not (1.0 <= t < 1.3 or 2.3 <= t < 2.6))
    stamps = [e["stamp"] for e in b.events("view_captured")]
    assert stamps == pytest.approx([1.3, 2.6, 3.6], abs=1e-9)


def test_arm_back_does_not_stop_a_cycle_and_a_second_gesture_after_completion_starts_a_new_object(bench):
    b = bench()  # 3 views, 1 s apart: due at 1.0, 2.0, 3.0
    b.tick(0.0, held="recognise")
    b.tick(1.0, held="learn")
    for t in ticks(1.0 + 1 / FPS, 2.5):
        b.tick(t, held="recognise")  # the arm came back at once: the person turns the object near the body
    for t in ticks(2.5, 2.8):
        b.tick(t, held="learn")  # stretched again while still capturing: the same cycle, not a new one
    for t in ticks(2.8, 3.5):
        b.tick(t, held="recognise")
    assert [e["name"] for e in b.events("learn_started")] == ["object_1"]
    assert [e["stamp"] for e in b.events("view_captured")] == pytest.approx([1.0, 2.0, 3.0], abs=1e-9)
    assert b.store.names() == ["object_1"] and b.node.core.state == "committed"
    for t in ticks(3.5, 6.0):
        b.tick(t, held="learn")  # a new stretch after the commit: the next object
    assert [e["name"] for e in b.events("learn_started")] == ["object_1", "object_2"]
    assert b.store.names() == ["object_1", "object_2"]
    assert b.events("learn_aborted") == []


def test_the_first_held_gesture_being_learn_starts_and_a_gap_does_not_restart(bench):
    b = bench(learning=LearningConfig(views=1, view_interval=1.0, timeout=10.0))
    assert b.tick(0.0, held="none") == Status.FAILURE
    assert b.tick(0.1, held="learn") == Status.SUCCESS  # one view: started and committed on the same tick
    assert b.store.names() == ["object_1"]
    b.tick(0.2, held="none")  # tracking lost long enough to drop the gesture, then found with the arm out
    assert b.tick(0.3, held="learn") == Status.FAILURE and b.store.names() == ["object_1"]
    b.tick(0.4, held="none")
    b.tick(0.5, held="recognise")
    b.tick(0.6, held="none")
    assert b.tick(0.7, held="learn") == Status.SUCCESS  # recognise -> (gap) -> learn is a new gesture
    assert b.store.names() == ["object_1", "object_2"]


def test_pending_label_names_the_object_and_is_consumed(bench):
    b = bench(learning=LearningConfig(views=2, view_interval=0.5, timeout=10.0))
    b.bb.set("pending_label", "milk carton")
    b.tick(0.0, held="recognise")
    assert b.bb.get("pending_label") == "milk carton"  # not used while idle
    b.tick(0.1, held="learn")
    assert b.bb.get("pending_label") is None  # taken at the start
    for t in ticks(0.1 + 1 / FPS, 1.0):
        b.tick(t)
    for t in ticks(1.0, 1.5):
        b.tick(t, held="recognise")
    for t in ticks(1.5, 2.5):
        b.tick(t, held="learn")
    assert b.store.names() == ["milk carton", "object_1"]  # the label was used once only
    b.bb.set("pending_label", "bad/name")
    for t in ticks(2.5, 3.0):
        b.tick(t, held="recognise")
    for t in ticks(3.0, 4.0):
        b.tick(t, held="learn")
    started = b.events("learn_started")[-1]
    assert started["name"] == "object_2" and "path separator" in started["warning"]
    assert b.bb.get("pending_label") is None and b.store.names() == ["milk carton", "object_1", "object_2"]


def test_a_view_computes_3d_itself_when_the_rate_limiter_skipped_its_frame(bench):
    b = bench(learning=LearningConfig(views=2, view_interval=0.5, timeout=10.0))
    b.tick(0.0, held="recognise")
    b.bb.set("features_3d", None)
    for t in ticks(1.0, 2.0):
        b.tick(t, fresh_3d=False)  # Descriptors3D never ran: features_3d stays None
    model = b.store.get("object_1")
    assert model.n_views == 2
    assert all(v.shape.shape[1] == 33 and v.shape.shape[0] > 0 for v in model.views)
    assert [v.stamp for v in model.views] == pytest.approx([1.0, 1.5], abs=1e-9)


def test_terminate_invalid_aborts_cleanly(bench):
    b = bench()
    b.tick(0.0, held="recognise")
    for t in ticks(1.0, 2.5):
        b.tick(t)
    assert b.node.status == Status.RUNNING and len(b.events("view_captured")) == 2
    b.node.stop(Status.INVALID)
    assert b.events("learn_aborted")[0]["reason"] == STOPPED_BY_PARENT
    assert b.store.names() == [] and b.bb.get("learning").state == "aborted"
    b.node.stop(Status.INVALID)  # stopping an idle cycle again is harmless
    assert len(b.events("learn_aborted")) == 1


def test_stop_with_reason_names_who_stopped_the_cycle_once(bench):
    """The lifecycle node stops the tree with its own reason ("node deactivated"); a later plain stop by a parent
    gets the parent's reason again."""
    b = bench()
    parent = py_trees.composites.Sequence("Host", memory=False, children=[b.node])
    b.tick(0.0, held="recognise")
    for t in ticks(1.0, 1.5):
        b.tick(t)
    assert b.node.core.capturing
    stop_with_reason(parent, "node deactivated")
    assert [e["reason"] for e in b.events("learn_aborted")] == ["node deactivated"]
    for t in ticks(2.0, 2.5):
        b.tick(t, held="recognise")
    for t in ticks(2.5, 3.0):
        b.tick(t, held="learn")  # the next cycle
    assert b.node.core.capturing
    b.node.stop(Status.INVALID)
    assert [e["reason"] for e in b.events("learn_aborted")] == ["node deactivated", STOPPED_BY_PARENT]


def test_commit_failure_aborts_and_the_store_is_unchanged(bench, monkeypatch):
    b = bench(learning=LearningConfig(views=1, view_interval=1.0, timeout=10.0))

    def refuse(model):
        raise OSError("disk full")

    monkeypatch.setattr(b.store, "commit", refuse)
    b.tick(0.0, held="recognise")
    assert b.tick(0.1) == Status.FAILURE
    assert "commit failed: OSError: disk full" in b.node.feedback_message
    assert b.events("learn_aborted")[0]["reason"] == "commit failed: OSError: disk full"
    assert b.bb.get("learning").state == "aborted"


def test_behaviour_params_override_the_config_and_are_validated(bench):
    b = bench(views=2, view_interval=0.25)
    assert (b.node.core.total, b.node.core.interval, b.node.core.timeout) == (2, 0.25, 10.0)
    from ocular_skill.behaviours.learning import LearningCycle

    with pytest.raises(ValueError, match="views"):
        LearningCycle(name="bad", context=b.context, views=0)
    # held to the config's own checks: its bounds, and a cycle that can finish before its timeout
    with pytest.raises(ValueError, match=r"LearningCycle params .*no cycle could ever finish"):
        LearningCycle(name="bad", context=b.context, views=10, view_interval=5.0, timeout=30.0)
    with pytest.raises(ValueError, match=r"learning\.views must be"):
        LearningCycle(name="bad", context=b.context, views=100000, timeout=9e8)
    with pytest.raises(ValueError, match=r"learning\.timeout must be"):
        LearningCycle(name="bad", context=b.context, timeout=9e8)


def test_not_set_up_fails_with_a_message(tmp_path):
    pytest.importorskip("ocular_skill.perception.pipeline", reason="perception (match2d/match3d) not available")
    from ocular_skill.behaviours.learning import LearningCycle

    node = LearningCycle(context=OcularContext(namespace="/not_set_up"))
    node.tick_once()
    assert node.status == Status.FAILURE and "setup()" in node.feedback_message
    for client in node.blackboards:
        client.unregister(clear=True)


def test_progress_is_the_cores_at_every_tick_and_rebuilt_only_when_it_changed(bench):
    b = bench(learning=LearningConfig(views=2, view_interval=1.0, timeout=3.0))
    seen = []
    for t, held, valid in [(0.0, "recognise", True), (0.5, "recognise", True), (1.0, "learn", True),
                           (1.5, "learn", True), (2.0, "learn", True), (2.5, "recognise", True),
                           (3.0, "learn", True), (3.5, "recognise", False), (6.5, "recognise", False),
                           (7.0, "recognise", True)]:
        b.tick(t, held=held, valid=valid)
        progress = b.bb.get("learning")
        assert progress == b.node.core.progress()  # never stale
        seen.append(progress)
    assert [p.state for p in seen] == ["idle", "idle", "capturing", "capturing", "committed", "committed",
                                       "capturing", "capturing", "aborted", "aborted"]
    # the same record while nothing changed (idle, waiting for the next view, after the end), a new one on a change
    same = [x is y for x, y in itertools.pairwise(seen)]
    assert same == [True, False, True, False, True, False, True, False, True]


def _textured_crop(seed: int = 0) -> np.ndarray:
    """A 96x96 RGB crop with blobs and edges ORB finds keypoints on."""
    rng = np.random.default_rng(seed)
    crop = np.zeros((96, 96, 3), np.uint8)
    for _ in range(25):
        x0, y0 = rng.integers(0, 80, 2)
        crop[y0:y0 + rng.integers(4, 16), x0:x0 + rng.integers(4, 16)] = rng.integers(0, 256, 3)
    return crop


def test_an_object_learned_from_one_view_keeps_sightings_of_its_crop_described_one_a_tick(bench):
    """One view: the crop of its frame becomes vote.calibration_sightings sightings, one described per tick after
    the view, stored with the object (seeded by the frame: the same run stores the same ones); the commit follows
    on the tick after the last. More views: that many spread over them. Without calibration, or with a crop too
    small to re-render, no sightings."""
    b = bench(learning=LearningConfig(views=1, view_interval=1.0, timeout=10.0))
    n = b.context.config.vote.calibration_sightings
    assert n == 8
    crop = _textured_crop()
    statuses = [b.tick(1.0 + k / FPS, crop=crop) for k in range(n + 2)]
    assert statuses == [Status.RUNNING] * (n + 1) + [Status.SUCCESS]  # view + its sightings, then the commit
    assert b.node.feedback_message == "learned 'object_1' with 1 views"
    model = ObjectStore(b.store.directory).get("object_1")
    assert model.n_views == 1 and len(model.sightings) == n
    assert all(s.orb.shape[1] == 32 and s.colour.shape == (128,) for s in model.sightings)
    assert sum(len(s.orb) for s in model.sightings) > 0

    again = bench(learning=LearningConfig(views=1, view_interval=1.0, timeout=10.0))
    for k in range(n + 2):
        again.tick(1.0 + k / FPS, crop=crop)
    same = ObjectStore(again.store.directory).get("object_1").sightings
    assert all(np.array_equal(x.orb, y.orb) and np.array_equal(x.colour, y.colour)
               for x, y in zip(model.sightings, same, strict=True))

    three = bench()  # three views: ceil(8 / 3) = 3 sightings of each, described between the views
    for t in ticks(1.0, 3.2):
        three.tick(t, crop=crop)
    assert len(ObjectStore(three.store.directory).get("object_1").sightings) == 3 * 3

    small = bench(learning=LearningConfig(views=1, view_interval=1.0, timeout=10.0))
    assert small.tick(1.0, crop=np.zeros((1, 1, 3), np.uint8)) == Status.RUNNING
    assert small.tick(1.0 + 1 / FPS, crop=crop) == Status.SUCCESS  # logged, stored without sightings
    assert ObjectStore(small.store.directory).get("object_1").sightings == []


def test_no_sightings_when_the_store_is_not_calibrated(tmp_path):
    from ocular_skill.config import VoteConfig

    b = Bench(tmp_path, learning=LearningConfig(views=1, view_interval=1.0, timeout=10.0))
    b.context.config = dataclasses.replace(b.context.config, vote=VoteConfig(calibration_folds=0))
    try:
        assert b.tick(1.0, crop=_textured_crop()) == Status.SUCCESS  # the view's tick commits it
        assert ObjectStore(b.store.directory).get("object_1").sightings == []
    finally:
        b.bb.unregister(clear=True)
        for client in b.node.blackboards:
            client.unregister(clear=False)


def _textured_crop(seed: int = 0) -> np.ndarray:
    """A 128 px RGB crop of blocky noise: plenty of ORB corners, no mirror symmetry."""
    small = np.random.default_rng(seed).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    return np.ascontiguousarray(np.repeat(np.repeat(small, 8, axis=0), 8, axis=1))


def test_with_mirror_views_each_view_keeps_the_mirrored_crops_orb_and_waits_for_its_crop(bench):
    from ocular_skill.config import OrbConfig
    from ocular_skill.perception.pipeline import describe_mirrored

    b = bench(learning=LearningConfig(views=2, view_interval=0.5, timeout=10.0))
    b.context.config = dataclasses.replace(b.context.config, orb=OrbConfig(mirror_views=True))
    b.tick(0.0, held="recognise")
    b.tick(0.1, held="learn")  # the cycle starts; no roi_2d of this frame: no view, and it says why
    assert not b.events("view_captured") and "waiting for the 2D crop" in b.node.feedback_message
    crop = _textured_crop()
    for t in ticks(0.1 + 1 / FPS, 1.5):
        b.tick(t, crop=crop)
    assert b.store.names() == ["object_1"]
    mirrored = describe_mirrored(Roi(points=np.zeros((0, 3), np.float32), colors=np.zeros((0, 3), np.uint8),
                                     n_points_raw=0, box_min=np.zeros(3), box_max=np.ones(3), bbox=(0, 0, 128, 128),
                                     crop=crop, mask=np.full((128, 128), 255, np.uint8), scale=1.0, valid=True,
                                     has_crop=True), b.context.config)
    assert mirrored is not None and len(mirrored) > 20
    for view in b.store.get("object_1").views:  # the frame's 40 descriptors, then the mirrored crop's
        assert view.orb.shape == (40 + len(mirrored), 32)
        assert np.array_equal(view.orb[40:], mirrored.descriptors)


def test_a_pending_label_naming_a_file_the_store_skipped_is_refused_before_any_view(bench):
    b = bench(learning=LearningConfig(views=2, view_interval=0.5, timeout=10.0))
    b.store.directory.mkdir(parents=True, exist_ok=True)
    (b.store.directory / "milk.npz").write_bytes(b"not an object file")  # skipped at load; its name is taken
    b.store.load_all()
    b.bb.set("pending_label", "milk")
    b.tick(0.0, held="recognise")
    for t in ticks(0.1, 1.5):
        b.tick(t)
    started = b.events("learn_started")[0]
    assert started["name"] == "object_1" and "milk.npz exists and is not that object" in started["warning"]
    assert b.store.names() == ["object_1"] and (b.store.directory / "milk.npz").read_bytes() == b"not an object file"
