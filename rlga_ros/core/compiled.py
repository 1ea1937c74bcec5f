"""Compiled (numba) kernels of the judge's hot path: sonar ring, robot motion with wall contact, SOM
winner search, and a whole greedy rollout with its proper-control check.

Why: a convergence check or a fresh re-test is thousands of simulator steps of a *fixed* policy, and in
Python each step costs ~80 µs of numpy call overhead and pymunk wrappers (issue 12). The same
arithmetic compiled with numba (``@njit(cache=True)``: compiled once per machine, then loaded from the
cache) runs a rollout step in a few µs. The pymunk :class:`~rlga_ros.core.simulator.Simulator` stays
the reference and the sim node's physics; these kernels re-implement its model for straight walls:

- sonar: the same cones, rays, incidence rule (hard threshold without noise, the soft specular band
  with noise), Gaussian noise, specular misses and clipping as :mod:`.sonar` (float64 geometry instead
  of the reference's float32: readings agree to ~1e-5 m);
- motion: what chipmunk does with the simulator's settings — per substep the commanded velocity minus
  its component into the walls touched in the previous substep, position integrated with that velocity
  plus the contact bias velocity, circle-vs-capsule contacts (wall half-thickness ``WALL_RADIUS``), the
  bias impulse (``collision_slop``, ``collision_bias``) solved by 10 Gauss-Seidel iterations, the bumper
  set by any contact in the period;
- the wire (float32 readings, quaternion start poses), the SOM winner search, wall following's
  reinforcement and :class:`~rlga_ros.core.tasks.ProperControl` with an early stop at the first failure.

Random numbers: a rollout seeds numba's own generator (Mersenne Twister, per thread) from its run seed
(:func:`kernel_seed`) at its start, so a rollout is a pure function of (policy, start, seed). The noise
*streams* differ from the reference's numpy ``Generator``, so frames with noise are not bit-identical:
the same distributions, checked statistically (test/test_compiled.py; docs/PERFORMANCE.md).

This module is the Python side (packing a map, encoder and task into arrays; :class:`CompiledJudge`);
the kernels are in :mod:`.kernels`, imported (with numba) only when a compiled rollout is built.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass

import numpy as np

from .kernel_layout import (
    F_BIASC,
    F_COS_CRIT,
    F_DMAX,
    F_DMIN,
    F_DT,
    F_HI,
    F_INC_LO,
    F_INC_W,
    F_INV,
    F_LIN,
    F_LO,
    F_MAXR,
    F_MINR,
    F_NEG,
    F_PSPEC,
    F_RADIUS,
    F_SIG_M,
    F_SIG_REL,
    F_SLOP,
    F_SOFT,
    F_VMAX,
    F_WALL_R,
    F_WMAX,
    I_ITER,
    I_K,
    I_LIMIT,
    I_N,
    I_NFRONT,
    I_P,
    I_SUB,
    N_FP,
    N_IP,
)

#: numba is installed (checked without importing it: the kernels import it when first needed)
HAVE_NUMBA = importlib.util.find_spec("numba") is not None

__all__ = ["HAVE_NUMBA", "BACKENDS", "CompiledJudge", "kernel_seed", "require_numba", "supports", "warm_up"]

BACKENDS = ("pymunk", "compiled")
_TWO_PI = 2.0 * math.pi


def require_numba(key: str = "convergence.rollouts") -> None:
    """One-line error when the compiled backend is asked for on a machine without numba."""
    if not HAVE_NUMBA:
        from .config import ConfigError

        raise ConfigError(
            f"{key}: 'compiled' needs numba (pip install numba, pinned in "
            f"requirements/constraints.txt); or set {key}=pymunk"
        )


def kernel_seed(seed: int) -> int:
    """The 32-bit seed of numba's generator for a run seed of any size (``SeedSequence`` of it)."""
    return int(np.random.SeedSequence(int(seed)).generate_state(1)[0])


# --------------------------------------------------------------------------------------------------
# Python side: packing a judge's world, encoder and task into the kernels' arrays
# --------------------------------------------------------------------------------------------------
def supports(task, policy) -> bool:
    """The compiled rollout covers wall following with a state → action table (else: pymunk)."""
    return getattr(task, "name", None) == "wall_following" and not callable(policy)


def pack_segments(segments) -> np.ndarray:
    """(S, 7) x1, y1, ux, uy, length, x2, y2 of each wall."""
    s = np.asarray(segments, dtype=np.float64)
    d = s[:, 2:4] - s[:, 0:2]
    L = np.hypot(d[:, 0], d[:, 1])
    return np.ascontiguousarray(np.column_stack([s[:, 0], s[:, 1], d[:, 0] / L, d[:, 1] / L, L, s[:, 2], s[:, 3]]))


