"""``rlga baseline-dqn``: a Stable-Baselines3 DQN baseline judged by the paper's convergence rule.

DQN (``MlpPolicy``) learns wall following in the training map through :class:`~rlga_ros.gym_env.
RlgaWallFollowingEnv`, either on the SOM state (``--obs state``: SB3 one-hot encodes the ``Discrete(220)``
observation) or on the 16 raw sonar readings (``--obs sonar``). Every ``convergence.check_every_steps``
(200) environment steps the greedy network is judged by the *same* :class:`~rlga_ros.core.evaluation.
ConvergenceCheck` as RL-GA and TTD (test map, its first start pose, 2000 proper steps, the same check
seeds): for ``--obs state`` the network is turned into a state → action table, for ``--obs sonar`` it
drives the check step by step from the readings. Learning time = environment steps × 0.3 s (resets, like
the learners' teleports, are free); a run that has not converged within the budget counts as not
converged. The summary has the columns of ``rlga seeds`` so the numbers sit beside TTD and RL-GA.

Each run's final model is saved as ``OUT/models/dqn-<obs>-seed<N>.zip`` (``DQN.load`` reads it; the
greedy table of a ``state`` model is what the judge ran). ``--tensorboard DIR`` logs SB3's training
scalars and the judge's ``judge/proper_steps`` per check to TensorBoard (needs the ``tensorboard``
package, which is not among the pinned extras: without it the option is refused before any run starts).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .backends import from_args

#: DQN settings for a 24,000-step budget (SB3's defaults are Atari-sized: 10,000-step target updates,
#: a 1M buffer); override any of them with ``--dqn key=value``.
DQN_DEFAULTS = {
    "learning_rate": 1e-3,
    "buffer_size": 50_000,
    "learning_starts": 500,
    "batch_size": 64,
    "gamma": 0.95,
    "train_freq": 1,
    "gradient_steps": 1,
    "target_update_interval": 500,
    "exploration_fraction": 0.2,
    "exploration_initial_eps": 1.0,
    "exploration_final_eps": 0.05,
}
NET_ARCH = [64, 64]


def greedy_table(model, n_states: int) -> np.ndarray:
    """The greedy action of every SOM state (one batched forward pass of the Q-network)."""
    actions, _ = model.predict(np.arange(n_states), deterministic=True)
    return np.asarray(actions, dtype=np.int64)


def sonar_policy(model):
    """A callable policy for :func:`~rlga_ros.core.evaluation.run_policy`: the greedy action on the readings."""

    def act(obs) -> int:
        a, _ = model.predict(np.asarray(obs.frame.ranges, dtype=np.float32), deterministic=True)
        return int(a)

    return act


def one_run(job: tuple) -> dict:
    """Train and judge one seed: job = (seed, obs, params, sets, dqn_overrides, rejudge[, model_dir, tb_dir])."""
    seed, obs, params, sets, dqn_over, rejudge, *rest = job
    model_dir, tb_dir = (list(rest) + [None, None])[:2]
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    from .core.config import load_learning_config
    from .core.learning import build_run, seeds
    from .gym_env import RlgaWallFollowingEnv
    from .seeds import rejudge_policy

    torch.set_num_threads(1)
    cfg = load_learning_config(params, sets)
    if cfg.learning.backend != "reference":
        from .core.config import ConfigError

        raise ConfigError(
            f"learning.backend: {cfg.learning.backend!r} compiles the TTD/RL-GA training loop; the DQN "
            f"baseline learns in its own gymnasium environment (set learning.backend=reference)"
        )
    run = build_run(cfg, seed)  # maps, encoder, the convergence check with its seeds
    s_learn, s_sim, _ = seeds(seed)
    env = RlgaWallFollowingEnv(obs=obs, config=cfg, encoder=run.encoder)
    env.reset(seed=s_sim)
    conv = cfg.convergence
    budget_steps = int(round(conv.budget_minutes * 60.0 / cfg.robot.control_period))
    n_states = run.encoder.n_states

    def greedy():
        return greedy_table(model, n_states) if obs == "state" else sonar_policy(model)

    class Judge(BaseCallback):
        def __init__(self):
            super().__init__()
            self.checks: list[tuple[int, int]] = []
            self.converged_at: int | None = None

        def _on_step(self) -> bool:
            if self.num_timesteps % conv.check_every_steps:
                return True
            res = run.check(greedy())
            self.checks.append((self.num_timesteps, res.proper_steps))
            self.logger.record("judge/proper_steps", res.proper_steps)
            self.logger.record("judge/robot_minutes", self.num_timesteps * cfg.robot.control_period / 60.0)
            if res.converged:
                self.converged_at = self.num_timesteps
                return False
            return True

    kw = dict(DQN_DEFAULTS, **dqn_over)
    kw.setdefault("policy_kwargs", {"net_arch": NET_ARCH})
    model = DQN(
        "MlpPolicy",
        env,
        seed=int(s_learn % 2**31),
        device="cpu",
        verbose=0,
        tensorboard_log=str(tb_dir) if tb_dir else None,
        **kw,
    )
    judge = Judge()
    name = f"dqn-{obs}-seed{seed}"
    t0 = time.perf_counter()
    model.learn(total_timesteps=budget_steps, callback=judge, progress_bar=False, tb_log_name=name)
    wall = time.perf_counter() - t0
    saved = None
    if model_dir:
        Path(model_dir).mkdir(parents=True, exist_ok=True)
        tmp = Path(model_dir) / f"{name}.part.zip"
        model.save(tmp)
        saved = tmp.replace(Path(model_dir) / f"{name}.zip")
    steps = judge.converged_at if judge.converged_at is not None else model.num_timesteps
    robust = judged = 0
    if judge.converged_at is not None and rejudge:
        robust, judged = rejudge_policy(run, greedy(), rejudge, seed)
    return {
        "algo": f"dqn-{obs}",
        "seed": seed,
        "converged": judge.converged_at is not None,
        "minutes": steps * cfg.robot.control_period / 60.0,
        "learning_steps": int(steps),
        "wall_seconds": wall,
        "best_check": max((p for _, p in judge.checks), default=0),
        "checks": len(judge.checks),
        "rejudged_proper": robust,
        "rejudged": judged,
        "dqn": {k: v for k, v in kw.items() if k != "policy_kwargs"},
        "config": sets,
        "model": str(saved) if saved else None,
    }


def add_arguments(sp) -> None:
    sp.add_argument("--seeds", default="1..4", help="'A..B' or a comma list")
    sp.add_argument(
        "--obs", default="state", help="state (one-hot SOM state), sonar (16 readings), or both: state,sonar"
    )
    sp.add_argument(
        "--params",
        action="append",
        default=None,
        help="parameter files (default: manual; only maps, robot, sonar and convergence matter)",
    )
    sp.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one learning parameter, e.g. --set convergence.steps=1000",
    )
    sp.add_argument(
        "--dqn",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"override a DQN argument, e.g. --dqn learning_rate=5e-4 (defaults: {DQN_DEFAULTS})",
    )
    sp.add_argument("--budget-minutes", type=float, default=120.0, help="learning budget per run [robot minutes]")
    sp.add_argument(
        "--rejudge",
        type=int,
        default=2,
        help="fresh 10-minute runs per start pose of the test map that "
        "re-judge every converged policy (0: none; default: %(default)s)",
    )
    sp.add_argument("--jobs", type=int, default=2, help="parallel runs [processes]")
    from .backends import add_arguments as add_backend_arguments

    add_backend_arguments(sp)
    sp.add_argument(
        "--out",
        default="runs/baseline-dqn",
        help="directory for the per-run JSON, summary.json and models/ (each run's final model, SB3 .zip)",
    )
    sp.add_argument("--no-save-model", action="store_true", help="do not save the models")
    sp.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="log training scalars and the judge's checks to TensorBoard in DIR (needs the tensorboard package)",
    )


def main(args) -> int:
    from .core.config import parse_overrides, task_preset
    from .seeds import parse_range, run_jobs

    seeds = parse_range(args.seeds)
    sets = dict(parse_overrides(args.set), **{"convergence.budget_minutes": args.budget_minutes})
    dqn_over = parse_overrides(args.dqn)
    params = [str(task_preset("wall_following")), *(args.params or ["manual"])]
    obs_types = args.obs.split(",")
    if args.tensorboard:
        import importlib.util

        if importlib.util.find_spec("tensorboard") is None:  # optional: not among the pinned extras
            from .core.errors import UsageError

            raise UsageError(
                "--tensorboard: the tensorboard package is not installed (pip install tensorboard); nothing was run"
            ) from None
    model_dir = None if args.no_save_model else str(Path(args.out) / "models")
    jobs = [(s, o, params, sets, dqn_over, args.rejudge, model_dir, args.tensorboard) for o in obs_types for s in seeds]
    print(
        f"rlga baseline-dqn --obs {args.obs} --seeds {args.seeds} --budget-minutes {args.budget_minutes:g} "
        f"--jobs {args.jobs}: {len(jobs)} runs",
        flush=True,
    )
    backend, address = from_args(args)
    run_jobs(
        one_run,
        jobs,
        args.jobs,
        Path(args.out),
        args.budget_minutes,
        backend=backend,
        address=address,
    )
    return 0
