"""Goal GAN inputs checked where they enter: goal shapes, goal bounds, NaN goals, wrapped envs, Monitor episodes.

Each test fails early with an error naming the bad argument, or checks that the bad input is handled and logged.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

import sb3_goalgan.envs  # noqa: F401 - registers the point-mass ids
from sb3_goalgan.goalgan import GoalBuffer, GoalCurriculumWrapper, GoalGAN, GoalGANCallback

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"


# -- item 1: goal shapes ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("entry", ["GoalGAN.train", "GoalGAN.pretrain", "GoalGAN.discriminate", "GoalBuffer.add"])
def test_goals_of_the_wrong_shape_are_refused_not_reshaped(entry: str) -> None:
    goals = np.zeros((6, 3), dtype=np.float32)  # reshape(-1, 2) used to make these 9 two-dimensional goals
    gan = GoalGAN(np.full(2, -1.0), np.ones(2), seed=0)
    calls = {
        "GoalGAN.train": lambda: gan.train(goals, np.ones(6), 1),
        "GoalGAN.pretrain": lambda: gan.pretrain(goals, 1),
        "GoalGAN.discriminate": lambda: gan.discriminate(goals),
        "GoalBuffer.add": lambda: GoalBuffer(goal_dim=2).add(goals),
    }
    with pytest.raises(ValueError, match=rf"{entry}: goals must have shape \(n, 2\), got \(6, 3\)"):
        calls[entry]()


def test_goal_buffer_refuses_nonfinite_goals() -> None:
    with pytest.raises(ValueError, match="GoalBuffer.add: goals must be finite"):
        GoalBuffer(goal_dim=2).add(np.array([[0.0, np.nan]]))


# -- item 2: goal bounds ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "low, high, match",
    [
        ([-1.0, -1.0], [1.0, np.inf], r"GoalGAN: goal_high must be finite"),
        ([-np.inf, -1.0], [1.0, 1.0], r"GoalGAN: goal_low must be finite"),
        ([np.nan, -1.0], [1.0, 1.0], r"GoalGAN: goal_low must be finite"),
    ],
)
def test_gan_bounds_must_be_finite(low: list[float], high: list[float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GoalGAN(np.array(low), np.array(high))


def test_curriculum_wrapper_refuses_an_infinite_goal_box() -> None:
    env = gym.make(PM2, goal_range=np.inf, disable_env_checker=True)
    with pytest.raises(ValueError, match="PointMassAdapter.*goal_low must be finite"):
        GoalCurriculumWrapper(env)


# -- item 3: NaN goals from a diverged GAN ----------------------------------------------------------------------
def test_wrapper_set_goals_refuses_nonfinite_goals() -> None:
    env = GoalCurriculumWrapper(gym.make(PM2))
    with pytest.raises(ValueError, match=r"GoalCurriculumWrapper.set_goals: goals must be finite, got 1 of 2 goals"):
        env.set_goals(np.array([[0.5, 0.5], [np.nan, 0.0]], dtype=np.float32))


def test_callback_replaces_and_logs_nonfinite_goals_of_a_diverged_gan() -> None:
    venv = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = PPO("MultiInputPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, policy_kwargs=dict(net_arch=[16]),
                seed=0, device="cpu")
    # r_min = 0, r_max = 1: every labelled goal is GOID, so the GAN trains (on NaN weights) every iteration.
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=2, init_gan_iterations=2, init_episodes=1),
                         labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=12, steps_per_iteration=10_000,
                         seed=0, goid_range=(0.0, 1.0), preset="paper")
    model.learn(64, callback=cb)
    assert cb.gan is not None
    with th.no_grad():
        for param in cb.gan.generator.parameters():
            param.fill_(float("nan"))
    with pytest.warns(RuntimeWarning, match="not finite") as record:
        cb.outer_iteration()
    messages = " ".join(str(w.message) for w in record)
    assert "goals of iteration" in messages and "losses are not finite" in messages
    values = model.logger.name_to_value
    assert values["curriculum/nonfinite_goals"] > 0 and values["curriculum/gan_nonfinite_loss"] == 1
    assert cb.n_nonfinite_goals == values["curriculum/nonfinite_goals"]
    for goals in venv.get_attr("goals"):  # what the envs got: finite, inside the goal box
        assert goals.shape == (12, 2) and np.isfinite(goals).all() and np.abs(goals).max() <= 5.0
    np.testing.assert_array_equal(venv.get_attr("goals")[0], cb.goals)  # goal ids still index the pushed set


# -- item 5: every env of the VecEnv must be wrapped -----------------------------------------------------------
def test_callback_names_the_env_indices_without_the_wrapper() -> None:
    venv = DummyVecEnv([lambda: GoalCurriculumWrapper(gym.make(PM2)), lambda: gym.make(PM2)])
    model = PPO("MultiInputPolicy", venv, n_steps=32, batch_size=64, device="cpu")
    cb = GoalGANCallback(method=dict(name="goalgan", init_gan_iterations=1, init_episodes=1),
                         labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=4, preset="paper")
    with pytest.raises(ValueError, match=r"GoalCurriculumWrapper.*training env indices \[1\] of 2"):
        model.learn(32, callback=cb)


# -- item 6: Monitor (inside the wrapper) sees the episodes the wrapper ends -------------------------------------
class _StepBudget(VecEnvWrapper):
    """Fails instead of hanging when an evaluation never sees the episode ends it counts."""

    def __init__(self, venv, max_steps: int) -> None:
        super().__init__(venv)
        self.steps_left = max_steps

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        self.steps_left -= 1
        if self.steps_left < 0:
            raise RuntimeError("evaluation did not end: the Monitor never reported the wrapper's episode ends")
        return self.venv.step_wait()


class _StraightLine:
    """Point mass: full-speed step towards the goal (max_step = 0.2); an SB3-like ``predict``."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.clip((obs["desired_goal"] - obs["achieved_goal"]) / 0.2, -1.0, 1.0), state


