"""The whole skill subtree (ocular_skill.create_subtree) ticked at 30 Hz on a ManualClock: a scripted synthetic
session (learn two objects, recognise them), pre-emption by a parent, namespaces, and a cheap package import."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

import ocular_skill
from ocular_skill.behaviours.base import OcularBehaviour
from ocular_skill.clock import ManualClock
from ocular_skill.config import LearningConfig, OcularConfig, StoreConfig
from ocular_skill.sim.session import generate_session
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from ocular_skill.types import UNKNOWN, CameraIntrinsics, RGBDFrame, Skeleton

try:
    import ocular_skill.perception.pipeline
except ImportError as exc:  # the matchers are written by other helpers; nothing here runs without them
    pytest.skip(f"ocular_skill.perception.pipeline does not import: {exc}", allow_module_level=True)

FPS = 30.0
SMALL = CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
"""Half-resolution Kinect: the synthetic session renders 4x faster, the ROI pipeline is the same."""


class Run:
    """A subtree with a fake source, a ManualClock and a store, ticked once per frame at the frame's stamp."""

    def __init__(self, tmp_path, config: OcularConfig, namespace: str = "/scripted"):
        self.clock, self.source = ManualClock(), LatestFrameSource()
        self.store = ObjectStore(tmp_path / "objects")
        self.published = []
        self.root = ocular_skill.create_subtree(config=config, store=self.store, clock=self.clock,
                                                source=self.source, publish=self.published.append,
                                                namespace=namespace)
        self.context = self.root.ocular_context
        self.top = self.root

    def setup(self) -> None:
        py_trees.trees.setup(self.top)  # Composite.setup() does not recurse

    def tick(self, frame: RGBDFrame, skeleton: Skeleton | None) -> Status:
        self.clock.set(frame.stamp)
        self.source.set(frame, skeleton)
        self.top.tick_once()
        return self.top.status

    def events(self, kind: str) -> list[tuple[float, dict]]:
        return [(t, d) for t, k, d in self.context.events if k == kind]


# --- the scripted session -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    """Two objects learned (3 views, 0.5 s apart), then shown again; ticked up to the end of the re-shows."""
    session = generate_session(objects=2, views=3, seed=1, view_interval=0.5, intrinsics=SMALL)
    config = OcularConfig(learning=LearningConfig(views=3, view_interval=0.5, timeout=10.0))
    run = Run(tmp_path_factory.mktemp("scripted"), config)
    run.setup()
    end = next(iv.end for iv in session.intervals if iv.start > 24.0 and iv.gesture == "recognise")
    statuses = []
    for i in range(int(end * FPS)):
        item = session.frame(i)
        statuses.append((item.frame.stamp, run.tick(item.frame, item.skeleton)))
    run.statuses = statuses
    yield session, run


def intervals(session, gesture: str, obj: str | None = "any"):
    return [iv for iv in session.intervals if iv.gesture == gesture and (obj == "any" or iv.object == obj)]


def test_learning_starts_in_each_learn_interval_and_takes_views_exactly_apart(scripted):
    session, run = scripted
    learn = intervals(session, "learn")
    started = run.events("learn_started")
    assert [d["name"] for _, d in started] == ["object_1", "object_2"]
    for (t, _), iv in zip(started, learn, strict=True):
        # the gesture is debounced (5 frames) after the arm reaches the stretched pose
        assert iv.start - 0.5 <= t <= iv.start + 0.5
    for name in ("object_1", "object_2"):
        stamps = [d["stamp"] for _, d in run.events("view_captured") if d["name"] == name]
        assert len(stamps) == 3
        assert np.diff(stamps) == pytest.approx([0.5, 0.5], abs=1e-9)  # the spacing, to the frame
    finished = run.events("learn_finished")
    assert [(d["name"], d["views"]) for _, d in finished] == [("object_1", 3), ("object_2", 3)]
    assert run.events("learn_aborted") == []
    # the commit tick is SUCCESS, the capture ticks RUNNING
    by_time = dict(run.statuses)
    for t, _ in finished:
        assert by_time[t] == Status.SUCCESS
    first_view = run.events("view_captured")[0][0]
    assert all(s == Status.RUNNING for t, s in run.statuses if first_view <= t < finished[0][0])


