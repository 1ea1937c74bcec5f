"""The executor against a realistic driver (rlga_ros/nodes/fake_nomad.py, a real process): it drives on ≥ 95 % of
the ring cycles and fails safe on wall time — sensor dropout, the driver stopped (SIGSTOP), a future-stamped
ring, a driver restart (stamps back), the bumper, an exception in a callback, an inconsistent artefact; the
encoder keeps producing states through clock jumps; offline learning from a bag of the driver.

Timings are recorded in the log, not asserted (the suite must pass on a loaded machine): the tests assert
what arrives and in which order.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import sys
import time
import uuid
from pathlib import Path

import pytest
import ros_helpers

pytest.importorskip("rclpy")

ROOT = Path(__file__).resolve().parent.parent
NOMAD_YAML = str(ROOT / "config" / "nodes" / "executor_nomad.yaml")
WAIT = ros_helpers.HANG_S  # for what must happen: a hang guard, not a speed check


def executor_args(policy_dir, *extra):
    return ros_helpers.node_args(
        "executor",
        "--params-file",
        NOMAD_YAML,
        "-p",
        f"policy_dir:={policy_dir}",
        "-p",
        "report_every_s:=2.0",
        "-r",
        "cmd_vel:=/nomad/cmd_vel",
        *extra,
    )


def driver_stats(proc) -> dict:
    lines = [ln for ln in proc.read_log().splitlines() if ln.startswith("FAKE_NOMAD_STATS ")]
    return json.loads(lines[-1].split(" ", 1)[1]) if lines else {}


class Probe:
    """The test's node: every /nomad/cmd_vel and sonar arrival with its monotonic time; sends faults."""

    def __init__(self, context):
        from geometry_msgs.msg import Twist
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Range
        from std_msgs.msg import String

        from rlga_ros.nodes import fake_nomad

        self.node = Node("probe_" + uuid.uuid4().hex[:6], context=context)
        self.cmds: list[tuple[float, float, float]] = []  # (monotonic, v, w)
        self.sonar: list[float] = []  # monotonic arrival of each reading
        self.node.create_subscription(
            Twist, "/nomad/cmd_vel", lambda m: self.cmds.append((time.monotonic(), m.linear.x, m.angular.z)), 50
        )
        for i in range(16):
            self.node.create_subscription(
                Range, f"/nomad/sonar_{i:02d}", lambda _m: self.sonar.append(time.monotonic()), qos_profile_sensor_data
            )
        self.fault_pub = self.node.create_publisher(String, fake_nomad.FAULT_TOPIC, fake_nomad.FAULT_QOS)
        self.String = String

    def spin(self, predicate, timeout):
        return ros_helpers.spin_until(self.node, predicate, timeout)

    def fault(self, text):
        """Publish once the driver's fault subscription is matched; the topic is transient local, so the
        driver gets the fault even if its side of the match completes later (a fault sent on a volatile topic
        was lost in CI on a loaded machine)."""
        assert self.spin(lambda: self.fault_pub.get_subscription_count() > 0, WAIT), (
            "fake_nomad's fault topic unmatched"
        )
        self.fault_pub.publish(self.String(data=text))

    def fault_until(self, driver, text, done, tries=5):
        """Send fault ``text`` until ``done()``, at most ``tries`` times; each time the driver has logged it
        and the probe has seen 5 rings since (counted, not timed). For a fault one ring carries ("future"):
        a driver stalled mid-ring on a loaded machine (> half a window between two readings) has that ring
        dropped as incomplete, rightly; the executor then has no future-stamped cycle to warn about (the
        window rule still resyncs on it since cf430f2); the next one is. Returns done()."""
        name = text.split()[0]
        for k in range(tries):
            logged = lambda: driver.read_log().count(f"FAKE_NOMAD_FAULT {name} ")  # noqa: E731
            n_logged = logged()
            self.fault(text)
            assert self.spin(lambda: logged() > n_logged, WAIT), driver.read_log()[-2000:]
            n_readings = len(self.sonar)
            self.spin(lambda: done() or len(self.sonar) >= n_readings + 5 * 16, WAIT)
            if done():
                sys.stdout.write(f"\nfault {text!r}: seen after {k + 1} of at most {tries} sends\n")
                return True
        return done()

    def moving_since(self, t0, n=3):
        return sum(1 for t, v, _w in self.cmds if t > t0 and v > 0.0) >= n

    def zero_since(self, t0):
        return next((c for c in self.cmds if c[0] > t0 and c[1] == 0.0 and c[2] == 0.0), None)

    def close(self):
        self.node.destroy_node()


