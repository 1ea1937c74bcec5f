"""``rlga learn`` (headless learning on the core, with checkpoints and ``--resume``) and ``rlga train-som``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..core import exit_codes as ec
from ..core.config import ConfigError, config_from_options
from ..core.errors import RlgaError


def learning_config(args):
    """The LearningConfig of ``rlga learn``/``rlga demo``: task preset, --params files, --set, --budget-minutes."""
    return config_from_options(args.task, args.params, args.set, args.algo, args.budget_minutes)


def main(args, default_out: str | None = None) -> int:
    """``rlga learn`` (and ``rlga demo --headless`` with ``default_out='runs/demo'``): learn, save, plot."""
    from ..core import artifacts, checkpoint
    from ..core.learning import build_run
    from ..core.session import negatives_csv
    from ..progress import ProgressLine, describe

    asked = getattr(args, "checkpoint_every", 0)
    every = 1000 if asked is None else (asked or 0)
    overwrite = bool(getattr(args, "overwrite", False))
    if getattr(args, "resume", None):
        out = Path(args.resume)
        _refuse_compiled_resume(out)
        doc = checkpoint.read(out)
        if doc.get("finished"):
            print(checkpoint.finished_note(out, doc))
            return ec.learning(bool(doc.get("converged")))
        print(
            f"resuming {out}: re-executing {doc['commands']} commands ({doc.get('robot_steps')} robot steps) "
            f"headless and checking them against the checkpoint ...",
            flush=True,
        )
        r = checkpoint.resume(out)
        run, env, cfg = r.run, r.env, r.run.cfg
        args.seed = run.seed
        rate = doc["commands"] / max(r.replay_seconds, 1e-9)
        print(
            f"resumed at {run.session.minutes:.1f} robot-minutes: identical to the checkpoint bit for bit "
            f"(re-executed in {r.replay_seconds:.1f} s wall, {r.replay_cpu_seconds:.1f} s CPU, "
            f"{rate:.0f} commands/s)",
            flush=True,
        )
        ckpt = checkpoint.Checkpointer(run, out, every, sim=env.sim, commands=doc["commands"])
        ckpt.last_obs = r.last_obs
    else:
        cfg = learning_config(args)
        out = Path(args.out or default_out or f"runs/{cfg.task}-{cfg.algo}-seed{args.seed}")
        if cfg.learning.backend == "compiled" and asked is None:
            every = 0  # the default: no checkpoints of a compiled run, nothing to refuse
        if every and cfg.learning.backend == "compiled":
            raise ConfigError(
                "--checkpoint-every: learning.backend=compiled keeps no checkpoints (its loop state lives in "
                "the kernels); drop --checkpoint-every or set learning.backend=reference"
            )
        run = _build_run(build_run, cfg, args.seed)
        artifacts.check_replace(out, run.meta(), overwrite, starting=True)  # refuse now, not after learning
        env = None if run.compiled else run.make_env()
        ckpt = None if run.compiled else checkpoint.Checkpointer(run, out, every, sim=env.sim)
        if every:
            try:
                out.mkdir(parents=True, exist_ok=True)
                ckpt.write()
            except OSError as e:
                print(f"rlga: error: could not save the artefacts to {out}: {e}", file=sys.stderr)
                return ec.FAILURE
    bar = ProgressLine(cfg.convergence.budget_minutes, "robot-min", every_s=0.0 if args.verbose else 2.0)
    print(
        f"learning {cfg.task} with {cfg.algo} (seed {args.seed}) in map"
        f"{'s' if len(run.worlds) > 1 else ''} {run.train_map_name!r}; "
        f"convergence: {cfg.convergence.steps} proper steps in {run.test_world.name!r}",
        flush=True,
    )

    def progress(session):
        bar.update(session.minutes, describe(session))

    try:
        res = run.session.run(env, progress, on_observe=ckpt.observed if every else None)
    except KeyboardInterrupt:
        bar.close("interrupted: saving what was learnt so far")
        if not _save(run, out, overwrite=overwrite):
            return ec.FAILURE
        print(
            f"saved {out}"
            + (
                f"; `rlga learn --resume {out}` continues from command {ckpt.commands // every * every}"
                if every
                else ""
            )
        )
        return ec.INTERRUPTED
    bar.update(res.learning_minutes, describe(run.session), force=True)
    verdict = "converged" if res.converged else "did NOT converge"
    bar.close(
        f"{verdict} after {res.learning_minutes:.1f} robot-minutes ({res.learning_steps} steps) "
        f"in {res.wall_seconds:.1f} s wall"
    )
    extra = {
        "metrics.json": (json.dumps(res.to_dict(), indent=2) + "\n").encode(),
        "negatives.csv": negatives_csv(run.session.negative_flags, run.session.period).encode(),
    }
    if not _save(run, out, extra, overwrite):
        return ec.FAILURE
    if not args.no_plot:
        from ..plotting import plot_eval_run, plot_run_curve

        ev = run.check.replay_last(run.learner.greedy())  # the check that ended learning, recorded
        plot_eval_run(
            out, run.test_world, ev, title=f"{cfg.algo} seed {args.seed}: greedy policy in {run.test_world.name}"
        )
        plot_run_curve(
            out,
            res.to_dict(),
            run.session.negative_flags,
            run.session.period,
            cfg.convergence.steps,
            f"{cfg.task}, {cfg.algo} seed {args.seed}",
        )
    if every:
        ckpt.write(finished=True)
    print(
        f"artefacts in {out}/ (policy.npz, meta.json, som.npz, metrics.json, negatives.csv"
        f"{'' if args.no_plot else ', trajectory_test.png, learning_curve.png'})"
    )
    return ec.learning(res.converged)


def _save(run, out: Path, extra: dict | None = None, overwrite: bool = False) -> bool:
    """Save the artefacts (one atomic unit with ``extra`` files); a failure (unwritable ``--out``, disk full,
    a better policy there) is reported, never silent."""
    from ..core.artifacts import ArtifactError

    try:
        run.save(out, extra_files=extra, overwrite=overwrite)
        return True
    except (OSError, ArtifactError) as e:
        print(f"rlga: error: could not save the artefacts to {out}: {e}", file=sys.stderr)
        return False


def _refuse_compiled_resume(out: Path) -> None:
    """``--resume`` re-executes the reference loop command by command; the compiled loop keeps no
    checkpoints (``--set`` with ``--resume`` is refused anyway): a compiled run's directory cannot resume."""
    try:
        meta = json.loads((out / "meta.json").read_text())
    except (OSError, ValueError):
        return
    backend = ((meta.get("config") or {}).get("learning") or {}).get("backend") if isinstance(meta, dict) else None
    if backend == "compiled":
        raise ConfigError(
            f"--resume {out}: this run was learnt with learning.backend=compiled, which keeps no checkpoints; "
            f"start a new run instead"
        )


