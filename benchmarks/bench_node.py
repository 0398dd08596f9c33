#!/usr/bin/env python3
"""The ROS node under a real-time replay: tick rate, tick time, overruns, CPU and frames received.

Runs three processes on loopback: ``ocular_node`` (``use_sim_time``, an empty temporary store), ``ocular play BAG
--clock`` and a listener here that reads ``/diagnostics`` and the node's answers, and samples the node's CPU time
from ``/proc``. Without ``--bag`` it renders the default synthetic session (3 objects x 5 views, 65 s) first.

    .venv/bin/python benchmarks/bench_node.py [--bag B] [--rate 1] [--fastdds-profile config/fastdds_shm.xml] \
        [-p ros.color_qos:=best_effort ...] [--prefill N [--prefill-views 10]] [--node-cpus 0]

``--prefill N`` commits N synthetic objects (those of ``ocular bench speed``'s larger stores) into the node's store
before it starts, so it recognises among N + the session's objects; ``--node-cpus`` runs the node alone under
``taskset -c`` (the player and this listener stay on the other cores), as the 30 Hz budget assumes one core.

``--flood HZ`` instead floods the node (wall time, no bag) with colour, depth, CameraInfo and skeleton at HZ for
``--seconds`` (320x240 frames of the synthetic session, as ``tests/test_ros_robust.py``) and reports the tick rate
it kept, what it received and what it superseded:

    .venv/bin/python benchmarks/bench_node.py --flood 300 [--seconds 4]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process, seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _cpus(spec: str) -> set[int]:
    """The CPUs of a taskset list such as ``0`` or ``0,2-3``."""
    out: set[int] = set()
    for part in spec.split(","):
        lo, _, hi = part.partition("-")
        out.update(range(int(lo), int(hi or lo) + 1))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bag", type=Path, help="bag to play (default: render the default synthetic session)")
    p.add_argument("--rate", type=float, default=1.0, help="ocular play --rate (default 1: real time)")
    p.add_argument("--fastdds-profile", type=Path, help="FASTRTPS_DEFAULT_PROFILES_FILE for the node and the player")
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID") or 48),
                   help="ROS_DOMAIN_ID of the node, the player and the listener (default: the environment's, else 48)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="a node parameter, e.g. -p ros.color_qos:=best_effort (repeatable)")
    p.add_argument("--flood", type=float, metavar="HZ", help="flood the node at HZ frame sets a second instead")
    p.add_argument("--seconds", type=float, default=4.0, help="how long --flood lasts (default 4)")
    p.add_argument("--prefill", type=int, default=0, metavar="N",
                   help="synthetic objects in the node's store before it starts (default 0: an empty store)")
    p.add_argument("--prefill-views", type=int, default=10, help="views of each --prefill object (default 10)")
    p.add_argument("--node-cpus", metavar="LIST", help="run the node under taskset -c LIST (e.g. 0)")
    args = p.parse_args()
    if args.prefill < 0 or args.prefill_views < 1:
        p.error("--prefill must be >= 0 and --prefill-views >= 1")
    os.environ.update(ROS_DOMAIN_ID=str(args.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if args.fastdds_profile:
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(args.fastdds_profile.resolve())
    work = Path(tempfile.mkdtemp(prefix="bench_node_", dir="/dev/shm" if Path("/dev/shm").is_dir() else None))
    try:
        if args.flood:
            from bench_node_flood import flood

            return flood(args.flood, args.seconds, work, args.param)
        bag = args.bag
        if bag is None:
            bag = work / "session.mcap"
            print(f"rendering the default synthetic session into {bag} ...", flush=True)
            subprocess.run([str(BIN / "ocular"), "synth", str(bag)], check=True)
        if args.prefill:
            from ocular_skill.config import OcularConfig
            from ocular_skill.evaluation.speed_store import build_pool

            print(f"committing {args.prefill} synthetic objects x {args.prefill_views} views into the store ...",
                  flush=True)
            build_pool(work / "objects", args.prefill, args.prefill_views, OcularConfig())
        return run(bag, args.rate, work, args.param, args.node_cpus)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run(bag: Path, rate: float, work: Path, params: list[str], node_cpus: str | None = None) -> int:
    procs: list[subprocess.Popen] = []
    try:
        return _run(bag, rate, work, params, procs, node_cpus)
    finally:
        for proc in procs:  # an error half-way (or Ctrl-C) must not leave the node or the player running
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)


def _run(bag: Path, rate: float, work: Path, params: list[str], procs: list[subprocess.Popen],
         node_cpus: str | None) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    log = open(work / "node.log", "w")  # noqa: SIM115
    extra = [a for p in params for a in ("-p", p)]
    pin = ["taskset", "-c", node_cpus] if node_cpus else []
    if node_cpus:
        os.sched_setaffinity(0, set(range(os.cpu_count() or 1)) - _cpus(node_cpus) or {0})  # player + listener
    node = subprocess.Popen([*pin, str(BIN / "ocular_node"), "--ros-args", "-p", "use_sim_time:=true", "-p",
                             f"store.directory:={work / 'objects'}", *extra], stdout=log, stderr=subprocess.STDOUT)
    procs.append(node)
    rclpy.init()
    ear = rclpy.create_node("bench_node_listener")
    reports: list[dict[str, dict[str, str]]] = []
    events: list[dict] = []
    answers: list[str] = []

    def on_diag(msg: DiagnosticArray) -> None:
        reports.append({s.name: {kv.key: kv.value for kv in s.values} for s in msg.status})

    ear.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 20)
    ear.create_subscription(String, "/ocular/event", lambda m: events.append(json.loads(m.data)), 100)
    ear.create_subscription(String, "/ocular/object", lambda m: answers.append(m.data), 100)
    label = ear.create_publisher(String, "/ocular/label", 10)
    ex = SingleThreadedExecutor()
    ex.add_node(ear)
    deadline = time.monotonic() + 60
    while label.get_subscription_count() == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    time.sleep(1.0)
    play = subprocess.Popen([str(BIN / "ocular"), "play", str(bag), "--clock", "--rate", str(rate), "--delay", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    procs.append(play)
    first = len(reports)
    samples: list[tuple[float, float, int]] = []  # (wall, node CPU s, colour frames received so far)
    while play.poll() is None:
        ex.spin_once(timeout_sec=0.05)
        received = int(reports[-1]["ocular: input colour"]["received"]) if len(reports) > first else 0
        samples.append((time.monotonic(), cpu_seconds(node.pid), received))
    # CPU over the span frames were arriving (from the first report with frames to the last that counted more)
    flowing = [s for s in samples if s[2] > 0]
    last_change = min((s for s in flowing if s[2] == flowing[-1][2]), key=lambda s: s[0]) if flowing else None
    if not flowing or last_change is None or last_change[0] <= flowing[0][0]:
        print("no frames reached the node", file=sys.stderr)
        return 1
    wall, cpu = last_change[0] - flowing[0][0], last_change[1] - flowing[0][1]
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    node.send_signal(signal.SIGINT)
    try:
        code: int | None = node.wait(30)
    except subprocess.TimeoutExpired:  # never leave a node behind
        node.kill()
        node.wait(10)
        code = None
    log.close()
    ear.destroy_node()
    rclpy.try_shutdown()
    play_out = play.stdout.read() if play.stdout else ""

    during = [r for r in reports[first:] if "ocular: tick" in r and float(r["ocular: tick"]["rate_hz"]) > 0]
    if not during:
        print("no diagnostics while ticking; node log:\n" + (work / "node.log").read_text(), file=sys.stderr)
        return 1
    tick = [r["ocular: tick"] for r in during]
    last = during[-1]
    colour = last["ocular: input colour"]
    learned = [e["name"] for e in events if e["event"] == "learn_finished"]
    load = os.getloadavg()
    print(f"bag {bag} at rate {rate:g}; machine load average {load[0]:.1f} (2 cores)")
    def median(key: str) -> float:
        return statistics.median(float(t[key]) for t in tick)

    print(f"tick rate {median('rate_hz'):.1f} Hz of {float(tick[0]['target_hz']):g}; tick mean "
          f"{median('tick_mean_ms'):.1f} ms, p95 {median('tick_p95_ms'):.1f} ms (medians of the per-second reports)")
    print(f"overruns {last['ocular: tick']['overruns']} of {last['ocular: tick']['ticks']} ticks")
    print(f"node CPU {100 * cpu / wall:.0f} % of one core ({cpu:.1f} s CPU in the {wall:.1f} s frames arrived)")
    published = next((line.split(":")[-1].strip() for line in play_out.splitlines()
                      if line.strip().startswith("/camera/color/image_raw:")), "?")
    print(f"colour frames received {colour['received']} of {published} published "
          f"(~{colour['expected']} expected from the stamps of those received)")
    said = ", ".join(f"{name} {n}" for name, n in Counter(answers).most_common())
    print(f"learned {learned}; {len(answers)} answers on /ocular/object ({said or 'none'}); node exit code {code}")
    print(next((line for line in play_out.splitlines() if line.startswith("Published")), play_out.strip()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
