"""``recorder``: the graph's topics into a rosbag2 bag, written with ``rosbags`` (no ros2 CLI needed).

    python -m rlga_ros.recorder --ros-args -p out:=bags/run1 [-p storage:=sqlite3] [-p mode:=realtime]
    rlga launch learn --record bags/run1 ...        # the same, as one more process of the graph

Topics (names resolved in the node's namespace, written under their full names, e.g. ``/sonar``):
``sonar`` (or ``sonar_00`` … ``sonar_15`` with ``sonar_layout:=per_topic``), ``bumper``, ``odom``,
``cmd_vel``, ``initialpose``, ``state``, ``/clock``, ``learner/status`` (docs/TOPICS.md).

- **Raw CDR.** Subscriptions are ``raw=True``: rclpy hands over the serialized bytes, which go into
  the bag unchanged (no deserialise/serialise round trip).
- **QoS.** The subscriptions use the graph's QoS table for ``mode``/``sensor_qos`` (lock-step: all
  reliable; real time: sensors best effort) with a deep reader queue (``depth``, 1000), so a
  momentarily slow disk does not drop messages. Each topic's connection carries the QoS its publishers
  offer in the project (``offered_qos_profiles`` in the bag metadata).
- **Timestamps.** A message's log time is the node clock when it was received — *sim time* under
  ``use_sim_time`` (``rlga launch`` sets it), made strictly increasing by 1 ns steps so that the bag's
  time order is exactly the receive order (many messages arrive at one sim time). ``header.stamp``
  inside the messages is untouched; the offline tools assemble cycles by it.
- **Counts.** Received and written messages are counted per topic; on SIGINT/SIGTERM the writer is
  closed (bag readable), the counts are printed and stored in the bag's ``custom_data``
  (``rlga_ros.recorder``). ``out`` must not exist (rosbags never overwrites).
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import bags
from .core.config import param
from .nodes import common as c


@dataclass(frozen=True)
class RecorderParams:
    out: str = param("", "bag directory to create (must not exist)")
    storage: str = param("mcap", "rosbag2 storage plugin", choices=("mcap", "sqlite3"))
    compress: bool = param(False, "mcap only: zstd-compress the chunks (ros2 bag reads it)")
    mode: str = param("lockstep", "the graph's mode (selects the QoS table)", choices=("lockstep", "realtime"))
    sensor_qos: str = param("auto", "auto, sensor_data or reliable (as the sim's)",
                            choices=("auto", "sensor_data", "reliable"))
    sonar_layout: str = param("single_topic", "single_topic or per_topic (as the sim's)",
                              choices=("single_topic", "per_topic"))
    sonar_topic: str = param("sonar", "sonar topic (single_topic) or prefix (per_topic)")
    depth: int = param(1000, "reader queue depth per topic", 1, 1_000_000)
    wait_topics: tuple[str, ...] = param(("",), "topics (as named above) whose publishers must be matched "
                                               "before recorder/matched is published ([''] = all)")


def _rclpy_type(msgtype: str):
    import importlib
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def reader_qos(spec: bags.TopicSpec, p: RecorderParams) -> QoSProfile:
    offered = bags.offered_qos(spec, p.mode, p.sensor_qos)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=p.depth,
                      reliability=ReliabilityPolicy.RELIABLE if offered.reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class RecorderNode(c.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        specs = c.declare_config(self, RecorderParams())
        self.p = c.read_config(self, specs, lambda d: c.config_from_nested(RecorderParams, d))
        if not self.p.out:
            raise c.ParamError("parameter out: the bag directory to create is required")
        self.topics = bags.graph_topics(self.p.sonar_layout, self.p.sonar_topic)
        try:
            self.writer = bags.open_writer(self.p.out, self.p.storage, self.p.compress)
        except bags.BagError as e:
            raise c.ParamError(str(e)) from None
        self.names = [self.resolve_topic_name(t.name) for t in self.topics]
        self.received = [0] * len(self.topics)
        self.written = [0] * len(self.topics)
        self.errors = 0
        self.last_t = -1
        self.closed = False
        self.conns = [bags.add_connection(self.writer, name, t, self.p.mode, self.p.sensor_qos)
                      for name, t in zip(self.names, self.topics)]
        self.subs = [self.create_subscription(_rclpy_type(t.msgtype), t.name, self._callback(i),
                                              reader_qos(t, self.p), raw=True)
                     for i, t in enumerate(self.topics)]
        wait = [x for x in self.p.wait_topics if x]
        unknown = set(wait) - {t.name for t in self.topics}
        if unknown:
            raise c.ParamError(f"parameter wait_topics: unknown topics {sorted(unknown)} "
                               f"(recorded: {[t.name for t in self.topics]})")
        self.wait = [s for s, t in zip(self.subs, self.topics) if not wait or t.name in wait]
        # latched True once every awaited topic has a matched publisher: `rlga launch --record` makes the
        # learner wait for it (learner parameter wait_for_recorder), so no command goes unrecorded
        from std_msgs.msg import Bool
        self.matched_pub = self.create_publisher(
            Bool, "recorder/matched", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                 durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.matched_pub.publish(Bool(data=False))
        from rclpy.clock import Clock, ClockType
        self._match_timer = self.create_timer(0.05, self._check_matched, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording {len(self.topics)} topics to {self.p.out} ({self.p.storage}, "
                               f"{self.p.mode} QoS, use_sim_time={self.get_parameter('use_sim_time').value})")
        self.announce_ready(self.p.out)

    def _check_matched(self) -> None:
        if all(s.get_publisher_count() >= 1 for s in self.wait):
            self._match_timer.cancel()
            from std_msgs.msg import Bool
            self.matched_pub.publish(Bool(data=True))
            self.get_logger().info(f"matched the publishers of {len(self.wait)} topics")

    def _callback(self, i: int):
        conn = self.conns[i]

        def cb(data: bytes) -> None:
            self.received[i] += 1
            t = self.get_clock().now().nanoseconds
            if t <= self.last_t:
                t = self.last_t + 1
            self.last_t = t
            try:
                self.writer.write(conn, t, data)
            except Exception as e:  # disk full, ...: count it, say it once
                self.errors += 1
                if self.errors == 1:
                    self.get_logger().error(f"could not write to {self.p.out}: {type(e).__name__}: {e}")
                return
            self.written[i] += 1
        return cb

    def counts(self) -> dict:
        return {name: {"received": r, "written": w} for name, r, w in zip(self.names, self.received, self.written)}

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        counts = self.counts()
        try:
            self.writer.set_custom_data("rlga_ros.recorder", json.dumps(counts, sort_keys=True))
            self.writer.close()
        except Exception as e:
            print(f"[recorder] ERROR: closing {self.p.out} failed: {type(e).__name__}: {e}", file=sys.stderr,
                  flush=True)
            raise
        total_r, total_w = sum(self.received), sum(self.written)
        lines = [f"  {n}: {v['written']}/{v['received']}" for n, v in counts.items()]
        print(f"[recorder] closed {Path(self.p.out)}: {total_w} of {total_r} received messages written "
              f"({total_r - total_w} lost)\n" + "\n".join(lines), flush=True)


def main(args=None) -> int:
    return c.spin_main(lambda: RecorderNode(), args, prog="recorder")


if __name__ == "__main__":
    sys.exit(main())