def _build_run(build_run, cfg, seed):
    """``build_run`` with its input errors (a map without a door for door traversal, a test start beyond
    the map's starts, ...) as ConfigError: they come from the parameters, not from a bug."""
    try:
        return build_run(cfg, seed)
    except RlgaError:
        raise
    except ValueError as e:
        raise ConfigError(f"cannot build the learning run: {e}") from None


def train_som(args) -> int:
    """``rlga train-som``: the task's wanderer collects readings, the two-layer encoder is trained on them."""
    import dataclasses

    from ..core.maps import load_map
    from ..core.som import train_encoder
    from ..core.sonar_dataset import ENCODER_PRESETS, TRAINING_MAPS, task_readings

    t0 = time.perf_counter()
    world = load_map(args.map or TRAINING_MAPS[args.task])
    out = args.out or f"config/som/{args.task}.npz"
    data = task_readings(args.task, world, args.steps, args.seed)
    enc = train_encoder(data, dataclasses.replace(ENCODER_PRESETS[args.task], n_states=args.states, seed=args.seed))
    enc.save(out)
    md = enc.metadata
    print(
        f"trained {enc.n_states}-state {args.task} encoder on {len(data)} readings from {world.name!r} "
        f"({md.get('states_used')} states used) in {time.perf_counter() - t0:.1f} s -> {out}"
    )
    return 0
