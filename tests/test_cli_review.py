"""The ``ocular`` command line's answers to input a review found mishandled (review_cli, session r20): each a
one-line ``ocular: ...`` error with a non-zero exit, before anything runs, and nothing learned lost."""

from __future__ import annotations

from pathlib import Path

import pytest

import ocular_skill.cli as cli
from ocular_skill.cli import UserError
from ocular_skill.cli.replay import parse_labels


def run(capsys: pytest.CaptureFixture, *argv: object) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# -- #1 a name given twice in --labels: the second object learned replaced the first ------------------------
@pytest.mark.parametrize(("text", "words"), [
    ("a,a", "'a' is given twice"),
    ("a, b ,a", "'a' is given twice"),
    ("Cup,cup", "'Cup' and 'cup' are the same name"),
    ("\u00e9clair,e\u0301clair", "'\u00e9clair' and 'e\u0301clair' are the same name"),  # NFC and NFD
    ("STRASSE,stra\u00dfe", "are the same name"),  # case-folded as the store folds file names
])
def test_labels_naming_one_object_twice_are_refused(text, words):
    with pytest.raises(UserError, match=r"^--labels: ") as caught:
        parse_labels(text)
    assert words in str(caught.value) and "ignoring case" in str(caught.value)


def test_distinct_labels_are_kept_in_order_and_normalised():
    assert parse_labels("b, a,e\u0301clair") == ["b", "a", "\u00e9clair"]
    assert parse_labels("") == []


@pytest.mark.parametrize("command", ["demo", "replay"])
def test_duplicate_labels_stop_the_command_before_it_runs(capsys, tmp_path, command):
    store = tmp_path / "store"
    argv = [command] + ([tmp_path / "missing.mcap"] if command == "replay" else []) + [
        "--labels", "a,a", "--store", store, "--quiet", "--objects" if command == "demo" else "--speed",
        "2" if command == "demo" else "max"]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith("ocular: --labels: 'a' is given twice") and err.count("\n") == 1
    assert not store.exists()


# -- #3 an output path that cannot be written: a traceback after the whole run, the results unprinted --------
@pytest.fixture
def afile(tmp_path):
    path = tmp_path / "afile"
    path.write_text("x")
    return path


def test_output_paths_are_judged_without_creating_anything(tmp_path, afile):
    from ocular_skill.cli.outputs import check_output_directory, check_output_file, check_store_directory

    check_output_directory(tmp_path / "new" / "report", "--report")  # creatable
    check_output_directory(tmp_path, "--report")
    check_output_file(tmp_path / "new" / "x.json", "--json")
    check_output_file(afile, "--json")  # an existing file is overwritten
    check_store_directory(tmp_path / "store")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing made, no probe left
    for check, path, words in [
        (check_output_directory, afile, f"--report {afile}: exists and is not a directory"),
        (check_output_directory, afile / "sub", f"--report {afile / 'sub'}: cannot be created: {afile} is not a "
                                                "directory"),
        (check_output_file, tmp_path, f"--json {tmp_path}: is a directory; give a file name"),
        (check_output_file, afile / "x.json", f"--json {afile / 'x.json'}: cannot be created: {afile} is not a"),
        (lambda p, _: check_store_directory(p), afile / "store", f"--store {afile / 'store'}: cannot be created"),
    ]:
        with pytest.raises(UserError) as caught:
            check(path, "--json" if check is check_output_file else "--report")
        assert str(caught.value).startswith(words), str(caught.value)


@pytest.mark.skipif(not __import__("os").path.isdir("/proc/self"), reason="needs Linux /proc")
def test_an_output_in_a_directory_nothing_can_be_created_in_is_refused():
    from ocular_skill.cli.outputs import check_output_directory

    with pytest.raises(UserError, match=r"^--report /proc/rep: cannot write in /proc: "):
        check_output_directory(__import__("pathlib").Path("/proc/rep"), "--report")


