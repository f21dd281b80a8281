"""A goal-success model that costs no env steps: a kernel estimate over recent episode outcomes.

Goal GAN labels a goal GOID when its estimated success lies in [R_min, R_max] (Florensa et al. 2018, Sec. 4.1,
Eq. 3). Estimated per goal from the training episodes alone, a goal gets only a few attempts, so its estimate is
0, 1/2 or 1 and almost never inside the band; labelling rollouts fix that at a cost in env steps. This model pools
the outcomes of *nearby* goals instead: the success probability at ``g`` is the Nadaraya-Watson estimate

    p(g) = (sum_i w_i(g) y_i + alpha * p0) / (sum_i w_i(g) + alpha),   w_i(g) = c_i exp(-||z(g) - z(g_i)||^2 / 2h^2)

over the last ``max_records`` outcomes ``(g_i, y_i)`` (weight ``c_i``: 1 per episode, ``n`` for a success rate
measured over ``n`` rollouts), with goals normalised by the goal-space half-width (``z``), so that the bandwidth
``h`` is a fraction of the goal space in every dimension, as is the curriculum's goal noise. Why a kernel estimate
rather than a classifier: it is calibrated by construction where the data are dense (a local average of
outcomes), needs no training loop or learning rate, forgets by its window as the policy changes, and says how much
evidence it has (the support ``sum_i w_i(g)``), which is what tells a goal nobody tried from a too-hard one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_goalgan.goals.base import check_bounds, check_goals


class KernelSuccessModel:
    """Gaussian-kernel (Nadaraya-Watson) estimate of the policy's success probability per goal.

    :param goal_low: lower bound of the goal space, shape ``(goal_dim,)``
    :param goal_high: upper bound of the goal space, shape ``(goal_dim,)``
    :param bandwidth: kernel width ``h`` in units of the goal-space half-width per dimension; about the scale over
        which the policy's success changes (the goal noise of the curriculum is of the same order)
    :param max_records: window of the most recent outcomes used (older ones are forgotten: the policy changes)
    :param prior_weight: pseudo-count ``alpha`` of the prior ``p0`` (shrinks estimates with little support)
    :param prior_mean: ``p0``, the success assumed where there is no evidence (0.5: undecided)
    :param min_support: :meth:`estimate` returns NaN where the kernel support is below this (nothing nearby tried)
    :param chunk_size: goals evaluated per batch in :meth:`predict` (bounds the memory of the distance matrix)
    """

    def __init__(
        self,
        goal_low: np.ndarray,
        goal_high: np.ndarray,
        bandwidth: float = 0.1,
        max_records: int = 5000,
        prior_weight: float = 1.0,
        prior_mean: float = 0.5,
        min_support: float = 0.1,
        chunk_size: int = 256,
    ):
        self.goal_low, self.goal_high = check_bounds(goal_low, goal_high, owner="KernelSuccessModel")
        if bandwidth <= 0 or max_records < 1 or prior_weight < 0 or min_support < 0 or chunk_size < 1:
            raise ValueError(
                "KernelSuccessModel: need bandwidth > 0, max_records >= 1, prior_weight >= 0, min_support >= 0 and "
                f"chunk_size >= 1, got {bandwidth}, {max_records}, {prior_weight}, {min_support}, {chunk_size}"
            )
        if not 0.0 <= prior_mean <= 1.0:
            raise ValueError(f"KernelSuccessModel: prior_mean must be in [0, 1], got {prior_mean}")
        self.goal_dim = int(self.goal_low.shape[0])
        self.bandwidth = float(bandwidth)
        self.max_records = int(max_records)
        self.prior_weight = float(prior_weight)
        self.prior_mean = float(prior_mean)
        self.min_support = float(min_support)
        self.chunk_size = int(chunk_size)
        self._center = 0.5 * (self.goal_high + self.goal_low)
        self._half_width = 0.5 * (self.goal_high - self.goal_low)
        self.z = np.zeros((0, self.goal_dim), dtype=np.float32)  # normalised goals of the records
        self.y = np.zeros(0, dtype=np.float32)  # success rate of each record
        self.w = np.zeros(0, dtype=np.float32)  # number of attempts of each record
        #: Outcomes seen over the whole run (not only the window).
        self.n_seen = 0

    def __len__(self) -> int:
        return len(self.y)

    def _normalize(self, goals: np.ndarray) -> np.ndarray:
        return ((goals - self._center) / self._half_width).astype(np.float32)

    def add(self, goals: np.ndarray, successes: np.ndarray, counts: np.ndarray | float = 1.0) -> None:
        """Record outcomes.

        :param goals: goals attempted, shape ``(n, goal_dim)``
        :param successes: success (0/1) or success rate per goal, shape ``(n,)``
        :param counts: attempts behind each success rate (1 per episode; ``n_rollouts`` for rollout rates)
        """
        goals = check_goals(goals, self.goal_dim, owner="KernelSuccessModel.add")
        y = np.asarray(successes, dtype=np.float32).reshape(-1)
        w = np.broadcast_to(np.asarray(counts, dtype=np.float32), y.shape).copy()
        if len(y) != len(goals):
            raise ValueError(f"KernelSuccessModel.add: {len(goals)} goals but {len(y)} successes")
        keep = np.isfinite(y)
        self.z = np.concatenate([self.z, self._normalize(goals[keep])])[-self.max_records:]
        self.y = np.concatenate([self.y, np.clip(y[keep], 0.0, 1.0)])[-self.max_records:]
        self.w = np.concatenate([self.w, w[keep]])[-self.max_records:]
        self.n_seen += int(keep.sum())

    def predict_with_support(self, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Estimated success probability and kernel support (effective number of attempts) per goal."""
        goals = check_goals(goals, self.goal_dim, owner="KernelSuccessModel.predict")
        n = len(goals)
        p = np.full(n, self.prior_mean, dtype=np.float64)
        support = np.zeros(n, dtype=np.float64)
        if n == 0 or len(self.y) == 0:
            return p, support
        z = self._normalize(goals)
        scale = -0.5 / self.bandwidth**2
        for start in range(0, n, self.chunk_size):
            q = z[start : start + self.chunk_size]
            d2 = ((q[:, None, :] - self.z[None, :, :]) ** 2).sum(-1)
            k = np.exp(scale * d2) * self.w[None, :]
            s = k.sum(1)
            support[start : start + len(q)] = s
            p[start : start + len(q)] = (k @ self.y + self.prior_weight * self.prior_mean) / (s + self.prior_weight)
        return p, support

    def predict(self, goals: np.ndarray) -> np.ndarray:
        """Estimated success probability per goal (the prior ``p0`` where nothing nearby was tried)."""
        return self.predict_with_support(goals)[0]

    def estimate(self, goals: np.ndarray) -> np.ndarray:
        """Like :meth:`predict`, but NaN where the support is below ``min_support`` (a goal to treat as unlabelled)."""
        p, support = self.predict_with_support(goals)
        return np.where(support >= self.min_support, p, np.nan)

    # -- persistence -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"z": self.z.copy(), "y": self.y.copy(), "w": self.w.copy(), "n_seen": self.n_seen}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        z = np.asarray(state["z"], dtype=np.float32)
        if z.ndim != 2 or z.shape[1] != self.goal_dim:
            raise ValueError(
                f"KernelSuccessModel.load_state_dict: records of shape {z.shape}, goal_dim {self.goal_dim}"
            )
        self.z = z.copy()
        self.y = np.asarray(state["y"], dtype=np.float32).copy()
        self.w = np.asarray(state["w"], dtype=np.float32).copy()
        self.n_seen = int(state["n_seen"])


def brier_score(predicted: np.ndarray, observed: np.ndarray) -> float:
    """Mean squared difference between predicted success probabilities and observed outcomes / success rates
    (NaN where nothing is compared)."""
    predicted, observed = np.asarray(predicted, np.float64), np.asarray(observed, np.float64)
    ok = np.isfinite(predicted) & np.isfinite(observed)
    return float(np.mean((predicted[ok] - observed[ok]) ** 2)) if ok.any() else float("nan")