@pytest.fixture
def nomad(rclpy_context, run_node, policy_dir):
    """(driver process, executor process, probe) with the shipped executor_nomad.yaml, robot driving."""
    driver = run_node([sys.executable, "-m", "rlga_ros.nodes.fake_nomad", "--seed", "3"])
    assert ros_helpers.wait_for_log(driver, "FAKE_NOMAD_READY", timeout=WAIT), driver.read_log()
    execu = run_node(executor_args(policy_dir))
    assert ros_helpers.wait_for_log(execu, "RLGA_READY executor", timeout=WAIT), execu.read_log()
    probe = Probe(rclpy_context)
    assert probe.spin(lambda: probe.moving_since(0.0) and len(probe.sonar) > 32, WAIT), (
        execu.read_log(),
        driver.read_log(),
    )
    try:
        yield driver, execu, probe
    finally:
        probe.close()


def test_executor_drives_realistic_driver_on_95_percent_of_rings(nomad):
    """Per-transducer stamps 4 ms apart, ± jitter, swapped neighbours, 0.5 % dropped readings: with
    executor_nomad.yaml the executor commands non-zero on ≥ 95 % of the rings, and the robot moves."""
    driver, execu, probe = nomad
    stats_lines = lambda: driver.read_log().count("FAKE_NOMAD_STATS ")  # noqa: E731
    n_stats = stats_lines()
    assert probe.spin(lambda: stats_lines() > n_stats, WAIT), driver.read_log()  # a fresh one, after the start-up
    s0 = driver_stats(driver)
    n0 = len(probe.cmds)
    # ~65 rings (20 s of the driver's steady clock), counted by the driver, not timed by the test
    assert probe.spin(lambda: driver_stats(driver)["rings"] - s0["rings"] >= 65, WAIT), driver.read_log()[-2000:]
    s1 = driver_stats(driver)
    rings = s1["rings"] - s0["rings"]
    driven = s1["rings_driven"] - s0["rings_driven"]
    cmds = probe.cmds[n0:]
    sys.stdout.write(
        f"\nfake Nomad: {rings} rings, {driven} driven ({driven / max(rings, 1):.1%}), "
        f"{sum(1 for c in cmds if c[1] == 0.0)} zero Twists seen; driver {s1}\n"
    )
    assert rings >= 65, (s0, s1)
    assert driven >= 0.95 * rings, (rings, driven, execu.read_log()[-3000:])
    assert s1["distance_m"] > s0["distance_m"] + 0.5  # the robot moves under the commands
    assert s1["readings_dropped"] > s0["readings_dropped"] or s1["rings_complete"] < s1["rings"]


def _zero_then_resume(probe, execu, t0, what, record):
    """A zero Twist after t0, then moving again; returns (zero time, first drive time after it)."""
    assert probe.spin(lambda: probe.zero_since(t0) is not None, WAIT), (what, execu.read_log()[-3000:])
    tz = probe.zero_since(t0)[0]
    assert probe.spin(lambda: probe.moving_since(tz), WAIT), (what, execu.read_log()[-3000:])
    record.append((what, tz))
    return tz