@pytest.mark.parametrize("argv", [
    ["demo", "--objects", "1", "--views", "1", "--quiet", "--report", "{afile}"],
    ["demo", "--objects", "1", "--views", "1", "--quiet", "--store", "{afile}/store"],
    ["replay", "{tmp}/missing.mcap", "--report", "{afile}"],
    ["bench", "speed", "--frames", "60", "--objects", "10", "--json", "{tmp}"],
])
def test_unwritable_outputs_stop_the_command_before_it_runs(capsys, tmp_path, afile, argv):
    code, out, err = run(capsys, *(a.format(afile=afile, tmp=tmp_path) for a in argv))
    assert code == 2 and out == ""  # not even the demo's introduction
    assert err.startswith("ocular: --") and err.count("\n") == 1, err


def test_the_evaluation_is_printed_before_the_report_is_written(tmp_path, monkeypatch):
    """A write failing at the end (disk full) is one line, after the results."""
    import io
    import types

    import ocular_skill.cli.replay as replay

    def disk_full(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(replay, "format_report", lambda evaluation, report_dir: "THE EVALUATION")
    monkeypatch.setattr(replay, "write_report", disk_full)
    result = types.SimpleNamespace(frames=3, wall_seconds=1.0, fps=3.0, tree=None, evaluation=object(),
                                   timeline=None, exceptions={})
    out = io.StringIO()
    with pytest.raises(UserError, match=r"^--report .*rep: cannot write: \[Errno 28\] No space left on device$"):
        replay.finish(result, tmp_path / "rep", out=out)
    assert "THE EVALUATION" in out.getvalue()


def test_a_json_that_cannot_be_written_at_the_end_is_one_line(tmp_path, monkeypatch):
    from ocular_skill.cli.outputs import write_text

    path = tmp_path / "x.json"
    assert write_text("--json", path, "{}\n") == path and path.read_text() == "{}\n"
    monkeypatch.setattr(type(path), "write_text", lambda self, text: (_ for _ in ()).throw(OSError(28, "full")))
    with pytest.raises(UserError, match=r"^--json .*x\.json: cannot write: \[Errno 28\] full$"):
        write_text("--json", path, "{}\n")


# -- #4 / #5 Ctrl-C: while the parser imports the commands, during setup ------------------------------------
def test_choices_the_parser_offers_are_the_sources_own():
    from ocular_skill.cli import choices
    from ocular_skill.evaluation.accuracy_splits import PROTOCOLS
    from ocular_skill.perception.foreground import METHODS

    assert choices.PROTOCOLS == PROTOCOLS and choices.METHODS == METHODS


def test_ctrl_c_while_the_commands_are_imported_exits_130_without_a_traceback(capsys, monkeypatch):
    def interrupted_import():
        raise KeyboardInterrupt  # as in register_accuracy importing cv2, the first second of every command

    monkeypatch.setattr(cli, "build_parser", interrupted_import)
    code, out, err = run(capsys, "demo")
    assert (code, out, err) == (130, "", "ocular: interrupted\n")


def _fake_command(monkeypatch, func) -> None:
    """An ``ocular fake`` subcommand running ``func(args)``."""
    import sys
    import types

    def register(sub):
        sub.add_parser("fake").set_defaults(func=func)

    monkeypatch.setitem(sys.modules, "ocular_skill.cli.fake", types.SimpleNamespace(register=register))
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("fake",))


