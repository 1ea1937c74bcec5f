"""``rlga bench``: how many control steps per second each stage of the headless loop sustains.

Three parts, CPU time beside wall time everywhere (this machine's wall time varies a lot):

- stages, one call each per control step: sonar ring (16 cones), the whole simulator step (pymunk
  sub-steps + sonar + bumper), state encoding, reinforcement, TTD(λ,m) update — for the pymunk
  reference and, where numba is installed, for the compiled kernels (timed inside a compiled loop, as
  the rollout calls them), plus greedy judging rollouts (``convergence.rollouts``) of both backends;
- the whole learning loop *with* its convergence checks (RL-GA and TTD, ``--loop-steps`` robot steps),
  split into simulator, sonar, SOM, learner and checks, and end to end, for each judge backend; and the
  compiled learning loop (``learning.backend: compiled``) with its checks, split into kernel,
  per-generation Python and checks, ``--repeats`` runs of ``--compiled-loop-steps`` robot steps each
  (medians, with min and max);
- the numba JIT: compile time in a fresh process with an empty cache, and the load time from the
  cache (``cache=True``) in a second one.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np


class _Clock:
    """Wall and CPU seconds of a block (``with clock: ...``), summed over uses."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    def __enter__(self):
        self._w, self._c = time.perf_counter(), time.process_time()

    def __exit__(self, *exc):
        self.wall += time.perf_counter() - self._w
        self.cpu += time.process_time() - self._c


def _rate(fn, n: int) -> dict:
    fn()  # warm up
    c = _Clock()
    with c:
        for _ in range(n):
            fn()
    return {"steps_per_second": n / max(c.cpu, 1e-12), "wall_steps_per_second": n / max(c.wall, 1e-12)}


def _pymunk_stages(steps: int) -> dict:
    from .core.actions import ActionSet
    from .core.config import LearningConfig
    from .core.learning import resolve_som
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
    k = iter(range(10**12))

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
    return {
        "sonar_ring": _rate(lambda: sim.sonar.measure(sim.pose, rng), steps),
        "simulator_step": _rate(sim_step, steps),
        "encode": _rate(lambda: enc.encode(frame.ranges), steps),
        "reinforcement": _rate(lambda: task.reinforcement(frame), steps),
        "ttd_update": _rate(lambda: ttd.observe(int(st[next(k) & 4095]), 1, -1.0, int(st[7])), steps),
    }


def _compiled_stages(steps: int) -> dict:
    """The kernels timed inside compiled loops (their per-call cost inside a rollout)."""
    from .core import compiled as C
    from .core import kernels as K
    from .core.actions import ActionSet
    from .core.config import LearningConfig
    from .core.learning import resolve_som
    from .core.maps import load_map
    from .core.som import StateEncoder
    from .core.tasks import make_task

    cfg = LearningConfig()
    world = load_map("training")
    enc = StateEncoder.load(resolve_som(cfg.som))
    acts = ActionSet()
    j = C.CompiledJudge(world, enc, make_task("wall_following", world, cfg), acts, cfg.robot, cfg.sonar)
    p = world.starts[0]
    out = np.empty(16)
    starts = np.array([[s.x, s.y, s.theta] for s in world.starts])
    ang = np.asarray(acts.angular_speeds)

    def timed(fn, *args):
        fn(10, *args)
        c = _Clock()
        with c:
            fn(steps, *args)
        return {"steps_per_second": steps / max(c.cpu, 1e-12), "wall_steps_per_second": steps / max(c.wall, 1e-12)}

    st = np.array([p.x, p.y, p.theta, 0.0, 0.0, 0.0])
    return {
        "sonar_ring": timed(K.bench_sonar, j.seg, j.rays, j.fp, j.ip, p.x, p.y, p.theta, out),
        "simulator_step": timed(
            K.bench_simulator, j.seg, j.rays, j.fp, j.ip, st, np.zeros((8, 2)), np.zeros(8), ang, starts, out
        ),
        "encode": timed(K.bench_som, np.full(16, 1.0), j.sel, j.m1, j.c1, j.table, j.fp, j.ip),
    }


