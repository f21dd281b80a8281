"""A buffer of past GOID goals, replayed so the policy does not forget (Florensa et al. 2018, Sec. 4.3)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_goalgan.goals.base import check_goals


class GoalBuffer:
    """Stores goals, accepting a new one only if it is farther than ``coll_eps`` from every stored goal.

    :param goal_dim: dimension of a goal
    :param coll_eps: minimum Euclidean distance between stored goals (de-duplication)
    :param max_size: capacity; once full, a uniformly chosen stored goal is overwritten
    :param seed: seeds sampling and overwriting
    """

    def __init__(self, goal_dim: int, coll_eps: float = 0.3, max_size: int = 100_000, seed: int | None = None):
        if coll_eps < 0:
            raise ValueError(f"coll_eps must be >= 0, got {coll_eps}")
        if goal_dim < 1 or max_size < 1:
            raise ValueError(f"GoalBuffer: goal_dim and max_size must be >= 1, got {goal_dim} and {max_size}")
        self.goal_dim = goal_dim
        self.coll_eps = coll_eps
        self.max_size = max_size
        self.goals = np.zeros((0, goal_dim), dtype=np.float32)
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.goals)

    def add(self, goals: np.ndarray) -> int:
        """Add goals one by one (so near-duplicates within ``goals`` are also rejected).

        :return: number of goals accepted
        :raises ValueError: goals not of shape ``(n, goal_dim)`` or not finite (a NaN goal would be replayed forever)
        """
        goals = check_goals(goals, self.goal_dim, owner="GoalBuffer.add")
        accepted = 0
        for goal in goals:
            if len(self.goals) and np.min(np.linalg.norm(self.goals - goal, axis=1)) <= self.coll_eps:
                continue
            if len(self.goals) < self.max_size:
                self.goals = np.vstack([self.goals, goal[None]])
            else:
                self.goals[self.rng.integers(self.max_size)] = goal
            accepted += 1
        return accepted

    def sample(self, n: int) -> np.ndarray:
        """``n`` stored goals drawn uniformly with replacement (empty array if the buffer is empty)."""
        if len(self.goals) == 0 or n <= 0:
            return np.zeros((0, self.goal_dim), dtype=np.float32)
        return self.goals[self.rng.integers(len(self.goals), size=n)].copy()

    def state_dict(self) -> dict[str, Any]:
        return {"goals": self.goals.copy(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        goals = check_goals(state["goals"], self.goal_dim, name="state['goals']", owner="GoalBuffer.load_state_dict")
        self.goals = goals.copy()
        self.rng.bit_generator.state = state["rng"]