def test_ctrl_c_that_a_setup_reports_as_its_failure_is_an_interrupt(capsys, monkeypatch):
    """SIGINT landing in an extension module's import inside a behaviour's setup() surfaces as 'ImportError:
    initialization failed', which the replayer turns into SetupError and the command into a UserError: that
    was reported as 'ocular: setting up the tree failed: ...' with exit 2."""
    import os
    import signal
    import time

    def setup_cut_short(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:  # the handler runs at the next check; bounded all the same
                time.sleep(0.001)
        except BaseException:
            raise UserError("setting up the tree failed: ImportError: initialization failed") from None
        return 0

    _fake_command(monkeypatch, setup_cut_short)
    # SIGINT as in an interactive run: a suite started as a background job (`cmd &` in a script) inherits SIGINT
    # ignored, which main() rightly leaves alone; the test then saw no interrupt and exit 0 (twice this session)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        code, out, err = run(capsys, "fake")
        assert (code, out, err) == (130, "", "ocular: interrupted\n")
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_user_error_without_ctrl_c_is_still_one(capsys, monkeypatch):
    def bad(args):
        raise UserError("bad input")

    _fake_command(monkeypatch, bad)
    assert run(capsys, "fake") == (2, "", "ocular: bad input\n")


@pytest.mark.parametrize("delay", [0.3, 0.9, 1.6, 2.4])
def test_ctrl_c_at_any_time_of_a_real_demo_exits_130_without_a_traceback(tmp_path, delay):
    import os
    import signal
    import subprocess
    import sys
    import time

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from ocular_skill.cli import main; sys.exit(main(sys.argv[1:]))",
         "demo", "--objects", "1", "--views", "1", "--quiet", "--store", str(tmp_path / "s"),
         "--report", str(tmp_path / "r")],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(root)}, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err and err.startswith("ocular: interrupted"), err