def test_faults_dropout_future_restart_bumper(nomad):
    driver, execu, probe = nomad
    record = []
    # sensor dropout for 2 s (odometry and bumper go on): zero Twist, no drive command while blind, resume
    t0 = time.monotonic()
    probe.fault("dropout 2.0")
    assert ros_helpers.wait_for_log(driver, "FAKE_NOMAD_FAULT dropout", timeout=WAIT)
    tz = _zero_then_resume(probe, execu, t0, "dropout", record)
    last_ring = max(t for t in probe.sonar if t < tz)
    drives_blind = [c for c in probe.cmds if tz < c[0] and c[1] > 0 and not any(tz < t < c[0] for t in probe.sonar)]
    assert not drives_blind, drives_blind
    sys.stdout.write(
        f"\ndropout: zero Twist {1e3 * (tz - last_ring):.0f} ms (wall) after the last sonar reading seen by the probe\n"
    )

    # one ring stamped 1000 s ahead: warned, and the executor keeps driving (no silent stop)
    ahead = lambda: "ahead of the node clock" in execu.read_log()  # noqa: E731
    assert probe.fault_until(driver, "future 1000", ahead), (execu.read_log()[-3000:], driver.read_log()[-2000:])
    t1 = time.monotonic()
    assert probe.spin(lambda: probe.moving_since(t1, 5), WAIT), execu.read_log()[-3000:]
    assert "jumped back" in execu.read_log()  # the assembler resynchronised after it

    # driver restart: stamps start again from 0 (far behind the executor's clock): warned, still driving
    probe.fault("restart")
    assert ros_helpers.wait_for_log(driver, "FAKE_NOMAD_FAULT restart", timeout=WAIT)
    assert probe.spin(lambda: ros_helpers.wait_for_log(execu, "behind the node clock", 0.1), WAIT), execu.read_log()
    t1 = time.monotonic()
    assert probe.spin(lambda: probe.moving_since(t1, 5), WAIT), execu.read_log()[-3000:]

    # bumper for 1 s: zero Twist at once, then driving again
    t0 = time.monotonic()
    probe.fault("bumper 1.0")
    _zero_then_resume(probe, execu, t0, "bumper", record)
    log = execu.read_log()
    assert "holding (zero Twist): bumper pressed" in log and "resuming" in log
    assert re.search(r"watchdog: zero Twist \d+ ms \(wall\) after the last complete cycle", log), log
    sys.stdout.write("".join(f"{ln}\n" for ln in log.splitlines() if "watchdog: zero Twist" in ln))


def test_driver_stopped_sigstop_zero_twist_on_wall_time(nomad):
    """SIGSTOP of the driver for 2 s: nothing arrives any more, the executor's steady-clock watchdog sends
    a zero Twist (sim time and stamps are irrelevant), and it drives again after SIGCONT."""
    driver, execu, probe = nomad
    t = time.monotonic()
    assert probe.spin(lambda: probe.moving_since(t, 2), WAIT)
    t_stop = time.monotonic()
    os.kill(driver.pid, signal.SIGSTOP)
    try:
        assert probe.spin(lambda: probe.zero_since(t_stop) is not None, WAIT), execu.read_log()[-3000:]
        probe.spin(lambda: False, max(0.0, t_stop + 2.0 - time.monotonic()))
    finally:
        os.kill(driver.pid, signal.SIGCONT)
    tz = probe.zero_since(t_stop)[0]
    last = max(t for t in probe.sonar if t < tz)
    while_stopped = [c for c in probe.cmds if tz <= c[0] <= t_stop + 2.0]
    assert all(c[1] == 0.0 and c[2] == 0.0 for c in while_stopped), while_stopped
    assert probe.spin(lambda: probe.moving_since(t_stop + 2.0), WAIT), execu.read_log()[-3000:]
    trip = re.findall(r"watchdog: zero Twist (\d+) ms \(wall\)", execu.read_log())
    sys.stdout.write(
        f"\nSIGSTOP: zero Twist {1e3 * (tz - last):.0f} ms (wall) after the last sonar reading at the "
        f"probe; executor: {trip[-1] if trip else '?'} ms after its last complete cycle; "
        f"{len(while_stopped)} zero Twists while stopped\n"
    )
    assert trip


def test_exception_in_callback_zero_twist_and_exit_1(rclpy_context, run_node, policy_dir):
    """An exception inside a callback (here: in the 21st command after the first complete cycle, counted
    while the probe's cmd_vel reader is matched) publishes a zero Twist and ends the executor with exit
    code 1 (not a robot left driving by a dead node)."""
    driver = run_node([sys.executable, "-m", "rlga_ros.nodes.fake_nomad", "--drop", "0"])
    assert ros_helpers.wait_for_log(driver, "FAKE_NOMAD_READY", timeout=WAIT), driver.read_log()
    # 20 drive commands sent to a matched reader (the probe) before the fault: not 20 commands of which slow
    # discovery (of the probe, of the driver's rings) may have left the probe none, or only zero Twists
    code = (
        "import sys; from rlga_ros.nodes import executor_node as e\n"
        "orig, heard = e.ExecutorNode.command, [0]\n"
        "def boom(self, *a):\n"
        "    heard[0] += self.latest is not None and self.cmd_pub.get_subscription_count() > 0\n"
        '    if heard[0] > 20: raise RuntimeError("injected fault")\n'
        "    return orig(self, *a)\n"
        "e.ExecutorNode.command = boom\n"
        "sys.exit(e.main(sys.argv))\n"
    )
    probe = Probe(rclpy_context)
    execu = run_node(ros_helpers.python_args(code, *executor_args(policy_dir)[3:]))
    try:
        assert probe.spin(lambda: execu.poll() is not None, WAIT), execu.read_log()
        assert execu.returncode == 1, execu.read_log()
        log = execu.read_log()
        assert re.search(r"RuntimeError in on_\w+: injected fault; zero Twist, exiting", log), log
        # the last messages may still be in flight when the process has gone: wait for the zero after a drive
        # command (reliable, in order), then a "nothing more" window (too short only lets a late drive slip by)
        zero_after_drive = lambda: any(c[1] > 0 for c in probe.cmds) and probe.cmds[-1][1:] == (0.0, 0.0)  # noqa: E731
        assert probe.spin(zero_after_drive, WAIT), probe.cmds[-3:]
        probe.spin(lambda: False, 0.5)
        assert zero_after_drive(), probe.cmds[-3:]
    finally:
        probe.close()


