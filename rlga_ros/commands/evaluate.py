"""``rlga evaluate`` (one greedy run of a saved policy, or an assessment over maps × starts × seeds) and
``rlga baseline-reactive`` (the hand-coded wall follower under the same judge)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..core.config import ConfigError, parse_overrides
from ..core.errors import RlgaError, UsageError


def report_assessment(args, run) -> int:
    """Run an assessment with a progress line, print its table, save --json; exit 0."""
    from ..core.artifacts import atomic_write_bytes
    from ..core.assessment import expand_maps, parse_starts

    maps, starts = expand_maps(args.maps), parse_starts(args.starts)
    seeds = 10 if args.seeds is None else args.seeds

    tty = sys.stderr.isatty()

    def progress(done, total, rec):
        if tty and (done == total or done % 10 == 0):
            print(f"\r  {done}/{total} runs ({rec.map} start {rec.start})", end="", file=sys.stderr, flush=True)

    res = run(maps, starts=starts, seeds=seeds, steps=args.steps, salt=args.salt, progress=progress)
    if tty:
        print(file=sys.stderr)
    print(res.table())
    if args.json:
        atomic_write_bytes(Path(args.json), (json.dumps(res.to_dict(), indent=1) + "\n").encode())
        print(f"json: {args.json}")
    return 0


def baseline_reactive(args) -> int:
    import dataclasses

    from ..core.assessment import assess_reactive
    from ..core.reactive import ReactiveParams

    fields = {f.name for f in dataclasses.fields(ReactiveParams)}
    over = parse_overrides(args.set)
    for k, v in over.items():
        if k not in fields:
            raise ConfigError(f"--set {k}: not a reactive controller parameter (known: {', '.join(sorted(fields))})")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"--set {k}: expected a number, got {v!r}")
    params = dataclasses.replace(ReactiveParams(), **{k: float(v) for k, v in over.items()})
    label = "reactive wall follower" + (f" ({', '.join(f'{k}={v}' for k, v in over.items())})" if over else "")
    return report_assessment(args, lambda maps, **kw: assess_reactive(maps, params, label=label, **kw))


def main(args) -> int:
    """``rlga evaluate``."""
    import numpy as np

    from ..core.env import ControlEnv
    from ..core.evaluation import run_policy
    from ..core.maps import load_map
    from ..core.policy import SavedPolicy
    from ..core.simulator import Simulator

    if args.maps is not None or args.seeds is not None or args.json:
        from ..core.assessment import assess_artifact

        single = [
            o for o, v in (("--start", args.start is not None), ("--plot", args.plot), ("--full", args.full)) if v
        ]
        if single:
            raise ConfigError(
                f"{', '.join(single)}: for a single run; the assessment (--maps/--seeds/--json) "
                f"takes --starts all|0,2,…"
            )
        if args.maps is None:  # --seeds/--json alone: the assessment in --map (default: the test map)
            args.maps = args.map or SavedPolicy.load(args.artifact).cfg.convergence.test_map
        return report_assessment(args, lambda maps, **kw: assess_artifact(args.artifact, maps, **kw))
    ps = SavedPolicy.load(args.artifact)
    world = load_map(args.map or ps.cfg.convergence.test_map)
    try:
        task = ps.task(world)
    except RlgaError:
        raise
    except ValueError as e:  # e.g. door traversal in a map without a door
        raise UsageError(f"--map {world.source}: {e}") from None
    sim = Simulator(world, ps.cfg.robot, ps.cfg.sonar, seed=args.seed)
    if args.start is not None and args.start >= len(world.starts):
        raise UsageError(
            f"--start {args.start}: map {world.name!r} has {len(world.starts)} start poses (0..{len(world.starts) - 1})"
        )
    start = world.starts[args.start] if args.start is not None else world.starts[0]
    res = run_policy(
        ps.art.policy,
        ControlEnv(sim, ps.encoder, task, ps.actions),
        task,
        args.steps,
        start,
        np.random.default_rng(args.seed),
        record=bool(args.plot),
        stop_on_failure=not args.full,
    )
    verdict = "PROPER" if not res.failed else f"FAILED ({res.failure_reason})"
    print(
        f"{world.name}: {res.proper_steps}/{args.steps} proper steps, {res.negatives} negative "
        f"reinforcements, {res.episodes} episodes: {verdict}"
    )
    if args.plot:
        from ..plotting import plot_trajectory

        plot_trajectory(
            world,
            res.poses,
            args.plot,
            res.ranges,
            title=f"{args.artifact} in {world.name}",
            failed_at=res.proper_steps if res.failed else None,
        )
        print(f"plot: {args.plot}")
    return 0 if not res.failed else 1
