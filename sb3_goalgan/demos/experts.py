"""Scripted experts for the goal-conditioned envs of Gymnasium-Robotics.

Every expert is a callable ``expert(obs) -> action`` that reads the Dict observation only
(``observation`` / ``achieved_goal`` / ``desired_goal``). What it needs to know about the env
beyond the observation (the maze layout, the action bounds) is copied at construction, so an
expert keeps working when another component (e.g. a goal adapter) rewrites the goal mid-run:
the goal is always read from ``obs["desired_goal"]``.

The experts are *stateless feedback policies*: each decision is a function of the current
observation. That makes them robust to the perturbations of :class:`NoisyExpert` (a random
action does not desynchronise a phase counter, the next step simply re-plans) and lets them
label arbitrary states (e.g. relabelling a replay buffer with expert actions).

Fetch observation layout (``gymnasium_robotics/envs/fetch/fetch_env.py``)::

    obs[0:3] grip_pos, obs[3:6] object_pos, obs[6:9] object_pos - grip_pos, obs[9:11] finger
    positions, obs[11:14] object rotation, ... (Reach: obs[0:3] grip_pos, obs[3:5] fingers, ...)

Fetch action: ``[dx, dy, dz, gripper]`` in ``[-1, 1]``; the env scales ``dx..dz`` by 0.05 m
(mocap displacement per step) and ``gripper > 0`` opens the fingers.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_goalgan.goals.maze import MazeGrid

ObsDict = dict[str, np.ndarray]

# Displacement (m) that maps to a full-scale Fetch action: the env moves the mocap by at most
# 0.05 m per step, so a gain of 1 / 0.05 would be exact but overshoots because the arm lags the
# mocap; 1 / 0.1 (= 10) saturates only for errors above 10 cm and converges without ringing.
FETCH_GAIN = 10.0
GRIPPER_OPEN = 1.0
GRIPPER_CLOSED = -1.0


class Expert(ABC):
    """A scripted policy mapping a Dict observation to an action inside ``action_space``."""

    def __init__(self, action_space: spaces.Box) -> None:
        self.action_space = action_space

    @abstractmethod
    def __call__(self, obs: ObsDict) -> np.ndarray:
        """The expert action for one (unbatched) Dict observation."""

    def reset(self) -> None:  # noqa: B027 (an optional hook, not abstract: most experts keep no state)
        """Called at the start of each episode (the built-in experts keep no episode state)."""

    def _clip(self, action: np.ndarray) -> np.ndarray:
        return np.clip(action, self.action_space.low, self.action_space.high).astype(self.action_space.dtype)


class FetchReachExpert(Expert):
    """Moves the gripper straight to the goal (``FetchReach``: the achieved goal is ``grip_pos``)."""

    def __call__(self, obs: ObsDict) -> np.ndarray:
        grip = obs["observation"][0:3]
        move = FETCH_GAIN * (obs["desired_goal"] - grip)
        return self._clip(np.concatenate([move, [0.0]]))


class FetchPickAndPlaceExpert(Expert):
    """Grasp the block from above, then carry it to the goal and hold it there.

    The phase is read off the observation at every step (no counter):

    1. not holding and not above the block: go to a point ``hover_height`` above it, gripper open;
    2. above it: descend onto the block's centre, still open;
    3. fingers around the block: close;
    4. holding (block between the fingertips and fingers closed on it): move the *block* to the goal.

    :param action_space: the env's action space
    :param hover_height: height (m) above the block from which the gripper descends
    :param align_tol: horizontal distance (m) to the block under which the gripper may descend
    :param grasp_tol: height (m) of the grip site above the block centre under which it closes
    """

    # Each finger reads ~0.05 fully open, ~0 fully closed and ~0.025 around the 5 cm block, so a
    # total finger opening in (0.03, 0.065) with the block between the fingertips means "held".
    HELD_WIDTH = (0.03, 0.065)

    def __init__(
        self,
        action_space: spaces.Box,
        hover_height: float = 0.05,
        align_tol: float = 0.02,
        grasp_tol: float = 0.01,
    ) -> None:
        super().__init__(action_space)
        self.hover_height = hover_height
        self.align_tol = align_tol
        self.grasp_tol = grasp_tol

    def __call__(self, obs: ObsDict) -> np.ndarray:
        o = obs["observation"]
        grip, block, fingers = o[0:3], o[3:6], o[9:11]
        goal = obs["desired_goal"]
        rel = block - grip
        xy_dist = float(np.linalg.norm(rel[:2]))
        width = float(fingers.sum())
        held = xy_dist < 0.02 and abs(rel[2]) < 0.02 and self.HELD_WIDTH[0] < width < self.HELD_WIDTH[1]

        if held:
            # Steer the block, not the gripper: the block sits a little off the grip site.
            move, gripper = FETCH_GAIN * (goal - block), GRIPPER_CLOSED
        elif xy_dist > self.align_tol:
            target = block + np.array([0.0, 0.0, self.hover_height])
            if grip[2] < block[2] + 0.5 * self.hover_height and xy_dist < 0.05:
                # Low and beside the block (a failed grasp pushed it away): rise before moving
                # sideways, or the fingers knock the block further.
                target = np.array([grip[0], grip[1], target[2]])
            move, gripper = FETCH_GAIN * (target - grip), GRIPPER_OPEN
        elif rel[2] < -self.grasp_tol:
            # Above the block and aligned: descend, correcting the horizontal error on the way.
            move, gripper = FETCH_GAIN * rel, GRIPPER_OPEN
        else:
            move, gripper = FETCH_GAIN * rel, GRIPPER_CLOSED
        return self._clip(np.concatenate([move, [gripper]]))


class FetchPushExpert(Expert):
    """Push the block along the line from the block to the goal (``FetchPush``: the gripper is blocked).

    The gripper goes (lifted, if it is beside or in front of the block) to a point behind the block
    on the far side from the goal, descends to the block's height and pushes towards the goal,
    steering back onto the block-goal line as it goes; if the block drifts too far off the line,
    it re-aligns.

    :param action_space: the env's action space
    :param standoff: distance (m) behind the block's centre where the gripper starts pushing
    :param hover_height: height (m) above the block's centre for travelling over it: the fingers
        reach below the grip site, so less than ~6 cm knocks the block when passing over it
    :param push_speed: largest forward action while pushing (a fast push slides or tips the block)
    :param done_tol: block-goal distance (m) under which the expert stops
    """

    def __init__(
        self,
        action_space: spaces.Box,
        standoff: float = 0.06,
        hover_height: float = 0.07,
        push_speed: float = 0.5,
        done_tol: float = 0.015,
    ) -> None:
        super().__init__(action_space)
        self.standoff = standoff
        self.hover_height = hover_height
        self.push_speed = push_speed
        self.done_tol = done_tol

    def __call__(self, obs: ObsDict) -> np.ndarray:
        o = obs["observation"]
        grip, block = o[0:3], o[3:6]
        goal = obs["desired_goal"]
        to_goal = goal[:2] - block[:2]
        dist = float(np.linalg.norm(to_goal))
        if dist < self.done_tol:
            # Well inside the success radius (0.05 m): stop rather than chase a direction that
            # becomes ill-defined as the block reaches the goal.
            return self._clip(np.zeros(4))
        direction = to_goal / dist
        offset = grip[:2] - block[:2]
        along = float(offset @ direction)  # < 0: the gripper is behind the block
        perp = offset - along * direction
        lateral = float(np.linalg.norm(perp))
        behind = block[:2] - direction * self.standoff
        # Pushing above the block's centre tips it over, so "low" is within 1.5 cm of the centre.
        low = grip[2] < block[2] + 0.015
        z_move = FETCH_GAIN * (block[2] - grip[2])

        if low and along < -0.035 and lateral < 0.02:
            # Behind the block and on the line: push forward, slowing down near the goal so the
            # block does not slide past it, and steer the gripper back onto the line.
            forward = min(self.push_speed, FETCH_GAIN * dist)
            xy_move = forward * direction - FETCH_GAIN * perp
            move = np.array([*xy_move, z_move])
        elif low and along < -0.035:
            # Behind the block but off the line: slide sideways at pushing height (clear of the block).
            move = np.array([*(FETCH_GAIN * (behind - grip[:2])), z_move])
        elif float(np.linalg.norm(grip[:2] - behind)) < 0.02:
            # Above the pushing point: descend, correcting the horizontal error on the way.
            move = np.array([*(FETCH_GAIN * (behind - grip[:2])), 2.0 * z_move])
        elif grip[2] < block[2] + 0.6 * self.hover_height:
            # Low beside or in front of the block (the start pose is level with it): lift first,
            # moving sideways would push it the wrong way.
            move = np.array([0.0, 0.0, FETCH_GAIN * (block[2] + self.hover_height - grip[2])])
        else:
            move = FETCH_GAIN * (np.array([*behind, block[2] + self.hover_height]) - grip)
        return self._clip(np.concatenate([move, [0.0]]))


class PointMazeExpert(Expert):
    """Shortest path over the maze cells, then a PD controller on the point mass.

    A breadth-first search from the goal's cell gives every free cell its distance to the goal
    (cached per goal cell). Each step the expert takes the shortest cell path from the current cell,
    aims at the farthest cell centre of that path still in straight line of sight (so it does not
    stop at every cell on a corridor), and at the continuous goal once the goal is in sight.

    :param maze_map: the maze layout, rows of cells, ``1`` for a wall (anything else is free)
    :param maze_size_scaling: side (m) of one cell
    :param action_space: the env's action space (a force per axis)
    :param kp: proportional gain (action per metre of error)
    :param kd: derivative gain (action per m/s of velocity)
    :param clearance: margin (m) kept from the walls in the line-of-sight test (ball radius + slack)
    :param lookahead: how many cells ahead along the path the expert may aim
    """

    def __init__(
        self,
        maze_map: list[list[int | str]],
        maze_size_scaling: float,
        action_space: spaces.Box,
        kp: float = 5.0,
        kd: float = 1.0,
        clearance: float = 0.2,
        lookahead: int = 4,
    ) -> None:
        super().__init__(action_space)
        self.grid = MazeGrid(maze_map, maze_size_scaling)
        self.kp, self.kd = kp, kd
        self.clearance = clearance
        self.lookahead = lookahead
        self._distance_cache: dict[tuple[int, int], np.ndarray] = {}

    @classmethod
    def from_env(cls, env: gym.Env, **kwargs) -> PointMazeExpert:
        """Read the layout from ``env.unwrapped.maze``.

        :param env: a PointMaze env (wrapped or not)
        :param kwargs: forwarded to the constructor
        """
        maze = env.unwrapped.maze
        return cls(maze.maze_map, maze.maze_size_scaling, env.action_space, **kwargs)

    def cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        """The cell of ``xy``, clipped to the map."""
        row, col = self.grid.cells_of(xy)[0]
        return int(np.clip(row, 0, self.grid.n_rows - 1)), int(np.clip(col, 0, self.grid.n_cols - 1))

    def cell_center(self, cell: tuple[int, int]) -> np.ndarray:
        return self.grid.cell_center(cell)

    def _neighbours(self, cell: tuple[int, int]) -> list[tuple[int, int]]:
        row, col = cell
        out = []
        for d_row, d_col in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            r, c = row + d_row, col + d_col
            if self.grid.is_free((r, c)):
                out.append((r, c))
        return out

    def distances_to(self, goal_cell: tuple[int, int]) -> np.ndarray:
        """BFS distance (in cells) of every cell to ``goal_cell``; ``-1`` for walls and unreachable cells."""
        if goal_cell not in self._distance_cache:
            dist = np.full(self.grid.walls.shape, -1, dtype=np.int64)
            dist[goal_cell] = 0
            queue = deque([goal_cell])
            while queue:
                cell = queue.popleft()
                for nxt in self._neighbours(cell):
                    if dist[nxt] < 0:
                        dist[nxt] = dist[cell] + 1
                        queue.append(nxt)
            self._distance_cache[goal_cell] = dist
        return self._distance_cache[goal_cell]

    def path(self, start_cell: tuple[int, int], goal_cell: tuple[int, int]) -> list[tuple[int, int]]:
        """A shortest cell path ``[start_cell, ..., goal_cell]`` (just ``[start_cell]`` if unreachable)."""
        dist = self.distances_to(goal_cell)
        path = [start_cell]
        if dist[start_cell] < 0:
            return path
        while path[-1] != goal_cell:
            # Ties are broken by the fixed neighbour order, so the path is deterministic.
            path.append(min(self._neighbours(path[-1]), key=lambda c: dist[c] if dist[c] >= 0 else np.inf))
        return path

    def _all_free(self, xy: np.ndarray) -> bool:
        return bool(self.grid.free_mask(xy).all())

    def in_sight(self, start: np.ndarray, end: np.ndarray) -> bool:
        """Whether a ball of radius ``clearance`` can travel in a straight line from ``start`` to ``end``."""
        length = float(np.linalg.norm(end - start))
        # Samples closer than the clearance, each checked at its centre and at the corners of a
        # square of half-diagonal ``clearance``, cannot jump over a wall cell.
        n_samples = max(2, int(np.ceil(length / (0.25 * self.clearance))) + 1)
        offsets = self.clearance * np.array([[0, 0], [1, 1], [1, -1], [-1, 1], [-1, -1]]) / np.sqrt(2)
        points = start + np.linspace(0.0, 1.0, n_samples)[:, None] * (end - start)
        return self._all_free((points[:, None, :] + offsets[None]).reshape(-1, 2))

    def waypoint(self, position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The point the controller steers to from ``position`` on the way to ``goal``."""
        cells = self.path(self.cell_of(position), self.cell_of(goal))
        waypoints = [self.cell_center(c) for c in cells[1:-1]] + [goal]
        # The next cell centre is always reachable in a straight line from anywhere in the current
        # cell (the two cells form a rectangle), so it is the fallback when nothing farther is in sight.
        target = waypoints[0]
        for candidate in waypoints[: self.lookahead + 1][::-1]:
            if self.in_sight(position, candidate):
                target = candidate
                break
        return target

    def __call__(self, obs: ObsDict) -> np.ndarray:
        o = obs["observation"]
        position, velocity = o[0:2], o[2:4]
        target = self.waypoint(position, obs["desired_goal"])
        return self._clip(self.kp * (target - position) - self.kd * velocity)


