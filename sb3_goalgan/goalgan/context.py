"""What the curriculum's parts see: a narrow context instead of the callback.

The sampler, the labeler and the guards of :class:`~sb3_goalgan.goalgan.callback.GoalGANCallback` read the goal space,
the shared random generator, the GOID goal buffer and the GAN from here, and run rollouts or score goals through its
functions (which count the env steps they take). Nothing here imports the callback: the parts depend on this module
only, and the callback fills it in when it is attached to a learner.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_goalgan.goalgan.gan import GoalGAN
    from sb3_goalgan.goalgan.goal_buffer import GoalBuffer
    from sb3_goalgan.goals.base import GoalAdapter


def _unset(*args: Any, **kwargs: Any) -> Any:
    raise RuntimeError("the curriculum is not attached to a learner yet (its context is filled in by init_callback)")


@dataclasses.dataclass
class CurriculumContext:
    """The shared pieces of one curriculum.

    :param rng: the curriculum's random generator (goal sampling, rollout seeds): one stream, in one order
    :param seed: the curriculum's seed (the GAN and the buffers are seeded with it)
    :param n_goals: size of each goal set
    :param r_min: lower success bound of a GOID goal (Florensa et al. 2018, Eq. 3)
    :param r_max: upper success bound of a GOID goal
    :param gan_kwargs: keyword arguments of the GAN (:class:`~sb3_goalgan.goalgan.gan.GoalGAN`)
    :param verbose: the callback's verbosity
    """

    rng: np.random.Generator
    seed: int | None
    n_goals: int
    r_min: float
    r_max: float
    gan_kwargs: dict[str, Any]
    verbose: int = 0
    #: The goal space of the label env (bounds, feasible set, sampling).
    adapter: GoalAdapter | None = None
    #: The learner (its replay / rollout buffer, its critic).
    model: BaseAlgorithm | None = None
    #: Every GOID goal found so far (Sec. 4.3), replayed by the GAN samplers; the non-finite goals' fallback.
    buffer: GoalBuffer | None = None
    #: The GAN of the GAN-based samplers (built by the sampler; saved by the callback).
    gan: GoalGAN | None = None
    #: The outer iterations done so far.
    iteration: int = 0
    #: The sampler and the labeler in use (the guards push the sampler's goals and rate them by the labeler).
    sampler: Any = None
    labeler: Any = None
    #: ``record(key, value)``: log a value (``curriculum/...``) for this outer iteration.
    record: Callable[[str, Any], None] = _unset
    #: ``rollout_success(goals, n_rollouts, deterministic)``: success rate per goal from rollouts of the current
    #: policy in the label env, env steps counted.
    rollout_success: Callable[[np.ndarray, int, bool], np.ndarray] = _unset
    #: ``achieved_goals(n_episodes)``: every achieved goal along that many rollouts of the current policy towards the
    #: env's own goals, env steps counted.
    achieved_goals: Callable[[int], np.ndarray] = _unset
    #: ``goal_values(goals)``: the learner's critic value of pursuing each goal from a start state (None without a
    #: critic).
    goal_values: Callable[[np.ndarray], np.ndarray | None] = _unset
    #: ``demo_goals()``: the final achieved goal of every demonstration episode the learner trains on, shape
    #: ``(n_episodes, goal_dim)`` (None for a learner without demonstrations).
    demo_goals: Callable[[], np.ndarray | None] = _unset
    #: ``check_gan_losses(losses, stage)``: warn once and log when the GAN's losses are not finite.
    check_gan_losses: Callable[[dict[str, float], str], None] = _unset

    def goid(self, success: np.ndarray) -> np.ndarray:
        """Whether each success estimate is of intermediate difficulty, ``r_min <= p <= r_max``."""
        success = np.asarray(success)
        return (success >= self.r_min) & (success <= self.r_max)

    @property
    def half_width(self) -> np.ndarray:
        """Half the goal box's width per dimension (the unit of goal noise)."""
        assert self.adapter is not None
        return 0.5 * (self.adapter.goal_high - self.adapter.goal_low)
