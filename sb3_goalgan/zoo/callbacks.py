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
(``method,env,seed,env_steps,coverage``, the project's shared results format), the goal-space pictures to
``goal_space/`` and the curriculum state beside every saved model (``<model>_curriculum.pt``, see
:func:`curriculum_path`). Coverage and the pictures also go to the run's logger (tensorboard with ``-tb``).

:class:`CurriculumSaveCallback` saves the curriculum beside rl-zoo3's checkpoints and best models in launcher runs
(:class:`~sb3_goalgan.zoo.manager.GoalExperimentManager` adds it; the Optuna trial evaluation that reports coverage is
:class:`sb3_goalgan.zoo.trial.CoverageTrialEvalCallback`). This module does not import rl-zoo3.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from sb3_goalgan.goalgan.callback import GoalGANCallback as _GoalGANCallback
from sb3_goalgan.goals.coverage import CoverageEvalCallback as _CoverageEvalCallback
from sb3_goalgan.zoo import context

#: File name of the coverage log in the run folder.
COVERAGE_CSV = "coverage.csv"
#: Folder of the goal-space pictures in the run folder (``plot_dir`` default).
GOAL_SPACE_DIR = "goal_space"
#: Suffix of the curriculum state saved beside a model (``<model without .zip>_curriculum.pt``).
CURRICULUM_SUFFIX = "_curriculum.pt"
# What the pictures are logged to: only the formats that take images (tensorboard), never stdout / csv / json.
_IMAGE_EXCLUDE = ("stdout", "log", "json", "csv")


class CurriculumStateError(ValueError):
    """A ``<model>_curriculum.pt`` that cannot be read (damaged, or not a curriculum state); names the file."""


def curriculum_path(model_path: str) -> str:
    """Where the curriculum of the model saved at ``model_path`` is (``X.zip`` -> ``X_curriculum.pt``).

    :param model_path: path of a model zip (with or without ``.zip``)
    """
    model_path = os.fspath(model_path)
    stem = model_path[: -len(".zip")] if model_path.endswith(".zip") else model_path
    return stem + CURRICULUM_SUFFIX


def _log_figure(logger: Any, key: str, figure: Any, path: str | None) -> None:
    """Save ``figure`` to ``path`` (if any) and log it as an image under ``key``, then close it."""
    import matplotlib.pyplot as plt
    from stable_baselines3.common.logger import Image

    try:
        if path is not None:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            figure.savefig(path, dpi=100)
        figure.canvas.draw()
        image = np.asarray(figure.canvas.buffer_rgba())[..., :3].copy()
        logger.record(key, Image(image, "HWC"), exclude=_IMAGE_EXCLUDE)
    finally:
        plt.close(figure)


class GoalGANCallback(_GoalGANCallback):
    """:class:`sb3_goalgan.goalgan.GoalGANCallback` seeded with the run's ``--seed`` when ``seed`` is not given,
    drawing its goal-space pictures into the run folder and the run's logger.

    Takes the same keyword arguments (all YAML-serialisable: ``method``, ``n_goals``, ``steps_per_iteration``,
    ``labeler``, ``guards``, ``gan_kwargs``, ``adapter_kwargs``, ...). ``plot_dir``: None (default) for
    ``<run folder>/goal_space`` (no files during ``-optimize``, where trials share no run folder), a relative path
    for a folder inside the run folder, ``False`` for no pictures at all. Each picture is also logged as the image
    ``curriculum/goal_space`` (tensorboard). The pictures are drawn by an iteration listener
    (:meth:`~sb3_goalgan.goalgan.GoalGANCallback.add_iteration_listener`, :meth:`plot_iteration`) that draws
    nothing while ``plot_dir`` is None.

    The state (GAN, optimisers, goal buffer, RNG, iteration clock) is saved beside every model the launcher saves
    (:meth:`save_beside`) and restored from beside the model of ``-i`` (:meth:`load_beside`).

    :param plot_dir: where the goal-space pictures go (see above)
    :param kwargs: the :class:`sb3_goalgan.goalgan.GoalGANCallback` arguments
    """

    def __init__(self, plot_dir: str | bool | None = None, **kwargs: Any) -> None:
        self._plot_pictures = plot_dir is not False
        folder = context.run_folder()
        if plot_dir is None or plot_dir is True:
            plot_dir = None if folder is None else os.path.join(folder, GOAL_SPACE_DIR)
        elif plot_dir is False:
            plot_dir = None
        elif folder is not None and not os.path.isabs(plot_dir):
            plot_dir = os.path.join(folder, plot_dir)
        elif folder is None and context.experiment is not None and not os.path.isabs(plot_dir):
            plot_dir = None  # -optimize: every trial would write over the same relative folder
        super().__init__(**kwargs)
        #: Folder of the goal-space pictures (None: no pictures, nor their tensorboard image).
        self.plot_dir: str | None = plot_dir
        self.add_iteration_listener(self._on_outer_iteration)
        self._seed_from_run = kwargs.get("seed") is None
        self._final_state: dict[str, Any] | None = None
        context.curriculum = self

    def _on_training_start(self) -> None:
        self._final_state = None
        super()._on_training_start()

    def _on_outer_iteration(self, curriculum: _GoalGANCallback, goid_fraction: float) -> None:
        if self.plot_dir is not None:
            self.plot_iteration(goid_fraction)

    def plot_iteration(self, goid_fraction: float) -> None:
        """The goal-space picture of the last outer iteration (drawn by the iteration listener), written to
        ``<plot_dir>/goals_<iteration>.png`` and logged as the image ``curriculum/goal_space``."""
        from sb3_goalgan.plotting import plot_curriculum_iteration

        out = None if self.plot_dir is None else os.path.join(self.plot_dir, f"goals_{self.iteration:04d}.png")
        figure = plot_curriculum_iteration(self, goid_fraction)
        _log_figure(self.logger, "curriculum/goal_space", figure, out)

    def _on_training_end(self) -> None:
        super()._on_training_end()
        # rl-zoo3 closes the envs before it saves the model: keep the state while they are open.
        self._final_state = self.state_dict()

    def save_beside(self, model_path: str) -> str:
        """Save the curriculum beside the model saved at ``model_path``; returns the file written.

        :param model_path: the model's zip
        """
        path = curriculum_path(model_path)
        state = self._final_state
        if state is None:
            try:
                state = self.state_dict()
            except (EOFError, BrokenPipeError, AttributeError, OSError):  # envs already closed (interrupted run)
                state = self._state_without_envs()
        import torch as th

        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        th.save(state, path)
        return path

    def _state_without_envs(self) -> dict[str, Any]:
        model, self.model = self.model, None  # type: ignore[assignment]
        try:
            return self.state_dict()
        finally:
            self.model = model

    def load_beside(self, model_path: str, required: bool = False) -> str | None:
        """Load the curriculum saved beside ``model_path`` (applied when training starts); returns its path.

        :param model_path: the model's zip
        :param required: raise if there is none (else warn that the curriculum starts over)
        """
        path = curriculum_path(model_path)
        if not os.path.exists(path):
            message = (
                f"no curriculum state {path} beside {model_path}: the {self.method} curriculum starts over "
                "(iteration 0, a new GAN)"
            )
            if required:
                raise FileNotFoundError(message)
            warnings.warn(message, stacklevel=2)
            return None
        try:
            self.load(path)
        except Exception as exc:  # noqa: BLE001  (torch's reader raises many kinds; each is reported with the file)
            raise CurriculumStateError(
                f"{path}: cannot read the curriculum state saved beside {model_path} ({type(exc).__name__}: {exc})"
            ) from exc
        return path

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
    :param plot: also draw the coverage map at each evaluation (``<run folder>/goal_space/coverage_<steps>.png``
        and the logger's image ``eval/coverage_map``)
    :param kwargs: the remaining :class:`sb3_goalgan.goals.CoverageEvalCallback` arguments

    Every evaluation (the one at the end of training included) is dumped to the logger at once, so that
    ``eval/coverage`` reaches tensorboard at its own step. During ``-optimize`` the trial's evaluation
    (:class:`CoverageTrialEvalCallback`) runs this callback's evaluation, which then has no schedule of its own.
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
        plot: bool = True,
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
        folder = context.run_folder()
        self.plot_dir = None if not plot or folder is None else os.path.join(folder, GOAL_SPACE_DIR)
        self.plot = plot
        #: Driven by the Optuna trial's evaluation (``-optimize``), not by ``eval_freq``.
        self.trial_driven = context.optimizing()
        if self.trial_driven:
            kwargs["eval_at_start"] = False
            kwargs["eval_at_end"] = False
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
        context.coverage = self

    def _on_step(self) -> bool:
        return True if self.trial_driven else super()._on_step()

    def _init_callback(self) -> None:
        if self.seed is None:
            self.seed = context.seed()
        self._curriculum = context.curriculum
        if self._method_from_run and self._curriculum is not None:
            self.method = self._curriculum.method
        super()._init_callback()

    def evaluate(self) -> Any:
        result = self._evaluate()
        if self.plot:
            from sb3_goalgan.plotting import plot_goal_space

            name = f"coverage_{self.num_timesteps:09d}.png"
            out = None if self.plot_dir is None else os.path.join(self.plot_dir, name)
            figure = plot_goal_space(
                self.adapter,
                coverage_result=result,
                title=f"{self.method}: coverage {result.coverage:.2f} at {self.num_timesteps} steps",
            )
            _log_figure(self.logger, "eval/coverage_map", figure, out)
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)
        return result

    def _evaluate(self) -> Any:
        if not (self.count_curriculum_steps and self._curriculum is not None):
            return super().evaluate()
        # Report learner + curriculum steps in the CSV (the x-axis of the benchmark runner).
        log_path, self.log_path = self.log_path, None
        try:
            result = super().evaluate()
        finally:
            self.log_path = log_path
        if log_path is not None:
            from sb3_goalgan.common.results import append_row

            steps = self.num_timesteps + int(self._curriculum.curriculum_env_steps)
            row = {"method": self.method, "env": self.env_id or "", "seed": self.seed, "env_steps": steps,
                   "coverage": result.coverage}
            append_row(log_path, row, "coverage")
        self.logger.record("eval/coverage_env_steps", self.num_timesteps + self._curriculum.curriculum_env_steps)
        return result


class CurriculumSaveCallback(BaseCallback):
    """Saves the run's curriculum beside each model rl-zoo3's own callbacks save during training: every
    ``--save-freq`` checkpoint (``rl_model_<steps>_steps_curriculum.pt``) and every new ``best_model.zip`` of
    ``--eval-freq``, so that ``-i`` and ``enjoy --load-checkpoint`` find it.

    Runs after those callbacks in the same callback list (the launcher's experiment manager appends it), so it sees
    the checkpoint and the new best of the same step; it saves nothing of its own otherwise.

    :param curriculum: the run's curriculum
    :param checkpoint: rl-zoo3's checkpoint callback (None without ``--save-freq``)
    :param evaluation: rl-zoo3's evaluation callback (None without ``--eval-freq``)
    """

    def __init__(self, curriculum: GoalGANCallback, checkpoint: CheckpointCallback | None = None,
                 evaluation: EvalCallback | None = None) -> None:
        super().__init__()
        self.curriculum = curriculum
        self.checkpoint = checkpoint
        self.evaluation = evaluation
        self._best = -np.inf

    def _on_step(self) -> bool:
        checkpoint = self.checkpoint
        if checkpoint is not None and checkpoint.n_calls % checkpoint.save_freq == 0:
            model_path = os.path.join(checkpoint.save_path, f"{checkpoint.name_prefix}_{self.num_timesteps}_steps.zip")
            path = self.curriculum.save_beside(model_path)
            if checkpoint.verbose >= 2:
                print(f"Saving curriculum to {path}")
        evaluation = self.evaluation
        if evaluation is not None and evaluation.best_mean_reward > self._best:
            self._best = evaluation.best_mean_reward
            if evaluation.best_model_save_path is not None:
                self.curriculum.save_beside(os.path.join(evaluation.best_model_save_path, "best_model.zip"))
        return True
