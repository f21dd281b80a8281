from sb3_goalgan.goalgan.callback import GAN_KWARGS, METHODS, GoalGANCallback
from sb3_goalgan.goalgan.context import CurriculumContext
from sb3_goalgan.goalgan.gan import GoalGAN
from sb3_goalgan.goalgan.goal_buffer import GoalBuffer
from sb3_goalgan.goalgan.guards import GUARDS, FrontierGuard, Guard, ReplayGuard, StallGuard, register_guard
from sb3_goalgan.goalgan.labelers import (
    LABELERS,
    BothLabeler,
    CriticLabeler,
    EpisodesLabeler,
    Labeler,
    PredictorLabeler,
    RolloutsLabeler,
    register_labeler,
)
from sb3_goalgan.goalgan.labels import difficulty_labels, goid_labels
from sb3_goalgan.goalgan.presets import PRESETS, describe_presets
from sb3_goalgan.goalgan.samplers import SAMPLERS, GoalSampler, MegaSampler, OracleSampler, register_sampler
from sb3_goalgan.goalgan.success_model import KernelSuccessModel
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper

__all__ = [
    "GAN_KWARGS",
    "GUARDS",
    "LABELERS",
    "METHODS",
    "PRESETS",
    "SAMPLERS",
    "BothLabeler",
    "CriticLabeler",
    "CurriculumContext",
    "EpisodesLabeler",
    "FrontierGuard",
    "GoalBuffer",
    "GoalCurriculumWrapper",
    "GoalGAN",
    "GoalGANCallback",
    "GoalSampler",
    "Guard",
    "KernelSuccessModel",
    "Labeler",
    "MegaSampler",
    "OracleSampler",
    "PredictorLabeler",
    "ReplayGuard",
    "RolloutsLabeler",
    "StallGuard",
    "describe_presets",
    "difficulty_labels",
    "goid_labels",
    "register_guard",
    "register_labeler",
    "register_sampler",
]
