"""The package builds with ``colcon build`` as on a ROS 2 Jazzy install, and what ``ros2 run rlga_ros <exe>``
starts works from that install tree alone: executables in ``lib/rlga_ros``, the ament index marker,
``share/rlga_ros`` with package.xml and every config file, and the code importing from the install (not
from this checkout) with its maps, SOM and parameter files found under ``share``.

There is no ``ros2`` CLI here, so ``ros2 run`` is emulated as it works: ``ament_index_python`` finds the
package prefix on ``AMENT_PREFIX_PATH`` (set by ``install/setup.bash``) and runs ``<prefix>/lib/rlga_ros/<exe>``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import ros_helpers

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_FILES = ("package.xml", "setup.py", "setup.cfg", "resource", "rlga_ros", "config", "launch")
EXECUTABLES = ("sim", "encoder", "learner", "executor", "offline_learner", "recorder", "rlga")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A colcon workspace with this package in src/, built; returns (ws, env of install/setup.bash)."""
    colcon = shutil.which("colcon", path=os.path.dirname(sys.executable))
    assert colcon, 'colcon is not installed in this venv: run the tests with bash scripts/test.sh (extra "test")'
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "rlga_ros"
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in PACKAGE_FILES:
        p = ROOT / name
        (shutil.copytree(p, src / name, ignore=ignore) if p.is_dir() else shutil.copy2(p, src / name))
    build = subprocess.run(
        [
            colcon,
            "--log-base",
            str(ws / "log"),
            "build",
            "--base-paths",
            str(ws / "src"),
            "--build-base",
            str(ws / "build"),
            "--install-base",
            str(ws / "install"),
            "--event-handlers",
            "console_direct-",
        ],
        cwd=ws,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    assert "Finished <<< rlga_ros" in build.stdout, build.stdout
    # the environment `source install/setup.bash` gives, on top of this test's (ROS wheels, localhost DDS)
    dump = subprocess.run(
        ["bash", "-c", f"source {ws}/install/setup.bash && env -0"],
        capture_output=True,
        timeout=60,
        env={k: v for k, v in os.environ.items() if not k.startswith("COLCON")},
    )
    assert dump.returncode == 0, dump.stderr
    sourced = dict(kv.split("=", 1) for kv in dump.stdout.decode().split("\0") if "=" in kv)
    return ws, {k: sourced[k] for k in ("AMENT_PREFIX_PATH", "PYTHONPATH", "PATH") if k in sourced}


def _ros2_run_argv(env: dict, exe: str, *args: str) -> list[str]:
    """What `ros2 run rlga_ros <exe> args...` executes: found through the ament index."""
    find = subprocess.run(
        [
            sys.executable,
            "-c",
            'from ament_index_python.packages import get_package_prefix;print(get_package_prefix("rlga_ros"))',
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert find.returncode == 0, find.stderr
    path = Path(find.stdout.strip()) / "lib" / "rlga_ros" / exe
    assert path.is_file() and os.access(path, os.X_OK), path
    # the script's shebang is the python colcon built with (this venv's): run it like ros2 run does
    return [str(path), *args]


@pytest.fixture
def installed_env(workspace, ros_env):
    ws, sourced = workspace
    return ws, {**ros_env, **sourced}


def test_colcon_install_tree_has_the_ros2_layout(workspace):
    ws, sourced = workspace
    prefix = ws / "install" / "rlga_ros"
    assert sourced["AMENT_PREFIX_PATH"].split(os.pathsep)[0] == str(prefix)
    for exe in EXECUTABLES:
        assert os.access(prefix / "lib" / "rlga_ros" / exe, os.X_OK), exe
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "rlga_ros").is_file()
    share = prefix / "share" / "rlga_ros"
    assert (share / "package.xml").read_text() == (ROOT / "package.xml").read_text()
    shipped = sorted(
        str(p.relative_to(ROOT)) for p in (ROOT / "config").rglob("*") if p.is_file() and not p.name.startswith(".")
    )
    installed = sorted(str(p.relative_to(share)) for p in (share / "config").rglob("*") if p.is_file())
    assert installed == shipped
    # ros2 launch rlga_ros learn.launch.py finds them here
    assert sorted(p.name for p in (share / "launch").iterdir()) == ["execute.launch.py", "learn.launch.py"]


def test_installed_code_imports_from_the_install_and_finds_share(installed_env):
    ws, env = installed_env
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import json, rlga_ros; from rlga_ros.core.paths import config_dir;"
            "print(json.dumps([rlga_ros.__file__, str(config_dir())]))",
        ],
        env=env,
        cwd=str(ws),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert probe.returncode == 0, probe.stderr
    module, config = json.loads(probe.stdout)
    prefix = ws / "install" / "rlga_ros"
    assert Path(module).is_relative_to(prefix / "lib"), module
    assert Path(config) == prefix / "share" / "rlga_ros" / "config", config


def test_ros2_run_learner_validates_parameters(installed_env, run_node):
    ws, env = installed_env
    proc = run_node(_ros2_run_argv(env, "learner", "--ros-args", "-p", "ttd.beta:=7.0"), env=env, cwd=str(ws))
    assert proc.wait(timeout=60) == 2, proc.read_log()
    assert "learner: error:" in proc.read_log() and "ttd.beta" in proc.read_log(), proc.read_log()


def test_ros2_run_sim_with_the_installed_params_file(installed_env, run_node):
    ws, env = installed_env
    params = ws / "install" / "rlga_ros" / "share" / "rlga_ros" / "config" / "nodes" / "sim.yaml"
    proc = run_node(_ros2_run_argv(env, "sim", "--ros-args", "--params-file", str(params)), env=env, cwd=str(ws))
    assert ros_helpers.wait_for_log(proc, "RLGA_READY sim", timeout=60), proc.read_log()
    assert ros_helpers.stop_process(proc) == 0, proc.read_log()


def test_installed_rlga_demo_learns_through_the_installed_graph(installed_env, run_node, ros_domain_id):
    """The README's main job from the colcon install, briefly: launcher, sim, encoder and learner all
    from install/ (1 robot-minute: ends by budget, exit 3, artefacts written)."""
    ws, env = installed_env
    out = ws / "demo_out"
    proc = run_node(
        _ros2_run_argv(
            env, "rlga", "demo", "--budget-minutes", "1", "--out", str(out), "--domain-id", str(ros_domain_id)
        ),
        env=env,
        cwd=str(ws),
        grace=20,
    )
    assert proc.wait(timeout=180) == 3, proc.read_log()
    assert "[launch] all nodes ready" in proc.read_log(), proc.read_log()
    meta = json.loads((out / "metrics.json").read_text())
    assert meta["learning_steps"] == 200 and meta["ros"]["mode"] == "lockstep", meta
    assert (out / "policy.npz").stat().st_size > 0 and (out / "trajectory_test.png").stat().st_size > 0
