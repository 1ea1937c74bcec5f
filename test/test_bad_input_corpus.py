"""The bad-input corpus (test/bad_inputs.py): every generated bad input is refused cleanly.

Two worker processes run the corpus, each under an address-space limit (RLIMIT_AS), in parallel:
``core`` (maps, parameter files, --set, rlga options, SOM / policy / meta.json files, bags) and ``ros``
(node parameters at start-up and at runtime, malformed messages; real nodes, one rclpy process). Each
case must end ``clean``: the expected error type, one line naming the file / key / parameter, peak traced
memory < 500 MB — no traceback, no hang, no silently accepted input. A handful of cases also run as
real node and ``rlga`` processes, for the exit code 2 and the one-line stderr of the real entry points.
"""

from __future__ import annotations

import collections
import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest
import ros_helpers

HERE = Path(__file__).resolve().parent
WORKER = HERE / "bad_inputs.py"
ADDRESS_SPACE = {"core": 3 << 30, "ros": 6 << 30}  # RLIMIT_AS per worker (rclpy maps a lot of virtual memory)
HANG_GUARD_S = 1800  # only ends a hung worker; no speed is asserted (CPU-time alarms do per case)
MIN_CASES = 400


def _limit(group: str):
    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE[group], ADDRESS_SPACE[group]))

    return set_limit


@pytest.fixture(scope="module")
def corpus(tmp_path_factory, domain_allocator) -> dict[str, dict]:
    """Both workers' results: {'core': {...}, 'ros': {...}} (started together, waited for together)."""
    tmp = tmp_path_factory.mktemp("bad_inputs")
    env = ros_helpers.subprocess_env(domain_allocator.next())
    procs = {}
    for group in ("core", "ros"):
        log = open(tmp / f"{group}.log", "wb")
        procs[group] = subprocess.Popen(
            [
                sys.executable,
                str(WORKER),
                group,
                "--work",
                str(tmp / group),
                "--json",
                str(tmp / f"{group}.json"),
                "--domain-id",
                env["ROS_DOMAIN_ID"],
            ],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            preexec_fn=_limit(group),
            cwd=str(tmp),
        )
        log.close()
    out = {}
    for group, p in procs.items():
        try:
            code = p.wait(timeout=HANG_GUARD_S)
        except subprocess.TimeoutExpired:
            p.kill()
            pytest.fail(f"bad-input worker {group} hung")
        log = (tmp / f"{group}.log").read_text(errors="replace")
        assert code == 0, f"worker {group} exited {code}:\n{log[-6000:]}"
        out[group] = json.loads((tmp / f"{group}.json").read_text())
        out[group]["log"] = log
    _print_table(out)
    return out


def _print_table(out: dict) -> None:
    counts = collections.Counter((o["kind"], o["result"]) for r in out.values() for o in r["outcomes"])
    kinds = sorted({k for k, _ in counts})
    results = ["clean", "traceback", "accepted", "message", "memory", "hang"]
    lines = ["", "bad-input corpus: " + " | ".join(["kind"] + results + ["max peak MB"])]
    for k in kinds:
        peak = max(o["peak_bytes"] for r in out.values() for o in r["outcomes"] if o["kind"] == k) / 2**20
        lines.append(" | ".join([k] + [str(counts[(k, r)]) for r in results] + [f"{peak:.0f}"]))
    total = sum(counts.values())
    lines.append(
        f"total {total} cases; "
        + "; ".join(
            f"{g}: {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, max RSS {r['max_rss_kb'] / 1024:.0f} MB"
            for g, r in out.items()
        )
    )
    print("\n".join(lines))


def _failures(result: dict) -> list[str]:
    return [
        f"{o['kind']}/{o['name']}: {o['result']}: {o['detail']}" for o in result["outcomes"] if o["result"] != "clean"
    ]


def test_core_corpus_all_clean(corpus):
    r = corpus["core"]
    assert not _failures(r), "\n".join(_failures(r))
    kinds = collections.Counter(o["kind"] for o in r["outcomes"])
    assert {"map", "params_file", "set", "cli_option", "som_file", "policy_file", "meta_json", "bag"} <= set(kinds)
    assert kinds["map"] >= 100 and kinds["params_file"] >= 100


def test_ros_corpus_all_clean(corpus):
    r = corpus["ros"]
    assert not _failures(r), "\n".join(_failures(r))
    kinds = collections.Counter(o["kind"] for o in r["outcomes"])
    # every start-up case is also a runtime case: the same values are refused at both times
    assert kinds["ros_start"] == kinds["ros_runtime"] >= 60 and kinds["message"] >= 15
    assert "Traceback" not in r["log"], r["log"][-4000:]


