"""Goal-layer inputs checked where they enter: goal shapes, goal-box bounds, coverage grids without a feasible goal.

Each test asserts the error type and that the message names the bad argument (and the env / adapter).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sb3_goalgan.goals import CoverageEvalCallback, PointMassAdapter, evaluate_coverage, make_adapter
from sb3_goalgan.goals.base import check_bounds, check_goals

PM2 = "sb3_goalgan/PointMass2D-v0"


def straight_line(obs: dict[str, np.ndarray]) -> np.ndarray:
    return np.clip((obs["desired_goal"] - obs["achieved_goal"]) / 0.2, -1.0, 1.0)


# -- item 1: goal shapes ----------------------------------------------------------------------------------------
def test_check_goals_refuses_instead_of_reshaping() -> None:
    with pytest.raises(ValueError, match=r"^my_goals must have shape \(n, 2\), got \(6, 3\)$"):
        check_goals(np.zeros((6, 3)), 2, name="my_goals")
    with pytest.raises(ValueError, match=r"f: goals must be finite, got 1 of 2 goals"):
        check_goals([[0.0, 0.0], [np.inf, 0.0]], 2, owner="f")
    one = check_goals(np.array([1.0, 2.0]), 2)  # a 1-D array of length goal_dim is one goal
    assert one.shape == (1, 2) and one.dtype == np.float32
    assert check_goals(np.arange(4.0), 1).shape == (4, 1)  # goal_dim 1: n goals
    assert check_goals(np.zeros((0, 2)), 2).shape == (0, 2)


@pytest.mark.parametrize("batched", [True, False])
def test_evaluate_coverage_refuses_goals_of_the_wrong_shape(batched: bool) -> None:
    env = gym.make(PM2)
    with pytest.raises(ValueError, match=r"evaluate_coverage: goals must have shape \(n, 2\), got \(6, 3\)"):
        evaluate_coverage(straight_line, env, goals=np.zeros((6, 3)), batched=batched, n_envs=1)


def test_adapter_is_feasible_refuses_goals_of_the_wrong_shape() -> None:
    adapter = make_adapter(gym.make(PM2))
    with pytest.raises(ValueError, match=r"PointMassAdapter.is_feasible: goals must have shape \(n, 2\), got \(6, 3\)"):
        adapter.is_feasible(np.zeros((6, 3)))
    # NaN goals are not an error there, just infeasible.
    np.testing.assert_array_equal(adapter.is_feasible(np.array([[np.nan, 0.0], [0.0, 0.0]])), [False, True])


# -- item 2: goal-box bounds ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "env_kwargs, match",
    [
        (dict(goal_range=np.inf), r"PointMassAdapter \(the PointMassEnv goal box\): goal_low must be finite"),
        (dict(feasible_low=[-1.0, np.nan], feasible_high=[1.0, 1.0]), r"feasible_low must be finite"),
        (dict(feasible_low=[1.0, -1.0], feasible_high=[-1.0, 1.0]), r"feasible_high must be >= feasible_low"),
    ],
)
def test_point_mass_adapter_checks_the_bounds_it_takes(env_kwargs: dict, match: str) -> None:
    env = gym.make(PM2, disable_env_checker=True, **env_kwargs)
    with pytest.raises(ValueError, match=match):
        make_adapter(env)


def test_samplers_check_the_bounds_they_draw_from() -> None:
    adapter = make_adapter(gym.make(PM2))
    adapter.goal_high = np.array([5.0, np.inf], dtype=np.float32)  # e.g. a subclass setting its own box
    with pytest.raises(ValueError, match=r"PointMassAdapter.sample_uniform: goal_high must be finite"):
        adapter.sample_uniform(np.random.default_rng(0), 3)
    with pytest.raises(ValueError, match=r"low_x must be finite"):
        check_bounds([-np.inf], [1.0], names=("low_x", "high_x"))
    with pytest.raises(ValueError, match=r"goal_low and goal_high must have the same shape"):
        check_bounds([0.0, 0.0], [1.0], owner="x")


# -- item 4: a coverage grid without a feasible goal ----------------------------------------------------------
class _WrongGridAdapter(PointMassAdapter):
    """A coverage grid outside the feasible slab (e.g. meant for another env)."""

    def feasible_goals(self) -> np.ndarray:
        return np.array([[3.0, 0.0], [-4.0, 4.0]], dtype=np.float32)


class _EmptyGridAdapter(PointMassAdapter):
    def feasible_goals(self) -> np.ndarray:
        return np.zeros((0, self.goal_dim), dtype=np.float32)


@pytest.mark.parametrize(
    "adapter_cls, what", [(_WrongGridAdapter, "has no feasible goal"), (_EmptyGridAdapter, "is empty")]
)
def test_evaluate_coverage_refuses_a_grid_without_feasible_goals(adapter_cls: type, what: str) -> None:
    env = gym.make(PM2)
    adapter = adapter_cls(env)
    match = rf"evaluate_coverage: the goal grid of sb3_goalgan/PointMass2D-v0 \({adapter_cls.__name__}\) {what}"
    with pytest.raises(ValueError, match=match):
        evaluate_coverage(straight_line, env, adapter=adapter)


def test_coverage_callback_refuses_a_grid_without_feasible_goals() -> None:
    env = gym.make(PM2)
    with pytest.raises(ValueError, match=r"CoverageEvalCallback: the goal grid of sb3_goalgan/PointMass2D-v0 "
                                         r"\(PointMassAdapter\) has no feasible goal"):
        CoverageEvalCallback(env, eval_freq=10, goals=np.array([[3.0, 0.0], [-4.0, 4.0]]))
    # Goals with at least one feasible goal are fine (the infeasible ones count as not covered).
    result = evaluate_coverage(straight_line, env, goals=np.array([[0.0, 4.0], [3.0, 0.0]]))
    np.testing.assert_array_equal(result.per_goal, [1.0, 0.0])