# -- #6 run.sh ocular ARGS: relative paths resolved against the checkout, not the caller's directory -----------
def test_run_sh_runs_ocular_in_the_callers_directory(tmp_path):
    """run.sh in a stand-in checkout whose setup steps are all no-ops (stubbed tools, a matching stamp), its
    .venv/bin/ocular a stub printing where it runs and with what."""
    import hashlib
    import os
    import shutil
    import subprocess

    checkout, caller, tools = tmp_path / "checkout", tmp_path / "caller", tmp_path / "tools"
    for d in (checkout / ".venv" / "bin", caller / "work", tools):
        d.mkdir(parents=True)
    shutil.copy(Path(__file__).resolve().parents[1] / "run.sh", checkout / "run.sh")
    (checkout / "setup.py").write_text("# stand-in\n")
    (checkout / ".venv" / ".ocular-installed").write_text(hashlib.sha1(b"# stand-in\n").hexdigest() + "\n")

    def stub(path, body):
        path.write_text(f"#!/bin/sh\n{body}\n")
        path.chmod(0o755)

    stub(tools / "dpkg-query", "printf 'install ok installed'")
    stub(tools / "dot", "exit 0")
    stub(tools / "python3", "exit 0")  # the version and ensurepip checks
    stub(checkout / ".venv" / "bin" / "python", "exit 0")  # pip --version
    stub(checkout / ".venv" / "bin" / "ocular", 'echo "cwd=$(pwd) args=$*"')
    env = {**os.environ, "PATH": f"{tools}:/usr/bin:/bin", "PYTHON": str(tools / "python3")}
    for argv, words in ((["ocular", "objects", "list", "--store", "work/s"], "args=objects list --store work/s"),
                        (["demo", "--quiet"], "args=demo --quiet")):
        done = subprocess.run(["bash", str(checkout / "run.sh"), *argv], cwd=caller, env=env, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert done.stdout == f"cwd={caller} {words}\n"


# -- #7 Ctrl-C during demo, replay or play: a silent exit 130, no partial report -------------------------------
@pytest.fixture
def ctrl_c_at_frame(monkeypatch):
    """The demo's session, Ctrl-C raised as its frame ``n`` is due (set ``.n``)."""
    import types

    import ocular_skill.sim.session as sim_session

    when = types.SimpleNamespace(n=0)
    real = sim_session.generate_session

    def interrupted(*args, **kwargs):
        session = real(*args, **kwargs)
        frames = session.frames

        def then_ctrl_c():
            for i, frame in enumerate(frames()):
                if i == when.n:
                    raise KeyboardInterrupt
                yield frame

        session.frames = then_ctrl_c
        return session

    monkeypatch.setattr(sim_session, "generate_session", interrupted)
    return when


def test_ctrl_c_during_the_demo_says_where_and_what_is_kept_and_writes_a_partial_report(
        capsys, tmp_path, ctrl_c_at_frame):
    ctrl_c_at_frame.n = 150  # red_box is learned (1 view) by frame ~107
    store, report = tmp_path / "store", tmp_path / "report"
    code, out, err = run(capsys, "demo", "--objects", "2", "--views", "1", "--quiet", "--store", store,
                         "--report", report)
    assert code == 130
    assert err.startswith("ocular: interrupted after frame 150 of ") and err.count("\n") == 1, err
    assert f"; the 1 object(s) learned (red_box) are in {store}\n" in err
    assert [p.name for p in store.iterdir()] == ["red_box.npz"]
    assert "Partial report: the 150 frame(s) replayed before the interrupt." in out
    assert sorted(p.name for p in report.iterdir()) == ["confusion.png", "evaluation.json", "timeline.json",
                                                        "timeline.png"]
    import json
    assert len(json.loads((report / "timeline.json").read_text())["records"]) == 150


def test_ctrl_c_during_a_demo_with_a_temporary_store_says_it_is_discarded(capsys, tmp_path, ctrl_c_at_frame):
    ctrl_c_at_frame.n = 150
    code, _, err = run(capsys, "demo", "--objects", "2", "--views", "1", "--quiet", "--report", tmp_path / "r")
    assert code == 130
    assert err.endswith("; the 1 object(s) learned (red_box) were in a temporary store and are discarded "
                        "(--store DIR keeps them)\n"), err


def test_the_interrupted_line_names_a_learning_cycle_cut_short():
    import types

    from ocular_skill.cli.replay import interrupted_line

    def rec(t, learning=None, views=0):
        return types.SimpleNamespace(t=t, learning=learning, views=views)

    result = types.SimpleNamespace(frames=612, learned=["red_box", "striped_can"],
                                   timeline=types.SimpleNamespace(records=[rec(0.0), rec(20.37, "blue_ball", 4)]))
    line = interrupted_line(result, 1956, Path("work/s7"), store_kept=True)  # type: ignore[arg-type]
    assert line == ("ocular: interrupted after frame 612 of 1956 (20.4 s into the session); the 2 object(s) "
                    "learned (red_box, striped_can) are in work/s7; learning 'blue_ball' at 4 view(s) was cut "
                    "short: an object is stored only with all its views")
    result.learned = []
    assert interrupted_line(result, None, Path("s"), store_kept=False).startswith(
        "ocular: interrupted after frame 612 (20.4 s into the session); nothing was learned; learning 'blue_ball'")


def test_ctrl_c_during_play_says_how_far_it_got(capsys, monkeypatch, tmp_path):
    import contextlib
    import types

    play = pytest.importorskip("ocular_skill.ros.play")

    class Player:
        def __init__(self, *args, **kwargs):
            self.topics = ["/a"]
            self.stats = types.SimpleNamespace(skipped_topics={}, bag_seconds=65.0, published={"/a": 40, "/b": 20},
                                               passes=0, wall_seconds=0.0)

        def play(self):
            self.stats.wall_seconds = 2.04
            raise KeyboardInterrupt

        def close(self):
            pass

    monkeypatch.setattr(play, "BagPlayer", Player)
    monkeypatch.setattr(play, "player_node", contextlib.nullcontext)
    code, out, err = run(capsys, "play", tmp_path / "b.mcap", "--delay", "0")
    assert code == 130 and out.startswith("Playing ")
    assert err == "ocular: interrupted after 2.0 s of playing (pass 1): 60 message(s) published, the rest not\n"


# -- #9 removal hints that cannot be pasted: a space, a quote or a leading '-' in a file or store name ----------
@pytest.mark.parametrize("bad", ["bad file.npz", "caf\u00e9 \u2615.npz", "-rf.npz", "it's.npz"])
def test_the_removal_hint_is_a_command_that_removes_the_file(capsys, tmp_path, monkeypatch, bad):
    import re
    import shlex

    monkeypatch.setattr(cli, "SUBCOMMANDS", ("objects",))
    store = tmp_path / "my store"
    store.mkdir()
    (store / bad).write_bytes(b"garbage")
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "objects", "show", "--store", "my store", "--", bad[:-4])
    assert code == 2
    hint = re.search(r"remove it with `([^`]*)`", err).group(1)
    argv = shlex.split(hint)
    assert argv[:3] == ["ocular", "objects", "delete"]
    assert run(capsys, *argv[1:])[0] == 0
    assert not (store / bad).exists()


