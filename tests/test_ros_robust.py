"""The node under bad input streams (issue 8, node items), as console-script processes (``ocular_node``) fed by
this test's own node in real time: flooding topics. Loopback only, every wait bounded; real-time, so a run is
retried twice before it fails."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from ros_support import (  # noqa: E402
    DOMAIN_ID,
    Camera,
    FrameMessages,
    Process,
    frame_messages,
    restamp,
    session_frames,
    spin_until,
    venv_bin,
)

from ocular_skill.ros.source import SKELETONS_WAITING  # noqa: E402
from ocular_skill.types import CameraIntrinsics  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.flaky(reruns=2)]

SMALL = CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
"""Half-resolution frames: the flood is about the message rate, not the pixels."""
FLOOD_HZ = 300.0
"""Ten times a camera's rate (what the feeder aims at; a loaded machine gets less, at least twice the tick rate)."""
FLOODED_TICK_HZ = 20.0
"""The tick rate (of 30) every per-second report must show while flooded. The node kept 29-31 Hz in every report
of ten runs at load average 2-4 here; before its intake was reworked it fell to 0-20 Hz in most (see README)."""


def rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` in MB (``VmRSS`` of ``/proc/<pid>/status``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for pid {pid}")


class Feeder:
    """The test's node: a camera (colour, depth, CameraInfo, skeleton) and a /diagnostics listener."""

    def __init__(self) -> None:
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node("ocular_robust_feeder", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.camera = Camera(self.node)
        self.diagnostics: list[tuple[float, Any]] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics",
                                      lambda m: self.diagnostics.append((time.monotonic(), m)), 50)

    def spin(self, condition: Any, timeout: float) -> bool:
        return spin_until(self.executor, condition, timeout, step=0.02)

    def statuses(self, since: float = 0.0) -> list[dict[str, Any]]:
        """Each /diagnostics message received after ``since`` (monotonic) as {status name: (message, values)}."""
        out = []
        for t, msg in self.diagnostics:
            if t >= since:
                out.append({s.name: (s.message, {kv.key: kv.value for kv in s.values}) for s in msg.status})
        return out

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def feeder() -> Any:
    f = Feeder()
    yield f
    f.close()


@pytest.fixture(scope="module")
def small_frames() -> list[FrameMessages]:
    """Ten consecutive frames of the synthetic session at half resolution (the person recognising)."""
    from ocular_skill.sim.session import generate_session

    session = generate_session(objects=1, views=2, intrinsics=SMALL)
    return [frame_messages(session.frame(i)) for i in range(50, 60)]


def start_node(tmp_path: Path, *params: str) -> Process:
    args = [venv_bin("ocular_node"), "--ros-args", "-p", f"store.directory:={tmp_path / 'objects'}"]
    for p in params:
        args += ["-p", p]
    return Process(args, tmp_path / "node.log")


def test_flooded_topics_keep_the_tick_rate_count_drops_and_memory_flat(tmp_path, feeder, small_frames):
    """Colour, depth, CameraInfo and skeleton at 300 Hz for 4 s (ten times the camera's rate): the node keeps
    ticking at (nearly) its rate on the newest frame, /diagnostics says what it skipped and dropped, and its memory
    does not grow with the backlog."""
    node = start_node(tmp_path)
    try:
        assert feeder.spin(feeder.camera.matched, 60.0), node.output()
        assert node.wait_output("active: listening", 30.0), node.output()
        period = 1.0 / FLOOD_HZ
        start = time.monotonic()
        samples: list[tuple[float, float]] = []
        k = 0
        while (now := time.monotonic()) - start < 4.0:
            m = small_frames[k % len(small_frames)]
            restamp(m, time.time_ns())
            feeder.camera.publish(m, clock=False)
            k += 1
            if not samples or now - samples[-1][0] > 0.5:
                samples.append((now, rss_mb(node.proc.pid)))
            feeder.executor.spin_once(timeout_sec=0.0)
            time.sleep(max(0.0, start + k * period - time.monotonic()))
        sent_hz = k / (time.monotonic() - start)
        feeder.spin(lambda: False, 1.5)  # the diagnostics of the flood's last second
        flood = [s for s in feeder.statuses(since=start + 1.0) if s["ocular: tick"][1]["state"] == "active"]
    finally:
        code = node.interrupt()
    assert code == 0, node.output()
    assert "Traceback" not in node.output(), node.output()
    assert sent_hz > 2 * 30.0 and len(flood) >= 2, (sent_hz, flood)  # a flood even on a loaded machine
    rates = [float(s["ocular: tick"][1]["rate_hz"]) for s in flood]
    assert min(rates) >= FLOODED_TICK_HZ, f"the flood starved the tick: {rates} Hz"
    last = flood[-1]
    tick = last["ocular: tick"][1]
    paired, superseded, n = int(tick["frames_paired"]), int(tick["frames_superseded"]), int(tick["ticks"])
    assert paired - superseded <= n + 2, tick  # the tree took the newest frame per tick, none queued
    assert superseded > 0, tick  # frames that came faster than the ticks were skipped for newer ones, counted
    # skeleton arrays: at most one decoded per tick (a few more may wait), the rest superseded and counted
    skeleton = last["ocular: input skeleton"][1]
    not_superseded = int(skeleton["received"]) - int(skeleton["superseded"])
    assert not_superseded <= n + SKELETONS_WAITING, (skeleton, tick)
    colour_message, colour = last["ocular: input colour"]
    if int(colour["received"]) < 0.9 * int(colour["expected"]):  # what the transport's queue dropped is reported
        assert f"received {colour['received']} of ~{colour['expected']} by their stamps" in colour_message, colour
    warm = [mb for t, mb in samples if t >= start + 1.0]
    assert max(warm) - warm[0] < 20.0, f"the node's memory grew under the flood: {samples}"
    print(f"\nflood: sent {k} frame sets at {sent_hz:.0f} Hz; tick rate {rates} Hz; paired {paired}, superseded "
          f"{superseded}; colour received {colour['received']} of ~{colour['expected']}; skeleton received "
          f"{skeleton['received']}, superseded {skeleton['superseded']}; "
          f"node RSS {warm[0]:.1f} -> {warm[-1]:.1f} MB (max {max(warm):.1f})")


@pytest.fixture(scope="module")
def full_frames() -> Any:
    """Frames of the 1-object, 2-view synthetic session by index (rendered once)."""
    return session_frames()


def test_sigterm_mid_learn_exits_cleanly_and_keeps_the_store_whole(tmp_path, feeder, full_frames):
    """The console-script node (sim time) learns 'first', starts learning 'second' and gets SIGTERM after its
    first view: it exits at once with code 0 and no traceback; the store holds 'first' whole and nothing of
    'second' (no file, no temp file)."""
    import json
    import signal

    from std_msgs.msg import String

    from ocular_skill.store import ObjectStore

    store_dir = tmp_path / "objects"
    events: list[dict] = []
    feeder.node.create_subscription(String, "/ocular/event", lambda m: events.append(json.loads(m.data)), 100)
    label = feeder.node.create_publisher(String, "/ocular/label", 10)
    node = start_node(tmp_path, "use_sim_time:=true", "learning.views:=2", "learning.view_interval:=0.3")
    stamp = [20_000_000_000]

    def show(indices: range, until: Any = None) -> bool:
        for i in indices:
            stamp[0] += 33_333_333
            m = copy_at(full_frames(i), stamp[0])
            feeder.camera.publish(m)
            feeder.spin(lambda: False, 0.03)
            if until is not None and until():
                return True
        return False

    def of(kind: str, name: str) -> list[dict]:
        return [e for e in events if e["event"] == kind and e.get("name") == name]

    try:
        assert feeder.spin(lambda: feeder.camera.matched() and label.get_subscription_count() > 0, 60.0), \
            node.output()
        assert node.wait_output("active: listening", 30.0), node.output()
        label.publish(String(data="first"))
        assert node.wait_output("will be called 'first'", 10.0), node.output()
        for _ in range(6):  # a loaded machine loses frames in transport: stretch again until it learned
            if show(range(96, 150), lambda: bool(of("learn_finished", "first"))):
                break
            show(range(50, 76))  # back to recognising, then stretch again
        assert of("learn_finished", "first"), (events, node.output()[-2000:])
        show(range(50, 76))
        label.publish(String(data="second"))
        assert node.wait_output("will be called 'second'", 10.0), node.output()
        for _ in range(6):
            if show(range(96, 150), lambda: bool(of("view_captured", "second"))):
                break
            show(range(50, 76))
        assert of("view_captured", "second"), (events, node.output()[-2000:])
        assert not of("learn_finished", "second")
        node.proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        code = node.proc.wait(15.0)
        took = time.monotonic() - sent
    finally:
        node.stop()
    assert code == 0, node.output()[-3000:]
    assert "Traceback" not in node.output(), node.output()[-3000:]
    print(f"\nSIGTERM mid-learn: exit {code} after {took:.2f} s")
    files = sorted(p.name for p in store_dir.iterdir())
    assert files == ["first.npz"], files  # no 'second', no temp file
    store = ObjectStore(store_dir)
    assert store.load_all() == [] and store.names() == ["first"] and len(store.get("first").views) == 2


def copy_at(m: FrameMessages, stamp_ns: int) -> FrameMessages:
    """``m`` restamped (every header) at ``stamp_ns``, in place (published at once)."""
    restamp(m, stamp_ns)
    return m
