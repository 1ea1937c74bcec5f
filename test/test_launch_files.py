"""launch/*.launch.py (for colcon users) start the nodes of `rlga launch` with the same parameters.

The `launch` package has no wheel here: the files are read with `ast` (each only hands its scenario to
`rlga_ros.launch_files.description`), `rlga_ros.launch_files` is held against the argv that
`rlga_ros.launcher.node_commands` builds for the same arguments, and `description` runs on stand-ins for
`launch`/`launch_ros` that record what it builds."""

from __future__ import annotations

import argparse
import ast
import sys
import types
from pathlib import Path

import pytest
import yaml

from rlga_ros import launch_files, launcher

ROOT = Path(__file__).resolve().parents[1]


def _scenario_of(name: str) -> str:
    """The scenario a launch file hands to `description`; the file defines nothing else but
    `generate_launch_description`."""
    tree = ast.parse((ROOT / "launch" / name).read_text())
    defs = [n for n in tree.body if not isinstance(n, (ast.Expr, ast.Import, ast.ImportFrom))]
    assert [getattr(n, "name", None) for n in defs] == ["generate_launch_description"], name
    imports = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert [(n.module, [a.name for a in n.names]) for n in imports] == [("rlga_ros.launch_files", ["description"])]
    (ret,) = defs[0].body
    assert isinstance(ret, ast.Return) and ret.value.func.id == "description"
    return ast.literal_eval(ret.value.args[0])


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
    assert _scenario_of("learn.launch.py") == "learn"
    assert launch_files.node_parameters("learn", largs) == _launcher_params(["learn", *cli])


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
    assert _scenario_of("execute.launch.py") == "execute"
    assert launch_files.node_parameters("execute", largs) == _launcher_params(["execute", *cli])


def test_launch_files_name_console_scripts_and_are_installed():
    from test_package_layout import _console_scripts, _setup_call

    for f, scenario in (("learn.launch.py", "learn"), ("execute.launch.py", "execute")):
        assert _scenario_of(f) == scenario
        nodes = set(launch_files.TEMPLATES[scenario])
        assert nodes == set(launcher.SCENARIOS[scenario]) and nodes <= set(_console_scripts())
    src = (ROOT / "setup.py").read_text().replace("'", '"')  # either quote style
    assert 'tree_data_files("launch"' in src, "setup.py must install launch/ into share/rlga_ros/launch"
    assert _setup_call()


def _stand_in_launch(monkeypatch) -> None:
    """Modules `launch`, `launch.actions`, `launch.substitutions`, `launch_ros.actions` whose classes keep
    their arguments, so that `description` can be run and looked at."""

    class Kept:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration(Kept):
        def perform(self, context):
            return context[self.args[0]]

    mods = {
        "launch": {"LaunchDescription": type("LaunchDescription", (Kept,), {})},
        "launch.actions": {
            "DeclareLaunchArgument": type("DeclareLaunchArgument", (Kept,), {}),
            "OpaqueFunction": type("OpaqueFunction", (Kept,), {}),
        },
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
        "launch_ros": {},
        "launch_ros.actions": {"Node": type("Node", (Kept,), {})},
    }
    for name, attrs in mods.items():
        mod = types.ModuleType(name)
        mod.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, mod)


@pytest.mark.parametrize(
    "scenario, largs",
    [("learn", {"seed": "4", "ns": "robot1", "params_file": "p.yaml", "map": "test"}), ("execute", {"policy": "x"})],
)
def test_description_declares_the_arguments_and_starts_the_scenarios_nodes(monkeypatch, scenario, largs):
    _stand_in_launch(monkeypatch)
    desc = launch_files.description(scenario)
    *declared, opaque = desc.args[0]
    assert {d.args[0]: d.kwargs["default_value"] for d in declared} == launch_files.ARGUMENTS[scenario]
    context = dict(launch_files.ARGUMENTS[scenario], **largs)
    nodes = opaque.kwargs["function"](context)
    want = launch_files.node_parameters(scenario, context)
    files = [largs["params_file"]] if largs.get("params_file") else []
    assert [n.kwargs["executable"] for n in nodes] == list(launcher.SCENARIOS[scenario]) == list(want)
    for n in nodes:
        name = n.kwargs["executable"]
        assert n.kwargs == {
            "package": "rlga_ros",
            "executable": name,
            "name": name,
            "namespace": largs.get("ns", ""),
            "output": "screen",
            "parameters": [*files, want[name]],
        }
