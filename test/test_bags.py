"""Bags: the recorder node (signals, lost messages), `rlga bag info`, `rlga learn-offline` (round trip and
every error path), interop of the recorded CDR with rclpy. The sample bags in bags/ are used as data."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
import ros_helpers

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_LEARN = ROOT / "bags" / "learn_lockstep"
SAMPLE_EXEC = ROOT / "bags" / "execute_realtime"
WAIT = ros_helpers.HANG_S  # for what must happen: a hang guard, not a speed check


def _cli(*args) -> int:
    from rlga_ros.cli import main

    return main([str(a) for a in args])


def _stamp(m) -> int:
    return int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)


def _copy_bag(src: Path, dst: Path, rename=None, drop=(), storage="mcap") -> Path:
    """Rewrite ``src`` into ``dst`` with raw CDR (topics renamed by ``rename``, ``drop`` left out)."""
    from rosbags.rosbag2 import Reader

    from rlga_ros import bags

    rename = rename or {}
    w = bags.open_writer(dst, storage)
    ts = bags.typestore()
    with Reader(src) as r:
        conns = {}
        for c in r.connections:
            if c.topic in drop:
                continue
            conns[c.id] = w.add_connection(
                rename.get(c.topic, c.topic), c.msgtype, typestore=ts, offered_qos_profiles=c.ext.offered_qos_profiles
            )
        for c, t, raw in r.messages():
            if c.id in conns:
                w.write(conns[c.id], t, raw)
    w.close()
    return dst


# --------------------------------------------------------------------------------------------------
# Recorder node


@pytest.mark.parametrize("sig, storage", [(signal.SIGINT, "mcap"), (signal.SIGTERM, "sqlite3")])
def test_recorder_closes_a_readable_bag_on_signal(tmp_path, run_node, rclpy_context, sig, storage):
    import os

    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rosbags.highlevel import AnyReader
    from sensor_msgs.msg import Range

    from rlga_ros.core import contract
    from rlga_ros.nodes import messages

    bag = tmp_path / "bag"
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.recorder_node",
            "--ros-args",
            "-p",
            f"out:={bag}",
            "-p",
            f"storage:={storage}",
        ]
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY recorder", WAIT), proc.read_log()
    node = Node("probe", context=rclpy_context)
    try:
        sonar = node.create_publisher(Range, "sonar", messages.sensor_qos("auto", "lockstep"))
        cmd = node.create_publisher(Twist, "cmd_vel", messages.command_qos("lockstep"))
        assert ros_helpers.spin_until(
            node, lambda: sonar.get_subscription_count() and cmd.get_subscription_count(), WAIT
        )
        for k in range(1, 11):
            for m in messages.range_msgs(k * 300_000_000, contract.sonar_frame_ids(), 0.4, 0.15, 6.5):
                m.range = 1.0 + 0.01 * k
                sonar.publish(m)
            cmd.publish(messages.twist_msg(0.1524, 0.3))
        # handshake, not a sleep: the recorder's reliable readers have acknowledged every sample (what
        # they acknowledged and the recorder has not yet dispatched when the signal comes, it takes on close)
        from rclpy.duration import Duration

        for pub in (sonar, cmd):
            assert pub.wait_for_all_acked(Duration(seconds=120)), proc.read_log()
    finally:
        node.destroy_node()
    os.killpg(proc.pid, sig)
    assert proc.wait(timeout=WAIT) == 0, proc.read_log()
    with AnyReader([bag]) as r:
        counts = Counter(c.topic for c, _t, _raw in r.messages())
        ranges = [r.deserialize(raw, c.msgtype).range for c, _t, raw in r.messages() if c.topic == "/sonar"]
    assert counts["/sonar"] == 160 and counts["/cmd_vel"] == 10, counts
    assert ranges[-1] == pytest.approx(1.10, abs=1e-6)
    log = proc.read_log()  # per topic (a foreign /diagnostics on the domain would change the total)
    assert (
        "  /sonar: 160/160\n" in log and "  /cmd_vel: 10/10\n" in log and " received messages written (0 lost)" in log
    ), log


def test_recorder_refuses_an_existing_bag(tmp_path, run_node):
    (tmp_path / "bag").mkdir()
    proc = run_node(
        [sys.executable, "-m", "rlga_ros.nodes.recorder_node", "--ros-args", "-p", f"out:={tmp_path / 'bag'}"]
    )
    assert proc.wait(timeout=30) == 2
    assert "exists already" in proc.read_log()


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory, domain_allocator, som_file):
    """`rlga launch learn --record` of a 2 robot-minute lock-step run: (bag, artefact dir, launcher log)."""
    tmp = tmp_path_factory.mktemp("recorded")
    proc = ros_helpers.recorded_learn_run(tmp, domain_allocator.next(), som_file, budget_minutes=2.0)
    assert proc.returncode == 3, proc.read_log()  # 2 robot-minutes: the budget ends it, not converged
    return tmp / "bag", tmp / "out", proc.read_log()


def test_recorded_learn_run_has_every_message(recorded_run):
    """Nothing lost: every cycle the learner answered is in the bag with 16 ranges, bumper, odom, state,
    /clock, and every command it sent (cmd_vel + initialpose)."""
    from rosbags.highlevel import AnyReader

    bag, out, log = recorded_run
    metrics = json.loads((out / "metrics.json").read_text())
    cycles, steps = metrics["ros"]["cycles"], metrics["learning_steps"]
    assert steps == 400 and cycles > steps
    per: dict[str, set] = {}
    counts = Counter()
    with AnyReader([bag]) as r:
        for c, _t, raw in r.messages():
            counts[c.topic] += 1
            m = r.deserialize(raw, c.msgtype)
            if c.topic == "/clock":
                ns = int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)
                per.setdefault(c.topic, set()).add(ns)
            elif hasattr(m, "header") and c.topic not in ("/initialpose", "/learner/status"):
                key = (_stamp(m), m.header.frame_id) if c.topic == "/sonar" else _stamp(m)
                per.setdefault(c.topic, set()).add(key)
    new = {t: {k for k in v if (k[0] if isinstance(k, tuple) else k) > 0} for t, v in per.items()}
    assert len(new["/sonar"]) == 16 * cycles
    for t in ("/bumper", "/odom", "/state", "/clock"):
        assert len(new[t]) == cycles, t
    # the sim waited for the recorder (its own writers matched it): the start-up cycle's sensor messages
    # (stamp 0) are in the bag too. Not necessarily the encoder's state for it: the recorder may see the
    # encoder's publisher before the encoder's writer has matched the recorder (discovery is not symmetric).
    assert {(0, f"sonar_{i:02d}") for i in range(16)} <= per["/sonar"]
    assert 0 in per["/bumper"] and 0 in per["/odom"]
    assert counts["/cmd_vel"] == steps
    assert counts["/initialpose"] == cycles - steps
    assert "(0 lost)" in log
    sys.stdout.write(f"\nrecorded {sum(counts.values())} messages of {cycles} cycles, 0 lost: {dict(counts)}\n")


def test_recorded_realtime_execute_run_starts_at_the_start_up_cycle(
    tmp_path, run_node, ros_domain_id, policy_dir, rclpy_context
):
    """`rlga launch execute --mode realtime --record`: the sim waits for the recorder, so the bag holds
    every cycle from the start-up one (stamp 0) on, each complete, with no gap (without the wait the
    first cycles are lost)."""
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.cli",
            "launch",
            "execute",
            "--mode",
            "realtime",
            "--policy",
            policy_dir,
            "--map",
            "test",
            "--domain-id",
            str(ros_domain_id),
            "--record",
            str(bag),
        ],
        grace=20,
    )
    assert ros_helpers.wait_for_log(proc, "the recorder matched every topic: starting", 60), proc.read_log()
    from test_nodes_launch import _clock_ticks

    assert _clock_ticks(rclpy_context, 10), proc.read_log()  # ~10 real-time cycles (no speed bound)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=WAIT) == 0, proc.read_log()
    stamps: dict[str, list[int]] = {}
    with AnyReader([bag]) as r:
        for c, _t, raw in r.messages():
            m = r.deserialize(raw, c.msgtype)
            if c.topic == "/clock":
                stamps.setdefault(c.topic, []).append(int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec))
            elif c.topic in ("/sonar", "/bumper", "/odom"):
                stamps.setdefault(c.topic, []).append(_stamp(m))
    period = 300_000_000
    clock = sorted(stamps["/clock"])
    assert len(clock) >= 5 and clock[0] == 0, clock[:3]
    assert clock == [k * period for k in range(len(clock))]  # no cycle missing
    for t in ("/bumper", "/odom"):
        assert sorted(stamps[t])[: len(clock) - 1] == clock[:-1], t
    sonar = Counter(stamps["/sonar"])
    assert all(sonar[s] == 16 for s in clock[:-1])


def test_learn_offline_round_trip(recorded_run, tmp_path, capsys):
    """record → learn-offline → rlga evaluate; the rebuilt frames give the online run's reinforcements and
    the encoder gives the recorded states."""
    from rlga_ros.core import artifacts

    bag, online, _log = recorded_run
    out = tmp_path / "offline"
    assert _cli("learn-offline", "--bag", bag, "--out", out) == 0
    art, ref = artifacts.load(out), artifacts.load(online)
    assert art.arrays["negative_flags"].tolist() == ref.arrays["negative_flags"].tolist()
    off = art.meta["offline"]
    assert off["recorded_states_equal"] == off["recorded_states_checked"] > 400
    assert art.meta["result"]["learning_steps"] == 400
    assert _cli("evaluate", out, "--steps", 50) in (0, 1)
    assert "proper steps" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------------
# Sample bags: info, offline learning, errors


def test_bag_info_sample(capsys):
    assert _cli("bag", "info", SAMPLE_LEARN) == 0
    text = capsys.readouterr().out
    assert "Storage id:        mcap" in text
    # 416 cycles of 16 (plus the sim's idle republishes of a cycle, same stamp, when it waited > 1 s)
    n = int(text.split("Topic: /sonar | Type: sensor_msgs/msg/Range | Count: ")[1].split()[0])
    assert n % 16 == 0 and n >= 16 * 416, n
    assert "Topic: /cmd_vel | Type: geometry_msgs/msg/Twist | Count: 400" in text
    assert "QoS: RELIABLE, KEEP_LAST 100" in text and "Lost: 0" in text
    assert _cli("bag", "info", SAMPLE_EXEC, "--json") == 0
    info = json.loads(capsys.readouterr().out)
    sonar = next(t for t in info["topics"] if t["topic"] == "/sonar")
    assert sonar["qos"][0]["reliability"] == "BEST_EFFORT" and sonar["count"] % 16 == 0


def test_sample_bag_sizes():
    for b in (SAMPLE_LEARN, SAMPLE_EXEC):
        assert sum(f.stat().st_size for f in b.iterdir()) < 1_000_000, b


def test_learn_offline_train_som_and_two_bags(tmp_path, capsys):
    from rlga_ros.core import artifacts

    out = tmp_path / "som-run"
    assert _cli("learn-offline", "--bag", SAMPLE_LEARN, "--bag", SAMPLE_EXEC, "--train-som", "--out", out) == 0
    art = artifacts.load(out)
    assert art.meta["offline"]["bags"][1]["transitions"] > 0
    assert art.q.shape == (220, 5)
    assert _cli("evaluate", out, "--steps", 30) in (0, 1)


def _err(capsys, *args) -> str:
    assert _cli("learn-offline", *args) == 2
    return capsys.readouterr().err


def test_learn_offline_errors_name_the_bag_and_problem(tmp_path, capsys):
    out = tmp_path / "out"
    msg = _err(capsys, "--bag", tmp_path / "nope", "--out", out)
    assert "nope: no such bag" in msg

    trunc = tmp_path / "trunc"
    shutil.copytree(SAMPLE_LEARN, trunc)
    f = next(trunc.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    msg = _err(capsys, "--bag", trunc, "--out", out)
    assert "trunc: unreadable bag" in msg

    garbage = tmp_path / "garbage"
    shutil.copytree(SAMPLE_LEARN, garbage)
    (garbage / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2\n")
    assert "garbage: unreadable bag" in _err(capsys, "--bag", garbage, "--out", out)

    nocmd = _copy_bag(SAMPLE_LEARN, tmp_path / "nocmd", drop=("/cmd_vel",))
    msg = _err(capsys, "--bag", nocmd, "--out", out)
    assert "nocmd: topic(s) /cmd_vel missing" in msg and "--remap" in msg

    ns = _copy_bag(
        SAMPLE_LEARN,
        tmp_path / "ns",
        rename={t: "/robot1" + t for t in ("/sonar", "/bumper", "/odom", "/cmd_vel", "/initialpose")},
    )
    assert "ns: topic(s) /bumper, /odom, /cmd_vel, /sonar" in _err(capsys, "--bag", ns, "--out", out)
    remaps = [
        a for t in ("sonar", "bumper", "odom", "cmd_vel", "initialpose") for a in ("--remap", f"/robot1/{t}:=/{t}")
    ]
    assert _cli("learn-offline", "--bag", ns, "--out", out, *remaps) == 0
    capsys.readouterr()

    wrong = _copy_bag(SAMPLE_LEARN, tmp_path / "wrong", rename={"/odom": "/odom_real", "/cmd_vel": "/odom"})
    msg = _err(capsys, "--bag", wrong, "--out", out, "--remap", "/state:=/cmd_vel")
    assert "wrong: topic /odom has type geometry_msgs/msg/Twist, expected nav_msgs/msg/Odometry" in msg

    # a good artefact is never replaced by the result of a bad bag
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "unreadable" in _err(capsys, "--bag", SAMPLE_LEARN, "--bag", trunc, "--out", out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# --------------------------------------------------------------------------------------------------
# Interop: what the project records deserialises identically with rosbags and rclpy


def _same(a, b, path="") -> None:
    """Field-by-field comparison of an rclpy message ``a`` and a rosbags message ``b``."""
    if hasattr(a, "get_fields_and_field_types"):
        for name in a.get_fields_and_field_types():
            _same(getattr(a, name), getattr(b, name), f"{path}.{name}")
    elif isinstance(a, (list, tuple)) or (hasattr(a, "__len__") and not isinstance(a, (str, bytes))):
        a, b = list(a), list(b)
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, bytes) and len(a) == 1:  # rclpy 'byte' fields are bytes, rosbags' are int
        assert a[0] == int(b), (path, a, b)
    elif isinstance(a, float):
        assert (math.isnan(a) and math.isnan(b)) or a == float(b), (path, a, b)
    else:
        assert a == b, (path, a, b)


def test_recorded_cdr_deserialises_with_rosbags_and_rclpy(recorded_run):
    pytest.importorskip("rclpy")
    import importlib

    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader

    bag, _out, _log = recorded_run
    seen = Counter()
    for b in (bag, SAMPLE_LEARN, SAMPLE_EXEC):
        with AnyReader([b]) as r:
            for c, _t, raw in r.messages():
                pkg, _, name = c.msgtype.split("/")
                try:
                    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
                except ImportError:  # tf2_msgs: written by the recorder with rosbags, no rclpy wheel here
                    assert c.msgtype == "tf2_msgs/msg/TFMessage", c.msgtype
                    continue
                _same(deserialize_message(bytes(raw), cls), r.deserialize(raw, c.msgtype), c.topic)
                seen[c.msgtype] += 1
    assert len(seen) == 8, seen  # every message type of the graph (markers included), but TF


# --------------------------------------------------------------------------------------------------
# Replay: rlga bag play


@pytest.mark.parametrize(
    "pacing", [["--rate", "20"], ["--rate", "0", "--pace-on", "/state"]], ids=["rate20", "lockstep-paced"]
)
def test_bag_play_into_an_encoder_gives_the_recorded_states(run_node, rclpy_context, som_file, tmp_path, pacing):
    """The sample bag replayed (raw, recorded /state remapped away) into a fresh encoder with use_sim_time,
    at 20× bag time (~6 s) or as fast as the encoder answers (`--rate 0 --pace-on /state`): its states
    equal the recorded ones stamp for stamp, and /clock follows bag time."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from rlga_ros.core import contract

    recorded = {}
    with AnyReader([SAMPLE_LEARN]) as r:
        for conn, _t, raw in r.messages():
            if conn.topic == "/state":
                m = r.deserialize(raw, conn.msgtype)
                recorded[_stamp(m)] = int(m.position[0])
    enc = run_node(
        ros_helpers.node_args("encoder", "-p", "use_sim_time:=true", "-p", "mode:=lockstep", "-p", f"som:={som_file}")
    )
    assert ros_helpers.wait_for_log(enc, "RLGA_READY encoder", WAIT), enc.read_log()
    node = Node("probe", context=rclpy_context)
    got, clocks = {}, []
    try:
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        sub = node.create_subscription(
            JointState, "state", lambda m: got.__setitem__(contract.stamp_ns(m.header.stamp), contract.state_of(m)), qos
        )
        node.create_subscription(Clock, "/clock", lambda m: clocks.append(contract.stamp_ns(m.clock)), qos)
        assert ros_helpers.spin_until(node, lambda: sub.get_publisher_count() >= 1, WAIT)
        pace = ["--pace-timeout", "120"] if "--pace-on" in pacing else []  # no speed bound on the encoder
        player = run_node(
            [
                sys.executable,
                "-m",
                "rlga_ros.cli",
                "bag",
                "play",
                str(SAMPLE_LEARN),
                *pacing,
                *pace,
                "--remap",
                "/state:=/state_recorded",
                "--wait-for",
                "/sonar",
            ]
        )
        # a stalled consumer (GC, a loaded CI machine): the encoder frozen for 0.5 s mid-playback,
        # ~33 cycles (~530 Range messages) at 20x, must lose nothing on reliable QoS (paced: the player waits)
        ros_helpers.spin_until(node, lambda: len(got) >= 100, 30)
        os.kill(enc.pid, signal.SIGSTOP)
        time.sleep(0.5)
        os.kill(enc.pid, signal.SIGCONT)
        assert ros_helpers.spin_until(node, lambda: player.poll() is not None, 240), player.read_log()
        assert player.returncode == 0, player.read_log()
        ros_helpers.spin_until(node, lambda: set(recorded) - set(got) <= {0}, 60)  # the last states in flight
    finally:
        node.destroy_node()
    log = player.read_log()
    from rlga_ros import bags

    n_sonar = next(t["count"] for t in bags.bag_info(SAMPLE_LEARN)["topics"] if t["topic"] == "/sonar")
    assert f"/sonar {n_sonar}" in log and "/state_recorded 416" in log, log
    if "--pace-on" in pacing:
        assert "paced on /state: 416 of 416 cycles answered, 0 timed out after 120 s" in log, log
    common = [s for s in recorded if s in got]
    assert len(common) >= 0.95 * len(recorded), (len(common), len(recorded), len(got))
    # the only recorded state without its sonar in the bag: the start-up cycle (stamp 0, before the handshake)
    assert set(recorded) - set(got) <= {0}, sorted(set(recorded) - set(got))[:10]
    assert all(got[s] == recorded[s] for s in common)
    assert set(got) <= set(recorded)
    with AnyReader([SAMPLE_LEARN]) as r:
        end = r.end_time
    assert clocks == sorted(clocks) and abs(clocks[-1] - end) < 1_000_000_000, (clocks[-3:], end)
    sys.stdout.write(
        f"\nreplayed: {len(common)}/{len(recorded)} recorded states reproduced, {len(clocks)} /clock messages\n"
    )