def test_the_list_hint_quotes_the_store(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("objects",))
    store = tmp_path / "my store"
    store.mkdir()
    (store / "bad.npz").write_bytes(b"garbage")
    code, out, _ = run(capsys, "objects", "list", "--store", store)
    assert code == 0 and f"`ocular objects delete FILE.npz --store '{store}'`" in out


# -- #10 a bag without the skeleton topic: the CLI's error recommended Python API arguments ---------------------
def test_replay_of_a_bag_without_its_skeleton_topic_names_the_cli_options(capsys, tmp_path):
    from ocular_skill.bag.common import BagTopics
    from ocular_skill.bag.writer import BagWriter
    from tests.test_bag import person, write_images

    with BagWriter(tmp_path / "bag", BagTopics(skeleton="/k4a/body_tracking_data")) as w:
        write_images(w, 1.0)
        w.write_skeletons([person(0)], 1.0)
    code, out, err = run(capsys, "replay", tmp_path / "bag", "--quiet")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "(did you mean '/k4a/body_tracking_data'? --skeleton-topic) (--skeleton-topic TOPIC names another; " \
           "--skeleton depth finds the person in the depth image instead); topics: " in err
    assert "require_skeleton" not in err and "BagTopics" not in err


# -- #13-#15 messages: demo's help and introduction, a config's store, play's flags, plurals, wide names ---------
def test_demo_help_states_its_own_defaults(capsys):
    for argv, words in ((["demo", "--help"], ["default: the session's object names", "default: ocular-demo-report"]),
                        (["replay", "--help"], ["default: object_1, object_2", "default: none: no report files"])):
        with pytest.raises(SystemExit):
            cli.main(argv)
        text = " ".join(capsys.readouterr().out.split())
        assert all(w in text for w in words), (argv, text)


def test_demo_with_a_tree_that_is_not_there_prints_no_introduction(capsys, tmp_path):
    code, out, err = run(capsys, "demo", "--objects", "1", "--views", "1", "--quiet", "--tree", tmp_path / "no.yaml",
                         "--report", tmp_path / "r")
    assert code == 2 and out == "" and "tree file not found" in err and err.count("\n") == 1


def test_a_store_directory_from_the_config_is_said_to_be_unused(capsys, tmp_path):
    import argparse
    import dataclasses

    from ocular_skill.cli.replay import check_outputs
    from ocular_skill.config import OcularConfig

    config = OcularConfig()
    config = dataclasses.replace(config, store=dataclasses.replace(config.store, directory=str(tmp_path / "cfg")))
    check_outputs(argparse.Namespace(report=None, store=None), config)
    assert capsys.readouterr().err == (
        f"ocular: note: store.directory from --config ({tmp_path / 'cfg'}) is not used: this run learns into a fresh "
        "temporary store; pass --store DIR to learn into that one\n")
    check_outputs(argparse.Namespace(report=None, store=tmp_path / "s"), config)
    check_outputs(argparse.Namespace(report=None, store=None), OcularConfig())
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(("argv", "words"), [
    (["--rate", "0"], "ocular: --rate: play rate must be a finite number > 0, got 0.0\n"),
    (["--rate", "nan"], "ocular: --rate: play rate must be a finite number > 0, got nan\n"),
    (["--clock-hz", "-1"], "ocular: --clock-hz: clock rate must be a finite number of Hz > 0, got -1.0\n"),
    (["--qos-depth", "0"], "ocular: --qos-depth: QoS depth must be >= 1, got 0\n"),
])
def test_play_names_the_flag_it_refuses(capsys, tmp_path, argv, words):
    pytest.importorskip("ocular_skill.ros.play")
    assert run(capsys, "play", tmp_path / "b.mcap", *argv) == (2, "", words)


