"""goalGAIL (Ding, Florensa, Phielipp, Abbeel, NeurIPS 2019) on Stable-Baselines3's DDPG, TD3, SAC and sb3-contrib's
TQC."""

from sb3_goalgan.goalgail.buffers import DemoHerReplayBuffer, GoalTransitionBatch
from sb3_goalgan.goalgail.discriminator import (
    GoalDiscriminator,
    GoalRewardNet,
    discriminator_loss,
    gail_reward,
    gradient_penalty,
)
from sb3_goalgan.goalgail.goalgail import ALGOS, LEARNERS, GoalGAIL, GoalGAILSAC, GoalGAILTD3, GoalGAILTQC
from sb3_goalgan.goalgail.mixin import GoalGAILMixin

__all__ = [
    "ALGOS",
    "DemoHerReplayBuffer",
    "GoalDiscriminator",
    "GoalGAIL",
    "GoalGAILMixin",
    "GoalGAILSAC",
    "GoalGAILTD3",
    "GoalGAILTQC",
    "GoalRewardNet",
    "GoalTransitionBatch",
    "LEARNERS",
    "discriminator_loss",
    "gail_reward",
    "gradient_penalty",
]
