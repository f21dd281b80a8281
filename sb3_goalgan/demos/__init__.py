"""Demonstrations for goal-conditioned imitation: the dataset layout, scripted experts, recording, Minari loading."""

from typing import Any

from sb3_goalgan.demos.dataset import DemonstrationError, Demonstrations
from sb3_goalgan.demos.experts import (
    HALF_SUCCESS_PERTURBATION,
    Expert,
    FetchPickAndPlaceExpert,
    FetchPushExpert,
    FetchReachExpert,
    NoisyExpert,
    PointMazeExpert,
    make_expert,
    make_half_success_expert,
    supported_envs,
)
from sb3_goalgan.demos.minari import load_minari

__all__ = [
    "DemonstrationError",
    "Demonstrations",
    "Expert",
    "FetchPickAndPlaceExpert",
    "FetchPushExpert",
    "FetchReachExpert",
    "HALF_SUCCESS_PERTURBATION",
    "NoisyExpert",
    "PointMazeExpert",
    "load_minari",
    "make_expert",
    "make_half_success_expert",
    "record_demonstrations",
    "supported_envs",
]


def __getattr__(name: str) -> Any:
    # ``record`` is imported on first use, not here: importing it eagerly would put it in
    # sys.modules before ``python -m sb3_goalgan.demos.record`` runs it (runpy warns about that).
    if name == "record_demonstrations":
        from sb3_goalgan.demos.record import record_demonstrations

        return record_demonstrations
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
