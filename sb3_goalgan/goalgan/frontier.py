"""Goal-space geometry for the curriculum: keeping noisy goals inside the goal box, and where the goals found so far
reach (the frontier push of :class:`~sb3_goalgan.goalgan.callback.GoalGANCallback`).

Both answer failure modes measured with SAC + HER on the multi-path maze (``benchmarks/results/goalgan/README.md``):
clipping noisy goals to the box piles 15-28 % of a goal set onto the box's edge (wall faces, never
reachable), and a GAN whose goals all stay GOID can stop spreading, so that one region of the maze is never proposed
while the stall rule, which watches only the GOID share, stays silent.
"""

from __future__ import annotations

import numpy as np

#: How goals pushed past the goal box by noise are brought back (``GoalGANCallback(out_of_bounds=...)``).
OUT_OF_BOUNDS = ("clip", "reflect")


def into_box(goals: np.ndarray, low: np.ndarray, high: np.ndarray, mode: str = "clip") -> np.ndarray:
    """``goals`` brought inside the box ``[low, high]``, as float32.

    ``"clip"`` puts every goal past a face onto that face (the original code's choice: a Gaussian's whole tail
    beyond the box lands on its edge); ``"reflect"`` mirrors it back inside by as much as it went past (repeatedly,
    for goals more than a box width out), which keeps the noise's spread without piling goals onto the edge.

    :raises ValueError: unknown ``mode``
    """
    if mode not in OUT_OF_BOUNDS:
        raise ValueError(f"unknown out_of_bounds {mode!r}; choose one of {OUT_OF_BOUNDS}")
    goals = np.asarray(goals, dtype=np.float64)
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    if mode == "reflect":
        width = np.maximum(high - low, 1e-12)
        # The triangle wave of period 2 * width: the identity inside the box, mirrored at each face.
        folded = np.mod(goals - low, 2 * width)
        goals = low + width - np.abs(folded - width)
    return np.clip(goals, low, high).astype(np.float32)  # the clip also absorbs rounding at the faces


def lattice_cells(goals: np.ndarray, low: np.ndarray, high: np.ndarray, grid: int) -> np.ndarray:
    """The cell of a ``grid`` per dimension lattice over the goal box that holds each goal, shape
    ``(n, goal_dim)``, integers in ``[0, grid)``."""
    goals = np.asarray(goals, dtype=np.float64).reshape(len(goals), -1)
    unit = (goals - low) / np.maximum(np.asarray(high, dtype=np.float64) - low, 1e-12)
    return np.clip(np.floor(unit * grid), 0, grid - 1).astype(np.int64)


def touched_cells(goals: np.ndarray, low: np.ndarray, high: np.ndarray, grid: int) -> int:
    """How many lattice cells (:func:`lattice_cells`) hold at least one of ``goals``: a coarse measure of how far
    the goals found so far reach, which grows while the frontier moves."""
    if len(goals) == 0:
        return 0
    return len(np.unique(lattice_cells(goals, low, high, grid), axis=0))


def outermost(goals: np.ndarray, low: np.ndarray, high: np.ndarray, k: int = 5, share: float = 0.25) -> np.ndarray:
    """The ``share`` of ``goals`` farthest from their ``k``-th nearest neighbour (in goal-box half-widths): the
    sparse rim of a set of goals, where a curriculum that stopped spreading was last moving (at least one goal).

    A kNN distance rather than a distance from the start: in a maze the frontier runs along corridors, not along
    circles around the start."""
    goals = np.asarray(goals, dtype=np.float64)
    if len(goals) <= 2:
        return goals.astype(np.float32)
    unit = goals / np.maximum(0.5 * (np.asarray(high, dtype=np.float64) - low), 1e-12)
    k = min(k, len(goals) - 1)  # the 0-th nearest neighbour is the goal itself
    kth = np.empty(len(goals))
    for start in range(0, len(goals), 512):  # in row blocks: a goal buffer can hold thousands of goals
        dist = np.linalg.norm(unit[start:start + 512, None, :] - unit[None, :, :], axis=-1)
        kth[start:start + 512] = np.partition(dist, k, axis=1)[:, k]
    n = max(1, int(round(share * len(goals))))
    return goals[np.argsort(-kth, kind="stable")[:n]].astype(np.float32)