def test_counts_of_one_are_singular():
    from ocular_skill.cli.synth import _n

    assert (_n(1, "object"), _n(1, "view"), _n(3, "object")) == ("1 object", "1 view", "3 objects")


def test_objects_list_aligns_wide_names(capsys, tmp_path, monkeypatch):
    import numpy as np

    from ocular_skill.store import ObjectModel, ObjectStore
    from ocular_skill.types import ViewDescriptors

    monkeypatch.setattr(cli, "SUBCOMMANDS", ("objects",))
    rng = np.random.default_rng(0)
    view = ViewDescriptors(orb=rng.integers(0, 256, (4, 32), dtype=np.uint8), colour=np.full(128, 1 / 128, np.float32),
                           shape=rng.random((2, 33)).astype(np.float32), shape_kind="fpfh", n_points=9, stamp=1.0)
    s = ObjectStore(tmp_path)
    for name in ("caf\u00e9 \u2615", "cup", "e\u0301clair"):
        s.commit(ObjectModel(name, views=[view]))
    _, out, _ = run(capsys, "objects", "list", "--store", tmp_path)
    rows = [line for line in out.splitlines()[1:]]
    import unicodedata
    ends = {sum(2 if unicodedata.east_asian_width(c) in "WF" else 1 for c in row.split("  1  ")[0]) for row in rows[1:]}
    assert len(ends) == 1, rows  # the VIEWS column starts at one terminal column on every row


def test_a_label_naming_an_object_in_the_store_is_noted(capsys, tmp_path):
    from ocular_skill.cli.replay import note_relearned

    (tmp_path / "cup.npz").write_bytes(b"")
    note_relearned(["box", "cup"], tmp_path)
    note_relearned(["cup"], None)  # a temporary store: nothing to replace
    assert capsys.readouterr().err == (f"ocular: note: --labels 'cup' is an object in {tmp_path} already: learning "
                                       "it replaces that object\n")


def test_a_partial_report_that_cannot_be_written_says_so_after_ctrl_c(capsys, tmp_path, ctrl_c_at_frame):
    """After Ctrl-C main() reports only the interrupt, so the partial report's write error is said where it happens
    (final review r20 #2: 'Report files in ...' and nothing written, without a word)."""
    ctrl_c_at_frame.n = 150
    report = tmp_path / "report"
    (report / "timeline.json").mkdir(parents=True)  # the file cannot be written there
    code, _, err = run(capsys, "demo", "--objects", "2", "--views", "1", "--quiet", "--report", report)
    assert code == 130
    assert f"ocular: --report {report}: cannot write" in err, err


def test_the_relearning_note_says_where_the_name_came_from(capsys, tmp_path):
    from ocular_skill.cli.replay import note_relearned

    (tmp_path / "red_box.npz").write_bytes(b"")
    note_relearned(["red_box"], tmp_path, "the session's name")  # the demo without --labels
    assert capsys.readouterr().err.startswith("ocular: note: the session's name 'red_box' is an object in ")


def test_the_setup_can_leave_its_background_work_to_the_next_call(tmp_path):
    """The CLI sets the tree up with Ctrl-C held back and waits for the store calibration after, where Ctrl-C goes
    through (final review r20 #1: a 40-object store held an interrupt back for 10 s)."""
    from ocular_skill.replay.driver import Replayer, make_tree, replay_context
    from ocular_skill.store import ObjectStore

    class Work:
        settled = 0

        def settle(self, timeout):
            self.settled += 1
            return True

    context = replay_context(store=ObjectStore(tmp_path))
    replayer = Replayer(make_tree(None, context), context)
    work = Work()
    context.background.append(work)
    replayer.set_up(settle=False)
    assert work.settled == 0
    replayer.set_up()
    replayer.set_up()
    assert work.settled == 1
