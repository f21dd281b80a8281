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

Two traps. The bandwidth: a fixed fraction of the goal space is right where success changes slowly, but where it
jumps (the edge of a thin feasible region, a wall) a wide kernel averages the two sides. On the 4-D point mass
(feasible slab 0.6 thick in two of its dimensions, goal box 10 wide, h = 0.5) most goals the curriculum attempted
were infeasible, yet rated GOID by their feasible neighbours, and feasible ones were never rated too easy
(``benchmarks/results/goalgan/README.md``). And the prior: with ``alpha = 1`` at ``p0 = 0.5``, a goal needs more
than 4 effective failures (successes) nearby before it can be rated too hard (too easy), which a narrow kernel in a
sparse space rarely has; ``prior_weight=0`` with ``min_support`` leaves the unknown unlabelled instead.
``bandwidth="cv"`` picks ``h`` from a grid by leave-one-goal-out cross-validation: each of the most recent outcomes
is predicted from the records of *other* goals (the same goal attempted again is left out too, since the curriculum
asks about goals not yet tried), scored by the Brier score, and the ``h`` with the lowest mean score is used until
new outcomes arrive. Standard for Nadaraya-Watson regression (e.g. Hardle, *Applied Nonparametric Regression*,
1990, ch. 5); it needs no knowledge of the env.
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
        which the policy's success changes (the goal noise of the curriculum is of the same order), or ``"cv"``:
        chosen from ``bandwidth_grid`` by leave-one-goal-out cross-validation on the records (module docstring)
    :param max_records: window of the most recent outcomes used (older ones are forgotten: the policy changes)
    :param prior_weight: pseudo-count ``alpha`` of the prior ``p0`` (shrinks estimates with little support)
    :param prior_mean: ``p0``, the success assumed where there is no evidence (0.5: undecided)
    :param min_support: :meth:`estimate` returns NaN where the kernel support is below this (nothing nearby tried)
    :param chunk_size: goals evaluated per batch in :meth:`predict` (bounds the memory of the distance matrix)
    :param bandwidth_grid: the candidates of ``bandwidth="cv"`` (same units as ``bandwidth``)
    :param cv_queries: ``bandwidth="cv"``: the most recent records scored (each against all the others)
    """

    #: ``bandwidth="cv"`` uses the grid's middle value until this many records exist.
    MIN_CV_RECORDS = 50

    def __init__(
        self,
        goal_low: np.ndarray,
        goal_high: np.ndarray,
        bandwidth: float | str = 0.1,
        max_records: int = 5000,
        prior_weight: float = 1.0,
        prior_mean: float = 0.5,
        min_support: float = 0.1,
        chunk_size: int = 256,
        bandwidth_grid: tuple[float, ...] = (0.02, 0.03, 0.05, 0.07, 0.1, 0.15, 0.2),
        cv_queries: int = 1000,
    ):
        self.goal_low, self.goal_high = check_bounds(goal_low, goal_high, owner="KernelSuccessModel")
        if not (bandwidth == "cv" if isinstance(bandwidth, str) else bandwidth > 0):
            raise ValueError(f"KernelSuccessModel: bandwidth must be a number > 0 or 'cv', got {bandwidth!r}")
        grid = tuple(float(h) for h in bandwidth_grid)
        if not grid or not all(h > 0 and np.isfinite(h) for h in grid) or cv_queries < 1:
            raise ValueError(f"KernelSuccessModel: need a non-empty bandwidth_grid of numbers > 0 and cv_queries >= 1, "
                             f"got {bandwidth_grid}, {cv_queries}")
        if max_records < 1 or prior_weight < 0 or min_support < 0 or chunk_size < 1:
            raise ValueError(
                "KernelSuccessModel: need max_records >= 1, prior_weight >= 0, min_support >= 0 and "
                f"chunk_size >= 1, got {max_records}, {prior_weight}, {min_support}, {chunk_size}"
            )
        if not 0.0 <= prior_mean <= 1.0:
            raise ValueError(f"KernelSuccessModel: prior_mean must be in [0, 1], got {prior_mean}")
        self.goal_dim = int(self.goal_low.shape[0])
        self.bandwidth = bandwidth if isinstance(bandwidth, str) else float(bandwidth)
        self.bandwidth_grid = grid
        self.cv_queries = int(cv_queries)
        self._cv: tuple[int, float] | None = None  # (n_seen it was chosen at, h)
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

    @property
    def current_bandwidth(self) -> float:
        """The kernel width in use: the fixed ``bandwidth``, or the one cross-validation picks on the records."""
        if not isinstance(self.bandwidth, str):
            return self.bandwidth
        if len(self.y) < self.MIN_CV_RECORDS:
            return self.bandwidth_grid[len(self.bandwidth_grid) // 2]
        if self._cv is None or self._cv[0] != self.n_seen:
            scores = self.cv_scores()
            self._cv = (self.n_seen, self.bandwidth_grid[int(np.argmin(scores))])
        return self._cv[1]

    def cv_scores(self) -> np.ndarray:
        """Leave-one-goal-out Brier score of each ``bandwidth_grid`` value on the ``cv_queries`` newest records:
        each is predicted from every record of another goal (an identical goal, attempted again, is left out)."""
        queries = np.arange(max(0, len(self.y) - self.cv_queries), len(self.y))
        losses = np.zeros(len(self.bandwidth_grid))
        for start in range(0, len(queries), self.chunk_size):
            q = queries[start : start + self.chunk_size]
            d2 = self._sq_distances(self.z[q])
            other = d2 > 1e-12
            for i, h in enumerate(self.bandwidth_grid):
                k = np.exp((-0.5 / h**2) * d2) * other * self.w[None, :]
                p = self._pool(k @ self.y, k.sum(1))
                losses[i] += float((self.w[q] * (p - self.y[q]) ** 2).sum())
        return losses / max(float(self.w[queries].sum()), 1e-12)

    def records(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The outcomes in the window: goals (in goal-space units), success rates, attempts behind each."""
        return self.z.astype(np.float64) * self._half_width + self._center, self.y.copy(), self.w.copy()

    def predict_with_support(self, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Estimated success probability and kernel support (effective number of attempts) per goal."""
        goals = check_goals(goals, self.goal_dim, owner="KernelSuccessModel.predict")
        n = len(goals)
        p = np.full(n, self.prior_mean, dtype=np.float64)
        support = np.zeros(n, dtype=np.float64)
        if n == 0 or len(self.y) == 0:
            return p, support
        z = self._normalize(goals)
        scale = -0.5 / self.current_bandwidth**2
        for start in range(0, n, self.chunk_size):
            q = z[start : start + self.chunk_size]
            d2 = self._sq_distances(q)
            k = np.exp(scale * d2) * self.w[None, :]
            s = k.sum(1)
            support[start : start + len(q)] = s
            p[start : start + len(q)] = self._pool(k @ self.y, s)
        return p, support

    def _sq_distances(self, z: np.ndarray) -> np.ndarray:
        """Squared distances from normalised goals ``z`` (one chunk) to every record, shape ``(len(z), records)``."""
        return ((z[:, None, :] - self.z[None, :, :]) ** 2).sum(-1)

    def _pool(self, weighted_successes: np.ndarray, support: np.ndarray) -> np.ndarray:
        """The estimate from kernel-weighted successes and support; the prior where there is no evidence at all
        (with ``prior_weight=0`` the ratio is undefined there)."""
        total = support + self.prior_weight
        with np.errstate(invalid="ignore", divide="ignore"):
            p = (weighted_successes + self.prior_weight * self.prior_mean) / total
        return np.where(total > 1e-12, p, self.prior_mean)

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
        self._cv = None  # chosen again on the loaded records (deterministic: the same h as before the save)


def brier_score(predicted: np.ndarray, observed: np.ndarray) -> float:
    """Mean squared difference between predicted success probabilities and observed outcomes / success rates
    (NaN where nothing is compared)."""
    predicted, observed = np.asarray(predicted, np.float64), np.asarray(observed, np.float64)
    ok = np.isfinite(predicted) & np.isfinite(observed)
    return float(np.mean((predicted[ok] - observed[ok]) ** 2)) if ok.any() else float("nan")
