"""No curriculum: every episode keeps the goal the env itself samples (its own goal distribution)."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.samplers.base import GoalSampler, register_sampler


@register_sampler
class EnvGoalsSampler(GoalSampler):
    """The env's own goals, as a learner sees them without any curriculum: the goal set is left empty, so that
    :class:`~sb3_goalgan.goalgan.wrapper.GoalCurriculumWrapper` passes each reset's ``desired_goal`` through
    unchanged (Fetch: the box its ``_sample_goal`` draws from, half of PickAndPlace's goals on the table).

    The baseline that says what a curriculum adds on top of the env's task distribution; coverage of the goal grid
    is measured as for every method. Its episodes target no goal of a set, so nothing is labelled (the GOID shares
    it logs are those of an empty set), and no guard acts with it (the replay guard would mix its old goals in).
    """

    name = "env_goals"
    sets_goals = False

    def sample(self, n: int) -> np.ndarray:
        adapter = self.context.adapter
        assert adapter is not None
        return np.zeros((0, adapter.goal_dim), dtype=np.float32)
