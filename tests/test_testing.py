"""ocular_skill.testing.replay: sources, trees (file, builder, built, the user's own YAML behaviours), the result's
helpers, the one replay loop shared with ``ocular replay``, and the README example kept equal to its test file."""

from __future__ import annotations

import io
import re
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest

from ocular_skill.clock import ManualClock
from ocular_skill.config import OcularConfig
from ocular_skill.events import Event, EventKind
from ocular_skill.replay import driver
from ocular_skill.session import SessionFrame
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from ocular_skill.testing import RenderedSession, frames_until, learning_matched, replay, small_session
from ocular_skill.testing.runner import open_source
from ocular_skill.tree.subtree import create_subtree
from ocular_skill.types import UNKNOWN, CameraIntrinsics, RGBDFrame

REPO = Path(__file__).resolve().parent.parent
TREES = REPO / "trees"


@pytest.fixture(scope="module")
def full_run(ocular_session):
    """The default tree over the first 10 s of the small session (one object, 2 views): shown before it is
    learned, learned, shown again (the whole session is replayed by tests/test_testing_example.py)."""
    return replay(ocular_session, until=10.0)


@pytest.fixture(scope="module")
def prefix(ocular_session) -> list[SessionFrame]:
    """The first 5 s of the small session: the box is learned (3.4-4 s) and a few answers are published."""
    return list(frames_until(ocular_session.frames(), 5.0))


def interval(session, gesture: str, obj: str | None, after: float = 0.0):
    return next(iv for iv in session.intervals if iv.gesture == gesture and iv.object == obj and iv.start >= after)


# --- the result of a whole session -----------------------------------------------------------------------------


def test_the_small_session_is_learned_and_named_through_the_default_tree(full_run, ocular_session):
    r = full_run
    assert r.frames == 300 and r.t0 == 0.0 and r.timeline.records[-1].t < 10.0
    assert r.learned == ["red_box"]  # the session's names are the default labels
    learn = interval(ocular_session, "learn", "red_box")
    learned = r.learned_at("red_box")
    assert learn.start - 0.5 <= learned <= learn.end and r.learned_at("mug") is None
    kinds = [e.kind for e in r.events if e.kind != EventKind.ANSWER]
    assert kinds == [EventKind.LEARN_STARTED, EventKind.VIEW_CAPTURED, EventKind.VIEW_CAPTURED,
                     EventKind.LEARN_FINISHED]
    assert all(isinstance(e, Event) for e in r.events)
    shown = interval(ocular_session, "recognise", "red_box", after=learned)
    first = r.first_answer("red_box", after=shown.start)
    assert first is not None and 0 <= first.t - shown.start < 1.0 and first.trigger in ("period", "early")
    before = interval(ocular_session, "recognise", "red_box")  # shown before it was learned
    assert r.first_answer(after=before.start).name == UNKNOWN
    assert r.answer_at(before.start - 1.0) is None  # nothing said before the first answer
    assert r.first_answer().t < 2.5 and any(rec.mode == "recognise" for rec in r.timeline.records if rec.t < 2.5)
    assert r.answer_at(shown.end).name == "red_box"
    assert r.first_answer("red_box", after=r.timeline.records[-1].t + 1) is None
    assert r.evaluation is not None and r.evaluation.fused.macro_f1 >= 0.9
    assert r.evaluation.learning[0].truth_object == "red_box"
    assert isinstance(r.store, ObjectStore) and r.store.names() == ["red_box"]


def test_recognising_the_default_tree_ranks_colour_every_frame_and_orb_with_3d_every_other(full_run):
    """Interleaving (``shape.interleave``, the default) through the whole tree: ORB is described with the 3D
    descriptors and both are matched on the next tick, so their predictions arrive together, on half the ticks."""
    rec = [r for r in full_run.timeline.records if r.mode == "recognise"]
    colour = sum(r.colour is not None for r in rec)
    orb = [r.orb is not None for r in rec]
    shape = [r.shape is not None for r in rec]
    assert len(rec) > 100 and colour >= 0.9 * len(rec)
    assert orb == shape  # never one without the other
    assert 0.4 * colour <= sum(orb) <= 0.6 * colour


