"""Helpers of the ROS tests: a domain id per test process, synthetic frames as ROS messages, bounded spinning.

Loopback only (tests/conftest.py sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``); every wait has a deadline.
"""

from __future__ import annotations

import atexit
import copy
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

DOMAINS = range(40, 80)
"""ROS domains the ROS tests (node, plugin, end-to-end, ``ocular play``) may use."""
_domain_lock: list[Any] = []


def _claim_domain(domains: range = DOMAINS) -> int:
    """A domain of ``domains`` no other test process on this machine holds: the first whose lock file
    (``/tmp/ocular-ros-domain-<id>.lock``) this process can ``flock``, starting from one derived from the pid. The
    lock is held until the process exits, so two suites running at once never share a domain (a shared one let a
    second node and player into the end-to-end tests)."""
    import fcntl

    start = os.getpid() % len(domains)
    for k in range(len(domains)):
        domain = domains[(start + k) % len(domains)]
        f = open(Path(tempfile.gettempdir()) / f"ocular-ros-domain-{domain}.lock", "a")  # noqa: SIM115
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _domain_lock.append(f)  # kept open: the lock lives as long as this process
        return domain
    raise RuntimeError(f"every ROS domain in {domains.start}-{domains.stop - 1} is held by another test process")


DOMAIN_ID = _claim_domain()
"""ROS_DOMAIN_ID of this test process (every ROS test file of it): parallel runs of the suite do not hear each
other."""

FRAME_ID = "camera_color_optical_frame"


def ros_env() -> dict[str, str]:
    """The environment of a child process in this test's ROS domain (loopback discovery)."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` s pass; returns whether it held."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=step)
    return condition()


def raw_image(stamp_ns: int, pixels: np.ndarray, encoding: str, frame_id: str = FRAME_ID) -> Any:
    from sensor_msgs.msg import Image

    a = np.ascontiguousarray(pixels)
    msg = Image(height=a.shape[0], width=a.shape[1], encoding=encoding, is_bigendian=0, step=a.strides[0],
                data=a.tobytes())
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


@dataclass
class FrameMessages:
    """One synthetic frame as the four messages a camera and a body tracker publish."""

    stamp_ns: int
    color: Any
    depth: Any
    camera_info: Any
    markers: Any


def restamp(m: FrameMessages, stamp_ns: int) -> None:
    """Every header of ``m`` (and its ``stamp_ns``) stamped ``stamp_ns``, in place: for messages published at once."""
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    for msg in (m.color, m.depth, m.camera_info, *m.markers.markers):
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    m.stamp_ns = stamp_ns


def restamped(m: FrameMessages, stamp_ns: int) -> FrameMessages:
    """A copy of ``m`` with every header stamped ``stamp_ns`` (``m``, a cached frame, unchanged)."""
    out = copy.deepcopy(m)
    restamp(out, stamp_ns)
    return out


def frame_messages(item: Any, stamp_ns: int | None = None) -> FrameMessages:
    """A :class:`~ocular_skill.session.SessionFrame` as rgb8 + 16UC1 Images, CameraInfo and the Azure
    Kinect MarkerArray (the shared builders of :mod:`ocular_skill.messages`, image data passed as bytes)."""
    from ocular_skill.messages.camera_info import camera_info_message
    from ocular_skill.messages.factory import python_message_class
    from ocular_skill.messages.images import depth_pixels
    from ocular_skill.messages.skeletons import marker_array_message

    ns = round(item.frame.stamp * 1e9) if stamp_ns is None else stamp_ns
    skeletons = [item.skeleton] if item.skeleton is not None else []
    return FrameMessages(
        ns,
        raw_image(ns, item.frame.color, "rgb8"),
        raw_image(ns, depth_pixels(item.frame.depth, "16UC1"), "16UC1"),
        camera_info_message(python_message_class, item.frame.intrinsics, ns, FRAME_ID),
        marker_array_message(python_message_class, skeletons, ns, FRAME_ID),
    )


def session_frames() -> Callable[[int], FrameMessages]:
    """Messages of the 1-object, 2-view synthetic session's frame ``i``, rendered on first use and kept."""
    from ocular_skill.sim.session import generate_session

    session = generate_session(objects=1, views=2)
    cache: dict[int, FrameMessages] = {}

    def get(i: int) -> FrameMessages:
        if i not in cache:
            cache[i] = frame_messages(session.frame(i))
        return cache[i]

    return get