def _judge_policy():
    """A fixed greedy table for the rollout benchmark: the reactive wall follower distilled into a state →
    action table in the test map (no saved run needed; its runs last ~100-300 steps before a failure,
    so the figure includes the per-run set-up cost)."""
    from .core.actions import ActionSet
    from .core.config import LearningConfig
    from .core.env import ControlEnv
    from .core.learning import resolve_som
    from .core.maps import load_map
    from .core.protocol import Act, Teleport
    from .core.reactive import ReactiveWallFollower
    from .core.simulator import Simulator
    from .core.som import StateEncoder
    from .core.tasks import make_task

    cfg, acts = LearningConfig(), ActionSet()
    enc = StateEncoder.load(resolve_som(cfg.som))
    world = load_map(cfg.convergence.test_map)
    task = make_task(cfg.task, world, cfg)
    counts = np.zeros((enc.n_states, acts.n))
    follower = ReactiveWallFollower(acts)
    for i, start in enumerate(world.starts):
        env = ControlEnv(Simulator(world, seed=i), enc, task, acts)
        obs = env.apply(Teleport(start))
        for _ in range(400):
            a = int(follower(obs))
            counts[obs.state, a] += 1
            obs = env.apply(Act(a))
    return counts.argmax(axis=1), cfg, enc, world, task, acts


def _rollouts(steps: int, backends: list[str]) -> dict:
    """Greedy judging runs (as the convergence check makes them), steps/s of each backend."""
    from .core.evaluation import Rollouts

    policy, cfg, enc, world, task, acts = _judge_policy()
    out = {}
    for b in backends:
        r = Rollouts(world, enc, task, acts, cfg.robot, cfg.sonar, b)
        r.run(policy, world.starts[0], 1, 10)
        c, n, k = _Clock(), 0, 0
        with c:
            while n < steps:
                n += r.run(policy, world.starts[k % len(world.starts)], 10_000 + k, cfg.convergence.steps).steps
                k += 1
        out[b] = {"steps_per_second": n / c.cpu, "wall_steps_per_second": n / c.wall, "steps": n, "runs": k}
    return out


def _loop(algo: str, backend: str, robot_steps: int, seed: int, split: bool) -> dict:
    """One learning run with its convergence checks for ``robot_steps`` robot steps (or until it
    converges). ``split``: time the stages (wrappers add ~1 µs a call); else end to end only."""
    import dataclasses

    from .core.config import ConvergenceParams, LearningConfig
    from .core.learning import build_run

    cfg = LearningConfig(algo=algo)
    cfg = dataclasses.replace(
        cfg,
        convergence=dataclasses.replace(
            cfg.convergence, rollouts=backend, budget_minutes=robot_steps * cfg.robot.control_period / 60.0
        ),
    )
    assert isinstance(cfg.convergence, ConvergenceParams)
    run = build_run(cfg, seed)
    env = run.make_env()
    sess = run.session
    clocks = {k: _Clock() for k in ("simulator", "sonar", "som", "checks")}
    if split:

        def wrap(obj, name, clock):
            f = getattr(obj, name)

            def timed(*a, **kw):
                with clock:
                    return f(*a, **kw)

            setattr(obj, name, timed)

        in_check = [False]
        wrap(env.sim, "step", clocks["simulator"])
        wrap(env.sim, "teleport", clocks["simulator"])
        wrap(env.sim.sonar, "measure_xyt", clocks["sonar"])
        enc_f = env.encoder.encode

        def enc_timed(r):
            if in_check[0]:
                return enc_f(r)
            with clocks["som"]:
                return enc_f(r)

        env.encoder.encode = enc_timed
        chk = sess.check

        def check_timed(policy):
            in_check[0] = True
            try:
                with clocks["checks"]:
                    return chk(policy)
            finally:
                in_check[0] = False

        sess.check = check_timed
    total = _Clock()
    check_steps = [0]
    orig = sess.check

    def counting(policy):
        res = orig(policy)
        # simulator steps the check made: the runs before the returned one passed all their steps
        check_steps[0] += res.steps + (res.extra.get("runs", 1) - 1) * cfg.convergence.steps
        return res

    sess.check = counting
    with total:
        sess.run(env)
    if split:
        env.encoder.encode = enc_f
    n = sess.robot_steps
    out = {
        "robot_steps": n,
        "check_steps": check_steps[0],
        "checks": len(sess.checks),
        "converged": sess.converged,
        "cpu_seconds": total.cpu,
        "wall_seconds": total.wall,
        "steps_per_second": n / total.cpu,
        "wall_steps_per_second": n / total.wall,
        "all_sim_steps_per_second": (n + check_steps[0]) / total.cpu,
    }
    if split:
        sim_only = clocks["simulator"].cpu - clocks["sonar"].cpu
        stage = {
            "simulator (physics, bumper)": sim_only,
            "sonar": clocks["sonar"].cpu,
            "som": clocks["som"].cpu,
            "checks": clocks["checks"].cpu,
        }
        stage["learner + glue"] = total.cpu - sum(stage.values())
        out["stage_cpu_seconds"] = stage
        out["stage_us_per_robot_step"] = {k: 1e6 * v / n for k, v in stage.items()}
    return out


