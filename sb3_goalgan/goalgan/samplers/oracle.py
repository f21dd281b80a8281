"""The paper's "oracle" baseline (Florensa et al. 2018, Sec. 5.1): rejection sampling of GOID goals."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.samplers.base import GoalSampler, register_sampler


@register_sampler
class OracleSampler(GoalSampler):
    """Uniform feasible goals kept when their success, estimated with ``n_rollouts`` rollouts each (env steps
    counted), is within ``[r_min, r_max]``: at most ``oracle_max_batches`` batches of ``n`` candidates per outer
    iteration; if none is GOID, the last batch is used as it is."""

    name = "oracle"
    needs_rollouts = True

    def sample(self, n: int) -> np.ndarray:
        cb = self.callback
        kept: list[np.ndarray] = []
        candidates = None
        for _ in range(cb.oracle_max_batches):
            candidates = cb.adapter.sample_feasible(cb.rng, n)
            success = cb._rollout_success(candidates)
            kept.append(candidates[(success >= cb.r_min) & (success <= cb.r_max)])
            if sum(len(k) for k in kept) >= n:
                break
        goals = np.concatenate(kept)
        if len(goals) == 0:  # nothing of intermediate difficulty found: train on the last candidates
            assert candidates is not None
            return candidates
        return goals[:n]
