"""A gymnasium wrapper that starts every episode at a goal from a set pushed by the curriculum."""

from __future__ import annotations

import math
import time
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor

from sb3_goalgan.common.finite import check_finite_values, maybe_all_finite
from sb3_goalgan.goals import make_adapter
from sb3_goalgan.goals.base import GoalAdapter, check_goals, unwrapped_chain

REWARD_TYPES = ("env", "negative_sparse", "l2")


class GoalCurriculumWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Resets each episode to a goal drawn uniformly from the current goal set and records its outcome.

    The curriculum (:class:`~sb3_goalgan.goalgan.callback.GoalGANCallback`) pushes goal sets with
    ``VecEnv.env_method("set_goals", goals)`` and reads outcomes with ``env_method("pop_episode_records")``.
    ``VecEnv.set_options`` would only apply at an explicit reset, not at SB3's automatic resets, which is
    why the goal is chosen here, in ``reset``. With no goal set pushed, the wrapper passes the env's own
    goals through unchanged (it still records outcomes).

    Success is the paper's: within epsilon of the goal at any step of the horizon.

    ``make_vec_env(..., wrapper_class=GoalCurriculumWrapper)`` puts SB3's ``Monitor`` *inside* this wrapper. When
    this wrapper ends an episode the env below did not (``terminate_on_success``), it closes that episode in every
    inner ``Monitor`` too, so that ``info["episode"]`` -- what SB3's ``rollout/ep_len_mean``, ``evaluate_policy``
    and ``EvalCallback`` count episodes by -- and the monitor CSV see every episode this wrapper ends.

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
    :param env_index: this env's index in its VecEnv, named by the error a non-finite observation or reward raises
        (:meth:`set_env_index` sets it later, e.g. ``venv.env_method("set_env_index", i, indices=[i])``)

    Observations (every key) and rewards are checked to be finite at every reset and step, where they enter:
    :class:`~sb3_goalgan.common.finite.NonFiniteError` names the key, the env index and the step (a NaN passed on
    would reach the learner's networks and turn their weights into NaN, with no error).
    """

    def __init__(
        self,
        env: gym.Env,
        adapter: GoalAdapter | None = None,
        reward_type: str = "env",
        terminate_on_success: bool = True,
        adapter_kwargs: dict[str, Any] | None = None,
        env_index: int | None = None,
    ):
        # Recorded so gymnasium can re-create the wrapper from the env's spec; a given adapter object is not
        # recorded (it belongs to this env), a re-created wrapper detects its own.
        gym.utils.RecordConstructorArgs.__init__(
            self, reward_type=reward_type, terminate_on_success=terminate_on_success, adapter_kwargs=adapter_kwargs,
            env_index=env_index,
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
        self.env_index = env_index
        self._episodes = 0  # resets so far, and steps of the current episode: named by the non-finite check
        self._episode_step = 0

    # -- called by the curriculum through env_method ------------------------------------------------------------
    def set_goals(self, goals: np.ndarray | None) -> None:
        """Replace the goal set (``None`` restores the env's own goal distribution).

        :raises ValueError: goals not of shape ``(n >= 1, goal_dim)``, or not finite: the last line of defence
            against a diverged GAN's NaN goals, which would otherwise reach the policy's observations and crash the
            learner inside torch (the curriculum callback replaces them before they get here)
        """
        if goals is None:
            self.goals = None
            return
        goals = check_goals(goals, self.adapter.goal_dim, owner="GoalCurriculumWrapper.set_goals")
        if len(goals) == 0:
            raise ValueError(
                f"GoalCurriculumWrapper.set_goals: goals must hold at least one goal, got shape {goals.shape}"
            )
        self.goals = goals

    def set_env_index(self, env_index: int | None) -> None:
        """Set the index of this env in its VecEnv (only named in error messages)."""
        self.env_index = env_index

    def set_reward_type(self, reward_type: str) -> None:
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"unknown reward_type {reward_type!r}; choose one of {REWARD_TYPES}")
        self.reward_type = reward_type

    def pop_episode_records(self) -> dict[str, np.ndarray]:
        """:meth:`episode_records`, then forget them (the callback labels each episode once)."""
        records = self.episode_records()
        self._records = []
        return records

    def episode_records(self) -> dict[str, np.ndarray]:
        """Outcomes of the episodes finished since the last :meth:`pop_episode_records`: ``goal_id`` (index into
        the goal set that was current then, -1 for the env's own goals), ``goal`` and ``success``."""
        records = self._records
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
        self._episodes += 1
        self._episode_step = 0
        self._check_finite(obs, None)
        self._reached = bool(self.adapter.success(obs["achieved_goal"], self._goal))
        return obs, info

    def _check_finite(self, obs: dict[str, Any], reward: Any) -> None:
        """Raise NonFiniteError if an observation key or the reward is NaN / inf (one sum per key: cheap)."""
        if (reward is None or math.isfinite(reward)) and maybe_all_finite(obs.values()):
            return
        values = {f"observation[{key!r}]": value for key, value in obs.items()}
        if reward is not None:
            values = {"reward": reward, **values}
        where = "the reset" if reward is None else f"step {self._episode_step}"
        index = "unknown (see set_env_index)" if self.env_index is None else self.env_index
        env_id = self.env.spec.id if self.env.spec is not None else type(self.env.unwrapped).__name__
        check_finite_values(f"GoalCurriculumWrapper ({env_id})",
                            f"{where} of episode {self._episodes - 1} (env index {index})", values)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        assert self._goal is not None, "call reset() before step()"
        self._episode_step += 1
        inner_done = terminated or truncated
        self._reached = self._reached or bool(self.adapter.success(obs["achieved_goal"], self._goal))
        if self.reward_type != "env":
            reward = self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        reward = float(reward)  # some robotics envs return numpy scalars; gymnasium's API wants a float
        self._check_finite(obs, reward)
        if self.terminate_on_success and self._reached:
            terminated = True
        # SB3's Monitor reads is_success at the episode's end: report "reached at any step".
        info["is_success"] = float(self._reached)
        if terminated or truncated:
            self._records.append((self._goal_id, self._goal, self._reached))
            if not inner_done:
                self._end_inner_monitor_episodes(info)
        return obs, reward, terminated, truncated, info

    def _end_inner_monitor_episodes(self, info: dict[str, Any]) -> None:
        """Close the current episode of every SB3 ``Monitor`` below this wrapper, as its own ``step`` would have.

        Without this, a Monitor inside this wrapper never sees the episodes ended on success: it silently drops
        them at the next reset (``allow_early_resets``), so ``info["episode"]`` is missing at those ends.
        ``evaluate_policy`` then counts only time-limit episodes, while ``EvalCallback`` records a success for every
        ``done``, which gave ragged per-evaluation lists and a crash in ``np.savez`` ("inhomogeneous shape").

        Why here and like this: SB3 2.9.2's Monitor has no method to end an episode from outside, and it can only
        learn of one through its inner env's ``step``. Inserting a terminating wrapper *below* the Monitor would
        change the env chain that coverage evaluation and spec re-creation rely on. So this repeats the
        end-of-episode block of ``Monitor.step`` on the Monitor's public per-episode state (``rewards``,
        ``t_start``, ``info_keywords``, ``current_reset_info``, ``results_writer``, ``episode_*`` lists): the
        episode statistics, the monitor CSV row and ``info["episode"]`` (return = the env's rewards, as for every
        other episode the Monitor records) are then exactly those of an episode the env itself had ended.
        Innermost first, so ``info["episode"]`` ends up being the outermost Monitor's, as in a plain Monitor stack.
        """
        for wrapper in reversed(unwrapped_chain(self.env)[:-1]):
            if not isinstance(wrapper, Monitor) or wrapper.needs_reset:
                continue
            wrapper.needs_reset = True
            ep_rew = sum(wrapper.rewards)
            ep_len = len(wrapper.rewards)
            ep_info: dict[str, Any] = {
                "r": round(ep_rew, 6), "l": ep_len, "t": round(time.time() - wrapper.t_start, 6)
            }
            for key in wrapper.info_keywords:
                ep_info[key] = info[key]
            wrapper.episode_returns.append(ep_rew)
            wrapper.episode_lengths.append(ep_len)
            wrapper.episode_times.append(time.time() - wrapper.t_start)
            ep_info.update(wrapper.current_reset_info)
            if wrapper.results_writer:
                wrapper.results_writer.write_row(ep_info)
            info["episode"] = ep_info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Vectorised like the env's own, so ``HerReplayBuffer`` relabels with the same reward."""
        if self.reward_type == "l2":
            return -np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        if self.reward_type == "negative_sparse":
            return self.adapter.success(achieved_goal, desired_goal).astype(np.float32) - 1.0
        return self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)
