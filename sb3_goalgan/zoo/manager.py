"""rl-zoo3's ``ExperimentManager`` for this project's runs: overridden methods, no patched ones.

:class:`GoalExperimentManager` is what ``python -m sb3_goalgan.zoo train`` runs (rl-zoo3's own ``train()`` builds
it, see :mod:`sb3_goalgan.zoo.patches`). On top of rl-zoo3's behaviour it

- records the run for the YAML's callbacks (:mod:`sb3_goalgan.zoo.context`) and writes ``$SB3_GOALGAN_RUN_INFO``;
- checks every kwargs dict of the YAML entry before anything is built (:mod:`sb3_goalgan.zoo.checks`);
- turns the entry's hyperparameters into the learner's, the envs' and the callbacks' kwargs and the action noise
  through the builder the benchmark harness uses (:func:`sb3_goalgan.experiments.build.job_parts`: the zoo command a
  benchmark JSON records builds the job's model), ``replay_buffer_class: DemoHerReplayBuffer`` or a dotted class
  path included;
- records missing goalGAIL demonstrations (``--demo-episodes``);
- gives the eval env the YAML's ``env_kwargs`` (rl-zoo3 2.9.2 only does so with ``--env-kwargs`` on the command line);
- saves the Goal GAN curriculum beside every model it saves (:class:`~sb3_goalgan.zoo.callbacks.CurriculumSaveCallback`)
  and continues it with ``-i``, together with the step counts, logging to a new tensorboard folder.

Imports ``rl_zoo3`` (which patches Gymnasium's ``TimeLimit``): used by the launcher only.
"""

from __future__ import annotations

import contextlib
import io
import os
from typing import Any

from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

from sb3_goalgan.common.io import atomic_write_json
from sb3_goalgan.experiments import build
from sb3_goalgan.experiments.config import ZooEntry
from sb3_goalgan.zoo import checks, context
from sb3_goalgan.zoo.launcher import DEFAULT_DEMO_EPISODES, PROJECT_ALGOS, RUN_INFO_ENV


def curriculum() -> Any:
    """The run's zoo ``GoalGANCallback`` (None for runs without a curriculum)."""
    from sb3_goalgan.zoo.callbacks import GoalGANCallback

    return context.curriculum if isinstance(context.curriculum, GoalGANCallback) else None


