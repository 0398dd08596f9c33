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
  ``@pytest.mark.ocular_bags("kitchen_*")``. An entry that cannot be read (a disk's ``lost+found``) is no bag:
  it gives one skipped case naming it and why, instead of failing the collection.

Strict behaviours: for the whole run the plugin sets ``OCULAR_STRICT=1``
(:func:`ocular_skill.behaviours.base.is_strict`), so an unexpected exception inside an ocular behaviour's tick
(yours or the skill's) fails the test instead of becoming FAILURE with a logged warning, as it does on the
robot. Off with the ini key ``ocular_strict = false`` or ``--ocular-no-strict``; an ``OCULAR_STRICT`` already in
the environment, ``set_strict()`` and ``with strict_mode(False):`` (a test of the production behaviour) win. The
report header says which mode the run is in and where it came from (an ``OCULAR_STRICT`` from the environment is
named, with how to change it: the option does not override it).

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
STRICT_INI = "ocular_strict"
NO_STRICT_OPTION = "--ocular-no-strict"
STRICT_ENV = "OCULAR_STRICT"  # ocular_skill.behaviours.base.STRICT_ENV (not imported: this module stays light)
_STRICT_SET = pytest.StashKey[bool]()  # this run set STRICT_ENV, so it unsets it at the end


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("ocular_skill", "ocular_skill replay testing")
    group.addoption(BAGS_OPTION, dest="ocular_bags", default=None, metavar="DIR",
                    help=f"directory of your recorded bags for the ocular_bags / ocular_bag fixtures "
                         f"(else the ini key {BAGS_INI}, else ${BAGS_ENV})")
    parser.addini(BAGS_INI, "directory of recorded bags for ocular_bags / ocular_bag (relative to the rootdir)",
                  default="")
    group.addoption(NO_STRICT_OPTION, dest="ocular_no_strict", action="store_true", default=False,
                    help="run ocular behaviours in production mode: an exception in a tick becomes FAILURE "
                         f"instead of failing the test (also: ini {STRICT_INI} = false)")
    parser.addini(STRICT_INI, "an exception inside an ocular behaviour's tick fails the test (default true)",
                  type="bool", default=True)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", f"{BAGS_MARKER}(pattern='*'): the test uses the user's bags directory ({BAGS_OPTION}); with "
                   "the ocular_bag fixture it runs once per bag matching the glob")
    given = config.getoption("ocular_bags")
    if given is not None and not Path(given).expanduser().is_dir():
        raise pytest.UsageError(f"{BAGS_OPTION} {given}: not a directory")
    if strict_wanted(config) and STRICT_ENV not in os.environ:
        os.environ[STRICT_ENV] = "1"  # read at each exception: the CLI subprocesses a test starts are strict too
        config.stash[_STRICT_SET] = True


def strict_wanted(config: pytest.Config) -> bool:
    """Whether this run asks for strict behaviours (module doc): not ``--ocular-no-strict`` nor ini false."""
    return not config.getoption("ocular_no_strict") and bool(config.getini(STRICT_INI))


def pytest_unconfigure(config: pytest.Config) -> None:
    if config.stash.get(_STRICT_SET, False):
        os.environ.pop(STRICT_ENV, None)


def pytest_report_header(config: pytest.Config) -> str:
    """One line saying whether an exception inside an ocular behaviour's tick fails the test, why, and how to
    change it: an ``OCULAR_STRICT`` from the environment wins over the ini key and the option, so it is named."""
    value = os.environ.get(STRICT_ENV)
    strict = value is not None and value.strip().lower() in ("1", "true", "yes", "on")
    if config.stash.get(_STRICT_SET, False):
        why = f"{STRICT_ENV}={value} set for the run; production mode: ini {STRICT_INI} = false or {NO_STRICT_OPTION}"
    elif value is not None:
        asked = _opt_out(config)
        unless = f", over {asked}" if strict and asked else ""
        how = (f"; unset {STRICT_ENV} or set it to 0 for production mode" if strict
               else "" if asked else f"; unset {STRICT_ENV} for strict")
        why = f"{STRICT_ENV}={value} from the environment{unless}{how}"
    else:
        why = _opt_out(config) or f"{STRICT_ENV} unset"  # the latter: a conftest took it out after the plugin
    if strict:
        return f"ocular_skill: strict behaviours, an exception in a tick fails the test ({why})"
    return f"ocular_skill: production behaviours, an exception in a tick becomes FAILURE ({why})"


def _opt_out(config: pytest.Config) -> str:
    """What in this run asks for production mode (the option, the ini key), or '' when nothing does."""
    asked = [NO_STRICT_OPTION] if config.getoption("ocular_no_strict") else []
    if not config.getini(STRICT_INI):
        asked.append(f"ini {STRICT_INI} = false")
    return " and ".join(asked)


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
    interrupted before rosbag2 wrote its ``metadata.yaml``). An entry that cannot be read is not one."""
    try:
        return _is_bag(path)
    except OSError:
        return False


def _is_bag(path: Path) -> bool:
    """:func:`is_bag`, raising ``OSError`` for an entry it cannot read (a directory it may not list)."""
    if path.is_file():
        return path.suffix in STORAGE_SUFFIXES and not (path.parent / "metadata.yaml").is_file()
    return path.is_dir() and ((path / "metadata.yaml").is_file()
                              or any(p.suffix in STORAGE_SUFFIXES and p.is_file() for p in path.iterdir()))


def scan_bags(root: Path, pattern: str = "*") -> tuple[list[Path], list[tuple[Path, str]]]:
    """The bags under ``root`` matching the glob ``pattern``, sorted, and the entries that could not be read
    (path, why): a ``lost+found`` the user may not list is reported, not a reason to stop."""
    bags: list[Path] = []
    unreadable: list[tuple[Path, str]] = []
    try:
        with os.scandir(root):
            pass
    except OSError as exc:
        return [], [(root, exc.strerror or str(exc))]
    for path in sorted(root.glob(pattern)):
        try:
            if _is_bag(path):
                bags.append(path)
        except OSError as exc:
            unreadable.append((path, exc.strerror or str(exc)))
    return bags, unreadable


class BagDirectory:
    """The user's bags directory: ``path(name)`` for one bag (skips when absent), ``bags(pattern)`` for all."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.unreadable: list[tuple[Path, str]] = []
        """The entries the last :meth:`bags` could not read, with why (they are not listed as bags)."""

    def path(self, *parts: str) -> Path:
        """A path inside the directory; skips the calling test, with the reason, when it does not exist."""
        path = self.root.joinpath(*parts)
        if not path.exists():
            pytest.skip(f"bag not available: {path}")
        return path

    def bags(self, pattern: str = "*") -> list[Path]:
        """The bags matching the glob ``pattern``, sorted (entries it cannot read: :attr:`unreadable`)."""
        bags, self.unreadable = scan_bags(self.root, pattern)
        return bags

    def __repr__(self) -> str:
        return f"BagDirectory({str(self.root)!r})"


