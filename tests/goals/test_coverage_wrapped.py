"""Coverage on envs wrapped the way SB3 wraps them (Monitor, the curriculum wrapper)."""

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from stable_baselines3.common.monitor import Monitor

from sb3_goalgan.experiments.curriculum import make_curriculum_env
from sb3_goalgan.goals import make_adapter
from sb3_goalgan.goals.coverage import evaluate_coverage

gym.register_envs(gymnasium_robotics)


def test_lockstep_coverage_on_monitor_wrapped_maze():
    # Gymnasium records Monitor in the spec but cannot re-create it: the lockstep copies must be made without it.
    env = Monitor(gym.make("PointMaze_Open-v3", continuing_task=False, max_episode_steps=20))
    adapter = make_adapter(env)
    goals = adapter.feasible_goals()[:20]
    result = evaluate_coverage(lambda obs: np.zeros((len(obs["observation"]), 2), np.float32), env,
                               adapter=adapter, goals=goals)
    assert result.per_goal.shape == (20,)
    assert 0.0 <= result.coverage <= 1.0


def test_coverage_on_inner_env_of_a_curriculum_copy():
    vec = make_curriculum_env("PointMaze_UMaze-v3", n_envs=1, seed=0, adapter_kwargs={"start_cell": "first_free"})
    inner = vec.envs[0].env
    adapter = make_adapter(inner, start_cell="first_free")
    goals = adapter.feasible_goals()
    assert len(goals) == 112
    result = evaluate_coverage(lambda obs: np.zeros((len(obs["observation"]), 2), np.float32), inner,
                               adapter=adapter, goals=goals[:32], max_steps=5)
    # Standing still from the first free cell reaches only goals within 0.45 of the (noisy) start.
    assert result.coverage < 0.3


def test_evaluating_a_training_env_leaves_it_untouched():
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper

    env = make_vec_env("PointMaze_UMaze-v3", n_envs=8, seed=0, wrapper_class=GoalCurriculumWrapper,
                       wrapper_kwargs=dict(adapter_kwargs={"start_cell": "first_free"}))
    model = PPO("MultiInputPolicy", env, n_steps=16, batch_size=64, n_epochs=1, policy_kwargs=dict(net_arch=[8]),
                seed=0, device="cpu").learn(128)
    inner = env.envs[0].env  # the README's example: the Monitor-wrapped env under the curriculum wrapper
    before = (inner.unwrapped.point_env.data.qpos.copy(), len(inner.rewards), inner.needs_reset)
    goals = make_adapter(inner).feasible_goals()[:20]
    result = evaluate_coverage(model, inner, goals=goals, max_steps=60)  # long enough for some episodes to end
    assert result.env_steps > 0
    after = (inner.unwrapped.point_env.data.qpos.copy(), len(inner.rewards), inner.needs_reset)
    np.testing.assert_array_equal(before[0], after[0])
    assert before[1:] == after[1:]
    model.learn(128, reset_num_timesteps=False)  # raised "Tried to step environment that needs reset"


def test_a_training_env_that_cannot_be_copied_is_refused():
    class Flatten(gym.ObservationWrapper):
        def observation(self, observation):
            return observation

    env = Flatten(Monitor(gym.make("PointMaze_Open-v3", max_episode_steps=20)))
    adapter = make_adapter(env)
    import pytest

    with pytest.raises(ValueError, match="wrapped in SB3's Monitor, like a training env, and can't be copied"):
        evaluate_coverage(lambda obs: np.zeros((len(obs["observation"]), 2), np.float32), env, adapter=adapter,
                          goals=adapter.feasible_goals()[:2])


def test_a_wrapper_that_declares_itself_transparent_is_evaluated_on_copies():
    from sb3_goalgan.zoo.wrappers import SuccessInfoWrapper

    env = Monitor(SuccessInfoWrapper(gym.make("PointMaze_Open-v3", max_episode_steps=20)))  # as in a zoo run
    adapter = make_adapter(env)
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))  # mid-episode, as a training env is
    steps_before = len(env.rewards)
    result = evaluate_coverage(lambda obs: np.zeros((len(obs["observation"]), 2), np.float32), env, adapter=adapter,
                               goals=adapter.feasible_goals()[:4])
    assert result.env_steps > 0 and len(env.rewards) == steps_before and not env.needs_reset
