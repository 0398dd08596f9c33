"""review_cli (session r20) fixes whose call sites are in cli/bench_accuracy.py and cli/tree.py: output paths
checked before the run (#3), a parser built without OpenCV (#4), --cache with --no-cache refused (#12), and
tree render to an unwritable path not blamed on graphviz (#8)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import ocular_skill.cli as cli

ROOT = Path(__file__).resolve().parents[1]
TREE = ROOT / "trees" / "ocular.yaml"


def run(capsys: pytest.CaptureFixture, *argv: object) -> tuple[int, str, str]:
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's usage errors
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def afile(tmp_path):
    path = tmp_path / "afile"
    path.write_text("x")
    return path


def test_ocular_help_imports_no_opencv():
    code = ("import sys\nfrom ocular_skill.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('cv2' in sys.modules, 'open3d' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT.parent, env={**os.environ, "PYTHONPATH": str(ROOT)},
                          capture_output=True, text=True, timeout=60)
    assert done.stdout.splitlines()[-1] == "False False", done.stderr


@pytest.mark.parametrize(("option", "path", "words"), [
    ("--json", "{tmp}", "ocular: --json {tmp}: is a directory; give a file name"),
    ("--json", "{afile}/x.json", "ocular: --json {afile}/x.json: cannot be created: {afile} is not a directory"),
    ("--plots", "{afile}", "ocular: --plots {afile}: exists and is not a directory"),
])
def test_bench_accuracy_refuses_unwritable_outputs_before_it_runs(capsys, tmp_path, afile, option, path, words):
    fill = {"tmp": tmp_path, "afile": afile}
    code, out, err = run(capsys, "bench", "accuracy", "--dataset", tmp_path / "no-dataset", "--views", "1",
                         option, path.format(**fill))
    assert code == 2 and out == "" and err.startswith(words.format(**fill)) and err.count("\n") == 1, err


def test_bench_accuracy_refuses_cache_with_no_cache(capsys, tmp_path):
    code, _, err = run(capsys, "bench", "accuracy", "--dataset", tmp_path, "--no-cache", "--cache", tmp_path / "c")
    assert code == 2 and "argument --cache: not allowed with argument --no-cache" in err


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")
@pytest.mark.parametrize("name", ["x.svg", "x.dot"])
def test_tree_render_to_an_unwritable_path_says_so(capsys, name):
    code, out, err = run(capsys, "tree", "render", TREE, "-o", f"/proc/{name}")
    assert code == 2 and out == ""
    assert err.startswith(f"ocular: -o /proc/{name}: cannot write in /proc") and "graphviz" not in err, err
