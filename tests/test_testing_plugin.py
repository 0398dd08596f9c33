"""The pytest plugin (entry point pytest11): installed, cheap to load, fixtures that yield to a project's own, the
bags directory option / ini key / environment variable and the per-bag parametrisation (an unreadable entry
named, not fatal), strict behaviours unless production mode is asked for."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ocular_skill.clock import ManualClock
from ocular_skill.store import ObjectStore
from ocular_skill.testing import RenderedSession

pytest_plugins = ["pytester"]

NO_OTHERS = ("-p", "no:dash", "-p", "no:hypothesispytest", "-p", "no:cacheprovider")
"""Other packages' plugins, off in the inner runs: each in-process run re-imports hypothesis with assertion
rewriting (3-4 s a run here)."""


def test_the_plugin_is_installed_and_loads_nothing_heavy():
    code = textwrap.dedent("""
        import importlib.metadata, sys
        (ep,) = [e for e in importlib.metadata.entry_points(group="pytest11") if e.name == "ocular_skill"]
        ep.load()
        print(ep.value, [m for m in ("numpy", "py_trees", "cv2", "open3d", "ocular_skill.config") if m in sys.modules])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["ocular_skill.testing.plugin", "[]"]


def test_the_fixtures(ocular_store, ocular_clock, ocular_session, ocular_blackboard, tmp_path):
    assert isinstance(ocular_store, ObjectStore) and ocular_store.names() == []
    assert ocular_store.directory.parent == tmp_path
    assert isinstance(ocular_clock, ManualClock) and ocular_clock.now() == 0.0
    assert isinstance(ocular_session, RenderedSession) and ocular_session.object_names == ("red_box",)
    assert (ocular_session.views, ocular_session.view_interval, len(ocular_session)) == (2, 0.5, 768)
    ocular_blackboard.storage["/x"] = 1
    assert ocular_blackboard.storage == {"/x": 1}


SESSION_TESTS = """
seen = []

def test_one(ocular_session):
    seen.append(ocular_session)

def test_two(ocular_session):
    seen.append(ocular_session)
    assert seen[0] is seen[1]  # one per test session, so suites render it once
"""

BAG_TESTS = """
import pytest

def test_each(ocular_bag):
    assert ocular_bag.name in ("a.mcap", "b_dir")

@pytest.mark.ocular_bags("a*")
def test_some(ocular_bag):
    assert ocular_bag.name == "a.mcap"

def test_dir(ocular_bags):
    assert [p.name for p in ocular_bags.bags()] == ["a.mcap", "b_dir"]
    ocular_bags.path("missing.mcap")
"""


@pytest.fixture
def project(pytester):
    """A user's project: a bags directory, tests of the bag and session fixtures, and a conftest fixture named
    like one of the plugin's."""
    root = pytester.mkdir("bags")
    (root / "a.mcap").write_bytes(b"")
    (root / "b_dir").mkdir()
    (root / "b_dir" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (root / "notes.txt").write_text("not a bag")
    (root / "c_dir").mkdir()  # a directory without metadata.yaml is no bag
    pytester.makepyfile(test_bags=BAG_TESTS, test_session=SESSION_TESTS,
                        test_mine="def test_mine(ocular_store, ocular_clock):\n    assert ocular_store == 'mine'\n")
    pytester.makeconftest("import pytest\n\n@pytest.fixture\ndef ocular_store():\n    return 'mine'\n")
    return root


def test_in_a_project_bags_run_once_each_the_session_is_shared_and_own_fixtures_win(pytester, project):
    result = pytester.runpytest(*NO_OTHERS, "--ocular-bags", str(project), "-v", "-rs")
    result.assert_outcomes(passed=6, skipped=1)
    result.stdout.fnmatch_lines(["*test_each?a.mcap? PASSED*", "*test_each?b_dir? PASSED*",
                                 "*test_some?a.mcap? PASSED*", "*bag not available*missing.mcap*"])
    result = pytester.runpytest(*NO_OTHERS, "-p", "no:ocular_skill")  # the plugin turned off
    result.assert_outcomes(errors=6)
    result.stdout.fnmatch_lines(["*fixture 'ocular_clock' not found*"])


def test_the_bags_directory_from_the_ini_or_the_environment_or_skips_saying_why(pytester, project, monkeypatch):
    monkeypatch.delenv("OCULAR_BAGS", raising=False)
    pytester.makeini("[pytest]\nocular_bags = bags\n")
    pytester.runpytest(*NO_OTHERS).assert_outcomes(passed=6, skipped=1)
    pytester.makeini("[pytest]\n")
    monkeypatch.setenv("OCULAR_BAGS", str(project / "elsewhere"))
    result = pytester.runpytest(*NO_OTHERS, "-rs")
    result.assert_outcomes(passed=3, skipped=3)
    result.stdout.fnmatch_lines(["*elsewhere*does not exist*"])
    monkeypatch.delenv("OCULAR_BAGS")
    result = pytester.runpytest(*NO_OTHERS, "-rs")
    result.assert_outcomes(passed=3, skipped=3)
    result.stdout.fnmatch_lines(["*no bags directory given (--ocular-bags DIR*"])
    result = pytester.runpytest(*NO_OTHERS, "--ocular-bags", str(project / "typo"))
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*--ocular-bags*typo: not a directory*"])


STRICT_TESTS = '''
import numpy as np
from py_trees.common import Status

from ocular_skill.behaviours.base import OcularBehaviour
from ocular_skill.testing import replay
from ocular_skill.types import CameraIntrinsics, RGBDFrame


class Announce(OcularBehaviour):
    """A user's behaviour with a bug: a KeyError on every tick."""

    def step(self):
        return Status.SUCCESS if {}["typo"] else Status.FAILURE


def test_mine():
    k = CameraIntrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)
    frames = [RGBDFrame(np.zeros((24, 32, 3), np.uint8), np.ones((24, 32), np.float32), k, i / 30) for i in range(3)]
    assert replay(frames, lambda context: Announce(context=context)).frames == 3
'''


def test_an_exception_in_a_users_behaviour_fails_the_test_unless_production_mode_is_asked_for(pytester, monkeypatch):
    monkeypatch.delenv("OCULAR_STRICT", raising=False)  # as in a user's shell (this run's plugin set it)
    pytester.makepyfile(test_strict=STRICT_TESTS)
    result = pytester.runpytest(*NO_OTHERS)
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["ocular_skill: strict behaviours, an exception in a tick fails the test*",
                                 "*KeyError: 'typo'*"])
    assert "OCULAR_STRICT" not in os.environ  # the run's setting went with it
    result = pytester.runpytest(*NO_OTHERS, "--ocular-no-strict")
    result.assert_outcomes(passed=1)
    result.stdout.fnmatch_lines(["ocular_skill: production behaviours, an exception in a tick becomes FAILURE*"])
    pytester.makeini("[pytest]\nocular_strict = false\n")
    pytester.runpytest(*NO_OTHERS).assert_outcomes(passed=1)
    monkeypatch.setenv("OCULAR_STRICT", "1")  # the environment wins over the ini
    pytester.runpytest(*NO_OTHERS).assert_outcomes(failed=1)