def test_bag_play_bad_bags_give_the_info_errors(tmp_path, capsys):
    trunc = tmp_path / "trunc"
    shutil.copytree(SAMPLE_LEARN, trunc)
    f = next(trunc.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    garbage = tmp_path / "garbage"
    shutil.copytree(SAMPLE_LEARN, garbage)
    (garbage / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2\n")
    empty = tmp_path / "empty"
    empty.mkdir()
    for bad, expect in (
        (tmp_path / "nope", "nope: no such bag"),
        (empty, "empty: not a rosbag2 bag"),
        (trunc, "trunc: unreadable bag"),
        (garbage, "garbage: unreadable bag"),
    ):
        assert _cli("bag", "info", bad) == 2
        info_err = capsys.readouterr().err
        assert _cli("bag", "play", bad, "--rate", "0") == 2
        play_err = capsys.readouterr().err
        assert expect in play_err and play_err == info_err, (play_err, info_err)
    assert _cli("bag", "play", SAMPLE_LEARN, "--topics", "/nope") == 2
    assert "topic(s) /nope not in the bag" in capsys.readouterr().err
    assert _cli("bag", "play", SAMPLE_LEARN, "--remap", "sonar") == 2
    assert "FROM:=TO" in capsys.readouterr().err
    assert _cli("bag", "play", SAMPLE_LEARN, "--rate", "0", "--pace-on", "/state", "--pace-source", "/nope") == 2
    assert "--pace-source /nope: not a topic this replay publishes" in capsys.readouterr().err


def test_offline_learner_node(tmp_path, run_node):
    """`ros2 run rlga_ros offline_learner --ros-args -p bag:=[...]`: the CLI's offline learning, no graph
    needed; the learner node refuses the offline parameters it used to take, pointing here."""
    from rlga_ros.core import artifacts

    out = tmp_path / "offline"
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.offline_learner_node",
            "--ros-args",
            "-p",
            f"bag:=['{SAMPLE_LEARN}']",
            "-p",
            f"out_dir:={out}",
            "-p",
            "passes:=2",
        ]
    )
    assert proc.wait(timeout=60) == 0, proc.read_log()
    art = artifacts.load(out)
    assert art.meta["algo"] == "ttd-offline" and art.meta["offline"]["passes"] == 2
    assert art.meta["offline"]["recorded_states_equal"] == art.meta["offline"]["recorded_states_checked"] > 400
    bad = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.offline_learner_node",
            "--ros-args",
            "-p",
            f"bag:=['{tmp_path / 'nope'}']",
            "-p",
            f"out_dir:={tmp_path / 'o2'}",
        ]
    )
    assert bad.wait(timeout=60) == 2
    assert "offline learning failed" in bad.read_log() and "no such bag" in bad.read_log()
    assert not (tmp_path / "o2").exists()
    old = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.learner_node",
            "--ros-args",
            "-p",
            f"bag:=['{SAMPLE_LEARN}']",
            "-p",
            f"out_dir:={tmp_path / 'o3'}",
        ]
    )
    assert old.wait(timeout=60) == 2
    assert "parameter bag: offline learning from bags is the offline_learner node" in old.read_log(), old.read_log()
    assert not (tmp_path / "o3").exists()


