"""DemoHerReplayBuffer: relabelling stays inside episodes (agent and demos), rewards, batch composition."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from goalgail_helpers import CountingGoalEnv, counting_demos
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_goalgan.demos.dataset import DemonstrationError
from sb3_goalgan.goalgail import DemoHerReplayBuffer

th.set_num_threads(1)
EP_LEN = 5


def _filled_buffer(
    buffer_size: int, n_episodes: int, n_envs: int = 1, buffer_class: type = DemoHerReplayBuffer, **kwargs
) -> tuple[DemoHerReplayBuffer, DummyVecEnv]:
    """Roll ``n_episodes`` episodes per env of CountingGoalEnv into a buffer (env i uses ids 100 * i + k)."""
    venv = DummyVecEnv([lambda: CountingGoalEnv(EP_LEN) for _ in range(n_envs)])
    for i, env in enumerate(venv.envs):
        env.unwrapped.episode_id = 100 * i - 1  # type: ignore[attr-defined]
    buffer = buffer_class(
        buffer_size, venv.observation_space, venv.action_space, env=venv, n_envs=n_envs, device="cpu", **kwargs
    )
    obs = venv.reset()
    for _ in range(n_episodes * EP_LEN):
        actions = np.zeros((n_envs, 2), dtype=np.float32)
        new_obs, rewards, dones, infos = venv.step(actions)
        next_obs = {k: v.copy() for k, v in new_obs.items()}
        for i, done in enumerate(dones):
            if done:
                for k in next_obs:
                    next_obs[k][i] = infos[i]["terminal_observation"][k]
        buffer.add(obs, next_obs, actions, rewards, dones, infos)
        obs = new_obs
    return buffer, venv


def _check_goals_from_own_future(samples, expected_reward_fn) -> np.ndarray:
    obs = samples.observations["observation"].numpy()
    next_obs = samples.next_observations["observation"].numpy()
    goal = samples.observations["desired_goal"].numpy()
    np.testing.assert_array_equal(goal, samples.next_observations["desired_goal"].numpy())
    # next observation is the successor of the observation
    np.testing.assert_array_equal(next_obs[:, 0], obs[:, 0])
    np.testing.assert_array_equal(next_obs[:, 1], obs[:, 1] + 1)
    relabelled = goal[:, 0] != -1
    # a relabelled goal is an achieved goal later in the same episode: same episode id, step in [t + 1, end]
    np.testing.assert_array_equal(goal[relabelled, 0], obs[relabelled, 0])
    assert (goal[relabelled, 1] >= obs[relabelled, 1] + 1).all()
    rewards = samples.rewards.numpy().ravel()
    expected = expected_reward_fn(samples.next_observations["achieved_goal"].numpy(), goal, {})
    np.testing.assert_array_equal(rewards, expected)
    return relabelled


def test_agent_relabelling_stays_in_episode_with_wraparound() -> None:
    # 13 slots, 5-step episodes: the buffer wraps mid-episode several times.
    buffer, venv = _filled_buffer(13, n_episodes=11, n_envs=2)
    env = venv.envs[0].unwrapped
    np.random.seed(0)
    for _ in range(20):
        samples = buffer.sample(64)
        relabelled = _check_goals_from_own_future(samples, env.compute_reward)
        assert relabelled.sum() == int(0.8 * 64)  # n_sampled_goal=4: p = 0.8, relabelled rows last
        assert (samples.observations["desired_goal"].numpy()[-int(0.8 * 64) :, 0] != -1).all()
        steps = samples.observations["observation"].numpy()[:, 1]
        end = steps.max()
        assert end <= EP_LEN - 1
    # goals also stay below the episode's end: step of goal <= episode length
    assert (samples.observations["desired_goal"].numpy()[relabelled, 1] <= EP_LEN).all()


def test_demo_relabelling_share_and_rewards() -> None:
    demos = counting_demos(n_episodes=3, length=4)
    buffer, venv = _filled_buffer(100, n_episodes=3, demonstrations=demos, demo_batch_size=40, demo_relabel_prob=0.5)
    env = venv.envs[0].unwrapped
    np.random.seed(1)
    seen_steps = set()
    for _ in range(20):
        samples = buffer.sample(16)
        assert samples.actions.shape == (16 + 40, 2)
        relabelled = _check_goals_from_own_future(samples, env.compute_reward)
        demo_ids = samples.observations["observation"].numpy()[16:, 0]
        assert (demo_ids >= 1000).all() and (samples.observations["observation"].numpy()[:16, 0] < 1000).all()
        assert relabelled[16:].sum() == 20  # demo_relabel_prob * demo_batch_size
        goal_steps = samples.observations["desired_goal"].numpy()[16:][relabelled[16:], 1]
        assert (goal_steps <= 4).all()  # never beyond the demo episode's last observation
        seen_steps.update(goal_steps.tolist())
        np.testing.assert_array_equal(samples.actions.numpy()[16:], 0.5)  # demo actions, scaled (identity here)
        np.testing.assert_array_equal(samples.dones.numpy(), 0.0)
    assert seen_steps == {1.0, 2.0, 3.0, 4.0}
    # a relabelled goal at the next step yields the success reward 0
    assert (samples.rewards.numpy().ravel()[relabelled] <= 0).all()


def test_demo_relabel_prob_one_and_state_only_demos() -> None:
    demos = counting_demos(n_episodes=2, length=3)
    buffer, _ = _filled_buffer(50, n_episodes=2, demonstrations=demos, demo_batch_size=10, demo_relabel_prob=1.0)
    samples = buffer.sample(8)
    assert (samples.observations["desired_goal"].numpy()[8:, 0] >= 1000).all()
    state_only = counting_demos(n_episodes=2, length=3)
    state_only.actions = None
    buffer, _ = _filled_buffer(50, n_episodes=2, demonstrations=state_only, demo_batch_size=10)
    assert buffer.n_demo_samples == 0  # state-only demos cannot enter the critic update
    assert buffer.sample(8).actions.shape[0] == 8
    agent, expert = buffer.sample_discriminator(6, 6)
    assert expert.actions is None and agent.actions is not None
    assert (expert.observations["observation"].numpy()[:, 0] >= 1000).all()


def test_relabel_done_success() -> None:
    demos = counting_demos(n_episodes=2, length=4)
    buffer, _ = _filled_buffer(
        100, n_episodes=3, demonstrations=demos, demo_batch_size=32, relabel_done="success", success_reward=0.0
    )
    np.random.seed(2)
    samples = buffer.sample(64)
    np.testing.assert_array_equal(samples.dones.numpy().ravel()[:13], 0.0)  # real rows keep the stored done
    # relabelled rows (and all demo rows): done iff the recomputed reward is the success reward
    np.testing.assert_array_equal(samples.dones.numpy().ravel()[13:], samples.rewards.numpy().ravel()[13:] + 1)
    assert samples.dones.numpy().sum() > 0


def test_without_demos_matches_sb3_her_buffer() -> None:
    ours, _ = _filled_buffer(13, n_episodes=7, n_envs=2)
    theirs, _ = _filled_buffer(13, n_episodes=7, n_envs=2, buffer_class=HerReplayBuffer)
    for seed in range(3):
        np.random.seed(seed)
        a = ours.sample(32)
        np.random.seed(seed)
        b = theirs.sample(32)
        for key in a.observations:
            assert th.equal(a.observations[key], b.observations[key])
            assert th.equal(a.next_observations[key], b.next_observations[key])
        for name in ("actions", "rewards", "dones"):
            assert th.equal(getattr(a, name), getattr(b, name))


def test_buffer_bad_inputs() -> None:
    venv = DummyVecEnv([lambda: CountingGoalEnv(EP_LEN)])
    args = (10, venv.observation_space, venv.action_space, venv)
    with pytest.raises(ValueError, match="relabel_done"):
        DemoHerReplayBuffer(*args, relabel_done="always")
    with pytest.raises(ValueError, match="demo_relabel_prob"):
        DemoHerReplayBuffer(*args, demo_relabel_prob=1.5)
    bad = counting_demos()
    bad.actions = np.zeros((bad.n_transitions, 3), dtype=np.float32)
    with pytest.raises(DemonstrationError, match="actions"):
        DemoHerReplayBuffer(*args, demonstrations=bad)
    with pytest.raises(RuntimeError, match="end of the first episode"):
        DemoHerReplayBuffer(*args, demonstrations=counting_demos()).sample(4)
