"""``rlga bench-graph``: what the node graph sustains over real DDS on this machine (not a test).

Three measurements, each on a graph started with the launcher's process management (own process
groups, DDS on loopback only (``rlga_ros.dds_env``), one ``ROS_DOMAIN_ID``, everything stopped at the
end), observed by one probe node in this process that time-stamps every message on receipt with
``time.monotonic_ns()`` (wall clock of this machine, not the message stamps):

1. **lock-step throughput** — ``learn`` graph (sim + encoder + learner, lock-step, 3 processes): control
   cycles per second, counted as new ``/clock`` stamps, over ``--cycles`` cycles after ``--warmup``
   cycles (start-up and the first cycles excluded). The learner's own work (RL-GA, convergence checks
   in the test map) is part of the loop, as during learning.
2. **real-time period jitter** — ``execute`` graph (sim + executor, real time) for ``--realtime-seconds``:
   periods between consecutive ``/clock`` arrivals at the probe, and their deviation |period − 0.3 s|
   (includes the DDS delivery jitter to the probe).
3. **sonar → cmd_vel latency** — for every sonar cycle, the time from the probe receiving the cycle's
   last (16th) ``sonar`` Range to the probe receiving the next ``cmd_vel``: (a) in the real-time run of 2,
   (b) with sim + executor in lock-step. In both the executor answers each complete cycle (16 ranges +
   bumper) at once: the pipeline's own latency — DDS to the executor, encoding, policy look-up, DDS back;
   in real time its timer on ``/clock`` is only the watchdog.

4. **realistic driver** (``nomad``) — the executor with ``config/nodes/executor_nomad.yaml`` against
   :mod:`rlga_ros.nodes.fake_nomad` (per-transducer stamps 4 ms apart, ± jitter, swaps, 0.5 % dropped
   readings, ``std_msgs/Bool`` bumper): for ``--nomad-seconds`` the fraction of the driver's rings
   followed by a non-zero command before the next ring; then ``--nomad-losses`` sensor losses,
   alternately a 1 s sonar dropout and a 1 s SIGSTOP of the driver: the wall time from the probe's
   last sonar reading to its first zero Twist. CPU seconds of executor, driver and probe beside wall.

The probe's time stamps are taken when its callbacks run, so a probe that falls behind sees messages
late and close together (sub-0.1 ms minima); the probe process also shares the CPUs with the graph,
which on a machine with few cores lowers (1). In (3a) a cycle whose first cmd_vel comes one period
later was not answered by the executor (an executor that commands from a timer answers about half the
cycles one period late, with the previous cycle's state); ``within_half_period`` counts the cycles
answered in the same period.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def add_arguments(sp: argparse.ArgumentParser) -> None:
    sp.add_argument("--cycles", type=int, default=3000, help="lock-step learn graph: cycles measured")
    sp.add_argument("--warmup", type=int, default=200, help="lock-step: cycles skipped before measuring")
    sp.add_argument("--realtime-seconds", type=float, default=30.0, help="real-time run: wall seconds measured")
    sp.add_argument("--latency-cycles", type=int, default=2000, help="lock-step execute graph: cycles measured")
    sp.add_argument(
        "--policy",
        default=None,
        metavar="DIR",
        help="policy for the execute graphs (default: a headless run learns one first, ~5 s)",
    )
    sp.add_argument("--seed", type=int, default=1, help="run seed of the learn graph (and of the policy)")
    sp.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: env or derived)")
    sp.add_argument(
        "--nomad-seconds",
        type=float,
        default=60.0,
        help="realistic driver: wall seconds [s] over which the rings driven are counted",
    )
    sp.add_argument(
        "--nomad-losses",
        type=int,
        default=20,
        help="realistic driver: sensor losses (alternately 1 s dropout, 1 s SIGSTOP) timed",
    )
    sp.add_argument(
        "--skip",
        action="append",
        default=[],
        choices=["throughput", "realtime", "lockstep-latency", "nomad"],
        help="leave out a measurement (repeatable)",
    )
    sp.add_argument(
        "--only",
        choices=["throughput", "realtime", "lockstep-latency", "nomad"],
        default=None,
        help="run only this measurement",
    )
    sp.add_argument(
        "--sonar-layouts",
        default="single_topic,scan",
        metavar="L1,L2",
        help="lock-step learn graph: sonar layouts measured, each its own graph (single_topic: 16 "
        "Range messages per cycle; scan: one LaserScan; per_topic) (default: %(default)s)",
    )
    sp.add_argument(
        "--profile",
        default=None,
        metavar="DIR",
        help="cProfile every node's spin loop (RLGA_PROFILE=DIR, nodes/spinning.py) and print where each "
        "process's main-thread time goes per cycle (the profiler slows the graph: compare CPU without it)",
    )
    sp.add_argument("--json", default=None, metavar="FILE", help="also write the figures to this JSON file")
    sp.add_argument("--verbose", action="store_true", help="show every node's output")


def _pct(x, qs=(50, 99)) -> dict:
    x = np.asarray(x, dtype=float)
    if not len(x):
        return {f"p{q}": None for q in qs} | {"max": None, "n": 0}
    return {f"p{q}": float(np.percentile(x, q)) for q in qs} | {"max": float(x.max()), "n": int(len(x))}


def _pct_ms(seconds, qs=(50, 99)) -> dict:
    """:func:`_pct` of durations in seconds, reported in milliseconds (the count stays a count)."""
    return {k: (v * 1e3 if isinstance(v, float) else v) for k, v in _pct(seconds, qs).items()}


def latencies(cycles: list[tuple[int, int]], cmds: list[int]) -> np.ndarray:
    """Per completed cycle: seconds from its 16th Range to the first cmd_vel received after it (cycles
    with no cmd_vel before the next cycle completed are left out and counted by the caller)."""
    cm = np.asarray(cmds, dtype=np.int64)
    t = np.asarray([tc for _, tc in cycles], dtype=np.int64)
    if not len(t) or not len(cm):
        return np.zeros(0)
    idx = np.searchsorted(cm, t, side="right")
    out = []
    for i, (tc, j) in enumerate(zip(t, idx)):
        if j >= len(cm):
            break
        nxt = t[i + 1] if i + 1 < len(t) else None
        if nxt is not None and cm[j] > nxt:
            continue
        out.append((cm[j] - tc) * 1e-9)
    return np.asarray(out)


def _launch_args(argv: list[str]):
    from . import launcher

    p = argparse.ArgumentParser()
    launcher.add_arguments(p)
    return p.parse_args(argv)


def _policy(args, tmp: Path) -> Path:
    if args.policy:
        return Path(args.policy)
    from .core.config import load_learning_config, task_preset
    from .core.learning import build_run

    print("[bench-graph] learning a policy for the execute graphs (headless, as `rlga learn`) ...", flush=True)
    run = build_run(load_learning_config([task_preset("wall_following"), "manual"], {}), args.seed)
    run.run()
    return run.save(tmp / "policy")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a live process (``/proc/PID/stat``), NaN if it is gone."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds of a live process per thread kind: ``main`` (the Python thread that spins the
    executor and runs every callback) and the others by name (FastDDS's receive/event threads, ...)."""
    out: dict[str, float] = {}
    tck = os.sysconf("SC_CLK_TCK")
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            head, f = Path(f"/proc/{pid}/task/{tid}/stat").read_text().rsplit(")", 1)
            f = f.split()
        except (OSError, ValueError):
            continue
        name = "main" if int(tid) == pid else head.split("(", 1)[1].rstrip("0123456789.-#") or "thread"
        out[name] = out.get(name, 0.0) + (int(f[11]) + int(f[12])) / tck
    return out


