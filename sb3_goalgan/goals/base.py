"""The goal-environment layer shared by Goal GAN and goalGAIL.

A :class:`GoalAdapter` knows how to put an arbitrary *continuous* goal (and optionally a fixed start)
into one family of goal-conditioned envs, what the goal space is, and which goals are feasible.
Gymnasium-Robotics' reset options take maze *cells* only, so adapters write the goal into the
unwrapped env and rebuild the observation themselves.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np


class GoalAdapter(ABC):
    """Sets continuous goals on one env family.

    :ivar goal_low: lower bound of the goal space, shape ``(goal_dim,)``
    :ivar goal_high: upper bound of the goal space, shape ``(goal_dim,)``
    :ivar distance_threshold: success radius epsilon: success iff ``||achieved - goal|| <= distance_threshold``
    """

    goal_low: np.ndarray
    goal_high: np.ndarray
    distance_threshold: float

    @property
    def goal_dim(self) -> int:
        return int(self.goal_low.shape[0])

    @abstractmethod
    def reset_to_goal(
        self, env: gym.Env, goal: np.ndarray, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset ``env`` (from its fixed start, if the adapter has one) so that its desired goal is ``goal``.

        :return: the (rebuilt) first observation, whose ``desired_goal`` equals ``goal``, and the reset info
        """

    @abstractmethod
    def feasible_goals(self) -> np.ndarray:
        """The fixed grid of feasible goals coverage is measured on, shape ``(n_goals, goal_dim)``."""

    @abstractmethod
    def is_feasible(self, goals: np.ndarray) -> np.ndarray:
        """Bool array, shape ``(n,)``: which goals a perfect policy could reach."""

    @abstractmethod
    def sample_feasible(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` goals drawn uniformly from the feasible set, shape ``(n, goal_dim)``."""

    def sample_uniform(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` goals drawn uniformly from the goal-space box (feasible or not)."""
        return rng.uniform(self.goal_low, self.goal_high, size=(n, self.goal_dim)).astype(np.float32)

    def success(self, achieved_goal: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Bool array: within ``distance_threshold`` of the goal (last axis is the goal vector)."""
        return np.linalg.norm(np.asarray(achieved_goal) - np.asarray(goal), axis=-1) <= self.distance_threshold

    def draw(self, ax: Any) -> None:  # noqa: B027 - optional hook
        """Draw the env's walls / feasible region on a matplotlib axis (2-D goal spaces)."""

    def _check_goal(self, goal: np.ndarray) -> np.ndarray:
        """``goal`` as a flat float64 copy of shape ``(goal_dim,)``; raises ``ValueError`` otherwise."""
        goal = np.array(goal, dtype=np.float64).reshape(-1)
        if goal.shape != (self.goal_dim,):
            raise ValueError(f"{type(self).__name__}: goal must have {self.goal_dim} entries, got shape {goal.shape}")
        return goal


def unwrapped_chain(env: gym.Env) -> list[gym.Env]:
    """The wrappers of ``env`` from the outermost inwards, ending with ``env.unwrapped``."""
    chain = [env]
    while isinstance(chain[-1], gym.Wrapper):
        chain.append(chain[-1].env)
    return chain


def rewrap_observation(env: gym.Env, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Pass an observation built by the *unwrapped* env through the observation wrappers of ``env``.

    Adapters rebuild the first observation after writing the goal into ``env.unwrapped``; that observation never
    went through the wrapper chain, so any :class:`gymnasium.ObservationWrapper` (e.g. a flattening wrapper)
    is re-applied here, innermost first. Other wrappers (``TimeLimit``, ``OrderEnforcing``, ``Monitor``...)
    return the inner observation unchanged at reset, so skipping them is correct.
    """
    for wrapper in reversed(unwrapped_chain(env)[:-1]):
        if isinstance(wrapper, gym.ObservationWrapper):
            obs = wrapper.observation(obs)
    return obs


def make_registered_env(spec: gym.envs.registration.EnvSpec) -> gym.Env:
    """A fresh copy of the *registered* env of ``spec`` (its kwargs and time limit), without the wrappers applied
    after ``gym.make`` (SB3's Monitor, the curriculum wrapper): gymnasium records them in the spec but cannot
    re-create wrappers that do not record their constructor arguments."""
    import dataclasses

    return gym.make(dataclasses.replace(spec, additional_wrappers=()))
