"""``rlga launch SCENARIO``: start a node graph as separate processes, watch it, stop it cleanly.

Scenarios:

- ``learn`` — ``sim`` + ``encoder`` + ``learner`` (lock-step by default: the graph learns what
  ``rlga learn`` learns with the same seed; the sim gets ``seed = core.learning.seeds(seed)[1]``);
- ``execute`` — ``sim`` + ``executor`` running a saved policy (``--policy``);
- ``execute-external`` — ``executor`` only, for a real robot driver: ``--remap`` and a
  ``--params-file`` adapt topic names, layout and bumper type.

Every node runs as ``python -m rlga_ros.nodes.<node>_node --ros-args ...`` in its own process group
with DDS on loopback only (:mod:`rlga_ros.dds_env`: the Fast DDS profile ``config/dds/
fastdds_localhost.xml``) and one ``ROS_DOMAIN_ID`` (``--domain-id``, else the environment's, else
derived from the working directory). A node cannot outlive the launcher, even after SIGKILL
(:mod:`rlga_ros.procs`: PDEATHSIG plus a parent watch in every node). Output is streamed prefixed
``[sim]``, ``[encoder]``, ...; the launcher waits for each node's readiness line. On Ctrl-C/SIGTERM or
when a node dies, the launcher says which node ended and how, and the others get SIGINT, then SIGTERM
and SIGKILL after a timeout; a node still running then gets SIGUSR1 first, so that the stack of each of
its threads (faulthandler, nodes/spinning.py) is in the log. Exit codes (:mod:`rlga_ros.core.exit_codes`,
README "Exit codes"): ``learn``: the learner's verdict, 0 converged, 3 not converged within the budget, 130 interrupted
(Ctrl-C/SIGTERM of the launcher or of the learner; the learner still saves); ``execute*``: 0 after
Ctrl-C/SIGTERM; both: 2 when a node refused its parameters or input, 1 on any other failure (a node
died, did not stop cleanly, or a final save failed).

``--record DIR`` adds ``python -m rlga_ros.nodes.recorder_node`` (docs/BAGS.md): started first (the others once it
is ready), stopped last; in ``learn`` the learner waits for its ``recorder/matched`` handshake.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from . import dds_env, procs
from .core import exit_codes as ec
from .core.contract import READY_PREFIX, RECORDER_NODE
from .core.errors import UsageError
from .core.learning_maps import is_list
from .core.safe_load import load_yaml_file

RECORDER = RECORDER_NODE
SCENARIOS = {"learn": ("sim", "encoder", "learner"), "execute": ("sim", "executor"), "execute-external": ("executor",)}


def add_arguments(sp: argparse.ArgumentParser) -> None:
    sp.add_argument(
        "scenario",
        choices=sorted(SCENARIOS),
        help="learn: sim + encoder + learner; execute: sim + executor; execute-external: executor only",
    )
    sp.add_argument(
        "--mode",
        default="lockstep",
        choices=["lockstep", "realtime"],
        help="lockstep: one control period per command, use_sim_time; realtime: 0.3 s of wall time per step",
    )
    sp.add_argument(
        "--params-file",
        action="append",
        default=[],
        metavar="YAML",
        help="ROS parameter file (/**: ros__parameters: ...) passed to every node (repeatable)",
    )
    sp.add_argument("--ns", default="", help="ROS namespace of all nodes and topics")
    sp.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: env or derived)")
    sp.add_argument("--out", default=None, help="learner artefact directory (default runs/ros-learn-seed<seed>)")
    sp.add_argument("--seed", type=int, default=1, help="run seed (as rlga learn --seed)")
    sp.add_argument("--policy", default=None, metavar="DIR", help="artefact directory for execute*")
    sp.add_argument("--map", default=None, help="map of the sim (and the learner's train_map)")
    sp.add_argument(
        "--remap",
        action="append",
        default=[],
        metavar="FROM:=TO",
        help="topic remapping for every node (execute-external: the driver's topic names)",
    )
    sp.add_argument(
        "--record",
        default=None,
        metavar="DIR",
        help="record the graph's topics into a new rosbag2 bag DIR (the recorder node, started first)",
    )
    sp.add_argument("--record-storage", default="mcap", choices=["mcap", "sqlite3"], help="storage of --record")
    sp.add_argument("--record-compress", action="store_true", help="--record with zstd-compressed mcap chunks")
    sp.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="learn: continue the run checkpointed in DIR (seed and --out from it; pass the same "
        "--params-file as that run); lock-step resumes bit for bit",
    )
    sp.add_argument("--overwrite", action="store_true", help="learn: let the learner replace a better policy in --out")
    sp.add_argument(
        "--record-topics",
        nargs="+",
        default=None,
        metavar="TOPIC",
        help="--record these topics (e.g. a driver's) instead of the graph's, each with the type and "
        "QoS its publishers offer",
    )
    sp.add_argument(
        "--record-all",
        action="store_true",
        help="--record also every other topic discovered in the graph, with its own type and QoS",
    )
    sp.add_argument("--ready-timeout", type=float, default=60.0, help="wait for each node's readiness line [s]")
    sp.add_argument(
        "--stop-timeout", type=float, default=15.0, help="after SIGINT, wait this long before SIGTERM/SIGKILL [s]"
    )


def derived_domain_id(path: str | None = None) -> int:
    """1..101 from the working directory (different checkouts do not share a domain)."""
    return zlib.crc32(os.path.abspath(path or os.getcwd()).encode()) % 101 + 1


def launch_env(domain_id: int | None, base: dict | None = None) -> dict[str, str]:
    env = dds_env.localhost_env(dict(os.environ if base is None else base))
    if domain_id is None:
        domain_id = int(env["ROS_DOMAIN_ID"]) if env.get("ROS_DOMAIN_ID", "").strip() else derived_domain_id()
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _param_from_files(files: list[str], key: str):
    """The value of ``key`` in any ``ros__parameters`` of the parameter files (last one wins)."""
    value = None
    for f in files:
        data = load_yaml_file(f, what="--params-file", expect=dict, error=UsageError)
        for node_params in data.values():
            params = (node_params or {}).get("ros__parameters", {}) if isinstance(node_params, dict) else {}
            if key in params:
                value = params[key]
    return value


SIM_CLOCK_READERS = ("executor", "recorder")
"""The nodes that read sim time (``use_sim_time:=true`` in lock-step and real-time graphs): the executor
compares cycle stamps with its clock, the recorder logs by it. The sim (the clock's source), encoder and
learner time everything on the steady clock and use their ROS clock only for the stamps of
``/diagnostics``, ``learner/status`` and ``/parameter_events``, which are then wall time: a ``/clock``
subscription costs each of them a message per cycle (docs/TOPICS.md, "What a cycle costs"). A
``--params-file`` with ``use_sim_time: true`` puts them on sim time again."""


def clock_args(node: str, sim_time: list[str]) -> list[str]:
    return sim_time if node in SIM_CLOCK_READERS else []


def resumed_checkpoint(args) -> dict | None:
    """The checkpoint document that ``learn --resume DIR`` continues (None for anything else)."""
    resume = getattr(args, "resume", None) if args.scenario == "learn" else None
    if not resume:
        return None
    from .core import checkpoint

    return checkpoint.read(resume)


def node_commands(args, resumed: dict | None = None) -> dict[str, list[str]]:
    """argv per node for ``args`` (an argparse namespace from :func:`add_arguments`); ``resumed``: the
    checkpoint of ``--resume`` when the caller has read it already (else it is read here)."""
    from .core.learning import seeds

    scenario = args.scenario
    names = SCENARIOS[scenario]
    for f in args.params_file:
        if not Path(f).is_file():
            raise UsageError(f"--params-file {f}: no such file")
    common = []
    if args.ns:
        common += ["-r", f"__ns:={args.ns if args.ns.startswith('/') else '/' + args.ns}"]
    for r in args.remap:
        if ":=" not in r:
            raise UsageError(f"--remap expects FROM:=TO, got {r!r}")
        common += ["-r", r]
    for f in args.params_file:
        common += ["--params-file", str(Path(f).resolve())]
    sim_time = ["-p", "use_sim_time:=true"] if scenario != "execute-external" else []
    mode = ["-p", f"mode:={args.mode}"]
    per: dict[str, list[str]] = {}
    train_map = args.map or _param_from_files(args.params_file, "train_map")
    if train_map and is_list(train_map):
        raise UsageError(
            f"map {train_map!r} names several maps; the simulator node holds one map "
            f"(several learning maps: `rlga learn`, headless)"
        )
    resume = getattr(args, "resume", None) if scenario == "learn" else None
    if resume:
        doc = resumed if resumed is not None else resumed_checkpoint(args)
        if args.seed not in (1, doc["seed"]) or (args.out and Path(args.out).resolve() != Path(resume).resolve()):
            raise UsageError(
                f"--resume {resume}: the seed ({doc['seed']}) and directory come from the checkpoint; drop --seed/--out"
            )
        args.seed, args.out = doc["seed"], resume
    if "sim" in names:
        sim = list(mode)
        if scenario == "learn":
            sim += ["-p", f"seed:={seeds(args.seed)[1]}"]
            if train_map:
                sim += ["-p", f"map:={train_map}"]
        elif args.map:
            sim += ["-p", f"map:={args.map}"]
        per["sim"] = sim
    if "encoder" in names:
        per["encoder"] = list(mode)
    if "learner" in names:
        out = args.out or f"runs/ros-learn-seed{args.seed}"
        per["learner"] = mode + ["-p", f"seed:={args.seed}", "-p", f"out_dir:={Path(out).resolve()}"]
        if resume:
            per["learner"] += ["-p", "resume:=true"]
            if args.mode == "lockstep":
                per["sim"] += ["-p", f"resume:={Path(resume).resolve()}"]
        if getattr(args, "overwrite", False):
            per["learner"] += ["-p", "overwrite:=true"]
        if args.map:
            per["learner"] += ["-p", f"train_map:={args.map}"]
    if "executor" in names:
        if not args.policy:
            raise UsageError(f"{scenario}: --policy DIR is required")
        per["executor"] = ["-p", f"policy_dir:={Path(args.policy).resolve()}"]
        if scenario == "execute":
            per["executor"] += mode
    cmds = {
        n: [sys.executable, "-m", f"rlga_ros.nodes.{n}_node", "--ros-args", *common, *clock_args(n, sim_time), *per[n]]
        for n in names
    }
    if getattr(args, "record", None):
        if Path(args.record).exists():
            raise UsageError(f"--record {args.record}: exists already (a bag is never overwritten)")
        rec = [
            "-p",
            f"out:={Path(args.record).resolve()}",
            "-p",
            f"storage:={getattr(args, 'record_storage', 'mcap')}",
            "-p",
            f"mode:={args.mode if scenario != 'execute-external' else 'realtime'}",
        ]
        if getattr(args, "record_compress", False):
            rec += ["-p", "compress:=true"]
        if getattr(args, "record_topics", None):
            rec += ["-p", f"topics:=[{', '.join(args.record_topics)}]"]
        if getattr(args, "record_all", False):
            rec += ["-p", "all_topics:=true"]
        layout = _param_from_files(args.params_file, "sonar_layout")
        if layout:
            rec += ["-p", f"sonar_layout:={layout}"]
        if scenario == "learn":
            cmds["learner"] += ["-p", "wait_for_recorder:=true"]
        elif scenario == "execute":
            rec += ["-p", "wait_topics:=[sonar, bumper, odom, /clock, cmd_vel]"]
        if "sim" in cmds:
            cmds["sim"] += ["-p", "wait_for_recorder:=true"]  # the bag starts at the start-up cycle
        # first: it is subscribed before any other node publishes, and it is stopped last
        cmds = {
            RECORDER: [sys.executable, "-m", "rlga_ros.nodes.recorder_node", "--ros-args", *common, *sim_time, *rec],
            **cmds,
        }
    return cmds


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    ready: threading.Event = field(default_factory=threading.Event)
    reader: threading.Thread | None = None


def _pump(child: Child, out, lock: threading.Lock) -> None:
    for raw in iter(child.proc.stdout.readline, b""):
        line = raw.decode(errors="replace").rstrip("\n")
        if line.startswith(READY_PREFIX):
            child.ready.set()
        with lock:
            out.write(f"[{child.name}] {line}\n")
            out.flush()


def _signal(child: Child, sig: int) -> None:
    try:
        os.killpg(child.proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def stop_all(children: list[Child], timeout: float) -> None:
    """SIGINT every live child's process group, then SIGTERM, then SIGKILL (no orphans).

    A recorder among them is stopped after the others, so that it records until the graph is gone."""
    rec = [ch for ch in children if ch.name == RECORDER]
    if rec and len(rec) < len(children):
        _stop_all([ch for ch in children if ch.name != RECORDER], timeout)
        _stop_all(rec, timeout)
        return
    _stop_all(children, timeout)


#: after SIGTERM, how long a node has before SIGUSR1 (its stacks) and SIGKILL; a node stuck in C ends
#: by itself STOP_GRACE_S (3 s) after SIGINT (nodes/spinning.py), so this is only reached when even that failed
TERM_WAIT_S = 3.0
STACKS_WAIT_S = 1.0  # after SIGUSR1: time for the node's stack dump to reach the log


def _stop_all(children: list[Child], timeout: float) -> None:
    live = [ch for ch in children if ch.proc.poll() is None]
    steps = (
        (signal.SIGINT, timeout),
        (signal.SIGTERM, TERM_WAIT_S),
        (signal.SIGUSR1, STACKS_WAIT_S),
        (signal.SIGKILL, 3.0),
    )
    for sig, wait in steps:
        for ch in live:
            if sig == signal.SIGUSR1:  # the node's faulthandler: every thread's Python stack on its stderr
                print(f"[launch] {ch.name}: SIGUSR1 for the stack of each of its threads, then SIGKILL", flush=True)
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(ch.proc.pid, sig)  # the node itself, not its group
            else:
                _signal(ch, sig)
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(ch.proc.poll() is None for ch in live):
            time.sleep(0.05)
        live = [ch for ch in live if ch.proc.poll() is None]
        if not live:
            break
        if sig != signal.SIGUSR1:
            print(f"[launch] {', '.join(ch.name for ch in live)} still running after {sig.name}", flush=True)
    for ch in children:  # the leaders are gone; nothing of their groups may survive
        _signal(ch, signal.SIGKILL)
        if ch.reader is not None:
            ch.reader.join(timeout=2.0)


class FilteredOutput:
    """A stream for :func:`run`'s ``out``: writes the ``[node] line`` lines that ``show(node, line)``
    accepts to ``stream`` and keeps the last ``tail`` hidden lines of every node (see :meth:`dump_hidden`)."""

    def __init__(self, show, stream=None, tail: int = 40):
        from collections import deque

        self.show, self.stream, self.tail = show, stream or sys.stdout, tail
        self.hidden: dict[str, deque] = {}
        self._deque = deque
        self.last_shown = time.monotonic()

    def write(self, text: str) -> None:
        for line in text.splitlines():
            name, _, rest = line.partition("] ")
            name = name.lstrip("[")
            if self.show(name, rest):
                self.stream.write(line + "\n")
                self.last_shown = time.monotonic()
            else:
                self.hidden.setdefault(name, self._deque(maxlen=self.tail)).append(line)

    def flush(self) -> None:
        self.stream.flush()

    def dump_hidden(self, header: str = "last hidden output of each node:") -> None:
        if not any(self.hidden.values()):
            return
        self.stream.write(f"{header}\n")
        for lines in self.hidden.values():
            for line in lines:
                self.stream.write(f"  {line}\n")
        self.stream.flush()


def spawn(cmds: dict[str, list[str]], env: dict[str, str], out=sys.stdout, ready_timeout: float = 60.0) -> list[Child]:
    """Start every node of ``cmds`` in its own process group, its output pumped prefixed to ``out``.

    A recorder is started first and the others only once it is ready (subscribed), so that it
    misses nothing; if it fails, only it is returned (the caller sees it exit)."""
    children: list[Child] = []
    lock = threading.Lock()
    try:
        for name, argv in cmds.items():
            if children and children[0].name == RECORDER and len(children) == 1:
                if wait_ready(children, ready_timeout):
                    return children
            # own session (the whole group is signalled), dies with us (PDEATHSIG + RLGA_PARENT_PID)
            proc = subprocess.Popen(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                **procs.popen_kwargs(env),
            )
            ch = Child(name, proc)
            ch.reader = threading.Thread(target=_pump, args=(ch, out, lock), daemon=True)
            ch.reader.start()
            children.append(ch)
    except BaseException:
        stop_all(children, 3.0)
        raise
    return children


def wait_ready(children: list[Child], timeout: float, stop: threading.Event | None = None) -> str | None:
    """Wait for every child's readiness line: None when all are ready (or ``stop`` was set), else why not."""
    deadline = time.monotonic() + timeout
    for ch in children:
        while not ch.ready.wait(0.05):
            if stop is not None and stop.is_set():
                return None
            if ch.proc.poll() is not None:
                return f"{ch.name} exited with {ch.proc.returncode} before it was ready"
            if time.monotonic() > deadline:
                return f"{ch.name} not ready after {timeout} s"
    return None


@contextlib.contextmanager
def graph(args, out=sys.stdout):
    """``with graph(args) as (children, env):`` the scenario's nodes, ready; all stopped on exit.

    For tools that talk to the graph from their own process (``rlga bench-graph``); :func:`run` is the
    interactive supervisor. Raises RuntimeError when a node does not become ready.
    """
    cmds = node_commands(args)
    env = launch_env(args.domain_id)
    children = spawn(cmds, env, out, args.ready_timeout)
    try:
        err = wait_ready(children, args.ready_timeout)
        if err:
            raise RuntimeError(err)
        yield children, env
    finally:
        stop_all(children, args.stop_timeout)


# the exit code a node gives when the launcher stops it with SIGINT: the learner's verdict or 130, the others 0
_STOPPED_OK = {"learner": (ec.OK, ec.NOT_CONVERGED, ec.INTERRUPTED)}


def _stopped_cleanly(ch: Child) -> bool:
    return ch.proc.returncode in _STOPPED_OK.get(ch.name, (ec.OK,))


def _unclean(children: list[Child]) -> list[str]:
    return [f"{ch.name} ({ec.describe(ch.proc.returncode)})" for ch in children if not _stopped_cleanly(ch)]


def run(args, out=sys.stdout) -> int:
    doc = resumed_checkpoint(args)
    if doc is not None and doc.get("finished"):  # as `rlga learn --resume`: the learning verdict, no graph started
        from .core import checkpoint

        print(f"[launch] {checkpoint.finished_note(args.resume, doc)}", flush=True)
        return ec.learning(bool(doc.get("converged")))
    cmds = node_commands(args, doc)
    env = launch_env(args.domain_id)
    main = "learner" if args.scenario == "learn" else None
    print(
        f"[launch] {args.scenario} ({args.mode}) on ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}: {', '.join(cmds)}", flush=True
    )
    stop = threading.Event()
    why: list[str] = []

    def on_signal(signum, _frame):
        why.append(signal.Signals(signum).name)
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    children: list[Child] = []

    def verdict(code: int, stopped: list[Child]) -> int:
        bad = _unclean(stopped)
        if bad:
            print(f"[launch] did not stop cleanly: {', '.join(bad)}", flush=True)
            return ec.FAILURE
        return code

    try:
        children = spawn(cmds, env, out, args.ready_timeout)
        err = wait_ready(children, args.ready_timeout, stop)
        if err:
            print(f"[launch] {err}", flush=True)
            stop_all(children, args.stop_timeout)
            refused = any(ch.proc.returncode == ec.USAGE for ch in children)
            return ec.USAGE if refused else ec.FAILURE
        if not stop.is_set():
            print("[launch] all nodes ready", flush=True)
        while True:
            if stop.is_set():
                print(f"[launch] {why[0] if why else 'stop'}: stopping all nodes", flush=True)
                stop_all(children, args.stop_timeout)
                if main is None:
                    return verdict(ec.OK, children)
                rc = next(ch.proc.returncode for ch in children if ch.name == main)
                return verdict(rc if rc in (ec.OK, ec.NOT_CONVERGED) else ec.INTERRUPTED, children)
            for ch in children:
                rc = ch.proc.poll()
                if rc is None:
                    continue
                others = [o for o in children if o is not ch]
                if ch.name == main and rc in (ec.OK, ec.NOT_CONVERGED, ec.INTERRUPTED):
                    what = {
                        ec.OK: "finished (converged)",
                        ec.NOT_CONVERGED: "finished (not converged within the budget)",
                        ec.INTERRUPTED: "was interrupted",
                    }[rc]
                    print(f"[launch] {ch.name} {what}, exit {ec.describe(rc)}: stopping the others", flush=True)
                    stop_all(others, args.stop_timeout)
                    return verdict(rc, others)
                print(f"[launch] {ch.name} died (exit {ec.describe(rc)}): stopping the others", flush=True)
                stop_all(others, args.stop_timeout)
                return ec.USAGE if rc == ec.USAGE else ec.FAILURE
            time.sleep(0.05)
    finally:
        stop_all(children, args.stop_timeout)
        for s, h in old.items():
            signal.signal(s, h)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="rlga launch", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except (ValueError, OSError, yaml.YAMLError) as e:
        print(f"rlga launch: error: {e}", file=sys.stderr)
        return ec.USAGE


if __name__ == "__main__":
    sys.exit(main())
