"""Typed parameters with ranges and docs, loaded from YAML and validated in one place.

Every tunable of the core is a field of a frozen dataclass declared with :func:`~.fields.param`, which
records its description and valid range (:mod:`.fields`: the field machinery, also used by the robot and
sonar models). The same metadata validates YAML files here and becomes the ROS 2 parameter descriptors
in the node shells, so a range is written once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from .fields import (  # noqa: F401
    DEFAULT_ABS_LIMIT,
    INT64_MAX,
    MAX_ARRAY_LEN,
    MAX_STR_LEN,
    ConfigError,
    ParamError,
    _short,
    check_value,
    field_meta,
    from_mapping,
    param,
    to_mapping,
    validate,
)
from .safe_load import load_yaml_file
from .simulator import RobotConfig
from .sonar import SonarConfig

# ---------------------------------------------------------------------------------------------------
# The parameter sets of the learning core.


@dataclass(frozen=True)
class TTDParams:
    """TTD(λ,m) (Cichosz): the paper's manual selection is the default."""

    beta: float = param(0.35, "learning rate β", 0.0, 1.0, lo_open=True)
    lam: float = param(0.8, "TD(λ) mixing λ", 0.0, 1.0)
    gamma: float = param(0.95, "discount factor γ", 0.0, 1.0)
    m: int = param(30, "truncation horizon m (steps)", 1, 1000)
    q_init_low: float = param(-1.0, "Q(s,a) starts uniform in [q_init_low, 0] (random non-positive)", -100.0, 0.0)


@dataclass(frozen=True)
class RLGAParams:
    """The three cyclic stages of the RL-GA (section II of the paper)."""

    backtrack_steps: int = param(10, "the exploration start is the pose this many steps before the failure", 0, 500)
    solve_margin: int = param(
        20, "a chromosome solves the problem when it moves properly this many steps past the failure point", 1, 1000
    )
    replays: int = param(5, "off-line replays of the best chromosome's (s, a, r) sequence", 0, 100)
    population_initial: int = param(10, "chromosomes in the first population", 3, 20)
    population_min: int = param(3, "smallest population", 2, 100)
    population_max: int = param(20, "largest population", 2, 100)
    max_generations: int = param(10, "generations tried on one local problem before giving up", 1, 1000)
    stall_generations: int = param(
        3, "give up earlier when the best fitness has not improved for this many generations", 1, 1000
    )
    learnt_margin: int = param(
        20, "K: of M proper greedy steps, the states of the first M-K are locked as learnt", 0, 10000
    )
    mutation_rule: str = param(
        "paper",
        "P_mutation: 'paper' = N1/(N-N1) clamped to [0,1]; 'shifted' = (N1-1)/(N-1)",
        choices=("paper", "shifted"),
    )
    tournament_size: int = param(2, "tournament selection size", 1, 20)
    crossover_rate: float = param(0.5, "probability that a child is a uniform crossover of two parents", 0.0, 1.0)
    markov_filter: bool = param(True, "restrict GA operators to states with non-null steady probability")
    markov_threshold: float = param(1e-6, "χ(s) below this counts as zero", 0.0, 1.0)
    markov_relative: float = param(
        0.0,
        "also count χ(s) below this fraction of the uniform share 1/|visited| as "
        "zero (0 = off): frequent states first, rare ones later",
        0.0,
        1.0,
    )
    markov_close_trajectory: bool = param(
        True,
        "end the failing trajectory in the Markov model before χ is "
        "computed (else a state the stuck robot loops on absorbs χ); no effect on "
        "χ while markov_virtual_end is on",
    )
    markov_virtual_end: bool = param(
        True,
        "compute every χ (at a local problem and after each generation) with the "
        "open trajectory ended where the robot is, a virtual end not stored; false = "
        "the counts as they stand (before session 16: after each generation the "
        "last evaluation's trajectory was open and could absorb χ)",
    )
    mutable_scope: str = param(
        "unlocked",
        "genes the GA may change: 'last_k' = states of the last K greedy steps "
        "before the failure (the paper), 'unlocked' = every state not locked",
        choices=("last_k", "unlocked"),
    )
    selection: str = param(
        "tournament",
        "parent selection: 'tournament' on fitness; 'q_biased' = tournament on "
        "fitness, ties broken by the Q-value of the genes",
        choices=("tournament", "q_biased"),
    )
    crossover: str = param(
        "uniform",
        "'uniform' = each differing gene from either parent with 1/2; 'q_biased' = "
        "with odds by Eq. 7 weights of the two parents' actions",
        choices=("uniform", "q_biased"),
    )
    imprint_replays: int = param(
        0,
        "after a solved problem, extra off-line replays of the solving sequence (at "
        "most this many) until the greedy policy takes its actions",
        0,
        1000,
    )
    problem_negatives: int = param(
        0,
        "consecutive negatives that make a local problem and end a chromosome's "
        "fitness (0 = the task's failure_negatives; fewer = a safety margin)",
        0,
        1000,
    )
    confirm_solution: bool = param(
        False,
        "a chromosome that reaches the horizon must do so twice (fresh noise) "
        "to solve the problem; else its fitness is the lower of the two",
    )
    revisit_steps: int = param(
        0,
        "after a solved local problem, the greedy policy resumes from a pose drawn "
        "uniformly among this many greedy steps before the exploration start (the "
        "place is met again, with fresh noise and the updated Q); 0 = where the "
        "solving chromosome left the robot (the paper)",
        0,
        10000,
    )


