"""``rlga bag play``: a bag's messages back into a live graph, raw CDR, with their recorded types and QoS.

    rlga bag play bags/learn_lockstep [--rate 1.0] [--remap /sonar:=/robot1/sonar] [--no-clock]
                  [--wait-for /sonar] [--topics /sonar /bumper]

- **Raw.** Messages are published as the bytes stored in the bag (``Publisher.publish(bytes)``), with
  the message type and the first offered QoS profile of their connection (bag metadata).
- **Time.** Pacing follows the messages' log times: message *i* goes out at wall time
  ``start + (t_i - t_0) / rate``; ``--rate 0`` publishes as fast as possible, in bag order, from 1000-deep
  writer queues: a subscriber slower than the burst loses what overflows *its* reader queue (the encoder does,
  see docs/BAGS.md), so use a finite rate for lossless replay. The player publishes ``/clock`` = the log time
  (bag time) of the next message whenever it advances by ``--clock-step`` (1 ms): nodes with
  ``use_sim_time:=true`` follow bag time. The bag's own recorded ``/clock`` is then not replayed
  (``--no-clock`` replays it as recorded, and publishes no clock of its own).
- **Start.** ``--wait-for TOPIC`` (repeatable, names after remapping) waits until those topics have a
  subscriber, then ``--delay`` seconds (for the other subscribers' discovery) before the first message.
- **Lock-step replay.** ``--pace-on TOPIC`` (with ``--rate 0``: as fast as the consumer) sends the next
  cycle (messages of ``--pace-source``, default ``/sonar``, with one header stamp) only once the consumer
  has published ``TOPIC`` with the stamp of the cycle just sent (``--pace-timeout`` s at most, counted):
  e.g. ``--pace-on /state`` against the encoder. No queue can overflow, whatever the consumer's speed.
- Bad bags give the errors of ``rlga bag info`` (:class:`rlga_ros.bags.BagError`, exit 2), before
  anything is published.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

from .. import bags
from ..core import contract

PLAY_DEPTH = contract.LOCKSTEP_DEPTH


def add_arguments(bp: argparse.ArgumentParser) -> None:
    bp.add_argument("bag", help="rosbag2 bag directory")
    bp.add_argument("--rate", type=float, default=1.0, help="pacing: bag time / wall time (0 = as fast as possible)")
    bp.add_argument(
        "--remap",
        action="append",
        default=[],
        metavar="FROM:=TO",
        help="publish the bag's topic FROM as TO (repeatable), e.g. /sonar:=/robot1/sonar",
    )
    bp.add_argument("--topics", nargs="+", default=None, help="replay only these (bag) topics")
    bp.add_argument(
        "--no-clock",
        action="store_true",
        help="publish no /clock of the player's; replay the bag's recorded /clock instead",
    )
    bp.add_argument("--clock-step", type=float, default=0.001, help="/clock granularity [s of bag time]")
    bp.add_argument(
        "--wait-for",
        action="append",
        default=[],
        metavar="TOPIC",
        help="wait until TOPIC (a published name) has a subscriber before playing (repeatable)",
    )
    bp.add_argument("--wait-timeout", type=float, default=30.0, help="give up waiting for --wait-for after this [s]")
    bp.add_argument("--delay", type=float, default=0.5, help="between discovery and the first message [s of wall time]")
    bp.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: the environment's)")
    bp.add_argument(
        "--pace-on",
        default=None,
        metavar="TOPIC",
        help="lock-step replay: send the next cycle only once the consumer published TOPIC (a stamped "
        "message, e.g. the encoder's /state) with the stamp of the cycle just sent",
    )
    bp.add_argument(
        "--pace-source",
        default="/sonar",
        metavar="TOPIC",
        help="bag topic whose header stamps define the cycles for --pace-on (default /sonar)",
    )
    bp.add_argument(
        "--pace-timeout",
        type=float,
        default=2.0,
        help="wall seconds to wait for the consumer's answer to a cycle before going on (counted)",
    )


def _full(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def parse_remaps(items: list[str]) -> dict[str, str]:
    out = {}
    for r in items:
        src, sep, dst = r.partition(":=")
        if not sep or not src or not dst:
            raise bags.BagError(f"--remap expects FROM:=TO, got {r!r}")
        out[_full(src)] = _full(dst)
    return out


def _rclpy_qos(q):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if q is None:
        return QoSProfile(depth=10)
    keep_all = q.history.name == "KEEP_ALL"
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=max(1, int(q.depth)) if not keep_all else PLAY_DEPTH,
        reliability=(
            ReliabilityPolicy.BEST_EFFORT if q.reliability.name == "BEST_EFFORT" else ReliabilityPolicy.RELIABLE
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if q.durability.name == "TRANSIENT_LOCAL" else DurabilityPolicy.VOLATILE
        ),
    )


def _msg_class(msgtype: str, path, topic: str):
    pkg, _, name = msgtype.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise bags.BagError(
            f"{path}: topic {topic} has type {msgtype}, which this ROS installation does not provide"
        ) from None


def plan(path, remaps: dict[str, str], topics: list[str] | None, clock: bool):
    """(info, [(connection, published name, rclpy class, QoS)]) for the bag, or BagError; no ROS needed
    except the message classes."""
    info = bags.bag_info(path)  # the same checks and errors as `rlga bag info`
    from rosbags.rosbag2 import Reader

    out = []
    with Reader(Path(path)) as r:
        have = {c.topic for c in r.connections}
        missing = [t for t in (topics or []) if _full(t) not in have]
        if missing:
            raise bags.BagError(
                f"{path}: topic(s) {', '.join(missing)} not in the bag (it has {', '.join(sorted(have))})"
            )
        for c in r.connections:
            if topics and c.topic not in {_full(t) for t in topics}:
                continue
            if clock and c.topic == "/clock":
                continue
            q = c.ext.offered_qos_profiles
            try:
                cls = _msg_class(c.msgtype, path, c.topic)
            except bags.BagError as e:
                if topics:  # asked for by name: an error; else skipped (e.g. /tf without tf2_msgs)
                    raise
                print(f"rlga bag play: skipping {c.topic}: {str(e).split(': ', 1)[1]}", file=sys.stderr)
                continue
            out.append((c, remaps.get(c.topic, c.topic), cls, _rclpy_qos(q[0] if q else None)))
    if not out:
        raise bags.BagError(f"{path}: nothing to play")
    return info, out


class _Pacer:
    """``--pace-on``: lock-step replay against a consumer. A cycle = the messages of ``--pace-source``
    with one header stamp; before the first message of the next cycle goes out, wait (spinning the
    player's node) until the consumer has published ``--pace-on`` with the stamp of the cycle just sent,
    or ``--pace-timeout``. So a consumer of any speed gets every cycle: no queue can overflow."""

    def __init__(self, node, args, conns, signals):
        from rclpy.executors import SingleThreadedExecutor

        self.node, self.args, self.signals = node, args, signals
        self.source = next(conn for conn, *_ in conns if conn.topic == _full(args.pace_source))
        self.typestore = bags.typestore()
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.answers: set[int] = set()
        self.current: int | None = None
        self.cycles = self.answered = self.timeouts = 0
        self.sub = None

    def wait_for_publisher(self, deadline: float) -> bool:
        """Subscribe to ``--pace-on`` with the type its publisher announces (it must exist by ``deadline``)."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        topic = _full(self.args.pace_on)
        while time.monotonic() < deadline and not self.signals.stop:
            types = dict(self.node.get_topic_names_and_types()).get(topic)
            if types:
                cls = _msg_class(types[0], self.args.bag, topic)
                if "header" not in getattr(cls, "_fields_and_field_types", {}):
                    raise bags.BagError(f"--pace-on {self.args.pace_on}: type {types[0]} has no header stamp")
                self.sub = self.node.create_subscription(
                    cls,
                    topic,
                    lambda m: self.answers.add(contract.stamp_ns(m.header.stamp)),
                    QoSProfile(depth=PLAY_DEPTH, reliability=ReliabilityPolicy.RELIABLE),
                )
                return True
            time.sleep(0.05)
        return False

    def _wait_answer(self) -> None:
        if self.current is None:
            return
        self.cycles += 1
        end = time.monotonic() + self.args.pace_timeout
        while self.current not in self.answers and time.monotonic() < end and not self.signals.stop:
            self.executor.spin_once(timeout_sec=0.001)
        if self.current in self.answers:
            self.answered += 1
        else:
            self.timeouts += 1

    def before(self, conn, raw) -> None:
        if conn.id != self.source.id:
            return
        h = self.typestore.deserialize_cdr(bytes(raw), conn.msgtype).header.stamp
        stamp = contract.stamp_ns(h)
        if stamp != self.current:
            self._wait_answer()
            self.current = stamp

    def finish(self) -> None:
        self._wait_answer()
        self.current = None


def play(args, out=sys.stdout) -> int:
    remaps = parse_remaps(args.remap)
    if args.rate < 0:
        raise bags.BagError(f"--rate must be >= 0, got {args.rate}")
    clock = not args.no_clock
    info, conns = plan(args.bag, remaps, args.topics, clock)
    if args.pace_on and not any(conn.topic == _full(args.pace_source) for conn, *_ in conns):
        raise bags.BagError(f"--pace-source {args.pace_source}: not a topic this replay publishes")
    import os

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from . import spinning

    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    from .. import dds_env

    dds_env.localhost_env(os.environ)  # DDS on loopback only, as every rlga_ros process
    with spinning.StopOnSignal() as signals:
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)  # not sys.argv: --remap is ours
        try:
            node = rclpy.create_node("rlga_bag_player")
            return _play(node, args, info, conns, clock, signals, out)
        finally:
            rclpy.try_shutdown()