def test_answers_and_events_are_in_session_time_like_the_timeline(full_run):
    r = full_run
    published = [(rec.t, rec.published) for rec in r.timeline.records if rec.published is not None]
    assert [(a.t, a.name) for a in r.answers] == published and len(published) >= 4
    assert r.of_kind("answer") == r.of_kind(EventKind.ANSWER)  # a kind compares equal to its name
    captured = [e.data["stamp"] for e in r.of_kind(EventKind.VIEW_CAPTURED)]
    assert [e.t for e in r.of_kind(EventKind.VIEW_CAPTURED)] == pytest.approx(np.array(captured) - r.t0)
    assert np.diff(captured) == pytest.approx([0.5], abs=1e-6)  # the session's view interval, set by replay


def test_a_rendered_session_replays_the_same_frames_read_only(ocular_session, prefix):
    again = list(frames_until(ocular_session.frames(), 5.0))
    assert all(a is b for a, b in zip(again, prefix, strict=True))  # rendered once
    with pytest.raises(ValueError, match="read-only"):
        prefix[0].frame.depth[0, 0] = 1.0
    fresh = small_session().frame(10)
    assert np.array_equal(fresh.frame.color, prefix[10].frame.color)


# --- one loop for the CLI and the API ----------------------------------------------------------------------------


def test_the_cli_and_the_api_tick_through_the_same_replayer(prefix, tmp_path, monkeypatch):
    from ocular_skill.cli.replay import run_session

    runs = []
    original = driver.Replayer.run

    def counting(self, frames, **kwargs):
        runs.append(type(self))
        return original(self, frames, **kwargs)

    monkeypatch.setattr(driver.Replayer, "run", counting)
    config = learning_matched(OcularConfig(), 2, 0.5)
    out = io.StringIO()
    cli = run_session(prefix, tree=TREES / "ocular.yaml", config=config, store_dir=tmp_path / "cli", quiet=True,
                      labels=["red_box"], out=out)
    api = replay(prefix, TREES / "ocular.yaml", config=config, store=tmp_path / "api", labels=["red_box"])
    assert runs == [driver.Replayer, driver.Replayer]
    assert cli.timeline == api.timeline and cli.events == api.events
    assert api.learned == ["red_box"] and (tmp_path / "api" / "red_box.npz").exists()
    assert "learned 'red_box' with 2 views" in out.getvalue()


# --- trees -----------------------------------------------------------------------------------------------------


def test_a_tree_built_beforehand_is_replayed_with_its_own_context(prefix, ocular_store):
    docking = py_trees.behaviours.Failure(name="Docking")
    skill = create_subtree(config=learning_matched(OcularConfig(), 2, 0.5), clock=ManualClock(),
                           source=LatestFrameSource())
    root = py_trees.composites.Selector("Robot", memory=False, children=[docking, skill])
    result = replay(prefix, root, store=ocular_store)
    assert result.learned == ["object_1"] and ocular_store.names() == ["object_1"]
    assert skill.ocular_context.store is ocular_store and result.tree is root


def test_a_built_tree_without_a_store_learns_into_a_temporary_one(prefix):
    skill = create_subtree(config=learning_matched(OcularConfig(), 2, 0.5), clock=ManualClock(),
                           source=LatestFrameSource())
    result = replay(prefix[:40], skill)  # never the store in the user's home directory
    directory = result.store.directory
    assert directory.is_dir() and directory == Path(result.workdir.name)
    del result
    import gc

    gc.collect()
    assert not directory.exists()


def test_a_built_tree_replayed_again_from_an_earlier_stamp_is_an_error_not_a_frozen_clock(prefix):
    skill = create_subtree(config=learning_matched(OcularConfig(), 2, 0.5), clock=ManualClock(),
                           source=LatestFrameSource())
    first = replay(prefix[:20], skill)
    clock = skill.ocular_context.clock
    assert clock.now() == prefix[19].frame.stamp and first.frames == 20
    with pytest.raises(ValueError, match=r"first frame is stamped 0.000 s, before the skill's clock \(0.633 s\).*"
                                         r"build a fresh tree with a fresh ManualClock"):
        replay(prefix[:20], skill)
    assert clock.now() == prefix[19].frame.stamp  # nothing ticked
    later = replay(prefix[20:40], skill)  # a recording that goes on continues the clock
    assert later.frames == 20 and clock.now() == prefix[39].frame.stamp
    with pytest.raises(ValueError, match="before the skill's clock"):
        driver.Replayer(skill, skill.ocular_context).run(prefix[:1])