def _compiled_loop(algo: str, robot_steps: int, seed: int) -> dict:
    """The compiled learning loop (``learning.backend: compiled``) with its convergence checks (compiled
    judge) for ``robot_steps`` robot steps or until it converges; split into the kernel (training
    simulator + learner), the per-generation Python (mutable mask with χ, genetic operators, restarts)
    and the checks (each a Python call around the judge's kernels: their wrappers cost nothing measurable)."""
    import dataclasses

    from .core.config import LearningConfig
    from .core.learning import build_run

    def make(steps):
        cfg = LearningConfig(algo=algo)
        cfg = dataclasses.replace(
            cfg,
            learning=dataclasses.replace(cfg.learning, backend="compiled"),
            convergence=dataclasses.replace(
                cfg.convergence, rollouts="compiled", budget_minutes=steps * cfg.robot.control_period / 60.0
            ),
        )
        return build_run(cfg, seed)

    make(200).run()  # load the kernels from the cache (or compile them) outside the timing
    run = make(robot_steps)
    sess = run.session
    clocks = {k: _Clock() for k in ("kernel", "per-generation Python", "checks")}
    for name, clock in (
        ("_call", "kernel"),
        ("_do_check", "checks"),
        ("_explore_begin", "per-generation Python"),
        ("_generation_end", "per-generation Python"),
        ("_restart", "per-generation Python"),
    ):
        f = getattr(sess, name)

        def timed(*a, _f=f, _c=clocks[clock], **kw):
            with _c:
                return _f(*a, **kw)

        setattr(sess, name, timed)
    total = _Clock()
    with total:
        sess.run()
    n = sess.robot_steps
    stage = {k: c.cpu for k, c in clocks.items()}
    stage["driver"] = max(total.cpu - sum(stage.values()), 0.0)
    learn_cpu = total.cpu - stage["checks"]
    learn_wall = total.wall - clocks["checks"].wall
    return {
        "robot_steps": n,
        "checks": len(sess.checks),
        "converged": sess.converged,
        "generations": run.learner.stats.generations,
        "cpu_seconds": total.cpu,
        "wall_seconds": total.wall,
        "steps_per_second": n / total.cpu,
        "wall_steps_per_second": n / total.wall,
        "learning_only": {"steps_per_second": n / learn_cpu, "wall_steps_per_second": n / learn_wall},
        "stage_cpu_seconds": stage,
        "stage_us_per_robot_step": {k: 1e6 * v / n for k, v in stage.items()},
    }


def _spread(values: list[float]) -> dict:
    """Median, min and max of a figure over repeated runs (``max/min - 1`` as the relative spread)."""
    v = sorted(values)
    return {"median": float(np.median(v)), "min": v[0], "max": v[-1], "rel_spread": v[-1] / max(v[0], 1e-12) - 1.0}


def _compiled_loop_repeats(algo: str, robot_steps: int, seed: int, repeats: int) -> dict:
    """:func:`_compiled_loop` ``repeats`` times (the same seed, so the same work each time: the spread is the
    timing's noise). The top-level figures are the medians over the runs (each stage's median on its own);
    ``spread`` has median, min and max of each rate, ``runs`` every run's own figures."""
    runs = [_compiled_loop(algo, robot_steps, seed) for _ in range(max(int(repeats), 1))]
    med = lambda get: float(np.median([get(r) for r in runs]))  # noqa: E731
    out = dict(runs[0])  # robot steps, checks, generations: the same in every run
    for key in ("cpu_seconds", "wall_seconds", "steps_per_second", "wall_steps_per_second"):
        out[key] = med(lambda r, k=key: r[k])
    out["learning_only"] = {k: med(lambda r, k=k: r["learning_only"][k]) for k in runs[0]["learning_only"]}
    for part in ("stage_cpu_seconds", "stage_us_per_robot_step"):
        out[part] = {k: med(lambda r, k=k, p=part: r[p][k]) for k in runs[0][part]}
    out["repeats"] = len(runs)
    out["spread"] = {
        "steps_per_second": _spread([r["steps_per_second"] for r in runs]),
        "wall_steps_per_second": _spread([r["wall_steps_per_second"] for r in runs]),
        "learning_only_steps_per_second": _spread([r["learning_only"]["steps_per_second"] for r in runs]),
        "learning_only_wall_steps_per_second": _spread([r["learning_only"]["wall_steps_per_second"] for r in runs]),
    }
    out["runs"] = runs
    return out


