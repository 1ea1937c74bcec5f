"""Helpers for tests that use real rclpy / DDS (no pytest imports here).

Everything stays on this machine: subprocess environments force
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, clear ``ROS_STATIC_PEERS`` and carry their own
``ROS_DOMAIN_ID``. Started processes run in their own process group and are stopped with SIGINT,
then SIGKILL after a grace period.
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

# Domain ids 1..101: on Linux higher ids can collide with the ephemeral port range.
DOMAIN_MIN, DOMAIN_MAX = 1, 101
_SPAN = DOMAIN_MAX - DOMAIN_MIN + 1


def force_localhost_env(env: 'os._Environ[str] | dict[str, str]') -> None:
    """Keep DDS discovery on localhost, in place (works on ``os.environ`` too)."""
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_STATIC_PEERS'] = ''
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; the range replaces it


def session_domain_id(environ: Mapping[str, str] = os.environ) -> int:
    """The ROS_DOMAIN_ID already set (by scripts/ros_env.sh or CI), else a random one."""
    value = environ.get('ROS_DOMAIN_ID', '').strip()
    if value:
        return int(value)
    return random.SystemRandom().randint(DOMAIN_MIN, DOMAIN_MAX)


class DomainAllocator:
    """Fresh domain ids for tests: a counter walking away from the session's id.

    Under pytest-xdist each worker (gw0, gw1, ...) starts at a different offset so that
    parallel tests do not share a domain.
    """

    def __init__(self, base: int, worker: str = '') -> None:
        self.base = base
        offset = int(worker[2:]) * 16 if worker.startswith('gw') and worker[2:].isdigit() else 0
        self._counter = itertools.count(1 + offset)

    def next(self) -> int:
        while True:
            step = next(self._counter)
            domain = DOMAIN_MIN + (self.base - DOMAIN_MIN + step) % _SPAN
            if domain != self.base:
                return domain


def subprocess_env(domain_id: int, base: Optional[Mapping[str, str]] = None,
                   **extra: str) -> dict[str, str]:
    """A copy of ``base`` (default ``os.environ``) for a ROS subprocess on ``domain_id``."""
    env = dict(os.environ if base is None else base)
    force_localhost_env(env)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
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


def start_process(args: Sequence[str], env: Mapping[str, str], log_path: Path,
                  cwd: Optional[str] = None) -> subprocess.Popen:
    """Popen ``args`` in its own session, stdout+stderr to ``log_path`` (no pipe to fill up).

    The returned Popen has ``log_path`` set and a ``read_log()`` method.
    """
    log_file = open(log_path, 'wb')
    try:
        proc = subprocess.Popen(list(args), env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                                stdout=log_file, stderr=subprocess.STDOUT,
                                start_new_session=True)
    finally:
        log_file.close()
    proc.log_path = log_path  # type: ignore[attr-defined]
    proc.read_log = lambda: Path(log_path).read_text(errors='replace')  # type: ignore[attr-defined]
    return proc


def python_args(code: str, *args: str) -> list[str]:
    """argv to run ``code`` with this interpreter (the venv's python)."""
    return [sys.executable, '-c', code, *args]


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
    return [sys.executable, '-m', f'rlga_ros.nodes.{node}_node', '--ros-args', *ros_args]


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


def processes_on_domain(domain_id: int, needle: str = 'rlga_ros') -> list[tuple[int, str]]:
    """(pid, command line) of this user's live processes with ``ROS_DOMAIN_ID=domain_id`` in their
    environment and ``needle`` in their command line: what a launcher may have left behind."""
    found = []
    want = f'ROS_DOMAIN_ID={domain_id}'.encode()
    for d in Path('/proc').iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            env = (d / 'environ').read_bytes().split(b'\0')
            cmd = (d / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
            state = next((ln for ln in (d / 'status').read_text().splitlines() if ln.startswith('State:')), '')
        except OSError:          # gone meanwhile, or not ours
            continue
        if want in env and needle in cmd and 'zombie' not in state:
            found.append((int(d.name), cmd))
    return found
