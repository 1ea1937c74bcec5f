"""The compiled kernels (core/compiled.py) against the pymunk reference, on recorded trajectories.

Stated tolerances (docs/PERFORMANCE.md):
- noiseless sonar at the same pose: every reading within 1e-4 m of SonarRing (float32 geometry there)
  except rays exactly at the incidence threshold or a corner (at most 0.5 % of readings); the SOM
  state of the wire readings identical in at least 99.5 % of frames;
- motion on recorded commands, walls touched included: the pose within 1e-9 m of pymunk for a whole
  run unless two walls were touched at once (6 of 8 runs here), within 0.01 m always; bumper
  identical in 99 % of steps;
- a noiseless greedy rollout: the same steps, proper steps, failure, negatives and state sequence,
  poses within 1e-6 m;
- with noise (different streams): reading mean and spread per transducer, and the proper-step
  statistics of fresh runs, agree within a few standard errors.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rlga_ros.core import compiled as C

pytestmark = pytest.mark.skipif(not C.HAVE_NUMBA, reason="numba not installed")
if C.HAVE_NUMBA:
    from rlga_ros.core import kernels as K

from rlga_ros.core.actions import ActionSet  # noqa: E402
from rlga_ros.core.config import ConfigError, LearningConfig, load_learning_config  # noqa: E402
from rlga_ros.core.env import ControlEnv  # noqa: E402
from rlga_ros.core.evaluation import ConvergenceCheck, Rollouts, run_policy  # noqa: E402
from rlga_ros.core.maps import Pose, load_map  # noqa: E402
from rlga_ros.core.protocol import Act, Teleport  # noqa: E402
from rlga_ros.core.reactive import ReactiveWallFollower  # noqa: E402
from rlga_ros.core.simulator import Simulator  # noqa: E402
from rlga_ros.core.som import StateEncoder  # noqa: E402
from rlga_ros.core.tasks import make_task  # noqa: E402
from rlga_ros.core.wire import wire_ranges  # noqa: E402

CFG = LearningConfig()
ACTS = ActionSet()
QUIET = dataclasses.replace(CFG.sonar, noise_sigma_m=0.0, noise_sigma_rel=0.0, incidence_soft_deg=0.0)


@pytest.fixture(scope="module")
def enc(som_file):
    return StateEncoder.load(som_file)


@pytest.fixture(scope="module")
def table(enc):
    """A state → action table distilled from the reactive wall follower in the test map (no learning)."""
    world = load_map("test")
    task = make_task("wall_following", world, CFG)
    counts = np.zeros((enc.n_states, ACTS.n))
    follower = ReactiveWallFollower(ACTS)
    for i, start in enumerate(world.starts):
        env = ControlEnv(Simulator(world, seed=i), enc, task, ACTS)
        obs = env.apply(Teleport(start))
        for _ in range(300):
            a = int(follower(obs))
            counts[obs.state, a] += 1
            obs = env.apply(Act(a))
    return counts.argmax(axis=1).astype(np.int64)


def judge(world_name, enc, sonar=CFG.sonar):
    world = load_map(world_name)
    return C.CompiledJudge(world, enc, make_task("wall_following", world, CFG), ACTS, CFG.robot, sonar), world


def _trajectory(world, n, seed):
    """Poses of a pymunk run under random commands (teleported back to a start now and then)."""
    sim, rng = Simulator(world, seed=0), np.random.default_rng(seed)
    out = []
    for i in range(n):
        f = sim.step(*ACTS.command(int(rng.integers(0, ACTS.n))))
        if f.bumper and rng.random() < 0.1:
            sim.teleport(world.starts[i % len(world.starts)])
        out.append(sim.pose)
    return sim, out


@pytest.mark.parametrize("map_name", ["training", "door_100"])
def test_noiseless_sonar_and_states_match_the_reference(map_name, enc):
    j, world = judge(map_name, enc, QUIET)
    sim, poses = _trajectory(world, 1500, 3)
    ring = sim.sonar
    out = np.empty(16)
    far, states_differ = 0, 0
    for p in poses:
        ref = ring.measure(p, None)
        K.sonar_ring(j.seg, j.rays, j.fp, j.ip, p.x, p.y, p.theta, False, out)
        far += int(np.sum(np.abs(ref - out) > 1e-4))
        states_differ += enc.encode(wire_ranges(ref)) != K.som_state(
            wire_ranges(out), j.sel, j.m1, j.c1, j.table, j.fp, j.ip
        )
    assert far <= 0.005 * 16 * len(poses), far
    assert states_differ <= 0.005 * len(poses), states_differ


def test_motion_with_wall_contact_matches_pymunk(enc):
    """Recorded commands (mostly straight, so the robot runs into walls and slides along them), 8 runs of
    300 steps: most runs stay within 1e-9 m of pymunk throughout; a run that touched two walls at once
    (pymunk orders their contacts by its spatial index, the kernel by wall index) may drift, by mm."""
    j, world = judge("training", enc)
    rng = np.random.default_rng(5)
    steps = bump_same = contacts = 0
    worst_per_run = []
    for trial in range(8):
        sim = Simulator(world, seed=0)
        sim.teleport(world.starts[trial % len(world.starts)])
        p = sim.pose
        st = np.array([p.x, p.y, p.theta, 0.0, 0.0, 0.0])
        nrm, pen = np.zeros((8, 2)), np.zeros(8)
        a, worst = 2, 0.0
        for _ in range(300):
            if rng.random() < 0.1:
                a = int(rng.integers(0, ACTS.n))
            v, w = ACTS.command(a)
            f = sim.step(v, w)
            bump = K.motion_step(j.seg, j.fp, j.ip, st, nrm, pen, v, w)
            worst = max(worst, math.hypot(f.pose.x - st[0], f.pose.y - st[1]))
            steps += 1
            bump_same += bump == f.bumper
            contacts += f.bumper
        worst_per_run.append(worst)
    assert contacts > 200  # the walls were really touched
    assert sum(w <= 1e-9 for w in worst_per_run) >= 6, worst_per_run
    assert max(worst_per_run) <= 0.01, worst_per_run
    assert bump_same >= 0.99 * steps


def test_noiseless_rollout_equals_the_reference_run(enc, table):
    j, world = judge("test", enc, QUIET)
    task = make_task("wall_following", world, CFG)
    for i, start in enumerate(world.starts):
        env = ControlEnv(Simulator(world, CFG.robot, QUIET, seed=0), enc, task, ACTS)
        ref = run_policy(table, env, task, 2000, start, np.random.default_rng(0), record=True)
        out = j.run(table, start, None, 2000, record=True)
        assert (out.steps, out.proper_steps, out.failed, out.negatives) == (
            ref.steps,
            ref.proper_steps,
            ref.failed,
            ref.negatives,
        ), i
        assert np.array_equal(out.states, ref.states), i
        assert np.abs(out.poses[:, :2] - ref.poses[:, :2]).max() <= 1e-6
        dth = np.remainder(out.poses[:, 2] - ref.poses[:, 2] + math.pi, 2 * math.pi) - math.pi
        assert np.abs(dth).max() <= 1e-6
        assert np.mean(np.abs(out.ranges - ref.ranges) <= 1e-4) >= 0.995


def test_noisy_readings_have_the_reference_distribution(enc):
    """At fixed poses (one facing a wall obliquely, inside the soft specular band), 3000 noisy readings
    from each model: mean, spread and the max-range (no echo) fraction per transducer agree."""
    j, world = judge("training", enc)
    sim = Simulator(world, seed=0)
    ring, n = sim.sonar, 3000
    out = np.empty(16)
    for pose in (world.starts[0], Pose(world.starts[1].x, world.starts[1].y, world.starts[1].theta + 0.9)):
        rng = np.random.default_rng(11)
        ref = np.array([ring.measure(pose, rng) for _ in range(n)])
        K.seed_noise(12)
        comp = np.empty((n, 16))
        for k in range(n):
            K.sonar_ring(j.seg, j.rays, j.fp, j.ip, pose.x, pose.y, pose.theta, True, out)
            comp[k] = out
        for arr in (ref, comp):
            assert arr.min() >= CFG.sonar.min_range and arr.max() <= CFG.sonar.max_range
        miss_r, miss_c = (ref >= CFG.sonar.max_range).mean(0), (comp >= CFG.sonar.max_range).mean(0)
        se = np.sqrt(np.maximum(miss_r * (1 - miss_r), 1e-4) / n) * math.sqrt(2)
        assert np.all(np.abs(miss_r - miss_c) <= 5 * se + 1e-9), (miss_r, miss_c)
        for i in range(16):
            a, b = ref[ref[:, i] < CFG.sonar.max_range, i], comp[comp[:, i] < CFG.sonar.max_range, i]
            if len(a) > 100 and len(b) > 100:
                se_m = math.sqrt(a.var() / len(a) + b.var() / len(b))
                assert abs(a.mean() - b.mean()) <= 5 * se_m + 1e-4, (i, a.mean(), b.mean())
                assert b.std() == pytest.approx(a.std(), rel=0.2, abs=2e-3), i


def test_noisy_rollouts_statistically_agree(enc, table):
    """Fresh noisy runs of one policy from every test start: mean proper steps and failure counts of
    the two backends agree within 4 standard errors (the kernels' noise streams are their own)."""
    world = load_map("test")
    task = make_task("wall_following", world, CFG)
    ref = Rollouts(world, enc, task, ACTS, CFG.robot, CFG.sonar, "pymunk")
    comp = Rollouts(world, enc, task, ACTS, CFG.robot, CFG.sonar, "compiled")
    a, b = [], []
    for k in range(10):
        for i, start in enumerate(world.starts):
            seed = 1000 + 10 * k + i
            a.append(ref.run(table, start, seed, 400).proper_steps)
            r = comp.run(table, start, seed, 400)
            assert r.extra["backend"] == "compiled"
            b.append(r.proper_steps)
    a, b = np.array(a, float), np.array(b, float)
    se = math.sqrt(a.var() / len(a) + b.var() / len(b))
    assert abs(a.mean() - b.mean()) <= 4 * se, (a.mean(), b.mean(), se)
    # a rollout is a pure function of (policy, start, seed)
    assert (
        comp.run(table, world.starts[2], 77, 400).proper_steps == comp.run(table, world.starts[2], 77, 400).proper_steps
    )


def test_convergence_check_backend_switch(enc, table):
    cfg = load_learning_config([], {"convergence.rollouts": "compiled", "som": "wall_following"})
    world = load_map("test")
    task = make_task("wall_following", world, cfg)
    chk = ConvergenceCheck.from_config(world, enc, task, ACTS, cfg, seed=5)
    ref = ConvergenceCheck.from_config(
        world,
        enc,
        task,
        ACTS,
        dataclasses.replace(cfg, convergence=dataclasses.replace(cfg.convergence, rollouts="pymunk")),
        seed=5,
    )
    assert chk.plan(0) == ref.plan(0)
    res = chk(table)
    assert res.extra["backend"] == "compiled" and res.extra["required"] == 12 and res.failed
    rec = chk.replay_last(table)  # the same judged run again, recorded
    assert rec.steps == res.steps and rec.proper_steps == res.proper_steps and len(rec.poses) == rec.steps + 1
    assert ref(table).extra["backend"] == "pymunk"
    # door traversal and callable policies fall back to the reference
    door = load_map("door_100")
    dcfg = load_learning_config([], {"task": "door_traversal", "convergence.rollouts": "compiled"})
    r = Rollouts(door, enc, make_task("door_traversal", door, dcfg), ACTS, backend="compiled")
    assert r.run(table, door.starts[0], 3, 20).extra["backend"] == "pymunk"
    r = Rollouts(world, enc, task, ACTS, backend="compiled")
    assert r.run(lambda obs: 2, world.starts[0], 3, 20).extra["backend"] == "pymunk"
    with pytest.raises(ConfigError, match=r"convergence.rollouts: must be one of \['pymunk', 'compiled'\]"):
        load_learning_config([], {"convergence.rollouts": "numba"})


def test_bad_policies_are_refused_before_the_kernel(enc):
    j, world = judge("test", enc)
    with pytest.raises(ValueError, match="action 7 outside 0..4"):
        j.run(np.full(enc.n_states, 7), world.starts[0], 1, 10)
    with pytest.raises(ValueError, match="one action per state"):
        j.run(np.zeros(5, dtype=np.int64), world.starts[0], 1, 10)


def test_kernel_seed_is_32_bit_for_any_run_seed():
    for s in (0, 1, 2**32 + 5, (1 << 63) | 12345):
        k = C.kernel_seed(s)
        assert 0 <= k < 2**32 and k == C.kernel_seed(s)
    assert C.kernel_seed(1) != C.kernel_seed(2)


def test_bench_reports_both_backends_and_the_loop_with_checks(capsys):
    """``rlga bench`` (tiny sizes, JIT timing skipped): every stage, rollout and loop figure of both
    backends is there, with CPU and wall rates; the checks' simulator steps are counted."""
    from rlga_ros.bench import measure
    from rlga_ros.cli import main as rlga

    res = measure(steps=300, loop_steps=400, jit=False)
    assert set(res["stages"]) == {"pymunk", "compiled"} and set(res["rollouts"]) == {"pymunk", "compiled"}
    for st in res["stages"].values():
        for d in st.values():
            assert d["steps_per_second"] > 0 and d["wall_steps_per_second"] > 0
    for key in ("rlga/pymunk", "rlga/compiled", "ttd/pymunk", "ttd/compiled"):
        d = res["loops"][key]
        assert d["robot_steps"] == 400 and d["checks"] == 2 and d["check_steps"] >= 2
        assert set(d["split"]["stage_us_per_robot_step"]) == {
            "simulator (physics, bumper)",
            "sonar",
            "som",
            "checks",
            "learner + glue",
        }
    assert rlga(["bench", "--backends", "pymunk,numba"]) == 2
    assert "--backends: 'numba' is not one of pymunk, compiled" in capsys.readouterr().err
