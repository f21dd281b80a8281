"""The paper's "uniform sampling" baseline (Florensa et al. 2018, Sec. 5.1): goals uniform over the goal box."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.samplers.base import GoalSampler, register_sampler


@register_sampler
class UniformSampler(GoalSampler):
    """Goals uniform over the goal-space box, feasible or not (no curriculum)."""

    name = "uniform"

    def sample(self, n: int) -> np.ndarray:
        return self.context.adapter.sample_uniform(self.context.rng, n)
