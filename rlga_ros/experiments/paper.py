"""The paper's experiments (Table I, Figs. 4, 5/6, 7, 9, section III.B), each ``exp_<name>(args, out, log)``
returning its timing; what they learn comes from :mod:`.runs`, what they print from :mod:`.stats`/:mod:`.figures`."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np

from ..backends import from_args as _backend
from ..seeds import parse_range
from .figures import _f, _plt, plot_chi, plot_fig4, table1_markdown
from .runs import STRATEGIES, WINDOW_MIN, make_specs, run_specs
from .stats import aggregate_table1, sphere_radius, summarise_strategy

TRAJ_SEED = 5_555
DEFAULT_SEEDS = {"table1": "1..20", "fig7": "1..3", "stability": "1..20", "trajectories": "1..20", "door": "1..6"}
DEFAULT_BUDGET = {"door": 240.0}


def reactive_row(seeds: list[int], sets: dict, rejudge: int) -> tuple[dict, dict]:
    """The hand-coded reactive wall follower (core/reactive.py) judged like a learnt policy: for every seed,
    one call of that seed's convergence check (the same judge, the same noise a learner of that seed
    meets at its first check), and ``rejudge`` fresh runs per test start. Nothing is learnt, so it has no
    learning time; it says what this simulator allows on the same sonars and actions."""
    from ..core.actions import ActionSet
    from ..core.assessment import assess
    from ..core.config import load_task_config
    from ..core.evaluation import ConvergenceCheck
    from ..core.learning import resolve_som
    from ..core.learning import seeds as run_seeds
    from ..core.maps import load_map
    from ..core.reactive import ReactiveParams, ReactiveWallFollower
    from ..core.som import StateEncoder
    from ..core.tasks import make_task

    cfg = load_task_config("wall_following", ["manual"], sets)
    world = load_map(cfg.convergence.test_map)
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    encoder = StateEncoder.load(resolve_som(cfg.som))
    policy = ReactiveWallFollower(actions, ReactiveParams())
    policy.compiled_rollouts = cfg.learning.backend == "compiled"  # the compiled experiment path throughout
    t0, c0 = time.perf_counter(), time.process_time()
    passed = 0
    for s in seeds:
        check = ConvergenceCheck.from_config(
            world, encoder, make_task(cfg.task, world, cfg), actions, cfg, run_seeds(s)[2]
        )
        passed += check(policy).converged
    fresh = (
        assess(
            policy,
            [world],
            encoder=encoder,
            cfg=cfg,
            actions=actions,
            seeds=max(rejudge, 1),
            steps=cfg.convergence.steps,
        ).total()
        if rejudge
        else None
    )
    return {
        "n": len(seeds),
        "certified": passed,
        "rule": cfg.convergence.rule,
        "fresh_proper": fresh.k if fresh else 0,
        "fresh_runs": fresh.n if fresh else 0,
    }, {"reactive_wall_seconds": time.perf_counter() - t0, "reactive_cpu_seconds": time.process_time() - c0}


def exp_table1(args, out: Path, log) -> dict:
    specs = make_specs(list(STRATEGIES), parse_range(args.seeds), args.budget, args.rejudge, args.chi_steps, args.sets)
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    agg = aggregate_table1(rows, args.budget)
    agg["reactive"], reactive_timing = reactive_row(parse_range(args.seeds), args.sets, args.rejudge)
    timing.update(reactive_timing)
    md = table1_markdown(agg)
    (out / "table1.json").write_text(json.dumps(agg, indent=2) + "\n")
    (out / "table1.md").write_text(md)
    plot_fig4(rows, args.budget, out / "fig4_learning_times.png")
    log("\n" + md)
    return timing


def exp_fig7(args, out: Path, log) -> dict:
    labels = ["ttd-manual", "rlga-manual"]
    specs = make_specs(labels, parse_range(args.seeds), args.budget, args.rejudge, args.chi_steps, args.sets)
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    series = {f"{r['label']} seed {r['seed']}": np.array(r["negatives_per_window"]) for r in rows}
    n = max(len(v) for v in series.values())
    lines = ["window_end_min," + ",".join(series)]
    for i in range(n):
        lines.append(
            f"{(i + 1) * WINDOW_MIN:.1f}," + ",".join(str(v[i]) if i < len(v) else "" for v in series.values())
        )
    (out / "fig7_negatives.csv").write_text("\n".join(lines) + "\n")
    summary = {}
    for k in labels:
        rs = [r for r in rows if r["label"] == k]
        first = [r["negatives_per_window"][0] for r in rs if r["negatives_per_window"]]
        last = [r["negatives_per_window"][-1] for r in rs if r["negatives_per_window"]]
        summary[k] = {
            "seeds": [r["seed"] for r in rs],
            "first_window_mean": statistics.fmean(first) if first else None,
            "last_window_mean": statistics.fmean(last) if last else None,
            "total_negatives": [int(sum(r["negatives_per_window"])) for r in rs],
        }
    (out / "fig7.json").write_text(json.dumps(summary, indent=2) + "\n")
    from ..plotting import plot_negatives

    plot_negatives(series, out / "fig7_negatives.png", WINDOW_MIN)
    log(json.dumps(summary, indent=2))
    return timing


def exp_stability(args, out: Path, log) -> dict:
    specs = make_specs(list(STRATEGIES), parse_range(args.seeds), args.budget, args.rejudge, args.chi_steps, args.sets)
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    res = {
        "definition": "radius = max_i ||chi_i - mean(chi)||_2 over the converged runs' greedy policies; chi_i = "
        f"steady vector of P estimated from one {args.chi_steps}-step greedy run in the test map "
        "(radius_learning_chain: chi_i = steady vector of the chain the learner estimated while "
        "learning in the training map)",
        "chi_steps": args.chi_steps,
        "strategies": {},
    }
    radii = {}
    groups = {k: k for k in STRATEGIES}
    groups.update(
        {
            "ttd (both parameter sets)": ("ttd-manual", "ttd-optimised"),
            "rlga (both parameter sets)": ("rlga-manual", "rlga-optimised"),
        }
    )
    for name, members in groups.items():
        members = (members,) if isinstance(members, str) else members
        conv = [r for r in rows if r["label"] in members and r["converged"]]
        allr = [r for r in rows if r["label"] in members]
        rad, _ = sphere_radius([r["chi"] for r in conv]) if conv else (None, None)
        rad_all, _ = sphere_radius([r["chi"] for r in allr]) if allr else (None, None)
        rad_learn, _ = sphere_radius([r["chi_learning"] for r in conv]) if conv else (None, None)
        mean_d = (
            float(
                np.mean(
                    np.linalg.norm(
                        np.array([r["chi"] for r in conv]) - np.mean([r["chi"] for r in conv], axis=0), axis=1
                    )
                )
            )
            if conv
            else None
        )
        res["strategies"][name] = {
            "converged": len(conv),
            "radius": rad,
            "mean_distance": mean_d,
            "runs": len(allr),
            "radius_all_runs": rad_all,
            "radius_learning_chain": rad_learn,
            "proper_in_chi_run": sum(r["chi_run_proper_steps"] >= args.chi_steps for r in conv),
        }
        if name in STRATEGIES:
            radii[name] = rad
    lines = [
        "| strategy | converged runs | radius (converged) | mean distance to χ̄ | radius (all runs) | "
        f"proper through the {args.chi_steps}-step χ run | radius, learning chains (converged) |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, s in res["strategies"].items():
        lines.append(
            f"| {k} | {s['converged']}/{s['runs']} | {_f(s['radius'], '{:.3f}')} | "
            f"{_f(s['mean_distance'], '{:.3f}')} | {_f(s['radius_all_runs'], '{:.3f}')} | "
            f"{s['proper_in_chi_run']}/{s['converged']} | {_f(s['radius_learning_chain'], '{:.3f}')} |"
        )
    md = "\n".join(lines) + "\n"
    (out / "stability.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "stability.md").write_text(md)
    plot_chi(rows, radii, out / "stability_chi.png")
    log("\n" + md)
    return timing


def _policy_run(policy, world, task_name, cfg, start, steps, seed, stop=False):
    from ..core.actions import ActionSet
    from ..core.env import ControlEnv
    from ..core.evaluation import run_policy
    from ..core.learning import resolve_som
    from ..core.simulator import Simulator
    from ..core.som import StateEncoder
    from ..core.tasks import make_task

    enc = StateEncoder.load(resolve_som(cfg.som))
    task = make_task(task_name, world, cfg)
    sim = Simulator(world, cfg.robot, cfg.sonar, seed=seed)
    env = ControlEnv(sim, enc, task, ActionSet(linear_speed=cfg.robot.linear_speed))
    return run_policy(
        np.asarray(policy), env, task, steps, start, np.random.default_rng(seed), record=True, stop_on_failure=stop
    )


def _cfg(spec):
    from ..core.config import load_task_config

    return load_task_config(spec["task"], spec["params"], dict(spec["sets"], algo=spec["algo"]))


def exp_trajectories(args, out: Path, log) -> dict:
    from ..core.maps import load_map
    from ..plotting import plot_trajectory

    label = args.strategy or "rlga-manual"
    timing = {"wall_seconds": 0.0, "learnt": 0, "cached": 0}
    row = None
    for s in parse_range(args.seeds):  # the first converged seed (learning only as far as needed)
        rows, t = run_specs(
            make_specs([label], [s], args.budget, args.rejudge, args.chi_steps, args.sets),
            out,
            args.jobs,
            log,
            *_backend(args),
        )
        for k in timing:
            timing[k] += t[k]
        if rows[0]["converged"]:
            row = rows[0]
            break
    if row is None:
        log(f"no {label} run converged for seeds {args.seeds}")
        return timing
    cfg = _cfg(row["spec"])
    world = load_map(cfg.convergence.test_map)
    info = {"label": label, "seed": row["seed"], "minutes": row["minutes"], "runs": []}
    for name, idx in (("east", 0), ("west", 5)):  # the south corridor, wall on the right, both directions
        res = _policy_run(row["policy"], world, cfg.task, cfg, world.starts[idx], args.traj_steps, TRAJ_SEED + idx)
        png = out / f"trajectory_{name}.png"
        plot_trajectory(
            world,
            res.poses,
            png,
            res.ranges,
            title=f"{label} seed {row['seed']}, start {idx} ({name}): {res.proper_steps}/{res.steps} "
            f"proper steps, {res.negatives} negatives",
            failed_at=res.proper_steps if res.failed else None,
        )
        info["runs"].append(
            {
                "start": idx,
                "direction": name,
                "steps": res.steps,
                "proper_steps": res.proper_steps,
                "negatives": res.negatives,
                "png": png.name,
            }
        )
    (out / "trajectories.json").write_text(json.dumps(info, indent=2) + "\n")
    log(json.dumps(info, indent=2))
    return timing


def door_attempts(policy, cfg, world, seed: int) -> list[dict]:
    """One attempt per start pose of ``world``: success = the robot passes the door (the episode ends)
    within ``episode_steps`` without 3 consecutive negatives."""
    from ..core.tasks import make_task

    steps = make_task(cfg.task, world, cfg).episode_steps or 600
    out = []
    for i, st in enumerate(world.starts):
        res = _policy_run(policy, world, cfg.task, cfg, st, steps, seed + i, stop=True)
        xy = res.poses[:, :2]
        jumps = np.flatnonzero(np.hypot(*np.diff(xy, axis=0).T) > 0.5)
        ok = len(jumps) > 0 and (not res.failed or res.proper_steps > jumps[0])
        end = int(jumps[0]) + 1 if len(jumps) else len(res.poses)
        out.append(
            {
                "start": i,
                "passed": bool(ok),
                "steps": end - 1,
                "poses": res.poses[:end],
                "ranges": res.ranges[:end],
                "reason": "" if ok else (res.failure_reason or "timeout"),
            }
        )
    return out


def exp_door(args, out: Path, log) -> dict:
    from ..core.maps import load_map

    label = "door-" + (args.strategy or "rlga-manual")
    specs = make_specs([label], parse_range(args.seeds), args.budget, args.rejudge, 0, args.sets, task="door_traversal")
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    s = summarise_strategy(rows, args.budget)
    res = {"label": label, "budget_minutes": args.budget, "summary": s, "doors": {}}
    conv = [r for r in rows if r["converged"]]
    res["evaluated"] = "converged policies" if conv else "final greedy policies of all runs (none converged)"
    res["best_check_proper_steps"] = {r["seed"]: r["best_check"] for r in rows}
    conv = conv or rows
    plt = _plt()
    for door in ("door_100", "door_90", "door_80"):
        world = load_map(door)
        per = []
        for r in conv:
            att = door_attempts(r["policy"], _cfg(r["spec"]), world, 3_333 + r["seed"])
            per.append(
                {
                    "seed": r["seed"],
                    "passed": sum(a["passed"] for a in att),
                    "attempts": len(att),
                    "failures": [a["reason"] for a in att if not a["passed"]],
                }
            )
            if r is conv[0]:  # Fig. 9: the first converged policy's attempts
                fig, ax = plt.subplots(figsize=(4, 5))
                for x1, y1, x2, y2 in world.segments:
                    ax.plot([x1, x2], [y1, y2], color="black", lw=2)
                for a in att:
                    ax.plot(a["poses"][:, 0], a["poses"][:, 1], lw=1, color="tab:blue" if a["passed"] else "tab:red")
                    ax.plot(a["poses"][0, 0], a["poses"][0, 1], "go", ms=3)
                ax.set_aspect("equal")
                ax.set_title(f"{door}: seed {r['seed']}, {sum(a['passed'] for a in att)}/{len(att)} passed", fontsize=8)
                fig.savefig(out / f"door_{door}.png", dpi=90, bbox_inches="tight")
                plt.close(fig)
        res["doors"][door] = {
            "policies": len(per),
            "passed": sum(p["passed"] for p in per),
            "attempts": sum(p["attempts"] for p in per),
            "per_policy": per,
        }
    (out / "door.json").write_text(json.dumps(res, indent=2) + "\n")
    log(json.dumps({k: v for k, v in res.items() if k != "doors"}, indent=2))
    for d, v in res["doors"].items():
        log(f"{d}: {v['passed']}/{v['attempts']} attempts passed by {v['policies']} {res['evaluated']}")
    return timing


EXPERIMENTS = {
    "table1": exp_table1,
    "fig7": exp_fig7,
    "stability": exp_stability,
    "trajectories": exp_trajectories,
    "door": exp_door,
}
