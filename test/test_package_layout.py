"""Packaging checks: package.xml, setup.py, setup.cfg, resource marker, and the pure core.

Pure file checks (no ROS needed), so they also run under ``colcon test``.
"""

from __future__ import annotations

import ast
import configparser
import importlib.metadata
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = "rlga_ros"

REQUIRED_EXEC_DEPENDS = {
    "rclpy",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "nav_msgs",
    "rosgraph_msgs",
    "std_srvs",
    "diagnostic_msgs",
    "python3-numpy",
    "python3-yaml",
    "python3-matplotlib",
}
# Import name -> rosdep key for Python libraries that rosdep knows (must be exec_depends).
ROSDEP_PY = {"numpy": "python3-numpy", "yaml": "python3-yaml", "matplotlib": "python3-matplotlib", "PIL": "python3-pil"}
# Import name -> PyPI distribution for libraries rosdep does not cover (setup.py must list them).
PIP_ONLY = {
    "pymunk": "pymunk",
    "numba": "numba",
    "minisom": "minisom",
    "rosbags": "rosbags",
    "scipy": "scipy",
    "optuna": "optuna",
    "ray": "ray",
    "gymnasium": "gymnasium",
    "stable_baselines3": "stable-baselines3",
    "torch": "torch",
}
# Import names that belong to ROS itself (need a ROS install: never in the pure core).
ROS_RUNTIME = {"rclpy", "ament_index_python", "rosidl_runtime_py", "launch", "launch_ros"}


def _package_xml():
    return ET.parse(ROOT / "package.xml").getroot()


def _setup_call() -> dict:
    """Keyword arguments of setup(...) in setup.py that are literals (no code is run)."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "setup":
            out = {}
            for kw in node.keywords:
                try:
                    out[kw.arg] = ast.literal_eval(kw.value)
                except ValueError:
                    out[kw.arg] = kw.value
            return out
    raise AssertionError("no setup(...) call in setup.py")


def _console_scripts() -> dict[str, str]:
    scripts = {}
    for spec in _setup_call()["entry_points"]["console_scripts"]:
        name, target = (s.strip() for s in spec.split("="))
        scripts[name] = target.split(":")[0]
    return scripts


def _dist_names(reqs) -> set[str]:
    import re

    return {re.split(r"[<>=!~\[; ]", r, maxsplit=1)[0].lower().replace("_", "-") for r in reqs}


def top_level_imports(source: str, filename: str = "<src>") -> set[str]:
    """Top-level module names imported anywhere in ``source`` (also inside functions,
    ``importlib.import_module('x')`` and ``__import__('x')`` with literal names)."""
    names = set()
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and (
                getattr(node.func, "attr", None) == "import_module"
                or getattr(node.func, "id", None) in ("__import__", "import_module")
            )
        ):
            names.add(node.args[0].value.split(".")[0])
    return names


def _is_ros_interface(name: str) -> bool:
    return name.endswith(("_msgs", "_srvs", "_interfaces"))


# --- package.xml -----------------------------------------------------------------------------


def test_package_xml_basics():
    root = _package_xml()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == PKG
    assert root.findtext("version") == _setup_call()["version"] == "0.1.0"
    assert root.findtext("license") == "Apache-2.0"
    assert (root.findtext("description") or "").strip()
    assert root.find("maintainer") is not None and root.find("maintainer").get("email")
    assert root.findtext("export/build_type") == "ament_python"


def test_package_xml_exec_depends():
    depends = {e.text for e in _package_xml().findall("exec_depend")}
    missing = REQUIRED_EXEC_DEPENDS - depends
    assert not missing, f"package.xml lacks <exec_depend> {sorted(missing)}"


def test_console_script_modules_exist():
    missing = [
        f"{name} -> {mod}"
        for name, mod in _console_scripts().items()
        if not (ROOT / (mod.replace(".", "/") + ".py")).is_file()
    ]
    assert not missing, f"console scripts point at missing modules: {missing}"


def test_every_import_is_declared():
    """Each third-party import under rlga_ros/ is a ROS exec_depend, a rosdep key in package.xml,
    or a pip requirement in setup.py (install_requires or an extra)."""
    depends = {e.text for e in _package_xml().findall("exec_depend")}
    setup = _setup_call()
    pip_reqs = _dist_names(setup["install_requires"])
    for extra in setup["extras_require"].values():
        pip_reqs |= _dist_names(extra)
    problems = []
    for path in sorted((ROOT / PKG).rglob("*.py")):
        for name in top_level_imports(path.read_text(), str(path)):
            if name in sys.stdlib_module_names or name in (PKG, "__future__"):
                continue
            rel = path.relative_to(ROOT)
            if name in ROSDEP_PY:
                if ROSDEP_PY[name] not in depends:
                    problems.append(f"{rel}: {name} -> add <exec_depend>{ROSDEP_PY[name]}")
            elif name in PIP_ONLY:
                if PIP_ONLY[name] not in pip_reqs:
                    problems.append(f"{rel}: {name} -> add {PIP_ONLY[name]} to setup.py")
            elif name in ROS_RUNTIME or _is_ros_interface(name):
                if name not in depends:
                    problems.append(f"{rel}: {name} -> add <exec_depend>{name}")
            else:
                problems.append(
                    f"{rel}: unknown third-party import {name!r}: declare it "
                    f"(package.xml and/or setup.py) and add it to this test"
                )
    assert not problems, "\n".join(problems)


# --- setup.cfg / resource / setup.py ----------------------------------------------------------


def test_setup_cfg_script_dirs():
    cfg = configparser.RawConfigParser()
    assert cfg.read(ROOT / "setup.cfg")
    assert cfg.get("develop", "script_dir") == f"$base/lib/{PKG}"
    assert cfg.get("install", "install_scripts") == f"$base/lib/{PKG}"


def test_resource_marker_and_data_files():
    assert (ROOT / "resource" / PKG).is_file()
    text = (ROOT / "setup.py").read_text().replace("'", '"')  # either quote style
    assert "share/ament_index/resource_index/packages" in text
    assert '"resource/" + package_name' in text


def test_console_scripts_declared():
    assert _console_scripts() == {
        "sim": "rlga_ros.nodes.sim_node",
        "encoder": "rlga_ros.nodes.encoder_node",
        "learner": "rlga_ros.nodes.learner_node",
        "executor": "rlga_ros.nodes.executor_node",
        "offline_learner": "rlga_ros.nodes.offline_learner_node",
        "recorder": "rlga_ros.nodes.recorder_node",
        "rlga": "rlga_ros.cli",
    }


def _installed_in_this_venv():
    if sys.prefix == sys.base_prefix:
        return None
    try:
        return importlib.metadata.distribution(PKG)
    except importlib.metadata.PackageNotFoundError:
        return None


def _editable(dist) -> bool:
    text = dist.read_text("direct_url.json") or "{}"
    return bool(json.loads(text).get("dir_info", {}).get("editable"))


@pytest.mark.skipif(_installed_in_this_venv() is None, reason="rlga_ros not pip-installed in a venv")
def test_venv_console_scripts_in_bin():
    """Console scripts land in <venv>/bin although setup.cfg says $base/lib/rlga_ros: pip builds
    a wheel (PEP 660 editable or regular) and writes entry-point scripts itself; the setup.cfg
    options only steer colcon's `setup.py install/develop`."""
    prefix = Path(sys.prefix)
    for name in _console_scripts():
        assert (prefix / "bin" / name).is_file(), f"{name} not in {prefix}/bin"
    assert not (prefix / "lib" / PKG).exists()
    dist = _installed_in_this_venv()
    if not _editable(dist):  # a regular install also carries the share/ data files
        share = prefix / "share"
        assert (share / "ament_index/resource_index/packages" / PKG).is_file()
        assert (share / PKG / "package.xml").is_file()


