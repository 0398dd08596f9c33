"""Shared test setup: loopback-only DDS, the real-data location, and a fresh blackboard per test.

Strict behaviours (an unexpected exception inside a tick fails the test, ``OCULAR_STRICT=1`` in the environment so
the CLI subprocesses of the tests are strict too) come from ocular_skill's pytest plugin, as in a user's project;
``OCULAR_STRICT=0 pytest`` or ``--ocular-no-strict`` runs the suite with the production behaviour."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # DDS discovery must never leave loopback

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = Path(os.environ.get("OCULAR_SHARED_DATA", REPO.parent / "shared" / "data"))


def shared_path(*parts: str) -> Path:
    """A path inside ../shared/data; skips the calling test (with the reason) when it is absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"real data {path} is missing in CI: ../shared must be beside the clone")
        pytest.skip(f"real data not available: {path} (put ../shared/data beside the repository)")
    return path


@pytest.fixture
def shared_data() -> type:
    """Access to ../shared/data for tests marked ``shared_data``: ``shared_data.path('pcl', 'milk.pcd')``."""

    class _Shared:
        root = SHARED_DATA
        path = staticmethod(shared_path)

    return _Shared


@pytest.fixture(autouse=True)
def _clean_blackboard():
    """py_trees' blackboard is process-global: clear it around every test."""
    import py_trees

    py_trees.blackboard.Blackboard.enable_activity_stream(False)
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()
