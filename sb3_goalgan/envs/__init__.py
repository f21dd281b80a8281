"""Environments of sb3-goalgan, registered with Gymnasium on import.

Ids (namespace ``sb3_goalgan``), all with ``max_episode_steps=100``:

- ``sb3_goalgan/PointMassND-v0``: the N-dim point mass, ``n_dims`` kwarg (default 2)
- ``sb3_goalgan/PointMass2D-v0`` ... ``sb3_goalgan/PointMass6D-v0``: the same with ``n_dims`` fixed

Use either ``import sb3_goalgan.envs`` (or ``gym.register_envs(sb3_goalgan.envs)``) then
``gym.make("sb3_goalgan/PointMass2D-v0")``, or, without importing anything, Gymnasium's module prefix:
``gym.make("sb3_goalgan.envs:sb3_goalgan/PointMass2D-v0")``.
"""

from __future__ import annotations

import gymnasium as gym

from sb3_goalgan.envs.point_mass import PointMassEnv, default_distance_threshold, default_feasible_bounds

__all__ = ["PointMassEnv", "default_distance_threshold", "default_feasible_bounds", "POINT_MASS_MAX_STEPS"]

#: Episode horizon of the registered point-mass ids: 4x the 25 steps the farthest feasible goal needs.
POINT_MASS_MAX_STEPS = 100

_ENTRY_POINT = "sb3_goalgan.envs.point_mass:PointMassEnv"


def _register(env_id: str, **kwargs: int) -> None:
    # Re-importing (e.g. importlib.reload in a notebook) must not warn about overriding an id.
    if env_id not in gym.registry:
        gym.register(id=env_id, entry_point=_ENTRY_POINT, max_episode_steps=POINT_MASS_MAX_STEPS, kwargs=kwargs)


_register("sb3_goalgan/PointMassND-v0")
for _n in range(2, 7):
    _register(f"sb3_goalgan/PointMass{_n}D-v0", n_dims=_n)