def test_a_built_tree_must_suit_the_source_and_own_its_settings(ocular_session):
    skill = create_subtree(clock=ManualClock(), source=LatestFrameSource())  # 5 views 1 s apart by default
    with pytest.raises(ValueError, match=r"scripted for 2 views 0.5 s apart.*learning_matched"):
        replay(ocular_session, skill)
    with pytest.raises(ValueError, match="config= applies to a tree replay builds"):
        replay([], skill, config=OcularConfig())
    with pytest.raises(TypeError, match="ManualClock"):
        replay([], create_subtree(source=LatestFrameSource()))
    with pytest.raises(ValueError, match="holds no ocular behaviour"):
        replay([], py_trees.behaviours.Success(name="nothing"))
    two = py_trees.composites.Parallel("Two", policy=py_trees.common.ParallelPolicy.SuccessOnAll(), children=[
        create_subtree(clock=ManualClock(), source=LatestFrameSource(), namespace="/a"),
        create_subtree(clock=ManualClock(), source=LatestFrameSource(), namespace="/b")])
    with pytest.raises(ValueError, match="2 skill instances"):
        replay([], two)
    with pytest.raises(TypeError, match="returned int"):
        replay([], lambda context: 3)


USER_BEHAVIOUR = '''
from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour, Param


class TestingDocking(OcularBehaviour):
    """Holds the robot (SUCCESS) until the clock reaches `until`."""

    PARAMS = {"until": Param(float, 0.0, "clock time the docking ends")}

    def step(self):
        return Status.SUCCESS if self.context.clock.now() < self.params["until"] else Status.FAILURE
'''


def test_the_users_own_yaml_with_a_behaviour_from_the_entry_point_group(prefix, tmp_path, monkeypatch):
    from ocular_skill.tree.registry import ENTRY_POINT_GROUP, Registry

    package = tmp_path / "site"
    (package / "my_robot_bt.py").parent.mkdir()
    (package / "my_robot_bt.py").write_text(USER_BEHAVIOUR)
    dist = package / "my_robot_bt-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-robot-bt\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nTestingDocking = my_robot_bt:TestingDocking\n")
    monkeypatch.syspath_prepend(str(package))
    tree = tmp_path / "robot.yaml"
    tree.write_text(textwrap.dedent(f"""\
        root:
          type: Selector
          name: Robot
          params: {{memory: false}}
          children:
            - type: TestingDocking
              params: {{until: 2.5}}
            - include: {TREES / "ocular.yaml"}
        """))
    config = learning_matched(OcularConfig(), 2, 0.5)  # a list of frames does not say how it was scripted
    result = replay(prefix, tree, config=config, registry=Registry(), labels="box")
    assert result.learned == ["box"]
    # the skill was not ticked while docking: without the docking branch the box is near the body at 1.6-2.6 s
    # (mode recognise, an answer at 2.1 s; see the first test)
    assert {r.mode for r in result.timeline.records if r.t < 2.5} == {"none"}
    assert all(a.t >= 2.5 for a in result.answers)
    assert [type(n).__name__ for n in result.tree.children] == ["TestingDocking", "Sequence"]


def test_a_tree_file_error_names_the_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("root:\n  type: Seqence\n")
    from ocular_skill.yamlsupport import YamlError

    with pytest.raises(YamlError, match=r"bad.yaml:2:.*did you mean 'Sequence'"):
        replay([], bad)


# --- sources ---------------------------------------------------------------------------------------------------


def test_a_bag_path_replays_like_its_frames(prefix, tmp_path):
    from ocular_skill.bag.writer import write_session

    bag = tmp_path / "prefix.mcap"
    write_session(bag, prefix[:120])
    from_bag = replay(str(bag), labels=["box"])
    assert from_bag.frames == 120 and from_bag.has_truth and from_bag.skipped == {}
    assert [r.truth_gesture for r in from_bag.timeline.records] == [f.truth.gesture for f in prefix[:120]]
    assert [round(r.t, 6) for r in from_bag.timeline.records] == [round(f.frame.stamp, 6) for f in prefix[:120]]
    from ocular_skill.bag.common import BagError

    with pytest.raises(BagError, match=r"nothing\.mcap"):
        replay(tmp_path / "nothing.mcap")


