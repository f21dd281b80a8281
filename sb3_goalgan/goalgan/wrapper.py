"""A gymnasium wrapper that starts every episode at a goal from a set pushed by the curriculum."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_goalgan.goals import make_adapter
from sb3_goalgan.goals.base import GoalAdapter

REWARD_TYPES = ("env", "negative_sparse", "l2")


class GoalCurriculumWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Resets each episode to a goal drawn uniformly from the current goal set and records its outcome.

    The curriculum (:class:`~sb3_goalgan.goalgan.callback.GoalGANCallback`) pushes goal sets with
    ``VecEnv.env_method("set_goals", goals)`` and reads outcomes with ``env_method("pop_episode_records")``.
    ``VecEnv.set_options`` would only apply at an explicit reset, not at SB3's automatic resets, which is
    why the goal is chosen here, in ``reset``. With no goal set pushed, the wrapper passes the env's own
    goals through unchanged (it still records outcomes).

    Success is the paper's: within epsilon of the goal at any step of the horizon.

    :param env: a goal-conditioned env (Dict observation with ``achieved_goal`` / ``desired_goal``)
    :param adapter: how to set goals on this env; detected from the env when None
    :param reward_type: ``"env"`` keeps the env's own (sparse) reward; ``"negative_sparse"`` gives -1 every step
        until within epsilon of the goal and 0 there (the HER convention, Andrychowicz et al. 2017); ``"l2"``
        replaces it with ``-||achieved - desired||`` every step (the paper's "uniform + L2" baseline).
        ``negative_sparse`` matters for off-policy learners with ``HerReplayBuffer`` and
        ``terminate_on_success``: a relabelled transition keeps its stored ``done = False``, so it bootstraps past
        the relabelled goal. With -1 / 0 the value at a goal is 0 whether the episode ends there or the agent stays;
        with a 0 / 1 reward (the mazes') it is 1 where the real episode ends but up to 1 / (1 - gamma) for the
        relabelled one that stays, two targets for the same (state, goal). (The other cure, recomputing the
        relabelled done flags, is :class:`~sb3_goalgan.goalgail.DemoHerReplayBuffer`'s ``relabel_done="success"``.)
    :param terminate_on_success: end the episode once the goal is reached (``continuing_task=False`` style)
    :param adapter_kwargs: passed to :func:`~sb3_goalgan.goals.make_adapter` (e.g. a fixed start)
    """

    def __init__(
        self,
        env: gym.Env,
        adapter: GoalAdapter | None = None,
        reward_type: str = "env",
        terminate_on_success: bool = True,
        adapter_kwargs: dict[str, Any] | None = None,
    ):
        # Recorded so gymnasium can re-create the wrapper from the env's spec; a given adapter object is not
        # recorded (it belongs to this env), a re-created wrapper detects its own.
        gym.utils.RecordConstructorArgs.__init__(
            self, reward_type=reward_type, terminate_on_success=terminate_on_success, adapter_kwargs=adapter_kwargs
        )
        gym.Wrapper.__init__(self, env)
        self.adapter = adapter if adapter is not None else make_adapter(env, **(adapter_kwargs or {}))
        self.set_reward_type(reward_type)
        self.terminate_on_success = terminate_on_success
        self.goals: np.ndarray | None = None
        self._rng = np.random.default_rng()
        self._goal: np.ndarray | None = None
        self._goal_id = -1
        self._reached = False
        self._records: list[tuple[int, np.ndarray, bool]] = []

    # -- called by the curriculum through env_method ------------------------------------------------------------
    def set_goals(self, goals: np.ndarray | None) -> None:
        """Replace the goal set (``None`` restores the env's own goal distribution)."""
        if goals is None:
            self.goals = None
            return
        goals = np.asarray(goals, dtype=np.float32)
        if goals.ndim != 2 or goals.shape[1] != self.adapter.goal_dim or len(goals) == 0:
            raise ValueError(f"goals must have shape (n >= 1, {self.adapter.goal_dim}), got {goals.shape}")
        self.goals = goals

    def set_reward_type(self, reward_type: str) -> None:
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"unknown reward_type {reward_type!r}; choose one of {REWARD_TYPES}")
        self.reward_type = reward_type

    def pop_episode_records(self) -> dict[str, np.ndarray]:
        """Outcomes of the episodes finished since the last call: ``goal_id`` (index into the goal set
        that was current then, -1 for the env's own goals), ``goal`` and ``success``."""
        records, self._records = self._records, []
        dim = self.adapter.goal_dim
        return {
            "goal_id": np.array([r[0] for r in records], dtype=np.int64),
            "goal": np.array([r[1] for r in records], dtype=np.float32).reshape(-1, dim),
            "success": np.array([r[2] for r in records], dtype=bool),
        }

    # -- gymnasium API -------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if self.goals is None:
            obs, info = self.env.reset(seed=seed, options=options)
            self._goal_id = -1
            self._goal = np.array(obs["desired_goal"], dtype=np.float32)
        else:
            self._goal_id = int(self._rng.integers(len(self.goals)))
            self._goal = self.goals[self._goal_id].copy()
            obs, info = self.adapter.reset_to_goal(self.env, self._goal, seed=seed, options=options)
        self._reached = bool(self.adapter.success(obs["achieved_goal"], self._goal))
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        assert self._goal is not None, "call reset() before step()"
        self._reached = self._reached or bool(self.adapter.success(obs["achieved_goal"], self._goal))
        if self.reward_type != "env":
            reward = self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        reward = float(reward)  # some robotics envs return numpy scalars; gymnasium's API wants a float
        if self.terminate_on_success and self._reached:
            terminated = True
        # SB3's Monitor reads is_success at the episode's end: report "reached at any step".
        info["is_success"] = float(self._reached)
        if terminated or truncated:
            self._records.append((self._goal_id, self._goal, self._reached))
        return obs, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Vectorised like the env's own, so ``HerReplayBuffer`` relabels with the same reward."""
        if self.reward_type == "l2":
            return -np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        if self.reward_type == "negative_sparse":
            return self.adapter.success(achieved_goal, desired_goal).astype(np.float32) - 1.0
        return self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)
