"""The ``ocular`` command line's answers to input a review found mishandled (review_cli, session r20): each a
one-line ``ocular: ...`` error with a non-zero exit, before anything runs, and nothing learned lost."""

from __future__ import annotations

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
                                   timeline=None)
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
