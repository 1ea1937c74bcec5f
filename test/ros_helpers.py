"""Helpers for tests that use real rclpy / DDS (no pytest imports here).

Everything stays on this machine: subprocess environments get the loopback-only DDS setup of
:func:`rlga_ros.dds_env.localhost_env` (Fast DDS profile ``config/dds/fastdds_localhost.xml``), clear
``ROS_STATIC_PEERS`` and carry their own ``ROS_DOMAIN_ID`` from the suite's one range of domain ids
(:func:`suite_domains`: ``RLGA_TEST_DOMAINS``, default ``ROS_DOMAIN_ID`` and the 3 ids after it).
Started processes run in their own process group, die with the test process even if it is killed
(:func:`rlga_ros.procs.popen_kwargs`) and are stopped with SIGINT, then SIGKILL after a grace period.
"""

from __future__ import annotations

import itertools
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Mapping, Optional, Sequence

from rlga_ros import dds_env, procs

# Domain ids 1..101: on Linux higher ids can collide with the ephemeral port range.
DOMAIN_MIN, DOMAIN_MAX = 1, 101
_SPAN = DOMAIN_MAX - DOMAIN_MIN + 1
TEST_DOMAINS_ENV = "RLGA_TEST_DOMAINS"
DEFAULT_SPAN = 4
HANG_S = 120.0
"""The bound on a wait for something that must happen (a message, a log line, a process exit): only ends a
test that would otherwise hang, never a speed check; the suite must pass on a loaded machine (CI, two
competing busy loops), where a reply can take seconds. Windows for what must NOT happen may be short."""


def force_localhost_env(env: "os._Environ[str] | dict[str, str]") -> None:
    """Keep DDS on loopback (profile + discovery range), in place (works on ``os.environ`` too)."""
    dds_env.localhost_env(env)


def suite_domains(environ: Mapping[str, str] = os.environ) -> range:
    """The one range of domain ids the suite uses: ``RLGA_TEST_DOMAINS=A..B`` (or ``A``), else the
    session id (``ROS_DOMAIN_ID``, else random) and the 3 after it, inside 1..101."""
    spec = environ.get(TEST_DOMAINS_ENV, "").strip()
    if spec:
        lo, _, hi = spec.partition("..")
        try:
            lo_i, hi_i = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(
                f"{TEST_DOMAINS_ENV}={spec!r}: expected A..B or A (ids in {DOMAIN_MIN}..{DOMAIN_MAX})"
            ) from None
        if not DOMAIN_MIN <= lo_i <= hi_i <= DOMAIN_MAX:
            raise ValueError(f"{TEST_DOMAINS_ENV}={spec!r}: expected {DOMAIN_MIN} <= A <= B <= {DOMAIN_MAX}")
        return range(lo_i, hi_i + 1)
    base = min(session_domain_id(environ), DOMAIN_MAX - DEFAULT_SPAN + 1)
    return range(base, base + DEFAULT_SPAN)


def session_domain_id(environ: Mapping[str, str] = os.environ) -> int:
    """The ROS_DOMAIN_ID already set (by scripts/ros_env.sh or CI), else a random one."""
    value = environ.get("ROS_DOMAIN_ID", "").strip()
    if value:
        return int(value)
    return random.SystemRandom().randint(DOMAIN_MIN, DOMAIN_MAX)


class DomainAllocator:
    """Domain ids for tests, round robin over the suite's range (:func:`suite_domains`) and nothing else.

    Each test stops every process it started (and they die with it), so an id is free again when the
    test ends; rotating still keeps consecutive tests apart. Under pytest-xdist worker k of n takes
    every n-th id of the range (the range needs at least n ids).
    """

    def __init__(self, domains: range, worker: str = "", workers: int = 1) -> None:
        k = int(worker[2:]) if worker.startswith("gw") and worker[2:].isdigit() else 0
        mine = list(domains)[k :: max(1, workers)]
        if not mine:
            raise ValueError(f"{TEST_DOMAINS_ENV}: {len(domains)} domain ids for {workers} xdist workers")
        self.domains = mine
        self._cycle = itertools.cycle(mine)

    def next(self) -> int:
        return next(self._cycle)

    def other(self, domain: int) -> int | None:
        """A domain id of the range other than ``domain`` (None if the range has one id)."""
        return next((d for d in self.domains if d != domain), None)


def subprocess_env(domain_id: int, base: Optional[Mapping[str, str]] = None, **extra: str) -> dict[str, str]:
    """A copy of ``base`` (default ``os.environ``) for a ROS subprocess on ``domain_id``."""
    env = dict(os.environ if base is None else base)
    force_localhost_env(env)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


def stop_process(proc: subprocess.Popen, grace: float = 5.0) -> Optional[int]:
    """SIGINT the process group, SIGKILL it if still alive after ``grace`` s; return the code."""
    if proc.poll() is None:
        _signal_group(proc, signal.SIGINT)
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            _signal_group(proc, signal.SIGKILL)
            proc.wait(timeout=grace)
    else:
        # The leader is gone; make sure nothing it started in its group survives.
        _signal_group(proc, signal.SIGKILL)
    return proc.returncode


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)  # the group we created with start_new_session=True
    except (ProcessLookupError, PermissionError):
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass


def start_process(
    args: Sequence[str], env: Mapping[str, str], log_path: Path, cwd: Optional[str] = None
) -> subprocess.Popen:
    """Popen ``args`` in its own session, stdout+stderr to ``log_path`` (no pipe to fill up); the
    process gets SIGHUP when the test process dies (:func:`rlga_ros.procs.popen_kwargs`).

    The returned Popen has ``log_path`` set and a ``read_log()`` method.
    """
    log_file = open(log_path, "wb")
    try:
        proc = subprocess.Popen(
            list(args),
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=subprocess.STDOUT,
            **procs.popen_kwargs(dict(env)),
        )
    finally:
        log_file.close()
    proc.log_path = log_path  # type: ignore[attr-defined]
    proc.read_log = lambda: Path(log_path).read_text(errors="replace")  # type: ignore[attr-defined]
    return proc


def python_args(code: str, *args: str) -> list[str]:
    """argv to run ``code`` with this interpreter (the venv's python)."""
    return [sys.executable, "-c", code, *args]


def wait_for_log(proc: subprocess.Popen, text: str, timeout: float) -> bool:
    """Wait until ``text`` appears in the process log, or it exits, or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in proc.read_log():  # type: ignore[attr-defined]
            return True
        if proc.poll() is not None:
            return text in proc.read_log()  # type: ignore[attr-defined]
        time.sleep(0.05)
    return False


def node_args(node: str, *ros_args: str) -> list[str]:
    """argv to run an rlga_ros node module with ``--ros-args ros_args``."""
    return [sys.executable, "-m", f"rlga_ros.nodes.{node}_node", "--ros-args", *ros_args]


def spin_until(node, predicate, timeout: float) -> bool:
    """Spin ``node`` (its own context) until ``predicate()`` or ``timeout`` s; return predicate()."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            ex.spin_once(timeout_sec=0.02)
        return bool(predicate())
    finally:
        ex.remove_node(node)


def processes_on_domain(domain_id: int, needle: str = "rlga_ros") -> list[tuple[int, str]]:
    """(pid, command line) of this user's live processes with ``ROS_DOMAIN_ID=domain_id`` in their
    environment and ``needle`` in their command line: what a launcher may have left behind."""
    found = []
    want = f"ROS_DOMAIN_ID={domain_id}".encode()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            env = (d / "environ").read_bytes().split(b"\0")
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = next((ln for ln in (d / "status").read_text().splitlines() if ln.startswith("State:")), "")
        except OSError:  # gone meanwhile, or not ours
            continue
        if want in env and needle in cmd and "zombie" not in state:
            found.append((int(d.name), cmd))
    return found


def descendants(pid: int) -> list[int]:
    """Live (non-zombie) descendants of ``pid`` as far as /proc shows them now."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if stat[0] != "Z":
            children.setdefault(int(stat[1]), []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def wait_until(predicate, timeout: float, every: float = 0.1) -> bool:
    """Poll ``predicate()`` until true or ``timeout`` s (a generous bound: a hang, not a speed check)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(every)
    return bool(predicate())


def inet_sockets(pid: int) -> list[tuple[str, str, int]]:
    """(protocol, local address, port) of every IPv4/IPv6 socket process ``pid`` holds (from
    /proc/PID/fd and /proc/net/{udp,udp6,tcp,tcp6,raw,raw6})."""
    import ipaddress

    inodes = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in list(fd_dir.iterdir()):
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for proto in ("udp", "udp6", "tcp", "tcp6", "raw", "raw6"):
        try:
            lines = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[9] not in inodes:
                continue
            hexaddr, hexport = f[1].split(":")
            raw = bytes.fromhex(hexaddr)
            # /proc/net stores the address as host-order 32-bit words
            raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
            out.append((proto, str(ipaddress.ip_address(raw)), int(hexport, 16)))
    return out


def start_recorded_learn(
    tmp: Path, domain_id: int, params_yaml: str, seed: int = 3, args: Sequence[str] = ()
) -> subprocess.Popen:
    """Start ``rlga launch learn --seed SEED --record`` in ``tmp`` (it keeps running): parameters
    ``tmp/params.yaml`` (``params_yaml``, a whole ``/**: ros__parameters:`` file), artefacts ``tmp/out``,
    bag ``tmp/bag``, log ``tmp/launch.log``; ``args``: more ``rlga launch`` options. The one recorded
    launch of the tests and of scripts/measure_recorder_kill.py."""
    tmp = Path(tmp)
    (tmp / "params.yaml").write_text(params_yaml)
    cli = [sys.executable, "-m", "rlga_ros.cli", "launch", "learn", "--seed", str(seed), *args]
    cli += ["--params-file", str(tmp / "params.yaml"), "--out", str(tmp / "out"), "--record", str(tmp / "bag")]
    return start_process(cli, subprocess_env(domain_id), tmp / "launch.log")


def recorded_learn_run(
    tmp: Path,
    domain_id: int,
    som_file: str,
    budget_minutes: float,
    params: str = "",
    args: Sequence[str] = (),
    timeout: float = 280.0,
) -> subprocess.Popen:
    """:func:`start_recorded_learn` of a short lock-step run (seed 3; the budget ends it), waited for:
    parameters the suite's ``som_file``, ``budget_minutes``, and ``params`` (more lines of
    ``ros__parameters``, indented 4). Returns the ended process (its ``returncode``, ``read_log()``);
    the process group is stopped whatever happens (a ``timeout`` in s, no speed bound: it raises
    ``subprocess.TimeoutExpired``)."""
    params_yaml = (
        f"/**:\n  ros__parameters:\n    som: {som_file}\n{params}"
        f"    convergence:\n      budget_minutes: {budget_minutes}\n"
    )
    proc = start_recorded_learn(tmp, domain_id, params_yaml, args=args)
    try:
        proc.wait(timeout=timeout)
    finally:
        stop_process(proc, grace=20)
    return proc
