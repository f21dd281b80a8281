"""Uniform over the feasible goals (Florensa et al. 2018, Sec. 5: the coverage objective's own distribution)."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.samplers.base import GoalSampler, register_sampler


@register_sampler
class UniformFeasibleSampler(GoalSampler):
    """Goals uniform over the feasible goal set (what coverage is measured on): a baseline with privileged
    knowledge of the feasible region but no ordering by difficulty."""

    name = "uniform_feasible"

    def sample(self, n: int) -> np.ndarray:
        return self.context.adapter.sample_feasible(self.context.rng, n)
