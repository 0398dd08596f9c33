"""``ocular objects list|show|delete|delete-view`` through ``ocular_skill.cli.main``."""

from __future__ import annotations

import numpy as np
import pytest

import ocular_skill.cli as cli
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import ViewDescriptors


@pytest.fixture(autouse=True)
def _only_objects(monkeypatch):
    """Build the parser with just this subcommand, so these tests do not depend on the other subcommands."""
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("objects",))


def view(rng, n_orb: int, n_shape: int = 20, n_points: int = 300) -> ViewDescriptors:
    colour = np.zeros(128, np.float32)
    colour[:10] = 0.1
    return ViewDescriptors(orb=rng.integers(0, 256, (n_orb, 32), dtype=np.uint8), colour=colour,
                           shape=rng.random((n_shape, 33)).astype(np.float32), shape_kind="fpfh",
                           n_points=n_points, stamp=1.5)


@pytest.fixture
def store_dir(tmp_path):
    rng = np.random.default_rng(3)
    d = tmp_path / "objects"
    s = ObjectStore(d, now=lambda: "2024-05-01T12:00:00+00:00")
    s.commit(ObjectModel("milk", views=[view(rng, 100), view(rng, 50), view(rng, 0, n_shape=0)],
                         params={"orb": {"nfeatures": 500}}))
    s.commit(ObjectModel("cup", views=[view(rng, 10)]))
    return d


def run(capsys, *argv) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_list(capsys, store_dir):
    code, out, _ = run(capsys, "objects", "list", "--store", str(store_dir))
    assert code == 0
    lines = out.splitlines()
    assert "2 object(s)" in lines[0] and str(store_dir) in lines[0]
    rows = {line.split()[0]: line.split() for line in lines[2:]}
    assert rows["milk"][1:] == ["3", "50.0", "2024-05-01T12:00:00+00:00"]
    assert rows["cup"][1:3] == ["1", "10.0"]
    assert "skipped" not in out


def test_list_names_skipped_files(capsys, store_dir):
    (store_dir / "broken.npz").write_bytes(b"garbage")
    code, out, _ = run(capsys, "objects", "list", "--store", str(store_dir))
    assert code == 0
    assert "milk" in out and "cup" in out
    assert f"{store_dir / 'broken.npz'}: not an .npz archive" in out


def test_list_missing_store_is_empty(capsys, tmp_path):
    code, out, _ = run(capsys, "objects", "list", "--store", str(tmp_path / "nowhere"))
    assert code == 0
    assert "no objects" in out and "does not exist yet" in out
    assert not (tmp_path / "nowhere").exists()


def test_show(capsys, store_dir):
    code, out, _ = run(capsys, "objects", "show", "milk", "--store", str(store_dir))
    assert code == 0
    assert "object   milk" in out and str(store_dir / "milk.npz") in out
    assert "created  2024-05-01T12:00:00+00:00" in out and "params   orb.nfeatures = 500" in out
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert [r[:2] for r in rows] == [["0", "100"], ["1", "50"], ["2", "0"]]
    assert rows[0][2:7] == ["128", "(10", "used)", "20", "fpfh"] and rows[0][7] == "300"
    assert rows[2][5:7] == ["0", "fpfh"]


def test_delete_and_delete_view(capsys, store_dir):
    code, out, _ = run(capsys, "objects", "delete-view", "milk", "0", "--store", str(store_dir))
    assert code == 0 and "2 view(s) left" in out
    assert [v.n_keypoints for v in ObjectStore(store_dir).get("milk").views] == [50, 0]
    code, out, _ = run(capsys, "objects", "delete", "cup", "--store", str(store_dir))
    assert code == 0 and "deleted object 'cup'" in out
    assert not (store_dir / "cup.npz").exists()
    assert ObjectStore(store_dir).names() == ["milk"]


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["delete", "pan"], "no object 'pan'"),
        (["show", "pan"], "no object 'pan'"),
        (["delete-view", "pan", "0"], "no object 'pan'"),
        (["delete-view", "milk", "3"], "valid: 0..2"),
        (["delete-view", "milk", "-1"], "valid: 0..2"),
        (["delete", "../x"], "path separator"),
    ],
)
def test_user_errors_exit_2_with_a_message(capsys, store_dir, argv, words):
    before = sorted(p.read_bytes() for p in store_dir.iterdir())
    code, out, err = run(capsys, "objects", *argv, "--store", str(store_dir))
    assert code == 2
    assert err.startswith("ocular: ") and words in err and out == ""
    assert sorted(p.read_bytes() for p in store_dir.iterdir()) == before


def test_show_of_a_skipped_file_says_why(capsys, store_dir):
    (store_dir / "pan.npz").write_bytes(b"garbage")
    code, _, err = run(capsys, "objects", "show", "pan", "--store", str(store_dir))
    assert code == 2 and "could not be read" in err and "pan.npz" in err


def test_store_that_is_a_file_is_a_user_error(capsys, tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    code, _, err = run(capsys, "objects", "list", "--store", str(f))
    assert code == 2 and "not a directory" in err


def test_store_option_defaults_to_the_config_directory(capsys):
    from ocular_skill.config import StoreConfig

    args = cli.build_parser().parse_args(["objects", "list"])
    assert args.store == StoreConfig().directory
    with pytest.raises(SystemExit):
        cli.main(["objects", "list", "--help"])
    assert StoreConfig().directory in capsys.readouterr().out


def test_missing_action_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["objects"])
    assert exc.value.code == 2


def test_a_skipped_directory_is_left_to_the_user(capsys, store_dir):
    """A directory named like an object file is skipped; the suggestion is to remove it by hand (``objects
    delete`` cannot, and never removes a directory), and ``delete`` refuses it with exit 2, keeping its files."""
    sub = store_dir / "sub.npz"
    sub.mkdir()
    (sub / "keep.txt").write_text("x")
    code, out, _ = run(capsys, "objects", "list", "--store", str(store_dir))
    assert code == 0
    assert f"{sub}: not a regular file (a directory, which ocular never deletes: move it out of the store or " \
           "remove it by hand)" in out
    assert "objects delete FILE.npz" not in out  # no readable-file hint when only a directory was skipped
    for argv in (["delete", "sub.npz"], ["delete", "sub"], ["show", "sub"]):
        code, out, err = run(capsys, "objects", *argv, "--store", str(store_dir))
        assert code == 2 and out == "" and err.count("\n") == 1, argv
        assert "a directory, which ocular never deletes" in err and "objects delete" not in err, argv
    assert (sub / "keep.txt").read_text() == "x"
    (store_dir / "broken.npz").write_bytes(b"garbage")  # a file and a directory: the delete hint is for files
    code, out, _ = run(capsys, "objects", "list", "--store", str(store_dir))
    assert "(remove a skipped file with `ocular objects delete FILE.npz" in out
    code, out, _ = run(capsys, "objects", "delete", "broken.npz", "--store", str(store_dir))
    assert code == 0 and not (store_dir / "broken.npz").exists() and sub.is_dir()
