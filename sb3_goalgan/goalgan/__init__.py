from sb3_goalgan.goalgan.callback import METHODS, GoalGANCallback
from sb3_goalgan.goalgan.gan import GoalGAN
from sb3_goalgan.goalgan.goal_buffer import GoalBuffer
from sb3_goalgan.goalgan.labels import difficulty_labels, goid_labels
from sb3_goalgan.goalgan.samplers import SAMPLERS, GoalSampler, MegaSampler, register_sampler
from sb3_goalgan.goalgan.success_model import KernelSuccessModel
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper

__all__ = [
    "METHODS",
    "SAMPLERS",
    "GoalBuffer",
    "GoalCurriculumWrapper",
    "GoalGAN",
    "GoalGANCallback",
    "GoalSampler",
    "KernelSuccessModel",
    "MegaSampler",
    "difficulty_labels",
    "goid_labels",
    "register_sampler",
]
