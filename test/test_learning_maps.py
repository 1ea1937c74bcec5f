"""Several learning maps (``train_map: a,b,c``; core/learning_maps.py): the map changes at restarts, one map
is the run it always was, evaluation maps are refused, checkpoints resume."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rlga_ros.core import checkpoint
from rlga_ros.core.config import ConfigError, LearningConfig, load_learning_config
from rlga_ros.core.learning import build_run
from rlga_ros.core.learning_maps import MapRotation, map_names
from rlga_ros.core.maps import load_map
from rlga_ros.core.paths import config_dir
from rlga_ros.core.protocol import Teleport

MAPS = "training,learn_tloop,learn_long,learn_lcorr"
LEARN_MAPS = ["learn_tloop", "learn_long", "learn_lcorr"]


def _cfg(train_map: str, **over) -> LearningConfig:
    o = {"train_map": train_map, "convergence.budget_minutes": 6}
    o.update(over)
    return load_learning_config([config_dir() / "tasks" / "wall_following.yaml", "manual"], o)


@pytest.mark.parametrize("name", LEARN_MAPS)
def test_learning_maps_load_start_clear_and_differ_from_every_shipped_map(name):
    w = load_map(name)
    assert w.name == name and "LEARNING ONLY" in w.description and len(w.starts) >= 6
    segs = {tuple(np.round(s, 3)) for s in np.asarray(w.segments).tolist()}
    for other in ("training", "test", "eval_corners", "eval_corridors", "eval_curved", "eval_office"):
        o = {tuple(np.round(s, 3)) for s in np.asarray(load_map(other).segments).tolist()}
        assert len(segs & o) <= 1, (name, other)  # not a copy (one shared edge at most)


def _drive(run, commands: int, restarts: int = 0):
    """Drive ``run`` headless for ``commands`` commands (or until ``restarts`` teleports with a map index);
    (teleports with their map index, env)."""
    env, s = run.make_env(), run.session
    seen = []
    for _ in range(commands):
        cmd = s.pending
        if s.finished:
            break
        obs = env.apply(cmd)
        if isinstance(cmd, Teleport):
            seen.append((cmd.world, env.sim.world.name, obs.frame.pose))
            if restarts and sum(w is not None for w, _, _ in seen) >= restarts:
                break
        s.observe(obs)
    return seen, env


@pytest.mark.parametrize("algo", ["ttd", "rlga"])
def test_the_map_changes_round_robin_at_every_restart(algo):
    run = build_run(_cfg(MAPS, algo=algo, **{"convergence.budget_minutes": 240}), 4)
    names = map_names(MAPS)
    assert isinstance(run.task, MapRotation) and [w.name for w in run.worlds] == names
    seen, env = _drive(run, 60000, restarts=6)
    restarts = [(w, n, p) for w, n, p in seen if w is not None]
    assert len(restarts) >= 6, len(seen)
    for k, (w, name, pose) in enumerate(restarts):
        assert w == k % len(names) and name == names[w]  # restart k in map k mod n, the sim in that map
        assert (
            pose in [type(pose)(float(q.x), float(q.y), float(q.theta)) for q in run.worlds[w].starts]
            or min(abs(pose.x - q.x) + abs(pose.y - q.y) for q in run.worlds[w].starts) < 1e-3
        )
    steps = run.map_steps()
    assert sum(steps.values()) == run.session.robot_steps and all(steps[names[w]] > 0 for w, _, _ in restarts[:-1])
    if algo == "rlga":
        # the GA's teleports (to the failure's approach) stay in the map of the failure
        current = None
        for w, name, _ in seen:
            if w is not None:
                current = name
            else:
                assert name == current
        assert any(w is None for w, _, _ in seen)


def test_one_map_is_the_run_it_always_was():
    one, listed = build_run(_cfg("training"), 3), build_run(_cfg("training,learn_tloop"), 3)
    assert not isinstance(one.task, MapRotation) and one.world.name == "training"
    assert one.meta()["train_map"] == "training" and listed.meta()["train_map"] == "training,learn_tloop"
    assert one.run_id != listed.run_id  # the run id includes the map list
    seen, _ = _drive(one, 1500)
    assert seen and all(w is None for w, _, _ in seen)  # no map index in any command: as before


def test_a_list_starting_with_the_map_drives_as_it_until_the_second_restart():
    """TTD (every teleport a restart): 'training,learn_tloop' and 'training' see the same frames and learn
    the same Q up to the list's second restart, which moves to learn_tloop."""
    a, b = build_run(_cfg("training", algo="ttd"), 3), build_run(_cfg("training,learn_tloop", algo="ttd"), 3)
    ea, eb = a.make_env(), b.make_env()
    teleports = 0
    while True:
        ca, cb = a.session.pending, b.session.pending
        if isinstance(cb, Teleport):
            teleports += 1
            if teleports == 2:
                assert cb.world == 1
                break
            assert ca == Teleport(cb.pose) and cb.world == 0
        else:
            assert ca == cb
        oa, ob = ea.apply(ca), eb.apply(cb)
        assert np.array_equal(oa.frame.ranges, ob.frame.ranges) and oa.state == ob.state
        a.session.observe(oa)
        b.session.observe(ob)
    assert a.session.robot_steps > 20 and np.array_equal(a.learner.q, b.learner.q)
    eb.apply(cb)
    assert eb.sim.world.name == "learn_tloop"


