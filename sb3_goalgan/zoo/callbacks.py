"""Callbacks for rl-zoo3 YAML files (``callback:`` entries): the Goal GAN curriculum and coverage, run-aware.

In a YAML file::

    callback:
      - sb3_goalgan.zoo.callbacks.GoalGANCallback:
          method: goalgan
          n_goals: 200
      - sb3_goalgan.zoo.callbacks.CoverageEvalCallback:
          eval_freq: 20000

Both take what rl-zoo3 cannot pass them from the run itself (see :mod:`sb3_goalgan.zoo.context`): the seed
(``--seed``), the env id and its ``env_kwargs``, and the run folder, where coverage goes to ``coverage.csv``
(``method,env,seed,env_steps,coverage``, the project's shared results format).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_goalgan.goalgan.callback import GoalGANCallback as _GoalGANCallback
from sb3_goalgan.goals.coverage import CoverageEvalCallback as _CoverageEvalCallback
from sb3_goalgan.zoo import context

#: File name of the coverage log in the run folder.
COVERAGE_CSV = "coverage.csv"


class GoalGANCallback(_GoalGANCallback):
    """:class:`sb3_goalgan.goalgan.GoalGANCallback` seeded with the run's ``--seed`` when ``seed`` is not given.

    Takes the same keyword arguments (all YAML-serialisable: ``method``, ``n_goals``, ``steps_per_iteration``,
    ``label_source``, ``n_rollouts``, ``gan_kwargs``, ``adapter_kwargs``, ...).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._seed_from_run = kwargs.get("seed") is None
        context.curriculum = self

    def _init_callback(self) -> None:
        if self._seed_from_run and self.gan is None and self.buffer is None:
            run_seed = getattr(self.model, "seed", None)
            if run_seed is None:
                run_seed = context.seed()
            if run_seed is not None:
                self.seed = int(run_seed)
                self.rng = np.random.default_rng(self.seed)
        super()._init_callback()


class CoverageEvalCallback(_CoverageEvalCallback):
    """Goal GAN coverage of the run's env every ``eval_freq`` learner steps, written to the run folder.

    :param eval_freq: learner env steps between evaluations (summed over the training envs)
    :param n_rollouts: episodes per feasible goal
    :param adapter_kwargs: passed to the eval env's goal adapter (e.g. ``start_cell: first_free`` for mazes);
        use the same as the curriculum wrapper's
    :param env_id: env to evaluate; None for the run's ``--env``
    :param env_kwargs: kwargs of that env; None for the run's (eval) ``env_kwargs``
    :param log_path: CSV path; None for ``<run folder>/coverage.csv`` (no CSV during ``--optimize``)
    :param method: value of the ``method`` column; None for the run's curriculum method (or ``"none"``)
    :param count_curriculum_steps: put the curriculum's own labelling rollouts into ``env_steps`` (the budget
        Goal GAN's curves count); the model's ``num_timesteps`` stays the trigger of the evaluations
    :param kwargs: the remaining :class:`sb3_goalgan.goals.CoverageEvalCallback` arguments
    """

    def __init__(
        self,
        eval_freq: int,
        n_rollouts: int = 1,
        adapter_kwargs: dict[str, Any] | None = None,
        env_id: str | None = None,
        env_kwargs: dict[str, Any] | None = None,
        log_path: str | None = None,
        method: str | None = None,
        count_curriculum_steps: bool = True,
        **kwargs: Any,
    ) -> None:
        from sb3_goalgan.goals import make_adapter

        env_id = env_id or context.env_id()
        if env_id is None:
            raise ValueError("CoverageEvalCallback: no env_id given and not inside an sb3_goalgan.zoo run")
        env_kwargs = context.env_kwargs(eval_env=True) if env_kwargs is None else dict(env_kwargs)
        eval_env = gym.make(env_id, **env_kwargs)
        if log_path is None:
            folder = context.run_folder()
            log_path = None if folder is None else os.path.join(folder, COVERAGE_CSV)
        self._method_from_run = method is None
        self.count_curriculum_steps = count_curriculum_steps
        super().__init__(
            eval_env,
            eval_freq=eval_freq,
            n_rollouts=n_rollouts,
            log_path=log_path,
            method=method or "none",
            env_id=env_id,
            adapter=make_adapter(eval_env, **(adapter_kwargs or {})),
            **kwargs,
        )
        self._curriculum = None

    def _init_callback(self) -> None:
        if self.seed is None:
            self.seed = context.seed()
        self._curriculum = context.curriculum
        if self._method_from_run and self._curriculum is not None:
            self.method = self._curriculum.method
        super()._init_callback()

    def evaluate(self) -> Any:
        if not (self.count_curriculum_steps and self._curriculum is not None):
            return super().evaluate()
        # Report learner + curriculum steps in the CSV (same x-axis as benchmarks/goalgan_coverage.py).
        log_path, self.log_path = self.log_path, None
        try:
            result = super().evaluate()
        finally:
            self.log_path = log_path
        if log_path is not None:
            from sb3_goalgan.goals.coverage import append_result_row

            steps = self.num_timesteps + int(self._curriculum.curriculum_env_steps)
            append_result_row(log_path, self.method, self.env_id or "", self.seed, steps, result.coverage)
        self.logger.record("eval/coverage_env_steps", self.num_timesteps + self._curriculum.curriculum_env_steps)
        return result