def test_wheel_carries_share_files(tmp_path):
    """A regular (non-editable) build installs the ament marker, package.xml and the whole
    config/ tree under share/ (editable installs do not: setuptools leaves data_files out of
    PEP 660 wheels, so in a dev venv the config is read from the source tree)."""
    pytest.importorskip("setuptools")
    src = tmp_path / "src"
    src.mkdir()
    for name in ("setup.py", "setup.cfg", "package.xml"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("resource", "config", PKG):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(tmp_path / "dist"),
            str(src),
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    data = f"{PKG}-0.1.0.data/data/share/"
    assert data + f"ament_index/resource_index/packages/{PKG}" in names
    assert data + f"{PKG}/package.xml" in names
    missing = [
        str(p.relative_to(ROOT))
        for p in (ROOT / "config").rglob("*")
        if p.is_file() and not p.name.startswith(".") and data + f"{PKG}/" + p.relative_to(ROOT).as_posix() not in names
    ]
    assert not missing, f"config files not in the wheel: {missing}"
    assert not any("/lib/" + PKG + "/" in n for n in names)


# --- the pure core ----------------------------------------------------------------------------


def _core_files():
    return sorted((ROOT / PKG / "core").rglob("*.py"))


def _core_violations(banned) -> list[str]:
    out = []
    for path in _core_files():
        bad = {n for n in top_level_imports(path.read_text(), str(path)) if banned(n)}
        if bad:
            out.append(f"{path.relative_to(ROOT)}: {sorted(bad)}")
    return out


def test_import_scanner_catches_rclpy():
    """The checker below must be able to fail."""
    src = (
        'import os\ndef f():\n    from rclpy.node import Node\nimport importlib\nimportlib.import_module("rclpy.qos")\n'
    )
    assert "rclpy" in top_level_imports(src)
    assert "rclpy" in top_level_imports("import rclpy.node as n")
    assert "rclpy" not in top_level_imports("import rclpy_like\nfrom . import rclpy\n")


def test_core_does_not_import_rclpy():
    assert _core_files(), "rlga_ros/core has no .py files: the check would pass vacuously"
    bad = _core_violations(lambda n: n in ROS_RUNTIME)
    assert not bad, f"rlga_ros/core must stay ROS-free (ARCHITECTURE.md): {bad}"


def test_core_does_not_import_ros_messages():
    bad = _core_violations(_is_ros_interface)
    assert not bad, f"ROS message packages belong in rlga_ros/nodes, not the core: {bad}"


def test_learner_node_does_not_import_the_offline_tools():
    """The learner node drives a live graph; offline learning from bags is the offline_learner node."""
    import ast

    tree = ast.parse((ROOT / PKG / "nodes" / "learner_node.py").read_text())
    mods = {(n.module or "") for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    mods |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    bad = sorted(m for m in mods if m.split(".")[-1] in ("offline", "bags") or m.endswith(".offline"))
    assert not bad, f"learner_node imports {bad}"


def test_every_rclpy_module_is_under_nodes():
    """Folders show the layers: rclpy (and ROS messages) only in rlga_ros/nodes; the tools around the core
    (bags, launcher, bench, offline learning) run without it."""
    bad = []
    for path in sorted((ROOT / PKG).rglob("*.py")):
        rel = path.relative_to(ROOT / PKG)
        if rel.parts[0] == "nodes":
            continue
        names = top_level_imports(path.read_text(), str(path))
        ros = sorted(n for n in names if n == "rclpy" or _is_ros_interface(n))
        if ros:
            bad.append(f"{rel}: {ros}")
    assert not bad, f"move these rclpy parts under rlga_ros/nodes/: {bad}"