@dataclass(frozen=True)
class BaselineParams:
    """Plain TTD(λ,m): ε-greedy exploration and a reset when the robot is lost."""

    epsilon: float = param(0.1, "probability of a uniformly random action (ε-greedy)", 0.0, 1.0)
    reset_after_negatives: int = param(
        20,
        "consecutive negative reinforcements after which the robot is put back at a random start pose (it is lost)",
        1,
        10000,
    )


@dataclass(frozen=True)
class ReplayParams:
    """Experience replay (Lin 1992): recent trajectory segments replayed off-line through TTD(λ,m)
    (:mod:`.replay`; docs/LEARNING.md, "Experience replay"). On for the RL-GA by default, off for the TTD
    baseline (``learners``): measured, it helps the first (25/100 certified against 11/100 on fresh seeds,
    Fisher p = 0.016) and not the second (12/100 against 16/100). ``buffer_steps: 0`` turns it off."""

    buffer_steps: int = param(
        6000,
        "robot steps of recent experience kept for off-line replay (the last 30 robot-minutes), oldest "
        "segments dropped first; 0 = no replay for any learner",
        0,
        10**7,
    )
    learners: str = param(
        "rlga",
        "which learners replay: the RL-GA only (the measured default), the TTD baseline only, or both",
        choices=("rlga", "ttd", "both"),
    )
    segment_steps: int = param(
        50, "a trajectory is kept in segments of at most this many steps (each replayed whole)", 1, 100000
    )
    every_steps: int = param(200, "robot steps between two replay bursts", 1, 10**7)
    segments: int = param(10, "segments replayed (once each) per burst", 1, 100000)
    prioritise_failures: float = param(
        0.5,
        "fraction of a burst's segments drawn among those holding a negative reinforcement "
        "(the rare situations); the rest uniformly among all",
        0.0,
        1.0,
    )
    lam: float = param(
        0.8,
        "λ of the replayed TTD updates (0.8 = TTD's own, measured best); 0 = one-step targets, the "
        "textbook choice for old (off-policy) experience",
        0.0,
        1.0,
    )

    def used_by(self, algo: str) -> "ReplayParams":
        """These parameters as learner ``algo`` uses them: ``buffer_steps`` 0 (off) unless ``algo`` is one
        of ``learners``. Every place that builds a buffer or keys a run on replay goes through this."""
        if self.buffer_steps and self.learners in (algo, "both"):
            return self
        return dataclasses.replace(self, buffer_steps=0)


