"""``recorder``: the graph's topics into a rosbag2 bag, written with ``rosbags`` (no ros2 CLI needed).

    python -m rlga_ros.nodes.recorder_node --ros-args -p out:=bags/run1 [-p storage:=sqlite3] [-p mode:=realtime]
    ros2 run rlga_ros recorder --ros-args ...      # the same, as the console script ``recorder``
    rlga launch learn --record bags/run1 ...        # the same, as one more process of the graph

Topics (names resolved in the node's namespace, written under their full names, e.g. ``/sonar``):
``sonar`` (or ``sonar_00`` … ``sonar_15`` with ``sonar_layout:=per_topic``, ``sonar_scan`` with ``scan``),
``bumper``, ``odom``,
``cmd_vel``, ``initialpose``, ``state``, ``/clock``, ``learner/status``, ``/diagnostics``, ``markers``,
``map_markers`` (docs/TOPICS.md), and, written by the recorder itself (``tf``, :mod:`rlga_ros.bags.tf`),
``/tf_static`` and ``/tf`` (one ``odom → base_link`` per ``odom`` message, at its stamp).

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
- **Writer thread.** The subscription callbacks only stamp the message and append ``(topic, t, bytes)``
  to a queue; a writer thread drains it into the rosbags ``Writer``. A slow write (an mcap chunk being
  compressed and flushed) therefore never stalls the executor, and the DDS readers keep acknowledging
  the publishers' samples (whose lock-step history is only 100 deep). On SIGINT/SIGTERM the samples the
  readers hold but the executor has not dispatched yet are taken, the queue is drained, then the bag is
  closed.
- **Crash tolerance.** Every ``flush_every_s`` (0.25 s of wall time) the writer thread closes the pending
  mcap chunk and flushes the file, or commits the sqlite3 transaction (:func:`rlga_ros.bags.flush`),
  and a timer takes whatever the DDS readers hold that the executor has not dispatched (seen under
  load: a topic's tail left in its reader with the publisher silent); a recorder killed with SIGKILL
  therefore loses at most the last ``flush_every_s`` (plus the queue),
  and ``rlga bag repair BAG`` turns what was written into a complete bag (docs/BAGS.md).
- **Counts.** Received and written messages are counted per topic; on SIGINT/SIGTERM the writer is
  closed (bag readable), the counts are printed and stored in the bag's ``custom_data``
  (key ``rlga_ros.recorder``, the module's former name: old and new bags read alike). ``out`` must not
  exist (rosbags never overwrites).
"""

from __future__ import annotations

import json
import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import bags
from ..bags import tf as tf_bag
from ..core import contract, frames
from ..core.fields import param
from ..core.sonar import SonarConfig
from . import messages, parameters, spinning


@dataclass(frozen=True)
class RecorderParams:
    out: str = param("", "bag directory to create (must not exist)")
    storage: str = param("mcap", "rosbag2 storage plugin", choices=("mcap", "sqlite3"))
    compress: bool = param(False, "mcap only: zstd-compress the chunks (ros2 bag reads it)")
    mode: str = param("lockstep", "the graph's mode (selects the QoS table)", choices=("lockstep", "realtime"))
    sensor_qos: str = param(
        "auto", "auto, sensor_data or reliable (as the sim's)", choices=("auto", "sensor_data", "reliable")
    )
    sonar_layout: str = param(
        "single_topic", "single_topic, per_topic or scan (as the sim's)", choices=("single_topic", "per_topic", "scan")
    )
    sonar_topic: str = param("sonar", "sonar topic (single_topic) or prefix (per_topic, scan)")
    depth: int = param(contract.LOCKSTEP_DEPTH, "reader queue depth per topic", 1, 1_000_000)
    flush_every_s: float = param(
        0.25, "seconds between flushes of the bag (chunk closed / sqlite3 commit): what a SIGKILL can lose", 0.01, 10.0
    )
    wait_topics: tuple[str, ...] = param(
        ("",),
        "topics (as named above) whose publishers must be matched "
        "before recorder/matched is published ([''] = all but the "
        "optional markers, map_markers, /diagnostics)",
    )
    topics: tuple[str, ...] = param(
        ("",),
        "record these topics instead of the graph's table ([''] = the "
        "table); each with the type and QoS its publishers offer, subscribed "
        "once discovered (recorder/matched waits for all of them)",
    )
    all_topics: bool = param(
        False,
        "also record every other topic discovered in the graph (checked every 0.5 s), each with its own type and QoS",
    )
    tf: bool = param(
        True,
        "write /tf_static (base_link -> sonar frames, bumper; from sonar.*) at the start and "
        "/tf (odom -> base_link) for every odom message (no tf2_msgs for rclpy here)",
    )
    sonar_frame_format: str = param(
        contract.SONAR_FRAME_FORMAT, "frame id of transducer i in /tf_static (as the sim's)"
    )
    frame_prefix: str = param(
        "auto", "prefix of the /tf_static frame ids: auto = the node's namespace (as the sim's), '' = none, or a name"
    )
    base_frame: str = param("base_link", "robot frame of /tf_static")
    bumper_frame: str = param("bumper", "bumper frame of /tf_static")