def clock_message(stamp_ns: int) -> Any:
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


class Camera:
    """A feeder node: publishes frames on the default topics (reliable) and ``/clock``; waits for matching."""

    def __init__(self, node: Any) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image
        from visualization_msgs.msg import MarkerArray

        from ocular_skill.config import RosConfig

        r, qos = RosConfig(), QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node = node
        self.color = node.create_publisher(Image, r.color_topic, qos)
        self.depth = node.create_publisher(Image, r.depth_topic, qos)
        self.info = node.create_publisher(CameraInfo, r.camera_info_topic, qos)
        self.markers = node.create_publisher(MarkerArray, r.skeleton_topic, qos)
        self.clock = node.create_publisher(Clock, "/clock", qos)

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in (self.color, self.depth, self.info, self.markers))

    def publish(self, m: FrameMessages, *, color: bool = True, clock: bool = True) -> None:
        self.info.publish(m.camera_info)  # first: a frame pairs with the newest CameraInfo at or before it
        if color:
            self.color.publish(m.color)
        self.depth.publish(m.depth)
        self.markers.publish(m.markers)
        if clock:
            self.clock.publish(clock_message(m.stamp_ns))

    def publish_clock(self, stamp_ns: int) -> None:
        self.clock.publish(clock_message(stamp_ns))


# -- the frame source without a node ------------------------------------------------------------------------------
class StandInNode:
    """What :class:`~ocular_skill.ros.source.RosFrameSource` asks of its node: the clock (set by the test), the
    logger (its warnings kept in ``warnings``), the publisher count."""

    def __init__(self) -> None:
        self.now_ns = 0
        self.warnings: list[str] = []
        self.logger = type("Logger", (), {"warning": lambda _, text: self.warnings.append(text),
                                          "info": lambda _, text: None})()

    def get_clock(self) -> Any:
        now = type("Time", (), {"nanoseconds": self.now_ns})()
        return type("Clock", (), {"now": lambda _: now})()

    def get_logger(self) -> Any:
        return self.logger

    def count_publishers(self, topic: str) -> int:
        return 1



# -- the lifecycle node in-process ---------------------------------------------------------------------------------
class NodeHarness:
    """The node under test in-process beside a feeder node (a :class:`Camera` and /clock) that collects the node's
    ``/ocular/event`` (decoded) and ``/ocular/object`` messages, one single-threaded executor spinning both; every
    wait bounded. The test files add how they feed frames."""

    def __init__(self, tmp_path: Path, feeder: str = "ocular_test_feeder") -> None:
        import json

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        self.store_dir = tmp_path / "objects"
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.feeder = rclpy.create_node(feeder, context=self.ctx)
        self.executor.add_node(self.feeder)
        self.camera = Camera(self.feeder)
        self.events: list[dict] = []
        self.objects: list[str] = []
        self.node: Any = None
        for name, sink in (("event", lambda m: self.events.append(json.loads(m.data))),
                           ("object", lambda m: self.objects.append(m.data))):
            self.feeder.create_subscription(String, f"/ocular/{name}", sink, 50)

    def start(self, autostart: bool = True, **params: Any) -> Any:
        """An ``OcularNode`` on sim time and the test's store, ``params`` its other parameter overrides, spun."""
        from rclpy.parameter import Parameter

        from ocular_skill.ros.node import OcularNode

        overrides = {"use_sim_time": True, "store.directory": str(self.store_dir), **params}
        self.node = OcularNode(context=self.ctx, autostart=autostart,
                               parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.executor.add_node(self.node)
        return self.node

    def spin(self, condition: Any, timeout: float = 5.0) -> bool:
        return spin_until(self.executor, condition, timeout)

    def ticks(self) -> int:
        return self.node.skill.ticks.ticks if self.node.skill is not None else 0

    def wait_matched(self) -> None:
        assert self.spin(self.camera.matched, 10.0), "the node's subscriptions never matched the feeder"

    def call(self, srv_type: Any, name: str, request: Any) -> Any:
        """Call the service ``name`` from the feeder and return its answer (bounded)."""
        client = self.feeder.create_client(srv_type, name)
        try:
            assert self.spin(client.service_is_ready, 10.0), f"service {name} not available"
            future = client.call_async(request)
            assert self.spin(future.done, 10.0), f"service {name} did not answer"
            return future.result()
        finally:
            self.feeder.destroy_client(client)

    def close(self) -> None:
        import rclpy

        if self.node is not None:
            self.node.close()
        self.feeder.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)