def test_the_store_holds_both_objects_with_their_views(scripted):
    _session, run = scripted
    on_disk = ObjectStore(run.store.directory)
    assert on_disk.load_all() == [] and on_disk.names() == ["object_1", "object_2"]
    captured = {name: [d["stamp"] for _, d in run.events("view_captured") if d["name"] == name]
                for name in on_disk.names()}
    for name in on_disk.names():
        model = on_disk.get(name)
        assert model.n_views == 3
        assert [v.stamp for v in model.views] == pytest.approx(captured[name])
        for v in model.views:
            assert v.orb.ndim == 2 and v.orb.shape[1] == 32 and v.orb.dtype == np.uint8
            assert v.colour.sum() == pytest.approx(1.0, abs=1e-4)
            assert v.shape.shape[0] > 0 and v.shape_kind == run.context.config.shape.descriptor
            assert v.n_points > 0
        assert model.params["roi"]["half_size"] == list(run.context.config.roi.half_size)
    # object_1 is the plain red box: texture-poor, ORB finds (almost) nothing on it, which min_keypoints = 0
    # allows (colour and shape carry it); the striped can has keypoints in every view
    assert all(v.orb.shape[0] > 0 for v in on_disk.get("object_2").views)
    assert sum(v.orb.shape[0] for v in on_disk.get("object_2").views) > 3 * sum(
        v.orb.shape[0] for v in on_disk.get("object_1").views)


def answers_in(run, start: float, end: float) -> list[tuple[float, str]]:
    return [(t, d["name"]) for t, d in run.events("answer") if start <= t < end]


def test_recognition_publishes_the_learned_names_and_tells_the_objects_apart(scripted):
    session, run = scripted
    names = {"red_box": "object_1", "striped_can": "object_2"}
    before = intervals(session, "recognise")[0]  # red box near the body before anything was learned
    before_answers = answers_in(run, before.start, before.end + 0.3)
    assert before_answers and {n for _, n in before_answers} == {UNKNOWN}
    checked = 0
    for iv in intervals(session, "recognise"):
        if iv.object not in names or not session.learned_by(iv.start) or iv.object not in session.learned_by(iv.start):
            continue
        got = answers_in(run, iv.start, iv.end + 0.3)  # the answer may lag the truth by the debounce
        assert got, f"nothing published while {iv.object} was held in {iv.start:.1f}..{iv.end:.1f}"
        labels = [n for _, n in got]
        assert labels[-1] == names[iv.object], (iv, got)
        assert labels.count(names[iv.object]) >= len(labels) / 2, (iv, got)
        other = next(v for k, v in names.items() if k != iv.object)
        assert other not in labels[1:], (iv, got)  # told apart from the other object
        # latency: the first right answer comes within the publish period of the gesture being held
        first = next(t for t, n in got if n == names[iv.object])
        # a texture-poor object needs colour and 3D to agree (vote.min_confidence 0.5): up to two periods
        assert first - iv.start <= 2 * run.context.config.recognition.publish_period, (iv, got)
        checked += 1
    assert checked >= 3  # after each learning and in the re-shows of both objects
    # the publish hook got exactly the decisions the answer events name
    assert [d.label for d in run.published] == [d["name"] for _, d in run.events("answer")]


def test_answers_come_about_once_per_period_unless_early(scripted):
    session, run = scripted
    period = run.context.config.recognition.publish_period
    answers = run.events("answer")
    gaps = [(b[0] - a[0], b[1]["trigger"]) for a, b in itertools.pairwise(answers)]
    assert any(trigger == "early" for _, trigger in gaps)
    for gap, trigger in gaps:
        if trigger == "period":
            assert gap >= period - 1e-6
    # no answers while learning (the learning cycle has priority)
    for iv in intervals(session, "learn"):
        started = next(t for t, d in run.events("learn_started") if iv.start - 0.5 <= t <= iv.end)
        finished = next(t for t, d in run.events("learn_finished") if t >= started)
        assert not answers_in(run, started, finished + 1e-9)


