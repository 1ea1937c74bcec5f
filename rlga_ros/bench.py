"""``rlga bench``: how many control steps per second each stage of the headless loop sustains.

Stages (one call each per control step): sonar ring (16 cones), the whole simulator step (pymunk
sub-steps + sonar + bumper), state encoding, reinforcement, TTD(λ,m) update; then the complete loop
(simulator → encoder → task → learner, RL-GA and TTD) as it runs during learning, GA and all.
"""
from __future__ import annotations

import json
import platform
import time

import numpy as np


def _rate(fn, n: int) -> float:
    fn()  # warm up
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def measure(steps: int = 20000) -> dict:
    from .core.actions import ActionSet
    from .core.config import LearningConfig
    from .core.learning import build_run, resolve_som
    from .core.maps import load_map
    from .core.simulator import Simulator
    from .core.som import StateEncoder
    from .core.tasks import make_task
    from .core.ttd import TTD, init_q

    cfg = LearningConfig()
    world = load_map("training")
    sim = Simulator(world, seed=0)
    sim.reset()
    rng = np.random.default_rng(0)
    acts = ActionSet()
    ws = [acts.command(int(a)) for a in rng.integers(0, acts.n, 4096)]
    k = iter(range(10**9))

    def sim_step():
        i = next(k) & 4095
        f = sim.step(*ws[i])
        if f.bumper:
            sim.teleport(world.starts[i % len(world.starts)])

    enc = StateEncoder.load(resolve_som(cfg.som))
    frame = sim.sense()
    task = make_task("wall_following", world, cfg)
    q = init_q(enc.n_states, acts.n, rng)
    ttd = TTD(q, cfg.ttd)
    st = rng.integers(0, enc.n_states, 4096)
    rates = {
        "sonar_ring": _rate(lambda: sim.sonar.measure(sim.pose, rng), steps),
        "simulator_step": _rate(sim_step, steps),
        "encode": _rate(lambda: enc.encode(frame.ranges), steps),
        "reinforcement": _rate(lambda: task.reinforcement(frame), steps),
        "ttd_update": _rate(lambda: ttd.observe(int(st[next(k) & 4095]), 1, -1.0, int(st[7])), steps),
    }
    for algo in ("rlga", "ttd"):
        cfg_a = LearningConfig(algo=algo)
        run = build_run(cfg_a, seed=1)
        env = run.make_env()
        loop = run.learner.run()
        cmd = next(loop)
        n_act = 0
        t0 = time.perf_counter()
        while n_act < steps:
            obs = env.apply(cmd)
            n_act += type(cmd).__name__ == "Act"
            cmd = loop.send(obs)
        rates[f"full_loop_{algo}"] = steps / (time.perf_counter() - t0)
    return {"steps_per_second": rates, "steps": steps, "python": platform.python_version(),
            "machine": platform.machine(), "numpy": np.__version__}


def main(args) -> int:
    res = measure(args.steps)
    print(f"rlga bench ({args.steps} steps per stage, one core, Python {res['python']}):")
    for name, r in res["steps_per_second"].items():
        print(f"  {name:<16} {r:12,.0f} steps/s  ({1e6 / r:7.1f} µs/step)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0
