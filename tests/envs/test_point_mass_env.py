"""The N-dim point mass env (Goal GAN, Sec. 5.3): API conformance, geometry, reward, registration."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_goalgan.envs  # noqa: F401 - registers the ids
from sb3_goalgan.envs import POINT_MASS_MAX_STEPS, PointMassEnv


@pytest.mark.parametrize("n_dims", [2, 3, 6])
def test_env_checkers(n_dims: int) -> None:
    gym_check_env(PointMassEnv(n_dims=n_dims), skip_render_check=True)
    sb3_check_env(PointMassEnv(n_dims=n_dims), warn=True)


@pytest.mark.parametrize("n_dims", [2, 3, 4, 5, 6])
def test_registered_ids(n_dims: int) -> None:
    env = gym.make(f"sb3_goalgan/PointMass{n_dims}D-v0")
    assert env.unwrapped.n_dims == n_dims
    assert env.spec.max_episode_steps == POINT_MASS_MAX_STEPS
    env_nd = gym.make("sb3_goalgan/PointMassND-v0", n_dims=n_dims)
    assert env_nd.observation_space["desired_goal"].shape == (n_dims,)


def test_module_prefixed_id() -> None:
    # Gymnasium imports the module before looking the id up: works without importing sb3_goalgan.envs first.
    env = gym.make("sb3_goalgan.envs:sb3_goalgan/PointMass2D-v0")
    assert isinstance(env.unwrapped, PointMassEnv)


@pytest.mark.parametrize("n_dims", [2, 4])
def test_geometry_and_threshold(n_dims: int) -> None:
    env = PointMassEnv(n_dims=n_dims)
    assert env.distance_threshold == pytest.approx(0.3 * np.sqrt(n_dims) / np.sqrt(2))
    np.testing.assert_allclose(env.goal_low, -5.0)
    np.testing.assert_allclose(env.goal_high, 5.0)
    expected_high = np.array([1.0, 5.0] + [0.3] * (n_dims - 2), dtype=np.float32)
    np.testing.assert_allclose(env.feasible_high, expected_high)
    np.testing.assert_allclose(env.feasible_low, -expected_high)


def test_start_at_origin_and_confined_to_slab() -> None:
    env = PointMassEnv(n_dims=3)
    obs, _ = env.reset(seed=0, options={"goal": np.array([4.0, 4.0, 4.0])})
    np.testing.assert_array_equal(obs["observation"], 0.0)
    for _ in range(60):  # 60 * 0.2 = 12 > any extent: the point must end in the slab's corner
        obs, *_ = env.step(np.ones(3, dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [1.0, 5.0, 0.3], atol=1e-6)
    assert env.is_feasible(obs["achieved_goal"])


def test_action_is_bounded_displacement() -> None:
    env = PointMassEnv(n_dims=2)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([10.0, -0.5], dtype=np.float32))  # out-of-range actions are clipped to [-1, 1]
    np.testing.assert_allclose(obs["observation"], [0.2, -0.1], atol=1e-6)


def test_sparse_reward_success_and_termination() -> None:
    env = PointMassEnv(n_dims=2)
    goal = np.array([0.0, 0.5], dtype=np.float32)
    env.reset(seed=0, options={"goal": goal})
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
    assert reward == -1.0 and not terminated and not truncated and info["is_success"] == 0.0
    obs, reward, terminated, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))  # now at 0.2 < 0.3 away
    assert reward == 0.0 and terminated and info["is_success"] == 1.0
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)

    continuing = PointMassEnv(n_dims=2, continuing_task=True)
    continuing.reset(seed=0, options={"goal": goal})
    _, reward, terminated, _, _ = continuing.step(np.array([0.0, 1.0], dtype=np.float32))
    assert reward == 0.0 and not terminated


def test_compute_reward_is_vectorised() -> None:
    env = PointMassEnv(n_dims=3)
    achieved = np.zeros((7, 3))
    desired = np.zeros((7, 3))
    desired[::2, 0] = 1.0
    rewards = env.compute_reward(achieved, desired, [{}] * 7)
    assert rewards.shape == (7,)
    np.testing.assert_array_equal(rewards, [-1, 0, -1, 0, -1, 0, -1])


def test_reset_options_and_seeding() -> None:
    env = PointMassEnv(n_dims=2)
    obs, _ = env.reset(options={"goal": [1.5, -2.0], "start": [3.0, 1.0]})
    np.testing.assert_allclose(obs["desired_goal"], [1.5, -2.0])
    np.testing.assert_allclose(obs["observation"], [1.0, 1.0])  # start clipped into the slab
    g1 = env.reset(seed=3)[0]["desired_goal"]
    g2 = env.reset(seed=3)[0]["desired_goal"]
    np.testing.assert_array_equal(g1, g2)
    feasible_env = PointMassEnv(n_dims=4, goal_sampling="feasible")
    goals = np.array([feasible_env.reset(seed=s)[0]["desired_goal"] for s in range(20)])
    assert feasible_env.is_feasible(goals).all()
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"goal": [1.0, 2.0, 3.0]})


def test_time_limit() -> None:
    env = gym.make("sb3_goalgan/PointMass2D-v0")
    env.reset(seed=0, options={"goal": np.array([4.0, 4.0])})  # infeasible: never reached
    for t in range(POINT_MASS_MAX_STEPS):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        assert not terminated
        assert truncated == (t == POINT_MASS_MAX_STEPS - 1)
