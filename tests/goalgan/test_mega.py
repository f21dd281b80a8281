"""MEGA (Pitis et al., ICML 2020) as a registered goal sampler: lowest-density achieved goals, the value cutoff, and
runs through the callback with SAC + HER and TRPO."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import METHODS, GoalCurriculumWrapper, GoalGANCallback, MegaSampler
from sb3_goalgan.goalgan.samplers.mega import gaussian_kde_log_density, select_low_density

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"
ISOLATED = np.array([[4.0, 4.0], [-4.0, 4.0], [4.0, -4.0]], dtype=np.float32)


def _sac(n_envs: int = 1) -> SAC:
    env = make_vec_env(PM2, n_envs=n_envs, seed=0, wrapper_class=GoalCurriculumWrapper)
    return SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=200, batch_size=32,
               gradient_steps=1, train_freq=4, buffer_size=5_000, policy_kwargs=dict(net_arch=[16]), seed=0)


def _hand_made(model: SAC, **kwargs) -> GoalGANCallback:
    """A MEGA callback set up on ``model`` whose replay buffer holds a dense cluster and three isolated goals."""
    cluster = np.random.default_rng(0).normal(0.0, 0.03, size=(400, 2)).astype(np.float32)
    achieved = np.concatenate([cluster, ISOLATED])
    buffer = model.replay_buffer
    buffer.observations["achieved_goal"][: len(achieved), 0] = achieved
    buffer.pos = len(achieved)
    model.set_logger(configure(None, []))
    cb = GoalGANCallback(method={"name": "mega", **kwargs}, n_goals=3, seed=0, preset="paper")
    cb.init_callback(model)
    return cb


def test_kde_matches_a_direct_gaussian_mixture():
    samples = np.array([[0.0, 0.0], [1.0, 0.0]])
    point = np.array([[0.5, 0.5]])
    h = 0.3
    direct = np.mean([np.exp(-((point - s) ** 2).sum() / (2 * h**2)) / (2 * np.pi * h**2) for s in samples])
    np.testing.assert_allclose(np.exp(gaussian_kde_log_density(point, samples, h)), [direct], rtol=1e-10)


def test_mega_picks_the_isolated_achieved_goals():
    assert "mega" in METHODS
    cb = _hand_made(_sac(), value_quantile=0.0)
    assert isinstance(cb.sampler, MegaSampler)
    goals = cb.sampler.sample(3)
    # Every candidate is drawn (403 achieved goals < 500 candidates): the three lowest-density ones are the isolated.
    np.testing.assert_array_equal(np.sort(goals, axis=0), np.sort(ISOLATED, axis=0))


class _StubCritic(th.nn.Module):
    """Q = -100 (unreachable) for goals with x > 2, 0 elsewhere; two critics as SAC's."""

    def forward(self, obs: dict[str, th.Tensor], actions: th.Tensor) -> tuple[th.Tensor, ...]:
        q = th.where(obs["desired_goal"][:, :1] > 2.0, -100.0, 0.0)
        return q, q + 1.0


def test_value_cutoff_drops_the_goals_the_critic_rates_unreachable():
    model = _sac()
    model.policy.critic = _StubCritic()
    cb = _hand_made(model, value_cutoff=-1.0, value_quantile=0.0)
    values = cb.sampler.goal_values(ISOLATED)
    np.testing.assert_array_equal(values, [-100.0, 0.0, -100.0])  # min over the two critics
    goals = cb.sampler.sample(3)
    assert (goals[:, 0] <= 2.0).all()  # the two isolated goals at x = 4 are gone
    assert any(np.array_equal(g, ISOLATED[1]) for g in goals)  # the reachable isolated goal stays the rarest
    # The quantile cutoff alone (no absolute threshold) drops them too: they are the lowest-valued candidates.
    cb.sampler.value_cutoff, cb.sampler.value_quantile = None, 0.004
    assert (cb.sampler.sample(3)[:, 0] <= 2.0).all()
    # If every candidate falls below the cutoff, the most valuable ones are used rather than none.
    chosen, keep = select_low_density(np.zeros(3), 2, values=np.array([-5.0, -1.0, -3.0]), value_cutoff=0.0)
    assert not keep.any() and list(chosen) == [1, 2]


def test_mega_needs_enough_candidates():
    with pytest.raises(ValueError, match="n_candidates >= n_goals"):
        GoalGANCallback(method={"name": "mega", "n_candidates": 5}, n_goals=10, preset="paper")


def test_mega_through_the_callback_sac_her_and_state_round_trip(tmp_path):
    model = _sac(n_envs=2)
    cb = GoalGANCallback(method={"name": "mega", "init_episodes": 1, "n_candidates": 64, "kde_samples": 256},
                         n_goals=8, steps_per_iteration=128, seed=0, preset="paper")
    model.learn(512, callback=cb)
    assert cb.iteration >= 2 and cb.curriculum_env_steps > 0  # the initial episodes are counted
    goals = model.get_env().get_attr("goals")[0]
    low, high = cb.adapter.goal_low, cb.adapter.goal_high
    assert goals.shape == (8, 2) and np.isfinite(goals).all() and (goals >= low).all() and (goals <= high).all()
    # MEGA's goals are achieved goals of the learner's replay buffer (clipped to the goal box).
    buffer = model.replay_buffer
    achieved = np.clip(buffer.observations["achieved_goal"][: buffer.pos].reshape(-1, 2), low, high)
    assert all((np.abs(achieved - g).max(axis=1) < 1e-6).any() for g in goals)
    assert len(cb.sampler.bank) > 0

    path = str(tmp_path / "mega.pt")
    cb.save(path)
    restored = GoalGANCallback(method={"name": "mega", "init_episodes": 1, "n_candidates": 64, "kde_samples": 256},
                               n_goals=8, steps_per_iteration=128, seed=1, preset="paper")
    restored.load(path)
    restored.init_callback(model)
    np.testing.assert_array_equal(restored.sampler.bank, cb.sampler.bank)
    np.testing.assert_array_equal(restored.goals, cb.goals)
    assert restored.rng.bit_generator.state == cb.rng.bit_generator.state


def test_mega_on_policy_uses_the_achieved_goals_of_its_rollouts():
    env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = TRPO("MultiInputPolicy", env, n_steps=64, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=0)
    cb = GoalGANCallback(method={"name": "mega", "init_episodes": 1, "n_candidates": 64, "kde_samples": 256},
                         n_goals=8, steps_per_iteration=128, seed=0, preset="paper")
    model.learn(512, callback=cb)
    assert cb.iteration >= 2
    assert len(cb.sampler.bank) > cb.iteration * 64 * 2  # the initial episode, then every iteration's last rollout
    goals = env.get_attr("goals")[0]
    bank = np.clip(cb.sampler.bank, cb.adapter.goal_low, cb.adapter.goal_high)
    assert all((np.abs(bank - g).max(axis=1) < 1e-6).any() for g in goals)