class NoisyExpert(Expert):
    """A sub-optimal version of an expert: Gaussian action noise, then ε-random actions.

    With probability ``epsilon`` the action is uniform in the action bounds; otherwise it is the
    expert's action plus ``N(0, noise_std^2)`` per dimension, clipped to the bounds.

    :param expert: the expert to perturb
    :param action_space: bounds for clipping and for the uniform actions
    :param noise_std: standard deviation of the Gaussian noise, in action units
    :param epsilon: probability of a uniform random action
    :param seed: seed of the perturbation RNG (ignored when ``rng`` is given)
    :param rng: the RNG to draw the perturbations from
    """

    def __init__(
        self,
        expert: Callable[[ObsDict], np.ndarray],
        action_space: spaces.Box,
        noise_std: float = 0.0,
        epsilon: float = 0.0,
        seed: int | None = 0,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(action_space)
        if noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        self.expert = expert
        self.noise_std = float(noise_std)
        self.epsilon = float(epsilon)
        self.rng = rng if rng is not None else np.random.default_rng(seed)

    def reset(self) -> None:
        if isinstance(self.expert, Expert):
            self.expert.reset()

    def __call__(self, obs: ObsDict) -> np.ndarray:
        action = np.asarray(self.expert(obs), dtype=np.float64)
        # Draw both numbers every step so the RNG stream (hence a seeded run) does not depend on
        # which branch was taken.
        explore = self.rng.random() < self.epsilon
        noise = self.rng.normal(0.0, 1.0, size=action.shape) * self.noise_std
        if explore:
            return self.rng.uniform(self.action_space.low, self.action_space.high).astype(self.action_space.dtype)
        return self._clip(action + noise)


def _fetch_classes() -> dict[str, type[Expert]]:
    # Keyed by the unwrapped class name (the MuJoCo and mujoco-py variants share the suffix) so
    # that dense-reward variants and envs made with extra kwargs dispatch the same way.
    return {
        "FetchPickAndPlaceEnv": FetchPickAndPlaceExpert,
        "FetchPushEnv": FetchPushExpert,
        "FetchReachEnv": FetchReachExpert,
    }


# Env-id prefixes, the fallback when the unwrapped class is not recognised (e.g. a re-implementation).
_ID_PREFIXES: dict[str, str] = {
    "FetchPickAndPlace": "FetchPickAndPlaceEnv",
    "FetchPush": "FetchPushEnv",
    "FetchReach": "FetchReachEnv",
    "PointMaze": "PointMazeEnv",
}


def _expert_kind(env: gym.Env) -> str | None:
    unwrapped = env.unwrapped
    for cls in type(unwrapped).__mro__:
        for kind in (*_fetch_classes(), "PointMazeEnv"):
            if cls.__name__ in (kind, f"Mujoco{kind}", f"MujocoPy{kind}"):
                return kind
    env_id = env.spec.id if env.spec is not None else ""
    for prefix, kind in _ID_PREFIXES.items():
        if env_id.split("/")[-1].startswith(prefix):
            return kind
    return None


def supported_envs() -> list[str]:
    """Env families that :func:`make_expert` has a scripted expert for."""
    return sorted(_ID_PREFIXES)


#: Perturbations of :func:`make_expert` chosen for a success rate of about 0.5, for benchmarks that need a
#: sub-optimal expert (the calibration runs: benchmarks/results/goalgail/README.md, "Notes moved from
#: docstrings"). The success falls steeply with ``noise_std``, since a noisy gripper command drops the block.
HALF_SUCCESS_PERTURBATION: dict[str, dict[str, float]] = {
    "FetchPickAndPlace": {"noise_std": 0.35},
}


def make_half_success_expert(env: gym.Env, seed: int | None = 0, rng: np.random.Generator | None = None) -> Expert:
    """The expert of ``env`` perturbed to succeed about half of the time (see :data:`HALF_SUCCESS_PERTURBATION`).

    :param env: an env of a family listed in :data:`HALF_SUCCESS_PERTURBATION`
    :param seed: seed of the perturbation RNG (ignored when ``rng`` is given)
    :param rng: the RNG to draw perturbations from
    :raises ValueError: if no such perturbation was measured for this env
    """
    kind = _expert_kind(env)
    family = next((prefix for prefix, k in _ID_PREFIXES.items() if k == kind), None)
    if family not in HALF_SUCCESS_PERTURBATION:
        raise ValueError(
            f"no measured half-success perturbation for {family or type(env.unwrapped).__name__}; "
            f"measured for: {', '.join(HALF_SUCCESS_PERTURBATION)}"
        )
    return make_expert(env, seed=seed, rng=rng, **HALF_SUCCESS_PERTURBATION[family])


def make_expert(
    env: gym.Env,
    noise_std: float = 0.0,
    epsilon: float = 0.0,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    **expert_kwargs,
) -> Expert:
    """The scripted expert for ``env``, optionally perturbed (see :class:`NoisyExpert`).

    :param env: a FetchPickAndPlace, FetchPush, FetchReach or PointMaze env (wrapped or not)
    :param noise_std: standard deviation of the Gaussian action noise (0: none)
    :param epsilon: probability of a uniform random action (0: none)
    :param seed: seed of the perturbation RNG (ignored when ``rng`` is given)
    :param rng: the RNG to draw perturbations from
    :param expert_kwargs: forwarded to the expert's constructor (gains, tolerances)
    :raises ValueError: if no scripted expert exists for this env
    """
    if not isinstance(env.action_space, spaces.Box):
        raise ValueError(f"scripted experts need a Box action space, got {env.action_space}")
    kind = _expert_kind(env)
    if kind is None:
        name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
        raise ValueError(f"no scripted expert for env {name!r}; experts exist for: {', '.join(supported_envs())}")
    if kind == "PointMazeEnv":
        expert: Expert = PointMazeExpert.from_env(env, **expert_kwargs)
    else:
        expert = _fetch_classes()[kind](env.action_space, **expert_kwargs)
    if noise_std > 0 or epsilon > 0:
        return NoisyExpert(expert, env.action_space, noise_std=noise_std, epsilon=epsilon, seed=seed, rng=rng)
    return expert
