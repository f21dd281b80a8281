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

#: The keys of a goal env's Dict observation (Gymnasium-Robotics' GoalEnv convention).
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


def check_goal_observation_space(space: Any, owner: str, required: tuple[str, ...] = GOAL_KEYS,
                                 name: str = "the env") -> None:
    """Raise ValueError, naming ``owner`` and the env, unless ``space`` is a Dict space with the ``required`` keys.

    :param space: an observation space
    :param owner: who needs it (the start of the message)
    :param required: the keys it must have
    :param name: the env, for the message
    """
    from gymnasium import spaces

    if not isinstance(space, spaces.Dict) or not set(required) <= set(space.spaces):
        keys = ", ".join(repr(k) for k in required)
        raise ValueError(f"{owner}: {name} is not goal-conditioned: it needs a Dict observation space with {keys}, "
                         f"got {space}")


def _prefix(owner: str | None) -> str:
    return f"{owner}: " if owner else ""


def check_goals(
    goals: Any,
    goal_dim: int,
    name: str = "goals",
    owner: str | None = None,
    finite: bool = True,
    dtype: Any = np.float32,
) -> np.ndarray:
    """``goals`` as a float array of shape ``(n, goal_dim)``, or a ``ValueError`` naming ``name``.

    The one place goals are checked where they enter the goal layer (the GAN, the goal buffer, coverage, the
    curriculum wrapper), instead of a ``reshape(-1, goal_dim)`` that silently turns a ``(6, 3)`` array into
    ``(9, 2)`` goals. A 1-D array of length ``goal_dim`` counts as one goal; with ``goal_dim == 1`` a 1-D array
    of any length is that many goals (the only reading it can have).

    :param goals: array-like of goals
    :param goal_dim: dimension of one goal
    :param name: the argument's name, used in the error message
    :param owner: the function or class checking, prefixed to the message (e.g. ``"GoalGAN.train"``)
    :param finite: also refuse NaN / inf entries (a goal with them can neither be reached nor learned from)
    :param dtype: float dtype of the returned array
    :raises ValueError: wrong number of dimensions or goal size, or a non-finite entry when ``finite``
    """
    where = _prefix(owner)
    try:
        arr = np.asarray(goals, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}{name} must be an array of goals of shape (n, {goal_dim}): {exc}") from exc
    if arr.ndim == 1 and (arr.shape[0] == goal_dim or goal_dim == 1):
        arr = arr.reshape(-1, goal_dim)
    if arr.ndim != 2 or arr.shape[1] != goal_dim:
        raise ValueError(f"{where}{name} must have shape (n, {goal_dim}), got {arr.shape}")
    if finite and not np.isfinite(arr).all():
        bad = ~np.isfinite(arr).all(axis=1)
        raise ValueError(
            f"{where}{name} must be finite, got {int(bad.sum())} of {len(arr)} goals with NaN or inf "
            f"(first: {arr[bad][0]})"
        )
    return arr


