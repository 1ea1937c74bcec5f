"""The Gymnasium interface: env_checker, spaces, determinism from reset(seed=…), local-problem ends."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from rlga_ros.gym_env import ENV_ID, RlgaWallFollowingEnv  # noqa: E402


@pytest.mark.parametrize("obs", ["state", "sonar"])
def test_check_env_passes(obs):
    env = gym.make(ENV_ID, obs=obs)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space == gym.spaces.Discrete(5)
    if obs == "state":
        assert env.observation_space == gym.spaces.Discrete(220)
    else:
        assert env.observation_space.shape == (16,) and env.observation_space.dtype == np.float32


def _rollout(env, seed, n=400):
    rng = np.random.default_rng(123)
    o, info = env.reset(seed=seed)
    out = [np.asarray(o).copy()]
    ends = 0
    for _ in range(n):
        o, r, term, trunc, info = env.step(int(rng.integers(5)))
        out.append(np.asarray(o).copy())
        out.append(np.array([r, term, trunc], dtype=float))
        if term or trunc:
            ends += 1
            o, info = env.reset()
            out.append(np.asarray(o).copy())
    return out, ends


@pytest.mark.parametrize("obs", ["state", "sonar"])
def test_reset_seed_is_deterministic(obs):
    env = RlgaWallFollowingEnv(obs=obs)
    a, ends = _rollout(env, 7)
    b, _ = _rollout(RlgaWallFollowingEnv(obs=obs), 7)
    assert ends > 0  # random actions hit local problems
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    c, _ = _rollout(env, 8)
    assert len(a) != len(c) or not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_local_problem_terminates_and_cap_truncates():
    env = RlgaWallFollowingEnv(max_steps=5, start="first")
    env.reset(seed=0)
    run = 0
    for _ in range(5):
        _, r, term, trunc, info = env.step(0)
        run = run + 1 if r < 0 else 0
        assert term == (run >= 3) == info["local_problem"]
        if term:
            break
    else:
        assert trunc
    # spinning left at the first start pose loses the right wall: a local problem within 200 steps
    env = RlgaWallFollowingEnv(max_steps=10_000, start="first")
    env.reset(seed=0)
    for k in range(200):
        _, r, term, trunc, info = env.step(0)
        if term:
            break
    assert term and not trunc and info["local_problem"] and r < 0