def _rclpy_type(msgtype: str):
    import importlib

    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def reader_qos(spec: bags.TopicSpec, p: RecorderParams) -> QoSProfile:
    offered = bags.offered_qos(spec, p.mode, p.sensor_qos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=p.depth,
        reliability=ReliabilityPolicy.RELIABLE if offered.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if offered.transient_local else DurabilityPolicy.VOLATILE,
    )


class RecorderNode(spinning.ShellNode):
    def __init__(self, **kwargs):
        super().__init__(contract.RECORDER_NODE, **kwargs)
        specs = parameters.declare_config(self, RecorderParams(), runtime=())
        self.p = parameters.read_config(self, specs, lambda d: parameters.config_from_nested(RecorderParams, d))
        # the mounts, from the sim's parameters
        sonar_specs = parameters.declare_config(self, SonarConfig(), "sonar.", runtime=())
        self.sonar = parameters.read_config(
            self, sonar_specs, lambda d: parameters.config_from_nested(SonarConfig, d["sonar"], "sonar.")
        )
        pre = messages.frame_prefix(self, self.p.frame_prefix)
        self.static_tf = frames.static_mounts(
            self.sonar,
            [frames.prefixed(f, pre) for f in contract.sonar_frame_ids(self.p.sonar_frame_format)],
            frames.prefixed(self.p.base_frame, pre),
            frames.prefixed(self.p.bumper_frame, pre),
        )
        if not self.p.out:
            raise parameters.ParamError("parameter out: the bag directory to create is required")
        explicit = [t for t in self.p.topics if t]
        self.topics = [] if explicit else bags.graph_topics(self.p.sonar_layout, self.p.sonar_topic)
        self.names = [self.resolve_topic_name(t.name) for t in self.topics]
        self._wanted = [self.resolve_topic_name(t) for t in explicit]  # discovered by _discover
        self._skipped: set[str] = set()
        self.received = [0] * len(self.topics)
        self.written = [0] * len(self.topics)
        self.errors = 0
        self.last_t = -1
        self.closed = False
        wait = [x for x in self.p.wait_topics if x] if not explicit else []
        unknown = set(wait) - {t.name for t in self.topics}
        if unknown:
            raise parameters.ParamError(
                f"parameter wait_topics: unknown topics {sorted(unknown)} (recorded: {[t.name for t in self.topics]})"
            )
        self.queue: queue.SimpleQueue = queue.SimpleQueue()  # (topic index, log time, bytes) | None
        self.max_backlog = 0
        # the writer lives in its own thread from open to close (sqlite3 objects are bound to their thread)
        self._opened = threading.Event()
        self._open_error: Exception | None = None
        self._close_error: Exception | None = None
        self.thread = threading.Thread(target=self._writer_main, name="bag-writer", daemon=True)
        self.thread.start()
        self._opened.wait()
        if self._open_error is not None:
            raise parameters.ParamError(str(self._open_error))
        self.subs = [
            self.create_subscription(_rclpy_type(t.msgtype), t.name, self._callback(i), reader_qos(t, self.p), raw=True)
            for i, t in enumerate(self.topics)
        ]
        self.wait = [s for s, t in zip(self.subs, self.topics) if (t.name in wait if wait else t.required)]
        # latched True once every awaited topic has a matched publisher: `rlga launch --record` makes the
        # learner wait for it (learner parameter wait_for_recorder), so no command goes unrecorded
        from std_msgs.msg import Bool

        self.matched_pub = self.create_publisher(Bool, contract.RECORDER_MATCHED, messages.recorder_matched_qos())
        self.matched_pub.publish(Bool(data=False))
        from rclpy.clock import Clock, ClockType

        self._match_timer = self.create_timer(0.05, self._check_matched, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # a reader can hold samples the executor was never told to take (seen twice under load: the last
        # ~130 cycles of one topic missing from a bag, its publisher alive and silent for seconds); sweeping
        # the readers every flush period keeps what a SIGKILL can lose to that period, as promised above
        self.create_timer(self.p.flush_every_s, self._take_pending, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self._wanted or self.p.all_topics:
            self._discover()
            self.create_timer(0.5, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"recording {len(self.topics)} topics to {self.p.out} ({self.p.storage}, "
            f"{self.p.mode} QoS, use_sim_time={self.get_parameter('use_sim_time').value})"
        )
        self.announce_ready(self.p.out)

    def _discover(self) -> None:
        """Subscribe the wanted (or, with all_topics, every) topic once a publisher of it is discovered:
        its type, and the QoS its publishers offer (reliable / transient local only if all of them are)."""
        types = dict(self.get_topic_names_and_types())
        own = {self.resolve_topic_name(contract.RECORDER_MATCHED), "/rosout", "/parameter_events"}
        todo = list(self._wanted)
        if self.p.all_topics:
            todo += sorted(types)
        for name in dict.fromkeys(todo):
            if name in own or name in self.names or name in self._skipped or name not in types:
                continue
            pubs = self.get_publishers_info_by_topic(name)
            if not pubs:
                continue
            msgtype = types[name][0]
            try:
                cls = _rclpy_type(msgtype)
                if msgtype not in bags.typestore().types:
                    raise KeyError(msgtype)
            except (ImportError, AttributeError, KeyError, ValueError):
                self._skipped.add(name)
                self.get_logger().warn(f"not recording {name}: type {msgtype} unknown to rclpy or rosbags here")
                continue
            q = [p.qos_profile for p in pubs]
            offered = contract.QosSpec(
                reliable=all(x.reliability == ReliabilityPolicy.RELIABLE for x in q),
                depth=max(1, max(int(x.depth) for x in q)),
                transient_local=all(x.durability == DurabilityPolicy.TRANSIENT_LOCAL for x in q),
            )
            spec = bags.TopicSpec(name, msgtype, "discovered")
            i = len(self.topics)
            self.topics.append(spec)
            self.names.append(name)
            self.received.append(0)
            self.written.append(0)
            self.queue.put(("add", i, name, spec, offered))  # the writer thread adds the connection
            rq = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=self.p.depth,
                reliability=ReliabilityPolicy.RELIABLE if offered.reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=(DurabilityPolicy.TRANSIENT_LOCAL if offered.transient_local else DurabilityPolicy.VOLATILE),
            )
            sub = self.create_subscription(cls, name, self._callback(i), rq, raw=True)
            self.subs.append(sub)
            if name in self._wanted:
                self.wait.append(sub)
            self.get_logger().info(
                f"recording {name} ({msgtype}, {'reliable' if offered.reliable else 'best effort'}"
                f"{', transient local' if offered.transient_local else ''})"
            )

    def _check_matched(self) -> None:
        if any(n not in self.names for n in self._wanted):
            return
        if all(s.get_publisher_count() >= 1 for s in self.wait):
            self._match_timer.cancel()
            from std_msgs.msg import Bool

            self.matched_pub.publish(Bool(data=True))
            self.get_logger().info(f"matched the publishers of {len(self.wait)} topics")

    def _callback(self, i: int):
        put = self.queue.put

        def cb(data: bytes) -> None:
            self.received[i] += 1
            t = self.get_clock().now().nanoseconds
            if t <= self.last_t:
                t = self.last_t + 1
            self.last_t = t
            put((i, t, data))

        return cb

    def _writer_main(self) -> None:
        """The writer thread: open the bag, queue → bag until the ``None`` that :meth:`close` puts, close."""
        try:
            self.writer = bags.open_writer(self.p.out, self.p.storage, self.p.compress)
            self.conns = [
                bags.add_connection(self.writer, name, t, self.p.mode, self.p.sensor_qos)
                for name, t in zip(self.names, self.topics)
            ]
            tf = tf_bag.TfWriter(self.writer, self.static_tf, self.p.mode) if self.p.tf else None
            import datetime

            self.writer.set_custom_data(
                "rlga_ros.recorded_at", datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")
            )
            self.writer.set_custom_data(
                "rlga_ros.time_source", "sim" if self.get_parameter("use_sim_time").value else "system"
            )
        except Exception as e:  # BagError: exists already, unknown storage, ...
            self._open_error = e
            self._opened.set()
            return
        self._opened.set()
        get, write, conns = self.queue.get, self.writer.write, self.conns
        every = self.p.flush_every_s
        next_flush = time.monotonic() + every
        while True:
            try:
                item = get(timeout=every)
            except queue.Empty:
                item = ()
            if time.monotonic() >= next_flush:  # at most `every` of data only in memory
                self._flush()
                next_flush = time.monotonic() + every
            if item is None:
                break
            if not item:
                continue
            if item[0] == "add":  # a discovered topic: its connection, before its first message
                _, i, name, spec, offered = item
                try:
                    conns.append(bags.add_connection(self.writer, name, spec, self.p.mode, offered=offered))
                except Exception as e:
                    conns.append(None)
                    print(
                        f"[recorder] ERROR: cannot add {name} to the bag: {type(e).__name__}: {e}",
                        file=sys.stderr,
                        flush=True,
                    )
                continue
            i, t, data = item
            try:
                if tf is not None:
                    tf.before(t, data if self.topics[i].msgtype == bags.ODOM else None)
                write(conns[i], t, data)
            except Exception as e:  # disk full, ...: count it, say it once
                self.errors += 1
                if self.errors == 1:
                    print(
                        f"[recorder] ERROR: could not write to {self.p.out}: {type(e).__name__}: {e}",
                        file=sys.stderr,
                        flush=True,
                    )
                continue
            self.written[i] += 1
            backlog = self.queue.qsize()
            if backlog > self.max_backlog:
                self.max_backlog = backlog
        try:
            self.writer.set_custom_data("rlga_ros.recorder", json.dumps(self.counts(), sort_keys=True))
            self.writer.close()
            bags.set_ros_distro(self.p.out)
        except Exception as e:
            self._close_error = e

    def _flush(self) -> None:
        try:
            bags.flush(self.writer)
        except Exception as e:  # disk full, ...: the next flush or close tries again
            self.errors += 1
            print(
                f"[recorder] ERROR: could not flush {self.p.out}: {type(e).__name__}: {e}", file=sys.stderr, flush=True
            )

    def counts(self) -> dict:
        return {name: {"received": r, "written": w} for name, r, w in zip(self.names, self.received, self.written)}

    def _take_pending(self) -> None:
        """Take what the DDS readers hold but the executor has not dispatched yet (the spin loop stops
        between callbacks on SIGINT/SIGTERM): a reliable reader has acknowledged those samples, so the
        publishers will not resend them; without this they would be missing from the bag."""
        for sub in self.subs:
            try:
                with sub.handle:
                    while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                        sub.callback(got[0])
            except Exception:  # ROS already shut down (external shutdown): nothing left to take
                continue

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._take_pending()
        self.queue.put(None)  # after everything received: drain, then close
        self.thread.join()
        counts = self.counts()
        if self._close_error is not None:
            e = self._close_error
            print(
                f"[recorder] ERROR: closing {self.p.out} failed: {type(e).__name__}: {e}", file=sys.stderr, flush=True
            )
            raise e
        total_r, total_w = sum(self.received), sum(self.written)
        lines = [f"  {n}: {v['written']}/{v['received']}" for n, v in counts.items()]
        print(
            f"[recorder] closed {Path(self.p.out)}: {total_w} of {total_r} received messages written "
            f"({total_r - total_w} lost), writer backlog max {self.max_backlog}\n" + "\n".join(lines),
            flush=True,
        )


def main(args=None) -> int:
    return spinning.spin_main(lambda: RecorderNode(), args, prog="recorder")


if __name__ == "__main__":
    sys.exit(main())
