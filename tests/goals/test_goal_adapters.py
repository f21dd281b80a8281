"""Goal adapters: continuous goals really reach the env (observation, reward, success), feasible sets, errors."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_goalgan.goals import FetchAdapter, MazeAdapter, PointMassAdapter, make_adapter
from sb3_goalgan.goals.base import unwrapped_chain

MAZE_IDS = ["PointMaze_Open-v3", "PointMaze_UMaze-v3", "PointMaze_Medium-v3", "AntMaze_UMaze-v5"]
FETCH_IDS = ["FetchReach-v4", "FetchPush-v4", "FetchPickAndPlace-v4"]
POINT_MASS_IDS = ["sb3_goalgan/PointMass2D-v0", "sb3_goalgan/PointMass5D-v0"]
ALL_IDS = MAZE_IDS + FETCH_IDS + POINT_MASS_IDS


def _success_flag(info: dict[str, Any]) -> bool:
    return bool(info.get("is_success", info.get("success")))


def _make(env_id: str) -> tuple[gym.Env, Any]:
    env = gym.make(env_id)
    kwargs = {"start_cell": "first_free", "start_noise": False} if "Maze" in env_id else {}
    return env, make_adapter(env, **kwargs)


def _zero_action(env: gym.Env) -> np.ndarray:
    return np.zeros(env.action_space.shape, dtype=env.action_space.dtype)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_reset_to_goal_sets_exact_goal(env_id: str) -> None:
    env, adapter = _make(env_id)
    goal = adapter.sample_feasible(np.random.default_rng(1), 1)[0]
    obs, info = adapter.reset_to_goal(env, goal, seed=0)
    np.testing.assert_allclose(obs["desired_goal"], goal, rtol=0, atol=1e-6)
    np.testing.assert_allclose(env.unwrapped.goal, goal, rtol=0, atol=1e-6)
    assert env.observation_space.contains(obs)
    # The goal lasts: reward and desired goal after a step still refer to it.
    obs, reward, *_, info = env.step(_zero_action(env))
    np.testing.assert_allclose(obs["desired_goal"], goal, rtol=0, atol=1e-6)
    assert reward == pytest.approx(float(env.unwrapped.compute_reward(obs["achieved_goal"], goal, info)))


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_step_rewards_success_at_the_set_goal(env_id: str) -> None:
    """A goal set where the agent (or object) already is is reached by doing nothing; one far away is not."""
    env, adapter = _make(env_id)
    obs, _ = adapter.reset_to_goal(env, adapter.goal_low, seed=0)
    obs, _ = adapter.reset_to_goal(env, obs["achieved_goal"], seed=0)  # same seed: same start state
    here = obs["achieved_goal"].copy()
    obs, reward, _, _, info = env.step(_zero_action(env))
    assert _success_flag(info), f"{env_id}: zero action at the goal should succeed ({here} vs {obs['achieved_goal']})"
    assert reward == pytest.approx(float(env.unwrapped.compute_reward(obs["achieved_goal"], here, info)))
    assert adapter.success(obs["achieved_goal"], here)

    far = np.where(here - adapter.goal_low > adapter.goal_high - here, adapter.goal_low, adapter.goal_high)
    if np.linalg.norm(far - here) <= adapter.distance_threshold:  # degenerate axis only (can't happen here)
        pytest.skip("goal box too small")
    obs, _ = adapter.reset_to_goal(env, far, seed=0)
    obs, reward, _, _, info = env.step(_zero_action(env))
    assert not _success_flag(info)
    assert reward == pytest.approx(float(env.unwrapped.compute_reward(obs["achieved_goal"], far, info)))
    assert reward != pytest.approx(float(env.unwrapped.compute_reward(here, here, info)))


@pytest.mark.parametrize("env_id", ["PointMaze_UMaze-v3", "FetchReach-v4", "sb3_goalgan/PointMass2D-v0"])
def test_time_limit_counter_is_reset(env_id: str) -> None:
    env, adapter = _make(env_id)
    goal = adapter.sample_feasible(np.random.default_rng(0), 1)[0]
    adapter.reset_to_goal(env, goal, seed=0)
    for _ in range(5):
        env.step(_zero_action(env))
    adapter.reset_to_goal(env, goal)
    time_limit = next(w for w in unwrapped_chain(env) if isinstance(w, gym.wrappers.TimeLimit))
    assert time_limit._elapsed_steps == 0


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_feasible_sets(env_id: str) -> None:
    env, adapter = _make(env_id)
    grid = adapter.feasible_goals()
    assert grid.ndim == 2 and grid.shape[1] == adapter.goal_dim == env.observation_space["desired_goal"].shape[0]
    assert adapter.is_feasible(grid).all()
    assert np.all(grid >= adapter.goal_low - 1e-6) and np.all(grid <= adapter.goal_high + 1e-6)
    assert len(np.unique(grid, axis=0)) == len(grid)
    rng = np.random.default_rng(0)
    sampled = adapter.sample_feasible(rng, 500)
    assert sampled.shape == (500, adapter.goal_dim) and adapter.is_feasible(sampled).all()
    uniform = adapter.sample_uniform(rng, 500)
    assert np.all(uniform >= adapter.goal_low) and np.all(uniform <= adapter.goal_high)


@pytest.mark.parametrize(
    ("env_id", "n_goals"),
    [("PointMaze_UMaze-v3", 112), ("AntMaze_UMaze-v5", 112), ("PointMaze_Open-v3", 240), ("PointMaze_Medium-v3", 416)],
)
def test_maze_grid_has_16_goals_per_free_cell(env_id: str, n_goals: int) -> None:
    env, adapter = _make(env_id)
    grid = adapter.feasible_goals()
    assert len(grid) == n_goals == 16 * len(adapter.free_cells)
    cells = adapter.cells_of(grid)
    _, counts = np.unique(cells, axis=0, return_counts=True)
    np.testing.assert_array_equal(counts, 16)


def test_maze_geometry_umaze() -> None:
    env, adapter = _make("PointMaze_UMaze-v3")
    assert isinstance(adapter, MazeAdapter)
    assert adapter.distance_threshold == 0.45
    np.testing.assert_allclose(adapter.goal_low, [-1.5, -1.5])
    np.testing.assert_allclose(adapter.goal_high, [1.5, 1.5])
    # Walls: the U's inner wall cells (2, 1), (2, 2) and the outer ring are infeasible.
    walls = np.array([[-1.0, 0.0], [0.0, 0.0], [-2.0, 0.0], [0.0, 2.0], [5.0, 5.0]])
    assert not adapter.is_feasible(walls).any()
    assert adapter.is_feasible(np.array([[1.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]])).all()
    assert adapter.start_cell == (1, 1)


def test_maze_start_options() -> None:
    env = gym.make("PointMaze_UMaze-v3")
    exact = MazeAdapter(env, start_cell=(3, 1), start_noise=False)
    obs, info = exact.reset_to_goal(env, np.array([1.0, 1.0]), seed=0)
    np.testing.assert_allclose(obs["achieved_goal"], [-1.0, -1.0])
    assert info["success"] is False
    noisy = MazeAdapter(env, start_cell=(3, 1))
    starts = np.array([noisy.reset_to_goal(env, np.array([1.0, 1.0]), seed=s)[0]["achieved_goal"] for s in range(10)])
    assert np.all(np.abs(starts - [-1.0, -1.0]) <= 0.25 + 1e-9) and starts.std(axis=0).min() > 0
    continuous = MazeAdapter(env, start_pos=np.array([0.8, -1.2]))
    obs, _ = continuous.reset_to_goal(env, np.array([1.0, 1.0]), seed=0)
    np.testing.assert_allclose(obs["achieved_goal"], [0.8, -1.2])
    np.testing.assert_allclose(obs["observation"][2:], 0.0)  # at rest
    with pytest.raises(ValueError, match="wall"):
        MazeAdapter(env, start_cell=(2, 1))
    with pytest.raises(ValueError, match="free cell"):
        MazeAdapter(env, start_pos=np.array([0.0, 0.0]))


def test_maze_random_start_avoids_goal_cell() -> None:
    env = gym.make("PointMaze_UMaze-v3")
    adapter = MazeAdapter(env)
    goal = np.array([1.0, 1.0])
    for seed in range(10):
        obs, _ = adapter.reset_to_goal(env, goal, seed=seed)
        assert not np.array_equal(adapter.cells_of(obs["achieved_goal"])[0], adapter.cells_of(goal)[0])


def test_maze_infeasible_goal_is_accepted() -> None:
    # Goal GAN proposes goals inside walls too; they must be settable (and are simply never reached).
    env, adapter = _make("PointMaze_UMaze-v3")
    obs, _ = adapter.reset_to_goal(env, np.array([-0.5, 0.0]), seed=0)
    np.testing.assert_allclose(obs["desired_goal"], [-0.5, 0.0])


def test_maze_reset_target_is_refused() -> None:
    env = gym.make("PointMaze_UMaze-v3", continuing_task=True, reset_target=True)
    with pytest.raises(ValueError, match="reset_target"):
        make_adapter(env)


def test_fetch_bounds() -> None:
    reach = make_adapter(gym.make("FetchReach-v4"))
    assert isinstance(reach, FetchAdapter)
    np.testing.assert_allclose(reach.goal_high - reach.goal_low, 0.3, atol=1e-6)
    assert len(reach.feasible_goals()) == 125
    push = make_adapter(gym.make("FetchPush-v4"))
    assert push.goal_low[2] == push.goal_high[2]  # on the table
    assert len(push.feasible_goals()) == 100
    assert not push.is_feasible(push.goal_low[None] + [0.0, 0.0, 0.1]).any()
    pnp = make_adapter(gym.make("FetchPickAndPlace-v4"))
    assert pnp.goal_high[2] - pnp.goal_low[2] == pytest.approx(0.45, abs=1e-6)
    assert pnp.distance_threshold == 0.05


def test_point_mass_adapter() -> None:
    env, adapter = _make("sb3_goalgan/PointMass2D-v0")
    assert isinstance(adapter, PointMassAdapter)
    assert adapter.distance_threshold == pytest.approx(0.3)
    grid = adapter.feasible_goals()
    assert grid.shape == (5 * 21, 2)
    assert not adapter.is_feasible(np.array([[2.0, 0.0], [0.0, 5.5]])).any()
    env6, adapter6 = _make("sb3_goalgan/PointMass6D-v0")
    grid6 = adapter6.feasible_goals()
    assert grid6.shape == (105, 6) and np.array_equal(grid6, adapter6.feasible_goals())  # deterministic
    assert np.abs(grid6[:, 2:]).max() <= 0.3


def test_goal_shape_is_checked() -> None:
    env, adapter = _make("PointMaze_UMaze-v3")
    with pytest.raises(ValueError, match="2 entries"):
        adapter.reset_to_goal(env, np.zeros(3))


class _ObsOffset(gym.ObservationWrapper):
    """Shifts desired_goal by +1: adapters must re-apply observation wrappers to the rebuilt observation."""

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {**observation, "desired_goal": observation["desired_goal"] + 1.0}


def test_observation_wrappers_are_reapplied() -> None:
    env = _ObsOffset(gym.make("PointMaze_UMaze-v3"))
    adapter = make_adapter(env, start_cell="first_free")
    obs, _ = adapter.reset_to_goal(env, np.array([1.0, -1.0]), seed=0)
    np.testing.assert_allclose(obs["desired_goal"], [2.0, 0.0])


class _UnknownGoalEnv(gym.Env):
    def __init__(self) -> None:
        box = spaces.Box(-1.0, 1.0, shape=(2,))
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = box


def test_make_adapter_errors() -> None:
    with pytest.raises(ValueError, match="CartPole-v1.*Dict observation"):
        make_adapter(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="_UnknownGoalEnv"):
        make_adapter(_UnknownGoalEnv())
