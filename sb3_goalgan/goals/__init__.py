"""Goal-environment layer: set continuous goals, feasible sets, coverage evaluation (Goal GAN, Florensa et al. 2018).

:func:`make_adapter` picks the :class:`~sb3_goalgan.goals.base.GoalAdapter` for an env from its unwrapped class:

- :class:`~sb3_goalgan.envs.point_mass.PointMassEnv` -> :class:`~sb3_goalgan.goals.point_mass.PointMassAdapter`
- Gymnasium-Robotics ``PointMaze_*-v3`` / ``AntMaze_*-v4/v5`` -> :class:`~sb3_goalgan.goals.maze.MazeAdapter`
- Gymnasium-Robotics ``Fetch*-v4`` (MuJoCo bindings) -> :class:`~sb3_goalgan.goals.fetch.FetchAdapter`
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_goalgan.goals.base import GoalAdapter, check_goal_observation_space, rewrap_observation, unwrapped_chain
from sb3_goalgan.goals.coverage import CoverageEvalCallback, CoverageResult, evaluate_coverage
from sb3_goalgan.goals.fetch import FetchAdapter
from sb3_goalgan.goals.maze import MAZE_DISTANCE_THRESHOLD, MazeAdapter
from sb3_goalgan.goals.point_mass import PointMassAdapter

__all__ = [
    "GoalAdapter",
    "MazeAdapter",
    "FetchAdapter",
    "PointMassAdapter",
    "MAZE_DISTANCE_THRESHOLD",
    "make_adapter",
    "env_name",
    "evaluate_coverage",
    "CoverageResult",
    "CoverageEvalCallback",
    "rewrap_observation",
    "unwrapped_chain",
]


def env_name(env: gym.Env) -> str:
    """The env's registered id if it has one (``"PointMaze_UMaze-v3"``), else its unwrapped class name."""
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return str(spec.id)
    return type(env.unwrapped).__name__


def make_adapter(env: gym.Env, **kwargs: Any) -> GoalAdapter:
    """The goal adapter for ``env``'s family, detected from ``env.unwrapped``'s class.

    :param env: a goal-conditioned env, wrapped or not
    :param kwargs: passed to the adapter's constructor (e.g. ``start_cell="first_free"`` for mazes)
    :raises ValueError: if the env has no ``Dict`` observation space with a ``desired_goal`` key, or is not of a
        family whose goal can be set
    """
    name = env_name(env)
    check_goal_observation_space(env.observation_space, "make_adapter", ("desired_goal",), name)
    unwrapped = env.unwrapped

    from sb3_goalgan.envs.point_mass import PointMassEnv

    if isinstance(unwrapped, PointMassEnv):
        return PointMassAdapter(env, **kwargs)
    # Imported here: Gymnasium-Robotics is heavy and the point mass does not need it.
    from gymnasium_robotics.envs.fetch.fetch_env import MujocoFetchEnv
    from gymnasium_robotics.envs.maze.maze_v4 import MazeEnv

    if isinstance(unwrapped, MazeEnv):
        return MazeAdapter(env, **kwargs)
    if isinstance(unwrapped, MujocoFetchEnv):
        return FetchAdapter(env, **kwargs)
    raise ValueError(
        f"make_adapter: don't know how to set goals on {name} ({type(unwrapped).__module__}."
        f"{type(unwrapped).__name__}); supported: the sb3_goalgan point mass, Gymnasium-Robotics PointMaze-v3 / "
        "AntMaze-v4/v5 (maze_v4.MazeEnv) and Fetch-v4 (MujocoFetchEnv)"
    )