class _ContinuedModel:
    """The model as rl-zoo3's ``learn`` sees it on ``-i``: its ``learn`` goes on from the saved step count.

    rl-zoo3 calls ``model.learn(n_timesteps, ...)``, which restarts ``num_timesteps`` at 0. A proxy (rather than an
    attribute set on the model) keeps the model itself untouched, so that every save during training pickles
    nothing of this.
    """

    def __init__(self, model: Any) -> None:
        self._model = model

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)

    def learn(self, *args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault("reset_num_timesteps", False)
        return self._model.learn(*args, **kwargs)


class GoalExperimentManager(ExperimentManager):
    """rl-zoo3's experiment manager with this project's additions (see the module docstring).

    :param args: rl-zoo3's ``ExperimentManager`` arguments
    :param demo_episodes: scripted-expert episodes recorded when a goalGAIL config's demonstrations are missing
    :param kwargs: rl-zoo3's ``ExperimentManager`` keyword arguments
    """

    def __init__(self, *args: Any, demo_episodes: int = DEFAULT_DEMO_EPISODES, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.demo_episodes = demo_episodes
        #: What the run is built from (the builder's parts of the entry and ``-params``), set by
        #: ``_preprocess_hyperparams``.
        self.parts: build.JobParts | None = None

    # -- set-up -----------------------------------------------------------------------------------------------------
    def setup_experiment(self) -> Any:
        context.set_experiment(self)
        _write_run_info(self)
        result = super().setup_experiment()
        if self.continue_training and curriculum() is not None:
            from sb3_goalgan.zoo.callbacks import CurriculumStateError

            try:
                path = curriculum().load_beside(self.trained_agent)
            except CurriculumStateError as exc:
                raise SystemExit(str(exc)) from exc
            if path is not None:
                print(f"Continuing the curriculum saved in {path}")
        return result

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        # rl-zoo3 prints the whole entry before anything reads it: check the YAML's callbacks and wrappers first, so
        # that a misspelled key's message is not buried under the entry's dump.
        dump = io.StringIO()
        with contextlib.redirect_stdout(dump):
            hyperparams, saved = super().read_hyperparameters()
        source = checks.Source(self.config, self.env_name.gym_id, set(self.custom_hyperparams or {}))
        try:
            checks.check_yaml_classes(hyperparams, source)
        except checks.YamlKeyError:
            print(dump.getvalue().splitlines()[0])  # "Loading hyperparameters from: <file>"
            raise
        print(dump.getvalue(), end="")
        return hyperparams, saved

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
        # The callbacks' and wrappers' keys were checked in read_hyperparameters, the only source of this dict.
        source = checks.Source(self.config, self.env_name.gym_id, set(self.custom_hyperparams or {}))
        try:
            self.parts = build.job_parts(ZooEntry(self.config, self.env_name.gym_id, hyperparams), self.algo)
        except ValueError as exc:  # names the file and entry; say which keys came from the command line
            given = f" (-params set {', '.join(sorted(source.overridden))})" if source.overridden else ""
            raise checks.YamlKeyError(f"{exc}{given}") from exc
        # rl-zoo3 builds the envs, wrappers, callbacks and the model from the builder's values.
        hyperparams = self.parts.zoo_hyperparams(hyperparams)
        self._prepare_demonstrations(hyperparams)
        try:
            result = super()._preprocess_hyperparams(hyperparams)  # builds the YAML's callbacks
        except (TypeError, ValueError) as exc:
            # A bad value (or a part's unknown setting, which the part names with its closest valid one) of an entry
            # that passed the checks above: say which file and entry.
            raise checks.YamlKeyError(f"{source.where('callback')}: {type(exc).__name__}: {exc}") from exc
        from rl_zoo3.utils import ALGOS

        checks.check_learner_kwargs(ALGOS[self.algo], result[0], source)
        if self._eval_env_kwargs_args is None:
            self.eval_env_kwargs = self.env_kwargs
        return result

    def _preprocess_action_noise(self, hyperparams: dict[str, Any], saved_hyperparams: dict[str, Any],
                                 env: Any) -> dict[str, Any]:
        if self.parts is not None and "noise_type" in hyperparams:
            # The builder's noise (an Optuna trial that chose none, --trial-id, has noise_type None: no action noise,
            # whatever the YAML says).
            hyperparams.pop("noise_type")
            hyperparams.pop("noise_std", None)
            hyperparams.pop("action_noise", None)
            noise = self.parts.action_noise(env.action_space)
            if noise is not None:
                hyperparams["action_noise"] = noise
        return super()._preprocess_action_noise(hyperparams, saved_hyperparams, env)

    def create_callbacks(self) -> None:
        from sb3_goalgan.zoo.callbacks import CurriculumSaveCallback

        super().create_callbacks()
        if curriculum() is None:
            return
        checkpoint = next((c for c in self.callbacks if isinstance(c, CheckpointCallback)), None)
        evaluation = next((c for c in self.callbacks if isinstance(c, EvalCallback)), None)
        if checkpoint is not None or evaluation is not None:
            # After rl-zoo3's own callbacks: it sees each checkpoint and each new best model of the same step.
            self.callbacks.append(CurriculumSaveCallback(curriculum(), checkpoint, evaluation))

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: Any) -> Any:
        hyperparams = dict(hyperparams)
        if self.algo in PROJECT_ALGOS and isinstance(hyperparams.get("replay_buffer_kwargs"), dict):
            # GoalGAIL keeps the demonstrations out of replay_buffer_kwargs (they are saved with the model):
            # SB3's load would set them back there and the buffer would get them twice.
            from sb3_goalgan.goalgail.buffers import as_demonstrations

            buffer_kwargs = dict(hyperparams["replay_buffer_kwargs"])
            demos = buffer_kwargs.pop("demonstrations", None)
            hyperparams["replay_buffer_kwargs"] = buffer_kwargs
            if demos is not None:
                hyperparams["demonstrations"] = as_demonstrations(demos)
        model = super()._load_pretrained_agent(hyperparams, env)
        buffer = getattr(model, "replay_buffer", None)
        if buffer is not None and buffer.size() == 0 and hasattr(model, "learning_starts"):
            # The step count goes on (see learn): warm up the empty replay buffer again before updates.
            model.learning_starts = model.num_timesteps + int(model.learning_starts)
        return model

    # -- training ---------------------------------------------------------------------------------------------------
    def learn(self, model: Any) -> None:
        if not self.continue_training:
            return super().learn(model)
        # rl-zoo3 restarts num_timesteps at 0 on -i: continue the counts (and the curriculum's clock) instead, into a
        # tensorboard folder of its own (SB3 would append to the latest one when the counts go on).
        if self.tensorboard_log is not None:
            import inspect

            from stable_baselines3.common.utils import configure_logger

            # The learner's own default run name (goalGAIL's None means its class name, as SB3's "SAC" / "TRPO").
            name = inspect.signature(model.learn).parameters["tb_log_name"].default or type(model).__name__
            model.set_logger(configure_logger(self.verbose, self.tensorboard_log, name, reset_num_timesteps=True))
        return super().learn(_ContinuedModel(model))

    def save_trained_model(self, model: Any) -> None:
        super().save_trained_model(model)
        if curriculum() is not None:
            path = curriculum().save_beside(f"{self.save_path}/{self.env_name}.zip")
            print(f"Saving curriculum to {path}")

    # -- helpers ----------------------------------------------------------------------------------------------------
    def _prepare_demonstrations(self, hyperparams: dict[str, Any]) -> None:
        """Record the config's demonstrations if its ``.npz`` path is missing (goalGAIL modes that use demos)."""
        if self.algo not in PROJECT_ALGOS or hyperparams.get("mode", "goalgail") in build.MODES_WITHOUT_DEMOS:
            return
        kwargs = hyperparams.get("replay_buffer_kwargs")
        if isinstance(kwargs, str):
            return  # a Python expression rl-zoo3 evaluates later: not ours to interpret
        path = (kwargs or {}).get("demonstrations") or hyperparams.get("demonstrations")
        if not isinstance(path, (str, os.PathLike)) or os.path.exists(path):
            return
        from sb3_goalgan.demos import record_demonstrations

        env_id = self.env_name.gym_id
        env_kwargs = dict(hyperparams.get("env_kwargs") or self.env_kwargs or {})
        print(f"Recording {self.demo_episodes} scripted-expert demonstrations of {env_id} to {path} (missing)")
        demos = record_demonstrations(env_id, self.demo_episodes, seed=0, **env_kwargs)
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        demos.save(path)


def _write_run_info(manager: Any) -> None:
    path = os.environ.get(RUN_INFO_ENV)
    if not path:
        return
    info = {
        "save_path": os.path.abspath(manager.save_path),
        "algo": manager.algo,
        "env": manager.env_name.gym_id,
        "seed": manager.seed,
        "log_folder": os.path.abspath(manager.log_folder),
    }
    atomic_write_json(path, info)  # read by the suite runner, which may be killed and rerun at any moment
