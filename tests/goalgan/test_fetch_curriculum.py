"""The curriculum on Fetch PickAndPlace: the env's own goals (``env_goals``) and a Goal GAN seeded with the
demonstrations' final achieved goals (``seed_goals="demos"``), on the real env with TQC + HER and goalGAIL on TQC."""

from __future__ import annotations

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
import torch as th
from sb3_contrib import TQC
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

from sb3_goalgan.demos import record_demonstrations
from sb3_goalgan.goalgail import GoalGAILTQC
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback
from sb3_goalgan.goalgan.callback import read_curriculum_file
from sb3_goalgan.goalgan.gan import GoalGAN

th.set_num_threads(1)
gym.register_envs(gymnasium_robotics)
PNP = "FetchPickAndPlace-v4"
HORIZON = 10  # short episodes: a few of them in a hundred steps
N_DEMOS = 3
TINY = dict(gan_iterations=2, init_gan_iterations=2, init_episodes=2)


def _env(n_envs: int = 1):
    return make_vec_env(PNP, n_envs=n_envs, seed=0, env_kwargs=dict(max_episode_steps=HORIZON),
                        wrapper_class=GoalCurriculumWrapper, wrapper_kwargs=dict(terminate_on_success=False))


def _tqc(env):
    return TQC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=10_000, batch_size=16,
               policy_kwargs=dict(net_arch=[16]), seed=0)


@pytest.fixture(scope="module")
def demos():
    return record_demonstrations(PNP, N_DEMOS, seed=0, max_episode_steps=50)


def _goalgail(env, demos):
    return GoalGAILTQC("MultiInputPolicy", env, demonstrations=demos, mode="goalgail", learning_starts=10_000,
                       batch_size=16, demo_batch_size=4, policy_kwargs=dict(net_arch=[16]), seed=0)


def _callback(method, **kwargs):
    return GoalGANCallback(method=method, n_goals=4, steps_per_iteration=40, seed=0,
                           label_env=gym.make(PNP, max_episode_steps=HORIZON), **kwargs)


def test_env_goals_pass_the_envs_own_goals_through():
    env = _env(n_envs=2)
    model = _tqc(env)
    # Its parts are built now with preset "paper" (not when attached): spy on the labeler. No guard acts with it.
    cb = _callback("env_goals", preset="paper", guards=["replay"])
    seen: list[dict[str, np.ndarray]] = []
    estimate = cb.labeler.estimate
    cb.labeler.estimate = lambda goals, records: (seen.extend(records), estimate(goals, records))[1]
    model.learn(120, callback=cb)
    assert cb.iteration >= 2 and cb.goals.shape == (0, 3)
    assert env.get_attr("goals") == [None, None]  # the wrapper's pass-through: no goal set
    # Every episode got a goal of the env's own (goal_id -1), different goals in different episodes, all in the box.
    records = seen + env.env_method("pop_episode_records")
    goals = np.concatenate([r["goal"] for r in records])
    assert len(goals) >= 4 and (np.concatenate([r["goal_id"] for r in records]) == -1).all()
    assert len(np.unique(goals.round(4), axis=0)) == len(goals)
    assert cb.adapter.is_feasible(goals).all()
    assert cb.curriculum_env_steps == 0 and cb.gan is None  # no labelling rollouts, no GAN


def _pretrain_goals(monkeypatch) -> list[np.ndarray]:
    """The goals of every ``GoalGAN.pretrain`` call (the GAN's first fit) from now on."""
    calls: list[np.ndarray] = []
    original = GoalGAN.pretrain

    def spy(self, goals, n_iterations):
        calls.append(np.array(goals, dtype=np.float32))
        return original(self, goals, n_iterations)

    monkeypatch.setattr(GoalGAN, "pretrain", spy)
    return calls


def test_seed_goals_put_the_demos_final_goals_into_the_buffer_and_the_first_fit(demos, monkeypatch):
    calls = _pretrain_goals(monkeypatch)
    model = _goalgail(_env(), demos)
    cb = _callback({"name": "goalgan", "seed_goals": "demos", "coll_eps": 0.0, **TINY})
    model.learn(20, callback=cb)
    final = demos.achieved_goal[demos.obs_starts + demos.episode_lengths]
    np.testing.assert_array_equal(demos.final_achieved_goals(), final)
    expected = np.clip(final, cb.adapter.goal_low, cb.adapter.goal_high).astype(np.float32)
    np.testing.assert_allclose(cb.buffer.goals, expected, atol=1e-6)  # GOID goals from the start
    (fitted,) = calls
    n_achieved = TINY["init_episodes"] * (HORIZON + 1)  # every achieved goal of the untrained policy's episodes
    assert len(fitted) == 2 * n_achieved
    demo_rows = fitted[n_achieved:]
    assert all(np.abs(expected - row).max(axis=1).min() < 1e-6 for row in demo_rows)  # the demos, repeated
    assert {int(np.abs(expected - row).max(axis=1).argmin()) for row in demo_rows} == set(range(N_DEMOS))
    # The first goal set draws a third from the buffer: demonstration goals among them.
    assert any(np.abs(expected - g).max(axis=1).min() < 1e-6 for g in cb.goals)


def test_seed_goals_off_by_default_changes_nothing(demos, monkeypatch):
    calls = _pretrain_goals(monkeypatch)
    runs = []
    for spec in ({"name": "goalgan", **TINY}, {"name": "goalgan", "seed_goals": None, **TINY}):
        model = _goalgail(_env(), demos)
        cb = _callback(spec)
        model.learn(20, callback=cb)
        runs.append(cb)
    default, explicit = runs
    assert default.sampler.seed_goals is None and len(default.buffer) == 0
    np.testing.assert_array_equal(default.goals, explicit.goals)
    assert [len(c) for c in calls] == [TINY["init_episodes"] * (HORIZON + 1)] * 2  # the policy's goals alone
    np.testing.assert_array_equal(calls[0], calls[1])


def test_seed_goals_need_a_learner_with_demonstrations():
    model = _tqc(_env())
    with pytest.raises(ValueError, match="seed_goals='demos' needs a learner with demonstrations.*TQC"):
        model.learn(20, callback=_callback({"name": "goalgan", "seed_goals": "demos", **TINY}))
    with pytest.raises(ValueError, match="unknown seed_goals 'demo'"):
        GoalGANCallback(method={"name": "goalgan", "seed_goals": "demo"})


def test_seed_goals_survive_save_and_load(demos, tmp_path):
    spec = {"name": "goalgan", "seed_goals": "demos", **TINY}
    model = _goalgail(_env(), demos)
    cb = _callback(spec)
    model.learn(60, callback=cb)
    path = tmp_path / "curriculum.pt"
    cb.save(path)
    state = read_curriculum_file(path)  # torch.load(weights_only=True)
    assert state["settings"]["method"]["seed_goals"] == "demos"
    restored = _callback(spec)
    restored.load(path)
    model.learn(20, callback=restored, reset_num_timesteps=False)
    assert restored.sampler.seed_goals == "demos"
    np.testing.assert_array_equal(restored.buffer.goals[: len(cb.buffer)], cb.buffer.goals)
    assert restored.settings["method"] == cb.settings["method"]
