"""DDS on this machine only: the environment every ROS process of rlga_ros gets (ROS-free).

``config/dds/fastdds_localhost.xml`` binds Fast DDS to shared memory and UDPv4 on 127.0.0.1 only
(no multicast, initial peer 127.0.0.1). It is loaded through ``FASTRTPS_DEFAULT_PROFILES_FILE``
(Fast DDS 2.x) / ``FASTDDS_DEFAULT_PROFILES_FILE`` (3.x) with ``ROS_AUTOMATIC_DISCOVERY_RANGE=
SYSTEM_DEFAULT`` ("the middleware's configuration decides"): with ``LOCALHOST`` rmw_fastrtps adds a
``0.0.0.0:0`` metatraffic locator to the profile's, i.e. listening sockets on 0.0.0.0 and on the LAN
address. Fail-safe: when the profile is missing, does not restrict UDP to 127.0.0.1, or another RMW is
selected, the range is ``LOCALHOST`` (discovery still on this machine, sockets as rmw opens them).
Used by :mod:`rlga_ros.launcher`, the test fixtures; ``scripts/ros_env.sh`` is its shell twin.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import MutableMapping

PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
FASTRTPS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")


def profile_path() -> Path:
    from .core.paths import config_dir

    return config_dir() / "dds" / "fastdds_localhost.xml"


def profile_is_loopback(path: Path) -> bool:
    """The profile exists, replaces the builtin transports, and every UDP transport is whitelisted to
    127.0.0.1 only (a check of our own file, so that an edit cannot silently open the LAN)."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return False
    tag = lambda e: e.tag.rsplit("}", 1)[-1]  # noqa: E731
    builtin = [e for e in root.iter() if tag(e) == "useBuiltinTransports"]
    if not builtin or any((e.text or "").strip().lower() != "false" for e in builtin):
        return False
    for d in (e for e in root.iter() if tag(e) == "transport_descriptor"):
        kind = next(((c.text or "").strip() for c in d if tag(c) == "type"), "")
        if kind == "SHM":
            continue
        if kind != "UDPv4":
            return False
        wl = [(a.text or "").strip() for c in d if tag(c) == "interfaceWhiteList" for a in c]
        if wl != ["127.0.0.1"]:
            return False
    return True


def localhost_env(env: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Set the loopback-only DDS variables in ``env`` (default ``os.environ``), in place; returns it."""
    env = os.environ if env is None else env
    env["ROS_STATIC_PEERS"] = ""  # static peers would reach beyond localhost
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; the range replaces it
    prof = profile_path()
    if env.get("RMW_IMPLEMENTATION", "") in FASTRTPS_RMWS and profile_is_loopback(prof):
        for k in PROFILE_VARS:
            env[k] = str(prof)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    else:
        for k in PROFILE_VARS:
            env.pop(k, None)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def is_local(env: MutableMapping[str, str]) -> bool:
    """True if ``env`` keeps DDS on this machine as :func:`localhost_env` does."""
    rng = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    if rng == "LOCALHOST":
        return True
    return rng == "SYSTEM_DEFAULT" and all(env.get(k) == str(profile_path()) for k in PROFILE_VARS[:1])
