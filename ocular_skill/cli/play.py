"""``ocular play BAG``: publish a rosbag2 bag's messages on their ROS 2 topics (a small ``ros2 bag play``).

rclpy stays in :mod:`ocular_skill.ros.play` (the node, its context and environment: localhost discovery and the
shared-memory Fast DDS profile unless set, see :func:`~ocular_skill.ros.play.player_environment`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ocular_skill.cli import Interrupted, UserError
from ocular_skill.messages.names import DEFAULT_TOPICS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("play", help="publish a rosbag2 (MCAP/sqlite3) bag on its ROS 2 topics (needs rclpy)")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap/.db3 file")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0: real time)")
    p.add_argument("--clock", action="store_true", help="also publish /clock (for nodes with use_sim_time)")
    p.add_argument("--clock-hz", type=float, default=100.0, help="/clock publications per second (default 100)")
    p.add_argument("--loop", action="store_true", help="start again at the end (until Ctrl-C)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", default=None, help="play only these topics")
    p.add_argument("--delay", type=float, default=1.0,
                   help="seconds to wait after creating the publishers, for subscribers to connect (default 1)")
    p.add_argument("--wait", type=float, default=0.0, metavar="SECONDS",
                   help="first wait up to SECONDS for every played topic to have a subscriber, except the ground "
                        f"truth ({DEFAULT_TOPICS.truth}: evaluation only, the node does not subscribe to it) unless "
                        "named in --topics (default 0: no wait)")
    p.add_argument("--wait-acked", type=float, default=5.0, metavar="SECONDS",
                   help="at the end, wait up to SECONDS for reliable subscribers to acknowledge every message "
                        "(default 5; 0: exit at once, dropping what is still in flight)")
    p.add_argument("--qos-depth", type=int, default=10, help="publisher history depth (reliable; default 10)")
    p.add_argument("--quiet", action="store_true", help="no summary")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    try:
        from ocular_skill.ros.play import BagPlayer, player_node
    except ImportError as exc:
        raise UserError(f"ocular play needs rclpy (pip install 'ocular_skill[ros]'): {exc}") from None
    from ocular_skill.bag.common import BagError

    for flag, value in (("--delay", args.delay), ("--wait", args.wait), ("--wait-acked", args.wait_acked)):
        if not (value >= 0 and value < float("inf")):
            raise UserError(f"{flag} must be a finite number of seconds >= 0, got {value}")
    for flag, what, value in (("--rate", "play rate must be a finite number > 0", args.rate),  # before ROS starts
                              ("--clock-hz", "clock rate must be a finite number of Hz > 0", args.clock_hz)):
        if not (value > 0 and value < float("inf")):
            raise UserError(f"{flag}: {what}, got {value}")
    if args.qos_depth < 1:
        raise UserError(f"--qos-depth: QoS depth must be >= 1, got {args.qos_depth}")
    with player_node() as node:
        try:
            player = BagPlayer(node, args.bag, rate=args.rate, clock=args.clock, clock_hz=args.clock_hz,
                               loop=args.loop, topics=args.topics, qos_depth=args.qos_depth)
        except (BagError, ValueError) as exc:
            raise UserError(str(exc)) from None
        try:
            if not args.quiet:
                for topic, why in player.stats.skipped_topics.items():
                    print(f"not playing {topic}: {why}", file=sys.stderr)
                print(f"Playing {args.bag}: {len(player.topics)} topics, {player.stats.bag_seconds:.1f} s at rate "
                      f"{args.rate:g}{' with /clock' if args.clock else ''}{', looping' if args.loop else ''}",
                      flush=True)
            if args.wait > 0:
                waiting = player.wait_for_subscribers(args.wait)
                if waiting and not args.quiet:
                    print(f"no subscriber after {args.wait:g} s on: {', '.join(waiting)}; playing anyway",
                          file=sys.stderr)
            time.sleep(args.delay)
            try:
                stats = player.play()
            except BagError as exc:
                raise UserError(str(exc)) from None
            except KeyboardInterrupt:
                stats = player.stats
                print(f"ocular: interrupted after {stats.wall_seconds:.1f} s of playing (pass {stats.passes + 1}): "
                      f"{sum(stats.published.values())} message(s) published, the rest not", file=sys.stderr)
                raise Interrupted from None
            unacked = player.wait_for_acks(args.wait_acked) if args.wait_acked > 0 else []
            if unacked and not args.quiet:
                print(f"not every message acknowledged after {args.wait_acked:g} s on: {', '.join(unacked)}",
                      file=sys.stderr)
            if not args.quiet:
                total = sum(stats.published.values())
                print(f"Published {total} messages in {stats.wall_seconds:.1f} s ({stats.passes} pass(es), largest "
                      f"lag {stats.max_lag_seconds * 1000:.0f} ms)")
                for topic, n in sorted(stats.published.items()):
                    print(f"  {topic}: {n}")
        finally:
            player.close()
    return 0