def test_corpus_size_and_memory(corpus):
    outcomes = [o for r in corpus.values() for o in r["outcomes"]]
    assert len(outcomes) >= MIN_CASES
    assert max(o["peak_bytes"] for o in outcomes) < 500 << 20
    names = [(o["kind"], o["name"]) for o in outcomes]
    assert len(set(names)) == len(names), "case names must be unique"


def test_every_numeric_parameter_has_a_declared_range():
    """Sane ranges for every parameter: each numeric field of the learning config and of the node
    parameter sets declares lo and hi (param(), core/fields.py). A new key without
    one still gets the DEFAULT_ABS_LIMIT fallback, but this test asks for a real range."""
    import dataclasses
    import typing

    from rlga_ros.core.config import LearningConfig, field_meta
    from rlga_ros.core.simulator import RobotConfig
    from rlga_ros.nodes.encoder_node import EncoderParams
    from rlga_ros.nodes.executor_node import ExecutorParams
    from rlga_ros.nodes.learner_node import LearnerNodeParams
    from rlga_ros.nodes.sim_node import SimParams

    def walk(obj, prefix=""):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                yield from walk(v, prefix + f.name + ".")
                continue
            tp = typing.get_type_hints(type(obj))[f.name]
            elem = typing.get_args(tp)[0] if typing.get_origin(tp) is tuple else tp
            if elem in (int, float):
                md = field_meta(type(obj), f)
                if md.get("lo") is None or md.get("hi") is None:
                    yield prefix + f.name

    missing = [
        n
        for obj in (
            LearningConfig(),
            SimParams(),
            RobotConfig(),
            EncoderParams(),
            ExecutorParams(),
            LearnerNodeParams(),
        )
        for n in walk(obj)
    ]
    assert not missing, f"declare lo/hi (param(...)) for: {missing}"


# --- the real entry points, as processes: exit code 2, one line on stderr, no traceback --------------


def _params_file(tmp_path: Path, name: str, text: str) -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefg", "bcdefgh")
)


@pytest.mark.parametrize(
    "node, make_args, needle",
    [
        (
            "sim",
            lambda t: ["--params-file", _params_file(t, "bad.yaml", "/**:\n  ros__parameters:\n    seed: [1, 2\n")],
            "bad.yaml",
        ),
        ("sim", lambda t: ["--params-file", _params_file(t, "bomb.yaml", BOMB)], "expands to more than"),
        ("sim", lambda t: ["--params-file", _params_file(t, "list.yaml", "- 1\n")], "mapping"),
        ("sim", lambda t: ["-p", "map:="], "bad ROS arguments"),
        ("sim", lambda t: ["-p", "sonar.max_range:=[]"], "sonar.max_range"),
        ("sim", lambda t: ["-p", "seed:=" + "9" * 400], "seed"),
        ("sim", lambda t: ["-p", "robot.control_period:=0.000000001"], "robot.control_period"),
        (
            "sim",
            lambda t: [
                "--params-file",
                _params_file(t, "old.yaml", "/**:\n  ros__parameters:\n    control_period: 0.2\n"),
            ],
            "parameter control_period: renamed robot.control_period",
        ),
        ("learner", lambda t: ["-p", "wall_following.close_sonars:=[]"], "close_sonars"),
    ],
)
def test_node_processes_refuse_bad_input(run_node, tmp_path, node, make_args, needle):
    proc = run_node(ros_helpers.node_args(node, *make_args(tmp_path)))
    assert proc.wait(timeout=60) == 2, proc.read_log()
    log = proc.read_log()
    errors = [ln for ln in log.splitlines() if ln.startswith(f"{node}: error:")]
    assert len(errors) == 1 and needle in errors[0] and len(errors[0]) <= 700, log
    assert "Traceback" not in log, log


def test_rlga_process_bad_input_exit_2(tmp_path):
    for argv, needle in [
        (["evaluate", str(tmp_path), "--steps", "-5"], "--steps"),
        (["learn", "--set", "robot.control_period=1e-9"], "robot.control_period"),
    ]:
        p = subprocess.run([sys.executable, "-m", "rlga_ros.cli", *argv], capture_output=True, text=True, timeout=300)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr, p.stderr


def test_a_programming_valueerror_keeps_its_traceback(monkeypatch):
    """cli.main turns RlgaError into one line; a plain ValueError (a bug) must propagate."""
    from rlga_ros import cli
    from rlga_ros.commands import evaluate

    def broken(_args):
        raise ValueError("a bug, not bad input")

    monkeypatch.setattr(evaluate, "main", broken)
    with pytest.raises(ValueError, match="a bug"):
        cli.main(["evaluate", "somewhere"])