def jit_times() -> dict:
    """Seconds (wall, CPU) to compile the kernels with an empty numba cache, then to load them from it, each
    in a fresh process: the judge's (``compiled.warm_up``), then the learning loop's (``learning.
    warm_up_compiled``: two short runs, the judge's kernels already loaded), and both together."""
    code = (
        "import time;c=time.process_time();w=time.perf_counter();"
        "from rlga_ros.core import compiled, learning;compiled.warm_up();"
        "w1=time.perf_counter();c1=time.process_time();learning.warm_up_compiled();"
        "print(w1-w, c1-c, time.perf_counter()-w1, time.process_time()-c1)"
    )
    out = {}
    with tempfile.TemporaryDirectory(prefix="rlga_numba_") as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        for label in ("cold_compile", "cached_load"):
            t = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            jw, jc, lw, lc = (float(x) for x in t.stdout.split()[-4:])
            out[label] = {
                "wall_seconds": jw + lw,
                "cpu_seconds": jc + lc,
                "judge": {"wall_seconds": jw, "cpu_seconds": jc},
                "learning": {"wall_seconds": lw, "cpu_seconds": lc},
            }
    out["first_call"] = {}
    for path, call in _FIRST_CALLS.items():
        with tempfile.TemporaryDirectory(prefix="rlga_numba_") as d:
            env = dict(os.environ, NUMBA_CACHE_DIR=d)
            t = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL_CODE.format(call=call)],
                env=env, capture_output=True, text=True, check=True,
            )  # fmt: skip
            w, c = (float(x) for x in t.stdout.split()[-2:])
            out["first_call"][path] = {"wall_seconds": w, "cpu_seconds": c}
    return out


# what a user's first call of each compiled path compiles (each alone, in a fresh process with an empty
# cache, the package's imports outside the timing): a judging run; a short compiled learning run of each
# learner, checks included (so the judge's kernels too)
_FIRST_CALLS = {
    "judge (convergence.rollouts=compiled)": "compiled.warm_up()",
    "rlga learning loop (learning.backend=compiled)": "learning.warm_up_compiled(algos=('rlga',), reactive=False)",
    "ttd learning loop (learning.backend=compiled)": "learning.warm_up_compiled(algos=('ttd',), reactive=False)",
}
_FIRST_CALL_CODE = (
    "import time\nfrom rlga_ros.core import compiled, learning\nimport rlga_ros.core.evaluation\n"
    "c = time.process_time(); w = time.perf_counter()\n{call}\n"
    "print(time.perf_counter() - w, time.process_time() - c)"
)


def measure(
    steps: int = 20000,
    loop_steps: int = 20000,
    backends: list[str] | None = None,
    jit: bool = True,
    seed: int = 1,
    compiled_loop_steps: int = 20_000,
    repeats: int = 7,
) -> dict:
    """Every figure of ``rlga bench``; the compiled learning loops run ``compiled_loop_steps`` robot steps,
    ``repeats`` times each, medians and spread reported: at ~100,000 robot steps/s one 20,000-step run
    lasts 0.2 s, too short to time steadily on a shared machine. Longer runs measure other work, not the
    same work longer: the policy improves, so a check runs longer (seed 1 at 100,000 robot steps: ~20 µs of
    checks a robot step against ~4 at 20,000), hence repeats of the same run by default."""
    from .core import compiled

    backends = backends or (["pymunk", "compiled"] if compiled.HAVE_NUMBA else ["pymunk"])
    if "compiled" in backends:
        compiled.require_numba("rlga bench --backends")
    res = {
        "steps": steps,
        "loop_steps": loop_steps,
        "compiled_loop_steps": compiled_loop_steps,
        "repeats": repeats,
        "seed": seed,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "numpy": np.__version__,
        "backends": backends,
    }
    if jit and "compiled" in backends:
        res["jit"] = jit_times()
    if "compiled" in backends:
        compiled.warm_up()
    stages = {"pymunk": _pymunk_stages(steps)}
    if "compiled" in backends:
        stages["compiled"] = _compiled_stages(steps)
    res["stages"] = stages
    res["rollouts"] = _rollouts(steps, backends)
    loops = {}
    for algo in ("rlga", "ttd"):
        for b in backends:
            end_to_end = _loop(algo, b, loop_steps, seed, split=False)
            end_to_end["split"] = _loop(algo, b, loop_steps, seed, split=True)
            loops[f"{algo}/{b}"] = end_to_end
    res["loops"] = loops
    if "compiled" in backends:
        res["compiled_loops"] = {
            algo: _compiled_loop_repeats(algo, compiled_loop_steps, seed, repeats) for algo in ("rlga", "ttd")
        }
    # the figures of the earlier bench, under their old names (pymunk)
    res["steps_per_second"] = {k: v["steps_per_second"] for k, v in stages["pymunk"].items()}
    return res


