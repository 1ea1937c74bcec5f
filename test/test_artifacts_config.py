"""Artefacts are versioned and atomic; parameter files fail loudly with the file and key."""

import json

import numpy as np
import pytest

from rlga_ros.core import artifacts
from rlga_ros.core.artifacts import ArtifactError
from rlga_ros.core.config import ConfigError, LearningConfig, load_learning_config


def _save(d, q=None):
    q = np.full((4, 3), -0.5) if q is None else q
    return artifacts.save(d, {"q": q, "policy": q.argmax(1)}, {"n_states": 4, "n_actions": 3, "algo": "ttd"})


def test_round_trip(tmp_path):
    _save(tmp_path / "a")
    art = artifacts.load(tmp_path / "a")
    assert art.q.shape == (4, 3) and art.meta["version"] == artifacts.VERSION


@pytest.mark.parametrize(
    "damage,message",
    [
        (lambda d: (d / "meta.json").unlink(), "meta.json missing"),
        (lambda d: (d / "meta.json").write_text("{"), "corrupt JSON"),
        (lambda d: (d / "policy.npz").write_bytes(b"PK\x03\x04garbage"), "unreadable"),
        (lambda d: (d / "policy.npz").write_bytes((d / "policy.npz").read_bytes()[:40]), "unreadable"),
        (lambda d: (d / "meta.json").write_text(json.dumps({"format": "rlga_policy", "version": 99})), "version 99"),
        (lambda d: (d / "meta.json").write_text(json.dumps({"format": "other", "version": 1})), "format 'other'"),
    ],
)
def test_damaged_artefacts_name_the_problem(tmp_path, damage, message):
    d = _save(tmp_path / "a")
    damage(d)
    with pytest.raises(ArtifactError, match=message) as e:
        artifacts.load(d)
    assert str(d) in str(e.value)


def test_shape_mismatch_and_nan_refused(tmp_path):
    d = artifacts.save(
        tmp_path / "b", {"q": np.zeros((4, 3)), "policy": np.zeros(4, int)}, {"n_states": 5, "n_actions": 3}
    )
    with pytest.raises(ArtifactError, match="does not match"):
        artifacts.load(d)
    with pytest.raises(ArtifactError, match="NaN"):
        _save(tmp_path / "c", np.full((4, 3), np.nan))
    assert not (tmp_path / "c" / "meta.json").exists()


def test_failed_save_keeps_the_previous_artefact(tmp_path, monkeypatch):
    d = _save(tmp_path / "a", np.full((4, 3), -0.25))
    before = {p.name: p.read_bytes() for p in d.iterdir()}

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(artifacts.os, "replace", boom)
    with pytest.raises(OSError):
        _save(d, np.full((4, 3), -0.75))
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before  # no temp files, nothing changed
    assert artifacts.load(d).q[0, 0] == -0.25


def test_param_files_merge_and_validate(tmp_path):
    cfg = load_learning_config(["optimised"])
    assert (cfg.ttd.beta, cfg.ttd.lam, cfg.ttd.gamma, cfg.ttd.m) == (0.288282, 0.869965, 0.796462, 53)
    assert load_learning_config(["manual"]).ttd == LearningConfig().ttd
    bad = tmp_path / "bad.yaml"
    bad.write_text("ttd:\n  m: 0\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: ttd.m: must be >= 1, got 0"):
        load_learning_config([bad])
    bad.write_text("ttd: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_learning_config([bad])
    bad.write_text("rlga:\n  mutation_rule: random\n")
    with pytest.raises(ConfigError, match="must be one of"):
        load_learning_config([bad])
    with pytest.raises(ConfigError, match="must be finite"):
        load_learning_config([], {"ttd.beta": float("nan")})
    with pytest.raises(ConfigError, match="expected an integer"):
        load_learning_config([], {"ttd.m": 2.5})


def test_robot_and_sonar_are_part_of_the_learning_config(tmp_path):
    from rlga_ros.core.learning import build_run

    cfg = load_learning_config([], {"sonar.p_specular_miss": 0.0, "robot.substeps": 8})
    assert cfg.sonar.p_specular_miss == 0.0 and cfg.robot.substeps == 8
    run = build_run(cfg, 1)
    env = run.make_env()
    assert env.sim.sonar_config.p_specular_miss == 0.0 and env.sim.robot.substeps == 8
    with pytest.raises(ConfigError, match="sonar.min_range: must be >= 0"):
        load_learning_config([], {"sonar.min_range": -1.0})
    with pytest.raises(ConfigError, match="robot.substeps: must be >= 1"):
        load_learning_config([], {"robot.substeps": 0})
    with pytest.raises(ConfigError, match="robot.substeps: 2 is too few"):
        load_learning_config([], {"robot.linear_speed": 0.5, "robot.substeps": 2})  # 7.5 cm per sub-step
    with pytest.raises(ConfigError, match="expected a number"):
        load_learning_config([], {"robot.radius": "big"})
