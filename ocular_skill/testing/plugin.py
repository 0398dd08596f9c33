"""pytest plugin of ocular_skill (entry point ``pytest11``: loaded in every pytest run once the package is
installed; ``-p no:ocular_skill`` turns it off).

Fixtures (all named ``ocular_*``, so they never shadow a project's own; a project's conftest or test module
fixture of the same name wins over these, as pytest resolves the nearest):

- ``ocular_store``: a fresh, empty :class:`~ocular_skill.store.ObjectStore` in the test's ``tmp_path``.
- ``ocular_clock``: a :class:`~ocular_skill.clock.ManualClock` at 0.
- ``ocular_session``: the small built-in synthetic session (:func:`ocular_skill.testing.small_session`) as a
  :class:`~ocular_skill.testing.RenderedSession`, one per test session: rendered once, on first use.
- ``ocular_blackboard``: py_trees' process-global blackboard, cleared before and after the test.
- ``ocular_bags``: the user's bags directory (``--ocular-bags DIR``, the ini key ``ocular_bags``, or the
  environment variable ``OCULAR_BAGS``); skips the test, saying why, when none is set or it does not exist.
- ``ocular_bag``: one bag of that directory; a test taking it runs once per bag (``*.mcap`` and ``*.db3`` files,
  rosbag2 directories, with or without ``metadata.yaml``), restricted to a glob with
  ``@pytest.mark.ocular_bags("kitchen_*")``.

Only the standard library and pytest are imported here; ocular_skill's modules (numpy, py_trees, OpenCV, ...)
load when a fixture is used.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

BAGS_OPTION = "--ocular-bags"
BAGS_INI = "ocular_bags"
BAGS_ENV = "OCULAR_BAGS"
BAGS_MARKER = "ocular_bags"


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("ocular_skill", "ocular_skill replay testing")
    group.addoption(BAGS_OPTION, dest="ocular_bags", default=None, metavar="DIR",
                    help=f"directory of your recorded bags for the ocular_bags / ocular_bag fixtures "
                         f"(else the ini key {BAGS_INI}, else ${BAGS_ENV})")
    parser.addini(BAGS_INI, "directory of recorded bags for ocular_bags / ocular_bag (relative to the rootdir)",
                  default="")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", f"{BAGS_MARKER}(pattern='*'): the test uses the user's bags directory ({BAGS_OPTION}); with "
                   "the ocular_bag fixture it runs once per bag matching the glob")
    given = config.getoption("ocular_bags")
    if given is not None and not Path(given).expanduser().is_dir():
        raise pytest.UsageError(f"{BAGS_OPTION} {given}: not a directory")


def bags_directory(config: pytest.Config) -> tuple[Path | None, str]:
    """The configured bags directory and where it came from; (None, why) when there is none."""
    given = config.getoption("ocular_bags")
    if given is not None:
        return Path(given).expanduser().resolve(), BAGS_OPTION
    ini = config.getini(BAGS_INI)
    if ini:
        return (config.rootpath / Path(ini).expanduser()).resolve(), f"ini {BAGS_INI}"
    env = os.environ.get(BAGS_ENV)
    if env:
        return Path(env).expanduser().resolve(), f"${BAGS_ENV}"
    return None, f"no bags directory given ({BAGS_OPTION} DIR, ini {BAGS_INI} or ${BAGS_ENV})"


STORAGE_SUFFIXES = (".mcap", ".db3")


def is_bag(path: Path) -> bool:
    """A rosbag2 bag, as the bag reader opens them: an ``.mcap`` or ``.db3`` file (not the storage file of a
    directory with ``metadata.yaml``), or a directory with ``metadata.yaml`` or with a storage file (a recording
    interrupted before rosbag2 wrote its ``metadata.yaml``)."""
    if path.is_file():
        return path.suffix in STORAGE_SUFFIXES and not (path.parent / "metadata.yaml").is_file()
    return path.is_dir() and ((path / "metadata.yaml").is_file()
                              or any(p.suffix in STORAGE_SUFFIXES and p.is_file() for p in path.iterdir()))


class BagDirectory:
    """The user's bags directory: ``path(name)`` for one bag (skips when absent), ``bags(pattern)`` for all."""

    def __init__(self, root: Path) -> None:
        self.root = root

    def path(self, *parts: str) -> Path:
        """A path inside the directory; skips the calling test, with the reason, when it does not exist."""
        path = self.root.joinpath(*parts)
        if not path.exists():
            pytest.skip(f"bag not available: {path}")
        return path

    def bags(self, pattern: str = "*") -> list[Path]:
        """The bags matching the glob ``pattern``, sorted."""
        return sorted(p for p in self.root.glob(pattern) if is_bag(p))

    def __repr__(self) -> str:
        return f"BagDirectory({str(self.root)!r})"