def pack_rays(sonar_cfg) -> np.ndarray:
    """(n*k, 4) origin and direction of every ray in the robot frame, as :class:`SonarRing` builds them."""
    n, k = sonar_cfg.n_transducers, sonar_cfg.rays_per_cone
    angles = np.arange(n) * (2.0 * math.pi / n)
    half = math.radians(sonar_cfg.field_of_view_deg) / 2.0
    offs = np.linspace(-half, half, k) if k > 1 else np.zeros(1)
    out = np.empty((n * k, 4))
    for i in range(n):
        for j in range(k):
            a = angles[i] + offs[j]
            out[i * k + j] = (
                sonar_cfg.mount_radius * math.cos(angles[i]),
                sonar_cfg.mount_radius * math.sin(angles[i]),
                math.cos(a),
                math.sin(a),
            )
    return out


def pack_params(
    sonar_cfg, robot_cfg, encoder=None, task_params=None, linear_speed: float = 0.1524, failure_negatives: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """The float (``fp``) and int (``ip``) parameter vectors of the kernels."""
    from .simulator import COLLISION_BIAS, COLLISION_SLOP, WALL_RADIUS

    c, rc = sonar_cfg, robot_cfg
    fp = np.zeros(N_FP)
    ip = np.zeros(N_IP, dtype=np.int64)
    soft = c.incidence_soft_deg > 0.0
    dt = rc.control_period / rc.substeps
    fp[F_MAXR], fp[F_MINR] = c.max_range, c.min_range
    fp[F_SIG_M], fp[F_SIG_REL], fp[F_PSPEC] = c.noise_sigma_m, c.noise_sigma_rel, c.p_specular_miss
    fp[F_SOFT] = 1.0 if soft else 0.0
    fp[F_INC_LO] = math.radians(max(0.0, c.critical_incidence_deg - c.incidence_soft_deg))
    fp[F_INC_W] = math.radians(2.0 * c.incidence_soft_deg) if soft else 1.0
    fp[F_COS_CRIT] = math.cos(math.radians(c.critical_incidence_deg)) - 1e-6
    fp[F_RADIUS], fp[F_WALL_R], fp[F_SLOP] = rc.radius, WALL_RADIUS, COLLISION_SLOP
    fp[F_BIASC] = 1.0 - COLLISION_BIAS**dt
    fp[F_DT], fp[F_VMAX], fp[F_WMAX] = dt, rc.linear_speed, rc.max_angular_speed
    fp[F_LIN] = linear_speed
    ip[I_N], ip[I_K], ip[I_SUB], ip[I_ITER] = c.n_transducers, c.rays_per_cone, rc.substeps, 10
    ip[I_LIMIT] = failure_negatives
    if task_params is not None:
        fp[F_DMIN], fp[F_DMAX], fp[F_NEG] = task_params.d_min, task_params.d_max, task_params.negative
    if encoder is not None:
        ecfg = encoder.config
        fp[F_LO], fp[F_HI] = ecfg.min_range, ecfg.clip_range
        fp[F_INV] = 1.0 if ecfg.transform == "inverse" else 0.0
        ip[I_P] = encoder.config.first_nodes
        ip[I_NFRONT] = len(ecfg.front_sonars)
    return fp, ip


def encoder_arrays(encoder) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sel, m1, c1, table) of a :class:`~rlga_ros.core.som.StateEncoder` (its precomputed terms)."""
    return (
        np.ascontiguousarray(encoder._sel, dtype=np.int64),
        np.ascontiguousarray(encoder._m1),
        np.ascontiguousarray(encoder._c1),
        np.ascontiguousarray(encoder._table, dtype=np.int64),
    )


@dataclass
class Rollout:
    """What :meth:`CompiledJudge.run` returns (the fields :class:`EvalResult` needs, plus records)."""

    steps: int
    proper_steps: int
    failed: bool
    negatives: int
    end: tuple[float, float, float]
    poses: np.ndarray | None = None
    ranges: np.ndarray | None = None
    states: np.ndarray | None = None
    rewards: np.ndarray | None = None
    bumpers: np.ndarray | None = None


class CompiledJudge:
    """Greedy wall-following rollouts of one (map, encoder, task, actions, robot, sonar) in the kernels."""

    def __init__(self, world, encoder, task, actions, robot_cfg, sonar_cfg):
        require_numba()
        from . import kernels

        self._kernels = kernels
        if getattr(task, "name", None) != "wall_following":
            raise ValueError(f"compiled rollouts cover wall_following only, not {getattr(task, 'name', task)!r}")
        self.world = world
        self.seg = pack_segments(world.segments)
        self.rays = pack_rays(sonar_cfg)
        self.fp, self.ip = pack_params(
            sonar_cfg, robot_cfg, encoder, task.p, actions.linear_speed, task.failure_negatives
        )
        self.sel, self.m1, self.c1, self.table = encoder_arrays(encoder)
        if self.m1.shape[0] != 2 * self.ip[I_P]:
            raise ValueError("compiled rollouts need a two-group encoder")
        self.close = np.asarray(task.p.close_sonars, dtype=np.int64)
        self.side = np.asarray(task.p.side_sonars, dtype=np.int64)
        self.angular = np.asarray(actions.angular_speeds, dtype=np.float64)
        self.n = sonar_cfg.n_transducers
        self.n_states = max(int(encoder.n_states), int(self.table.max()) + 1)
        self._empty = (
            np.zeros((1, 3)),
            np.zeros((1, self.n)),
            np.zeros(1, np.int64),
            np.zeros(1),
            np.zeros(1, np.bool_),
        )
        self.end = np.zeros(3)

    def prepare(self, policy) -> np.ndarray:
        """The policy as the kernels take it, refused if it is not one valid action per state (the kernels
        do not bounds-check: refuse what ActionSet.command / the table lookup would refuse)."""
        pol = np.ascontiguousarray(policy, dtype=np.int64)
        if pol.ndim != 1 or pol.shape[0] < self.n_states:
            raise ValueError(f"policy: expected one action per state ({self.n_states}), got shape {pol.shape}")
        if pol.min() < 0 or pol.max() >= self.angular.shape[0]:
            bad = int(pol[(pol < 0) | (pol >= self.angular.shape[0])][0])
            raise ValueError(f"action {bad} outside 0..{self.angular.shape[0] - 1}")
        return pol

    @staticmethod
    def start_pose(start) -> tuple[float, float, float]:
        """``start`` (a Pose) through the wire as the env passes it: (x, y, theta in [-pi, pi])."""
        from .wire import wire_pose

        p = wire_pose(start)
        return float(p.x), float(p.y), math.remainder(float(p.theta), _TWO_PI)

    def rollout_seed(self, seed: int) -> int:
        """:func:`kernel_seed` of ``seed`` by the kernels' SeedSequence (~1 µs instead of ~10)."""
        w = int_words(seed)
        return int(self._kernels.run_kernel_seed(np.array(w, np.int64), len(w), False))

    def run_prepared(self, pol: np.ndarray, pose, kseed: int, noise: bool, steps: int) -> tuple[int, int, bool, int]:
        """:meth:`run` of a :meth:`prepare`-d policy from a :meth:`start_pose` with the rollout seed
        ``kseed``, nothing recorded: (steps, proper steps, failed, negatives); the end pose is in
        :attr:`end` until the next run."""
        done, proper, failed, neg = self._kernels.rollout(
            pol, self.angular, self.seg, self.rays, self.fp, self.ip, self.sel, self.m1, self.c1, self.table,
            self.close, self.side, pose[0], pose[1], pose[2], int(steps), kseed, noise, False, *self._empty, self.end,
        )  # fmt: skip
        return int(done), int(proper), bool(failed), int(neg)

    def end_pose(self) -> tuple[float, float, float]:
        e = self.end
        return float(e[0]), float(e[1]), math.remainder(float(e[2]), _TWO_PI)

    def run(self, policy, start, seed: int | None, steps: int, record: bool = False) -> Rollout:
        """One greedy run from ``start`` (a Pose, passed through the wire as the env does) with noise
        seeded by ``seed`` (None: noiseless)."""
        pol = self.prepare(policy)
        pose = self.start_pose(start)
        noise = seed is not None
        kseed = self.rollout_seed(seed) if noise else 0
        if not record:
            out = Rollout(*self.run_prepared(pol, pose, kseed, noise, steps), self.end_pose())
            return out
        bufs = (
            np.zeros((steps + 1, 3)),
            np.zeros((steps + 1, self.n)),
            np.zeros(steps + 1, np.int64),
            np.zeros(steps + 1),
            np.zeros(steps + 1, np.bool_),
        )
        done, proper, failed, neg = self._kernels.rollout(
            pol, self.angular, self.seg, self.rays, self.fp, self.ip, self.sel, self.m1, self.c1, self.table,
            self.close, self.side, pose[0], pose[1], pose[2], int(steps), kseed, noise, True, *bufs, self.end,
        )  # fmt: skip
        out = Rollout(int(done), int(proper), bool(failed), int(neg), self.end_pose())
        k = int(done) + 1
        out.poses, out.ranges, out.states, out.rewards, out.bumpers = (b[:k] for b in bufs)
        out.poses[:, 2] = np.remainder(out.poses[:, 2] + math.pi, _TWO_PI) - math.pi
        return out