def test_recorder_records_a_drivers_topics_with_their_types_qos_and_wall_time(tmp_path, run_node, rclpy_context):
    """`topics:=[...]` (a real driver's per-transducer Range and Bool bumper) and `all_topics`: each topic
    with its publishers' type and QoS; system time (no use_sim_time) gives the real start time; the
    metadata says ros_distro jazzy, and `rlga bag info` shows both."""
    import datetime

    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Range
    from std_msgs.msg import Bool, String

    from rlga_ros import bags
    from rlga_ros.nodes import messages

    bag = tmp_path / "bag"
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.recorder_node",
            "--ros-args",
            "-p",
            f"out:={bag}",
            "-p",
            "topics:=[/nomad/sonar_00, /nomad/bumper]",
            "-p",
            "all_topics:=true",
            "-p",
            "tf:=false",
        ]
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY recorder", WAIT), proc.read_log()
    node = Node("driver", context=rclpy_context)
    t_before = time.time_ns()
    try:
        sonar = node.create_publisher(Range, "/nomad/sonar_00", messages.sensor_qos("sensor_data", "realtime"))
        bumper = node.create_publisher(
            Bool, "/nomad/bumper", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        other = node.create_publisher(String, "/driver/log", 10)
        assert ros_helpers.wait_for_log(proc, "matched the publishers of 2 topics", WAIT), proc.read_log()
        # the recorder's readers matched our writers, and our writers them (each side discovers the other on
        # its own; a best-effort writer sends only to the readers it has matched)
        matched = lambda: all(p.get_subscription_count() >= 1 for p in (sonar, bumper, other))  # noqa: E731
        assert ros_helpers.spin_until(node, matched, WAIT), proc.read_log()
        for k in range(5):
            m = Range()
            m.header.stamp = node.get_clock().now().to_msg()
            m.header.frame_id, m.range, m.max_range = "sonar_00", 1.5, 6.5
            sonar.publish(m)
            bumper.publish(Bool(data=k == 3))
            other.publish(String(data=f"line {k}"))
            ros_helpers.spin_until(node, lambda: False, 0.05)
        from rclpy.duration import Duration  # handshake: the reliable samples acknowledged

        for pub in (bumper, other):
            assert pub.wait_for_all_acked(Duration(seconds=120)), proc.read_log()
    finally:
        node.destroy_node()
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=WAIT) == 0, proc.read_log()
    info = bags.bag_info(bag)
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["/nomad/sonar_00"]["type"] == "sensor_msgs/msg/Range" and topics["/nomad/sonar_00"]["count"] == 5
    assert topics["/nomad/sonar_00"]["qos"][0]["reliability"] == "BEST_EFFORT"
    assert topics["/nomad/bumper"]["type"] == "std_msgs/msg/Bool" and topics["/nomad/bumper"]["count"] == 5
    assert topics["/nomad/bumper"]["qos"][0]["reliability"] == "RELIABLE"
    assert topics["/driver/log"]["type"] == "std_msgs/msg/String" and topics["/driver/log"]["count"] == 5
    assert "/sonar" not in topics and "/tf" not in topics
    assert info["ros_distro"] == "jazzy" and t_before - 60e9 < info["start_ns"] < time.time_ns()
    assert info["custom_data"]["rlga_ros.time_source"] == "system"
    assert datetime.datetime.fromisoformat(info["custom_data"]["rlga_ros.recorded_at"]).year >= 2024
    text = bags.format_info(info)
    assert "ROS distro:        jazzy" in text and "system time" in text
    assert f"({datetime.datetime.fromtimestamp(info['start_ns'] * 1e-9, datetime.timezone.utc).year}-" in text
