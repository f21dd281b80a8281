"""Optuna trial evaluation for rl-zoo3's ``-optimize``: coverage is the objective of curriculum configs.

Imports ``rl_zoo3`` (which patches Gymnasium): used by :mod:`sb3_goalgan.zoo.launcher` only.
"""

from __future__ import annotations

from typing import Any

from rl_zoo3.callbacks import TrialEvalCallback

from sb3_goalgan.zoo import context
from sb3_goalgan.zoo.callbacks import CoverageEvalCallback


class CoverageTrialEvalCallback(TrialEvalCallback):
    """rl-zoo3's Optuna trial evaluation, reporting Goal GAN coverage for configs with a
    :class:`CoverageEvalCallback` (the curriculum's objective) and the mean reward otherwise.

    The trial's coverage callback (built just before this one, from the same YAML) runs each evaluation; the
    values reported to Optuna, the trial's value and its user attribute ``coverage`` (one per evaluation) are
    its coverage.

    :param args: rl-zoo3's ``TrialEvalCallback`` arguments
    :param kwargs: rl-zoo3's ``TrialEvalCallback`` keyword arguments
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.coverage: CoverageEvalCallback | None = context.coverage
        context.coverage = None  # the next trial builds its own
        self.coverage_history: list[float] = []

    def _on_step(self) -> bool:
        if self.coverage is None:
            return super()._on_step()
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            value = float(self.coverage.evaluate().coverage)
            self.last_mean_reward = value
            self.coverage_history.append(value)
            self.trial.set_user_attr("coverage", list(self.coverage_history))
            self.eval_idx += 1
            self.trial.report(value, self.eval_idx)
            if self.trial.should_prune():
                self.is_pruned = True
                return False
        return True
