"""Shared pytest setup: localhost-only DDS, per-test ROS domains, rclpy contexts, subprocesses.

The environment is fixed at import time, before any test module can import rclpy: DDS on loopback
only (``rlga_ros.dds_env``: the Fast DDS profile config/dds/fastdds_localhost.xml, forced) and a
session ``ROS_DOMAIN_ID``, the first id of the suite's one range (``RLGA_TEST_DOMAINS=A..B``, default
``ROS_DOMAIN_ID`` .. ``ROS_DOMAIN_ID + 3``; docs/TOPICS.md). Tests use no other domain ids.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_helpers  # noqa: E402  (needs the path above)

import rlga_ros  # noqa: E402,F401  first, so its single-threaded BLAS setting precedes numpy (as in the nodes)

ros_helpers.force_localhost_env(os.environ)
TEST_DOMAINS = ros_helpers.suite_domains()
_domains = ros_helpers.DomainAllocator(
    TEST_DOMAINS, os.environ.get("PYTEST_XDIST_WORKER", ""), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
)
SESSION_DOMAIN_ID = _domains.domains[0]
os.environ["ROS_DOMAIN_ID"] = str(SESSION_DOMAIN_ID)

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def domain_allocator() -> ros_helpers.DomainAllocator:
    """The allocator behind ``ros_domain_id``, for module-scoped fixtures that start ROS processes."""
    return _domains


@pytest.fixture
def ros_domain_id() -> int:
    """A ROS domain id of this test's own (shared by ``ros_env`` and ``rclpy_context``)."""
    return _domains.next()


@pytest.fixture
def ros_env(ros_domain_id: int) -> dict:
    """Environment dict for ROS subprocesses of this test: localhost-only, own domain id."""
    return ros_helpers.subprocess_env(ros_domain_id)


@pytest.fixture
def rclpy_context(ros_domain_id: int):
    """An initialised ``rclpy.context.Context`` on this test's domain, shut down afterwards.

    Create nodes with ``Node(name, context=rclpy_context)`` (pattern of ros2/rclpy
    test/test_wait_for_message.py); no global rclpy state leaks between tests.
    """
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def run_node(tmp_path, ros_env):
    """Factory: ``run_node(args, env=None, grace=5.0, cwd=None) -> Popen``.

    ``env`` defaults to this test's ``ros_env``. Output goes to a log file
    (``proc.read_log()``). Every process started is stopped at teardown (SIGINT, then
    SIGKILL after ``grace`` s) and its log is printed if the test failed.
    """
    started = []

    def start(args, env=None, grace=5.0, cwd=None):
        log = tmp_path / f"proc{len(started)}.log"
        proc = ros_helpers.start_process(args, ros_env if env is None else env, log, cwd=cwd)
        started.append((proc, grace))
        return proc

    yield start
    for proc, grace in reversed(started):
        ros_helpers.stop_process(proc, grace=grace)
        sys.stdout.write(f"\n--- log of {proc.args!r} (exit {proc.returncode}) ---\n{proc.read_log()[-4000:]}\n")


@pytest.fixture(scope="session")
def som_file(tmp_path_factory) -> str:
    """A state encoder: the shipped config/som/wall_following.npz, else a small one trained here (~1 s)."""
    from rlga_ros.core.learning import resolve_som

    shipped = resolve_som("wall_following")
    if shipped.exists():
        return str(shipped)
    from rlga_ros.core.maps import load_map
    from rlga_ros.core.som import EncoderConfig, train_encoder
    from rlga_ros.core.sonar_dataset import wander_readings

    path = tmp_path_factory.mktemp("som") / "wall_following.npz"
    train_encoder(wander_readings(load_map("training"), 4000, 0), EncoderConfig(n_states=220, seed=0)).save(path)
    return str(path)


@pytest.fixture(scope="session")
def policy_dir(tmp_path_factory, som_file) -> str:
    """An artefact directory from a short headless learning run (for the executor)."""
    from rlga_ros.core.config import load_learning_config
    from rlga_ros.core.learning import build_run

    run = build_run(load_learning_config([], {"som": som_file, "convergence.budget_minutes": 0.5}), 3)
    run.run()
    out = tmp_path_factory.mktemp("policy") / "run"
    run.save(out)
    return str(out)