# --- pre-emption ------------------------------------------------------------------------------------------------------

K = CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
TORSO = np.array([0.05, 0.1, 1.5])


def person(reach: float, stamp: float) -> Skeleton:
    joints = {"torso": TORSO, "head": TORSO + (0.0, -0.5, 0.0)}
    for side, sx, r in (("right", -1.0, reach), ("left", 1.0, 0.1)):
        shoulder = TORSO + (sx * 0.18, -0.27, 0.0)
        hand = TORSO + (sx * 0.1, -0.15 if side == "right" else 0.25, -r)
        joints[f"{side}_shoulder"], joints[f"{side}_hand"] = shoulder, hand
        joints[f"{side}_elbow"] = (shoulder + hand) / 2 + (0.0, 0.05, 0.0)
    return Skeleton(joints=joints, stamp=stamp)


def scene(skeleton: Skeleton, stamp: float, seed: int) -> RGBDFrame:
    """A wall at 3 m and a textured card 3 cm in front of the right hand."""
    hx, hy, hz = skeleton.joints["right_hand"]
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(np.float64)
    rx, ry = (u - K.cx) / K.fx, (v - K.cy) / K.fy
    z = hz - 0.03
    card = (rx * z >= hx - 0.06) & (rx * z <= hx + 0.06) & (ry * z >= hy - 0.08) & (ry * z <= hy + 0.08)
    depth = np.where(card, z, 3.0).astype(np.float32)
    depth += np.random.default_rng(round(stamp * FPS)).normal(0.0, 0.001, depth.shape).astype(np.float32)  # own noise
    rng = np.random.default_rng(seed)
    texture = np.kron(rng.integers(0, 256, (K.height // 4 + 1, K.width // 4 + 1, 3), dtype=np.uint8),
                      np.ones((4, 4, 1), np.uint8))[: K.height, : K.width]
    color = np.where(card[..., None], texture, np.uint8(90)).astype(np.uint8)
    return RGBDFrame(color, depth, K, stamp)


class Interrupt(py_trees.behaviour.Behaviour):
    """A higher-priority behaviour: FAILURE (let the skill run) until ``fire`` is set, then SUCCESS."""

    def __init__(self) -> None:
        super().__init__("Interrupt")
        self.fire = False

    def update(self) -> Status:
        return Status.SUCCESS if self.fire else Status.FAILURE


def test_preemption_by_a_parent_aborts_the_cycle_and_keeps_the_store_consistent(tmp_path):
    config = OcularConfig(learning=LearningConfig(views=3, view_interval=0.5, timeout=10.0))
    run = Run(tmp_path, config, namespace="/preempt")
    interrupt = Interrupt()
    run.top = py_trees.composites.Selector("Robot", memory=False, children=[interrupt, run.root])
    run.setup()
    t = 0.0

    def show(reach: float, seconds: float, seed: int) -> None:
        nonlocal t
        for _ in range(round(seconds * FPS)):
            skel = person(reach, t)
            run.tick(scene(skel, t, seed), skel)
            t = round(t * FPS + 1) / FPS

    show(0.25, 1.0, seed=1)  # recognise
    show(0.75, 2.0, seed=1)  # learn object_1 completely
    assert run.store.names() == ["object_1"]
    before = ObjectStore(run.store.directory).get("object_1")
    show(0.25, 0.5, seed=2)
    show(0.75, 0.7, seed=2)  # object_2: two views captured ...
    learning = run.root.ocular_context  # the context is shared; find the node for its progress
    cycle = next(n for n in run.root.iterate() if n.name == "LearningCycle")
    assert cycle.core.capturing and len(cycle.core.views) == 2
    interrupt.fire = True  # ... when the robot has something more important to do
    show(0.75, 0.2, seed=2)
    assert run.root.status == Status.INVALID and not cycle.core.capturing
    aborted = run.events("learn_aborted")
    assert len(aborted) == 1 and aborted[0][1]["name"] == "object_2" and aborted[0][1]["views"] == 2
    assert aborted[0][1]["reason"].startswith("stopped by its parent")
    assert learning.store.names() == ["object_1"]
    # the files: only the previous object, intact, no leftovers of the aborted one
    files = sorted(p.name for p in run.store.directory.iterdir())
    assert files == ["object_1.npz"]
    reloaded = ObjectStore(run.store.directory)
    assert reloaded.load_all() == [] and reloaded.names() == ["object_1"]
    after = reloaded.get("object_1")
    assert after.n_views == before.n_views == 3
    for a, b in zip(after.views, before.views, strict=True):
        assert np.array_equal(a.orb, b.orb) and np.array_equal(a.shape, b.shape) and a.stamp == b.stamp
    # back to the skill: the arm is still out, but that is the same gesture: no new cycle until a new one
    interrupt.fire = False
    show(0.75, 0.5, seed=2)
    assert [d["name"] for _, d in run.events("learn_started")] == ["object_1", "object_2"]
    show(0.25, 0.5, seed=2)
    show(0.75, 2.0, seed=2)
    assert run.store.names() == ["object_1", "object_2"]
    assert ObjectStore(run.store.directory).get("object_2").n_views == 3


# --- composition ---------------------------------------------------------------------------------------------------


def test_two_subtrees_in_one_tree_keep_their_blackboards_apart(tmp_path):
    a = Run(tmp_path / "a", OcularConfig(), namespace="/left_camera")
    b = Run(tmp_path / "b", OcularConfig(), namespace="/right_camera")
    parent = py_trees.composites.Parallel("Both", policy=py_trees.common.ParallelPolicy.SuccessOnAll(),
                                          children=[a.root, b.root])
    py_trees.trees.setup(parent)
    skel = person(0.25, 1.0)
    a.source.set(scene(skel, 1.0, 1), skel)
    a.clock.set(1.0)
    b.clock.set(1.0)
    parent.tick_once()
    storage = py_trees.blackboard.Blackboard.storage
    assert isinstance(storage["/left_camera/frame"], RGBDFrame)
    assert storage["/right_camera/frame"] is None  # its source has nothing
    keys = {k for k in storage if k.startswith(("/left_camera/", "/right_camera/"))}
    assert {k.split("/", 2)[2] for k in keys} >= {"frame", "skeleton", "gesture", "learning"}


def test_create_subtree_checks_its_arguments_and_builds_lazily(tmp_path):
    with pytest.raises(ValueError, match="absolute blackboard namespace"):
        ocular_skill.create_subtree(namespace="ocular")
    root = ocular_skill.create_subtree(config=OcularConfig(store=StoreConfig(str(tmp_path / "s"))),
                                       namespace="/lazy", source=LatestFrameSource(), clock=ManualClock())
    context = root.ocular_context
    assert context.store is None  # nothing touched the disk yet
    py_trees.trees.setup(root)
    assert isinstance(context.store, ObjectStore) and context.store.directory == tmp_path / "s"
    kinds = [type(n).__name__ for n in root.iterate()]
    assert root.name == "Ocular" and kinds.count("Sequence") == 3 and kinds.count("Selector") == 1
    assert all(n.context is context for n in root.iterate() if isinstance(n, OcularBehaviour))


def test_import_ocular_skill_is_cheap():
    code = ("import sys, ocular_skill; heavy = [m for m in ('py_trees', 'cv2', 'open3d', 'numpy') if m in sys.modules];"
            "print(heavy); assert callable(ocular_skill.create_subtree); print('py_trees' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["[]", "True"]
