"""Goal adapter for the N-dim point mass of :mod:`sb3_goalgan.envs.point_mass` (Goal GAN, Sec. 5.3)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sb3_goalgan.envs.point_mass import PointMassEnv, in_box
from sb3_goalgan.goals.base import GoalAdapter, _check_n, check_bounds


class PointMassAdapter(GoalAdapter):
    """Goals for :class:`~sb3_goalgan.envs.point_mass.PointMassEnv`.

    The env takes continuous goals natively (``reset(options={"goal": g})``), so nothing is patched.
    Goal space: the env's box ``[-5, 5]^N``; feasible: the slab the point is confined to.

    Coverage grid (:meth:`feasible_goals`): a regular grid over the first two dimensions of the slab with spacing
    ``grid_spacing`` (0.5 by default: 5 x 21 = 105 goals; the paper measures coverage on the feasible region, and
    a full grid over all N dims would grow as 3^(N-2)). The remaining dimensions' coordinates are drawn once,
    uniformly in the slab, from a fixed seed, so the grid is deterministic yet does not sit on the
    ``x_3 = ... = x_N = 0`` plane only.

    :param env: a point-mass env (wrapped or not)
    :param grid_spacing: spacing of the coverage grid in the first two dimensions
    :param grid_seed: seed of the extra dimensions' coordinates in the coverage grid
    """

    def __init__(self, env: gym.Env, grid_spacing: float = 0.5, grid_seed: int = 0) -> None:
        unwrapped = env.unwrapped
        if not isinstance(unwrapped, PointMassEnv):
            raise ValueError(f"PointMassAdapter needs a PointMassEnv, got {type(unwrapped).__name__}")
        self.n_dims = unwrapped.n_dims
        # Checked here, where the env's bounds enter the goal layer: an infinite box (goal_range=inf) can't be
        # sampled, gridded or normalised for the GAN, and inverted feasible bounds would give an empty grid.
        self._set_goal_bounds(unwrapped.goal_low, unwrapped.goal_high, source="the PointMassEnv goal box")
        self.feasible_low, self.feasible_high = check_bounds(
            unwrapped.feasible_low,
            unwrapped.feasible_high,
            names=("feasible_low", "feasible_high"),
            owner="PointMassAdapter (the PointMassEnv feasible region)",
            strict=False,
        )
        if self.feasible_low.shape != (self.n_dims,):
            raise ValueError(
                f"PointMassAdapter: feasible_low / feasible_high must have shape ({self.n_dims},), "
                f"got {self.feasible_low.shape}"
            )
        self.distance_threshold = float(unwrapped.distance_threshold)
        if not (np.isfinite(grid_spacing) and grid_spacing > 0):
            raise ValueError(f"PointMassAdapter: grid_spacing must be finite and > 0, got {grid_spacing}")
        self.grid_spacing = float(grid_spacing)
        self.grid_seed = int(grid_seed)

    def reset_to_goal(
        self, env: gym.Env, goal: np.ndarray, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        goal = self._check_goal(goal).astype(np.float32)
        return env.reset(seed=seed, options={**(options or {}), "goal": goal})

    def feasible_goals(self) -> np.ndarray:
        axes = [
            # Round the count so that floating point does not drop the upper end point.
            np.linspace(lo, hi, int(round((hi - lo) / self.grid_spacing)) + 1)
            for lo, hi in zip(self.feasible_low[:2], self.feasible_high[:2])
        ]
        mesh = np.meshgrid(*axes, indexing="ij")
        grid = np.stack([m.ravel() for m in mesh], axis=1)
        if self.n_dims > 2:
            rng = np.random.default_rng(self.grid_seed)
            extra = rng.uniform(self.feasible_low[2:], self.feasible_high[2:], size=(len(grid), self.n_dims - 2))
            grid = np.concatenate([grid, extra], axis=1)
        return grid.astype(np.float32)

    def is_feasible(self, goals: np.ndarray) -> np.ndarray:
        # NaN / inf goals are simply infeasible here, not an error.
        goals = self.check_goals(goals, owner="PointMassAdapter.is_feasible", finite=False,
                                 dtype=np.float64)
        return in_box(goals, self.feasible_low, self.feasible_high)

    def sample_feasible(self, rng: np.random.Generator, n: int) -> np.ndarray:
        n = _check_n(n, "PointMassAdapter.sample_feasible")
        return rng.uniform(self.feasible_low, self.feasible_high, size=(n, self.n_dims)).astype(np.float32)

    def draw(self, ax: Any, dims: tuple[int, int] = (0, 1)) -> None:
        """The feasible slab projected on the first two dimensions, inside the goal box."""
        from matplotlib.patches import Rectangle

        if self.n_dims == 1:
            lo, hi = float(self.feasible_low[0]), float(self.feasible_high[0])
            ax.axvspan(lo, hi, color="0.85", zorder=0)
            ax.set_xlim(float(self.goal_low[0]), float(self.goal_high[0]))
            return
        (x0, y0), (x1, y1) = self.feasible_low[:2], self.feasible_high[:2]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="0.9", edgecolor="0.3", zorder=0))
        ax.set_xlim(float(self.goal_low[0]), float(self.goal_high[0]))
        ax.set_ylim(float(self.goal_low[1]), float(self.goal_high[1]))
        ax.set_aspect("equal")
