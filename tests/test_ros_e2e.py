"""End to end, three processes: the node (``ocular_node``), ``ocular play`` of a small synthetic bag with
``/clock``, and a listener here. The node learns the bag's object under the name sent on ``~/label`` and then
names it on ``~/object``; ``~/forget`` removes an object and ``~/list`` shows it gone; a parameter file takes
effect; a bad parameter value fails configure naming it; SIGINT leaves the store loadable. Loopback only, every
wait bounded."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from ros_support import DOMAIN_ID, Process, small_bag, spin_until, venv_bin  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from ocular_skill.store import ObjectStore  # noqa: E402

# Real-time ROS processes: their timing depends on the machine's load, so a run is retried twice before it fails.
pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.flaky(reruns=2)]


class Listener:
    """The test's node: what the ocular node says, and its inputs."""

    def __init__(self) -> None:
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node("ocular_e2e_listener", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.objects: list[str] = []
        self.events: list[dict] = []
        self.diagnostics: list[Any] = []
        self.node.create_subscription(String, "/ocular/object", lambda m: self.objects.append(m.data), 100)
        self.node.create_subscription(String, "/ocular/event", lambda m: self.events.append(json.loads(m.data)), 100)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 20)
        self.label = self.node.create_publisher(String, "/ocular/label", 10)
        self.forget = self.node.create_publisher(String, "/ocular/forget", 10)

    def spin(self, condition: Any, timeout: float) -> bool:
        return spin_until(self.executor, condition, timeout, step=0.05)

    def events_of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["event"] == kind]

    def list_objects(self) -> list[dict]:
        client = self.node.create_client(Trigger, "/ocular/list")
        try:
            assert self.spin(client.service_is_ready, 10.0), "~/list is not offered"
            future = client.call_async(Trigger.Request())
            assert self.spin(future.done, 10.0), "~/list did not answer"
            assert future.result().success
            return json.loads(future.result().message)
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def listener() -> Any:
    ear = Listener()
    yield ear
    ear.close()


def _params(path: Path, store: Path) -> Path:
    path.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                    f"    learning:\n      views: 2\n    store:\n      directory: \"{store}\"\n")
    return path


def test_node_learns_names_forgets_and_survives_sigint(tmp_path, listener):
    bag = small_bag()
    store_dir = tmp_path / "objects"
    ObjectStore(store_dir).create("ball")  # something to forget
    params = _params(tmp_path / "params.yaml", store_dir)
    node = Process([venv_bin("ocular_node"), "--ros-args", "--params-file", str(params)], tmp_path / "node.log")
    play = None
    try:
        # active = subscribed to ~/label (created at configure) and listening to the camera topics
        assert listener.spin(lambda: listener.label.get_subscription_count() > 0, 60.0), node.output()
        assert node.wait_output("active: listening", 30.0), node.output()
        listener.label.publish(String(data="teapot"))
        assert node.wait_output("will be called 'teapot'", 10.0), node.output()
        play = Process([venv_bin("ocular"), "play", str(bag), "--clock", "--delay", "1"], tmp_path / "play.log")
        assert listener.spin(lambda: play.proc.poll() is not None, 90.0), "ocular play did not finish"
        assert play.proc.returncode == 0, play.output()
        listener.spin(lambda: False, 1.0)  # the last answers and diagnostics

        learned = listener.events_of("learn_finished")
        assert [e["name"] for e in learned] == ["teapot"], (listener.events, node.output())
        assert learned[0]["views"] == 2 and learned[0]["total"] == 2  # learning.views from the parameter file
        views = listener.events_of("view_captured")
        assert [e["text"] for e in views] == ["view 1 of 2 captured for 'teapot'", "view 2 of 2 captured for 'teapot'"]
        assert "teapot" in listener.objects, (listener.objects, node.output())
        answers_after = listener.objects[listener.objects.index("teapot"):]
        assert answers_after.count("teapot") >= 0.5 * len(answers_after), listener.objects

        diag = {s.name: s for a in listener.diagnostics for s in a.status}
        colour = {kv.key: kv.value for kv in diag["ocular: input colour"].values}
        assert colour["topic"] == "/camera/color/image_raw" and int(colour["received"]) > 20  # of 360 (load)
        skill = {kv.key: kv.value for kv in diag["ocular: skill"].values}
        assert "teapot (2)" in skill["objects"]
        # measured in the node's calibration worker process after the commit, not in a tick
        assert skill["calibration"] == "ready (2 held-out views)", skill
        workers = _calibration_workers(node.proc.pid)
        assert len(workers) == 1, workers

        assert listener.list_objects() == [{"name": "ball", "views": 0}, {"name": "teapot", "views": 2}]
        listener.forget.publish(String(data="ball"))
        assert listener.spin(lambda: listener.events_of("forgotten"), 10.0), listener.events
        assert listener.events_of("forgotten")[0]["names"] == ["ball"]
        assert listener.list_objects() == [{"name": "teapot", "views": 2}]
    finally:
        if play is not None:
            play.stop()
        code = node.interrupt()
    assert code == 0, f"SIGINT must end the node cleanly (exit {code}):\n{node.output()[-3000:]}"
    assert "Traceback" not in node.output(), node.output()
    deadline = time.monotonic() + 10.0
    while any(Path(f"/proc/{pid}").exists() for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(Path(f"/proc/{pid}").exists() for pid in workers), "the calibration worker outlived the node"
    store = ObjectStore(store_dir)
    assert store.load_all() == [] and store.names() == ["teapot"] and len(store.get("teapot").views) == 2


def test_bad_parameter_value_fails_configure_with_its_name(tmp_path, listener):
    node = Process([venv_bin("ocular_node"), "--ros-args", "-p", "vote.window:=-3", "-p",
                    f"store.directory:={tmp_path / 'objects'}"], tmp_path / "node.log")
    try:
        assert node.wait_output("configure failed", 60.0), node.output()
        failed = next(line for line in node.output().splitlines() if "configure failed" in line)
        assert "vote.window" in failed and "-3" in failed, failed
        time.sleep(0.5)
        assert "active: listening" not in node.output() and node.proc.poll() is None  # unconfigured, still up
    finally:
        code = node.interrupt()  # asserted after: an assert here would hide the body's failure
    assert code == 0, node.output()


def _calibration_workers(parent: int) -> list[int]:
    """Process ids of the calibration worker processes whose parent is ``parent``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and b"calibration_worker" in cmdline:
            found.append(int(entry.name))
    return found