def _r(d: dict) -> str:
    return f"{d['steps_per_second']:12,.0f}/s CPU {d['wall_steps_per_second']:12,.0f}/s wall"


def _range(d: dict) -> str:
    return f"{d['median']:,.0f}/s [{d['min']:,.0f}-{d['max']:,.0f}, spread {100 * d['rel_spread']:.0f} %]"


def main(args) -> int:
    backends = [b.strip() for b in (getattr(args, "backends", None) or "").split(",") if b.strip()] or None
    from .core.compiled import BACKENDS
    from .core.errors import UsageError

    for b in backends or ():
        if b not in BACKENDS:
            raise UsageError(f"--backends: {b!r} is not one of {', '.join(BACKENDS)}")
    for opt in ("repeats", "compiled_loop_steps"):
        if getattr(args, opt, 1) < 1:
            raise UsageError(f"--{opt.replace('_', '-')}: {getattr(args, opt)} is not a positive count")
    res = measure(
        args.steps,
        getattr(args, "loop_steps", 20000),
        backends,
        jit=not getattr(args, "no_jit", False),
        compiled_loop_steps=getattr(args, "compiled_loop_steps", 20_000),
        repeats=getattr(args, "repeats", 7),
    )
    print(f"rlga bench (one core, Python {res['python']}; steps/s by CPU time, then by wall time)")
    if "jit" in res:
        j = res["jit"]
        print(
            f"numba JIT: compile {j['cold_compile']['wall_seconds']:.1f} s wall / "
            f"{j['cold_compile']['cpu_seconds']:.1f} s CPU (empty cache; judge "
            f"{j['cold_compile']['judge']['cpu_seconds']:.1f} s + learning loop "
            f"{j['cold_compile']['learning']['cpu_seconds']:.1f} s CPU); load from the cache "
            f"{j['cached_load']['wall_seconds']:.2f} s wall / {j['cached_load']['cpu_seconds']:.2f} s CPU"
        )
        for path, d in j.get("first_call", {}).items():
            print(f"  first call, empty cache: {path}: {d['cpu_seconds']:.1f} s CPU, {d['wall_seconds']:.1f} s wall")
    print(f"stages ({args.steps} calls each):")
    for b, st in res["stages"].items():
        for name, d in st.items():
            print(f"  {b:<9} {name:<15} {_r(d)}  ({1e6 / d['steps_per_second']:6.1f} µs)")
    print("greedy judging rollouts (convergence checks, fresh re-tests):")
    for b, d in res["rollouts"].items():
        print(f"  {b:<9} {_r(d)}  ({d['steps']} steps in {d['runs']} runs)")
    print(
        f"whole learning loop with its convergence checks (seed {res['seed']}, up to {res['loop_steps']} "
        f"robot steps; steps/s = robot steps per second):"
    )
    for key, d in res["loops"].items():
        print(
            f"  {key:<15} {_r(d)}  {d['robot_steps']} robot steps + {d['check_steps']} check steps "
            f"({d['checks']} checks{', converged' if d['converged'] else ''}) in {d['cpu_seconds']:.1f} s CPU, "
            f"{d['wall_seconds']:.1f} s wall"
        )
        s = d["split"]["stage_us_per_robot_step"]
        print("      µs CPU per robot step: " + ", ".join(f"{k} {v:.1f}" for k, v in s.items()))
    if "compiled_loops" in res:
        print(
            f"the compiled learning loop (learning.backend=compiled) with its convergence checks (compiled "
            f"judge), up to {res['compiled_loop_steps']} robot steps, median of {res['repeats']} runs "
            f"[min-max]; learning only = the same runs without the checks' time:"
        )
        for algo, d in res["compiled_loops"].items():
            sp = d["spread"]
            print(
                f"  {algo + '/loop':<15} {_r(d)}  {d['robot_steps']} robot steps ({d['checks']} checks"
                f"{', converged' if d['converged'] else ''}, {d['generations']} generations) in "
                f"{d['cpu_seconds']:.2f} s CPU, {d['wall_seconds']:.2f} s wall"
            )
            print(
                f"      with checks:   {_range(sp['steps_per_second'])} CPU, {_range(sp['wall_steps_per_second'])} wall"
            )
            print(
                f"      learning only: {_range(sp['learning_only_steps_per_second'])} CPU, "
                f"{_range(sp['learning_only_wall_steps_per_second'])} wall"
            )
            s = d["stage_us_per_robot_step"]
            print("      µs CPU per robot step (medians): " + ", ".join(f"{k} {v:.2f}" for k, v in s.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0