@pytest.mark.parametrize("bad", ["training,eval_office", "eval_curved,training"])
def test_evaluation_maps_are_refused_in_the_list(bad):
    with pytest.raises(ConfigError, match=r"train_map: map 'eval_\w+' .* is evaluation-only"):
        build_run(_cfg(bad), 1)


@pytest.mark.parametrize("bad", ["training,", "training,,test", "training,training", "training,nosuchmap"])
def test_malformed_lists_are_refused_naming_the_key(bad):
    with pytest.raises(ConfigError, match=r"^train_map: "):
        build_run(_cfg(bad), 1)


def test_compiled_loop_swaps_the_walls_at_restarts():
    pytest.importorskip("numba")
    cfg = _cfg(MAPS, **{"learning.backend": "compiled", "convergence.budget_minutes": 240})
    run = build_run(cfg, 2)
    sess = run.session
    segs = [w[1] for w in sess._worlds]
    assert len(segs) == 4 and all(
        segs[i].shape != segs[j].shape or not np.array_equal(segs[i], segs[j]) for i in range(4) for j in range(i)
    )
    used = []
    orig = sess._restart

    def spy():
        orig()
        used.append(next(i for i, w in enumerate(sess._worlds) if w is sess._world))

    sess._restart = spy
    run.run()
    assert len(used) >= 5 and used == [k % 4 for k in range(len(used))], used
    steps = run.map_steps()  # where the robot time went: every map had some, they add up
    assert list(steps) == map_names(MAPS) and sum(steps.values()) == sess.robot_steps and min(steps.values()) > 0
    # one map: a single packing, never swapped
    one = build_run(dataclasses.replace(cfg, train_map="training"), 2)
    assert len(one.session._worlds) == 1


def test_checkpoint_resume_with_several_maps_is_bit_identical(tmp_path):
    cfg = _cfg(MAPS, **{"convergence.budget_minutes": 4, "algo": "ttd"})
    ref = build_run(cfg, 5)
    ref.run()
    run = build_run(cfg, 5)
    env = run.make_env()
    ck = checkpoint.Checkpointer(run, tmp_path, every=0, sim=env.sim)
    s = run.session
    for _ in range(500):
        obs = env.apply(s.pending)
        s.observe(obs)
        ck.observed(obs)
    ck.write()
    doc = checkpoint.read(tmp_path)
    assert doc["config"]["train_map"] == MAPS and "sim.map" in doc["digest"]
    r = checkpoint.resume(tmp_path)
    r.run.session.run(r.env)
    assert np.array_equal(r.run.learner.q, ref.learner.q)
    # the same checkpoint with another map list does not resume
    import json

    doc["config"]["train_map"] = "training,learn_long,learn_tloop,learn_lcorr"
    (tmp_path / checkpoint.NAME).write_text(json.dumps(doc))
    with pytest.raises(checkpoint.CheckpointError, match="differs from the checkpoint"):
        checkpoint.resume(tmp_path)


def test_compare_variants_keep_the_commas_of_a_map_list():
    from rlga_ros.compare import parse_variant

    name, sets = parse_variant("multi:learning.backend=compiled,train_map=training,learn_tloop,ttd.m=20")
    assert name == "multi" and sets["train_map"] == "training,learn_tloop" and sets["ttd.m"] == 20
    assert sets["learning.backend"] == "compiled"
    assert parse_variant("base:")[1] == {} and parse_variant("base")[1] == {}


def test_least_time_order_goes_to_the_map_driven_least():
    """The experiment hook (MapRotation.order = 'least_time'): the first restart in map 0, then always the
    map with the fewest robot steps so far; an unknown order is refused."""
    worlds = tuple(load_map(n) for n in ("training", "learn_tloop", "learn_long"))
    cfg = _cfg("training")
    from rlga_ros.core.tasks import make_task

    rot = MapRotation([make_task("wall_following", w, cfg) for w in worlds], worlds)
    rot.order = "least_time"
    rng = np.random.default_rng(0)
    got = []
    for steps in (0, 500, 600, 2000, 2100, 2200):
        got.append(rot.next_start(rng, steps)[1])
    # 0 → map 0; map 0 has 500 → map 1 (0 steps, first of the ties); map 1 has 100 → map 2; map 2 has
    # 1400 → map 1 (100); map 1 has 200 → map 1 again (200 < 500 < 1400); then 300 → still map 1
    assert got == [0, 1, 2, 1, 1, 1] and rot.account(2200) == [500, 300, 1400]
    rot.order = "random"
    with pytest.raises(ValueError, match="MapRotation.order"):
        rot.next_start(rng, 2300)
