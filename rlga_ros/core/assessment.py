"""Judging a fixed policy on many fresh runs: maps × start poses × noise seeds, with Wilson intervals.

Why: one 10-minute run is a noisy draw (issue 8: converged policies passed 5 of 120 re-tests), so a
policy is judged here by the *fraction* of fresh runs it controls properly, per map and per start,
with a 95 % Wilson score interval. Every run is :func:`~rlga_ros.core.evaluation.run_policy` (the
task's own proper-control rule) from one start pose of one map, in a fresh simulator with its own
noise seed (or its compiled twin under ``convergence.rollouts: compiled``,
:class:`~rlga_ros.core.evaluation.Rollouts`). The same function judges a learnt artefact (a state →
action table) and the hand-coded reactive controller (a callable on the raw readings), so their figures
compare directly — and, with the same seeds on the same backend, on identical sensor noise draws
(common random numbers; callables always run on pymunk, so a table judged by the compiled kernels
meets other draws of the same noise).

Seed derivation (:func:`run_seed`): run ``k`` (0-based) from start ``i`` of map ``name`` gets
``SeedSequence([0x65766D70, salt, crc32(name), i, k]).generate_state(2)`` as one 64-bit integer with bit 63
set. Learning's seeds are all below 2**53 today (``learning.seeds``: 32-bit states; the convergence
checks: a 32-bit state × 1,000,003 + the check count, or 32-bit states), so an assessment run never
repeats a noise stream a learning run (or its checks) used. The simulator seeds its sonar noise with
it; the episodic tasks' start sampler gets an independent stream spawned from the same sequence.
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from .actions import ActionSet
from .errors import UsageError
from .evaluation import Rollouts
from .maps import WorldMap, load_map
from .tasks import make_task

#: first word of every assessment seed's entropy ("evmp"); no learning seed uses it
SEED_TAG = 0x65766D70
#: two-sided 95 % normal quantile
Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (no continuity correction) of ``k`` successes in ``n`` trials."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= k <= n:
        raise ValueError(f"wilson: successes {k} outside 0..{n}")
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def run_seed(map_name: str, start: int, k: int, salt: int = 0) -> int:
    """The noise seed of fresh run ``k`` from start ``start`` of map ``map_name`` (module docstring)."""
    ss = np.random.SeedSequence([SEED_TAG, salt, zlib.crc32(map_name.encode()), start, k])
    lo, hi = (int(x) for x in ss.generate_state(2, np.uint32))
    return (1 << 63) | ((hi & 0x7FFFFFFF) << 32) | lo


@dataclass(frozen=True)
class Proportion:
    """``k`` proper runs out of ``n`` with the 95 % Wilson interval."""

    k: int
    n: int

    @property
    def fraction(self) -> float:
        return self.k / self.n if self.n else float("nan")

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.k, self.n)

    def to_dict(self) -> dict:
        lo, hi = self.interval
        return {"proper": self.k, "runs": self.n, "fraction": self.fraction, "wilson95": [lo, hi]}

    def __str__(self) -> str:
        lo, hi = self.interval
        return f"{self.k:>5}/{self.n:<5} {self.fraction:8.3f}  [{lo:.3f}, {hi:.3f}]"


@dataclass(frozen=True)
class RunRecord:
    """One fresh run: where it started, its seed, and how it ended (``end`` = x, y where it stopped)."""

    map: str
    start: int
    k: int
    seed: int
    proper: bool
    proper_steps: int
    steps: int
    negatives: int
    failure_reason: str
    end: tuple[float, float]


@dataclass
class Assessment:
    """All runs of one :func:`assess` call, with per-map / per-start summaries."""

    label: str
    steps: int
    seeds: int
    salt: int
    period: float = 0.3  # control period [s] of every run (``robot.control_period``): steps → robot-minutes
    runs: list[RunRecord] = field(default_factory=list)
    maps: list[str] = field(default_factory=list)
    wall_seconds: float = 0.0
    cpu_seconds: float = 0.0

    def _prop(self, keep: Callable[[RunRecord], bool]) -> Proportion:
        sel = [r for r in self.runs if keep(r)]
        return Proportion(sum(r.proper for r in sel), len(sel))

    def per_map(self) -> dict[str, Proportion]:
        return {m: self._prop(lambda r, m=m: r.map == m) for m in self.maps}

    def per_start(self, map_name: str) -> dict[int, Proportion]:
        starts = sorted({r.start for r in self.runs if r.map == map_name})
        return {i: self._prop(lambda r, i=i: r.map == map_name and r.start == i) for i in starts}

    def total(self) -> Proportion:
        return self._prop(lambda r: True)

    def failure_places(self, map_name: str, cell: float = 1.0) -> list[tuple[tuple[float, float], int]]:
        """Where the failed runs of ``map_name`` stopped, counted per ``cell``-metre square (its centre),
        most frequent first."""
        counts: dict[tuple[float, float], int] = {}
        for r in self.runs:
            if r.map == map_name and not r.proper:
                key = tuple(round((math.floor(v / cell) + 0.5) * cell, 3) for v in r.end)
                counts[key] = counts.get(key, 0) + 1
        return sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))

    def table(self, per_start: bool = True) -> str:
        """The printed report: one row per map (and per start), proper/runs, fraction, Wilson 95 %."""
        lines = [
            f"{self.label}: {self.steps}-step runs ({self.steps * self.period / 60:g} robot-min at {self.period:g} s), "
            f"{self.seeds} fresh noise seeds per start",
            f"{'map':<22} {'proper/runs':^11} {'fraction':>8}  95% Wilson interval",
        ]
        for m, prop in self.per_map().items():
            lines.append(f"{m:<22} {prop}")
            if per_start:
                for i, sp in self.per_start(m).items():
                    lines.append(f"{'  start ' + str(i):<22} {sp}")
            places = self.failure_places(m)
            if places:
                lines.append(
                    "  failed near (1 m cells): "
                    + ", ".join(f"({x:g}, {y:g}) x{c}" for (x, y), c in places[:4])
                    + (", ..." if len(places) > 4 else "")
                )
        if len(self.maps) > 1:
            lines.append(f"{'all maps':<22} {self.total()}")
        lines.append(f"{len(self.runs)} runs in {self.wall_seconds:.1f} s wall, {self.cpu_seconds:.1f} s CPU")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        maps = {}
        for m, prop in self.per_map().items():
            maps[m] = dict(
                prop.to_dict(),
                starts={str(i): sp.to_dict() for i, sp in self.per_start(m).items()},
                failed_near=[{"cell_centre": list(xy), "failures": c} for xy, c in self.failure_places(m)],
            )
        return {
            "label": self.label,
            "steps": self.steps,
            "control_period": self.period,
            "seeds_per_start": self.seeds,
            "salt": self.salt,
            "seed_rule": "SeedSequence([0x65766D70, salt, crc32(map), start, k]).generate_state(2) | 2**63",
            "total": self.total().to_dict(),
            "maps": maps,
            "wall_seconds": self.wall_seconds,
            "cpu_seconds": self.cpu_seconds,
            "runs": [asdict(r) for r in self.runs],
        }


def _start_indices(world: WorldMap, starts: str | Sequence[int]) -> list[int]:
    if isinstance(starts, str):
        if starts != "all":
            raise UsageError(f"starts: expected 'all' or a list of start indices, got {starts!r}")
        return list(range(len(world.starts)))
    out = [int(i) for i in starts]
    bad = [i for i in out if not 0 <= i < len(world.starts)]
    if bad:
        raise UsageError(
            f"starts: {bad} outside the {len(world.starts)} starts (0..{len(world.starts) - 1}) of map {world.name!r}"
        )
    return out


def assess(
    policy,
    maps: Iterable[str | WorldMap],
    *,
    encoder,
    cfg,
    actions: ActionSet | None = None,
    starts: str | Sequence[int] = "all",
    seeds: int = 10,
    steps: int = 2000,
    salt: int = 0,
    label: str = "policy",
    progress: Callable[[int, int, RunRecord], None] | None = None,
    rollouts: str | None = None,
) -> Assessment:
    """Run ``policy`` greedily for ``steps`` control steps from each start of each map, ``seeds`` times.

    ``policy``: a state → action table, or a callable on the :class:`Observation` (a ``reset()``
    method, if it has one, is called before every run). ``encoder``: the state encoder the table
    indexes (callables get its state too, and may ignore it). ``cfg``: a ``LearningConfig`` giving the
    task, its parameters, robot and sonar models. ``starts``: ``"all"`` or start indices (each must
    exist in every map). ``salt``: another independent set of fresh seeds. ``progress(done, total,
    record)`` is called after every run. ``rollouts``: ``'pymunk'`` or ``'compiled'`` (default: the
    config's ``convergence.rollouts``; callables always run on pymunk).
    """
    if seeds < 1:
        raise UsageError(f"seeds: need at least 1 run per start, got {seeds}")
    if steps < 1:
        raise UsageError(f"steps: need at least 1 step per run, got {steps}")
    actions = actions or ActionSet(linear_speed=cfg.robot.linear_speed)
    worlds = [m if isinstance(m, WorldMap) else load_map(m) for m in maps]
    if not worlds:
        raise UsageError("maps: no map to assess on")
    plan = [(w, i) for w in worlds for i in _start_indices(w, starts)]
    total = len(plan) * seeds
    out = Assessment(
        label=label, steps=steps, seeds=seeds, salt=salt, period=cfg.robot.control_period, maps=[w.name for w in worlds]
    )
    t0, c0 = time.perf_counter(), time.process_time()
    reset = getattr(policy, "reset", None)
    backend = rollouts or getattr(cfg.convergence, "rollouts", "pymunk")
    runners = {}
    for w, i in plan:
        task = make_task(cfg.task, w, cfg)
        runner = runners.get(w.name)
        if runner is None:
            runner = runners[w.name] = Rollouts(w, encoder, task, actions, cfg.robot, cfg.sonar, backend)
        for k in range(seeds):
            seed = run_seed(w.name, i, k, salt)
            if callable(reset):
                reset()
            sampler = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
            res = runner.run(policy, w.starts[i], seed, steps, sampler)
            x, y, _ = res.extra["end"]
            rec = RunRecord(
                w.name,
                i,
                k,
                seed,
                not res.failed,
                res.proper_steps,
                res.steps,
                res.negatives,
                res.failure_reason,
                (round(x, 3), round(y, 3)),
            )
            out.runs.append(rec)
            if progress is not None:
                progress(len(out.runs), total, rec)
    out.wall_seconds, out.cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    return out


def expand_maps(spec: str) -> list[str]:
    """``"training,test,eval"`` → map names; ``eval`` stands for every shipped evaluation-only map."""
    from .eval_maps import evaluation_maps

    out: list[str] = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        names = evaluation_maps() if item == "eval" else [item]
        out += [n for n in names if n not in out]
    if not out:
        raise UsageError(f"--maps: no map named in {spec!r}")
    return out


def parse_starts(spec: str) -> str | list[int]:
    """``"all"`` or a comma list of start indices (``"0,2,5"``)."""
    if spec.strip() == "all":
        return "all"
    try:
        return [int(s) for s in spec.split(",") if s.strip()]
    except ValueError:
        raise UsageError(f"--starts: expected 'all' or a comma list of start indices, got {spec!r}") from None


def assess_artifact(directory: str | Path, maps: Iterable[str | WorldMap], **kw) -> Assessment:
    """:func:`assess` a saved greedy policy with its own encoder, task, robot and sonar models."""
    from .policy import SavedPolicy

    sp = SavedPolicy.load(directory)
    kw.setdefault("label", f"{directory} ({sp.label})")
    return assess(sp.policy, maps, encoder=sp.encoder, cfg=sp.cfg, actions=sp.actions, **kw)


def reactive_config():
    """The LearningConfig the reactive baseline is judged under: the wall-following preset, manual params."""
    from .config import load_task_config

    return load_task_config("wall_following", ["manual"], {})


def assess_reactive(maps: Iterable[str | WorldMap], params=None, cfg=None, **kw) -> Assessment:
    """:func:`assess` the hand-coded reactive wall follower (:mod:`.reactive`) on the default encoder."""
    from .learning import resolve_som
    from .reactive import ReactiveParams, ReactiveWallFollower
    from .som import StateEncoder

    cfg = cfg or reactive_config()
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    policy = ReactiveWallFollower(actions, params or ReactiveParams())
    kw.setdefault("label", "reactive wall follower")
    return assess(policy, maps, encoder=StateEncoder.load(resolve_som(cfg.som)), cfg=cfg, actions=actions, **kw)