@dataclass(frozen=True)
class ConvergenceParams:
    """The paper's criterion: the greedy policy controls the robot properly for 10 min in the test map."""

    steps: int = param(
        2000, "proper greedy steps in the test map that mean convergence (2000 × 0.3 s = 10 min)", 1, 10**7
    )
    check_every_steps: int = param(200, "robot steps of learning between convergence checks", 1, 10**7)
    budget_minutes: float = param(
        180.0, "learning time after which a run counts as not converged", 0.0, 10**6, lo_open=True
    )
    test_map: str = param("test", "map the convergence check runs in")
    test_start: int = param(0, "index of the test map start pose used by the check", 0, 1000)
    runs: int = param(
        1,
        "rule 'paper': independent runs (each from the next test start pose, with its own "
        "sensor noise) that must all be proper; 1 is the paper's criterion",
        1,
        100,
    )
    rule: str = param(
        "certified",
        "'certified': a screening run from the next start pose in turn, then, if it is "
        "proper, a certificate of rounds x every start pose with fresh noise, all proper; 'paper': "
        "the paper's single run (or `runs` runs) from test_start; 'attempts' (episodic tasks): "
        "at most attempt_failures failed of `attempts` fresh single attempts",
        choices=("certified", "paper", "attempts"),
    )
    rounds: int = param(2, "rule 'certified': fresh-noise runs per start pose in the certificate", 1, 100)
    also_maps: str = param(
        "",
        "rule 'certified': comma-separated further maps (e.g. 'training') whose every start "
        "pose is certified too, rounds runs each, after the test map; '' = the test map only",
    )
    attempts: int = param(60, "rule 'attempts': fresh single attempts (episodes) in one check", 1, 100000)
    attempt_failures: int = param(
        2, "rule 'attempts': failed attempts allowed (the check stops at one more)", 0, 100000
    )
    rollouts: str = param(
        "compiled",
        "how the judge's greedy runs (checks, fresh re-tests) are simulated: "
        "'compiled' (numba kernels of the pymunk model, ~20x faster, same statistics on 30 seeds; "
        "wall following with a state table, else pymunk) or 'pymunk' (the reference simulator; "
        "the figures measured before it, docs/PERFORMANCE.md)",
        choices=("pymunk", "compiled"),
    )


@dataclass(frozen=True)
class WallFollowingParams:
    """Right-wall following: the reinforcement is negative outside a distance band or on contact."""

    d_min: float = param(0.25, "too close: any front/right sonar reads below this (m)", 0.0, 6.5)
    d_max: float = param(0.75, "too far: every right-side sonar reads above this (m)", 0.0, 6.5)
    close_sonars: tuple[int, ...] = param((11, 12, 13, 14, 15, 0, 1), "sonars checked for 'too close'", 0, 15)
    side_sonars: tuple[int, ...] = param((11, 12, 13), "right-side sonars checked for 'too far'", 0, 15)
    negative: float = param(-1.0, "reinforcement when the behaviour is wrong", -1e6, 0.0)
    failure_negatives: int = param(
        3, "proper control ends after this many consecutive negative reinforcements (a local problem)", 1, 1000
    )


@dataclass(frozen=True)
class DoorTraversalParams:
    """Door traversal: negative on contact, too far from the door, or not facing it (section III.C)."""

    d_far: float = param(3.5, "too far from the door centre (m)", 0.0, 100.0, lo_open=True)
    max_bearing_deg: float = param(
        70.0, "not facing the door: bearing to the door centre beyond this (deg)", 0.0, 180.0
    )
    passed_margin: float = param(
        0.3, "the door is traversed once the robot centre is this far past the door line (m)", 0.0, 10.0
    )
    episode_steps: int = param(200, "steps an attempt may take before it counts as failed", 1, 100000)
    negative: float = param(-1.0, "reinforcement when the behaviour is wrong", -1e6, 0.0)
    failure_negatives: int = param(
        3, "proper control ends after this many consecutive negative reinforcements (a local problem)", 1, 1000
    )


