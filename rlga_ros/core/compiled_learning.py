"""The compiled learning loop (``learning.backend: compiled``): the whole training run in numba kernels.

Why: with the judge compiled (:mod:`.compiled`), what capped learning was the training step in Python —
pymunk, the numpy sonar, the SOM, the generator-protocol learner (~130 µs a robot step, issue 12). Here
the training simulator (the judge's own kernels with sensor noise), the reinforcement and
``ProperControl``, TTD(λ,m) and the Markov counts, and the learners' control logic run in
:mod:`.learning_kernels`; the driver below keeps the reference objects (the learner's Q-table, transition
counts, locked/focus masks and population *are* the kernel's arrays) and does in Python what happens once
per local problem or generation, with the reference code itself: :meth:`RLGALearner.mutable_mask` (the
steady vector χ) and :mod:`.genetic`'s operators with the learner's numpy generator. Convergence checks
are the run's own :class:`~.evaluation.ConvergenceCheck` (compiled rollouts), called when the kernel
returns at a check boundary — a plain return with resumable state rather than ``numba.objmode``: the
check needs the policy as a fresh array and the session's records, which are Python objects anyway, and
one return per 200 steps costs nothing measurable.

Random numbers: the kernel's sensor noise and the learner's own draws (ε-greedy, restart poses) use
numba's generator, seeded with ``kernel_seed(training simulator seed)`` at the start; the checks'
compiled rollouts re-seed that generator, so the driver saves and restores its state around each check.
The GA's draws use the learner's numpy generator as in the reference. Experience replay (``replay.*``)
keeps the reference's buffer in the kernel (:mod:`.compiled_replay`); its draws come from numba's
generator. A run is therefore a pure function of (config, seed), with its own streams: not the
reference's frames, the same statistics (checked on 30 seeds, docs/PERFORMANCE.md). What the kernel does
not implement is refused (:func:`refuse_unsupported`).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Callable

import numpy as np

from . import compiled, compiled_replay
from .config import ConfigError
from .genetic import initial_population, next_generation, population_size
from .learning_layout import (
    B_ON,
    F_START,
    G_FLAGS,
    G_GREEDY,
    G_TIMELINE,
    J_ALGO,
    J_BACKTRACK,
    J_BUDGET,
    J_CHECK_EVERY,
    J_CLOSE_TRAJ,
    J_LEARNT_MARGIN,
    J_M,
    J_PROBLEM_NEG,
    J_REPLAYS,
    J_RESET_AFTER,
    J_SOLVE_MARGIN,
    L_BETA,
    L_EPS,
    L_GAMMA,
    L_LAM,
    M_EVAL_BEGIN,
    M_GREEDY,
    M_GREEDY_BEGIN,
    M_RESTART,
    N_LF,
    N_LI,
    N_LP,
    N_LS,
    R_BUDGET,
    R_CHECK,
    R_EXPLORE,
    R_GENERATION,
    R_GROW,
    R_REPLAY,
    R_RESTART,
    S_CHROM,
    S_EPISODES,
    S_GEN,
    S_GROW,
    S_HORIZON,
    S_LAST,
    S_LOCKED,
    S_LP,
    S_MODE,
    S_NEG,
    S_NPOP,
    S_REPLAYS,
    S_RESTART_READY,
    S_STEPS,
    S_TELEPORTS,
    S_TL_N,
    S_UNSOLVED,
)
from .learning_maps import MapRotation, restart_pose
from .session import CheckRecord, SessionResult, negatives_per_window

BACKENDS = ("reference", "compiled")

#: RL-GA options whose non-default values the kernel does not implement (key → the value it implements)
_RLGA_DEFAULT_ONLY = {
    "confirm_solution": False,
    "revisit_steps": 0,
    "imprint_replays": 0,
    "mutation_rule": "paper",
    "selection": "tournament",
    "crossover": "uniform",
}


def refuse_unsupported(cfg) -> None:
    """One line naming the key and value the compiled loop does not implement (never silently ignored)."""
    key = "learning.backend"
    compiled.require_numba(key)
    if cfg.task != "wall_following":
        raise ConfigError(f"{key}: 'compiled' covers task wall_following only, not {cfg.task!r} (set {key}=reference)")
    if cfg.algo == "rlga":
        for name, want in _RLGA_DEFAULT_ONLY.items():
            got = getattr(cfg.rlga, name)
            if got != want:
                raise ConfigError(
                    f"rlga.{name}: {got!r} is not implemented by {key}=compiled (only {want!r}); set {key}=reference"
                )


class CompiledSession:
    """A learning run in the kernels with :class:`~.session.LearningSession`'s interface (``run``,
    ``result``, ``robot_steps``, ``negative_flags``, ``checks``, ``timeline``, ``minutes`` ...)."""

    #: where the per-generation work runs: 'compiled' (:mod:`.genetic_kernels`, numba's generator) or
    #: 'python' (:meth:`RLGALearner.mutable_mask` and :mod:`.genetic` with the learner's generator: with
    #: noiseless sonar a run is then the reference run step for step; the tests use it)
    ga = "compiled"

    #: pass None for what a run never uses (the RL-GA's arrays in a TTD run, the replay buffer when replay
    #: is off), so that its kernel specialisation compiles without that code; False: pass everything, one
    #: specialisation for all runs (the tests compare the two runs bit for bit)
    specialise = True

    def __init__(self, run, noise_seed: int, on_check: Callable[[CheckRecord], None] | None = None):
        """``run``: the :class:`~.learning.LearningRun` whose learner, check, world and encoder it drives;
        ``noise_seed``: the training simulator's seed (numba's generator gets ``kernel_seed`` of it)."""
        from . import learning_kernels

        cfg = run.cfg
        refuse_unsupported(cfg)
        self._cfg = cfg
        self._k = learning_kernels
        self.learner, self.check, self.p = run.learner, run.check, cfg.convergence
        self.period = cfg.robot.control_period
        self.on_check = on_check
        self.checks: list[CheckRecord] = []
        self.finished = self.converged = False
        self._budget_steps = int(round(self.p.budget_minutes * 60.0 / self.period))
        self._t0 = time.perf_counter()
        self.seed_noise = compiled.kernel_seed(noise_seed)
        self._seeded = False

        # the world, encoder, task and actions: the judge's packing (one kernel layout for both)
        task, enc = run.task, run.encoder
        if isinstance(task, MapRotation):  # several learning maps: one packing each, swapped at restarts
            judges = [
                compiled.CompiledJudge(w, enc, t, run.actions, cfg.robot, cfg.sonar)
                for w, t in zip(task.worlds, task.tasks)
            ]
        else:
            judges = [compiled.CompiledJudge(run.world, enc, task, run.actions, cfg.robot, cfg.sonar)]
        packed = ("angular", "seg", "rays", "fp", "ip", "sel", "m1", "c1", "table", "close", "side")
        self._worlds = [tuple(getattr(j, k) for k in packed) for j in judges]  # learn_loop's world arguments
        self._world = self._worlds[0]
        judge = judges[0]
        if judge.n_states != run.learner.n_states:  # the kernels do not bounds-check a state
            raise ConfigError(
                f"som: the encoder's table names {judge.n_states} states but it has {run.learner.n_states}"
            )
        n = judge.n
        self._scratch = (np.empty(n), np.empty(n), np.zeros((8, 2)), np.zeros(8))

        lr = self.learner
        algo = 1 if lr.algo == "rlga" else 0
        t = cfg.ttd
        self.lp = np.zeros(N_LP)
        self.lp[L_BETA], self.lp[L_GAMMA], self.lp[L_LAM] = t.beta, t.gamma, t.lam
        self.li = np.zeros(N_LI, np.int64)
        self.li[J_ALGO], self.li[J_M] = algo, t.m
        self.li[J_CHECK_EVERY], self.li[J_BUDGET] = self.p.check_every_steps, self._budget_steps
        if algo == 0:
            self.lp[L_EPS] = cfg.baseline.epsilon
            self.li[J_RESET_AFTER] = cfg.baseline.reset_after_negatives
            self.locked = np.zeros(lr.n_states, dtype=np.bool_)
            self.focus = np.zeros(lr.n_states, dtype=np.bool_)
        else:
            rp = cfg.rlga
            self.li[J_PROBLEM_NEG] = lr.problem_negatives
            self.li[J_BACKTRACK], self.li[J_SOLVE_MARGIN] = rp.backtrack_steps, rp.solve_margin
            self.li[J_LEARNT_MARGIN], self.li[J_REPLAYS] = rp.learnt_margin, rp.replays
            self.li[J_CLOSE_TRAJ] = int(rp.markov_close_trajectory)
            self.locked, self.focus = lr.locked, lr.focus
        self.ls = np.zeros(N_LS, np.int64)
        self.ls[S_MODE], self.ls[S_LAST] = M_RESTART, -1
        self.lf = np.zeros(N_LF)
        m = t.m
        self._ring = (np.zeros(m, np.int64), np.zeros(m, np.int64), np.zeros(m), np.zeros(2, np.int64))
        self._flags = np.zeros(min(self._budget_steps, 1 << 16) + 1, np.uint8)
        self._tl = np.zeros((256, 3), np.int64)
        self._gs = np.zeros(4096, np.int64)
        self._gp = np.zeros((4096, 3))
        h = (cfg.rlga.backtrack_steps + cfg.rlga.solve_margin + 2) if algo else 2
        self._eval = (np.zeros(h, np.int64), np.zeros(h, np.int64), np.zeros(h))
        self._best = (np.zeros(h, np.int64), np.zeros(h, np.int64), np.zeros(h))
        self._pop = np.zeros((1, lr.n_states), np.int64)
        self._mutable = np.zeros(lr.n_states, np.bool_)
        self._fitness = np.zeros(1)
        self._record, self._stalled, self._gens = -np.inf, 0, 0  # this local problem's generation loop
        self._rng_state = None
        self._active = np.zeros(lr.n_states, np.bool_)
        #: experience replay's buffer in the kernel (:mod:`.compiled_replay`; a dummy when off)
        self._rep = compiled_replay.make_state(cfg.replay.used_by(cfg.algo), self.lp, m, learning_kernels.ttd_powers)
        self._m = m
        self._algo, self._replaying = algo, bool(self._rep[0][B_ON])
        if algo:
            from . import genetic_kernels

            self._gk = genetic_kernels

    # -- LearningSession's interface -------------------------------------------------------------------
    @property
    def robot_steps(self) -> int:
        return int(self.ls[S_STEPS])

    @property
    def minutes(self) -> float:
        return self.robot_steps * self.period / 60.0

    @property
    def negative_flags(self) -> bytearray:
        return bytearray(self._flags[: self.robot_steps].tobytes())

    @property
    def timeline(self) -> list[list[int]]:
        return self._tl[: self.ls[S_TL_N]].tolist()

    def negatives_per_window(self, window_minutes: float = 4.7) -> np.ndarray:
        return negatives_per_window(self.negative_flags, self.period, window_minutes)

    def result(self) -> SessionResult:
        self._sync_stats()
        if self._replaying:  # the learner's (reference) buffer object shows the kernel's
            self.learner.replay_buffer = self.replay_buffer()
        return SessionResult(
            algo=self.learner.algo,
            converged=self.converged,
            learning_steps=self.robot_steps,
            learning_minutes=self.minutes,
            checks=list(self.checks),
            wall_seconds=time.perf_counter() - self._t0,
            stats=asdict(self.learner.stats),
            timeline=self.timeline,
        )

    def run(self, env=None, progress=None, progress_every: int = 200, on_observe=None) -> SessionResult:
        """Learn until convergence or the budget (``env`` is ignored: the simulator is in the kernel)."""
        if on_observe is not None:
            raise ConfigError(
                "learning.backend: 'compiled' has no per-observation hook (checkpoints); set learning.backend=reference"
            )
        from .kernels import seed_noise

        if not self._seeded:
            seed_noise(self.seed_noise)
            self._seeded = True
        elif self._rng_state is not None:
            _set_rng(self._rng_state)
        while not self.finished:
            code = self._call()
            if code == R_CHECK:
                self._do_check()
                if progress:
                    self._sync_stats()
                    progress(self)
            elif code == R_BUDGET:
                self.finished = True
            elif code == R_GROW:
                self._grow(int(self.ls[S_GROW]))
            elif code == R_RESTART:
                self._restart()
            elif code == R_EXPLORE:
                self._explore_begin()
            elif code == R_GENERATION:
                self._generation_end()
            elif code == R_REPLAY:  # experience replay's burst, a kernel of its own (then the step goes on)
                self._k.replay_burst(self.learner.q, self._m, self._rep)
            else:  # pragma: no cover - a kernel bug
                raise RuntimeError(f"compiled learning loop returned {code}")
        self._rng_state = _get_rng()
        return self.result()

    # -- the driver -------------------------------------------------------------------------------------
    def _call(self) -> int:
        lr = self.learner
        tr = lr.transitions
        rs, ra, rr, rc = self._ring
        raw, r, nrm, pen = self._scratch
        ga = (self._gs, self._gp, self._pop, self._mutable, self._fitness, *self._eval, *self._best)
        rep = self._rep
        if self.specialise:  # None for what this run never uses: the kernel compiles without that code
            ga, rep = ga if self._algo else None, rep if self._replaying else None
        return self._k.learn_loop(
            self.ls, self.li, self.lp, self.lf,
            lr.q, tr.counts, tr.visits, tr.starts, tr.ends, self.locked, self.focus,
            rs, ra, rr, rc,
            self._flags, self._tl, ga,
            *self._world,
            raw, r, nrm, pen, rep,
        )  # fmt: skip

    def replay_buffer(self):
        """The kernel's experience replay buffer as a :class:`~.replay.ReplayBuffer` (None when off)."""
        cfg = self._cfg
        return compiled_replay.to_buffer(self._rep, cfg.replay.used_by(cfg.algo), cfg.ttd)

    def _grow(self, which: int) -> None:
        if which == G_FLAGS:
            n = min(2 * len(self._flags), self._budget_steps + 1)
            self._flags = np.concatenate([self._flags, np.zeros(max(n - len(self._flags), 1), np.uint8)])
        elif which == G_GREEDY:
            self._gs = np.concatenate([self._gs, np.zeros_like(self._gs)])
            self._gp = np.concatenate([self._gp, np.zeros_like(self._gp)])
        elif which == G_TIMELINE:
            self._tl = np.concatenate([self._tl, np.zeros_like(self._tl)])
        else:  # pragma: no cover
            raise RuntimeError(f"unknown buffer {which}")

    def _do_check(self) -> None:
        saved = _RNG.save()  # the check's compiled rollouts re-seed numba's generator
        try:
            res = self.check(np.argmax(self.learner.q, axis=1))
        finally:
            _RNG.restore(saved)
        rec = CheckRecord(
            self.robot_steps, self.minutes, res.proper_steps, res.converged,
            int(res.extra.get("passed", int(res.converged))),
        )  # fmt: skip
        self.checks.append(rec)
        if self.on_check:
            self.on_check(rec)
        if res.converged:
            self.finished = self.converged = True

    def _restart(self) -> None:
        """A restart pose from the task's own sampler with the learner's generator (as the reference does:
        the GA and the restarts share that stream); with several learning maps, in the next map."""
        w, world = restart_pose(self.learner.task, self.learner.rng, self.robot_steps)  # through the wire in the kernel
        if world is not None:  # several learning maps: the next one's walls from this teleport on
            self._world = self._worlds[world]
        self.lf[F_START], self.lf[F_START + 1], self.lf[F_START + 2] = float(w.x), float(w.y), float(w.theta)
        self.ls[S_RESTART_READY] = 1

    def _explore_begin(self) -> None:
        """:meth:`RLGALearner.explore`'s prologue: the mutable mask, the population."""
        lr, p = self.learner, self.learner.params
        lr.stats.local_problems = int(self.ls[S_LP])
        lr._last_state = None if self.ls[S_LAST] < 0 else int(self.ls[S_LAST])
        mutable = self._mutable_mask()
        if lr.population is None:
            if self.ga == "python":
                lr.population = initial_population(lr.q, mutable, p.population_initial, lr.rng, p.mutation_rule)
            else:
                lr.population = self._gk.initial_population(lr.q, mutable, p.population_initial)
        else:
            lr.population[0] = np.argmax(lr.q, axis=1)
        self._record, self._stalled, self._gens = -np.inf, 0, 0
        self._start_generation(mutable)

    def _mutable_mask(self) -> np.ndarray:
        """:meth:`RLGALearner.mutable_mask` (the reference itself with ``ga='python'``)."""
        lr = self.learner
        lr._last_state = None if self.ls[S_LAST] < 0 else int(self.ls[S_LAST])  # χ's virtual end
        if self.ga == "python":
            return lr.mutable_mask()
        p, tr, gk = lr.params, lr.transitions, self._gk
        if p.markov_filter:
            end = lr.markov_open_end()
            chi = (
                tr.counts, tr.visits, tr.starts, tr.ends, p.markov_threshold, p.markov_relative,
                -1 if end is None else end, self._active,
            )  # fmt: skip
            # the closed form first: the LU solve's kernel compiles only if a chain is ever unbalanced
            if not (gk.active_states_balanced(*chi) or gk.active_states(*chi)):
                self._active[:] = tr.active_states(p.markov_threshold, p.markov_relative, end)  # its fallback
            lr.stats.active_states = int(self._active.sum())
        out = np.empty(lr.n_states, np.bool_)
        gk.mutable_mask(lr.locked, lr.focus, self._active, p.mutable_scope == "last_k", p.markov_filter, out)
        return out

    def _start_generation(self, mutable: np.ndarray) -> None:
        pop = self.learner.population
        self._pop = np.ascontiguousarray(pop, dtype=np.int64)
        self._mutable = np.ascontiguousarray(mutable, dtype=np.bool_)
        self._fitness = np.full(len(pop), -np.inf)
        self.ls[S_NPOP], self.ls[S_CHROM] = len(pop), 0
        self.ls[S_MODE] = M_EVAL_BEGIN

    def _generation_end(self) -> None:
        """The rest of a generation of :meth:`RLGALearner.explore`: the next population, and whether the
        problem is solved (greedy carries on from here), still open, or given up (restart)."""
        lr, p = self.learner, self.learner.params
        n_eval = int(self.ls[S_CHROM])
        fitness = self._fitness[:n_eval]
        best = float(fitness.max())
        horizon = int(self.ls[S_HORIZON])
        lr.stats.generations = int(self.ls[S_GEN])
        lr.stats.local_problems = int(self.ls[S_LP])
        size = population_size(max(best, 0.0) / horizon, p.population_min, p.population_max)
        mutable = self._mutable_mask()
        if self.ga == "python":
            lr.population = next_generation(
                lr.population[:n_eval], fitness, lr.q, mutable, size, lr.rng, p.mutation_rule,
                p.tournament_size, p.crossover_rate, p.selection, p.crossover,
            )  # fmt: skip
        else:
            lr.population = self._gk.next_generation(
                self._pop, n_eval, self._fitness, lr.q, mutable, size, p.tournament_size, p.crossover_rate
            )
        lr.stats.population = len(lr.population)
        self._gens += 1
        if best >= horizon:
            self.ls[S_MODE] = M_GREEDY_BEGIN
            return
        self._stalled = self._stalled + 1 if best <= self._record else 0
        self._record = max(self._record, best)
        if self._stalled >= p.stall_generations or self._gens >= p.max_generations:
            self.ls[S_UNSOLVED] += 1
            self.ls[S_MODE] = M_RESTART
            return
        self._start_generation(mutable)

    def _sync_stats(self) -> None:
        """The kernel's counters into :class:`~.learner.LearnerStats` (same fields as the reference)."""
        st, ls = self.learner.stats, self.ls
        st.robot_steps = int(ls[S_STEPS])
        st.negatives = int(ls[S_NEG])
        st.teleports = int(ls[S_TELEPORTS])
        st.episodes_done = int(ls[S_EPISODES])
        if self.learner.algo == "rlga":
            st.local_problems, st.generations = int(ls[S_LP]), int(ls[S_GEN])
            st.unsolved, st.replays, st.locked_states = int(ls[S_UNSOLVED]), int(ls[S_REPLAYS]), int(ls[S_LOCKED])
            st.phase = "greedy" if ls[S_MODE] in (M_GREEDY_BEGIN, M_GREEDY) else "explore"
        else:
            st.phase = "ttd"
        st.extra.update(compiled_replay.stats(self._rep))
        lr = self.learner
        lr._last_state = None if ls[S_LAST] < 0 else int(ls[S_LAST])


