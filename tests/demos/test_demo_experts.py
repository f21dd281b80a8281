"""Scripted experts: success rates on the real envs, perturbations, dispatch."""

import gymnasium as gym
import numpy as np
import pytest

from sb3_goalgan.demos import (
    FetchPickAndPlaceExpert,
    FetchPushExpert,
    FetchReachExpert,
    NoisyExpert,
    PointMazeExpert,
    make_expert,
    make_half_success_expert,
    record_demonstrations,
)


@pytest.mark.slow
def test_pick_and_place_expert_succeeds_on_90_percent_of_50_episodes():
    demos = record_demonstrations("FetchPickAndPlace-v4", 50, seed=0)
    assert demos.success.mean() >= 0.9
    # The expert really carries the block: goals in the air are reached too (half of all goals).
    final_height = np.array([demos.episode(i)["achieved_goal"][-1, 2] for i in range(demos.n_episodes)])
    assert (final_height[demos.success] > 0.45).sum() >= 10


@pytest.mark.slow
def test_push_expert_succeeds_on_90_percent_of_50_episodes():
    assert record_demonstrations("FetchPush-v4", 50, seed=0).success.mean() >= 0.9


@pytest.mark.slow
def test_half_success_pick_and_place_expert(make_env):
    env = make_env("FetchPickAndPlace-v4")
    demos = record_demonstrations(env, 40, expert=make_half_success_expert(env, seed=0), seed=0)
    # Measured 0.48 over 200 episodes; 40 episodes give a binomial std of ~0.08.
    assert 0.3 <= demos.success.mean() <= 0.7
    with pytest.raises(ValueError, match="no measured half-success perturbation for FetchReach"):
        make_half_success_expert(make_env("FetchReach-v4"))


def test_reach_expert_succeeds_on_20_episodes():
    assert record_demonstrations("FetchReach-v4", 20, seed=0).success.mean() == 1.0


@pytest.mark.parametrize(("env_id", "n_episodes"), [("PointMaze_UMaze-v3", 10), ("PointMaze_Medium-v3", 4)])
def test_point_maze_expert_reaches_the_goal(env_id, n_episodes):
    demos = record_demonstrations(env_id, n_episodes, seed=0)
    assert demos.success.all()
    final_dist = [
        np.linalg.norm(demos.episode(i)["achieved_goal"][-1] - demos.episode(i)["desired_goal"][-1])
        for i in range(n_episodes)
    ]
    assert max(final_dist) < 0.2  # settles on the goal, well inside the 0.45 success radius


def test_point_maze_plans_around_walls(make_env):
    env = make_env("PointMaze_UMaze-v3")
    expert = PointMazeExpert.from_env(env)
    # U_MAZE: free cells (1,1..3), (2,3), (3,1..3); the wall (2,1..2) separates the two arms.
    assert expert.path((1, 1), (3, 1)) == [(1, 1), (1, 2), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1)]
    start, goal = expert.cell_center((1, 1)), expert.cell_center((3, 1))
    assert not expert.in_sight(start, goal)
    # Straight through the wall is not in sight, so the first waypoint is along the top arm.
    waypoint = expert.waypoint(start, goal)
    assert expert.cell_of(waypoint)[0] == 1
    # Cell conversions agree with the env's own.
    maze = env.unwrapped.maze
    for cell in [(1, 1), (2, 3), (3, 2)]:
        np.testing.assert_allclose(expert.cell_center(cell), maze.cell_rowcol_to_xy(np.array(cell)))
        assert expert.cell_of(expert.cell_center(cell)) == cell


def test_point_maze_reads_the_goal_from_the_observation(make_env):
    """A goal rewritten into the env mid-episode (as goal adapters do) is followed."""
    env = make_env("PointMaze_Open-v3")
    expert = make_expert(env)
    obs, _ = env.reset(seed=3)
    new_goal = -obs["desired_goal"].copy()
    env.unwrapped.goal = new_goal
    for _ in range(250):
        obs["desired_goal"] = new_goal  # the adapter rebuilds the observation
        obs, *_ = env.step(expert(obs))
    assert np.linalg.norm(obs["achieved_goal"] - new_goal) < 0.45


def test_make_expert_dispatch(make_env):
    assert isinstance(make_expert(make_env("FetchPickAndPlace-v4")), FetchPickAndPlaceExpert)
    assert isinstance(make_expert(make_env("FetchPickAndPlaceDense-v4")), FetchPickAndPlaceExpert)
    assert isinstance(make_expert(make_env("FetchPush-v4")), FetchPushExpert)
    assert isinstance(make_expert(make_env("FetchReach-v4")), FetchReachExpert)
    assert isinstance(make_expert(make_env("PointMaze_Medium_Diverse_GR-v3")), PointMazeExpert)
    noisy = make_expert(make_env("FetchReach-v4"), noise_std=0.1)
    assert isinstance(noisy, NoisyExpert) and isinstance(noisy.expert, FetchReachExpert)


def test_make_expert_rejects_unknown_envs(make_env):
    with pytest.raises(ValueError, match="no scripted expert for env 'FetchSlide-v4'.*FetchPickAndPlace"):
        make_expert(make_env("FetchSlide-v4"))
    with pytest.raises(ValueError, match="Box action space"):
        make_expert(make_env("CartPole-v1"))


def test_expert_actions_in_bounds(make_env):
    env = make_env("FetchPickAndPlace-v4")
    expert = make_expert(env)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        action = expert(obs)
        assert action.shape == (4,) and action.dtype == np.float32
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)


class _Constant:
    def __call__(self, obs):
        return np.full(2, 0.5, dtype=np.float32)


def test_noisy_expert_noise_and_epsilon():
    space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    obs = {"observation": np.zeros(1)}
    gaussian = NoisyExpert(_Constant(), space, noise_std=0.2, seed=0)
    actions = np.array([gaussian(obs) for _ in range(2000)])
    assert np.all(actions <= 1.0) and np.all(actions >= -1.0)
    np.testing.assert_allclose(actions.mean(axis=0), 0.5, atol=0.03)
    np.testing.assert_allclose(actions.std(axis=0), 0.2, atol=0.03)

    clipped = NoisyExpert(_Constant(), space, noise_std=5.0, seed=0)
    big = np.array([clipped(obs) for _ in range(200)])
    assert np.all(np.abs(big) <= 1.0) and np.isclose(np.abs(big), 1.0).mean() > 0.5

    eps = NoisyExpert(_Constant(), space, epsilon=0.3, seed=0)
    explored = np.array([eps(obs) for _ in range(2000)])
    random_fraction = (~np.isclose(explored, 0.5).all(axis=1)).mean()
    assert 0.25 < random_fraction < 0.35

    # Same seed, same perturbations.
    a, b = NoisyExpert(_Constant(), space, 0.3, 0.2, seed=7), NoisyExpert(_Constant(), space, 0.3, 0.2, seed=7)
    np.testing.assert_array_equal([a(obs) for _ in range(50)], [b(obs) for _ in range(50)])
    with pytest.raises(ValueError, match="epsilon"):
        NoisyExpert(_Constant(), space, epsilon=1.5)
    with pytest.raises(ValueError, match="noise_std"):
        NoisyExpert(_Constant(), space, noise_std=-0.1)
