"""``rlga bench-record``: a long recorded lock-step learning run, and how many messages the bag lost.

    rlga bench-record [--seed 5] [--budget-minutes 60] [--work /tmp/rlga-bench-record] [--compress] [--json F]

Runs ``rlga launch learn --record`` with ``convergence.budget_minutes`` and ``check_every_steps`` =
100000 (no convergence check, so the run lasts the whole budget: 60 robot-minutes ≈ 12,900 cycles),
then compares what the graph published (cycles and steps from ``metrics.json``) with the bag, topic by
topic, as ``test_recorded_learn_run_has_every_message`` does at 2 robot-minutes. Exit 0 iff nothing was
lost. Not a test (≈ 75 s wall). See docs/BAGS.md.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from . import procs
from .core import exit_codes as ec


def add_arguments(sp: argparse.ArgumentParser) -> None:
    sp.add_argument("--seed", type=int, default=5, help="run seed of the recorded learning run")
    sp.add_argument("--budget-minutes", type=float, default=60.0, help="robot-minutes (60 ≈ 12,900 cycles)")
    sp.add_argument("--work", default="/tmp/rlga-bench-record", help="directory for params, artefacts, bag (replaced)")
    sp.add_argument("--compress", action="store_true", help="record with zstd-compressed mcap chunks")
    sp.add_argument("--json", default=None, help="write the figures here")


def main(args) -> int:
    from .bags import bag_info, lost_in_run

    work = Path(args.work)
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    params = work / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    convergence:\n"
        f"      budget_minutes: {args.budget_minutes}\n      check_every_steps: 100000\n"
    )
    cmd = [
        sys.executable,
        "-m",
        "rlga_ros.cli",
        "launch",
        "learn",
        "--seed",
        str(args.seed),
        "--params-file",
        str(params),
        "--out",
        str(work / "out"),
        "--record",
        str(work / "bag"),
    ]
    if args.compress:
        cmd.append("--record-compress")
    print("running: " + " ".join(cmd[2:]), flush=True)
    t0 = time.perf_counter()
    with open(work / "launch.log", "wb") as log:
        # the launcher dies with us (and its nodes with it), but stays in our process group for Ctrl-C
        code = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, preexec_fn=procs.die_with_parent()).returncode
    wall = time.perf_counter() - t0
    text = (work / "launch.log").read_text(errors="replace")
    if code not in (ec.OK, ec.NOT_CONVERGED):  # the learner's verdict either way; anything else failed
        print(
            text[-3000:] + f"\nrlga bench-record: the launch failed (exit {code}), log {work / 'launch.log'}",
            file=sys.stderr,
        )
        return 1
    metrics = json.loads((work / "out" / "metrics.json").read_text())
    cycles, steps = metrics["ros"]["cycles"], metrics["learning_steps"]
    table = lost_in_run(work / "bag", cycles, steps)
    info = bag_info(work / "bag")
    rec_line = next((ln for ln in text.splitlines() if "received messages written" in ln), "")
    lost = sum(v["published"] - v["recorded"] for v in table.values())
    print(
        f"{cycles} cycles ({steps} steps) in {wall:.1f} s wall ({cycles / wall:.0f} cycles/s overall); "
        f"bag: {info['messages']} messages, {info['size'] / 2**20:.1f} MiB"
    )
    print(rec_line.strip())
    for t, v in table.items():
        print(
            f"  {t:14s} published {v['published']:7d}  recorded {v['recorded']:7d}  "
            f"lost {v['published'] - v['recorded']}"
        )
    print(f"lost in total: {lost}")
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "cycles": cycles,
                    "steps": steps,
                    "wall_s": wall,
                    "messages": info["messages"],
                    "size": info["size"],
                    "topics": table,
                    "lost": lost,
                    "recorder": rec_line.strip(),
                },
                indent=2,
            )
            + "\n"
        )
    return 0 if lost == 0 else 1