def _continuing_curriculum_env(n_envs: int, goals: np.ndarray):
    # continuing_task=True: the point mass itself never terminates, only the wrapper does (on success), and
    # make_vec_env puts SB3's Monitor inside the wrapper: the set-up that crashed EvalCallback.
    venv = make_vec_env(PM2, n_envs=n_envs, seed=0, env_kwargs={"continuing_task": True},
                        wrapper_class=GoalCurriculumWrapper, wrapper_kwargs={"terminate_on_success": True})
    venv.env_method("set_goals", goals)
    return venv


def test_evaluate_policy_counts_the_episodes_the_wrapper_ends() -> None:
    goal = np.array([[0.0, 2.0]], dtype=np.float32)
    single = GoalCurriculumWrapper(gym.make(PM2, continuing_task=True))
    single.set_goals(goal)
    obs, _ = single.reset(seed=0)
    wrapper_length, done = 0, False
    while not done:
        obs, _, terminated, truncated, _ = single.step(_StraightLine().predict(obs)[0])
        wrapper_length += 1
        done = terminated or truncated
    assert terminated and not truncated and wrapper_length < 100  # ended by the wrapper, not the time limit

    venv = _continuing_curriculum_env(2, goal)
    assert venv.env_is_wrapped(Monitor) == [True, True]
    rewards, lengths = evaluate_policy(_StraightLine(), _StepBudget(venv, 500), n_eval_episodes=6,
                                       return_episode_rewards=True)
    assert len(lengths) == len(rewards) == 6
    assert lengths == [wrapper_length] * 6
    assert rewards == [-(wrapper_length - 1.0)] * 6  # the env's sparse reward: -1 per step until the goal
    monitor_lengths = venv.env_method("get_episode_lengths")
    assert all(ls and set(ls) == {wrapper_length} for ls in monitor_lengths)


def test_eval_callback_writes_its_npz_with_wrapper_ended_episodes(tmp_path) -> None:
    # One goal the wrapper ends at once (within epsilon of the start), one infeasible goal the time limit ends.
    goals = np.array([[0.0, 0.2], [4.0, 0.0]], dtype=np.float32)
    train_env = _StepBudget(_continuing_curriculum_env(1, goals[:1]), 10_000)  # same type as eval_env: no warning
    eval_env = _StepBudget(_continuing_curriculum_env(1, goals), 3000)
    model = PPO("MultiInputPolicy", train_env, n_steps=32, batch_size=32, n_epochs=1,
                policy_kwargs=dict(net_arch=[16]), seed=0, device="cpu")
    eval_cb = EvalCallback(eval_env, n_eval_episodes=5, eval_freq=32, log_path=str(tmp_path), warn=False)
    model.learn(96, callback=eval_cb)
    data = np.load(tmp_path / "evaluations.npz")
    assert data["ep_lengths"].shape == (3, 5) and data["successes"].shape == (3, 5)
    lengths, successes = data["ep_lengths"].ravel(), data["successes"].ravel()
    assert set(lengths) <= {1, 100}
    np.testing.assert_array_equal(successes, lengths == 1)  # success = the episodes the wrapper ended
    # The learner's rollout/ep_len_mean sees them too: 96 one-step episodes of the training env's single goal.
    assert len(model.ep_info_buffer) == 96 and all(info["l"] == 1 for info in model.ep_info_buffer)