def check_bounds(
    low: Any,
    high: Any,
    names: tuple[str, str] = ("goal_low", "goal_high"),
    owner: str | None = None,
    strict: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of a goal box as flat float32 arrays, or a ``ValueError`` naming the bad argument.

    Bounds must be finite (an infinite box can't be sampled uniformly, normalised for the GAN, nor gridded for
    coverage), of one shape with at least one dimension, and ordered.

    :param names: the two arguments' names, used in the error messages
    :param owner: the function or class checking, prefixed to the messages
    :param strict: require ``low < high`` in every dimension; ``False`` allows ``low == high`` (a degenerate
        dimension, e.g. the table height of FetchPush's goals)
    :raises ValueError: shape mismatch, empty bounds, NaN / inf entries, or ``low > high`` (``>=`` if strict)
    """
    where = _prefix(owner)
    low_name, high_name = names
    # Copies: an adapter's bounds must not share memory with the env's (or the caller's) arrays.
    low_arr = np.array(low, dtype=np.float32).reshape(-1)
    high_arr = np.array(high, dtype=np.float32).reshape(-1)
    if low_arr.shape != high_arr.shape or low_arr.size == 0:
        raise ValueError(
            f"{where}{low_name} and {high_name} must have the same shape (goal_dim,) with goal_dim >= 1, "
            f"got {low_arr.shape} and {high_arr.shape}"
        )
    for arr, arr_name in ((low_arr, low_name), (high_arr, high_name)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{where}{arr_name} must be finite, got {arr}")
    if strict and not np.all(high_arr > low_arr):
        raise ValueError(
            f"{where}{high_name} must be strictly greater than {low_name} in every dimension, "
            f"got {low_name}={low_arr}, {high_name}={high_arr}"
        )
    if not strict and not np.all(high_arr >= low_arr):
        raise ValueError(
            f"{where}{high_name} must be >= {low_name} in every dimension, got {low_name}={low_arr}, "
            f"{high_name}={high_arr}"
        )
    return low_arr, high_arr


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
        """``n`` goals drawn uniformly from the goal-space box (feasible or not).

        The bounds are checked here too (cheap): a subclass may set them without :meth:`_set_goal_bounds`.
        """
        low, high = check_bounds(self.goal_low, self.goal_high, owner=f"{type(self).__name__}.sample_uniform",
                                 strict=False)
        return rng.uniform(low, high, size=(_check_n(n, "sample_uniform"), self.goal_dim)).astype(np.float32)

    def _set_goal_bounds(self, low: Any, high: Any, source: str, strict: bool = True) -> None:
        """Check and set :attr:`goal_low` / :attr:`goal_high`; ``source`` names where they come from."""
        self.goal_low, self.goal_high = check_bounds(low, high, owner=f"{type(self).__name__} ({source})",
                                                     strict=strict)

    def check_goals(
        self, goals: Any, name: str = "goals", owner: str | None = None, finite: bool = True, dtype: Any = np.float32
    ) -> np.ndarray:
        """:func:`check_goals` with this adapter's ``goal_dim``."""
        return check_goals(goals, self.goal_dim, name=name, owner=owner or type(self).__name__, finite=finite,
                           dtype=dtype)

    def success(self, achieved_goal: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Bool array: within ``distance_threshold`` of the goal (last axis is the goal vector)."""
        return np.linalg.norm(np.asarray(achieved_goal) - np.asarray(goal), axis=-1) <= self.distance_threshold

    #: The pairs of goal dimensions a goal-space picture shows, one panel each (a 3-D goal space needs two).
    plot_projections: tuple[tuple[int, int], ...] = ((0, 1),)
    #: Names of the goal dimensions in pictures (None: ``x``, ``y`` for 2-D goals, else ``goal dim i``).
    axis_names: tuple[str, ...] | None = None

    def draw(self, ax: Any, dims: tuple[int, int] = (0, 1)) -> None:  # noqa: B027 - optional hook
        """Draw the env's walls / feasible region on a matplotlib axis, projected on the goal dimensions ``dims``
        (one of :attr:`plot_projections`)."""

    def _check_goal(self, goal: np.ndarray) -> np.ndarray:
        """``goal`` as a flat, finite float64 copy of shape ``(goal_dim,)``; raises ``ValueError`` otherwise."""
        goal = np.array(goal, dtype=np.float64).reshape(-1)
        if goal.shape != (self.goal_dim,):
            raise ValueError(f"{type(self).__name__}: goal must have {self.goal_dim} entries, got shape {goal.shape}")
        if not np.isfinite(goal).all():
            raise ValueError(f"{type(self).__name__}: goal must be finite, got {goal}")
        return goal


def _check_n(n: Any, owner: str) -> int:
    """``n`` (a number of goals to sample) as a non-negative int."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"{owner}: n must be an int >= 0, got {n!r}")
    return int(n)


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
