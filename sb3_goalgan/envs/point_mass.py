"""N-dim point mass with a low-dimensional feasible region, from Goal GAN (Florensa et al., ICML 2018, Sec. 5.3).

The goal space is the box ``[-5, 5]^N`` but the agent can only ever be inside the slab
``[-1, 1] x [-5, 5] x [-0.3, 0.3]^(N-2)``, so the fraction of feasible goals shrinks geometrically with ``N``
(2-D: 20 %, 6-D: 20 % * 0.06^4 ~ 3e-6). A curriculum that samples goals uniformly wastes almost all its
episodes on unreachable goals; Goal GAN should concentrate on the slab.

Dynamics (a deliberate simplification; the goal-space geometry, not the control problem, is what this
benchmark tests): the point is *position controlled*. The action ``a`` in ``[-1, 1]^N`` (SB3's preferred
normalised range) is a displacement of ``max_step * a`` (default ``|dx_i| <= 0.2`` per step), and the new
position is clipped to the feasible slab: the point slides along the slab's faces, as the paper's point mass
is confined to it. Without velocity the observation is just the position, the optimal policy is a straight
line, and a step is a handful of numpy ops, so coverage over all grid goals can be computed in one batch.

Horizon: the farthest feasible goal from the start (the origin) is 5 away along dim 1, i.e. at least
``5 / 0.2 = 25`` steps. The registered ids use ``max_episode_steps=100``: a 4x slack that leaves room for
exploration with a stochastic policy while keeping the sparse-reward credit assignment short.

Success radius: ``epsilon = 0.3 * sqrt(N) / sqrt(2)`` (0.3 in 2-D), scaling with the dimension like the paper's
so that the same fraction of a unit-sided cube around the goal counts as "reached".
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def default_distance_threshold(n_dims: int) -> float:
    """Success radius of the N-dim point mass, ``0.3 * sqrt(N) / sqrt(2)`` (Florensa et al., 2018)."""
    return float(0.3 * np.sqrt(n_dims) / np.sqrt(2.0))


def in_box(points: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Per point (last axis: coordinates): whether it lies in the closed box ``[low, high]`` (NaN: outside). The
    point mass's feasibility test, shared by the env and its goal adapter."""
    points = np.asarray(points)
    return np.all((points >= low) & (points <= high), axis=-1)


def default_feasible_bounds(n_dims: int) -> tuple[np.ndarray, np.ndarray]:
    """The feasible slab ``[-1, 1] x [-5, 5] x [-0.3, 0.3]^(N-2)`` (first ``n_dims`` entries of it for N < 2)."""
    high = np.full(max(n_dims, 2), 0.3, dtype=np.float32)
    high[0], high[1] = 1.0, 5.0
    high = high[:n_dims]
    return -high, high


class PointMassEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Goal-conditioned, position-controlled point mass in ``N`` dimensions (Goal GAN, Sec. 5.3).

    Observation: ``{"observation": pos, "achieved_goal": pos, "desired_goal": goal}``, all ``float32`` of shape
    ``(N,)``. Reward (sparse, Fetch / HER convention): ``-(||pos - goal|| > epsilon)``, i.e. ``-1`` until reached,
    then ``0``. ``info["is_success"]`` is ``1.0`` iff ``||pos - goal|| <= epsilon``.

    Reset options (this env's own, so no adapter tricks are needed): ``{"goal": array}`` sets the goal exactly,
    ``{"start": array}`` sets the start (clipped to the feasible region); without them the goal is drawn from
    ``goal_sampling`` and the start is the origin.

    :param n_dims: dimension ``N`` of the state / goal space
    :param max_step: largest displacement per dimension and step (actions in ``[-1, 1]`` are scaled by it)
    :param distance_threshold: success radius; ``None`` for the paper's ``0.3 * sqrt(N) / sqrt(2)``
    :param goal_range: half-width of the goal-space box ``[-goal_range, goal_range]^N``
    :param feasible_low: lower corner of the region the point is confined to; ``None`` for the paper's slab
    :param feasible_high: upper corner of that region; ``None`` for the paper's slab
    :param continuing_task: if ``False`` (default) the episode terminates on success, as in the paper;
        if ``True`` it only ends at the time limit (as Gymnasium-Robotics' ``continuing_task=True``)
    :param goal_sampling: default goal distribution at reset: ``"uniform"`` over the goal box (the paper's uniform
        baseline) or ``"feasible"`` (uniform over the slab, the oracle)
    :param render_mode: ``None`` or ``"rgb_array"`` (a top view of the first two dimensions; SB3's
        ``make_vec_env`` asks for ``"rgb_array"`` by default)
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        n_dims: int = 2,
        max_step: float = 0.2,
        distance_threshold: float | None = None,
        goal_range: float = 5.0,
        feasible_low: np.ndarray | None = None,
        feasible_high: np.ndarray | None = None,
        continuing_task: bool = False,
        goal_sampling: str = "uniform",
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        if n_dims < 1:
            raise ValueError(f"n_dims must be >= 1, got {n_dims}")
        if goal_sampling not in ("uniform", "feasible"):
            raise ValueError(f"goal_sampling must be 'uniform' or 'feasible', got {goal_sampling!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"PointMassEnv renders only 'rgb_array', got render_mode={render_mode!r}")
        self.n_dims = int(n_dims)
        self.max_step = float(max_step)
        self.distance_threshold = (
            default_distance_threshold(self.n_dims) if distance_threshold is None else float(distance_threshold)
        )
        self.goal_low = np.full(self.n_dims, -goal_range, dtype=np.float32)
        self.goal_high = np.full(self.n_dims, goal_range, dtype=np.float32)
        default_low, default_high = default_feasible_bounds(self.n_dims)
        self.feasible_low = default_low if feasible_low is None else np.asarray(feasible_low, dtype=np.float32)
        self.feasible_high = default_high if feasible_high is None else np.asarray(feasible_high, dtype=np.float32)
        if self.feasible_low.shape != (self.n_dims,) or self.feasible_high.shape != (self.n_dims,):
            raise ValueError(f"feasible bounds must have shape ({self.n_dims},)")
        self.continuing_task = bool(continuing_task)
        self.goal_sampling = goal_sampling
        self.render_mode = render_mode

        box = spaces.Box(self.goal_low, self.goal_high, dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.n_dims,), dtype=np.float32)

        self.start = np.zeros(self.n_dims, dtype=np.float32)
        self.pos = self.start.copy()
        self.goal = np.zeros(self.n_dims, dtype=np.float32)

    # --- vectorised pieces, also used by the batched coverage evaluation ---------------------------------------
    def move(self, pos: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Next position(s): ``clip(pos + max_step * clip(action, -1, 1), feasible_low, feasible_high)``.

        Works on a single state ``(N,)`` or a batch ``(B, N)``.
        """
        step = self.max_step * np.minimum(np.maximum(action, -1.0), 1.0)
        return np.minimum(np.maximum(pos + step, self.feasible_low), self.feasible_high).astype(np.float32)

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """Sparse reward ``-(d > epsilon)``, vectorised over leading axes (the signature HER relabelling calls)."""
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(d > self.distance_threshold).astype(np.float32)

    def is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Bool array: ``||achieved - desired|| <= epsilon`` over the last axis."""
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return d <= self.distance_threshold

    def is_feasible(self, points: np.ndarray) -> np.ndarray:
        """Bool array: which points lie inside the feasible region."""
        return in_box(points, self.feasible_low, self.feasible_high)

    # --- gymnasium API -------------------------------------------------------------------------------------------
    def _get_obs(self) -> dict[str, np.ndarray]:
        return {"observation": self.pos.copy(), "achieved_goal": self.pos.copy(), "desired_goal": self.goal.copy()}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        if options.get("goal") is not None:
            goal = np.asarray(options["goal"], dtype=np.float32).reshape(-1)
            if goal.shape != (self.n_dims,):
                raise ValueError(f"goal must have shape ({self.n_dims},), got {goal.shape}")
            self.goal = goal.copy()
        elif self.goal_sampling == "feasible":
            self.goal = self.np_random.uniform(self.feasible_low, self.feasible_high).astype(np.float32)
        else:
            self.goal = self.np_random.uniform(self.goal_low, self.goal_high).astype(np.float32)
        start = self.start if options.get("start") is None else np.asarray(options["start"], dtype=np.float32)
        # Clip: a start outside the slab would be a state the dynamics can never produce.
        self.pos = np.minimum(np.maximum(start.reshape(-1), self.feasible_low), self.feasible_high).astype(np.float32)
        return self._get_obs(), {"is_success": float(self.is_success(self.pos, self.goal))}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        self.pos = self.move(self.pos, np.asarray(action, dtype=np.float32))
        # Scalar distance computed once: np.linalg.norm on a tiny vector is the slowest op here.
        diff = self.pos - self.goal
        success = bool(np.sqrt(np.dot(diff, diff)) <= self.distance_threshold)
        reward = 0.0 if success else -1.0
        terminated = success and not self.continuing_task
        return self._get_obs(), reward, terminated, False, {"is_success": float(success)}


def _render_top_view(env: PointMassEnv, size: int = 64) -> np.ndarray:
    """A ``size x size`` RGB top view of dims 0-1: feasible slab grey, agent blue, goal red."""
    img = np.full((size, size, 3), 255, dtype=np.uint8)
    r = float(env.goal_high[0])

    def px(v: np.ndarray) -> tuple[int, int]:
        col = int(np.clip((v[0] + r) / (2 * r) * (size - 1), 0, size - 1))
        row = int(np.clip((r - v[1]) / (2 * r) * (size - 1), 0, size - 1))
        return row, col

    (r0, c0), (r1, c1) = (
        px(np.array([env.feasible_low[0], env.feasible_high[1]])),
        px(np.array([env.feasible_high[0], env.feasible_low[1] if env.n_dims > 1 else -r])),
    )
    img[r0 : r1 + 1, c0 : c1 + 1] = 200
    for point, color in ((env.goal, (220, 30, 30)), (env.pos, (30, 30, 220))):
        row, col = px(np.resize(point, 2))
        img[max(row - 1, 0) : row + 2, max(col - 1, 0) : col + 2] = color
    return img


PointMassEnv.render = lambda self: _render_top_view(self) if self.render_mode == "rgb_array" else None  # type: ignore[method-assign]