def _pattern(node: Any) -> str:
    """The glob of the closest ``ocular_bags`` marker, ``*`` without one."""
    marker = node.get_closest_marker(BAGS_MARKER)
    if marker is None:
        return "*"
    return str(marker.args[0] if marker.args else marker.kwargs.get("pattern", "*"))


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """A test taking ``ocular_bag`` runs once per bag; without bags once, and that run skips with the reason. Each
    entry that cannot be read adds a case that skips naming it (collection goes on)."""
    if "ocular_bag" not in metafunc.fixturenames:
        return
    root, why = bags_directory(metafunc.config)
    pattern = _pattern(metafunc.definition)
    if root is None or not root.is_dir():
        params: list[Any] = [f"skip: {why if root is None else f'bags directory {root} ({why}) does not exist'}"]
        ids = ["no-bags"]
    else:
        bags, unreadable = scan_bags(root, pattern)
        params = list(bags) or ([] if unreadable else [f"skip: no bag matching {pattern!r} in {root}"])
        ids = [str(p.relative_to(root)) for p in bags] or ([] if unreadable else ["no-bags"])
        for path, why in unreadable:
            params.append(f"skip: {path} cannot be read ({why}): not collected as a bag")
            ids.append(f"unreadable:{path.relative_to(root) if path != root else path.name}")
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