def test_frames_without_truth_have_no_evaluation_and_bad_items_are_named():
    k = CameraIntrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)
    frames = [RGBDFrame(np.zeros((24, 32, 3), np.uint8), np.full((24, 32), 2.0, np.float32), k, i / 30)
              for i in range(5)]
    result = replay([(f, None) for f in frames[:3]] + frames[3:])
    assert result.frames == 5 and not result.has_truth and result.evaluation is None
    assert result.learned == [] and result.answers == [] and result.first_answer() is None
    assert {r.mode for r in result.timeline.records} == {"none"}  # nobody tracked
    with pytest.raises(TypeError, match="frame 1: expected a SessionFrame"):
        replay([frames[0], "frame"])
    with pytest.raises(TypeError, match="cannot read frames from int"):
        replay(42)


def test_a_synthetic_spec_sets_the_learning_script_and_the_labels():
    source = open_source({"objects": 2, "views": 3, "view_interval": 0.5})
    assert source.labels == ("red_box", "striped_can") and source.learning == (3, 0.5)
    assert open_source(RenderedSession(small_session(views=4))).learning == (4, 0.5)
    assert open_source([]).labels == () and open_source([]).learning is None


def test_values_an_earlier_tree_left_on_the_blackboard_are_not_read_as_this_trees():
    storage = py_trees.blackboard.Blackboard.storage
    storage["/ocular/decision"] = SimpleNamespace(label="stale", confidence=1.0)
    storage["/ocular/pending_label"] = "stale_name"
    k = CameraIntrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)
    frames = [RGBDFrame(np.zeros((24, 32, 3), np.uint8), np.ones((24, 32), np.float32), k, i / 30) for i in range(3)]
    result = replay(frames, lambda context: py_trees.behaviours.Success(name="Idle"))
    assert [r.fused for r in result.timeline.records] == [None, None, None]
    assert "/ocular/pending_label" not in storage


def test_a_second_replay_in_one_process_gives_the_first_ones_answer(ocular_session):
    # a replay's last (rate-limited) features_3d, left on the blackboard, was read by the next as its own at 1.13 s:
    # the Replayer clears the skill's keys before the setup, replay() after the run too
    storage = py_trees.blackboard.Blackboard.storage
    storage["/mine"] = "the user's own key"
    first = replay(ocular_session, until=2.0)
    assert "/ocular/features_3d" not in storage
    storage["/ocular/features_3d"] = SimpleNamespace(stamp=1.0)  # as another tree in this process would leave it
    second = replay(ocular_session, until=2.0)
    assert second.timeline.records == first.timeline.records and second.answers == first.answers
    assert storage["/mine"] == "the user's own key"  # only what the skill writes is cleared


def test_a_replay_keeps_an_input_key_the_user_set_in_the_skills_namespace(ocular_session):
    # trees/ocular_supervised.yaml learns only while /ocular/learning_enabled is true, set by a service, a GUI or a test
    supervised = Path(__file__).resolve().parent.parent / "trees" / "ocular_supervised.yaml"
    py_trees.blackboard.Blackboard.set("/ocular/learning_enabled", True)
    result = replay(ocular_session, supervised, until=10.0)
    assert result.learned and py_trees.blackboard.Blackboard.storage["/ocular/learning_enabled"] is True


# --- the driver's event hook ----------------------------------------------------------------------------------------


class Explodes(py_trees.behaviour.Behaviour):
    def update(self):
        raise RuntimeError("boom")


def test_the_driver_restores_the_event_hook_when_a_tick_or_the_setup_raises():
    k = CameraIntrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)
    frame = RGBDFrame(np.zeros((24, 32, 3), np.uint8), np.ones((24, 32), np.float32), k, 0.0)
    context = driver.replay_context()

    def hook(t, kind, data):
        pass

    context.event_hook = hook
    with pytest.raises(RuntimeError, match="boom"):
        driver.Replayer(Explodes(name="x"), context).run([SessionFrame(frame, None)])
    assert context.event_hook is hook

    class BadSetup(Explodes):
        def setup(self, **kwargs):
            raise OSError("no disk")

    with pytest.raises(driver.SetupError, match="no disk"):
        driver.Replayer(BadSetup(name="y"), context).run([SessionFrame(frame, None)])
    assert context.event_hook is hook


# --- the README example ---------------------------------------------------------------------------------------------


def test_the_readme_example_is_the_example_test_file():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Testing your own tree", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    example = next(b for b in blocks if "def test_" in b)
    assert example == (REPO / "tests" / "test_testing_example.py").read_text(encoding="utf-8")
