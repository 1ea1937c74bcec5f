"""How good can ANY greedy table over the SOM states be? The reactive controller, distilled into one.

Why: a learnt policy is a state → action table over the ~220 SOM states of the front + right sonars.
The hand-coded reactive wall follower (core/reactive.py) follows the walls properly in almost every
fresh run, but it reads the raw sonars and keeps one bit of memory. Drive it, record which action it
takes in which SOM state, take each state's most frequent action, and judge that table with the same
fresh-noise judge as every learnt policy. If even this distilled table fails often, no tabular learner
over these states can meet issue 8's targets, whatever the GA or TTD do: the states are the limit.

Two distillations: from the training map only (what a learner sees), and from every map it is then
judged on (an oracle: the best table the states allow there, generalisation aside). Also reported:
how often the reactive action is its state's majority action (how much the state decides the action).

    .venv/bin/python scripts/state_policy_ceiling.py --seeds 10 --json runs/ceiling.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rlga_ros.core.actions import ActionSet  # noqa: E402
from rlga_ros.core.assessment import assess, expand_maps, reactive_config  # noqa: E402
from rlga_ros.core.learning import resolve_som  # noqa: E402
from rlga_ros.core.reactive import ReactiveParams, ReactiveWallFollower  # noqa: E402
from rlga_ros.core.som import StateEncoder  # noqa: E402

COLLECT_SALT = 0x5EED  # collection runs never share noise with the judged runs (salt 0)


class Agent(ReactiveWallFollower):
    """The reactive controller run on every reading: it labels each (state, memory) cell with its wanted
    angular speed and action, and drives itself (``table is None``) or lets a table over the cells drive.

    ``memory``: ``none`` (a cell is a SOM state, as in the learner), ``prev_action`` (SOM state x the
    action taken last period) or ``latch`` (SOM state x the reactive controller's corner latch, the one
    bit of memory it keeps). The latch follows the readings whoever drives.
    """

    def __init__(
        self,
        actions,
        params,
        n_states: int,
        memory: str = "none",
        table: np.ndarray | None = None,
        prior: "Agent | None" = None,
    ):
        super().__init__(actions, params)
        self.memory, self.table = memory, table
        self.n_aux = {"none": 1, "prev_action": len(actions.angular_speeds), "latch": 2}[memory]
        self.counts = np.zeros((n_states * self.n_aux, len(actions.angular_speeds)), dtype=np.int64)
        self.wanted = np.zeros(n_states * self.n_aux)
        if prior is not None:
            self.counts += prior.counts
            self.wanted += prior.wanted
        self._straight = int(np.argmin(np.abs(self._speeds)))
        self._prev = self._straight

    def reset(self) -> None:
        super().reset()
        self._prev = self._straight

    def cell(self, state: int) -> int:
        aux = {"none": 0, "prev_action": self._prev, "latch": int(self._corner)}[self.memory]
        return state * self.n_aux + aux

    def __call__(self, obs) -> int:
        w = self.p.side * self.angular_speed(obs.frame.ranges)  # updates the latch
        c = self.cell(obs.state)
        self.wanted[c] += w
        w += self._carry
        a = int(np.argmin(np.abs(self._speeds - w)))
        self._carry = max(-self._w_max, min(self._w_max, w - self._speeds[a]))
        self.counts[c, a] += 1
        if self.table is not None:
            a = int(self.table[c])
            self._carry = 0.0  # the table drove: no dithering debt of the expert's
        self._prev = a
        return a


class NearestAction(ReactiveWallFollower):
    """The reactive controller with its wanted speed rounded to the nearest action (no carry): a
    controller that cannot dither, as a table cannot."""

    def __call__(self, obs) -> int:
        return int(np.argmin(np.abs(self._speeds - self.p.side * self.angular_speed(obs.frame.ranges))))


def distil(rec: Agent, speeds: np.ndarray, rule: str) -> np.ndarray:
    """``majority``: each cell's most frequent action; ``mean``: the action nearest the cell's mean
    wanted angular speed. Unvisited cells: the most frequent action overall."""
    n = rec.counts.sum(axis=1)
    if rule == "majority":
        table = rec.counts.argmax(axis=1)
    else:
        mean = rec.wanted / np.maximum(n, 1)
        table = np.abs(mean[:, None] - speeds[None, :]).argmin(axis=1)
    table[n == 0] = int(rec.counts.sum(axis=0).argmax())
    return table


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="fresh runs per start, collection and judging alike")
    ap.add_argument("--maps", default="training,test,eval", help="maps judged on")
    ap.add_argument("--steps", type=int, default=2000, help="steps per run (2000 = 10 robot-minutes)")
    ap.add_argument("--dagger", type=int, default=5, help="DAgger rounds after the first distillation")
    ap.add_argument(
        "--memory",
        default="none,prev_action,latch",
        help="table cells: SOM state alone (none), x previous action, x the corner latch",
    )
    ap.add_argument("--json", default=None, help="write the figures here")
    a = ap.parse_args()
    t0, c0 = time.perf_counter(), time.process_time()
    cfg = reactive_config()
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    encoder = StateEncoder.load(resolve_som(cfg.som))
    n_s = encoder.n_states
    maps = expand_maps(a.maps)
    kw = dict(encoder=encoder, cfg=cfg, actions=actions, steps=a.steps, seeds=a.seeds)
    out: dict = {"command": "scripts/state_policy_ceiling.py " + " ".join(sys.argv[1:]), "n_states": n_s}

    speeds = np.asarray(actions.angular_speeds, dtype=np.float64)

    def judged(j):
        return {"judged": {m: [p.k, p.n] for m, p in j.per_map().items()}, "judged_total": [j.total().k, j.total().n]}

    for memory in a.memory.split(","):
        for name, src in (("training-only", ["training"]), ("oracle (all judged maps)", maps)):
            key = f"{memory} / {name}"
            rec = Agent(actions, ReactiveParams(), n_s, memory)
            res = assess(rec, src, salt=COLLECT_SALT, label="reactive (collecting)", **kw)
            visited = int((rec.counts.sum(axis=1) > 0).sum())
            agree = float(rec.counts.max(axis=1).sum() / max(1, rec.counts.sum()))
            out[key] = {
                "memory": memory,
                "collected_on": src,
                "collection_steps": int(rec.counts.sum()),
                "collection_proper": [res.total().k, res.total().n],
                "cells_visited": visited,
                "cells": int(rec.counts.shape[0]),
                "majority_agreement": agree,
            }
            print(
                f"\n== memory {memory}, distilled from {', '.join(src)}: {visited}/{rec.counts.shape[0]} cells "
                f"visited in {int(rec.counts.sum())} steps; the reactive action is its cell's majority action "
                f"in {100 * agree:.1f} % of steps"
            )
            for rule in ("majority", "mean"):
                pol = Agent(actions, ReactiveParams(), n_s, memory, distil(rec, speeds, rule))
                j = assess(pol, maps, label=f"table ({rule}), memory {memory}, {name}", **kw)
                out[key][rule] = judged(j)
                print(j.table())
            d = rec  # DAgger from the mean-speed table, a.dagger rounds
            hist = []
            for k in range(a.dagger):
                d = Agent(actions, ReactiveParams(), n_s, memory, distil(d, speeds, "mean"), d)
                drv = assess(d, src, salt=COLLECT_SALT + 1 + k, label="dagger (collecting)", **kw)
                hist.append([drv.total().k, drv.total().n])
            pol = Agent(actions, ReactiveParams(), n_s, memory, distil(d, speeds, "mean"))
            j = assess(pol, maps, label=f"DAgger table ({a.dagger} rounds), memory {memory}, {name}", **kw)
            out[key]["dagger"] = dict(
                judged(j),
                rounds=a.dagger,
                collection_proper_per_round=hist,
                cells_visited=int((d.counts.sum(axis=1) > 0).sum()),
            )
            print(f"DAgger rounds (table-driven collection runs proper): {hist}")
            print(j.table())
    near = assess(NearestAction(actions, ReactiveParams()), maps, label="reactive, nearest action (no dither)", **kw)
    out["reactive_nearest_action"] = {
        "judged": {m: [p.k, p.n] for m, p in near.per_map().items()},
        "judged_total": [near.total().k, near.total().n],
    }
    print(near.table())
    react = assess(ReactiveWallFollower(actions, ReactiveParams()), maps, label="reactive (raw sonars + memory)", **kw)
    out["reactive"] = {
        "judged": {m: [p.k, p.n] for m, p in react.per_map().items()},
        "judged_total": [react.total().k, react.total().n],
    }
    print("\n== the reactive controller itself, same runs")
    print(react.table())
    out["wall_seconds"], out["cpu_seconds"] = time.perf_counter() - t0, time.process_time() - c0
    print(f"\nwall {out['wall_seconds']:.0f} s, CPU {out['cpu_seconds']:.0f} s")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
