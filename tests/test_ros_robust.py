"""The node under bad input streams (issue 8, node items), as console-script processes (``ocular_node``) fed by
this test's own node in real time: flooding topics. Loopback only, every wait bounded; real-time, so a run is
retried twice before it fails."""

from __future__ import annotations

import itertools
import time
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from ros_support import DOMAIN_ID, Camera, FrameMessages, Process, frame_messages, spin_until, venv_bin  # noqa: E402

from ocular_skill.types import CameraIntrinsics  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.flaky(reruns=2)]

SMALL = CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
"""Half-resolution frames: the flood is about the message rate, not the pixels."""
FLOOD_HZ = 300.0
"""Ten times a camera's rate."""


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


def restamp(m: FrameMessages, stamp_ns: int) -> None:
    """Every header of ``m`` stamped ``stamp_ns`` (in place: the messages are published at once)."""
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    for msg in (m.color, m.depth, m.camera_info, *m.markers.markers):
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    m.stamp_ns = stamp_ns


def start_node(tmp_path: Path, *params: str) -> Process:
    args = [venv_bin("ocular_node"), "--ros-args", "-p", f"store.directory:={tmp_path / 'objects'}"]
    for p in params:
        args += ["-p", p]
    return Process(args, tmp_path / "node.log")


def test_flooded_topics_keep_the_tick_rate_count_drops_and_memory_flat(tmp_path, feeder, small_frames):
    """Colour, depth, CameraInfo and skeleton at 300 Hz for 4 s (ten times the camera's rate): the node keeps
    ticking, /diagnostics says what it dropped and why, and its memory does not grow with the backlog."""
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
    assert sent_hz > FLOOD_HZ / 3 and len(flood) >= 3, (sent_hz, flood)
    ticks = [int(s["ocular: tick"][1]["ticks"]) for s in flood]
    assert all(b > a for a, b in itertools.pairwise(ticks)), f"the node stopped ticking: {ticks}"
    last = flood[-1]
    tick = last["ocular: tick"][1]
    paired, superseded = int(tick["frames_paired"]), int(tick["frames_superseded"])
    assert paired - superseded <= ticks[-1] + 2, tick  # the tree took the newest frame per tick, none queued
    assert superseded > paired / 2, tick  # most frames came faster than the ticks and were skipped, counted
    colour_message, colour = last["ocular: input colour"]
    if int(colour["received"]) < 0.9 * int(colour["expected"]):  # what the transport's queue dropped is reported
        assert f"received {colour['received']} of ~{colour['expected']} by their stamps" in colour_message, colour
    warm = [mb for t, mb in samples if t >= start + 1.0]
    assert max(warm) - warm[0] < 20.0, f"the node's memory grew under the flood: {samples}"
    rates = [s["ocular: tick"][1]["rate_hz"] for s in flood]
    print(f"\nflood: sent {k} frame sets at {sent_hz:.0f} Hz; tick rate {rates} Hz; paired {paired}, superseded "
          f"{superseded}; colour received {colour['received']} of ~{colour['expected']}; "
          f"node RSS {warm[0]:.1f} -> {warm[-1]:.1f} MB (max {max(warm):.1f})")
