"""Run backends (``--backend local|ray``): the same rows wherever the runs execute; clear usage errors."""

from __future__ import annotations

import json

import pytest

from rlga_ros.backends import LocalBackend, make_backend
from rlga_ros.cli import main as rlga
from rlga_ros.core.errors import UsageError
from rlga_ros.experiments import STRATEGIES

TINY = ["--seeds", "1..2", "--budget-minutes", "1", "--rejudge", "1", "--jobs", "2"]


def _square(x):
    return x * x


def test_local_backend_returns_futures_of_any_function():
    with LocalBackend(2) as be:
        assert sorted(f.result() for f in [be.submit(_square, k) for k in range(5)]) == [0, 1, 4, 9, 16]


def test_bad_backend_arguments_are_usage_errors():
    with pytest.raises(UsageError, match="--address: only with --backend ray"):
        make_backend("local", 2, "10.0.0.1:6379")
    with pytest.raises(UsageError, match="--jobs: must be at least 1"):
        make_backend("local", 0)
    with pytest.raises(UsageError, match="--backend: must be one of local, ray"):
        make_backend("slurm", 2)


def _rows(out):
    rows = {}
    for p in sorted(out.glob("*-seed*.json")):
        r = json.loads(p.read_text())
        r.pop("wall_seconds", None)
        rows[p.name] = r
    return rows


def test_seeds_on_a_local_ray_instance_give_the_rows_of_the_process_pool(tmp_path):
    """`rlga seeds --backend ray` (a private local Ray instance) learns exactly what the pool learns."""
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("a Ray instance is already running in this process")
    a, b = tmp_path / "local", tmp_path / "ray"
    assert rlga(["seeds", "--algo", "ttd", *TINY, "--out", str(a)]) == 0
    assert rlga(["seeds", "--algo", "ttd", *TINY, "--backend", "ray", "--out", str(b)]) == 0
    assert not ray.is_initialized()  # its own instance, shut down afterwards
    ra, rb = _rows(a), _rows(b)
    assert list(ra) == ["ttd-seed1.json", "ttd-seed2.json"] and ra == rb
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert sb["backend"] == "ray" and sa["ttd"] == sb["ttd"]


def test_experiment_on_ray_reuses_and_matches_the_pool_cache(tmp_path):
    """`rlga experiment table1 --backend ray` writes the same raw rows as the pool; a second call on the
    pool finds all of them cached (same spec, whichever backend learnt it)."""
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("a Ray instance is already running in this process")
    tiny = ["--seeds", "1..1", "--budget-minutes", "1", "--rejudge", "1", "--chi-steps", "100", "--jobs", "2"]
    a, b = tmp_path / "local", tmp_path / "ray"
    assert rlga(["experiment", "table1", *tiny, "--out", str(a)]) == 0
    assert rlga(["experiment", "table1", *tiny, "--backend", "ray", "--out", str(b)]) == 0
    assert json.loads((b / "table1_timing.json").read_text())["backend"] == "ray"
    ra, rb = _rows(a / "runs"), _rows(b / "runs")
    assert len(ra) == len(STRATEGIES) and ra == rb  # one row per Table I strategy
    assert (a / "table1.json").read_text() == (b / "table1.json").read_text()
    assert rlga(["experiment", "table1", *tiny, "--out", str(b)]) == 0
    assert json.loads((b / "table1_timing.json").read_text())["learnt"] == 0
