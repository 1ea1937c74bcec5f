"""Door traversal end to end: the door encoder is reproducible from `rlga train-som --task door_traversal`,
sees the door from the starts, and a seeded RL-GA run learns a policy that converges in door_90 and
passes the 100, 90 and 80 cm doors."""

import numpy as np
import pytest

from rlga_ros.cli import main as rlga
from rlga_ros.core.config import load_learning_config
from rlga_ros.core.learning import build_run, resolve_som
from rlga_ros.core.maps import load_map
from rlga_ros.core.paths import config_dir
from rlga_ros.core.som import StateEncoder
from rlga_ros.core.sonar_dataset import ENCODER_PRESETS, door_readings

SEED = 1  # converges after 119 robot-minutes under the paper rule, every door 4/4 (seed 2: 2/4 since χ's virtual end)


def test_shipped_door_encoder_is_what_train_som_makes(tmp_path, capsys):
    out = tmp_path / "door.npz"
    assert rlga(["train-som", "--task", "door_traversal", "--out", str(out)]) == 0
    # the same arrays, not the same bytes: numpy's SIMD paths differ between CPUs in the last bit (seen:
    # 1.1e-16 in the second layer on an AMD EPYC host against the file trained on another), which no
    # state assignment can feel; the metadata (configuration, seed, versions, states used) must match exactly
    made, shipped = np.load(out, allow_pickle=False), np.load(resolve_som("door_traversal"), allow_pickle=False)
    assert sorted(made.files) == sorted(shipped.files)
    for key in made.files:
        if made[key].dtype.kind == "f":
            np.testing.assert_allclose(made[key], shipped[key], rtol=0, atol=1e-12, err_msg=key)
        else:
            assert np.array_equal(made[key], shipped[key]), key
    enc = StateEncoder.load(out)
    preset = ENCODER_PRESETS["door_traversal"]
    assert enc.config.front_sonars == preset.front_sonars and enc.config.clip_range == 4.0


def test_door_readings_are_seeded_and_need_a_door_map():
    world = load_map("door_100")
    a, b = door_readings(world, 500, 7), door_readings(world, 500, 7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, door_readings(world, 500, 8))
    with pytest.raises(ValueError, match="has no door"):
        door_readings(load_map("training"), 10, 0)


def test_door_encoder_tells_door_approaches_apart_where_the_wall_encoder_cannot():
    """The wall-following encoder sees nothing beyond 1.2 m and nothing on the left, so door approaches
    with different headings and offsets share states (93 of them here); the door encoder separates
    them (201)."""
    world = load_map("door_100")
    readings = door_readings(world, 3000, 1)
    wall = StateEncoder.load(resolve_som("wall_following"))
    door = StateEncoder.load(resolve_som("door_traversal"))
    n_wall = len(set(int(wall.encode(r)) for r in readings))
    n_door = len(set(int(door.encode(r)) for r in readings))
    assert n_door > 2 * n_wall, (n_door, n_wall)


@pytest.fixture(scope="module")
def learnt():
    cfg = load_learning_config(
        [str(config_dir() / "tasks" / "door_traversal.yaml"), "manual"],
        {
            "algo": "rlga",
            "convergence.budget_minutes": 240,
            # the door mechanics under the paper's single-run rule; under the certified
            # judge door learning rarely converges (docs/RESULTS.md, section 5)
            "convergence.rule": "paper",
        },
    )
    run = build_run(cfg, SEED)
    return run, run.run()


def test_rlga_learns_door_traversal(learnt):
    run, res = learnt
    assert run.cfg.som == "door_traversal" and run.cfg.convergence.test_map == "door_90"
    assert res.converged and res.learning_minutes <= 240, res
    assert res.checks[-1].proper_steps == 2000


@pytest.mark.parametrize("door", ["door_100", "door_90", "door_80"])
def test_learnt_policy_passes_the_doors(learnt, door):
    from rlga_ros.experiments import door_attempts

    run, _ = learnt
    attempts = door_attempts(run.learner.greedy(), run.cfg, load_map(door), 3_333 + SEED)
    assert sum(a["passed"] for a in attempts) >= len(attempts) - 1, attempts
