"""DDS on loopback only: every socket a running node (and this test process) holds is bound to 127.0.0.1.

Read from the socket table (/proc/PID/fd + /proc/net/{udp,udp6,tcp,tcp6,raw,raw6}); the Fast DDS
profile config/dds/fastdds_localhost.xml is what makes it so (docs/TOPICS.md, "DDS on loopback only").
"""

from __future__ import annotations

import ipaddress
import os
import uuid

import pytest
import ros_helpers

from rlga_ros import dds_env

pytest.importorskip("rclpy")


def _not_loopback(socks):
    return [s for s in socks if not ipaddress.ip_address(s[1]).is_loopback]


def test_profile_is_ours_and_loopback_only():
    assert dds_env.profile_is_loopback(dds_env.profile_path())
    env = dds_env.localhost_env({})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(dds_env.profile_path())
    # fail-safe: another RMW, or a profile that does not restrict UDP, falls back to the LOCALHOST range
    assert (
        dds_env.localhost_env({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})["ROS_AUTOMATIC_DISCOVERY_RANGE"]
        == "LOCALHOST"
    )


def test_profile_check_refuses_an_open_profile(tmp_path):
    text = dds_env.profile_path().read_text()
    opened = tmp_path / "open.xml"
    opened.write_text(
        text.replace(
            "<address>127.0.0.1</address>\n        </interfaceWhiteList>",
            "<address>127.0.0.1</address><address>192.168.1.2</address>\n        </interfaceWhiteList>",
        )
    )
    assert opened.read_text() != text
    assert not dds_env.profile_is_loopback(opened)
    builtin = tmp_path / "builtin.xml"
    builtin.write_text(text.replace("<useBuiltinTransports>false", "<useBuiltinTransports>true"))
    assert not dds_env.profile_is_loopback(builtin)
    assert not dds_env.profile_is_loopback(tmp_path / "missing.xml")


def test_ros_env_sh_uses_the_same_profile_check(tmp_path):
    """scripts/ros_env.sh (sourced by .ci/run after it exports LOCALHOST) switches to SYSTEM_DEFAULT only
    with a profile dds_env accepts: an extra whitelisted LAN address keeps LOCALHOST and no profile."""
    import shutil
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = dds_env.profile_path().read_text()

    def source(profile_text):
        (tmp_path / "scripts").mkdir(exist_ok=True)
        (tmp_path / "rlga_ros").mkdir(exist_ok=True)
        (tmp_path / "config" / "dds").mkdir(parents=True, exist_ok=True)
        shutil.copy(root / "scripts" / "ros_env.sh", tmp_path / "scripts")
        shutil.copy(root / "rlga_ros" / "dds_env.py", tmp_path / "rlga_ros")
        (tmp_path / "config" / "dds" / "fastdds_localhost.xml").write_text(profile_text)
        env = {k: v for k, v in os.environ.items() if k != "RMW_IMPLEMENTATION"}
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        out = subprocess.run(
            [
                "bash",
                "-c",
                f'. {tmp_path}/scripts/ros_env.sh; echo "$ROS_AUTOMATIC_DISCOVERY_RANGE '
                '${FASTRTPS_DEFAULT_PROFILES_FILE:-none}"',
            ],
            env=env,
            capture_output=True,
            text=True,
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    assert source(text) == ["SYSTEM_DEFAULT", str(tmp_path / "config" / "dds" / "fastdds_localhost.xml")]
    opened = text.replace(
        "<address>127.0.0.1</address>\n        </interfaceWhiteList>",
        "<address>127.0.0.1</address><address>192.168.1.2</address>\n        </interfaceWhiteList>",
    )
    assert opened != text
    assert source(opened) == ["LOCALHOST", "none"]


def test_running_node_binds_loopback_only(run_node, ros_env, rclpy_context):
    """A sim node in real time (publishing, discovered by this process) and this process's own participant."""
    from rclpy.node import Node

    proc = run_node(ros_helpers.node_args("sim", "-p", "mode:=realtime"), env=ros_env)
    assert ros_helpers.wait_for_log(proc, "RLGA_READY", timeout=60), proc.read_log()
    node = Node("loopback_probe_" + uuid.uuid4().hex[:8], context=rclpy_context)
    try:
        # discovery done both ways: the sim's publishers are seen here
        assert ros_helpers.wait_until(lambda: node.count_publishers("/sonar") >= 1, timeout=60), proc.read_log()
        socks = ros_helpers.inet_sockets(proc.pid)
        assert socks, "the node holds no socket: is this the node process?"
        assert _not_loopback(socks) == [], socks
        mine = ros_helpers.inet_sockets(os.getpid())
        assert mine and _not_loopback(mine) == [], mine
    finally:
        node.destroy_node()
    assert proc.poll() is None, proc.read_log()