@dataclass(frozen=True)
class LearningLoopParams:
    """How the training loop itself is executed (docs/PERFORMANCE.md, "The compiled learning loop")."""

    backend: str = param(
        "reference",
        "'reference': pymunk + the Python learners (the node graph's twin bit for bit, checkpoints and "
        "--resume); 'compiled': the whole training loop in numba kernels (wall following only, no "
        "checkpoints; a run is a pure function of (config, seed) but not the reference's frames)",
        choices=("reference", "compiled"),
    )


@dataclass(frozen=True)
class LearningConfig:
    """Everything one learning run needs; ``config/params/*.yaml`` override parts of it."""

    task: str = param("wall_following", "task to learn", choices=("wall_following", "door_traversal"))
    algo: str = param("rlga", "learning algorithm", choices=("rlga", "ttd"))
    train_map: str = param(
        "training",
        "map the robot learns in; several comma-separated (e.g. training,learn_tloop): the robot moves to "
        "the next map, round robin, at every restart (docs/LEARNING.md, 'Learning in several maps')",
    )
    som: str = param("wall_following", "trained state encoder (name in config/som or a path)")
    ttd: TTDParams = TTDParams()
    rlga: RLGAParams = RLGAParams()
    baseline: BaselineParams = BaselineParams()
    replay: ReplayParams = ReplayParams()
    convergence: ConvergenceParams = ConvergenceParams()
    wall_following: WallFollowingParams = WallFollowingParams()
    door_traversal: DoorTraversalParams = DoorTraversalParams()
    robot: RobotConfig = RobotConfig()
    sonar: SonarConfig = SonarConfig()
    learning: LearningLoopParams = LearningLoopParams()


_SECTIONS = {f.name: f for f in dataclasses.fields(LearningConfig) if dataclasses.is_dataclass(f.default)}


def learning_config_from_mapping(
    data: Mapping[str, Any], where: str = "", base: LearningConfig | None = None
) -> LearningConfig:
    """Nested mapping (as in the YAML files) → LearningConfig; sections merge onto ``base``."""
    base = base or LearningConfig()
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or 'config'}: expected a mapping at top level, got {type(data).__name__}")
    flat, nested = {}, {}
    for k, v in data.items():
        (nested if k in _SECTIONS else flat)[k] = v
    obj = from_mapping(LearningConfig, flat, where, base)
    for k, v in nested.items():
        if not isinstance(v, Mapping):
            raise ConfigError(f"{where}{k}: expected a mapping, got {_short(v)}")
        sec = from_mapping(type(getattr(base, k)), v, f"{where}{k}.", getattr(obj, k))
        if hasattr(sec, "validate"):  # the simulator's own cross-field checks
            try:
                sec.validate()
            except ValueError as e:
                raise ConfigError(f"{where}{k}.{e}") from None
        obj = dataclasses.replace(obj, **{k: sec})
    check_relations(obj, where)
    return obj


#: Checks between fields of one section: (section, test, message). The learners check them too, but
#: only when a run is built; here a bad file is refused when it is read, naming the keys.
RELATIONS: list[tuple[str, Callable[[Any], bool], str]] = [
    ("wall_following", lambda p: p.d_min < p.d_max, "d_min ({p.d_min}) must be < d_max ({p.d_max})"),
    (
        "rlga",
        lambda p: p.population_min <= p.population_max,
        "population_min ({p.population_min}) must be <= population_max ({p.population_max})",
    ),
    (
        "replay",
        lambda p: p.buffer_steps == 0 or p.buffer_steps >= p.segment_steps,
        "buffer_steps ({p.buffer_steps}) must be 0 (off) or >= segment_steps ({p.segment_steps})",
    ),
]


def check_relations(cfg: "LearningConfig", where: str = "") -> None:
    for section, ok, message in RELATIONS:
        p = getattr(cfg, section, None)
        if p is not None and not ok(p):
            raise ConfigError(f"{where}{section}.{message.format(p=p)}")