def _driver_stats(log: Path) -> dict:
    lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.startswith("FAKE_NOMAD_STATS ")]
    return json.loads(lines[-1].split(" ", 1)[1]) if lines else {}


def measure_nomad(args, policy: Path, tmp: Path, dom: list[str], out, env: dict) -> dict:
    """Measurement 4 (module docstring): rings driven and zero-Twist latency after sensor loss."""
    import signal
    import subprocess

    from . import launcher
    from .core.paths import config_dir
    from .nodes.bench_probe import NomadProbe

    probe = NomadProbe()
    cmds, sonar = probe.cmds, probe.sonar
    log = tmp / "fake_nomad.log"
    with open(log, "wb") as f:
        drv = subprocess.Popen(
            [sys.executable, "-m", "rlga_ros.nodes.fake_nomad", "--seed", str(args.seed)],
            env=env,
            stdout=f,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    res: dict = {}
    try:
        la = _launch_args(
            [
                "execute-external",
                "--policy",
                str(policy),
                "--params-file",
                str(config_dir() / "nodes" / "executor_nomad.yaml"),
                "--remap",
                "cmd_vel:=/nomad/cmd_vel",
                *dom,
            ]
        )
        with launcher.graph(la, out) as (children, _):
            exe = children[0].proc.pid

            def spin(done, timeout):
                end = time.monotonic() + timeout
                while not done() and time.monotonic() < end:
                    if drv.poll() is not None or children[0].proc.poll() is not None:
                        raise RuntimeError("the fake driver or the executor exited during the measurement")
                    probe.spin_once(0.02)

            spin(lambda: sum(n for _, n in cmds) >= 5 and "FAKE_NOMAD_STATS" in log.read_text(errors="replace"), 60)
            spin(lambda: False, 2.2)  # a stats line after the start
            s0, w0, p0 = _driver_stats(log), time.perf_counter(), time.process_time()
            cpu0 = (_cpu_s(exe), _cpu_s(drv.pid))
            spin(lambda: False, args.nomad_seconds)
            s1, w1, p1 = _driver_stats(log), time.perf_counter(), time.process_time()
            cpu1 = (_cpu_s(exe), _cpu_s(drv.pid))
            rings = s1["rings"] - s0["rings"]
            driven = s1["rings_driven"] - s0["rings_driven"]
            res["nomad_driving"] = {
                "wall_s": w1 - w0,
                "rings": rings,
                "rings_driven": driven,
                "fraction": driven / rings if rings else None,
                "readings_dropped": s1["readings_dropped"] - s0["readings_dropped"],
                "rings_incomplete": rings - (s1["rings_complete"] - s0["rings_complete"]),
                "distance_m": s1["distance_m"] - s0["distance_m"],
                "cpu_s": {"executor": cpu1[0] - cpu0[0], "driver": cpu1[1] - cpu0[1], "probe": p1 - p0},
            }
            lat = {"dropout": [], "sigstop": []}
            cpu0, w0, p0 = (_cpu_s(exe), _cpu_s(drv.pid)), time.perf_counter(), time.process_time()
            for k in range(args.nomad_losses):
                kind = "dropout" if k % 2 == 0 else "sigstop"
                t0 = time.monotonic()
                spin(lambda: sum(1 for t, n in cmds if t > t0 and n) >= 3, 30)  # driving
                t0 = time.monotonic()
                if kind == "dropout":
                    probe.fault("dropout 1.0")
                else:
                    os.kill(drv.pid, signal.SIGSTOP)
                try:
                    spin(lambda: any(t > t0 and not n for t, n in cmds), 10)
                    if kind == "sigstop":
                        spin(lambda: False, max(0.0, t0 + 1.0 - time.monotonic()))
                finally:
                    if kind == "sigstop":
                        os.kill(drv.pid, signal.SIGCONT)
                tz = next((t for t, n in cmds if t > t0 and not n), None)
                before = [t for t in sonar if t < (tz or 0)]
                if tz is not None and before:
                    lat[kind].append(tz - before[-1])
            cpu1, w1, p1 = (_cpu_s(exe), _cpu_s(drv.pid)), time.perf_counter(), time.process_time()
            both = lat["dropout"] + lat["sigstop"]
            res["nomad_loss"] = {
                "losses": args.nomad_losses,
                "zero_twists": len(both),
                "ms": _pct_ms(both, (50, 99)),
                "dropout_ms": _pct_ms(lat["dropout"], (50, 99)),
                "sigstop_ms": _pct_ms(lat["sigstop"], (50, 99)),
                "wall_s": w1 - w0,
                "cpu_s": {"executor": cpu1[0] - cpu0[0], "driver": cpu1[1] - cpu0[1], "probe": p1 - p0},
            }
    finally:
        if drv.poll() is None:
            os.killpg(drv.pid, signal.SIGINT)
            try:
                drv.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(drv.pid, signal.SIGKILL)
                drv.wait()
        probe.close()
    return res


#: where a profiled function's own time goes: the first (substring of its file or name, category) that matches
_CATEGORIES = (
    ("_rclpy_pybind11.publish", "rclpy C: publish (serialise + DDS write)"),
    ("_rclpy_pybind11.spin_once", "rclpy C: executor (take, convert to Python, DDS)"),
    ("rclpy", "rclpy Python (executor, timers, ...)"),
    ("/msg/_", "message classes (construct, field setters)"),
    ("/srv/_", "message classes (construct, field setters)"),
    ("builtin_interfaces", "message classes (construct, field setters)"),
    ("rlga_ros/nodes/diagnostics", "diagnostics"),
    ("rlga_ros/nodes/markers", "markers"),
    ("rlga_ros/nodes", "node shells (wire, parameters, callbacks)"),
    ("rlga_ros/core/cycles", "cycle assembly"),
    ("rlga_ros/core/contract", "cycle assembly"),
    ("rlga_ros/core/wire", "node shells (wire, parameters, callbacks)"),
    ("rlga_ros/core/cdr", "reading messages from their bytes (core/cdr.py)"),
    ("rlga_ros/progress", "progress line"),
    ("rlga_ros/core", "core (sim, SOM, learner, checks)"),
    ("pymunk", "core (sim, SOM, learner, checks)"),
    ("numpy", "numpy"),
)


def profile_summary(files: list[Path], cycles: int, top: int = 12) -> list[tuple[str, float]]:
    """Own (not cumulative) time of a node's profile in ms per cycle: by category, then the top functions."""
    import pstats

    st = pstats.Stats(*[str(f) for f in files])
    cats: dict[str, float] = {}
    funcs = []
    for (fn, line, name), (_cc, _nc, tt, _ct, _callers) in st.stats.items():
        where = f"{fn}:{name}"
        cat = next((c for key, c in _CATEGORIES if key in where), "other Python / builtins")
        cats[cat] = cats.get(cat, 0.0) + tt
        short = fn.split("site-packages/")[-1].split("rlga_ros/", 1)[-1] if fn != "~" else ""
        funcs.append((tt, f"{short}:{line}({name})" if short else name))
    total = sum(cats.values())
    n = max(1, cycles)
    rows = [("total under cProfile", 1e3 * total / n)]
    warm = sum(v[3] for k, v in st.stats.items() if k[2] == "_warm_up")  # the learner's, before cycle 1
    if warm:
        rows.append(("  of it once before the first cycle (learner _warm_up: numba import, cache)", 1e3 * warm / n))
    rows += [(f"[{c}]", 1e3 * v / n) for c, v in sorted(cats.items(), key=lambda kv: -kv[1])]
    rows += [(f"  {w}", 1e3 * tt / n) for tt, w in sorted(funcs, reverse=True)[:top]]
    return rows


def _throughput(args, tmp: Path, dom: list[str], out, layout: str, period: float) -> dict:
    """(1) for one sonar layout: cycles/s of the lock-step learn graph, and the graph's CPU seconds."""
    from . import launcher
    from .nodes.bench_probe import Probe

    n_total = args.warmup + args.cycles
    prof_dir = Path(args.profile) / layout if args.profile else None
    budget = n_total * period / 60.0 * 3 + 10.0  # never the end of learning
    params = tmp / f"learn-{layout}.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    save_every_s: 0.0\n"
        f"    sonar_layout: {layout}\n"
        f"    convergence:\n      budget_minutes: {budget}\n"
    )
    print(
        f"[bench-graph] 1/3 lock-step learn graph, sonar {layout}: {args.warmup} + {args.cycles} cycles ...", flush=True
    )
    probe = Probe("lockstep", sonar=False, cmd_vel=False)
    cpu: dict[str, float] = {}
    threads: dict[str, dict[str, float]] = {}
    try:
        la = _launch_args(
            [
                "learn",
                "--mode",
                "lockstep",
                "--seed",
                str(args.seed),
                "--params-file",
                str(params),
                "--out",
                str(tmp / f"learn-{layout}"),
                *dom,
            ]
        )
        if prof_dir is not None:
            os.environ["RLGA_PROFILE"] = str(prof_dir)  # launch_env copies it to the nodes
        with launcher.graph(la, out) as (children, _):
            probe.spin_until(lambda: len(probe.clock) > args.warmup, children, 60 + args.warmup / 20)
            c0 = {ch.name: _cpu_s(ch.proc.pid) for ch in children}
            t0 = {ch.name: _thread_cpu_s(ch.proc.pid) for ch in children}
            probe.spin_until(lambda: len(probe.clock) > n_total, children, 60 + n_total / 20)
            cpu = {ch.name: _cpu_s(ch.proc.pid) - c0[ch.name] for ch in children}
            t1 = {ch.name: _thread_cpu_s(ch.proc.pid) for ch in children}
            threads = {
                n: {k: round(v - t0[n].get(k, 0.0), 3) for k, v in sorted(t1[n].items(), key=lambda kv: -kv[1])}
                for n in t1
            }
    finally:
        os.environ.pop("RLGA_PROFILE", None)
        probe.close()
    t = [tc for _, tc in probe.clock]
    if len(t) <= n_total:
        return {"layout": layout, "error": f"only {len(t)} cycles seen"}
    dt = (t[n_total] - t[args.warmup]) * 1e-9
    per = np.diff(t[args.warmup : n_total + 1]) * 1e-9
    total = sum(cpu.values())
    profile = {}
    if prof_dir is not None:  # the nodes wrote their profiles when they stopped
        for name in cpu:
            files = sorted(prof_dir.glob(f"{name}-*.prof"))
            if files:
                profile[name] = profile_summary(files, len(t))
    return {
        "profile": profile,
        "layout": layout,
        "cycles": args.cycles,
        "seconds": dt,
        "cycles_per_s": args.cycles / dt,
        "cycle_ms": _pct_ms(per),
        "cpu_s": cpu,
        "cpu_s_total": total,
        "cpu_s_threads": threads,
        "cpu_ms_per_cycle": 1e3 * total / args.cycles,
        "cycles_per_cpu_s": args.cycles / total if total else None,
    }


