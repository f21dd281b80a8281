"""Goal-sampling methods of the curriculum, one class per method behind one registry (:data:`SAMPLERS`).

Importing this package registers the paper's methods (Florensa et al. 2018, Sec. 5); :func:`registered_methods`
lists them in the paper's order (``goalgan``, ``fit_all``, ``uniform``, ``uniform_feasible``, ``uniform_l2``,
``oracle``), then the others as registered: ``env_goals`` (the env's own goal distribution, no curriculum) and
``mega``, the modern baseline MEGA (Pitis et al., ICML 2020).
"""

from sb3_goalgan.goalgan.samplers.base import (
    SAMPLERS,
    GoalSampler,
    make_sampler,
    register_sampler,
    sampler_class,
    switch_method,
)
from sb3_goalgan.goalgan.samplers.env_goals import EnvGoalsSampler
from sb3_goalgan.goalgan.samplers.fit_all import FitAllSampler
from sb3_goalgan.goalgan.samplers.goalgan import GoalGANSampler
from sb3_goalgan.goalgan.samplers.mega import MegaSampler
from sb3_goalgan.goalgan.samplers.oracle import OracleSampler
from sb3_goalgan.goalgan.samplers.uniform import UniformSampler
from sb3_goalgan.goalgan.samplers.uniform_feasible import UniformFeasibleSampler
from sb3_goalgan.goalgan.samplers.uniform_l2 import UniformL2Sampler

_PAPER_ORDER = ("goalgan", "fit_all", "uniform", "uniform_feasible", "uniform_l2", "oracle")


def registered_methods() -> tuple[str, ...]:
    """Names of the registered methods: the paper's first, in its order, then the others as registered."""
    return tuple(m for m in _PAPER_ORDER if m in SAMPLERS) + tuple(m for m in SAMPLERS if m not in _PAPER_ORDER)


__all__ = [
    "SAMPLERS",
    "EnvGoalsSampler",
    "FitAllSampler",
    "GoalGANSampler",
    "GoalSampler",
    "MegaSampler",
    "OracleSampler",
    "UniformFeasibleSampler",
    "UniformL2Sampler",
    "UniformSampler",
    "make_sampler",
    "registered_methods",
    "register_sampler",
    "sampler_class",
    "switch_method",
]
