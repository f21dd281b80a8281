"""The paper's "oracle" baseline (Florensa et al. 2018, Sec. 5.1): rejection sampling of GOID goals."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.samplers.base import GoalSampler, register_sampler


@register_sampler
class OracleSampler(GoalSampler):
    """Uniform feasible goals kept when their success, estimated with ``n_rollouts`` rollouts each (env steps
    counted), is within ``[r_min, r_max]``: at most ``max_batches`` batches of ``n`` candidates per outer
    iteration; if none is GOID, the last batch is used as it is.

    :param max_batches: candidate batches per outer iteration, at least 1
    :param n_rollouts: rollouts per candidate goal, at least 1
    :param deterministic: whether those rollouts use the deterministic policy
    """

    name = "oracle"

    def __init__(self, max_batches: int = 5, n_rollouts: int = 3, deterministic: bool = False):
        super().__init__()
        if max_batches < 1 or n_rollouts < 1:
            raise ValueError(f"method 'oracle' estimates success with rollouts: need max_batches >= 1 and "
                             f"n_rollouts >= 1, got {max_batches} and {n_rollouts}")
        self.max_batches = int(max_batches)
        self.n_rollouts = int(n_rollouts)
        self.deterministic = bool(deterministic)

    def sample(self, n: int) -> np.ndarray:
        ctx = self.context
        assert ctx.adapter is not None
        kept: list[np.ndarray] = []
        candidates = None
        for _ in range(self.max_batches):
            candidates = ctx.adapter.sample_feasible(ctx.rng, n)
            success = ctx.rollout_success(candidates, self.n_rollouts, self.deterministic)
            kept.append(candidates[ctx.goid(success)])
            if sum(len(k) for k in kept) >= n:
                break
        goals = np.concatenate(kept)
        if len(goals) == 0:  # nothing of intermediate difficulty found: train on the last candidates
            assert candidates is not None
            return candidates
        return goals[:n]