def _rewrite(src: Path, dst: Path, **changes):
    import numpy as np

    shutil.copytree(src, dst)
    if "angular_speeds" in changes:
        meta = json.loads((dst / "meta.json").read_text())
        meta["actions"]["angular_speeds"] = changes["angular_speeds"]
        (dst / "meta.json").write_text(json.dumps(meta))
    if "policy" in changes:
        with np.load(dst / "policy.npz") as z:
            arrays = dict(z)
        arrays["policy"] = changes["policy"](arrays["policy"])
        np.savez(dst / "policy.npz", **arrays)
    return dst


@pytest.mark.parametrize(
    "change, message",
    [
        # the case: an action table shorter than the policy's actions (passed start-up, then died)
        # (the executor's own check, or the artefact loader's since the hostile-input work)
        (
            {"angular_speeds": [-0.3, 0.0, 0.3]},
            r"inconsistent artefact: .*the Q-table has shape \(220, 5\), expected "
            r"\(220 states, 3 actions|meta\.json: actions\.angular_speeds must be 5",
        ),
        # the loader itself refuses these (policy vs Q-table); still a clean error before any command
        ({"policy": lambda p: p[:-10]}, r"policy\.npz: policy must hold 220 actions|the policy has 210 states"),
        ({"policy": lambda p: p * 0 + 7}, r"policy\.npz: policy must hold 220 actions in 0\.\.4|policy uses action 7"),
    ],
)
def test_inconsistent_artefact_refused_before_the_first_command(tmp_path, run_node, policy_dir, change, message):
    bad = _rewrite(Path(policy_dir), tmp_path / "bad", **change)
    proc = run_node(executor_args(bad))
    proc.wait(timeout=60)
    log = proc.read_log()
    assert proc.returncode == 2 and "executor: error: parameter policy_dir: " in log and re.search(message, log), log
    assert "Traceback" not in log, log