def int_words(x: int) -> list[int]:
    """The 32-bit words of a non-negative int, least significant first (``[0]`` for 0): how
    ``SeedSequence`` reads an int of its entropy."""
    x = int(x)
    if x < 0:
        raise ValueError(f"a seed must be non-negative, got {x}")
    out = [x & 0xFFFFFFFF]
    x >>= 32
    while x:
        out.append(x & 0xFFFFFFFF)
        x >>= 32
    return out


def reactive_arrays(follower) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rp, cos, sin) of a :class:`~.reactive.ReactiveWallFollower` for :mod:`.reactive_kernels`."""
    from .reactive_kernels import (
        N_RP,
        P_CLIP,
        P_CORNER_RADIUS,
        P_CORNER_TARGET,
        P_FRONT,
        P_FRONT_LEFT,
        P_FRONT_RIGHT,
        P_K_DIST,
        P_K_HEADING,
        P_MAX_APPROACH,
        P_MOUNT,
        P_SIDE,
        P_SPAN,
        P_TARGET,
        P_W_MAX,
    )

    p = follower.p
    rp = np.zeros(N_RP)
    rp[P_TARGET], rp[P_K_DIST], rp[P_MAX_APPROACH], rp[P_K_HEADING] = p.target, p.k_dist, p.max_approach, p.k_heading
    rp[P_FRONT], rp[P_FRONT_LEFT], rp[P_FRONT_RIGHT] = p.front_turn, p.front_left_turn, p.front_right_turn
    rp[P_SPAN], rp[P_CORNER_TARGET], rp[P_CORNER_RADIUS] = p.min_wall_span, p.corner_target, p.corner_radius
    rp[P_CLIP], rp[P_MOUNT], rp[P_SIDE], rp[P_W_MAX] = p.clip, p.mount_radius, p.side, follower._w_max
    return rp, np.ascontiguousarray(follower._cos), np.ascontiguousarray(follower._sin)


def reactive_rollout(judge: "CompiledJudge", follower, start, seed: int | None, steps: int) -> Rollout:
    """One run of the reactive wall follower in the kernels (``follower.compiled_rollouts``); its carry and
    corner latch are read from it and written back, as a pymunk run leaves them."""
    from . import reactive_kernels
    from .wire import wire_pose

    if list(follower._speeds) != list(judge.angular):
        raise ValueError("reactive follower: its action set is not the judge's")
    p = wire_pose(start)
    rp, cs, sn = reactive_arrays(follower)
    ctl = np.array([follower._carry, 1.0 if follower._corner else 0.0])
    noise = seed is not None
    end = np.zeros(3)
    done, proper, failed, neg = reactive_kernels.rollout_reactive(
        rp, cs, sn, ctl, judge.angular, judge.seg, judge.rays, judge.fp, judge.ip, judge.close, judge.side,
        float(p.x), float(p.y), math.remainder(float(p.theta), _TWO_PI), int(steps),
        kernel_seed(seed) if noise else 0, noise, end,
    )  # fmt: skip
    follower._carry, follower._corner = float(ctl[0]), bool(ctl[1] != 0.0)
    th = math.remainder(float(end[2]), _TWO_PI)
    return Rollout(int(done), int(proper), bool(failed), int(neg), (float(end[0]), float(end[1]), th))


def warm_up() -> float:
    """Compile (or load from the cache) every kernel once; returns the seconds it took."""
    import time

    from .actions import ActionSet
    from .config import LearningConfig
    from .maps import load_map
    from .paths import config_dir
    from .som import StateEncoder
    from .tasks import make_task

    t0 = time.perf_counter()
    cfg = LearningConfig()
    world = load_map(cfg.convergence.test_map)
    enc = StateEncoder.load(config_dir() / "som" / f"{cfg.som}.npz")
    judge = CompiledJudge(world, enc, make_task(cfg.task, world, cfg), ActionSet(), cfg.robot, cfg.sonar)
    judge.run(np.zeros(enc.n_states, dtype=np.int64), world.starts[0], 1, 5, record=True)
    judge.run(np.zeros(enc.n_states, dtype=np.int64), world.starts[0], None, 5, record=False)
    return time.perf_counter() - t0
