"""Coverage evaluation (Goal GAN's metric) and the SB3 callback that logs it."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

from sb3_goalgan.common.results import columns, read_rows
from sb3_goalgan.goals import CoverageEvalCallback, evaluate_coverage, make_adapter


def straight_line(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Point mass: full-speed step towards the goal (max_step = 0.2)."""
    return np.clip((obs["desired_goal"] - obs["achieved_goal"]) / 0.2, -1.0, 1.0)


def pd_controller(obs: dict[str, np.ndarray]) -> np.ndarray:
    """PointMaze ball (observation = x, y, vx, vy): damped push towards the goal."""
    o = obs["observation"]
    return np.clip(10.0 * (obs["desired_goal"] - o[:, :2]) - o[:, 2:], -1.0, 1.0)


class RandomPolicy:
    def __init__(self, dim: int, seed: int = 0) -> None:
        self.dim = dim
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=(len(obs["observation"]), self.dim))


@pytest.mark.parametrize("n_dims", [2, 4])
def test_point_mass_coverage(n_dims: int) -> None:
    env = gym.make(f"sb3_goalgan/PointMass{n_dims}D-v0")
    result = evaluate_coverage(straight_line, env)
    assert result.coverage == 1.0
    assert result.per_goal.shape == (len(result.goals),) and len(result.goals) == 105
    assert 0 < result.env_steps < len(result.goals) * 100
    random = evaluate_coverage(RandomPolicy(n_dims), env)
    assert random.coverage < 0.5


def test_point_mass_fast_path_matches_sequential() -> None:
    env = gym.make("sb3_goalgan/PointMass3D-v0")

    def slow_line(obs: dict[str, np.ndarray]) -> np.ndarray:  # deterministic but imperfect: reaches 2 in 100 steps
        return 0.1 * straight_line(obs)

    fast = evaluate_coverage(slow_line, env, n_rollouts=2)
    slow = evaluate_coverage(slow_line, env, n_rollouts=2, batched=False)
    assert 0.0 < fast.coverage < 1.0
    np.testing.assert_array_equal(fast.per_goal, slow.per_goal)
    assert fast.env_steps == slow.env_steps


def test_infeasible_goals_are_not_covered() -> None:
    env = gym.make("sb3_goalgan/PointMass2D-v0")
    result = evaluate_coverage(straight_line, env, goals=np.array([[0.0, 4.0], [3.0, 0.0], [-4.0, 4.0]]))
    np.testing.assert_array_equal(result.per_goal, [1.0, 0.0, 0.0])


def test_point_maze_open_coverage() -> None:
    env = gym.make("PointMaze_Open-v3")
    adapter = make_adapter(env, start_cell="first_free")
    goals = adapter.feasible_goals()[::8]  # 30 goals spread over the 15 cells: keeps the test fast
    result = evaluate_coverage(pd_controller, env, adapter=adapter, goals=goals, max_steps=150, n_envs=1)
    assert result.coverage == 1.0
    random = evaluate_coverage(RandomPolicy(2), env, adapter=adapter, goals=goals, max_steps=100, n_envs=1)
    assert random.coverage < 0.5


def test_lockstep_envs_match_single_env() -> None:
    env = gym.make("PointMaze_UMaze-v3")
    adapter = make_adapter(env, start_cell="first_free")
    goals = adapter.feasible_goals()[::10]
    single = evaluate_coverage(pd_controller, env, adapter, goals, max_steps=60, n_envs=1)
    assert 0.0 < single.coverage < 1.0  # the straight-line controller can't turn the U's corner
    envs = [gym.make("PointMaze_UMaze-v3") for _ in range(4)]
    given = evaluate_coverage(pd_controller, envs, adapter, goals, max_steps=60)
    auto = evaluate_coverage(pd_controller, env, adapter, goals, max_steps=60, n_envs=3)  # copies of env.spec
    for other in (given, auto):
        np.testing.assert_array_equal(single.per_goal, other.per_goal)
        assert single.env_steps == other.env_steps


class _Shift(gym.ObservationWrapper):
    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {**observation, "observation": observation["observation"] + 0.0}


def test_env_with_observation_wrapper_is_not_copied() -> None:
    env = _Shift(gym.make("PointMaze_UMaze-v3"))
    adapter = make_adapter(env, start_cell="first_free")
    goals = adapter.feasible_goals()[:2]
    result = evaluate_coverage(pd_controller, env, adapter, goals, max_steps=20)  # falls back to one env
    assert result.per_goal.shape == (2,)
    with pytest.raises(ValueError, match="can't copy"):
        evaluate_coverage(pd_controller, env, adapter, goals, max_steps=20, n_envs=4)


def test_sb3_model_and_callback(tmp_path) -> None:
    env = gym.make("sb3_goalgan/PointMass2D-v0")
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=3, device="cpu")
    result = evaluate_coverage(model, gym.make("sb3_goalgan/PointMass2D-v0"))
    assert 0.0 <= result.coverage <= 1.0

    log_path = tmp_path / "results" / "coverage.csv"
    callback = CoverageEvalCallback(
        gym.make("sb3_goalgan/PointMass2D-v0"), eval_freq=64, log_path=log_path, method="test"
    )
    model.learn(total_timesteps=128, callback=callback)
    with open(log_path, newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == columns("coverage")
    parsed = read_rows(log_path)
    assert [r["env_steps"] for r in parsed] == [0, 64, 128]
    assert {r["method"] for r in parsed} == {"test"}
    assert {r["env"] for r in parsed} == {"sb3_goalgan/PointMass2D-v0"}
    assert {r["seed"] for r in parsed} == {"3"}
    assert callback.last_result is not None and len(callback.history) == 3

    # A second run appends rows without repeating the header, and records to the model's logger.
    callback2 = CoverageEvalCallback(gym.make("sb3_goalgan/PointMass2D-v0"), eval_freq=1000, log_path=log_path)
    callback2.init_callback(model)
    result2 = callback2.evaluate()
    assert len(read_rows(log_path)) == 4
    assert model.logger.name_to_value["eval/coverage"] == pytest.approx(result2.coverage)


def test_a_model_trained_in_vecnormalize_gets_normalised_observations():
    """SB3's predict does not normalise: coverage (and the curriculum's rollouts) give a model trained in
    VecNormalize the env's observations normalised with its training statistics, as its eval envs would."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_goalgan.goals.coverage import predict_actions

    venv = VecNormalize(make_vec_env("sb3_goalgan/PointMass2D-v0", n_envs=1, seed=0))
    venv.reset()
    for _ in range(20):
        venv.step(np.ones((1, 2), dtype=np.float32))
    seen = []

    class Model:
        def get_vec_normalize_env(self):
            return venv

        def predict(self, obs, deterministic=True):
            seen.append(obs)
            return np.zeros((len(obs["observation"]), 2)), None

    obs = {key: np.full((3, 2), 2.0, dtype=np.float32) for key in ("observation", "achieved_goal", "desired_goal")}
    predict_actions(Model(), obs)
    for key, value in seen[0].items():
        rms = venv.obs_rms[key]
        np.testing.assert_allclose(value, np.clip((obs[key] - rms.mean) / np.sqrt(rms.var + venv.epsilon), -10, 10),
                                   rtol=1e-5)
        assert not np.allclose(value, obs[key])
    seen.clear()  # a model without VecNormalize gets the observations as they are
    plain = type("Plain", (), {"predict": Model.predict})()
    predict_actions(plain, obs)
    assert seen[0] is obs