def resolve_params(name_or_path: str | Path) -> Path:
    """A bare name ('manual') means ``config/params/manual.yaml``; anything else is a path."""
    from .paths import config_dir

    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists() or len(p.parts) > 1:
        if not p.exists():
            raise ConfigError(f"{p}: parameter file not found")
        return p
    candidate = config_dir() / "params" / f"{p}.yaml"
    if not candidate.exists():
        known = sorted(q.stem for q in (config_dir() / "params").glob("*.yaml"))
        raise ConfigError(f"parameter set {str(p)!r} not found in {candidate.parent}; known: {known}")
    return candidate


def load_learning_config(
    paths: list[str | Path] | tuple = (), overrides: Mapping[str, Any] | None = None
) -> LearningConfig:
    """Load parameter files in order (later override earlier), then dotted ``overrides`` like {'ttd.beta': 0.3}."""
    cfg = LearningConfig()
    for p in paths:
        path = resolve_params(p)
        data = load_yaml_file(path, what="parameter file", expect=dict, error=ConfigError)
        cfg = learning_config_from_mapping(data, f"{path}: ", cfg)
    if overrides:
        nested: dict[str, Any] = {}
        for key, v in overrides.items():
            if not isinstance(key, str) or not key:
                raise ConfigError(f"override {key!r}: expected a dotted parameter name such as ttd.beta")
            head, _, tail = key.partition(".")
            if tail:
                sec = nested.setdefault(head, {})
                if not isinstance(sec, dict):
                    raise ConfigError(f"override {head}: is a section, cannot also be set to {_short(sec)}")
                sec[tail] = v
            elif head in nested and isinstance(nested[head], dict):
                raise ConfigError(f"override {head}: is a section, cannot also be set to {_short(v)}")
            else:
                nested[head] = v
        cfg = learning_config_from_mapping(nested, "override ", cfg)
    return cfg


def parse_overrides(items: list[str] | tuple = ()) -> dict[str, Any]:
    """``--set key=value`` items as {key: value}: the value read as YAML (numbers, booleans, lists), a number
    like ``1e-3`` as a float (YAML 1.1 would keep it text); ConfigError for an item without ``=``."""
    from .safe_load import load_yaml_text

    out = {}
    for it in items or []:
        key, sep, val = it.partition("=")
        if not sep:
            raise ConfigError(f"--set expects key=value, got {it!r}")
        value = load_yaml_text(val, f"--set {key.strip()}", error=ConfigError, max_bytes=1 << 16)
        if isinstance(value, str):  # 1e-3: a number on the command line, text in YAML 1.1
            try:
                value = float(value) if value.strip().lower() not in ("nan", "inf", "-inf", "+inf") else value
            except ValueError:
                pass
        out[key.strip()] = value
    return out


def task_preset(task: str) -> Path:
    """``config/tasks/<task>.yaml``: a task's maps and settings, read before the user's parameter files."""
    from .paths import config_dir

    return config_dir() / "tasks" / f"{task}.yaml"


def load_task_config(
    task: str, params: list[str | Path] | tuple = (), overrides: Mapping[str, Any] | None = None
) -> LearningConfig:
    """:func:`load_learning_config` of the task preset, then ``params`` (names or files), then ``overrides``."""
    return load_learning_config([task_preset(task), *params], overrides)


def config_from_options(
    task: str,
    params: list[str | Path] | tuple,
    sets: list[str] | tuple = (),
    algo: str | None = None,
    budget_minutes: float | None = None,
) -> LearningConfig:
    """The LearningConfig of ``rlga learn``/``demo``/``learn-offline``: the task preset, ``--params`` files,
    ``--set`` items, ``--algo`` (unless a ``--set algo=`` names it) and ``--budget-minutes`` (if given)."""
    overrides = parse_overrides(sets)
    if algo is not None:
        overrides.setdefault("algo", algo)
    if budget_minutes is not None:
        overrides["convergence.budget_minutes"] = budget_minutes
    return load_task_config(task, params, overrides)