def _get_rng():
    from numba import _helperlib

    return _helperlib.rnd_get_state(_helperlib.rnd_get_np_state_ptr())


class _RngSnapshot:
    """Save and restore numba's generator (this thread's) around a check as ``rnd_get_state`` /
    ``rnd_set_state`` do (index and the 624 words; the restore drops a cached Gaussian and marks the
    state initialised, as ``rnd_set_state`` does), by copying the words of its struct (``rnd_state_t`` of
    numba's ``_random.c``): ~1 µs instead of ~16 µs for the tuple of 624 ints. Checked once per process
    (the struct's layout, and a save, re-seed and restore against ``rnd_get_state``); if that fails, the
    helpers are used. (test/test_check_cost.py also compares the draws after each way of restoring.)"""

    def __init__(self):
        self._ok = None

    def _setup(self) -> bool:
        import ctypes

        from numba import _helperlib

        from .kernels import seed_noise

        class State(ctypes.Structure):
            _fields_ = [
                ("index", ctypes.c_int),
                ("mt", ctypes.c_uint * 624),
                ("has_gauss", ctypes.c_int),
                ("gauss", ctypes.c_double),
                ("is_initialized", ctypes.c_int),
            ]

        if (State.mt.offset, State.has_gauss.offset, State.gauss.offset) != (4, 2500, 2504):
            return False
        self._ctypes = ctypes
        self._state = State.from_address(_helperlib.rnd_get_np_state_ptr())
        self._words = State.has_gauss.offset  # index and mt
        before = _get_rng()
        try:
            saved = self._save()
            seed_noise(20261223)
            moved = _get_rng() != before
            self._restore(saved)
            return moved and _get_rng() == before and self._state.has_gauss == 0
        finally:
            _set_rng(before)

    def _save(self):
        buf = self._ctypes.create_string_buffer(self._words)
        self._ctypes.memmove(buf, self._ctypes.addressof(self._state), self._words)
        return buf

    def _restore(self, buf) -> None:
        self._ctypes.memmove(self._ctypes.addressof(self._state), buf, self._words)
        self._state.has_gauss, self._state.gauss, self._state.is_initialized = 0, 0.0, 1

    def save(self):
        if self._ok is None:
            self._ok = self._setup()
        return self._save() if self._ok else _get_rng()

    def restore(self, saved) -> None:
        if self._ok:
            self._restore(saved)
        else:
            _set_rng(saved)


_RNG = _RngSnapshot()


def _set_rng(state) -> None:
    from numba import _helperlib

    _helperlib.rnd_set_state(_helperlib.rnd_get_np_state_ptr(), state)


__all__ = ["BACKENDS", "CompiledSession", "refuse_unsupported"]
