"""Goals of Intermediate Difficulty (GOID), Florensa et al. 2018, Eq. (3).

A goal is *positive* iff R_min <= estimated success <= R_max for the current policy: hard enough to
teach something, easy enough to get a learning signal from a sparse reward.
"""

from __future__ import annotations

import numpy as np

# Labels used in pictures and logs: 0 = too hard (success < R_min), 1 = GOID, 2 = too easy (> R_max).
TOO_HARD, GOID, TOO_EASY = 0, 1, 2
LABEL_NAMES = {TOO_HARD: "too hard", GOID: "GOID", TOO_EASY: "too easy"}


def check_success_bounds(r_min: float, r_max: float) -> None:
    if not 0.0 <= r_min < r_max <= 1.0:
        raise ValueError(f"need 0 <= R_min < R_max <= 1, got R_min={r_min}, R_max={r_max}")


def difficulty_labels(success: np.ndarray, r_min: float = 0.1, r_max: float = 0.9) -> np.ndarray:
    """Per goal: :data:`TOO_HARD`, :data:`GOID` or :data:`TOO_EASY` from its estimated success rate."""
    check_success_bounds(r_min, r_max)
    success = np.asarray(success, dtype=np.float64)
    labels = np.full(success.shape, GOID, dtype=np.int64)
    labels[success < r_min] = TOO_HARD
    labels[success > r_max] = TOO_EASY
    return labels


def goid_labels(success: np.ndarray, r_min: float = 0.1, r_max: float = 0.9) -> np.ndarray:
    """The GAN's binary labels: 1 iff R_min <= success <= R_max."""
    return (difficulty_labels(success, r_min, r_max) == GOID).astype(np.float32)


def success_per_goal(goal_ids: np.ndarray, successes: np.ndarray, n_goals: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean success and number of attempts for each of ``n_goals`` goals, from episode records.

    :param goal_ids: index of the goal each episode targeted
    :param successes: 0/1 outcome of each episode
    :return: (success rate, with NaN for goals never attempted; attempt counts)
    """
    goal_ids = np.asarray(goal_ids, dtype=np.int64)
    counts = np.bincount(goal_ids, minlength=n_goals).astype(np.float64)
    totals = np.bincount(goal_ids, weights=np.asarray(successes, dtype=np.float64), minlength=n_goals)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(counts > 0, totals / np.maximum(counts, 1), np.nan)
    return rate, counts
