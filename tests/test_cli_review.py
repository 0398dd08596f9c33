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