# -- the small synthetic bag of the end-to-end tests ---------------------------------------------------------------
SMALL_BAG_FRAMES = range(90, 450)
"""3.0-15.0 s of the 1-object, 2-view synthetic session: the person stretches the arm (learn 3.4-7.4 s), then
shows the object near the body twice (recognise 8.2-9.7 s and 11.3-14.8 s; the second gives a starved node on a
loaded machine time for an answer). 360 frames, 12 s."""

_small_bag: list[Path] = []


def small_bag() -> Path:
    """The small bag, written once per test process (``ocular synth``'s renderer and writer, a frame range of its
    session; on /dev/shm when there is one: 0.3 GB of disk I/O saved), removed at exit."""
    if not _small_bag:
        from ocular_skill.bag.writer import write_session
        from ocular_skill.sim.session import generate_session

        shm = Path("/dev/shm")
        base = Path(tempfile.mkdtemp(prefix="ocular_e2e_", dir=shm if shm.is_dir() else None))
        atexit.register(shutil.rmtree, base, ignore_errors=True)
        session = generate_session(objects=1, views=2)
        path = base / "small.mcap"
        write_session(path, (session.frame(i) for i in SMALL_BAG_FRAMES))
        _small_bag.append(path)
    return _small_bag[0]


def tiny_bag(path: Path, frames: int, t0: float, truth: Callable[[int], Any]) -> Path:
    """A bag of ``frames`` 64 x 48 frames stamped ``t0 + i / 30``: frame i's colour is all i (so a test can tell
    frames apart), depth 1.5 m, one still person, ground truth ``truth(i)`` (a ``Truth``); what ``ocular play``'s
    tests publish."""
    from ocular_skill.bag.writer import write_session
    from ocular_skill.session import SessionFrame
    from ocular_skill.types import JOINTS, CameraIntrinsics, RGBDFrame, Skeleton

    k = CameraIntrinsics(fx=60.0, fy=60.0, cx=31.5, cy=23.5, width=64, height=48)
    out = []
    for i in range(frames):
        s = Skeleton({n: np.array([0.1, 0.1, 2.0 + 0.01 * j]) for j, n in enumerate(JOINTS)}, user_id=1)
        color = np.full((48, 64, 3), i, np.uint8)
        out.append(SessionFrame(RGBDFrame(color, np.full((48, 64), 1.5, np.float32), k, t0 + i / 30), s, truth(i)))
    assert write_session(path, out) == frames
    return path


@contextmanager
def listener_node(name: str) -> Iterator[tuple[Any, Any, Any]]:
    """(context, node, executor) of a node ``name`` in this test process's domain, torn down on exit."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = rclpy.create_node(name, context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        yield ctx, node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def venv_bin(name: str) -> str:
    """A console script of the environment running the tests (``ocular``, ``ocular_node``)."""
    path = Path(sys.executable).parent / name
    return str(path) if path.exists() else name


class Process:
    """A child process with its output in a file (read while it runs), ended by SIGINT, then killed if needed."""

    def __init__(self, args: list[str], log: Path) -> None:
        self.log = log
        self._out = open(log, "w")  # noqa: SIM115  # closed in stop()
        try:
            self.proc = subprocess.Popen(args, stdout=self._out, stderr=subprocess.STDOUT, env=ros_env())
        except BaseException:
            self._out.close()
            raise

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_output(self, text: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        return text in self.output()

    def interrupt(self, timeout: float = 20.0) -> int | None:
        """SIGINT and wait; None if it had to be killed."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
            return None
        finally:
            self._out.close()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.interrupt(10.0)
        if not self._out.closed:
            self._out.close()