def _play(node, args, info, conns, clock, signals, out) -> int:
    from rclpy.qos import ReliabilityPolicy
    from rosbags.rosbag2 import Reader
    from rosgraph_msgs.msg import Clock as ClockMsg

    from . import messages

    pubs, reliable = {}, {}
    for conn, name, cls, qos in conns:
        # Playback runs faster than the recording and a consumer may stall (GC, a loaded machine): a
        # KEEP_LAST writer replaces samples not yet acknowledged, so reliable writers get a deep history.
        if qos.reliability == ReliabilityPolicy.RELIABLE or args.rate == 0:
            qos.depth = max(qos.depth, PLAY_DEPTH)
        pubs[conn.id] = node.create_publisher(cls, name, qos)
        reliable[conn.id] = qos.reliability == ReliabilityPolicy.RELIABLE
    clock_pub = node.create_publisher(ClockMsg, "/clock", messages.command_qos("lockstep")) if clock else None
    by_name = {name: pubs[conn.id] for conn, name, _cls, _q in conns}
    if clock_pub is not None:
        by_name.setdefault("/clock", clock_pub)
    deadline = time.monotonic() + args.wait_timeout
    for t in args.wait_for:
        pub = by_name.get(_full(t))
        if pub is None:
            raise bags.BagError(f"--wait-for {t}: not a topic the player publishes ({', '.join(sorted(by_name))})")
        while pub.get_subscription_count() < 1:
            if time.monotonic() > deadline or signals.stop:
                print(f"[player] no subscriber on {t} after {args.wait_timeout:.0f} s", file=sys.stderr, flush=True)
                return 1
            time.sleep(0.02)
    pacer = _Pacer(node, args, conns, signals) if args.pace_on else None
    if pacer is not None and not pacer.wait_for_publisher(deadline):
        print(
            f"[player] --pace-on {args.pace_on}: no publisher after {args.wait_timeout:.0f} s",
            file=sys.stderr,
            flush=True,
        )
        return 1
    time.sleep(args.delay)
    sent = {k: 0 for k in pubs}
    n = clocks = 0
    step_ns = int(args.clock_step * 1e9)
    last_clock = None
    t0 = wall0 = None
    ids = set(pubs)
    print(
        f"[player] playing {args.bag}: {info['messages']} messages, {info['duration_ns'] * 1e-9:.1f} s of bag "
        f"time, rate {args.rate:g}{', publishing /clock' if clock else ''}",
        file=out,
        flush=True,
    )
    with Reader(Path(args.bag)) as r:
        for conn, t, raw in r.messages(connections=[x for x in r.connections if x.id in ids]):
            if signals.stop:
                break
            if t0 is None:
                t0, wall0 = t, time.monotonic()
            if args.rate > 0:
                wait = wall0 + (t - t0) * 1e-9 / args.rate - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            if pacer is not None:  # before /clock moves on: sim time never runs ahead of the answer
                pacer.before(conn, raw)
            if clock_pub is not None and (last_clock is None or t - last_clock >= step_ns):
                clock_pub.publish(ClockMsg(clock=messages.ns_stamp(t)))
                last_clock = t
                clocks += 1
            pub = pubs[conn.id]
            pub.publish(bytes(raw))
            n += 1
            sent[conn.id] += 1
    if pacer is not None:
        pacer.finish()
    # reliable subscribers get everything before the player's writers go away
    from rclpy.duration import Duration

    for k, pub in list(pubs.items()) + ([(None, clock_pub)] if clock_pub is not None else []):
        if k is None or reliable[k]:
            pub.wait_for_all_acked(Duration(seconds=5))
    wall = time.monotonic() - wall0 if wall0 is not None else 0.0
    names = {conn.id: name for conn, name, _cls, _q in conns}
    per = ", ".join(f"{names[k]} {v}" for k, v in sent.items())
    print(
        f"[player] published {n} messages ({per}){f' and {clocks} /clock' if clock else ''} in {wall:.2f} s"
        f"{' (interrupted)' if signals.stop else ''}",
        file=out,
        flush=True,
    )
    if pacer is not None:
        print(
            f"[player] paced on {args.pace_on}: {pacer.answered} of {pacer.cycles} cycles answered, "
            f"{pacer.timeouts} timed out after {args.pace_timeout:g} s",
            file=out,
            flush=True,
        )
    return 130 if signals.stop else 0
