"""The convergence certificate's options: more than one map (``also_maps``), and counted attempts for
episodic tasks (rule ``attempts``)."""

import numpy as np
import pytest

from rlga_ros.core.config import ConfigError, load_learning_config
from rlga_ros.core.evaluation import ConvergenceCheck, EvalResult
from rlga_ros.core.maps import load_map
from rlga_ros.core.paths import config_dir
from rlga_ros.core.tasks import make_task


def test_training_map_starts_join_the_certificate_with_seeds_of_their_own():
    world, train = load_map("test"), load_map("training")
    chk = ConvergenceCheck(world, None, None, None, 2000, 0, seed=5, rule="certified", rounds=2, also=[(train, None)])
    assert chk.certificate_runs == 2 * len(world.starts) + 2 * len(train.starts)
    extra = chk.also_plan(3)
    assert sorted(i for _, i, _ in extra) == sorted(list(range(len(train.starts))) * 2)
    seeds = {s for _, s in chk.plan(3)} | {s for _, _, s in extra}
    assert len(seeds) == 2 * len(world.starts) + 2 * len(train.starts)  # no noise stream used twice
    assert not seeds & {s for _, _, s in chk.also_plan(4)}  # nor by the next call
    # a rounds-3 certificate is the rounds-2 one plus more runs (the calibration script relies on it)
    chk3 = ConvergenceCheck(world, None, None, None, 2000, 0, seed=5, rule="certified", rounds=3)
    assert chk3.plan(3)[:12] == chk.plan(3)


def test_also_maps_is_refused_with_the_paper_rule_and_for_evaluation_maps():
    with pytest.raises(ValueError, match="also_maps needs convergence.rule 'certified'"):
        ConvergenceCheck(
            load_map("test"), None, None, None, 2000, 0, seed=1, rule="paper", also=[(load_map("training"), None)]
        )
    from rlga_ros.core.learning import build_run

    cfg = load_learning_config([], {"convergence.also_maps": "training,eval_office"})
    with pytest.raises(ConfigError, match="convergence.also_maps: map 'eval_office'"):
        build_run(cfg, 1)
    with pytest.raises(ConfigError, match="^convergence.also_maps: .*nosuchmap"):
        build_run(load_learning_config([], {"convergence.also_maps": "nosuchmap"}), 1)
    run = build_run(load_learning_config([], {"convergence.also_maps": "training"}), 1)
    assert [w.name for w, _ in run.check.also] == ["training"] and run.check.certificate_runs == 24
    # the further map's runs go through the judge's own backend (convergence.rollouts), in that map
    r = run.check.also_rollouts[0].run(np.full(run.encoder.n_states, 2), run.check.also[0][0].starts[0], 7, 50)
    assert r.steps <= 50 and r.extra["backend"] == run.check.rollouts.backend


class Toy(ConvergenceCheck):
    """Attempts succeed or fail by their noise seed: one in ``every`` fails."""

    every = 10

    def attempt(self, policy, seed):
        self.ran += 1
        if seed % self.every == 0:
            return EvalResult(50, 47, True, 3, 0)
        return EvalResult(50, 50, False, 0, 1)


def _toy(every, **kw):
    c = Toy(load_map("door_90"), None, None, None, 2000, 0, seed=3, rule="attempts", **kw)
    c.every, c.ran = every, 0
    return c


def test_attempts_rule_passes_a_reliable_policy_and_refuses_a_90_percent_one():
    # 58 of 60: p = 0.9 passes P(Bin(60, 0.1) <= 2) = 5 % of checks, p = 0.99 passes 98 %
    weak, strong = _toy(10), _toy(100)
    assert weak.certificate_runs == 58
    weak_pass = sum(weak(None).converged for _ in range(200))
    strong_pass = sum(strong(None).converged for _ in range(200))
    assert weak_pass <= 25 and strong_pass >= 180, (weak_pass, strong_pass)
    # a failing check stops at the third failure (cheap rejection), a passing one runs all 60
    w = _toy(2)
    r = w(None)
    assert r.failed and r.extra["failures"] == 3 and w.ran < 60
    s = _toy(10**9)
    r = s(None)
    assert r.converged and s.ran == 60 and r.extra["passed"] == 60


def test_attempts_rule_needs_an_episodic_task():
    world = load_map("test")
    cfg = load_learning_config([])
    with pytest.raises(ValueError, match="needs an episodic task"):
        ConvergenceCheck(world, None, make_task("wall_following", world, cfg), None, 2000, 0, seed=1, rule="attempts")


