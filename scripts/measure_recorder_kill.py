"""Measure what a recorder killed with SIGKILL loses: a flat-out lock-step learn run (seed 5) recorded,
the recorder killed after SECONDS of learning, `rlga bag repair`, then cycles in the bag vs cycles run.

    ROS_DOMAIN_ID=22 .venv/bin/python scripts/measure_recorder_kill.py mcap|sqlite3 SECONDS

The count is an upper bound: the learner goes on answering until the launcher has stopped it after the
kill, and those cycles count as lost too (docs/BAGS.md, "Crash tolerance"). Work dir:
/tmp/rlga-recorder-kill/<storage>.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
import ros_helpers  # noqa: E402

from rlga_ros import bags  # noqa: E402


def main(storage: str, wait_s: float) -> dict:
    work = Path(f"/tmp/rlga-recorder-kill/{storage}")
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    params = (
        "/**:\n  ros__parameters:\n    save_every_s: 0.0\n    convergence:\n"
        "      budget_minutes: 600.0\n      check_every_steps: 100000\n"
    )
    domain = int(os.environ.get("ROS_DOMAIN_ID", "22"))
    extra = ["--record-storage", storage, "--domain-id", str(domain)]
    proc = ros_helpers.start_recorded_learn(work, domain, params, seed=5, args=extra)
    if not ros_helpers.wait_for_log(proc, "graph ready: sending the first command", 120):
        raise SystemExit(f"the graph did not start; see {work / 'launch.log'}")
    time.sleep(wait_s)
    rec = next(
        p
        for p in ros_helpers.descendants(proc.pid)
        if b"rlga_ros.nodes.recorder_node" in Path(f"/proc/{p}/cmdline").read_bytes()
    )
    os.kill(rec, signal.SIGKILL)
    rc = proc.wait(120)
    m = json.loads((work / "out" / "metrics.json").read_text())
    res = bags.repair(work / "bag")
    per, _ = bags.recorded_keys(work / "bag")
    recorded = len({k for k in per.get("/clock", ()) if k > 0})
    cycles, wall = m["ros"]["cycles"], m["wall_seconds"]
    return {
        "storage": storage,
        "launcher_exit": rc,
        "cycles_run": cycles,
        "cycles_in_bag": recorded,
        "lost_cycles_at_most": cycles - recorded,
        "cycles_per_s": round(cycles / wall),
        "lost_seconds_at_most": round((cycles - recorded) / (cycles / wall), 3),
        "messages_kept": res["messages"],
        "tail_bytes_dropped": res["unreadable_tail_bytes"],
    }


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], float(sys.argv[2]))))