def _pattern(node: Any) -> str:
    """The glob of the closest ``ocular_bags`` marker, ``*`` without one."""
    marker = node.get_closest_marker(BAGS_MARKER)
    if marker is None:
        return "*"
    return str(marker.args[0] if marker.args else marker.kwargs.get("pattern", "*"))


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """A test taking ``ocular_bag`` runs once per bag; without bags once, and that run skips with the reason."""
    if "ocular_bag" not in metafunc.fixturenames:
        return
    root, why = bags_directory(metafunc.config)
    pattern = _pattern(metafunc.definition)
    if root is None or not root.is_dir():
        params: list[Any] = [f"skip: {why if root is None else f'bags directory {root} ({why}) does not exist'}"]
        ids = ["no-bags"]
    else:
        bags = sorted(p for p in root.glob(pattern) if is_bag(p))
        params = list(bags) or [f"skip: no bag matching {pattern!r} in {root}"]
        ids = [str(p.relative_to(root)) for p in bags] or ["no-bags"]
    metafunc.parametrize("ocular_bag", params, indirect=True, ids=ids)


@pytest.fixture
def ocular_bag(request: pytest.FixtureRequest) -> Path:
    """One bag of the user's bags directory (the test runs once per bag; see the module doc)."""
    param = getattr(request, "param", None)
    if isinstance(param, str) and param.startswith("skip: "):
        pytest.skip(param[len("skip: "):])
    if not isinstance(param, Path):
        pytest.skip("ocular_bag is parametrized by the plugin; it was requested indirectly here")
    return param


@pytest.fixture
def ocular_bags(request: pytest.FixtureRequest) -> BagDirectory:
    """The user's bags directory; skips the test with the reason when it is not set or does not exist."""
    root, why = bags_directory(request.config)
    if root is None:
        pytest.skip(why)
    if not root.is_dir():
        pytest.skip(f"bags directory {root} ({why}) does not exist")
    return BagDirectory(root)


@pytest.fixture
def ocular_store(tmp_path: Path) -> Any:
    """A fresh, empty object store in the test's temporary directory."""
    from ocular_skill.store import ObjectStore

    return ObjectStore(tmp_path / "ocular-objects")


@pytest.fixture
def ocular_clock() -> Any:
    """A ManualClock at 0: time moves only when the test sets or advances it."""
    from ocular_skill.clock import ManualClock

    return ManualClock()


@pytest.fixture(scope="session")
def ocular_session() -> Any:
    """The small built-in synthetic session, rendered once per test session on first use (module doc)."""
    from ocular_skill.testing.sessions import RenderedSession, small_session

    return RenderedSession(small_session())


@pytest.fixture
def ocular_blackboard() -> Iterator[Any]:
    """py_trees' blackboard (process-global), empty at the start of the test and cleared after it."""
    import py_trees

    py_trees.blackboard.Blackboard.clear()
    yield py_trees.blackboard.Blackboard
    py_trees.blackboard.Blackboard.clear()
