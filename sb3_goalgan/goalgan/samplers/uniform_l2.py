"""The paper's "uniform + L2 loss" baseline (Florensa et al. 2018, Sec. 5.1): uniform goals, dense reward."""

from __future__ import annotations

from sb3_goalgan.goalgan.samplers.base import register_sampler
from sb3_goalgan.goalgan.samplers.uniform import UniformSampler


@register_sampler
class UniformL2Sampler(UniformSampler):
    """Goals uniform over the goal box with the reward ``-||achieved - desired||`` every step (set on the
    training envs by the callback), the shaped-reward alternative to a curriculum."""

    name = "uniform_l2"
    reward_type = "l2"
