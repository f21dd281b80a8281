"""Continuous goals for Gymnasium-Robotics' Fetch tasks (``FetchReach/Push/PickAndPlace/Slide-v4``).

``step()`` computes ``info["is_success"]`` and the reward from ``self.goal``, so writing the goal after the reset
is all it takes; the target site (visual only) is moved by ``_render_callback``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sb3_goalgan.goals.base import GoalAdapter, rewrap_observation

#: Extra height ``_sample_goal`` may add above the table for ``target_in_the_air`` (PickAndPlace).
FETCH_AIR_HEIGHT = 0.45


class FetchAdapter(GoalAdapter):
    """Goal adapter for MuJoCo-bindings Fetch envs.

    Goal space = feasible set = the box the env's own ``_sample_goal`` draws from:

    - no object (Reach): ``initial_gripper_xpos +- target_range`` in x, y, z;
    - with object: x, y in ``initial_gripper_xpos[:2] + target_offset[:2] +- target_range``, z at the table
      (``height_offset``), up to ``height_offset + 0.45`` if ``target_in_the_air`` (PickAndPlace).

    On Push / Slide the z range is a single value, so the goal space is a flat 3-D box.
    Coverage grid: ``grid_points`` evenly spaced values (end points included) along every non-degenerate axis;
    by default 5 per axis for 3 varying axes (125 goals) and 10 per axis for 2 (100 goals).

    :param env: a Fetch env (wrapped or not)
    :param grid_points: points per varying axis of :meth:`feasible_goals`; ``None`` for the defaults above
    """

    def __init__(self, env: gym.Env, grid_points: int | None = None) -> None:
        u = env.unwrapped
        if not hasattr(u, "initial_gripper_xpos") or not hasattr(u, "target_range"):
            raise ValueError(f"FetchAdapter needs a Gymnasium-Robotics Fetch env, got {type(u).__name__}")
        center = np.array(u.initial_gripper_xpos[:3], dtype=np.float64)
        target_range = float(u.target_range)
        if u.has_object:
            offset = np.broadcast_to(np.asarray(u.target_offset, dtype=np.float64), (3,))
            low = np.array([*(center[:2] + offset[:2] - target_range), u.height_offset])
            high = np.array([*(center[:2] + offset[:2] + target_range), u.height_offset])
            if u.target_in_the_air:
                high[2] += FETCH_AIR_HEIGHT
        else:
            low, high = center - target_range, center + target_range
        # Not strict: Push / Slide goals all lie at the table height (low == high in z).
        self._set_goal_bounds(low, high, source=f"target_range={target_range}", strict=False)
        self.distance_threshold = float(u.distance_threshold)
        self._varying = self.goal_high > self.goal_low
        n_varying = int(self._varying.sum())
        if grid_points is not None and (
            isinstance(grid_points, bool) or not isinstance(grid_points, (int, np.integer)) or grid_points < 1
        ):
            raise ValueError(f"FetchAdapter: grid_points must be an int >= 1, got {grid_points!r}")
        self.grid_points = int(grid_points) if grid_points is not None else (5 if n_varying >= 3 else 10)
        # Pictures: the table seen from above (x-y) and, where goals leave the table (PickAndPlace, Reach), from the
        # side (x-z), so that goals in the air are told apart from those below them.
        self.plot_projections = ((0, 1), (0, 2)) if self._varying[2] else ((0, 1),)
        self.axis_names = ("x", "y", "z")

    def reset_to_goal(
        self, env: gym.Env, goal: np.ndarray, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        goal = self._check_goal(goal)
        _, info = env.reset(seed=seed, options=options)
        u = env.unwrapped
        u.goal = goal.copy()
        u._render_callback()  # moves the target site to the new goal (and runs mj_forward: state is unchanged)
        return rewrap_observation(env, u._get_obs()), dict(info)

    def feasible_goals(self) -> np.ndarray:
        axes = [
            np.linspace(lo, hi, self.grid_points) if varying else np.array([lo])
            for lo, hi, varying in zip(self.goal_low, self.goal_high, self._varying)
        ]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1).astype(np.float32)

    def is_feasible(self, goals: np.ndarray) -> np.ndarray:
        goals = self.check_goals(goals, owner="FetchAdapter.is_feasible", finite=False, dtype=np.float64)
        # Tolerance: the degenerate z of Push is a float64 table height compared with float32 goals.
        tol = 1e-5
        return np.all((goals >= self.goal_low - tol) & (goals <= self.goal_high + tol), axis=1)

    def sample_feasible(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.sample_uniform(rng, n)

    def draw(self, ax: Any, dims: tuple[int, int] = (0, 1)) -> None:
        """The goal box projected on the goal dimensions ``dims`` ((0, 1): x-y, seen from above; (0, 2): x-z, from
        the side, the table's height at the box's bottom)."""
        from matplotlib.patches import Rectangle

        i, j = dims
        x0, y0, x1, y1 = self.goal_low[i], self.goal_low[j], self.goal_high[i], self.goal_high[j]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="0.9", edgecolor="0.3", zorder=0))
        pad = 0.05
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(y0 - pad, y1 + pad)
        ax.set_aspect("equal")
