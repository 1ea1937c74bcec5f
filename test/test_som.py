"""Tests of the two-layer Kohonen state encoder (rlga_ros.core.som).

Synthetic sonar data: a robot at random poses inside random rectangular rooms / corridors, ray
distances computed analytically (no simulator dependency).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest
from minisom import MiniSom

from rlga_ros.core import som as som_mod
from rlga_ros.core.som import (
    EncoderConfig,
    SomFileError,
    StateEncoder,
    auto_grid_shape,
    train_encoder,
    transform_groups,
)

SONAR_ANGLES = np.arange(16) * (2.0 * np.pi / 16.0)  # i * 22.5 deg CCW from the front


# ---------------------------------------------------------------------------------------------
# synthetic data
# ---------------------------------------------------------------------------------------------
def box_ranges(x, y, theta, length, width, noise=0.0, rng=None):
    """Distances along the 16 sonar axes from poses inside the box [0, length] x [0, width]."""
    x, y, theta, length, width = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (x, y, theta, length, width))
    a = theta[:, None] + SONAR_ANGLES
    dx, dy = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > 1e-12, (length[:, None] - x[:, None]) / dx, np.where(dx < -1e-12, -x[:, None] / dx, np.inf))
        ty = np.where(dy > 1e-12, (width[:, None] - y[:, None]) / dy, np.where(dy < -1e-12, -y[:, None] / dy, np.inf))
    r = np.minimum(tx, ty)
    if noise:
        r = r + rng.normal(0.0, noise, r.shape)
    return np.clip(r, 0.15, 6.5)


def synthetic_readings(n, seed=0, noise=0.02):
    """Diverse plausible readings: random room 3-12 m x 1-4 m, random pose and heading."""
    rng = np.random.default_rng(seed)
    length = rng.uniform(3.0, 12.0, n)
    width = rng.uniform(1.0, 4.0, n)
    x = rng.uniform(0.2, length - 0.2)
    y = rng.uniform(0.2, width - 0.2)
    theta = rng.uniform(-np.pi, np.pi, n)
    return box_ranges(x, y, theta, length, width, noise, rng)


def brute_force_states(enc: StateEncoder, readings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference pipeline written the slow, obvious way: (layer-1 winners (N, 2), states (N,))."""
    cfg = enc.config
    rows, cols = cfg.first_shape
    w1 = []
    for g, x in zip(("front", "right"), transform_groups(readings, cfg)):
        w = enc.weights[g].reshape(rows * cols, -1)
        d = np.linalg.norm(x[:, None, :] - w[None, :, :], axis=2)
        w1.append(d.argmin(axis=1))
    w1 = np.stack(w1, axis=1)
    z = np.concatenate(
        [np.stack([w1[:, k] // cols / (rows - 1), w1[:, k] % cols / (cols - 1)], axis=1) for k in range(2)], axis=1
    )
    w2 = enc.weights["second"].reshape(enc.n_states, -1)
    states = np.linalg.norm(z[:, None, :] - w2[None, :, :], axis=2).argmin(axis=1)
    return w1, states


def grid_distance(enc: StateEncoder, a, b) -> np.ndarray:
    """Chebyshev distance between states on the second-layer grid."""
    cols = enc.second_shape[1]
    a, b = np.asarray(a), np.asarray(b)
    return np.maximum(np.abs(a // cols - b // cols), np.abs(a % cols - b % cols))


# ---------------------------------------------------------------------------------------------
# fixtures
# ---------------------------------------------------------------------------------------------
FAST = dict(first_iterations=1500, second_iterations=3000)


@pytest.fixture(scope="module")
def train_data():
    return synthetic_readings(6000, seed=0)


@pytest.fixture(scope="module")
def encoder(train_data):
    # the synthetic rooms spread readings up to 2.5 m: encode that whole range (the shipped encoder
    # clips at 1.2 m because wall following only needs the near field)
    return train_encoder(train_data, EncoderConfig(clip_range=2.5))


@pytest.fixture(scope="module")
def test_data():
    return synthetic_readings(4000, seed=123)


# ---------------------------------------------------------------------------------------------
# config
# ---------------------------------------------------------------------------------------------
def test_default_config_matches_paper():
    cfg = EncoderConfig().validate()
    assert cfg.n_states == 220
    assert cfg.second_grid == (20, 11)
    assert cfg.front_sonars == (14, 15, 0, 1) and cfg.right_sonars == (10, 11, 12, 13)


@pytest.mark.parametrize("n, shape", [(220, (20, 11)), (100, (10, 10)), (12, (4, 3)), (7, (7, 1))])
def test_auto_grid_shape(n, shape):
    assert auto_grid_shape(n) == shape
    assert EncoderConfig(n_states=n).second_grid == shape


def test_lists_become_tuples():
    cfg = EncoderConfig(front_sonars=[15, 0, 1], first_shape=[5, 5], second_shape=[10, 22])
    assert cfg.front_sonars == (15, 0, 1) and cfg.first_shape == (5, 5)
    assert cfg.second_shape == (10, 22)
    cfg.validate()
    assert EncoderConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize(
    "field, value",
    [
        ("front_sonars", (14, 16)),
        ("front_sonars", (0, 0, 1)),
        ("front_sonars", ()),
        ("right_sonars", (-1, 12)),
        ("right_sonars", (12.0, 13)),
        ("right_sonars", (12,)),  # pca init needs >= 2 inputs
        ("n_sonars", 0),
        ("min_range", 0.0),
        ("clip_range", 0.1),  # <= min_range
        ("clip_range", float("nan")),
        ("transform", "log"),
        ("init", "zeros"),
        ("first_shape", (6, 0)),
        ("first_shape", (6,)),
        ("first_shape", (1, 1)),
        ("n_states", 0),
        ("n_states", True),
        ("second_shape", (20, 10)),  # 200 != 220
        ("second_shape", (-20, -11)),
        ("first_iterations", 0),
        ("second_iterations", 2.5),
        ("first_sigma", -1.0),
        ("second_sigma", 0),
        ("learning_rate", float("inf")),
        ("seed", -1),
        ("seed", 1.5),
    ],
)
def test_validate_names_the_field(field, value):
    cfg = EncoderConfig(**{field: value})
    with pytest.raises(ValueError, match=field):
        cfg.validate()


def test_from_dict_rejects_unknown_keys():
    with pytest.raises(ValueError, match="bogus"):
        EncoderConfig.from_dict({"bogus": 1})


def test_transform_ranges():
    r = np.full((1, 16), 0.15)
    r[0, 0] = 2.5
    r[0, 1] = 6.5
    lin_f, _ = transform_groups(r, EncoderConfig(transform="linear", clip_range=2.5))  # front = 14, 15, 0, 1
    np.testing.assert_allclose(lin_f[0], [0.06, 0.06, 1.0, 1.0])
    inv_f, _ = transform_groups(r, EncoderConfig(transform="inverse", clip_range=2.5))
    np.testing.assert_allclose(inv_f[0], [1.0, 1.0, 0.0, 0.0], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# winner search
# ---------------------------------------------------------------------------------------------
def random_encoder(transform, seed=0, n_states=220):
    rng = np.random.default_rng(seed)
    cfg = EncoderConfig(transform=transform, n_states=n_states)
    rows2, cols2 = cfg.second_grid
    weights = {
        "front": rng.uniform(0, 1, (6, 6, 4)),
        "right": rng.uniform(0, 1, (6, 6, 4)),
        "second": rng.uniform(0, 1, (rows2, cols2, 4)),
    }
    return StateEncoder(cfg, weights)


@pytest.mark.parametrize("transform", ["linear", "inverse"])
def test_winner_search_matches_brute_force_on_random_weights(transform):
    enc = random_encoder(transform)
    x = np.random.default_rng(1).uniform(0.15, 6.5, (3000, 16))
    w1_ref, states_ref = brute_force_states(enc, x)
    np.testing.assert_array_equal(enc.first_layer_winners(x), w1_ref)
    np.testing.assert_array_equal(enc.encode_batch(x), states_ref)
    np.testing.assert_array_equal([enc.encode(row) for row in x[:500]], states_ref[:500])


def test_winner_search_matches_minisom_winner(encoder, test_data):
    cfg = encoder.config
    winners = encoder.first_layer_winners(test_data[:300])
    for k, (g, x) in enumerate(zip(("front", "right"), transform_groups(test_data[:300], cfg))):
        ref = MiniSom(*cfg.first_shape, x.shape[1])
        ref._weights = np.array(encoder.weights[g])
        expected = [np.ravel_multi_index(ref.winner(row), cfg.first_shape) for row in x]
        np.testing.assert_array_equal(winners[:, k], expected)


def test_trained_encoder_matches_brute_force(encoder, test_data):
    w1_ref, states_ref = brute_force_states(encoder, test_data)
    np.testing.assert_array_equal(encoder.first_layer_winners(test_data), w1_ref)
    np.testing.assert_array_equal(encoder.encode_batch(test_data), states_ref)


def test_encode_equals_encode_batch(encoder, test_data):
    batch = encoder.encode_batch(test_data)
    assert batch.dtype == np.int64 and batch.shape == (len(test_data),)
    single = np.array([encoder.encode(row) for row in test_data])
    np.testing.assert_array_equal(single, batch)
    assert all(type(encoder.encode(row)) is int for row in test_data[:5])
    assert batch.min() >= 0 and batch.max() < encoder.n_states


def test_encode_accepts_lists_and_float32(encoder, test_data):
    row = test_data[0]
    assert encoder.encode(row.tolist()) == encoder.encode(row)
    assert encoder.encode(row.astype(np.float32)) == encoder.encode(row.astype(np.float32).astype(np.float64))


# ---------------------------------------------------------------------------------------------
# what the encoder learnt
# ---------------------------------------------------------------------------------------------
def test_uses_most_states_on_diverse_data(encoder, test_data):
    usage = encoder.state_usage(test_data)
    assert usage.shape == (220,) and usage.sum() == len(test_data)
    assert (usage > 0).sum() >= 150  # observed ~210
    assert usage.max() < 0.05 * len(test_data)  # no state swallows the data
    assert encoder.metadata["states_used"] >= 150


def test_nearby_readings_map_to_same_or_neighbouring_states(encoder, test_data):
    rng = np.random.default_rng(7)
    a = encoder.encode_batch(test_data)
    b = encoder.encode_batch(np.clip(test_data + rng.normal(0, 0.01, test_data.shape), 0.15, 6.5))
    near = grid_distance(encoder, a, b) <= 1
    assert (a == b).mean() > 0.8
    assert near.mean() > 0.97
    # and that this is a property of the map, not of the test: unrelated readings are rarely near
    c = encoder.encode_batch(test_data[rng.permutation(len(test_data))])
    assert (grid_distance(encoder, a, c) <= 1).mean() < 0.3


def situation(kind, rng=None, noise=0.0):
    """Readings for a robot heading +x (right side = -y) in a 20 m room."""
    if kind == "wall_close_right":
        args = (10.0, 0.4, 0.0, 20.0, 2.5)
    elif kind == "wall_far_right":
        args = (10.0, 2.3, 0.0, 20.0, 5.0)
    elif kind == "wall_in_front":
        args = (19.6, 1.25, 0.0, 20.0, 2.5)
    else:
        raise KeyError(kind)
    return box_ranges(*args, noise=noise, rng=rng)[0]


def test_different_situations_get_different_states(encoder):
    kinds = ("wall_close_right", "wall_far_right", "wall_in_front")
    states = {k: encoder.encode(situation(k)) for k in kinds}
    assert len(set(states.values())) == 3, states
    # robust to sonar noise: the most common state of each noisy situation stays distinct
    rng = np.random.default_rng(3)
    modes = {}
    for k in kinds:
        s = encoder.encode_batch(np.stack([situation(k, rng, 0.02) for _ in range(50)]))
        modes[k] = np.bincount(s).argmax()
    assert len(set(modes.values())) == 3, modes
    # and far apart on the state map
    for i, a in enumerate(kinds):
        for b in kinds[i + 1 :]:
            assert grid_distance(encoder, states[a], states[b]) >= 2, (a, b, states)


def test_metadata(encoder, train_data):
    md = encoder.metadata
    assert md["trained_samples"] == len(train_data)
    assert set(md["quantization_error"]) == {"front", "right", "second"}
    assert all(v > 0 for v in md["quantization_error"].values())
    assert 0 < md["states_used"] <= 220
    assert md["seed"] == 0
    assert md["minisom_version"] and md["numpy_version"] == np.__version__
    md["seed"] = 99  # a copy, not the encoder's own dict
    assert encoder.metadata["seed"] == 0


def test_weights_are_read_only(encoder):
    with pytest.raises(ValueError):
        encoder.weights["front"][0, 0, 0] = 1.0


def test_other_n_states_and_inverse_transform():
    x = synthetic_readings(1500, seed=5)
    enc = train_encoder(x, EncoderConfig(n_states=100, transform="inverse", init="random", first_shape=(5, 4), **FAST))
    assert enc.second_shape == (10, 10) and enc.n_states == 100
    s = enc.encode_batch(x)
    assert s.max() < 100 and len(np.unique(s)) > 50
    np.testing.assert_array_equal(brute_force_states(enc, x)[1], s)


# ---------------------------------------------------------------------------------------------
# reproducibility
# ---------------------------------------------------------------------------------------------
def test_same_seed_same_weights_different_seed_different_weights():
    x = synthetic_readings(1500, seed=9)
    cfg = EncoderConfig(seed=4, **FAST)
    a, b = train_encoder(x, cfg), train_encoder(x.copy(), cfg)
    c = train_encoder(x, dataclasses.replace(cfg, seed=5))
    for g in ("front", "right", "second"):
        np.testing.assert_array_equal(a.weights[g], b.weights[g])
        assert not np.array_equal(a.weights[g], c.weights[g]), g
    assert a.metadata == b.metadata


def test_random_init_reproducible():
    x = synthetic_readings(1000, seed=2)
    cfg = EncoderConfig(init="random", **FAST)
    a, b = train_encoder(x, cfg), train_encoder(x, cfg)
    np.testing.assert_array_equal(a.weights["second"], b.weights["second"])


# ---------------------------------------------------------------------------------------------
# bad inputs
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad, match",
    [
        (np.full(15, 1.0), "shape"),
        (np.full((1, 16), 1.0), "shape"),
        (np.full((16, 1), 1.0), "shape"),
        (np.array(1.0), "shape"),
        (np.r_[np.full(15, 1.0), np.nan], "NaN"),
        (np.r_[np.inf, np.full(15, 1.0)], "inf"),
    ],
)
def test_encode_rejects_bad_readings(encoder, bad, match):
    with pytest.raises(ValueError, match=match):
        encoder.encode(bad)


def test_encode_batch_rejects_bad_readings(encoder):
    with pytest.raises(ValueError, match="shape"):
        encoder.encode_batch(np.ones(16))
    x = np.ones((5, 16))
    x[3, 2] = np.nan
    with pytest.raises(ValueError, match="row 3"):
        encoder.encode_batch(x)


def test_train_rejects_bad_data():
    good = synthetic_readings(400, seed=1)
    with pytest.raises(ValueError, match="shape"):
        train_encoder(good[:, :15])
    with pytest.raises(ValueError, match="shape"):
        train_encoder(good[0])
    nan = good.copy()
    nan[17, 3] = np.nan
    with pytest.raises(ValueError, match="NaN.*row 17"):
        train_encoder(nan)
    inf = good.copy()
    inf[5, 0] = np.inf
    with pytest.raises(ValueError, match="inf"):
        train_encoder(inf)
    neg = good.copy()
    neg[8, 8] = -0.5
    with pytest.raises(ValueError, match="negative.*row 8"):
        train_encoder(neg)
    with pytest.raises(ValueError, match="fewer than the 220 nodes"):
        train_encoder(good[:219])
    with pytest.raises(ValueError, match="first_shape"):
        train_encoder(good, EncoderConfig(first_shape=(0, 3)))


# ---------------------------------------------------------------------------------------------
# save / load
# ---------------------------------------------------------------------------------------------
def test_save_load_round_trip(encoder, test_data, tmp_path):
    path = encoder.save(tmp_path / "enc.npz")
    assert os.listdir(tmp_path) == ["enc.npz"]  # one file, no temp left over
    loaded = StateEncoder.load(path)
    assert loaded.config == encoder.config
    assert loaded.metadata == encoder.metadata
    for g in ("front", "right", "second"):
        np.testing.assert_array_equal(loaded.weights[g], encoder.weights[g])
    np.testing.assert_array_equal(loaded.encode_batch(test_data), encoder.encode_batch(test_data))
    assert loaded.encode(test_data[0]) == encoder.encode(test_data[0])
    with np.load(path, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"]))
    assert meta["format"] == "rlga_som" and meta["version"] == 1
    assert meta["config"]["n_states"] == 220


def test_save_overwrites_and_accepts_str(encoder, tmp_path):
    other = random_encoder("linear")
    target = str(tmp_path / "enc.npz")
    other.save(target)
    encoder.save(target)
    np.testing.assert_array_equal(StateEncoder.load(target).weights["second"], encoder.weights["second"])
    assert os.listdir(tmp_path) == ["enc.npz"]


def _rewrite(src: Path, dst: Path, *, meta_fn=None, arrays_fn=None):
    with np.load(src, allow_pickle=False) as npz:
        contents = {k: npz[k] for k in npz.files}
    meta = json.loads(str(contents.pop("meta")))
    if meta_fn:
        meta = meta_fn(meta)
    if arrays_fn:
        contents = arrays_fn(contents)
    if meta is None:
        np.savez(dst, **contents)
    else:
        np.savez(dst, meta=np.array(json.dumps(meta)), **contents)
    return dst


def _set(d, keys, value):
    d = json.loads(json.dumps(d))
    target = d
    for k in keys[:-1]:
        target = target[k]
    target[keys[-1]] = value
    return d


@pytest.mark.parametrize(
    "name, make, match",
    [
        ("missing.npz", lambda good, p: p, "no such"),
        ("garbage.npz", lambda good, p: (p.write_bytes(b"not a zip file at all" * 10), p)[1], "not a readable"),
        (
            "truncated.npz",
            lambda good, p: (p.write_bytes(good.read_bytes()[: good.stat().st_size // 2]), p)[1],
            "not a readable",
        ),
        ("empty.npz", lambda good, p: (p.write_bytes(b""), p)[1], "not a readable"),
        ("v2.npz", lambda good, p: _rewrite(good, p, meta_fn=lambda m: _set(m, ["version"], 2)), "version 2"),
        ("fmt.npz", lambda good, p: _rewrite(good, p, meta_fn=lambda m: _set(m, ["format"], "other")), "format"),
        ("nometa.npz", lambda good, p: _rewrite(good, p, meta_fn=lambda m: None), "meta"),
        (
            "badcfg.npz",
            lambda good, p: _rewrite(good, p, meta_fn=lambda m: _set(m, ["config", "transform"], "log")),
            "transform",
        ),
        (
            "shape.npz",
            lambda good, p: _rewrite(good, p, meta_fn=lambda m: _set(m, ["config", "first_shape"], [5, 5])),
            "shape",
        ),
        (
            "nan.npz",
            lambda good, p: _rewrite(
                good,
                p,
                arrays_fn=lambda a: {
                    **a,
                    "w_second": np.where(
                        np.arange(a["w_second"].size).reshape(a["w_second"].shape) == 3, np.nan, a["w_second"]
                    ),
                },
            ),
            "NaN",
        ),
        (
            "dropped.npz",
            lambda good, p: _rewrite(good, p, arrays_fn=lambda a: {k: v for k, v in a.items() if k != "w_right"}),
            "keys",
        ),
        (
            "int.npz",
            lambda good, p: _rewrite(good, p, arrays_fn=lambda a: {**a, "w_front": a["w_front"].astype(np.int64)}),
            "dtype",
        ),
    ],
)
def test_load_rejects_bad_files(encoder, tmp_path, name, make, match):
    good = encoder.save(tmp_path / "good.npz")
    path = make(good, tmp_path / name)
    with pytest.raises(SomFileError, match=match) as info:
        StateEncoder.load(path)
    assert name in str(info.value)
    assert isinstance(info.value, ValueError)


def test_failed_save_keeps_old_file_and_leaves_no_partial(encoder, tmp_path, monkeypatch):
    target = tmp_path / "enc.npz"
    random_encoder("linear").save(target)
    before = target.read_bytes()

    def exploding_savez(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(som_mod.np, "savez", exploding_savez)
    with pytest.raises(OSError, match="disk full"):
        encoder.save(target)
    monkeypatch.undo()
    assert target.read_bytes() == before
    assert os.listdir(tmp_path) == ["enc.npz"]

    def failing_replace(src, dst):
        raise OSError("replace failed (simulated)")

    monkeypatch.setattr(som_mod.os, "replace", failing_replace)
    with pytest.raises(OSError, match="replace failed"):
        encoder.save(target)
    monkeypatch.undo()
    assert target.read_bytes() == before
    assert os.listdir(tmp_path) == ["enc.npz"]
    StateEncoder.load(target)


def test_failed_first_save_leaves_nothing(encoder, tmp_path, monkeypatch):
    def exploding_savez(fh, **arrays):
        raise KeyboardInterrupt

    monkeypatch.setattr(som_mod.np, "savez", exploding_savez)
    with pytest.raises(KeyboardInterrupt):
        encoder.save(tmp_path / "enc.npz")
    assert os.listdir(tmp_path) == []


def test_save_into_missing_directory_fails_cleanly(encoder, tmp_path):
    with pytest.raises(OSError):
        encoder.save(tmp_path / "nope" / "enc.npz")
    assert os.listdir(tmp_path) == []


def test_core_has_no_ros_import():
    import sys

    assert "rclpy" not in Path(som_mod.__file__).read_text()
    assert "rclpy" not in sys.modules or "rclpy" not in vars(som_mod)
