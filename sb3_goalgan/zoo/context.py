"""What the zoo callbacks need to know about the rl-zoo3 run they belong to.

rl-zoo3 builds the YAML's ``callback`` entries from their kwargs alone, before the model exists, so a callback
cannot be told the run folder, the ``--seed`` or the env id. The launcher's experiment manager
(:class:`~sb3_goalgan.zoo.manager.GoalExperimentManager`) records itself here when it sets a run up; the callbacks of
:mod:`sb3_goalgan.zoo.callbacks` read it.
"""

from __future__ import annotations

from typing import Any

#: The ``rl_zoo3.exp_manager.ExperimentManager`` of the run being set up or trained (None outside the launcher).
experiment: Any = None
#: The Goal GAN curriculum callback of that run, if any (the coverage callback adds its env steps).
curriculum: Any = None
#: The coverage callback built last (an ``-optimize`` trial's evaluation reports its coverage).
coverage: Any = None


def set_experiment(manager: Any) -> None:
    """Record the run being set up (and forget the callbacks of the previous one).

    :param manager: rl-zoo3's ``ExperimentManager``
    """
    global experiment, curriculum, coverage
    experiment = manager
    curriculum = None
    coverage = None


def optimizing() -> bool:
    """Whether the run is an ``-optimize`` search (trials have no run folder)."""
    return experiment is not None and bool(getattr(experiment, "optimize_hyperparameters", False))


def run_folder() -> str | None:
    """The run's log folder (``<log-folder>/<algo>/<env>_<n>``), None outside a run or during ``--optimize``."""
    if experiment is None or getattr(experiment, "optimize_hyperparameters", False):
        return None
    return str(experiment.save_path)


def env_id() -> str | None:
    return None if experiment is None else str(experiment.env_name.gym_id)


def env_kwargs(eval_env: bool = True) -> dict[str, Any]:
    if experiment is None:
        return {}
    # rl-zoo3 2.9.2 leaves eval_env_kwargs at {} when env_kwargs come from the YAML file and none from the
    # command line (it only aliases them before reading the file): fall back on env_kwargs then.
    if eval_env and getattr(experiment, "_eval_env_kwargs_args", None) is not None:
        return dict(experiment.eval_env_kwargs or {})
    return dict(experiment.env_kwargs or {})


def seed() -> int | None:
    return None if experiment is None else experiment.seed