def test_learn_offline_from_a_bag_of_the_realistic_driver(nomad, tmp_path, capsys):
    """A bag of the driver's own topics (per-transducer /nomad/sonar_XX with their own stamps, a
    std_msgs/Bool bumper, /nomad/odom, /nomad/cmd_vel; recorded here over DDS with rosbags) →
    `rlga learn-offline --topic-prefix /nomad --cycle-assembly window` → an artefact `rlga evaluate` runs."""
    from rclpy.qos import qos_profile_sensor_data

    from rlga_ros import bags
    from rlga_ros.cli import main as cli
    from rlga_ros.core import artifacts

    driver, execu, probe = nomad
    path = tmp_path / "nomad_bag"
    writer = bags.open_writer(path)
    ts = bags.typestore()
    topics = [(f"/nomad/sonar_{i:02d}", bags.RANGE) for i in range(16)] + [
        ("/nomad/bumper", "std_msgs/msg/Bool"),
        ("/nomad/odom", bags.ODOM),
        ("/nomad/cmd_vel", bags.TWIST),
    ]
    last, counts = [0], {}

    def rec(conn):
        def cb(data):
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            last[0] = max(last[0] + 1, time.time_ns())
            writer.write(conn, last[0], bytes(data))

        return cb

    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range
    from std_msgs.msg import Bool

    types = {bags.RANGE: Range, "std_msgs/msg/Bool": Bool, bags.ODOM: Odometry, bags.TWIST: Twist}
    for topic, msgtype in topics:
        conn = writer.add_connection(topic, msgtype, typestore=ts, serialization_format="cdr")
        probe.node.create_subscription(
            types[msgtype], topic, rec(conn), 10 if topic.endswith("cmd_vel") else qos_profile_sensor_data, raw=True
        )
    # ~65 rings on every sonar topic and the rest seen (counted, not timed: the readers match when they match)
    assert probe.spin(
        lambda: (
            min(counts.get(t, 0) for t, _m in topics) >= 1
            and min(counts.get(f"/nomad/sonar_{i:02d}", 0) for i in range(16)) >= 65
        ),
        WAIT,
    ), counts
    writer.close()
    out = tmp_path / "offline"
    assert cli(["learn-offline", "--bag", str(path), "--out", str(out)]) == 2  # other topic names
    assert "use --remap OLD:=NEW or --topic-prefix" in capsys.readouterr().err
    assert cli(["learn-offline", "--bag", str(path), "--topic-prefix", "/nomad", "--out", str(out)]) == 2

    assert "--cycle-assembly window" in capsys.readouterr().err
    assert (
        cli(
            [
                "learn-offline",
                "--bag",
                str(path),
                "--topic-prefix",
                "/nomad",
                "--cycle-assembly",
                "window",
                "--missing",
                "last",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    sys.stdout.write(text)
    art = artifacts.load(out)
    info = art.meta["offline"]["bags"][0]
    assert info["cycles"] >= 40 and art.meta["result"]["learning_steps"] >= 30, info
    assert cli(["evaluate", str(out), "--steps", "30"]) in (0, 1)


def test_encoder_keeps_producing_states_through_future_stamps_and_restart(rclpy_context, run_node):
    """The encoder on the realistic driver (window rule): one state per ring, also after a future-stamped
    ring and after a driver restart (stamps back), with the resync warned about."""
    from sensor_msgs.msg import JointState

    from rlga_ros.core import contract
    from rlga_ros.nodes import messages

    driver = run_node([sys.executable, "-m", "rlga_ros.nodes.fake_nomad", "--seed", "5"])
    enc = run_node(
        ros_helpers.node_args(
            "encoder",
            "-p",
            "sonar_layout:=per_topic",
            "-p",
            "sonar_topic:=/nomad/sonar",
            "-p",
            "sensor_qos:=sensor_data",
            "-p",
            "cycle.assembly:=window",
            "-p",
            "cycle.missing:=last",
            "-p",
            "report_every_s:=1.0",
        )
    )
    assert ros_helpers.wait_for_log(driver, "FAKE_NOMAD_READY", timeout=WAIT), driver.read_log()
    assert ros_helpers.wait_for_log(enc, "RLGA_READY encoder", timeout=WAIT), enc.read_log()
    probe = Probe(rclpy_context)
    states = []
    probe.node.create_subscription(
        JointState,
        "state",
        lambda m: states.append((time.monotonic(), contract.state_of(m))),
        messages.command_qos("realtime"),
    )
    since = lambda t0, n: probe.spin(lambda: sum(1 for t, _s in states if t > t0) >= n, WAIT)  # noqa: E731
    try:
        assert since(0.0, 5), enc.read_log()
        for fault in ("future 1000", "restart"):
            # the encoder resynchronised after the fault's ring (fault_until: a ring that a stalled driver
            # let fall apart is dropped as incomplete, and has no resync to see)
            n_jumps = enc.read_log().count("jumped back")
            assert probe.fault_until(driver, fault, lambda: enc.read_log().count("jumped back") > n_jumps), (
                fault,
                enc.read_log()[-2000:],
            )
            t0 = time.monotonic()
            assert since(t0, 5), (fault, enc.read_log()[-2000:])
        assert all(s is not None for _t, s in states)
    finally:
        probe.close()
    log = enc.read_log()
    assert log.count("jumped back") >= 2, log  # after the future ring, and at the restart
    assert re.search(r"\d+ cycles encoded", log), log


def test_sim_stopped_sigstop_zero_twist(rclpy_context, run_node, policy_dir):
    """The issue's case: the real-time sim graph on sim time (`rlga launch execute`); SIGSTOP of the sim for
    2 s. /clock stops, yet the executor's steady-clock watchdog sends a zero Twist; it drives on after SIGCONT."""
    from geometry_msgs.msg import Twist
    from rclpy.node import Node

    sim = run_node(ros_helpers.node_args("sim", "-p", "mode:=realtime", "-p", "map:=test", "-p", "use_sim_time:=true"))
    execu = run_node(
        ros_helpers.node_args(
            "executor", "-p", f"policy_dir:={policy_dir}", "-p", "mode:=realtime", "-p", "use_sim_time:=true"
        )
    )
    for p, name in ((sim, "sim"), (execu, "executor")):
        assert ros_helpers.wait_for_log(p, f"RLGA_READY {name}", timeout=WAIT), p.read_log()
    node = Node("probe_" + uuid.uuid4().hex[:6], context=rclpy_context)
    cmds = []
    node.create_subscription(Twist, "cmd_vel", lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)), 50)
    moving = lambda t0: sum(1 for t, v, _w in cmds if t > t0 and v > 0) >= 3  # noqa: E731
    try:
        assert ros_helpers.spin_until(node, lambda: moving(0.0), WAIT), execu.read_log()
        t_stop = time.monotonic()
        os.kill(sim.pid, signal.SIGSTOP)
        try:
            assert ros_helpers.spin_until(node, lambda: any(t > t_stop and v == w == 0.0 for t, v, w in cmds), WAIT), (
                execu.read_log()[-3000:]
            )
            ros_helpers.spin_until(node, lambda: False, max(0.0, t_stop + 2.0 - time.monotonic()))
        finally:
            os.kill(sim.pid, signal.SIGCONT)
        stopped = [c for c in cmds if t_stop < c[0] <= t_stop + 2.0]
        first_zero = next(i for i, c in enumerate(stopped) if c[1] == c[2] == 0.0)
        assert all(c[1] == c[2] == 0.0 for c in stopped[first_zero:]), stopped
        assert ros_helpers.spin_until(node, lambda: moving(t_stop + 2.0), WAIT), execu.read_log()[-3000:]
    finally:
        node.destroy_node()
    trip = re.findall(r"watchdog: zero Twist (\d+) ms \(wall\)", execu.read_log())
    sys.stdout.write(
        f"\nsim SIGSTOP: executor zero Twist {trip[-1] if trip else '?'} ms (wall) after its last cycle; "
        f"{len(stopped) - first_zero} zero Twists while stopped\n"
    )
    assert trip


def test_sim_restart_stamps_back_executor_drives_on(rclpy_context, run_node, policy_dir):
    """The issue's case: the real-time sim restarted (its stamps and /clock start again from 0): the
    executor warns, resynchronises and drives on; a zero Twist covers the gap."""
    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from rlga_ros.nodes.messages import command_qos

    sim_args = ros_helpers.node_args("sim", "-p", "mode:=realtime", "-p", "map:=test", "-p", "use_sim_time:=true")
    sim = run_node(sim_args)
    execu = run_node(
        ros_helpers.node_args(
            "executor", "-p", f"policy_dir:={policy_dir}", "-p", "mode:=realtime", "-p", "use_sim_time:=true"
        )
    )
    for p, name in ((sim, "sim"), (execu, "executor")):
        assert ros_helpers.wait_for_log(p, f"RLGA_READY {name}", timeout=WAIT), p.read_log()
    node = Node("probe_" + uuid.uuid4().hex[:6], context=rclpy_context)
    cmds, clock = [], [0]
    node.create_subscription(Twist, "cmd_vel", lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)), 50)
    node.create_subscription(Clock, "/clock", lambda m: clock.__setitem__(0, m.clock.sec), command_qos("realtime"))
    moving = lambda t0: sum(1 for t, v, _w in cmds if t > t0 and v > 0) >= 3  # noqa: E731
    try:
        assert ros_helpers.spin_until(node, lambda: moving(0.0), WAIT), execu.read_log()
        # stamps well past what the new sim reaches before the executor discovers it (a jump back of
        # less than two cycles looks like late messages and needs no resync): 6 s of sim time, not of wall
        assert ros_helpers.spin_until(node, lambda: clock[0] >= 6, WAIT), clock
        t0 = time.monotonic()
        assert ros_helpers.stop_process(sim) is not None
        sim2 = run_node(sim_args)
        assert ros_helpers.wait_for_log(sim2, "RLGA_READY sim", timeout=WAIT), sim2.read_log()
        assert ros_helpers.spin_until(node, lambda: moving(time.monotonic() - 0.01) or moving(t0 + 0.5), WAIT), (
            execu.read_log()[-3000:]
        )
        t1 = time.monotonic()
        assert ros_helpers.spin_until(node, lambda: moving(t1), WAIT), execu.read_log()[-3000:]
        assert any(t > t0 and v == w == 0.0 for t, v, w in cmds)  # the gap was covered by a zero Twist
    finally:
        node.destroy_node()
    log = execu.read_log()
    assert "jumped back" in log and "resynchronising" in log, log