def test_run_attempt_is_one_episode_in_the_real_door_map():
    from rlga_ros.core.learning import build_run

    cfg = load_learning_config(
        [config_dir() / "tasks" / "door_traversal.yaml"], {"convergence.rule": "attempts", "convergence.attempts": 8}
    )
    run = build_run(cfg, 2)
    check = run.check
    assert check.rule == "attempts" and check.task.episode_steps
    # spinning on the spot never reaches the door: every attempt times out or fails, none succeeds
    spin = np.zeros(run.encoder.n_states, dtype=np.int64)
    r = check.attempt(spin, 123)
    assert r.failed and r.episodes == 0 and r.steps <= check.task.episode_steps
    res = check(spin)
    assert res.failed and res.extra["failures"] == 3


def test_revisit_resumes_greedy_on_the_approach_to_a_solved_problem():
    """rlga.revisit_steps: after a solved local problem the robot is put back on a pose of the greedy run
    that led to it (not left where the solver stopped); 0 keeps the paper's behaviour."""
    from rlga_ros.core.learning import build_run
    from rlga_ros.core.protocol import Act, Teleport

    def after_solved(sets, n_cmds=8000):
        run = build_run(load_learning_config([], sets), 3)
        env, lrn = run.make_env(), run.learner
        orig, flag, out = lrn.explore, [], []

        def explore(start, to_failure):
            res = yield from orig(start, to_failure)
            if res is not None:
                flag.append(list(lrn._approach))
            return res

        lrn.explore = explore
        loop = lrn.run()
        cmd = next(loop)
        for _ in range(n_cmds):
            if flag:
                out.append((cmd, flag.pop()))
            cmd = loop.send(env.apply(cmd))
        return out

    off = after_solved({})
    on = after_solved({"rlga.revisit_steps": 30})
    assert off and on, "no solved local problem in 8000 commands"
    assert all(isinstance(c, Act) for c, _ in off)  # the greedy policy carries on
    assert all(isinstance(c, Teleport) and c.pose in a and 1 <= len(a) <= 31 for c, a in on)
    assert len({c.pose for c, a in on if len(a) > 1}) > len(on) // 2  # varied poses


def test_a_recorded_attempts_check_holds_every_attempt_for_the_plot():
    from rlga_ros.core.learning import build_run

    cfg = load_learning_config([config_dir() / "tasks" / "door_traversal.yaml"], {"convergence.rule": "attempts"})
    run = build_run(cfg, 2)
    spin = np.zeros(run.encoder.n_states, dtype=np.int64)
    res = run.check(spin, record=True)
    assert res.poses.shape == (res.steps + res.extra["runs"], 3) and len(res.states) == len(res.poses)


def test_compare_retests_door_policies_in_single_attempts():
    from rlga_ros.compare import _job_key, fresh_retest
    from rlga_ros.core.learning import build_run

    cfg = load_learning_config([config_dir() / "tasks" / "door_traversal.yaml"], {})
    run = build_run(cfg, 2)
    spin = np.zeros(run.encoder.n_states, dtype=np.int64)
    out = fresh_retest(spin, run.test_world, run.encoder, run.check.task, run.actions, cfg, 2, 2, unit="attempt")
    assert len(out) == len(run.test_world.starts) and all(row == [False, False] for row in out)
    wf = load_learning_config([], {})
    wrun = build_run(wf, 2)
    with pytest.raises(SystemExit, match="needs an episodic task"):
        fresh_retest(
            spin[: wrun.encoder.n_states],
            wrun.test_world,
            wrun.encoder,
            wrun.check.task,
            wrun.actions,
            wf,
            1,
            2,
            unit="attempt",
        )
    job = ("a", "rlga", 1, ["manual"], {}, 3, ["test"])
    assert _job_key(job + ("run",)) == _job_key(job)
    assert _job_key(job + ("attempt",)) != _job_key(job)


def test_compare_cache_key_follows_the_resolved_configuration(tmp_path):
    """A cached compare row is reused only for the configuration it was learnt under: the same parameter
    file with another value (as when a default changes) gets another key."""
    from rlga_ros.compare import _job_key

    params = tmp_path / "p.yaml"
    params.write_text("convergence:\n  rounds: 2\n")
    job = ("a", "rlga", 1, [str(params)], {}, 3, ["test"])
    key = _job_key(job)
    assert _job_key(job) == key
    params.write_text("convergence:\n  rounds: 3\n")
    assert _job_key(job) != key