def test_the_header_says_where_strict_mode_came_from_and_an_environment_variable_wins_over_the_option(pytester,
                                                                                                    monkeypatch):
    pytester.makepyfile(test_strict=STRICT_TESTS)
    monkeypatch.setenv("OCULAR_STRICT", "1")
    result = pytester.runpytest(*NO_OTHERS, "--ocular-no-strict")
    result.assert_outcomes(failed=1)  # the environment wins: the header must not offer the option as the way out
    result.stdout.fnmatch_lines(["ocular_skill: strict behaviours, an exception in a tick fails the test "
                                 "(OCULAR_STRICT=1 from the environment, over --ocular-no-strict; "
                                 "unset OCULAR_STRICT or set it to 0 for production mode)"])
    monkeypatch.setenv("OCULAR_STRICT", "0")
    result = pytester.runpytest(*NO_OTHERS)
    result.assert_outcomes(passed=1)
    result.stdout.fnmatch_lines(["ocular_skill: production behaviours, an exception in a tick becomes FAILURE "
                                 "(OCULAR_STRICT=0 from the environment; unset OCULAR_STRICT for strict)"])
    monkeypatch.delenv("OCULAR_STRICT")
    result = pytester.runpytest(*NO_OTHERS)
    result.stdout.fnmatch_lines(["ocular_skill: strict behaviours, * (OCULAR_STRICT=1 set for the run; "
                                 "production mode: ini ocular_strict = false or --ocular-no-strict)"])
    result = pytester.runpytest(*NO_OTHERS, "--ocular-no-strict")
    result.stdout.fnmatch_lines(["ocular_skill: production behaviours, * (--ocular-no-strict)"])


def test_this_suite_and_its_subprocesses_are_strict_through_the_plugin_alone():
    """tests/conftest.py no longer sets OCULAR_STRICT: the plugin does, as in a user's project."""
    from ocular_skill.behaviours.base import is_strict

    code = ("import os; from ocular_skill.behaviours.base import is_strict; "
            "print(os.environ['OCULAR_STRICT'], is_strict())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert is_strict() and out == ["1", "True"]


UNREADABLE_TEST = """
def test_listed(ocular_bags):
    assert [p.name for p in ocular_bags.bags()] == ["a.mcap", "b_dir"]
    assert [(p.name, why) for p, why in ocular_bags.unreadable] == [("lost+found", "Permission denied")]
"""


def test_an_unreadable_entry_of_the_bags_directory_is_named_not_an_interrupted_collection(pytester, project,
                                                                                          monkeypatch):
    (project / "lost+found").mkdir()  # mode 000 on a disk; root reads it anyway, so the refusal is simulated
    denied = project / "lost+found"
    real_iterdir, real_is_file = Path.iterdir, Path.is_file

    def iterdir(self):
        if self == denied:
            raise PermissionError(13, "Permission denied", str(self))
        return real_iterdir(self)

    def is_file(self):
        if self.parent == denied:
            raise PermissionError(13, "Permission denied", str(self))
        return real_is_file(self)

    monkeypatch.setattr(Path, "iterdir", iterdir)
    monkeypatch.setattr(Path, "is_file", is_file)
    pytester.makepyfile(test_listed=UNREADABLE_TEST)
    # the files named: pytest's own walk of the rootdir would stop at lost+found, which holds no test
    result = pytester.runpytest(*NO_OTHERS, "--ocular-bags", str(project), "-v", "-rs", "test_bags.py",
                                "test_listed.py")
    result.assert_outcomes(passed=4, skipped=2)
    result.stdout.fnmatch_lines(["*test_each?unreadable:lost+found? SKIPPED*",
                                 "*lost+found cannot be read (Permission denied): not collected as a bag*"])
