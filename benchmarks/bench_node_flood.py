"""``bench_node.py --flood HZ``: the node (wall time, an empty store) flooded with colour, depth, CameraInfo and
skeleton messages at HZ frame sets a second; prints the tick rate it kept per ``/diagnostics`` report, the tick
time, what it received and superseded, and its CPU. The frames are 10 consecutive 320x240 frames of the synthetic
session (the person recognising), restamped with the wall clock as they are sent."""

from __future__ import annotations

import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

BIN = Path(sys.executable).parent


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process, seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def frame_sets() -> list[tuple[Any, Any, Any, Any]]:
    """(colour, depth, CameraInfo, MarkerArray) rclpy messages of 10 synthetic frames at 320x240."""
    import numpy as np
    from sensor_msgs.msg import Image

    from ocular_skill.messages.camera_info import camera_info_message
    from ocular_skill.messages.factory import python_message_class
    from ocular_skill.messages.images import color_pixels, depth_pixels
    from ocular_skill.messages.skeletons import marker_array_message
    from ocular_skill.sim.session import generate_session
    from ocular_skill.types import CameraIntrinsics

    frame_id = "camera_color_optical_frame"

    def image(pixels: np.ndarray, encoding: str) -> Image:
        a = np.ascontiguousarray(pixels)
        msg = Image(height=a.shape[0], width=a.shape[1], encoding=encoding, step=a.strides[0], data=a.tobytes())
        msg.header.frame_id = frame_id
        return msg

    session = generate_session(objects=1, views=2, intrinsics=CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240))
    out = []
    for i in range(50, 60):
        item = session.frame(i)
        skeletons = [item.skeleton] if item.skeleton is not None else []
        out.append((image(color_pixels(item.frame.color), "rgb8"), image(depth_pixels(item.frame.depth), "16UC1"),
                    camera_info_message(python_message_class, item.frame.intrinsics, 0, frame_id),
                    marker_array_message(python_message_class, skeletons, 0, frame_id)))
    return out


def restamp(messages: tuple[Any, ...], stamp_ns: int) -> None:
    """Every header of (colour, depth, CameraInfo, MarkerArray) stamped ``stamp_ns``, in place (tests/ros_support.py
    has one for FrameMessages; no benchmark imports that module, which claims a test ROS domain when imported)."""
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    colour, depth, info, markers = messages
    for msg in (colour, depth, info, *markers.markers):
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec


def flood(hz: float, seconds: float, work: Path, params: list[str]) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image
    from visualization_msgs.msg import MarkerArray

    from ocular_skill.config import RosConfig

    sets = frame_sets()
    log = open(work / "node.log", "w")  # noqa: SIM115
    extra = [a for p in params for a in ("-p", p)]
    node = subprocess.Popen([str(BIN / "ocular_node"), "--ros-args", "-p", f"store.directory:={work / 'objects'}",
                             *extra], stdout=log, stderr=subprocess.STDOUT)
    try:
        rclpy.init()
        feeder = rclpy.create_node("bench_node_flood")
        reports: list[tuple[float, dict[str, dict[str, str]]]] = []
        feeder.create_subscription(DiagnosticArray, "/diagnostics", lambda m: reports.append(
            (time.monotonic(), {s.name: {kv.key: kv.value for kv in s.values} for s in m.status})), 20)
        r, qos = RosConfig(), QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # as a camera driver
        pubs = [feeder.create_publisher(t, name, qos) for t, name in ((Image, r.color_topic), (Image, r.depth_topic),
                (CameraInfo, r.camera_info_topic), (MarkerArray, r.skeleton_topic))]
        ex = SingleThreadedExecutor()
        ex.add_node(feeder)
        deadline = time.monotonic() + 60
        while not (all(p.get_subscription_count() for p in pubs) and reports) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
        if not reports:
            print("the node did not come up; its log:\n" + (work / "node.log").read_text(), file=sys.stderr)
            return 1
        start, k, cpu0 = time.monotonic(), 0, cpu_seconds(node.pid)
        while time.monotonic() - start < seconds:
            colour, depth, info, markers = sets[k % len(sets)]
            restamp((colour, depth, info, markers), time.time_ns())
            pubs[2].publish(info)  # first: a frame pairs with the newest CameraInfo at or before it
            pubs[0].publish(colour)
            pubs[1].publish(depth)
            pubs[3].publish(markers)
            k += 1
            ex.spin_once(timeout_sec=0.0)
            time.sleep(max(0.0, start + k / hz - time.monotonic()))
        wall, cpu = time.monotonic() - start, cpu_seconds(node.pid) - cpu0
        end = time.monotonic() + 1.5
        while time.monotonic() < end:  # the report of the flood's last second
            ex.spin_once(timeout_sec=0.05)
        feeder.destroy_node()
        rclpy.try_shutdown()
    finally:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(30)
        except subprocess.TimeoutExpired:  # never leave a node behind
            node.kill()
            node.wait(10)
        log.close()
    # the reports of the flood's seconds: not the first (it began mid-second), not those of the unflooded one after
    during = [rep for t, rep in reports
              if start + 1.0 <= t <= start + wall + 1.0 and rep["ocular: tick"]["state"] == "active"]
    if not during:
        print("no diagnostics during the flood", file=sys.stderr)
        return 1
    rates = [float(rep["ocular: tick"]["rate_hz"]) for rep in during]
    tick, colour_in, skeleton = during[-1]["ocular: tick"], during[-1]["ocular: input colour"], \
        during[-1]["ocular: input skeleton"]
    load = os.getloadavg()
    print(f"flood of {k} frame sets in {wall:.1f} s ({k / wall:.0f} Hz, 320x240); machine load average "
          f"{load[0]:.1f} ({os.cpu_count()} cores)")
    print(f"tick rate per report {', '.join(f'{x:.0f}' for x in rates)} Hz of {float(tick['target_hz']):g} (min "
          f"{min(rates):.0f}, median {statistics.median(rates):.0f}); tick mean {float(tick['tick_mean_ms']):.1f} "
          f"ms, p95 {float(tick['tick_p95_ms']):.1f} ms")
    print(f"colour received {colour_in['received']} of {k} sent; frames paired {tick['frames_paired']}, superseded "
          f"{tick['frames_superseded']}; skeleton arrays received {skeleton['received']}, superseded (never "
          f"decoded) {skeleton.get('superseded', 'n/a')}")
    print(f"node CPU {100 * cpu / wall:.0f} % of one core during the flood; exit code {node.returncode}")
    return 0