def test_compare_resolves_each_configuration_once(tmp_path, monkeypatch, capsys):
    """`rlga compare` resolves a variant's configuration once for all its seeds (here every row is cached),
    and a run once for both learning and its row's cache key."""
    import argparse
    import json
    import types

    from rlga_ros import compare
    from rlga_ros.core import config, learning

    calls = []

    def counted(params, sets):
        calls.append(sets)
        return load_learning_config(params, sets)

    monkeypatch.setattr(config, "load_learning_config", counted)
    stats = types.SimpleNamespace(local_problems=0, unsolved=0, generations=0)
    fake = types.SimpleNamespace(
        run=lambda: types.SimpleNamespace(converged=True, learning_minutes=3.0, checks=[1]),
        learner=types.SimpleNamespace(greedy=lambda: [0, 1], stats=stats),
        worlds=(),  # one learning map (LearningRun.worlds)
    )
    monkeypatch.setattr(learning, "build_run", lambda cfg, seed: fake)
    job = ("a", "rlga", 1, ["manual"], {"convergence.rounds": 2}, 1, [], "run")
    row = compare.one_job(job)
    assert len(calls) == 1 and row["converged"] and row["policy"] == [0, 1]
    assert row["job"] == compare._job_key(job)

    params = [str(config.task_preset("wall_following")), "manual"]
    variants = {"a": {}, "b": {"convergence.rounds": 3}}
    for lab, sets in variants.items():
        for s in (1, 2, 3):
            j = (lab, "rlga", s, params, dict(sets, **{"convergence.budget_minutes": 120.0}), 1, ["test"], "run")
            cached = {"job": compare._job_key(j), "label": lab, "algo": "rlga", "seed": s, "converged": False}
            cached.update(minutes=120.0, checks=0, cpu_seconds=0.0, fresh={"test": [[False]]})
            (tmp_path / f"{lab}-seed{s}.json").write_text(json.dumps(cached))
    calls.clear()
    p = argparse.ArgumentParser()
    compare.add_arguments(p)
    argv = ["--variant", "a", "--variant", "b:convergence.rounds=3", "--seeds", "1..3", "--fresh-rounds", "1"]
    assert compare.main(p.parse_args([*argv, "--jobs", "1", "--out", str(tmp_path)])) == 0
    assert "6 runs (6 cached" in capsys.readouterr().out
    # one for the re-test's maps (the task's own settings, before any variant), then one per variant
    assert calls[0] == {} and [c.get("convergence.rounds") for c in calls[1:]] == [None, 3]


def test_door_preset_and_the_graphs_door_params_judge_in_attempts():
    """Door traversal converges by the attempts rule by default — in the task preset (``rlga learn
    --task door_traversal``, ``rlga experiment door``) and in the node graph's params file, which the
    learner node reads instead of the preset (graph ≡ headless needs both to agree)."""
    from rlga_ros.core.config import learning_config_from_mapping
    from rlga_ros.core.safe_load import load_yaml_file

    preset = load_learning_config([config_dir() / "tasks" / "door_traversal.yaml"], {})
    assert preset.convergence.rule == "attempts"
    assert load_learning_config([config_dir() / "tasks" / "wall_following.yaml"], {}).convergence.rule == "certified"
    nodes = load_yaml_file(config_dir() / "nodes" / "door_traversal.yaml")["/**"]["ros__parameters"]
    graph = learning_config_from_mapping(nodes)
    for key in ("task", "train_map", "som"):
        assert getattr(graph, key) == getattr(preset, key), key
    for key in ("rule", "test_map"):
        assert getattr(graph.convergence, key) == getattr(preset.convergence, key), key
    # experience replay: measured (and on by default) for wall following only, off for doors in both
    assert graph.replay.buffer_steps == preset.replay.buffer_steps == 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--task", "door_traversal", "--maps", "test"], "--maps test: .*has no door"),
        (["--maps", "test,nowhere"], "--maps nowhere: .*map file not found"),
        (["--fresh-unit", "attempt"], "needs an episodic task"),
    ],
)
def test_compare_refuses_a_retest_that_cannot_run_before_learning(tmp_path, monkeypatch, argv, message):
    """A fresh re-test on a map that does not exist or does not suit the task used to fail after each run
    had learnt (the run lost); now it is refused before any learning, naming the map."""
    from rlga_ros import compare
    from rlga_ros.cli import main as rlga

    monkeypatch.setattr(compare, "one_job", lambda job: pytest.fail("learnt before checking the re-test"))
    with pytest.raises(SystemExit, match=message):
        rlga(["compare", "--variant", "a:", "--seeds", "1", "--jobs", "1", "--out", str(tmp_path), *argv])
    assert not list(tmp_path.glob("*.json"))


def test_compare_retests_in_the_tasks_own_test_map_by_default():
    from rlga_ros.compare import check_retest
    from rlga_ros.core.config import task_preset

    assert check_retest([str(task_preset("door_traversal")), "manual"], None, "attempt") == ["door_90"]
    assert check_retest([str(task_preset("wall_following")), "manual"], None, "run") == ["test"]
