"""``ocular_node`` (the console script) and repeated SIGINTs: the first starts the clean shutdown, the ones during it
are ignored (``kill -INT -- -PGID`` on ``timeout ... ocular_node`` delivers two: timeout forwards its own). A second
SIGINT raised KeyboardInterrupt inside the shutdown (a traceback, exit 130 or death by the signal)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels (rclpy) are not installed")

from ros_support import Process, venv_bin

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.mark.parametrize("signals", [1, 2, 150], ids=["once", "twice", "until_it_exits"])
def test_sigints_during_the_shutdown_are_ignored(tmp_path: Path, signals: int):
    """SIGINT every 20 ms, ``signals`` times or until the node exits: exit 0, no traceback, the store untouched."""
    store = tmp_path / "objects"
    store.mkdir()
    (store / "keep.txt").write_text("not an object")  # the store directory as the user left it
    node = Process([venv_bin("ocular_node"), "--ros-args", "-p", f"store.directory:={store}"], tmp_path / "node.log")
    try:
        assert node.wait_output("active: listening", 60.0), node.output()
        sent = 0
        while sent < signals and node.proc.poll() is None:
            node.proc.send_signal(signal.SIGINT)
            sent += 1
            time.sleep(0.02)
        code = node.proc.wait(20.0)
    finally:
        node.stop()
    out = node.output()
    assert code == 0, (sent, code, out)
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out
    assert sorted(p.name for p in store.iterdir()) == ["keep.txt"]
    if signals > 1:
        assert sent >= 2, "the node exited before a second SIGINT: the test proved nothing"


def test_a_sigint_between_the_node_start_and_the_spin_is_the_clean_shutdown(monkeypatch):
    """The test above once lost this race (CI at 6a8578d: exit -2, a KeyboardInterrupt traceback from creating the
    executor): the first SIGINT came once the node logged "active" but before the spin's try. Here the SIGINT lands
    exactly there, in process: main returns 0 and closes the node."""
    import types

    import ocular_skill.ros.node as node_mod

    closed: list[bool] = []

    class StartedNode:
        def close(self) -> None:
            closed.append(True)

    class SigintWhileCreated:
        def __init__(self, *args: object, **kwargs: object) -> None:
            raise KeyboardInterrupt  # what the SIGINT handler raises at that moment

    monkeypatch.setattr(node_mod, "OcularNode", StartedNode)
    monkeypatch.setattr(node_mod, "SingleThreadedExecutor", SigintWhileCreated)
    monkeypatch.setattr(node_mod, "_Interrupts", lambda: types.SimpleNamespace(stop=lambda: None, ignore=lambda: None))
    monkeypatch.setattr(node_mod.rclpy, "init", lambda **kwargs: None)
    monkeypatch.setattr(node_mod.rclpy, "try_shutdown", lambda: None)
    try:
        code = node_mod.main(["ocular_node"])
    except KeyboardInterrupt:  # out of main: the traceback and exit -2 of the lost race
        pytest.fail("the SIGINT's KeyboardInterrupt escaped main()")
    assert code == 0 and closed == [True]
