"""Demonstrations for goal-conditioned imitation: the dataset layout, scripted experts, recording, Minari loading."""

from sb3_goalgan.demos.dataset import DemonstrationError, Demonstrations
from sb3_goalgan.demos.experts import (
    Expert,
    FetchPickAndPlaceExpert,
    FetchPushExpert,
    FetchReachExpert,
    NoisyExpert,
    PointMazeExpert,
    make_expert,
    supported_envs,
)
from sb3_goalgan.demos.minari import load_minari
from sb3_goalgan.demos.record import record_demonstrations

__all__ = [
    "DemonstrationError",
    "Demonstrations",
    "Expert",
    "FetchPickAndPlaceExpert",
    "FetchPushExpert",
    "FetchReachExpert",
    "NoisyExpert",
    "PointMazeExpert",
    "load_minari",
    "make_expert",
    "record_demonstrations",
    "supported_envs",
]
