"""Shared fixtures of the goalGAIL tests: a FetchReach expert recorder and a tiny counting goal env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from gymnasium import spaces

from sb3_goalgan.demos.dataset import Demonstrations

gym.register_envs(gymnasium_robotics)


def fetch_reach_action(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Proportional controller to the goal (gripper closed): solves FetchReach in ~10 steps."""
    action = np.zeros(4, dtype=np.float32)
    action[:3] = np.clip(10.0 * (obs["desired_goal"] - obs["observation"][:3]), -1.0, 1.0)
    return action


def record_fetch_reach(n_episodes: int, seed: int = 0, with_actions: bool = True) -> Demonstrations:
    """Record ``n_episodes`` expert episodes of FetchReach-v4 (50 steps each, the env's time limit)."""
    env = gym.make("FetchReach-v4")
    episodes = []
    for i in range(n_episodes):
        obs, _ = env.reset(seed=seed + i)
        ep: dict[str, Any] = {key: [obs[key]] for key in obs}
        actions = []
        done, info = False, {}
        while not done:
            action = fetch_reach_action(obs)
            obs, _, terminated, truncated, info = env.step(action)
            for key in obs:
                ep[key].append(obs[key])
            actions.append(action)
            done = terminated or truncated
        episode = {key: np.asarray(value) for key, value in ep.items()}
        if with_actions:
            episode["actions"] = np.asarray(actions)
        episode["success"] = bool(info["is_success"])
        episodes.append(episode)
    env.close()
    return Demonstrations.from_episodes(episodes)


class CountingGoalEnv(gym.Env):
    """A goal env whose achieved goal is ``(episode_id, t)``: relabelled goals reveal where they came from.

    Observation ``[episode_id, t]``; every episode lasts ``episode_length`` steps (truncation only, like Fetch);
    the desired goal is ``(-1, -1)`` (never achieved). ``compute_reward`` is the sparse Fetch reward with a
    0.5 threshold, vectorised.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, episode_length: int = 5) -> None:
        self.episode_length = episode_length
        box = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.episode_id = -1
        self.t = 0

    def _obs(self) -> dict[str, np.ndarray]:
        ag = np.array([self.episode_id, self.t], dtype=np.float64)
        return {"observation": ag.copy(), "achieved_goal": ag, "desired_goal": np.array([-1.0, -1.0])}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # type: ignore[override]
        super().reset(seed=seed)
        self.episode_id += 1
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray):  # type: ignore[override]
        self.t += 1
        obs = self._obs()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], {}))
        return obs, reward, False, self.t >= self.episode_length, {"is_success": reward == 0.0}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(distance > 0.5).astype(np.float32)


def counting_demos(n_episodes: int = 3, length: int = 4, first_id: int = 1000) -> Demonstrations:
    """Demonstrations in the :class:`CountingGoalEnv` layout, episode ids ``first_id, first_id + 1, ...``."""
    episodes = []
    for e in range(n_episodes):
        ag = np.stack([np.full(length + 1, first_id + e), np.arange(length + 1)], axis=1).astype(np.float32)
        episodes.append(
            {
                "observation": ag.copy(),
                "achieved_goal": ag,
                "desired_goal": np.full_like(ag, -1.0),
                "actions": np.full((length, 2), 0.5, dtype=np.float32),
            }
        )
    return Demonstrations.from_episodes(episodes)


#: Episode length of the counting goal env in the tests that only check wiring, not learning.
EP_LEN = 5
#: Tiny networks and budgets on the counting goal env: the tests check where things happen, not learning.
TINY: dict[str, Any] = dict(
    learning_starts=10,
    batch_size=8,
    demo_batch_size=4,
    buffer_size=200,
    policy_kwargs=dict(net_arch=[8]),
    discriminator_kwargs=dict(net_arch=(8,)),
    device="cpu",
    seed=0,
)


def fetch_reach_success_rate(model: Any, normalizer: Any, n: int = 20) -> float:
    """Deterministic success of ``model`` over ``n`` FetchReach-v4 episodes (observations normalised by
    ``normalizer``, a VecNormalize, as in training)."""
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env("FetchReach-v4", n_envs=1, seed=500)
    successes = []
    obs = env.reset()
    while len(successes) < n:
        action, _ = model.predict(normalizer.normalize_obs(obs), deterministic=True)
        obs, _, dones, infos = env.step(action)
        if dones[0]:
            successes.append(float(infos[0]["is_success"]))
    return float(np.mean(successes))


def assert_same_discriminator(model: Any, loaded: Any, batches: Any) -> None:
    """``loaded``'s discriminator gives ``model``'s logits on ``batches`` and its optimiser kept Adam's moments."""
    import torch as th

    for batch in batches:
        with th.no_grad():
            expected = model.discriminator.logits(batch.observations, batch.next_observations, batch.actions)
            got = loaded.discriminator.logits(batch.observations, batch.next_observations, batch.actions)
        assert th.equal(expected, got)
    saved, restored = model.discriminator.optimizer.state_dict(), loaded.discriminator.optimizer.state_dict()
    assert saved["state"].keys() == restored["state"].keys() and len(saved["state"]) > 0
    for key in saved["state"]:
        assert th.equal(saved["state"][key]["exp_avg"], restored["state"][key]["exp_avg"])
