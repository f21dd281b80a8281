"""goalGAIL (Ding, Florensa, Phielipp, Abbeel, NeurIPS 2019) on Stable-Baselines3's DDPG."""

from sb3_goalgan.goalgail.buffers import DemoHerReplayBuffer, GoalTransitionBatch
from sb3_goalgan.goalgail.discriminator import (
    GoalDiscriminator,
    GoalRewardNet,
    discriminator_loss,
    gail_reward,
    gradient_penalty,
)
from sb3_goalgan.goalgail.goalgail import GoalGAIL

__all__ = [
    "DemoHerReplayBuffer",
    "GoalDiscriminator",
    "GoalGAIL",
    "GoalRewardNet",
    "GoalTransitionBatch",
    "discriminator_loss",
    "gail_reward",
    "gradient_penalty",
]