def measure(args, cmdline: str) -> dict:
    from . import launcher
    from .core.simulator import RobotConfig
    from .demo import ALERT

    period = RobotConfig.control_period  # the graphs run on the nodes' defaults (no file sets robot.*)
    env = launcher.launch_env(args.domain_id)
    domain = int(env["ROS_DOMAIN_ID"])
    from . import dds_env

    dds_env.localhost_env(os.environ)  # this process's own participant: loopback only, as the graph's
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    out = sys.stdout if args.verbose else launcher.FilteredOutput(lambda _n, rest: bool(ALERT.search(rest)))
    res: dict = {
        "command": cmdline,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "default (rmw_fastrtps_cpp)"),
            "executor": os.environ.get("RLGA_EXECUTOR", "events"),
            "ros_domain_id": domain,
        },
    }
    if args.only:
        args.skip = [k for k in ("throughput", "realtime", "lockstep-latency", "nomad") if k != args.only]
    bad = [x for x in args.sonar_layouts.split(",") if x not in ("single_topic", "per_topic", "scan")]
    if bad:
        from .core.errors import UsageError

        raise UsageError(f"--sonar-layouts: {', '.join(bad)} not among single_topic, per_topic, scan")
    from .nodes import bench_probe

    bench_probe.init(domain)
    try:
        with tempfile.TemporaryDirectory(prefix="rlga-bench-graph-") as tmpd:
            tmp = Path(tmpd)
            dom = ["--domain-id", str(domain)]
            if "throughput" not in args.skip:
                for layout in args.sonar_layouts.split(","):
                    key = "lockstep_throughput" + ("" if layout == "single_topic" else f"_{layout}")
                    res[key] = _throughput(args, tmp, dom, out, layout, period)
            policy = _policy(args, tmp) if {"realtime", "lockstep-latency", "nomad"} - set(args.skip) else None
            if "realtime" not in args.skip:
                print(f"[bench-graph] 2/3 real-time execute graph for {args.realtime_seconds:g} s ...", flush=True)
                probe = bench_probe.Probe("realtime")
                try:
                    la = _launch_args(["execute", "--mode", "realtime", "--policy", str(policy), "--map", "test", *dom])
                    with launcher.graph(la, out) as (children, _):
                        probe.spin_until(lambda: len(probe.clock) >= 3, children, 30)  # running
                        n0, c0, m0 = len(probe.clock), len(probe.cycles), len(probe.cmds)
                        t_end = time.monotonic() + args.realtime_seconds
                        probe.spin_until(lambda: time.monotonic() > t_end, children, args.realtime_seconds + 5)
                finally:
                    probe.close()
                t = np.asarray([tc for _, tc in probe.clock[n0:]], dtype=np.int64)
                per = np.diff(t) * 1e-9
                stamps = np.asarray([s for s, _ in probe.clock[n0:]], dtype=np.int64)
                lost = int(np.sum(np.diff(stamps) // int(period * 1e9) - 1)) if len(stamps) > 1 else 0
                cyc = probe.cycles[c0:]
                lat = latencies(cyc, probe.cmds[m0:])
                res["realtime_period"] = {
                    "seconds": args.realtime_seconds,
                    "clock_messages": int(len(t)),
                    "clock_stamps_missed": lost,
                    "period_ms": _pct_ms(per, (1, 50, 99)),
                    "mean_period_ms": float(per.mean() * 1e3) if len(per) else None,
                    "abs_dev_ms": _pct_ms(np.abs(per - period)),
                }
                res["latency_realtime"] = {
                    "cycles": len(cyc),
                    "cmd_vel": len(probe.cmds) - m0,
                    "answered": int(len(lat)),
                    "within_half_period": int(np.sum(lat < period / 2)),
                    "ms": _pct_ms(lat, (1, 50, 99)),
                }
            if "lockstep-latency" not in args.skip:
                print(f"[bench-graph] 3/3 lock-step execute graph: {args.latency_cycles} cycles ...", flush=True)
                probe = bench_probe.Probe("lockstep")
                try:
                    la = _launch_args(["execute", "--mode", "lockstep", "--policy", str(policy), "--map", "test", *dom])
                    with launcher.graph(la, out) as (children, _):
                        probe.spin_until(lambda: len(probe.cycles) >= 50, children, 30)
                        c0, m0 = len(probe.cycles), len(probe.cmds)
                        probe.spin_until(
                            lambda: len(probe.cycles) >= c0 + args.latency_cycles,
                            children,
                            60 + args.latency_cycles / 20,
                        )
                finally:
                    probe.close()
                cyc = probe.cycles[c0 : c0 + args.latency_cycles]
                lat = latencies(cyc, probe.cmds[m0:])
                dt = (cyc[-1][1] - cyc[0][1]) * 1e-9 if len(cyc) > 1 else float("nan")
                res["latency_lockstep"] = {
                    "cycles": len(cyc),
                    "answered": int(len(lat)),
                    "cmd_vel": len(probe.cmds) - m0,
                    "cycles_per_s": (len(cyc) - 1) / dt,
                    "ms": _pct_ms(lat, (1, 50, 99)),
                }
            if "nomad" not in args.skip:
                print(
                    f"[bench-graph] 4/4 executor + fake realistic driver: {args.nomad_seconds:g} s driving, "
                    f"{args.nomad_losses} sensor losses ...",
                    flush=True,
                )
                res.update(measure_nomad(args, policy, tmp, dom, out, env))
    finally:
        bench_probe.shutdown()
        if isinstance(out, launcher.FilteredOutput) and any(out.hidden.values()) and args.verbose:
            out.dump_hidden()
    return res


def _f(v, fmt="{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def report(res: dict) -> str:
    m = res["machine"]
    lines = [
        f"command: {res['command']}",
        f"machine: {m['cpus']} CPUs, Python {m['python']}, {m['platform']}, RMW {m['rmw']}, "
        f"rclpy executor {m['executor']}, ROS_DOMAIN_ID {m['ros_domain_id']} (localhost only)",
        "",
    ]
    for key in [k for k in res if k.startswith("lockstep_throughput")]:
        r = res[key]
        layout = r.get("layout", "single_topic")
        if "error" in r:
            lines.append(f"lock-step learn graph (sim+encoder+learner, sonar {layout}): {r['error']}")
        else:
            c = r["cycle_ms"]
            cpu = r.get("cpu_s_total")
            lines.append(
                f"lock-step learn graph (sim+encoder+learner, 3 processes, sonar {layout}): "
                f"{r['cycles_per_s']:8.0f} cycles/s wall   ({r['cycles']} cycles in {r['seconds']:.2f} s; "
                f"cycle p50 {c['p50']:.2f} ms, p99 {c['p99']:.2f} ms, max {c['max']:.1f} ms)"
            )
            if cpu:
                lines.append(
                    f"  CPU {cpu:.2f} s ("
                    + ", ".join(f"{k} {v:.2f}" for k, v in r["cpu_s"].items())
                    + f"): {r['cpu_ms_per_cycle']:.2f} ms CPU per cycle, {r['cycles_per_cpu_s']:.0f} "
                    "cycles per CPU-second"
                )
            for name, th in r.get("cpu_s_threads", {}).items():
                per = {k: 1e3 * v / r["cycles"] for k, v in th.items() if v > 0}
                lines.append(
                    f"    {name}: "
                    + ", ".join(f"{k} {v:.3f}" for k, v in per.items())
                    + " ms CPU per cycle by thread (main = executor + callbacks)"
                )
            for name, rows in r.get("profile", {}).items():
                lines.append(f"    profile {name} (main thread, ms per cycle under cProfile):")
                lines += [f"      {ms:7.3f}  {what}" for what, ms in rows]
    if "realtime_period" in res:
        r = res["realtime_period"]
        p, d = r["period_ms"], r["abs_dev_ms"]
        lines.append(
            f"real-time /clock period ({r['seconds']:g} s, {r['clock_messages']} periods, "
            f"{r['clock_stamps_missed']} stamps missed): p50 {_f(p['p50'])} ms, p99 {_f(p['p99'])} ms, "
            f"max {_f(p['max'])} ms, min(p1) {_f(p['p1'])} ms, mean {_f(r['mean_period_ms'], '{:.3f}')} ms"
        )
        lines.append(f"  |period - 300 ms|: p50 {_f(d['p50'])} ms, p99 {_f(d['p99'])} ms, max {_f(d['max'])} ms")
    if "latency_realtime" in res:
        r = res["latency_realtime"]
        x = r["ms"]
        lines.append(
            f"sonar->cmd_vel, executor real time (event-driven): p50 {_f(x['p50'])} ms, "
            f"p99 {_f(x['p99'])} ms, max {_f(x['max'])} ms, p1 {_f(x['p1'])} ms "
            f"({r['answered']} of {r['cycles']} cycles answered before the next, "
            f"{r['within_half_period']} within 150 ms; {r['cmd_vel']} cmd_vel)"
        )
    if "latency_lockstep" in res:
        r = res["latency_lockstep"]
        x = r["ms"]
        lines.append(
            f"sonar->cmd_vel, executor lock-step (answers each cycle): p50 {_f(x['p50'])} ms, "
            f"p99 {_f(x['p99'])} ms, max {_f(x['max'])} ms ({r['answered']} of {r['cycles']} cycles; "
            f"sim+executor {r['cycles_per_s']:.0f} cycles/s)"
        )
    if "nomad_driving" in res:
        r = res["nomad_driving"]
        cpu = r["cpu_s"]
        lines.append(
            f"fake realistic driver (executor_nomad.yaml): {r['rings_driven']} of {r['rings']} rings driven "
            f"({100 * (r['fraction'] or 0):.1f} %; {r['readings_dropped']} readings dropped, "
            f"{r['rings_incomplete']} rings incomplete, {r['distance_m']:.1f} m) in {r['wall_s']:.1f} s wall; "
            f"CPU {cpu['executor']:.1f} s executor, {cpu['driver']:.1f} s driver, {cpu['probe']:.1f} s probe"
        )
    if "nomad_loss" in res:
        r = res["nomad_loss"]
        x, d, g, cpu = r["ms"], r["dropout_ms"], r["sigstop_ms"], r["cpu_s"]
        lines.append(
            f"  zero Twist after sensor loss (probe's last sonar reading -> its first zero Twist, wall): "
            f"p50 {_f(x['p50'], '{:.0f}')} ms, p99 {_f(x['p99'], '{:.0f}')} ms, max {_f(x['max'], '{:.0f}')} ms "
            f"({r['zero_twists']} of {r['losses']} losses; dropout p99 {_f(d['p99'], '{:.0f}')} ms, "
            f"SIGSTOP p99 {_f(g['p99'], '{:.0f}')} ms) in {r['wall_s']:.1f} s wall; CPU "
            f"{cpu['executor']:.1f} s executor, {cpu['driver']:.1f} s driver, {cpu['probe']:.1f} s probe"
        )
    return "\n".join(lines)


def main(args, argv: list[str] | None = None) -> int:
    cmdline = "rlga " + shlex.join(argv if argv is not None else sys.argv[1:])
    print(f"command: {cmdline}", flush=True)
    try:
        res = measure(args, cmdline)
    except RuntimeError as e:
        print(f"rlga bench-graph: error: {e}", file=sys.stderr)
        return 1
    print()
    print(report(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
        print(f"\njson: {args.json}")
    return 0
