"""Non-finite observations, rewards and goals are refused where they enter, naming the key, the env index and the
step: the curriculum wrapper, the goal adapters' goal setters and the demonstrations (the replay buffer's ``add``
is tested with goalGAIL, tests/goalgail/test_goalgail_inputs.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.common.finite import NonFiniteError
from sb3_goalgan.demos import DemonstrationError, Demonstrations
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper
from sb3_goalgan.goals import make_adapter

PM2 = "sb3_goalgan/PointMass2D-v0"


class Poison(gym.Wrapper):
    """Makes one value non-finite at step ``at`` of every episode: ``what`` is ``"reward"`` or an observation key."""

    def __init__(self, env: gym.Env, what: str, at: int) -> None:
        super().__init__(env)
        self.what, self.at, self.t = what, at, 0

    def reset(self, **kwargs):
        self.t = 0
        obs, info = self.env.reset(**kwargs)
        if self.at == 0:
            obs = dict(obs, **{self.what: np.full_like(obs[self.what], np.nan)})
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        if self.t == self.at:
            if self.what == "reward":
                reward = float("inf")
            else:
                obs = dict(obs, **{self.what: np.full_like(obs[self.what], np.nan)})
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("what, at, expected", [
    ("reward", 3, r"reward is not finite \(inf\) at step 3 of episode 0 \(env index 1\)"),
    ("achieved_goal", 2, r"observation\['achieved_goal'\] is not finite \(\[nan nan\]\) at step 2 of episode 0"),
    ("observation", 0, r"observation\['observation'\] is not finite .* at the reset of episode 0 \(env index 1\)"),
])
def test_curriculum_wrapper_refuses_non_finite_steps(what: str, at: int, expected: str) -> None:
    # Only env 1 is poisoned; the goal is far from the start, so no episode ends before the poisoned step.
    venv = DummyVecEnv([lambda: GoalCurriculumWrapper(Monitor(gym.make(PM2))),
                        lambda: GoalCurriculumWrapper(Poison(Monitor(gym.make(PM2)), what, at))])
    for i in range(2):
        venv.env_method("set_env_index", i, indices=[i])
    venv.env_method("set_goals", np.array([[0.5, 4.5]], np.float32))
    with pytest.raises(NonFiniteError, match=r"GoalCurriculumWrapper \(sb3_goalgan/PointMass2D-v0\): " + expected):
        venv.reset()
        for _ in range(5):
            venv.step(np.zeros((2, 2), np.float32))


def test_adapter_goal_setters_refuse_non_finite_goals() -> None:
    env = gym.make(PM2)
    adapter = make_adapter(env)
    with pytest.raises(ValueError, match="goal must be finite"):
        adapter.reset_to_goal(env, np.array([0.0, np.nan]))
    wrapper = GoalCurriculumWrapper(env)
    with pytest.raises(ValueError, match="set_goals"):
        wrapper.set_goals(np.array([[0.0, 0.0], [np.inf, 1.0]]))


def test_demonstrations_name_the_episode_and_step_of_a_non_finite_value() -> None:
    lengths = np.array([2, 3])
    obs = np.zeros((7, 2), np.float32)
    obs[5, 1] = np.nan  # episode 1 (rows 3..6), step 2
    with pytest.raises(DemonstrationError, match=r"achieved_goal contains NaN or inf .* episode 1, step 2"):
        Demonstrations(observation=np.zeros((7, 2), np.float32), achieved_goal=obs,
                       desired_goal=np.zeros((7, 2), np.float32), episode_lengths=lengths,
                       actions=np.zeros((5, 2), np.float32))
    actions = np.zeros((5, 2), np.float32)
    actions[1, 0] = np.inf  # episode 0, step 1
    with pytest.raises(DemonstrationError, match=r"actions contains NaN or inf .* episode 0, step 1"):
        Demonstrations(observation=np.zeros((7, 2), np.float32), achieved_goal=np.zeros((7, 2), np.float32),
                       desired_goal=np.zeros((7, 2), np.float32), episode_lengths=lengths, actions=actions)


def test_a_curriculum_run_names_the_env_index_of_a_non_finite_reward() -> None:
    """Through ``learn``: the callback tells every copy its index, so the error says which env went wrong."""
    from stable_baselines3 import PPO

    from sb3_goalgan.goalgan.callback import GoalGANCallback

    venv = DummyVecEnv([lambda: GoalCurriculumWrapper(Monitor(gym.make(PM2))),
                        lambda: GoalCurriculumWrapper(Poison(Monitor(gym.make(PM2)), "reward", 3))])
    model = PPO("MultiInputPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0)
    callback = GoalGANCallback(method="uniform", n_goals=4, steps_per_iteration=32, seed=0)
    with pytest.raises(NonFiniteError, match=r"reward is not finite \(inf\) at step 3 of episode \d+ \(env index 1\)"):
        model.learn(64, callback=callback)
