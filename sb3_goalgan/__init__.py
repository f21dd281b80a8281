"""sb3-goalgan: Goal GAN curricula (Florensa et al., ICML 2018) and goalGAIL (Ding et al., NeurIPS 2019)
for Stable-Baselines3.

Importing the package registers its envs (``sb3_goalgan/PointMass2D-v0`` ... ``6D``). It does not import
rl-zoo3 (which patches gymnasium globally): that happens only in :mod:`sb3_goalgan.zoo`.
"""

import sb3_goalgan.envs  # noqa: F401  (registers the point-mass ids)
from sb3_goalgan.demos import Demonstrations, make_expert, record_demonstrations
from sb3_goalgan.goalgail import DemoHerReplayBuffer, GoalGAIL, GoalGAILMixin, GoalGAILSAC, GoalGAILTD3, GoalGAILTQC
from sb3_goalgan.goalgan import GoalBuffer, GoalCurriculumWrapper, GoalGAN, GoalGANCallback, KernelSuccessModel
from sb3_goalgan.goals import CoverageEvalCallback, evaluate_coverage, make_adapter

__version__ = "0.1.0"

__all__ = [
    "CoverageEvalCallback",
    "DemoHerReplayBuffer",
    "Demonstrations",
    "GoalBuffer",
    "GoalCurriculumWrapper",
    "GoalGAIL",
    "GoalGAILMixin",
    "GoalGAILSAC",
    "GoalGAILTD3",
    "GoalGAILTQC",
    "GoalGAN",
    "GoalGANCallback",
    "KernelSuccessModel",
    "evaluate_coverage",
    "make_adapter",
    "make_expert",
    "record_demonstrations",
]
