"""``rlga experiment NAME``: the paper's experiments (Table I, Figs. 4, 5/6, 7, 9, section III.B) at scale.

    rlga experiment table1 --seeds 1..20 --out runs/exp --jobs 2       # Table I + Fig. 4
    rlga experiment fig7 --seeds 1..3 --out runs/exp                   # negatives per 4.7 min (Fig. 7)
    rlga experiment stability --seeds 1..20 --out runs/exp             # steady vectors χ, sphere radius (III.B)
    rlga experiment trajectories --seeds 1..20 --out runs/exp          # Figs. 5/6: greedy policy in the corridor
    rlga experiment door --seeds 1..6 --out runs/exp                   # door traversal, 100/90/80 cm (Fig. 9)

Every learning run is :func:`rlga_ros.seeds.execute` (the same run as ``rlga seeds``/``rlga learn``),
followed by what the experiments need from the finished run: negatives per window, the greedy policy and
the steady vector χ of its own chain in the test map. Each run's row is written to
``OUT/runs/<strategy>-seed<N>.json`` together with the job that produced it; a later experiment with the
same job reuses the file instead of learning again (table1, fig7 and stability over the same seeds learn
once). All numbers are functions of the seeds only: the same seeds give the same JSON (wall times, kept
apart in ``OUT/<name>_timing.json`` and the rows' ``wall_seconds``, excepted).

Modules: :mod:`.runs` (the runs cache, one learning run per job), :mod:`.stats` (pure statistics),
:mod:`.figures` (tables, figures), :mod:`.paper` (the experiments), :mod:`.command` (``rlga experiment``).
"""

from .command import add_arguments, main
from .figures import plot_chi, plot_fig4, table1_markdown
from .paper import (
    DEFAULT_BUDGET,
    DEFAULT_SEEDS,
    EXPERIMENTS,
    TRAJ_SEED,
    door_attempts,
    exp_door,
    exp_fig7,
    exp_stability,
    exp_table1,
    exp_trajectories,
    reactive_row,
)
from .runs import (
    CHI_SEED,
    ROW_FORMAT,
    STRATEGIES,
    WINDOW_MIN,
    config_fingerprint,
    greedy_chain_chi,
    make_specs,
    run_job,
    run_specs,
)
from .stats import aggregate_table1, censored_times, log_rank, mann_whitney, sphere_radius, summarise_strategy

__all__ = [
    "add_arguments",
    "main",
    "plot_chi",
    "plot_fig4",
    "table1_markdown",
    "DEFAULT_BUDGET",
    "DEFAULT_SEEDS",
    "EXPERIMENTS",
    "TRAJ_SEED",
    "door_attempts",
    "exp_door",
    "exp_fig7",
    "exp_stability",
    "exp_table1",
    "exp_trajectories",
    "reactive_row",
    "CHI_SEED",
    "ROW_FORMAT",
    "STRATEGIES",
    "WINDOW_MIN",
    "config_fingerprint",
    "greedy_chain_chi",
    "make_specs",
    "run_job",
    "run_specs",
    "aggregate_table1",
    "censored_times",
    "log_rank",
    "mann_whitney",
    "sphere_radius",
    "summarise_strategy",
]
