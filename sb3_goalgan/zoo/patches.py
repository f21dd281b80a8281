"""Every change the launcher makes to rl-zoo3, matplotlib or the Gymnasium registry that is not an extension point.

Everything else goes through rl-zoo3's own extension points: the YAML's ``callback:`` / ``env_wrapper:`` keys,
its registries (``ALGOS``, ``HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``) and a subclass of its
``ExperimentManager`` (:class:`~sb3_goalgan.zoo.manager.GoalExperimentManager`, overridden methods only). What is
left, each with the reason it cannot be an extension and the rl-zoo3 versions it was checked on (setup.cfg's range
of rl-zoo3 is what CI installs, constraints.txt's pin):

1. :func:`use_experiment_manager`: ``rl_zoo3.train.ExperimentManager`` -> the subclass. ``train()`` builds its
   argument parser and the manager in one function, so the manager class cannot be passed in. (2.9.2)
2. :func:`use_trial_evaluation`: ``rl_zoo3.exp_manager.TrialEvalCallback`` -> the coverage trial evaluation.
   ``ExperimentManager.objective`` builds it by that module name inside a 100-line method. (2.9.2)
3. :func:`enjoy_loader`: ``ALGOS[--algo]`` -> a loader, for the duration of one ``enjoy()``. ``enjoy()`` keeps its
   list of off-policy algorithms (loaded with a one-transition buffer) in a local and returns nothing, so the
   launcher could neither add goalGAIL to the list nor get the loaded model (for the coverage report). (2.9.2)
4. :func:`figures_saved_on_show`: ``matplotlib.pyplot.show`` -> save every open figure as PNG, for one plot
   script: rl-zoo3's plot scripts draw and ``show()``, they have no output-file option. (2.9.2)
5. :func:`add_success_info_to_mazes`: Gymnasium-Robotics' registered maze specs get
   :class:`~sb3_goalgan.zoo.wrappers.SuccessInfoWrapper` as an ``additional_wrappers`` entry (a Gymnasium registry
   feature), so that the SB3 ``Monitor`` rl-zoo3 puts over every env it builds (training, eval, ``enjoy``) finds
   ``is_success``: the YAML's ``env_wrapper`` is applied over the Monitor, too late. Not an rl-zoo3 patch; it holds
   for any rl-zoo3 that makes envs through ``gym.make`` / ``EnvSpec.make``. (2.9.2; gymnasium 1.4.0,
   gymnasium-robotics 1.4.2)
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

#: rl-zoo3 versions these patches were checked on.
CHECKED_RL_ZOO3 = ("2.9.2",)


def use_experiment_manager(factory: Callable[..., Any]) -> None:
    """Patch 1: make ``rl_zoo3.train.train()`` build its manager with ``factory`` (the subclass, or a partial of it).

    :param factory: called with ``ExperimentManager``'s arguments
    """
    import rl_zoo3.train

    rl_zoo3.train.ExperimentManager = factory  # type: ignore[attr-defined]


def use_trial_evaluation(callback_class: type) -> None:
    """Patch 2: the Optuna trial evaluation ``ExperimentManager.objective`` builds.

    :param callback_class: a subclass of rl-zoo3's ``TrialEvalCallback``
    """
    from rl_zoo3 import exp_manager

    exp_manager.TrialEvalCallback = callback_class  # type: ignore[attr-defined]


@contextlib.contextmanager
def enjoy_loader(algos: dict[str, Any], algo: str, loader: Any) -> Iterator[None]:
    """Patch 3: ``algos[algo]`` is ``loader`` (an object with the algorithm's ``load``) inside the block.

    :param algos: rl-zoo3's ``ALGOS``
    :param algo: the ``--algo`` of the ``enjoy`` call
    :param loader: what ``enjoy()`` calls ``.load(path, **kwargs)`` on
    """
    saved = algos[algo]
    algos[algo] = loader
    try:
        yield
    finally:
        algos[algo] = saved


@contextlib.contextmanager
def figures_saved_on_show(save: Callable[[], None]) -> Iterator[None]:
    """Patch 4: ``plt.show()`` calls ``save()`` first (then shows, unless the backend is Agg) inside the block.

    :param save: writes (and closes) the open figures
    """
    import matplotlib
    import matplotlib.pyplot as plt

    show = plt.show

    def show_and_save(*args: Any, **kwargs: Any) -> None:
        save()
        if matplotlib.get_backend().lower() != "agg":
            show(*args, **kwargs)

    plt.show = show_and_save  # type: ignore[assignment]
    try:
        yield
    finally:
        plt.show = show  # type: ignore[assignment]


#: Entry point of the wrapper patch 5 adds (importable in ``SubprocVecEnv`` workers).
SUCCESS_WRAPPER_ENTRY_POINT = "sb3_goalgan.zoo.wrappers:SuccessInfoWrapper"


def _is_maze(spec: Any) -> bool:
    return "maze" in str(spec.entry_point).lower()


def add_success_info_to_mazes() -> list[str]:
    """Patch 5: the registered Gymnasium-Robotics mazes report ``is_success`` (idempotent); returns their ids."""
    import gymnasium as gym
    from gymnasium.envs.registration import WrapperSpec

    wrapper = WrapperSpec("SuccessInfoWrapper", SUCCESS_WRAPPER_ENTRY_POINT, {})
    changed = []
    for env_id, spec in list(gym.registry.items()):
        if not _is_maze(spec) or callable(spec.entry_point):
            continue
        if any(w.entry_point == SUCCESS_WRAPPER_ENTRY_POINT for w in spec.additional_wrappers):
            continue
        gym.registry[env_id] = dataclasses.replace(spec, additional_wrappers=(*spec.additional_wrappers, wrapper))
        changed.append(env_id)
    return changed
