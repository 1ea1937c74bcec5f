"""A recorder killed with SIGKILL during a recorded run: what it flushed survives, `rlga bag repair` makes
it a complete bag that `rlga bag info` and rosbags read, and nothing older than its flush period is lost.

The graph is stalled first so that "everything published so far" is known exactly (the last /clock this
test saw): SIGSTOP of the learner, so the lock-step sim publishes no new cycle. Sim and encoder stay alive
(with ``diagnostics_period: 0`` and ``republish_s: 0`` nothing is published on timers) until the bag's
files have not changed for 3 s (the recorder's flush period is 0.25 s), so that reliable DDS can still
repair a sample the recorder's reader missed: a stopped writer cannot, and the reader then holds back
every later sample of that topic (seen once under load: the last 130 /odom of a run missing). Then every
node is stopped and the recorder killed.
"""

from __future__ import annotations

import os
import signal
import time
import uuid

import pytest
import ros_helpers
from test_faults_launch import WAIT, _launch_learn, _learning, _no_orphans, _node_pid

pytest.importorskip("rclpy")


def _cli(*argv) -> int:
    from rlga_ros.cli import main

    return main(list(argv))


def _stable_size(path, quiet_s: float = 3.0) -> None:
    """Wait (generously) until the bag's files have not changed for ``quiet_s`` seconds."""

    def size():
        return sum(f.stat().st_size for f in path.iterdir() if f.is_file())

    last, since = size(), time.monotonic()
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        time.sleep(0.2)
        now = size()
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return
    raise AssertionError(f"{path} still growing after {WAIT} s")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_of_the_recorder_loses_nothing_flushed(
    run_node, ros_domain_id, tmp_path, som_file, rclpy_context, storage, capsys
):
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from rlga_ros import bags
    from rlga_ros.nodes.messages import command_qos

    bag = tmp_path / "bag"
    proc, _ = _launch_learn(
        run_node,
        ros_domain_id,
        tmp_path,
        som_file,
        "--record",
        str(bag),
        "--record-storage",
        storage,
        params_extra="    diagnostics_period: 0.0\n    republish_s: 0.0\n",
    )
    _learning(proc)
    seen = {"max": -1, "n": 0}

    def on_clock(msg):
        seen["max"] = max(seen["max"], msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
        seen["n"] += 1

    node = Node("clock_probe_" + uuid.uuid4().hex[:8], context=rclpy_context)
    states: set[int] = set()  # header stamps of the /state messages seen
    node.create_subscription(Clock, "/clock", on_clock, command_qos("lockstep"))
    node.create_subscription(
        JointState,
        "/state",
        lambda m: states.add(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec),
        command_qos("lockstep"),
    )
    try:
        # the probe's /state reader has matched the encoder (discovery under load can take a while; volatile
        # QoS: what came before is not resent): every /state after the first one seen reaches it
        assert ros_helpers.spin_until(node, lambda: states and seen["max"] > max(20_000_000_000, min(states)), WAIT), (
            proc.read_log()
        )
        stalled = [_node_pid(proc, n) for n in ("learner", "sim", "encoder")]
        os.kill(stalled[0], signal.SIGSTOP)  # no command: the lock-step sim publishes no new cycle
        while True:  # until no /clock arrives for 2 s
            n = seen["n"]
            ros_helpers.spin_until(node, lambda: seen["n"] != n, 2.0)
            if seen["n"] == n:
                break
        # handshake, not a race: the encoder has published /state for the last cycle
        assert ros_helpers.spin_until(node, lambda: seen["max"] in states, WAIT), (seen["max"], proc.read_log())
        # sim and encoder alive but silent: the recorder gets (or DDS repairs) every sample, and flushes it
        _stable_size(bag)
        for pid in stalled[1:]:
            os.kill(pid, signal.SIGSTOP)
        os.kill(_node_pid(proc, "recorder"), signal.SIGKILL)
        for pid in stalled:
            os.kill(pid, signal.SIGCONT)
    finally:
        node.destroy_node()
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 1 and "[launch] recorder died (exit killed by SIGKILL)" in log, log
    _no_orphans(ros_domain_id, log)

    assert not (bag / "metadata.yaml").exists()
    capsys.readouterr()
    assert _cli("bag", "info", str(bag)) == 2
    assert "rlga bag repair" in capsys.readouterr().err
    assert _cli("bag", "repair", str(bag)) == 0
    assert "messages kept" in capsys.readouterr().out
    assert (tmp_path / "bag.damaged").is_dir()
    assert _cli("bag", "info", str(bag)) == 0
    assert _cli("bag", "repair", str(bag)) == 0 and "nothing to repair" in capsys.readouterr().out

    info = bags.bag_info(bag)
    assert info["storage"] == storage and info["messages"] > 0, info
    per, counts = bags.recorded_keys(bag)  # rosbags AnyReader over every message
    clock = sorted(per["/clock"])
    assert clock[-1] == seen["max"], (clock[-1], seen["max"])  # nothing published before the stall lost
    stamps = {k for k in clock if k > 0}
    period = min(b - a for a, b in zip(clock, clock[1:]))
    assert stamps == set(range(clock[-1] - period * (len(stamps) - 1), clock[-1] + 1, period)), "holes"
    # sensor messages come before their cycle's /clock: the stall may have caught part of one more cycle
    last, after = clock[-1], {clock[-1] + period}
    for topic in ("/bumper", "/odom", "/state"):
        got = {k for k in per[topic] if k > 0}
        assert {k for k in got if k <= last} == stamps and got - stamps <= after, (topic, sorted(stamps ^ got))
    sonar = {k for k in per["/sonar"] if 0 < k[0] <= last}
    assert {k[0] for k in sonar} == stamps and len(sonar) == 16 * len(stamps), sorted({k[0] for k in sonar} ^ stamps)
    assert {k[0] for k in per["/sonar"] if k[0] > last} <= after
    assert counts["/cmd_vel"] > 0


def test_repair_of_a_bag_cut_mid_chunk(tmp_path):
    """An mcap cut at any byte (a kill during a chunk write): repair keeps every complete chunk."""
    from rlga_ros import bags

    src = tmp_path / "src"
    w = bags.open_writer(src, "mcap")
    spec = bags.TopicSpec("/clock", bags.CLOCK, "command")
    conn = bags.add_connection(w, "/clock", spec, "lockstep")
    ts = bags.typestore()
    Clock, Time = ts.types["rosgraph_msgs/msg/Clock"], ts.types["builtin_interfaces/msg/Time"]
    for i in range(1, 301):
        w.write(conn, i, ts.serialize_cdr(Clock(clock=Time(sec=i, nanosec=0)), bags.CLOCK))
        if i % 100 == 0:
            assert bags.flush(w)  # three complete chunks
    mcap = src / "src.mcap"
    data = mcap.read_bytes()  # before close: no index, no footer
    w.close()
    pos, chunks = 8, []  # offsets of the chunk records (opcode 0x06)
    while pos < len(data):
        if data[pos] == 0x06:
            chunks.append(pos)
        pos += 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
    assert len(chunks) == 3
    for cut, expect in ((len(data), 300), (len(data) - 5, 300), (chunks[2] + 40, 200), (chunks[1] - 1, 100)):
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / f"cut{cut}.mcap").write_bytes(data[:cut])
        assert bags.needs_repair(bag)
        res = bags.repair(bag)
        assert res["repaired"] and res["messages"] == expect, res
        r = bags.open_reader(bag)
        try:
            got = [t for _, t, _ in r.messages()]
        finally:
            r.close()
        assert got == list(range(1, expect + 1))
