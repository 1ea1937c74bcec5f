"""The compiled learning loop (``learning.backend: compiled``, core/compiled_learning.py) against the
reference (pymunk + the Python learners).

What must agree, and how (docs/PERFORMANCE.md, "The compiled learning loop"):
- the TTD(λ,m) kernel (ring update and end-of-trajectory flush, terminal or not) against core/ttd.TTD on
  random sequences with many repeated states: Q within 1e-12;
- the training simulator on recorded actions, noiseless sonar: the states and reinforcements of the
  pymunk ControlEnv (poses within 1e-9 m while one wall at a time is touched);
- a whole noiseless RL-GA run (greedy stages, locking, exploration from the backtracked start, fitness,
  replays, the GA in Python on the same generator, restarts): the reference run step for step —
  negatives, timeline, stats, locked states, population, Q within 1e-9; TTD the same up to its first
  restart (the reference's ε-draws then move the restart stream apart);
- determinism: a run is a function of (config, seed), and the convergence checks do not change what
  is learnt (the driver keeps the training noise stream out of the checks' seeding);
- what the kernel does not implement is refused in one line naming the key.
- the loop's specialisations: a run with None for what it never uses (the RL-GA's arrays in a TTD run, the
  replay buffer when replay is off; that code is pruned before typing) is bit for bit the run of the kernel
  given every array.

- the per-generation kernels (core/genetic_kernels.py) against core/genetic.py and core/markov.py on
  hand-made Q tables and count matrices: N1, P_mutation and the Eq. 7 weights to 1e-12, the mutable
  mask and χ's active states exactly, the greedy/elite/fixed genes of a new population exactly, and the
  random parts (which gene mutates to what, which parent a child's genes come from) by their
  frequencies over many draws, within 5 standard errors. The noiseless whole run above runs the GA in
  Python (``ga='python'``): the kernel's loop is checked against the reference draw for draw, the
  compiled operators here.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rlga_ros.core import compiled as C

pytestmark = pytest.mark.skipif(not C.HAVE_NUMBA, reason="numba not installed")

from rlga_ros.core.config import ConfigError, RLGAParams, TTDParams, load_task_config  # noqa: E402
from rlga_ros.core.learner import LearnerStats  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402
from rlga_ros.core.rlga import RLGALearner  # noqa: E402
from rlga_ros.core.session import SessionResult  # noqa: E402
from rlga_ros.core.ttd import TTD  # noqa: E402

QUIET = {
    "sonar.noise_sigma_m": 0.0,
    "sonar.noise_sigma_rel": 0.0,
    "sonar.p_specular_miss": 0.0,
    "sonar.incidence_soft_deg": 0.0,
}


def _cfg(backend: str, algo: str = "rlga", steps: int = 600, every: int = 10**7, **extra):
    over = {
        "algo": algo,
        "learning.backend": backend,
        "convergence.budget_minutes": steps * 0.3 / 60.0,
        "convergence.check_every_steps": every,
        "replay.buffer_steps": 0,  # the loop's other parts; replay has tests of its own (test_compiled_replay.py)
        **extra,
    }
    return load_task_config("wall_following", ["manual"], over)


def _learn(cfg, seed: int):
    run = build_run(cfg, seed)
    return run, run.run()


def test_ttd_kernel_equals_the_reference_on_random_sequences():
    from rlga_ros.core.learning_kernels import ttd_sequence

    rng = np.random.default_rng(12)
    worst = 0.0
    for _ in range(200):
        m = int(rng.integers(1, 12))
        n_states, n_actions, length = int(rng.integers(1, 5)), int(rng.integers(1, 6)), int(rng.integers(0, 40))
        p = TTDParams(beta=float(rng.uniform(0.05, 1.0)), lam=float(rng.uniform()), gamma=float(rng.uniform()), m=m)
        q0 = rng.uniform(-1.0, 0.0, (n_states, n_actions))
        states = rng.integers(0, n_states, length + 1)
        actions = rng.integers(0, n_actions, length)
        rewards = np.where(rng.random(length) < 0.4, -1.0, 0.0)
        terminal, cut = bool(rng.random() < 0.3), bool(rng.random() < 0.8)
        qa = q0.copy()
        t = TTD(qa, p)
        for k in range(length):
            t.observe(int(states[k]), int(actions[k]), float(rewards[k]), int(states[k + 1]))
        if cut:
            t.end(int(states[length]), terminal)
        qb = q0.copy()
        lp = np.array([p.beta, p.gamma, p.lam, 0.0])
        ring = (np.zeros(m, np.int64), np.zeros(m, np.int64), np.zeros(m), np.zeros(2, np.int64))
        ttd_sequence(qb, lp, m, states, actions, rewards, int(states[length]), terminal, cut, *ring)
        worst = max(worst, float(np.abs(qa - qb).max()))
        assert ring[3][0] == (0 if cut else len(t)), "remembered pairs"
    assert worst <= 1e-12, worst


def test_training_simulator_on_recorded_actions_equals_control_env():
    from rlga_ros.core.env import ControlEnv
    from rlga_ros.core.learning_kernels import train_replay
    from rlga_ros.core.protocol import Act, Teleport
    from rlga_ros.core.simulator import Simulator

    cfg = _cfg("reference", **QUIET)
    run = build_run(cfg, 1)
    world, enc, task, acts = run.world, run.encoder, run.task, run.actions
    judge = C.CompiledJudge(world, enc, task, acts, cfg.robot, cfg.sonar)
    rng = np.random.default_rng(3)
    steps = contact = 0
    for i, start in enumerate(world.starts[:4]):
        actions = rng.integers(0, acts.n, 150)
        env = ControlEnv(Simulator(world, cfg.robot, cfg.sonar, seed=i), enc, task, acts)
        ref = [env.apply(Teleport(start))] + [env.apply(Act(int(a))) for a in actions]
        n = len(actions) + 1
        pose, state, reward, bump = np.zeros((n, 3)), np.zeros(n, np.int64), np.zeros(n), np.zeros(n, np.bool_)
        train_replay(
            actions, float(start.x), float(start.y), float(start.theta), judge.angular, judge.seg, judge.rays,
            judge.fp, judge.ip, judge.sel, judge.m1, judge.c1, judge.table, judge.close, judge.side,
            pose, state, reward, bump, 0,
        )  # fmt: skip
        want_state = np.array([o.state for o in ref])
        want_reward = np.array([o.reward for o in ref])
        want_pose = np.array([[o.frame.pose.x, o.frame.pose.y, o.frame.pose.theta] for o in ref])
        assert np.array_equal(state, want_state)
        assert np.array_equal(reward, want_reward)
        assert np.array_equal(bump, np.array([o.frame.bumper for o in ref]))
        assert np.abs(pose - want_pose).max() <= 1e-9
        steps += n
        contact += int(bump.sum())
    assert contact > 0, "the recorded actions must touch walls"


def test_noiseless_rlga_run_equals_the_reference_step_for_step():
    out = {}
    for b in ("reference", "compiled"):
        run = build_run(_cfg(b, steps=3000, **QUIET), 3)
        if b == "compiled":
            run.session.ga = "python"  # genetic.py on the learner's generator: the reference's draws
        out[b] = run, run.run()
    (ra, a), (rb, b) = out["reference"], out["compiled"]
    assert a.stats["generations"] > 5 and a.stats["unsolved"] > 0  # exercised: the GA, its give-up
    assert bytes(ra.session.negative_flags) == bytes(rb.session.negative_flags)
    assert a.timeline == b.timeline
    assert {k: v for k, v in a.stats.items()} == {k: v for k, v in b.stats.items()}
    assert np.array_equal(ra.learner.locked, rb.learner.locked)
    assert np.array_equal(ra.learner.population, rb.learner.population)
    for key in ("transition_counts", "visits", "trajectory_starts", "trajectory_ends"):
        assert np.array_equal(ra.learner.state_dict()[key], rb.learner.state_dict()[key]), key
    assert np.abs(ra.learner.q - rb.learner.q).max() <= 1e-9


def test_noiseless_ttd_run_equals_the_reference_up_to_its_first_restart():
    over = dict(QUIET, **{"baseline.epsilon": 0.0})
    (ra, a), (rb, b) = (_learn(_cfg(x, algo="ttd", steps=250, **over), 1) for x in ("reference", "compiled"))
    assert bytes(ra.session.negative_flags) == bytes(rb.session.negative_flags)
    assert a.stats == b.stats and a.stats["negatives"] > 20
    assert np.abs(ra.learner.q - rb.learner.q).max() <= 1e-12


@pytest.mark.parametrize("algo", ["rlga", "ttd"])
def test_a_run_is_a_function_of_config_and_seed_and_checks_do_not_change_it(algo):
    (r1, a), (r2, b), (r3, c) = (
        _learn(_cfg("compiled", algo=algo, steps=1500, every=e), s) for e, s in ((100, 4), (100, 4), (10**7, 4))
    )
    assert not a.converged
    assert np.array_equal(r1.learner.q, r2.learner.q) and a.checks == b.checks and a.timeline == b.timeline
    assert len(a.checks) == 15 and [x.robot_steps for x in a.checks] == list(range(100, 1501, 100))
    assert np.array_equal(r1.learner.q, r3.learner.q), "the checks' rollouts changed the training noise stream"
    r4, _ = _learn(_cfg("compiled", algo=algo, steps=1500), 5)
    assert not np.array_equal(r1.learner.q, r4.learner.q)


@pytest.mark.parametrize("algo,replay", [("ttd", 0), ("rlga", 0), ("ttd", 6000)])
def test_the_specialised_loop_learns_what_the_loop_given_everything_learns(algo, replay):
    """The kernel compiled without the code a run never uses (``CompiledSession.specialise``: None for the
    RL-GA's arrays in a TTD run and for the replay buffer when replay is off) runs that run bit for bit as
    the kernel given every array (the one specialisation that compiles all of it); with noise and checks."""
    from rlga_ros.core.learning_kernels import learn_loop

    out = []
    for specialise in (True, False):
        cfg = _cfg(
            "compiled", algo=algo, steps=2500, every=500, **{"replay.buffer_steps": replay, "replay.learners": "both"}
        )
        run = build_run(cfg, 7)
        run.session.specialise = specialise
        out.append((run, run.run()))
    (r1, a), (r2, b) = out
    assert np.array_equal(r1.learner.q, r2.learner.q) and a.checks == b.checks and a.timeline == b.timeline
    assert bytes(r1.session.negative_flags) == bytes(r2.session.negative_flags) and a.stats == b.stats
    for key in ("transition_counts", "visits", "trajectory_starts", "trajectory_ends"):
        assert np.array_equal(r1.learner.state_dict()[key], r2.learner.state_dict()[key]), key
    if replay:
        assert a.stats["extra"]["replay_bursts"] > 5
    else:
        assert a.stats["negatives"] > 50
    # both specialisations were compiled: None where the specialised run has nothing, arrays in the other
    from numba import types

    ga, rep = learn_loop.py_func.__code__.co_varnames.index("ga"), -1
    want = (types.none if algo == "ttd" else None, types.none if not replay else None)
    kinds = {
        (sig[ga] if sig[ga] == types.none else None, sig[rep] if sig[rep] == types.none else None)
        for sig in learn_loop.signatures
    }
    assert want in kinds and (None, None) in kinds, learn_loop.signatures


def test_result_and_artefacts_have_the_reference_shape(tmp_path):
    from rlga_ros.core import artifacts

    run, res = _learn(_cfg("compiled", steps=1200, every=400), 2)
    ref_run, ref = _learn(_cfg("reference", steps=400, every=400), 2)
    assert isinstance(res, SessionResult) and set(res.to_dict()) == set(ref.to_dict())
    assert set(res.stats) == {f.name for f in dataclasses.fields(LearnerStats)}
    assert res.learning_steps == 1200 and len(run.session.negative_flags) == 1200
    assert sum(run.session.negative_flags) == res.stats["negatives"] == run.learner.stats.negatives
    rows = res.timeline
    assert rows and all(x[0] <= y[0] for x, y in zip(rows, rows[1:]))
    assert rows[-1][1:] == [res.stats["local_problems"], res.stats["generations"]]
    run.save(tmp_path / "c")
    got, want = artifacts.load(tmp_path / "c"), artifacts.load(ref_run.save(tmp_path / "r"))
    assert set(got.arrays) == set(want.arrays)
    assert got.meta["config"]["learning"]["backend"] == "compiled"
    assert run.run_id != build_run(_cfg("reference", steps=1200, every=400), 2).run_id


@pytest.mark.parametrize(
    "over, key",
    [
        ({"task": "door_traversal"}, "learning.backend"),
        ({"rlga.revisit_steps": 5}, "rlga.revisit_steps"),
        ({"rlga.confirm_solution": True}, "rlga.confirm_solution"),
        ({"rlga.imprint_replays": 2}, "rlga.imprint_replays"),
    ],
)
def test_what_the_kernel_does_not_implement_is_refused(over, key):
    from rlga_ros.core.compiled_learning import refuse_unsupported

    cfg = dataclasses.replace(_cfg("compiled"))
    sec = {k: v for k, v in over.items() if "." in k}
    if sec:
        cfg = _cfg("compiled", **sec)
    if "task" in over:
        cfg = dataclasses.replace(cfg, task=over["task"])
    with pytest.raises(ConfigError) as e:
        refuse_unsupported(cfg)
    msg = str(e.value)
    assert msg.startswith(key) and "\n" not in msg and "reference" in msg


# -- the per-generation kernels against genetic.py / markov.py -------------------------------------------
Q_HAND = np.array(
    [
        [-0.5, -0.2, -0.9, -0.2, -0.7],  # a tie for the best action
        [0.0, -0.1, -0.3, -1.0, -0.4],  # a zero (clamped to -1e-9)
        [-0.3, -0.3, -0.3, -0.3, -0.3],  # all equal: N1 = N
        [-2.0, -0.01, -0.5, -1.5, -0.05],
    ]
)


def test_mutation_rule_and_eq7_weights_equal_genetic_py():
    from rlga_ros.core import genetic as G
    from rlga_ros.core import genetic_kernels as GK

    n_actions = Q_HAND.shape[1]
    for n1 in range(1, n_actions + 1):
        assert GK.mutation_probability(n1, n_actions) == pytest.approx(
            float(G.mutation_probability(n1, n_actions, "paper")), abs=1e-12
        )
    w = np.empty(n_actions)
    for s in range(Q_HAND.shape[0]):
        for cur in range(n_actions):
            GK.replacement_weights(Q_HAND, s, cur, w)
            assert np.abs(w / w.sum() - G.replacement_probabilities(Q_HAND[s], cur)).max() <= 1e-12


def _freq(pops, n_actions):
    """(states, actions) frequencies of gene values over many chromosomes (rows of ``pops``)."""
    out = np.zeros((pops.shape[1], n_actions))
    for s in range(pops.shape[1]):
        out[s] = np.bincount(pops[:, s], minlength=n_actions) / len(pops)
    return out


def _assert_same_distribution(a, b, n):
    se = np.sqrt(np.maximum(a * (1 - a), b * (1 - b)) * 2.0 / n) + 1e-12
    assert (np.abs(a - b) <= 5 * se + 1e-9).all(), (a, b)


def test_mutation_has_the_distribution_of_genetic_py():
    from rlga_ros.core import genetic as G
    from rlga_ros.core import genetic_kernels as GK

    chrom = np.array([1, 3, 2, 0], dtype=np.int64)
    mutable = np.array([True, True, True, False])
    n = 20000
    rng = np.random.default_rng(0)
    ref = np.stack([G.mutate(chrom, Q_HAND, mutable, rng, "paper") for _ in range(n)])
    GK.seed(1)
    out = np.empty((n, 4), np.int64)
    for i in range(n):
        GK.mutate(chrom, Q_HAND, mutable, out[i])
    assert (out[:, 3] == chrom[3]).all()  # a fixed gene never changes
    _assert_same_distribution(_freq(out, 5), _freq(ref, 5), n)


def test_next_generation_equals_genetic_py_in_its_fixed_parts_and_in_distribution():
    from rlga_ros.core import genetic as G
    from rlga_ros.core import genetic_kernels as GK

    rng = np.random.default_rng(4)
    q = -rng.uniform(0.0, 1.0, (12, 5))
    mutable = rng.random(12) < 0.6
    pop = rng.integers(0, 5, (6, 12)).astype(np.int64)
    fitness = np.array([3.0, 7.0, 7.0, 1.0, 0.0, 5.0])
    greedy = q.argmax(axis=1)
    GK.seed(2)
    n, size = 3000, 8
    got, want = [], []
    for _ in range(n):
        a = GK.next_generation(pop, 6, fitness, q, mutable, size, 2, 0.5)
        b = G.next_generation(pop, fitness, q, mutable, size, rng, "paper", 2, 0.5)
        assert a.shape == b.shape == (size, 12)
        assert np.array_equal(a[:2], b[:2])  # the greedy policy, the elite (first best, fixed genes greedy)
        assert (a[:, ~mutable] == greedy[~mutable]).all()
        got.append(a[2:])
        want.append(b[2:])
    got, want = np.concatenate(got), np.concatenate(want)
    _assert_same_distribution(_freq(got, 5), _freq(want, 5), len(got))
    init = GK.initial_population(q, mutable, 10)
    assert np.array_equal(init[0], greedy) and (init[:, ~mutable] == greedy[~mutable]).all()


def test_active_states_and_mutable_mask_equal_markov_py():
    from rlga_ros.core import genetic_kernels as GK
    from rlga_ros.core.markov import TransitionModel

    rng = np.random.default_rng(7)
    for trial in range(30):
        n = int(rng.integers(3, 40))
        tm = TransitionModel(n)
        for _ in range(int(rng.integers(1, 6))):
            length = int(rng.integers(1, 60))
            walk = np.cumsum(rng.integers(-1, 2, length)) % max(2, n // 2) + int(rng.integers(0, n // 2))
            tm.add_sequence(np.minimum(walk, n - 1))
        ends = [None]  # closed trajectories only: the balanced chain's closed form
        if trial % 3 == 0:
            s = int(rng.integers(0, n))
            tm.start(s)  # an open trajectory: its last state never left
            for _ in range(int(rng.integers(0, 4))):
                tm.add(s, s)
            ends = [None, s]  # the linear solve, or the virtual end (balanced again)
        relative = 0.0 if trial % 2 else 0.5
        out = np.zeros(n, np.bool_)
        for end in ends:
            chi = (tm.counts, tm.visits, tm.starts, tm.ends, 1e-6, relative, -1 if end is None else end, out)
            assert GK.active_states(*chi)
            assert np.array_equal(out, tm.active_states(1e-6, relative, end))
            # the closed form alone (what the driver calls first): done exactly when the chain is balanced
            balanced = tm.balanced_flow(end) is not None
            out2 = np.ones(n, np.bool_)
            assert GK.active_states_balanced(*chi[:-1], out2) == balanced
            if balanced:
                assert np.array_equal(out2, out)
        assert (tm.balanced_flow() is None) == (len(ends) == 2)
        locked, focus = rng.random(n) < 0.4, rng.random(n) < 0.5
        for scope in ("last_k", "unlocked"):
            for markov_filter in (True, False):
                p = RLGAParams(mutable_scope=scope, markov_filter=markov_filter, markov_relative=relative)
                learner = RLGALearner(n, 5, None, TTDParams(), p, rng)
                learner.transitions, learner.locked[:], learner.focus[:] = tm, locked, focus
                learner._last_state = ends[-1]
                mask = np.empty(n, np.bool_)
                GK.mutable_mask(locked, focus, out, scope == "last_k", markov_filter, mask)
                assert np.array_equal(mask, learner.mutable_mask())


def test_bench_reports_the_compiled_loop_with_its_checks():
    from rlga_ros.bench import _compiled_loop

    for algo in ("rlga", "ttd"):
        d = _compiled_loop(algo, 400, 1)
        assert d["robot_steps"] == 400 and d["checks"] == 2
        assert set(d["stage_us_per_robot_step"]) == {"kernel", "per-generation Python", "checks", "driver"}
        assert d["learning_only"]["steps_per_second"] >= d["steps_per_second"] > 0
        assert d["wall_steps_per_second"] > 0


def test_bench_repeats_the_compiled_loop_and_reports_median_and_spread(capsys):
    """``rlga bench --repeats N --compiled-loop-steps S``: each compiled loop runs N times for S robot steps;
    the top-level rates are the medians of the runs, ``spread`` their median, min and max."""
    from rlga_ros.bench import _compiled_loop_repeats
    from rlga_ros.cli import build_parser
    from rlga_ros.cli import main as rlga

    args = build_parser().parse_args(["bench", "--repeats", "3", "--compiled-loop-steps", "600"])
    assert (args.repeats, args.compiled_loop_steps) == (3, 600)
    defaults = build_parser().parse_args(["bench"])
    assert defaults.repeats >= 5 and defaults.compiled_loop_steps == 20_000
    d = _compiled_loop_repeats("ttd", 400, 1, 3)
    assert d["repeats"] == 3 and len(d["runs"]) == 3
    assert all(r["robot_steps"] == 400 and r["checks"] == 2 for r in d["runs"])
    for key, runs_key in (("steps_per_second", "steps_per_second"), ("wall_steps_per_second", "wall_steps_per_second")):
        rates = sorted(r[runs_key] for r in d["runs"])
        sp = d["spread"][key]
        assert (sp["min"], sp["median"], sp["max"]) == (rates[0], rates[1], rates[2])
        assert d[key] == rates[1]
        assert sp["rel_spread"] == pytest.approx(rates[2] / rates[0] - 1.0)
    lo = sorted(r["learning_only"]["steps_per_second"] for r in d["runs"])
    assert d["learning_only"]["steps_per_second"] == lo[1] == d["spread"]["learning_only_steps_per_second"]["median"]
    assert set(d["stage_us_per_robot_step"]) == {"kernel", "per-generation Python", "checks", "driver"}
    for bad in (["--repeats", "0"], ["--compiled-loop-steps", "-5"]):
        assert rlga(["bench", "--no-jit", *bad]) == 2
        assert "is not a positive count" in capsys.readouterr().err


def test_experiments_chi_run_in_the_kernels_equals_pymunk_without_noise():
    """``rlga experiment``'s χ run of a final policy (``--chi-steps``), for runs learnt with the compiled
    loop: the same run as on pymunk (not stopped at a failure), noiseless: states, χ, proper steps, negatives."""
    from rlga_ros.experiments.runs import greedy_chain_chi, greedy_chain_chi_compiled

    cfg = _cfg("reference", **QUIET)
    run = build_run(cfg, 1)
    rng = np.random.default_rng(0)
    for policy in (rng.integers(0, run.actions.n, run.encoder.n_states), run.learner.greedy()):
        args = (policy, run.test_world, run.encoder, run.check.task, run.actions, cfg, 600)
        (a, ra), (b, rb) = greedy_chain_chi(*args), greedy_chain_chi_compiled(*args)
        assert ra.proper_steps < 600 and ra.negatives > 3  # failed, and carried on
        assert np.array_equal(np.asarray(ra.states), rb.states) and np.array_equal(a, b)
        assert (ra.proper_steps, ra.negatives) == (rb.proper_steps, rb.negatives)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_reactive_follower_in_the_kernels_equals_pymunk_without_noise(side):
    """The experiments' reactive row under ``learning.backend: compiled`` (``compiled_rollouts``): the same
    runs as on pymunk, noiseless — steps, proper steps, failure and negatives from every start of both
    maps, the same corner latch; the end pose and the carry within the float32-sonar difference."""
    from rlga_ros.core.evaluation import Rollouts
    from rlga_ros.core.maps import load_map
    from rlga_ros.core.reactive import reactive_policy
    from rlga_ros.core.tasks import make_task

    cfg = _cfg("reference", **QUIET)
    run = build_run(cfg, 1)
    for name in ("test", "training"):
        world = load_map(name)
        task = make_task("wall_following", world, cfg)
        ref, com = (
            Rollouts(world, run.encoder, task, run.actions, cfg.robot, cfg.sonar, b) for b in ("pymunk", "compiled")
        )
        a_pol, b_pol = reactive_policy(run.actions, side=side), reactive_policy(run.actions, side=side)
        b_pol.compiled_rollouts = True
        for start in world.starts:  # one controller over all runs: its latch and carry go from run to run
            a, b = ref.run(a_pol, start, 5, 300), com.run(b_pol, start, 5, 300)
            assert b.extra["backend"] == "compiled"
            assert (a.steps, a.proper_steps, a.failed, a.negatives) == (b.steps, b.proper_steps, b.failed, b.negatives)
            assert np.abs(np.subtract(a.extra["end"][:2], b.extra["end"][:2])).max() <= 1e-3
            assert a_pol._corner == b_pol._corner and abs(a_pol._carry - b_pol._carry) <= 1e-3
    plain = reactive_policy(run.actions)
    assert com.run(plain, world.starts[0], 5, 50).extra["backend"] == "pymunk"  # only when asked for


def test_learning_from_recordings_refuses_the_compiled_loop(tmp_path):
    """``rlga learn-offline`` / the offline learner node have no training loop to compile: refused by name."""
    from rlga_ros.offline import learn_offline

    with pytest.raises(ConfigError, match=r"^learning\.backend: 'compiled' .*learning\.backend=reference"):
        learn_offline(_cfg("compiled"), [], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_tournament_and_crossover_mix_parents_as_genetic_py():
    """Two parents that differ in every gene, the first fitter, 20 actions (mutation rare: P = 1/19 for
    the best action, 2/18 for the second): the shares of children of either line alone (tournament
    selection) and of mixed children (the crossover rate), and how evenly a mixed child takes its genes
    (the 1/2 per gene), over many generations, agree with genetic.py within 5 standard errors."""
    from rlga_ros.core import genetic as G
    from rlga_ros.core import genetic_kernels as GK

    ns, na = 40, 20
    q = np.tile(-np.linspace(0.1, 2.0, na), (ns, 1))
    q[:, [1, na - 1]] = q[:, [na - 1, 1]]  # action na-1 second best: the other parent's genes
    mutable = np.ones(ns, dtype=bool)
    pop = np.stack([np.zeros(ns, np.int64), np.full(ns, na - 1, np.int64)])
    fitness = np.array([5.0, 3.0])
    rng = np.random.default_rng(9)
    GK.seed(3)
    n, size = 2000, 8
    got = np.concatenate([GK.next_generation(pop, 2, fitness, q, mutable, size, 2, 0.5)[2:] for _ in range(n)])
    want = np.concatenate(
        [G.next_generation(pop, fitness, q, mutable, size, rng, "paper", 2, 0.5)[2:] for _ in range(n)]
    )

    def stats(children):
        a, b = (children == 0).sum(axis=1), (children == na - 1).sum(axis=1)
        mixed = (a >= 8) & (b >= 8)
        share = b[mixed] / (a[mixed] + b[mixed])
        return np.array([mixed.mean(), ((a >= 8) & (b < 8)).mean(), ((a < 8) & (b >= 8)).mean()]), share

    (ka, sa), (kb, sb) = stats(got), stats(want)
    se = np.sqrt(kb * (1 - kb) * 2.0 / len(got))
    assert (np.abs(ka - kb) <= 5 * se).all(), (ka, kb, se)
    assert 0.12 < kb[0] < 0.25 and kb[1] > 2 * kb[2]  # mixed children; the fitter parent's line dominates
    da, db = np.abs(sa - 0.5), np.abs(sb - 0.5)
    assert abs(da.mean() - db.mean()) <= 5 * np.sqrt(da.var() / len(da) + db.var() / len(db))


def test_a_kernel_cache_is_flushed_when_a_file_it_was_compiled_from_changes(tmp_path, monkeypatch):
    """numba's cache checks only a kernel's own file; ``kernel_cache.refresh_cache`` also checks the files of
    the kernels it calls and the layouts it freezes (kernels.py for the learning loop)."""
    import importlib
    import sys

    from rlga_ros.core.kernel_cache import refresh_cache

    (tmp_path / "dep_mod.py").write_text("K = 2\n")
    (tmp_path / "ker_mod.py").write_text(
        "from numba import njit\nfrom dep_mod import K\n\n@njit(cache=True)\ndef f(x):\n    return x * K\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    dep, ker = importlib.import_module("dep_mod"), importlib.import_module("ker_mod")
    try:
        assert ker.f(3) == 6
        refresh_cache(ker, (dep,))  # first sight: flushed (its origin unknown), stamp written
        ker.f.recompile()  # compiled and saved again
        assert list((tmp_path / "__pycache__").glob("ker_mod.f-*.nbi"))
        assert ker.f._cache.load_overload(ker.f.signatures[0], ker.f.targetctx) is not None
        refresh_cache(ker, (dep,))  # unchanged: kept
        assert ker.f._cache.load_overload(ker.f.signatures[0], ker.f.targetctx) is not None
        (tmp_path / "dep_mod.py").write_text("K = 5\n")
        refresh_cache(ker, (dep,))  # a dependency changed: flushed, so the next process compiles afresh
        assert ker.f._cache.load_overload(ker.f.signatures[0], ker.f.targetctx) is None
    finally:
        sys.modules.pop("ker_mod", None)
        sys.modules.pop("dep_mod", None)
