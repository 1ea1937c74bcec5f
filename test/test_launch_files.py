"""launch/*.launch.py (for colcon users) start the nodes of `rlga launch` with the same parameters.

The `launch` package has no wheel here, so the files are read with `ast`: their NODES/ARGUMENTS tables
and their `values`/`parameters` functions (executed without importing launch) against the argv that
`rlga_ros.launcher.node_commands` builds for the same arguments."""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

import pytest
import yaml

from rlga_ros import launcher

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str) -> dict:
    """NODES, ARGUMENTS and the plain functions of a launch file, without importing `launch`."""
    tree = ast.parse((ROOT / "launch" / name).read_text())
    ns: dict = {"yaml": yaml}
    body = []
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id in ("NODES", "ARGUMENTS"):
            ns[node.targets[0].id] = ast.literal_eval(node.value)
        elif isinstance(node, ast.FunctionDef) and node.name in ("values", "parameters"):
            body.append(node)
    exec(compile(ast.Module(body=body, type_ignores=[]), name, "exec"), ns)
    return ns


def _launcher_params(argv: list[str]) -> dict[str, dict]:
    p = argparse.ArgumentParser()
    launcher.add_arguments(p)
    cmds = launcher.node_commands(p.parse_args(argv))
    out = {}
    for name, cmd in cmds.items():
        args = cmd[cmd.index("--ros-args") + 1 :]
        params = {}
        for flag, val in zip(args, args[1:]):
            if flag == "-p":
                k, v = val.split(":=", 1)
                params[k] = yaml.safe_load(v)
        out[name] = params
    return out


def _launch_params(ns: dict, args: dict) -> dict[str, dict]:
    v = ns["values"](dict(ns["ARGUMENTS"], **args))
    return {n: ns["parameters"](n, v) for n in ns["NODES"]}


@pytest.mark.parametrize(
    "largs, cli",
    [
        ({}, []),
        (
            {"seed": "4", "map": "test", "out": "runs/x", "mode": "realtime"},
            ["--seed", "4", "--map", "test", "--out", "runs/x", "--mode", "realtime"],
        ),
        (
            {"params_file": str(ROOT / "config" / "nodes" / "door_traversal.yaml")},
            ["--params-file", str(ROOT / "config" / "nodes" / "door_traversal.yaml")],
        ),
    ],
)
def test_learn_launch_file_matches_the_launcher(largs, cli):
    ns = _load("learn.launch.py")
    assert _launch_params(ns, largs) == _launcher_params(["learn", *cli])


@pytest.mark.parametrize(
    "largs, cli",
    [
        ({"policy": "runs/demo"}, ["--policy", "runs/demo"]),
        (
            {"policy": "runs/demo", "map": "test", "mode": "realtime"},
            ["--policy", "runs/demo", "--map", "test", "--mode", "realtime"],
        ),
    ],
)
def test_execute_launch_file_matches_the_launcher(largs, cli):
    ns = _load("execute.launch.py")
    assert _launch_params(ns, largs) == _launcher_params(["execute", *cli])


def test_launch_files_name_console_scripts_and_are_installed():
    from test_package_layout import _console_scripts, _setup_call

    for f, scenario in (("learn.launch.py", "learn"), ("execute.launch.py", "execute")):
        nodes = set(_load(f)["NODES"])
        assert nodes == set(launcher.SCENARIOS[scenario]) and nodes <= set(_console_scripts())
    src = (ROOT / "setup.py").read_text().replace("'", '"')  # either quote style
    assert 'tree_data_files("launch"' in src, "setup.py must install launch/ into share/rlga_ros/launch"
    assert _setup_call()
