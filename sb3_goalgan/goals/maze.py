"""Continuous goals for Gymnasium-Robotics' PointMaze (v3) and AntMaze (v4/v5), as in Goal GAN's maze tasks.

``MazeEnv.reset(options={"goal_cell": ..., "reset_cell": ...})`` only takes *cells* and then adds uniform noise
of ``+-0.25 * maze_size_scaling``, so an arbitrary continuous goal is written into the unwrapped env after the
reset. That is enough for the whole episode because ``step()`` computes reward, termination and
``info["success"]`` from ``self.goal`` (not from the observation), and ``update_goal`` only replaces the goal when
``continuing_task and reset_target`` -- which this adapter refuses.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sb3_goalgan.goals.base import GoalAdapter, _check_n, rewrap_observation


class MazeGrid:
    """A Gymnasium-Robotics maze layout as a grid of cells: which cells are free, and cell <-> ``(x, y)``.

    The convention of ``Maze.cell_rowcol_to_xy``: the map centre is the origin, columns go right in x and rows
    go down in y. Cells are free unless exactly ``1`` (``"r"``, ``"g"``, ``"c"`` and ``0`` are all open floor).
    The one place this geometry lives (the goal adapter and the scripted maze expert both use it).

    :param maze_map: rows of cells, as ``Maze.maze_map``
    :param scaling: side of one cell (``maze_size_scaling``)
    """

    def __init__(self, maze_map: list[list[int | str]], scaling: float) -> None:
        self.walls = np.array([[cell == 1 for cell in row] for row in maze_map], dtype=bool)
        self.scaling = float(scaling)
        self.n_rows, self.n_cols = self.walls.shape
        self.x_center = self.n_cols / 2 * self.scaling
        self.y_center = self.n_rows / 2 * self.scaling

    def cell_center(self, cell: np.ndarray | tuple[int, int]) -> np.ndarray:
        """``(x, y)`` of a cell's centre."""
        row, col = cell
        return np.array([(col + 0.5) * self.scaling - self.x_center, self.y_center - (row + 0.5) * self.scaling])

    def cells_of(self, points: np.ndarray) -> np.ndarray:
        """Integer ``(row, col)`` of each point, shape ``(n, 2)`` (may lie outside the map)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        rows = np.floor((self.y_center - points[:, 1]) / self.scaling).astype(np.int64)
        cols = np.floor((points[:, 0] + self.x_center) / self.scaling).astype(np.int64)
        return np.stack([rows, cols], axis=1)

    def is_free(self, cell: tuple[int, int]) -> bool:
        """Whether ``(row, col)`` is inside the map and not a wall."""
        row, col = cell
        return 0 <= row < self.n_rows and 0 <= col < self.n_cols and not self.walls[row, col]

    def free_mask(self, points: np.ndarray) -> np.ndarray:
        """Per point (finite, shape ``(n, 2)``): whether it lies in a free cell of the map."""
        cells = self.cells_of(points)
        rows, cols = cells[:, 0], cells[:, 1]
        inside = (rows >= 0) & (rows < self.n_rows) & (cols >= 0) & (cols < self.n_cols)
        free = np.zeros(len(cells), dtype=bool)
        free[inside] = ~self.walls[rows[inside], cols[inside]]
        return free

#: Success radius hard-coded in Gymnasium-Robotics' ``MazeEnv`` (``compute_reward``, ``compute_terminated``).
MAZE_DISTANCE_THRESHOLD = 0.45


class MazeAdapter(GoalAdapter):
    """Goal adapter for ``PointMaze_*`` and ``AntMaze_*`` envs (any maze map).

    Goal space: the bounding box of the free cells. Feasible: inside a free (non-wall) cell. The coverage grid
    (:meth:`feasible_goals`) has ``cell_grid x cell_grid`` goals per free cell, evenly spaced at the centres of a
    regular sub-grid -- 16 per cell by default, i.e. 112 goals on the 7-cell U-maze, as the original Goal GAN
    evaluation (Florensa et al., 2018).

    :param env: a maze env (wrapped or not); only its ``unwrapped`` maze description is read
    :param start_cell: fixed start cell ``(row, col)``, ``"first_free"`` for the first free cell in row-major order
        (the U-maze's top-left end, the paper's start), or ``None`` to keep the env's own random start cell
    :param start_pos: fixed continuous start ``(x, y)``, placed exactly (takes precedence over ``start_cell``)
    :param start_noise: keep the env's own uniform start noise (``+-0.25 * maze_size_scaling``) around
        ``start_cell``'s centre; ``False`` puts the agent exactly at the centre
    :param cell_grid: goals per cell side in :meth:`feasible_goals`
    """

    def __init__(
        self,
        env: gym.Env,
        start_cell: tuple[int, int] | str | None = None,
        start_pos: np.ndarray | None = None,
        start_noise: bool = True,
        cell_grid: int = 4,
    ) -> None:
        unwrapped = env.unwrapped
        if not hasattr(unwrapped, "maze") or not hasattr(unwrapped, "update_target_site_pos"):
            raise ValueError(f"MazeAdapter needs a Gymnasium-Robotics maze env, got {type(unwrapped).__name__}")
        if getattr(unwrapped, "continuing_task", False) and getattr(unwrapped, "reset_target", False):
            # MazeEnv.update_goal would silently replace our goal by a random cell as soon as it is reached.
            raise ValueError(
                f"{type(unwrapped).__name__} has continuing_task=True and reset_target=True: the env re-samples the "
                "goal when it is reached, so a set goal would not last the episode; make it with reset_target=False"
            )
        maze = unwrapped.maze
        self.maze_map = [list(row) for row in maze.maze_map]
        self.grid = MazeGrid(self.maze_map, maze.maze_size_scaling)
        self.scaling, self.walls = self.grid.scaling, self.grid.walls
        self.free_cells = np.argwhere(~self.walls)  # (n_free, 2) of (row, col), row-major order
        if len(self.free_cells) == 0:
            raise ValueError(f"{type(unwrapped).__name__}'s maze has no free cell")
        self.free_centers = np.array([self.cell_center(cell) for cell in self.free_cells])

        half = self.scaling / 2
        # maze_size_scaling <= 0 (or inf) would give an empty or infinite box: checked where the bounds enter.
        self._set_goal_bounds(
            self.free_centers.min(axis=0) - half, self.free_centers.max(axis=0) + half,
            source=f"free cells of the maze, maze_size_scaling={self.scaling}",
        )
        self.distance_threshold = MAZE_DISTANCE_THRESHOLD
        if isinstance(cell_grid, bool) or not isinstance(cell_grid, (int, np.integer)) or cell_grid < 1:
            raise ValueError(f"MazeAdapter: cell_grid must be an int >= 1 (goals per cell side), got {cell_grid!r}")
        self.cell_grid = int(cell_grid)

        if isinstance(start_cell, str):
            if start_cell != "first_free":
                raise ValueError(f"start_cell must be (row, col), 'first_free' or None, got {start_cell!r}")
            start_cell = (int(self.free_cells[0][0]), int(self.free_cells[0][1]))
        if start_cell is not None:
            start_cell = (int(start_cell[0]), int(start_cell[1]))
            if not self.grid.is_free(start_cell):
                raise ValueError(f"start_cell {start_cell} is a wall or outside the maze")
        self.start_cell: tuple[int, int] | None = start_cell
        self.start_pos = None if start_pos is None else np.asarray(start_pos, dtype=np.float64).reshape(2)
        if self.start_pos is not None and not self.is_feasible(self.start_pos[None])[0]:
            raise ValueError(f"start_pos {self.start_pos} is not inside a free cell")
        self.start_noise = bool(start_noise)

    # --- geometry ------------------------------------------------------------------------------------------------
    def cell_center(self, cell: np.ndarray | tuple[int, int]) -> np.ndarray:
        """``(x, y)`` of a cell's centre (:meth:`MazeGrid.cell_center`)."""
        return self.grid.cell_center(cell)

    def cells_of(self, points: np.ndarray) -> np.ndarray:
        """Integer ``(row, col)`` of each point (:meth:`MazeGrid.cells_of`)."""
        return self.grid.cells_of(points)

    def is_feasible(self, goals: np.ndarray) -> np.ndarray:
        goals = self.check_goals(goals, owner="MazeAdapter.is_feasible", finite=False, dtype=np.float64)
        finite = np.isfinite(goals).all(axis=1)  # NaN / inf goals are infeasible, not an error
        return finite & self.grid.free_mask(np.where(finite[:, None], goals, 0.0))

    def feasible_goals(self) -> np.ndarray:
        # Centres of a cell_grid x cell_grid sub-grid: never on a cell border, so never ambiguous between a
        # free cell and a neighbouring wall.
        offsets = ((np.arange(self.cell_grid) + 0.5) / self.cell_grid - 0.5) * self.scaling
        dx, dy = np.meshgrid(offsets, offsets, indexing="xy")
        sub = np.stack([dx.ravel(), dy.ravel()], axis=1)
        return (self.free_centers[:, None, :] + sub[None]).reshape(-1, 2).astype(np.float32)

    def sample_feasible(self, rng: np.random.Generator, n: int) -> np.ndarray:
        n = _check_n(n, "MazeAdapter.sample_feasible")
        # All cells have the same area, so "uniform over free space" = uniform cell, then uniform inside it.
        idx = rng.integers(len(self.free_centers), size=n)
        noise = rng.uniform(-self.scaling / 2, self.scaling / 2, size=(n, 2))
        return (self.free_centers[idx] + noise).astype(np.float32)

    # --- goal setting --------------------------------------------------------------------------------------------
    def reset_to_goal(
        self, env: gym.Env, goal: np.ndarray, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        goal = self._check_goal(goal)
        reset_options: dict[str, Any] = dict(options or {})
        if self.is_feasible(goal[None])[0]:
            # Asking for the goal's own cell is not for the goal (overwritten below) but for the start: with a random
            # start, MazeEnv.generate_reset_pos avoids cells within 0.5 * scaling of the env's goal, so the agent
            # does not start on top of ours. (A wall cell can't be requested: the env asserts.)
            reset_options.setdefault("goal_cell", self.cells_of(goal)[0])
        if self.start_cell is not None:
            reset_options.setdefault("reset_cell", np.array(self.start_cell))
        # Reset through the *outer* env: TimeLimit's step counter and OrderEnforcing's flag must be reset too.
        obs, info = env.reset(seed=seed, options=reset_options)

        unwrapped = env.unwrapped
        unwrapped.goal = goal.copy()
        unwrapped.update_target_site_pos()
        agent_env = self._agent_env(unwrapped)
        start = self.start_pos
        if start is None and self.start_cell is not None and not self.start_noise:
            start = self.cell_center(self.start_cell)
        if start is not None:
            qpos, qvel = agent_env.data.qpos.copy(), agent_env.data.qvel.copy()
            qpos[:2] = start
            agent_env.set_state(qpos, qvel)  # runs mj_forward, so positions / sites are consistent
            unwrapped.reset_pos = np.array(start, dtype=np.float64)

        agent_obs = agent_env._get_obs()
        if isinstance(agent_obs, tuple):  # PointEnv._get_obs returns (obs, info), AntEnv's only obs
            agent_obs = agent_obs[0]
        raw_obs = unwrapped._get_obs(agent_obs)
        info = dict(info)
        # The env's reset info judged success against the goal it sampled itself.
        achieved = np.asarray(raw_obs["achieved_goal"])
        info["success"] = bool(np.linalg.norm(achieved - goal) <= self.distance_threshold)
        if start is not None and "x_position" in info:  # AntEnv's reset info describes the pre-move position
            info["x_position"], info["y_position"] = float(achieved[0]), float(achieved[1])
            info["distance_from_origin"] = float(np.linalg.norm(achieved))
        return rewrap_observation(env, raw_obs), info

    @staticmethod
    def _agent_env(unwrapped: gym.Env) -> Any:
        for name in ("point_env", "ant_env"):
            if hasattr(unwrapped, name):
                return getattr(unwrapped, name)
        raise ValueError(f"{type(unwrapped).__name__}: unknown maze agent (expected point_env or ant_env)")

    # --- plotting ------------------------------------------------------------------------------------------------
    def draw(self, ax: Any, dims: tuple[int, int] = (0, 1)) -> None:
        from matplotlib.patches import Rectangle

        s = self.scaling
        for row, col in np.argwhere(self.walls):
            x, y = self.cell_center((row, col))
            ax.add_patch(Rectangle((x - s / 2, y - s / 2), s, s, facecolor="0.35", edgecolor="none", zorder=0))
        grid = self.grid
        ax.set_xlim(-grid.x_center, grid.n_cols * s - grid.x_center)
        ax.set_ylim(grid.y_center - grid.n_rows * s, grid.y_center)
        ax.set_aspect("equal")
