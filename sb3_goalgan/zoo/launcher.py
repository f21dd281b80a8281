"""rl-zoo3 launcher: registers this project's algorithms and envs, then runs rl-zoo3's own ``train`` / ``enjoy``.

::

    python -m sb3_goalgan.zoo train --algo goalgail --env FetchPickAndPlace-v4 -conf zoo_configs/goalgail.yml
    python -m sb3_goalgan.zoo train --algo trpo --env PointMaze_UMaze-v3 -conf zoo_configs/goalgan_trpo.yml \\
        --goal-method uniform_feasible --seed 1
    python -m sb3_goalgan.zoo enjoy --algo goalgail --env FetchReach-v4 -f logs --no-render -n 500
    python -m sb3_goalgan.zoo plots -a trpo -e PointMaze_UMaze-v3 -f logs   # = python -m rl_zoo3.plots.all_plots

Every rl-zoo3 flag keeps its meaning (``-n``, ``--seed``, ``--eval-freq``, ``-params``, ``-P``, ``--optimize``
with ``--storage`` / ``--study-name``, ``-tb``, ``-i``, ``--save-freq``, ...). The launcher adds flags of its own,
removed before rl-zoo3 sees the arguments (also listed by ``train -h`` / ``enjoy -h`` / ``plots -h``):

- ``--goal-method M`` (train): run the config's Goal GAN curriculum callback with ``method=M`` (a baseline such as
  ``uniform`` or ``oracle``), passed on to rl-zoo3 as a ``-params callback:[...]`` override, so the run's
  ``config.yml`` records it;
- ``--demo-episodes N`` (train, default 20): if the config's ``replay_buffer_kwargs: {demonstrations: PATH}``
  does not exist, record ``N`` scripted-expert episodes there first (:func:`sb3_goalgan.demos.record_demonstrations`);
- ``--coverage`` / ``--no-coverage`` and ``--coverage-rollouts K`` (enjoy): also report Goal GAN coverage of the
  loaded model on the coverage grid (automatic for curriculum runs);
- ``plots [all_plots|plot_train|plot_from_file] ... [--png-dir DIR]``: rl-zoo3's plot scripts, writing every figure
  as a PNG (headless).

Curriculum runs (a ``GoalGANCallback`` in the YAML) save the curriculum beside every model they save
(``<model>_curriculum.pt``: at the end, at ``--save-freq`` checkpoints and with ``best_model.zip``); ``-i MODEL.zip``
continues it (and the step counts), ``enjoy`` reports its state. Their ``-optimize`` objective is coverage.

What :func:`register` adds to rl-zoo3 (in-process, idempotent):

- ``ALGOS["goalgail"] = GoalGAIL`` and its Optuna sampler / converter in ``rl_zoo3.hyperparams_opt``;
- the Gymnasium-Robotics and ``sb3_goalgan/PointMass*`` env ids;
- ``DemoHerReplayBuffer`` as a name usable in the YAML's ``replay_buffer_class`` string (rl-zoo3 ``eval``s it);
- a hook on ``ExperimentManager`` that records the run for :mod:`sb3_goalgan.zoo.callbacks`, gives the eval env
  the YAML's ``env_kwargs`` (rl-zoo3 2.9.2 only does so when ``--env-kwargs`` is also given on the command line),
  records missing demonstrations, checks ``DemoHerReplayBuffer``'s ``replay_buffer_kwargs`` keys, saves and
  restores the curriculum, continues ``-i`` runs' step counts, and writes ``$SB3_GOALGAN_RUN_INFO`` (JSON: the run
  folder) when that variable is set (the benchmark suite uses it to find each job's folder);
- Gymnasium-Robotics mazes report ``is_success`` inside the Monitor
  (:class:`~sb3_goalgan.zoo.wrappers.SuccessInfoWrapper` under it), so that ``monitor.csv`` has the column
  ``plot_train -y success`` reads, as for Fetch.

Importing ``rl_zoo3`` patches Gymnasium's ``TimeLimit`` globally: that is why only this subpackage imports it.
"""

from __future__ import annotations

import ast
import contextlib
import copy
import difflib
import functools
import inspect
import io
import os
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import yaml

from sb3_goalgan.common.io import atomic_write_json
from sb3_goalgan.zoo import context

#: Algorithms this project adds to rl-zoo3's ``ALGOS``.
#: ``goalgail`` is GoalGAIL (DDPG); the others are the same parts on TD3, SAC and sb3-contrib's TQC.
PROJECT_ALGOS = ("goalgail", "goalgail_td3", "goalgail_sac", "goalgail_tqc")
#: Environment variable naming a JSON file the launcher writes the run folder to.
RUN_INFO_ENV = "SB3_GOALGAN_RUN_INFO"
DEFAULT_DEMO_EPISODES = 20
_GOALGAN_CALLBACK_SUFFIX = "GoalGANCallback"

_registered = False
_demo_episodes = DEFAULT_DEMO_EPISODES
# Gymnasium-Robotics prints this notice (about AdroitHand envs this project never uses) on every import.
_ROBOTICS_NOTICE = "AdroitHand"


def import_robotics_quietly() -> Any:
    """``import gymnasium_robotics`` without the AdroitHand notice it prints to stderr (other output is kept)."""
    if "gymnasium_robotics" in sys.modules:
        return sys.modules["gymnasium_robotics"]
    captured = io.StringIO()
    with contextlib.redirect_stderr(captured):
        import gymnasium_robotics
    for line in captured.getvalue().splitlines():
        if _ROBOTICS_NOTICE not in line:
            print(line, file=sys.stderr)
    return gymnasium_robotics


def register() -> None:
    """Make rl-zoo3 know goalGAIL and this project's envs (idempotent)."""
    global _registered
    if _registered:
        return
    import gymnasium as gym

    gymnasium_robotics = import_robotics_quietly()
    from rl_zoo3 import exp_manager, hyperparams_opt
    from rl_zoo3 import utils as zoo_utils
    from rl_zoo3.utils import ALGOS as ZOO_ALGOS

    import sb3_goalgan.envs  # noqa: F401  (registers sb3_goalgan/PointMass*-v0)
    from sb3_goalgan.goalgail import ALGOS, DemoHerReplayBuffer
    from sb3_goalgan.zoo.hyperparams import convert_goalgail_params, sample_goalgail_params
    from sb3_goalgan.zoo.trial import CoverageTrialEvalCallback

    gym.register_envs(gymnasium_robotics)
    for name, algo_class in ALGOS.items():
        learner = name.removeprefix("goalgail").removeprefix("_") or "td3"  # DDPG's sampler is TD3's
        ZOO_ALGOS.setdefault(name, algo_class)
        hyperparams_opt.HYPERPARAMS_SAMPLER.setdefault(
            name, functools.partial(sample_goalgail_params, learner=learner))
        hyperparams_opt.HYPERPARAMS_CONVERTER.setdefault(name, convert_goalgail_params)
    exp_manager.DemoHerReplayBuffer = DemoHerReplayBuffer  # for `replay_buffer_class: DemoHerReplayBuffer`
    exp_manager.TrialEvalCallback = CoverageTrialEvalCallback  # -optimize: coverage for curriculum configs
    for module in (exp_manager, zoo_utils):  # training envs, eval envs and enjoy's test env
        module.make_vec_env = _success_make_vec_env(module.make_vec_env)
    _install_hooks(exp_manager.ExperimentManager)
    _registered = True


def _is_maze(env_id: str) -> bool:
    import gymnasium as gym

    spec = gym.registry.get(env_id)
    entry = "" if spec is None else str(spec.entry_point)
    return "maze" in entry.lower()


class _SuccessEnvFactory:
    """``gym.make(env_id, **kwargs)`` (with SB3's ``render_mode`` default) under :class:`SuccessInfoWrapper`;
    a class rather than a closure so that ``--vec-env subproc`` can pickle it."""

    def __init__(self, env_id: str) -> None:
        self.env_id = env_id

    def __call__(self, **env_kwargs: Any) -> Any:
        import gymnasium as gym

        from sb3_goalgan.zoo.wrappers import SuccessInfoWrapper

        try:
            env = gym.make(self.env_id, **{"render_mode": "rgb_array", **env_kwargs})
        except TypeError:
            env = gym.make(self.env_id, **env_kwargs)
        return SuccessInfoWrapper(env)


def _success_make_vec_env(make_vec_env: Callable[..., Any]) -> Callable[..., Any]:
    """SB3's ``make_vec_env`` that puts :class:`SuccessInfoWrapper` under the Monitor of maze envs."""
    if getattr(make_vec_env, "_sb3_goalgan", False):
        return make_vec_env

    @functools.wraps(make_vec_env)
    def wrapped(env_id: Any, *args: Any, **kwargs: Any) -> Any:
        if isinstance(env_id, str) and _is_maze(env_id):
            env_id = _SuccessEnvFactory(env_id)
        return make_vec_env(env_id, *args, **kwargs)

    wrapped._sb3_goalgan = True  # type: ignore[attr-defined]
    return wrapped


def _install_hooks(manager_cls: type) -> None:  # noqa: C901
    if getattr(manager_cls, "_sb3_goalgan_hooked", False):
        return
    setup_experiment = manager_cls.setup_experiment
    preprocess = manager_cls._preprocess_hyperparams
    action_noise = manager_cls._preprocess_action_noise
    create_callbacks = manager_cls.create_callbacks
    load_pretrained = manager_cls._load_pretrained_agent
    learn = manager_cls.learn
    save_trained_model = manager_cls.save_trained_model

    def hooked_setup_experiment(self: Any) -> Any:
        context.set_experiment(self)
        _write_run_info(self)
        result = setup_experiment(self)
        if self.continue_training and _curriculum() is not None:
            path = _curriculum().load_beside(self.trained_agent)
            if path is not None:
                print(f"Continuing the curriculum saved in {path}")
        return result

    def hooked_preprocess(self: Any, hyperparams: dict[str, Any]) -> Any:
        _prepare_demonstrations(self, hyperparams)
        result = preprocess(self, hyperparams)
        _check_buffer_kwargs(self, result[0])
        if self._eval_env_kwargs_args is None:
            self.eval_env_kwargs = self.env_kwargs
        return result

    def hooked_action_noise(self: Any, hyperparams: dict[str, Any], saved: dict[str, Any], env: Any) -> Any:
        if "noise_type" in hyperparams and hyperparams["noise_type"] is None:
            # An Optuna trial that chose no noise (--trial-id): no action noise, whatever the YAML says.
            hyperparams.pop("noise_type")
            hyperparams.pop("noise_std", None)
            hyperparams.pop("action_noise", None)
        return action_noise(self, hyperparams, saved, env)

    def hooked_create_callbacks(self: Any) -> None:
        from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

        from sb3_goalgan.zoo.callbacks import CurriculumCheckpointCallback, CurriculumEvalCallback

        create_callbacks(self)
        for callback in self.callbacks:
            if type(callback) is CheckpointCallback:
                callback.__class__ = CurriculumCheckpointCallback
            elif type(callback) is EvalCallback:
                callback.__class__ = CurriculumEvalCallback

    def hooked_load_pretrained(self: Any, hyperparams: dict[str, Any], env: Any) -> Any:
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
        model = load_pretrained(self, hyperparams, env)
        buffer = getattr(model, "replay_buffer", None)
        if buffer is not None and buffer.size() == 0 and hasattr(model, "learning_starts"):
            # The step count goes on (see learn): warm up the empty replay buffer again before updates.
            model.learning_starts = model.num_timesteps + int(model.learning_starts)
        return model

    def hooked_learn(self: Any, model: Any) -> None:
        if not self.continue_training:
            return learn(self, model)
        # rl-zoo3 restarts num_timesteps at 0 on -i: continue the counts (and the curriculum's clock) instead.
        model.learn = functools.partial(model.learn, reset_num_timesteps=False)
        try:
            return learn(self, model)
        finally:
            del model.learn

    def hooked_save_trained_model(self: Any, model: Any) -> None:
        save_trained_model(self, model)
        if _curriculum() is not None:
            path = _curriculum().save_beside(f"{self.save_path}/{self.env_name}.zip")
            print(f"Saving curriculum to {path}")

    manager_cls.setup_experiment = hooked_setup_experiment
    manager_cls._preprocess_hyperparams = hooked_preprocess
    manager_cls._preprocess_action_noise = hooked_action_noise
    manager_cls.create_callbacks = hooked_create_callbacks
    manager_cls._load_pretrained_agent = hooked_load_pretrained
    manager_cls.learn = hooked_learn
    manager_cls.save_trained_model = hooked_save_trained_model
    manager_cls._sb3_goalgan_hooked = True


def _curriculum() -> Any:
    """The run's zoo ``GoalGANCallback`` (None for runs without a curriculum)."""
    from sb3_goalgan.zoo.callbacks import GoalGANCallback

    return context.curriculum if isinstance(context.curriculum, GoalGANCallback) else None


def _check_buffer_kwargs(manager: Any, hyperparams: dict[str, Any]) -> None:
    """Name an unknown ``replay_buffer_kwargs`` key of a ``DemoHerReplayBuffer`` (a typo such as ``demonstration``
    would otherwise surface as GoalGAIL's "needs demonstrations")."""
    from sb3_goalgan.goalgail import DemoHerReplayBuffer

    buffer_class = hyperparams.get("replay_buffer_class")
    kwargs = hyperparams.get("replay_buffer_kwargs")
    if not (isinstance(buffer_class, type) and issubclass(buffer_class, DemoHerReplayBuffer)) or not kwargs:
        return
    known: set[str] = set()
    for cls in buffer_class.__mro__:
        init = cls.__dict__.get("__init__")
        if init is not None:
            known |= set(inspect.signature(init).parameters)
    known -= {"self", "args", "kwargs", "buffer_size", "observation_space", "action_space", "env", "device", "n_envs"}
    unknown = sorted(set(kwargs) - known)
    if unknown:
        hints = {key: difflib.get_close_matches(key, sorted(known), n=1) for key in unknown}
        said = ", ".join(f"{key!r}" + (f" (did you mean {hints[key][0]!r}?)" if hints[key] else "") for key in unknown)
        raise SystemExit(
            f"replay_buffer_kwargs of the {manager.env_name.gym_id} entry: unknown key {said} for "
            f"{buffer_class.__name__}; its keys are {sorted(known)}"
        )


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


def _prepare_demonstrations(manager: Any, hyperparams: dict[str, Any]) -> None:
    """Record the config's demonstrations if its ``.npz`` path is missing (goalGAIL modes that use demos)."""
    if manager.algo not in PROJECT_ALGOS or hyperparams.get("mode", "goalgail") == "her":
        return
    kwargs = hyperparams.get("replay_buffer_kwargs")
    if isinstance(kwargs, str):
        return  # a Python expression rl-zoo3 evaluates later: not ours to interpret
    path = (kwargs or {}).get("demonstrations") or hyperparams.get("demonstrations")
    if not isinstance(path, (str, os.PathLike)) or os.path.exists(path):
        return
    from sb3_goalgan.demos import record_demonstrations

    env_id = manager.env_name.gym_id
    env_kwargs = dict(hyperparams.get("env_kwargs") or manager.env_kwargs or {})
    print(f"Recording {_demo_episodes} scripted-expert demonstrations of {env_id} to {path} (missing)")
    demos = record_demonstrations(env_id, _demo_episodes, seed=0, **env_kwargs)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    demos.save(path)


# -- argument handling -------------------------------------------------------------------------------------------
def _pop_option(argv: list[str], *names: str) -> str | None:
    """Remove ``--name VALUE`` / ``--name=VALUE`` from ``argv`` and return VALUE (the last one given)."""
    value = None
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg in names:
            if i + 1 >= len(argv):
                raise SystemExit(f"{arg} needs a value")
            value = argv[i + 1]
            del argv[i : i + 2]
            continue
        key, eq, rest = arg.partition("=")
        if eq and key in names:
            value = rest
            del argv[i]
            continue
        i += 1
    return value


def _read_option(argv: Sequence[str], *names: str) -> str | None:
    return _pop_option(list(argv), *names)


def load_config_entry(conf_file: str, env_id: str) -> dict[str, Any]:
    """The hyperparameters rl-zoo3 would use for ``env_id`` in a YAML file (its entry, else ``default``)."""
    with open(conf_file) as f:
        config = yaml.safe_load(f)
    if env_id in config:
        return copy.deepcopy(config[env_id])
    if "default" in config:
        return copy.deepcopy(config["default"])
    raise KeyError(f"{conf_file} has no entry for {env_id} (and no 'default')")


def goal_method_override(conf_file: str, env_id: str, method: str) -> str:
    """A ``-params`` item (``callback:[...]``) that runs the config's callbacks with the curriculum ``method``."""
    from sb3_goalgan.goalgan import METHODS

    if method not in METHODS:
        raise SystemExit(f"--goal-method: unknown method {method!r}; choose one of {METHODS}")
    callbacks = load_config_entry(conf_file, env_id).get("callback")
    callbacks = callbacks if isinstance(callbacks, list) else [callbacks] if callbacks else []
    found = False
    for entry in callbacks:
        if isinstance(entry, dict):
            (name, kwargs), = entry.items()
            if str(name).endswith(_GOALGAN_CALLBACK_SUFFIX):
                kwargs = dict(kwargs or {})
                kwargs["method"] = method
                entry[name] = kwargs
                found = True
    if not found:
        raise SystemExit(f"--goal-method: the {env_id} entry of {conf_file} has no GoalGANCallback callback")
    return f"callback:{callbacks!r}"


def _add_hyperparam(argv: list[str], item: str) -> None:
    """Add ``key:value`` to the ``-params`` list (a second ``-params`` flag would replace the first)."""
    key = item.split(":", 1)[0]
    for i, arg in enumerate(argv):
        if arg in ("-params", "--hyperparams"):
            j = i + 1
            while j < len(argv) and not argv[j].startswith("-"):
                if argv[j].split(":", 1)[0] == key:
                    raise SystemExit(f"{key} is set both by -params and by a launcher flag")
                j += 1
            argv.insert(j, item)
            return
    argv.extend(["-params", item])


@contextlib.contextmanager
def _argv(prog: str, argv: Sequence[str]) -> Iterator[None]:
    saved = sys.argv
    sys.argv = [prog, *argv]
    try:
        yield
    finally:
        sys.argv = saved


def _check_literal(item: str) -> None:
    # Fail here, with the launcher's message, rather than inside rl-zoo3's eval.
    ast.literal_eval(item.split(":", 1)[1])


_DICT_OPTIONS = ("-params", "--hyperparams", "--env-kwargs", "--eval-env-kwargs")


def _quote_bare_words(argv: list[str]) -> None:
    """Make ``-params`` / ``--env-kwargs`` items rl-zoo3 would fail to ``eval`` work, or fail with their name.

    rl-zoo3 ``eval``s each ``key:value``; a bare word that is no Python name (``mode:her``) is meant as a string
    and is quoted here (``mode:'her'``); any other value that does not evaluate stops the run naming the item.
    """
    import rl_zoo3.utils as zoo_utils

    namespace = dict(vars(zoo_utils))
    in_dict = False
    for i, arg in enumerate(argv):
        if arg in _DICT_OPTIONS:
            in_dict = True
            continue
        if arg.startswith("-") and ":" not in arg:
            in_dict = False
        if not in_dict:
            continue
        key, colon, value = arg.partition(":")
        if not colon:
            raise SystemExit(f"{arg!r}: -params / --env-kwargs items are key:value")
        try:
            eval(value, dict(namespace))  # what rl-zoo3's StoreDict does, in the same namespace
        except NameError:
            if value.strip().isidentifier():
                argv[i] = f"{key}:{value.strip()!r}"
                continue
            message = f"{arg!r}: {value!r} names nothing Python knows; quote a string: {key}:\"'{value}'\""
            raise SystemExit(message) from None
        except Exception as exc:  # noqa: BLE001  (any error of the expression, reported with the item)
            raise SystemExit(f"{arg!r}: the value {value!r} is not a Python expression ({exc})") from exc


def _help_requested(argv: Sequence[str]) -> bool:
    return any(arg in ("-h", "--help") for arg in argv)


TRAIN_FLAGS = """
sb3-goalgan train options (besides rl-zoo3's above):
  --goal-method M       run the config's GoalGANCallback with method M (goalgan, fit_all, uniform,
                        uniform_feasible, uniform_l2, oracle); recorded in config.yml as a -params override
  --demo-episodes N     episodes recorded when the config's demonstrations .npz is missing (default 20)
  -i MODEL.zip          (rl-zoo3's) also continues the curriculum saved beside the model and the step counts
"""
ENJOY_FLAGS = """
sb3-goalgan enjoy options (besides rl-zoo3's above):
  --coverage            also report Goal GAN coverage on the coverage grid (default for curriculum runs)
  --no-coverage         do not
  --coverage-rollouts K rollouts per goal of that coverage (default 1)
"""
PLOTS_FLAGS = """
sb3-goalgan plots [all_plots|plot_train|plot_from_file] [rl-zoo3 arguments] [--png-dir DIR]
  every figure is also written as DIR/<command>_<figure name>.png (default: beside -o, else the -f / -i folder);
  env ids with '/' are accepted as given (sb3_goalgan/PointMass2D-v0 = sb3_goalgan-PointMass2D-v0)
"""


def _run_zoo(prog: str, args: Sequence[str], function: Callable[[], Any], flags: str) -> Any:
    """Run an rl-zoo3 entry point with ``args``; with ``-h``, add this launcher's own flags to its help."""
    with _argv(prog, args):
        if not _help_requested(args):
            return function()
        try:
            function()
        finally:
            print(flags)


# -- commands ----------------------------------------------------------------------------------------------------
def train(argv: Sequence[str] | None = None) -> None:
    """``rl_zoo3.train.train()`` with this project registered (``argv``: rl-zoo3's train arguments)."""
    global _demo_episodes
    args = list(sys.argv[1:] if argv is None else argv)
    method = _pop_option(args, "--goal-method")
    episodes = _pop_option(args, "--demo-episodes")
    _demo_episodes = DEFAULT_DEMO_EPISODES if episodes is None else int(episodes)
    if method is not None:
        conf = _read_option(args, "-conf", "--conf-file")
        env_id = _read_option(args, "--env")
        if conf is None or env_id is None:
            raise SystemExit("--goal-method needs -conf FILE.yml and --env ENV_ID")
        item = goal_method_override(conf, env_id, method)
        _check_literal(item)
        _add_hyperparam(args, item)
    register()
    from rl_zoo3.train import train as zoo_train

    _quote_bare_words(args)
    _run_zoo("sb3-goalgan train", args, zoo_train, TRAIN_FLAGS)


class _EnjoyLoader:
    """Records the model ``enjoy`` loads (for the coverage report) and loads goalGAIL with a one-transition replay
    buffer, as rl-zoo3 does for its off-policy algorithms (its list is a local of ``enjoy()``)."""

    def __init__(self, cls: type, small_buffer: bool) -> None:
        self.cls = cls
        self.small_buffer = small_buffer
        self.model: Any = None
        self.path: str | None = None

    def load(self, path: str, **kwargs: Any) -> Any:
        if self.small_buffer:
            kwargs.setdefault("buffer_size", 1)
        self.model = self.cls.load(path, **kwargs)
        self.path = str(path)
        return self.model


def _callback_entries(hyperparams: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The YAML's ``callback`` entries by class name (``{"GoalGANCallback": kwargs, ...}``)."""
    callbacks = hyperparams.get("callback")
    if isinstance(callbacks, str):
        try:
            callbacks = ast.literal_eval(callbacks)
        except (ValueError, SyntaxError):
            callbacks = [callbacks]
    callbacks = callbacks if isinstance(callbacks, list) else [callbacks] if callbacks else []
    entries: dict[str, dict[str, Any]] = {}
    for entry in callbacks:
        if isinstance(entry, dict):
            for name, kwargs in entry.items():
                entries[str(name).rsplit(".", 1)[-1]] = dict(kwargs or {})
        elif isinstance(entry, str):
            entries[entry.rsplit(".", 1)[-1]] = {}
    return entries


def report_coverage(
    model: Any, model_path: str, env_id: str, n_rollouts: int = 1, deterministic: bool = True, seed: int = 0
) -> float:
    """Print (and return) the coverage of ``model`` on ``env_id``'s coverage grid, with the run's settings.

    The env kwargs and the adapter kwargs are the run's (``<run>/<env>/config.yml`` and ``args.yml``); the
    curriculum saved beside the model, if any, is described too.

    :param model: the loaded model
    :param model_path: its zip (in the run folder)
    :param env_id: the env id
    :param n_rollouts: episodes per goal
    :param deterministic: use the deterministic policy
    :param seed: seed of the evaluation's episode resets
    """
    import gymnasium as gym
    import yaml as _yaml

    from sb3_goalgan.goals import make_adapter
    from sb3_goalgan.goals.coverage import evaluate_coverage
    from sb3_goalgan.zoo.callbacks import curriculum_path

    run = os.path.dirname(os.path.abspath(model_path))
    params = os.path.join(run, env_id.replace("/", "-"))
    hyperparams: dict[str, Any] = {}
    if os.path.isfile(os.path.join(params, "config.yml")):
        with open(os.path.join(params, "config.yml")) as f:
            hyperparams = dict(_yaml.load(f, Loader=_yaml.UnsafeLoader) or {})
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    if os.path.isfile(os.path.join(params, "args.yml")):
        with open(os.path.join(params, "args.yml")) as f:
            saved_args = _yaml.load(f, Loader=_yaml.UnsafeLoader) or {}
        env_kwargs = dict(saved_args.get("env_kwargs") or env_kwargs)
    entries = _callback_entries(hyperparams)
    adapter_kwargs = dict(
        entries.get("CoverageEvalCallback", {}).get("adapter_kwargs")
        or entries.get(_GOALGAN_CALLBACK_SUFFIX, {}).get("adapter_kwargs")
        or {}
    )
    env = gym.make(env_id, **env_kwargs)
    try:
        adapter = make_adapter(env, **adapter_kwargs)
        result = evaluate_coverage(model, env, adapter=adapter, n_rollouts=n_rollouts, deterministic=deterministic,
                                   seed=seed)
    finally:
        env.close()
    print(f"Coverage: {result.coverage:.3f} ({len(result.goals)} goals x {n_rollouts} rollouts, "
          f"{result.env_steps} env steps)")
    state_path = curriculum_path(model_path)
    if os.path.exists(state_path):
        import torch as th

        state = th.load(state_path, weights_only=False)
        buffer = state.get("buffer") or {}
        n_buffer = len(buffer.get("goals", [])) if isinstance(buffer, dict) else 0
        print(f"Curriculum ({state_path}): {state['method']}, iteration {state['iteration']}, "
              f"{state['curriculum_env_steps']} labelling env steps, goal buffer {n_buffer} goals")
    return float(result.coverage)


def _is_curriculum_run(model_path: str, env_id: str) -> bool:
    run = os.path.dirname(os.path.abspath(model_path))
    config = os.path.join(run, env_id.replace("/", "-"), "config.yml")
    if not os.path.isfile(config):
        return False
    with open(config) as f:
        text = f.read()
    return _GOALGAN_CALLBACK_SUFFIX in text or "CoverageEvalCallback" in text


def enjoy(argv: Sequence[str] | None = None) -> None:
    """``rl_zoo3.enjoy.enjoy()`` with this project registered; then Goal GAN coverage of the loaded model
    (``--coverage``; automatic for curriculum runs, ``--no-coverage`` to skip)."""
    args = list(sys.argv[1:] if argv is None else argv)
    want = None
    if "--coverage" in args:
        args.remove("--coverage")
        want = True
    if "--no-coverage" in args:
        args.remove("--no-coverage")
        want = False
    rollouts = _pop_option(args, "--coverage-rollouts")
    register()
    from rl_zoo3.enjoy import enjoy as zoo_enjoy
    from rl_zoo3.utils import ALGOS

    algo = _read_option(args, "--algo") or "ppo"
    env_id = _read_option(args, "--env") or "CartPole-v1"
    saved = dict(ALGOS)
    loader = _EnjoyLoader(ALGOS[algo], small_buffer=algo in PROJECT_ALGOS) if algo in ALGOS else None
    if loader is not None:
        ALGOS[algo] = loader  # type: ignore[assignment]
    try:
        _run_zoo("sb3-goalgan enjoy", args, zoo_enjoy, ENJOY_FLAGS)
    finally:
        ALGOS.clear()
        ALGOS.update(saved)
    if loader is None or loader.model is None or loader.path is None:
        return
    if want is None:
        want = _is_curriculum_run(loader.path, env_id)
    if want:
        seed = _read_option(args, "--seed")
        report_coverage(loader.model, loader.path, env_id, n_rollouts=int(rollouts or 1),
                        deterministic="--stochastic" not in args, seed=int(seed or 0))


PLOT_COMMANDS = ("all_plots", "plot_train", "plot_from_file")


def _results_with_run_axis(path: str) -> str:
    """``all_plots -o`` results where every ``last_evals`` has its run axis; returns the file to plot from.

    ``all_plots`` squeezes the run axis away when an env has one run, and ``plot_from_file`` then fails on the
    scalar; a fixed copy (``<name>.runs.pkl`` beside it) is written when needed.
    """
    import pickle

    import numpy as np

    with open(path, "rb") as f:
        results = pickle.load(f)
    changed = False
    for env, entries in results.items():
        if env == "results_table" or not isinstance(entries, dict):
            continue
        for entry in entries.values():
            if isinstance(entry, dict) and np.ndim(entry.get("last_evals", [])) == 0:
                entry["last_evals"] = np.atleast_1d(entry["last_evals"])
                changed = True
    if not changed:
        return path
    fixed = path[: -len(".pkl")] + ".runs.pkl"
    with open(fixed, "wb") as f:
        pickle.dump(results, f)
    return fixed


def _figure_file(figure: Any, used: set[str], prefix: str) -> str:
    label = figure.get_label() or ""
    if not label and figure.axes:
        label = figure.axes[0].get_title()
    name = prefix + (re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("_") or f"figure_{figure.number}")
    base, k = name, 1
    while name in used:
        k += 1
        name = f"{base}_{k}"
    used.add(name)
    return name + ".png"


def plots(argv: Sequence[str] | None = None) -> list[str]:
    """rl-zoo3's plot scripts (``all_plots`` by default, ``plot_train``, ``plot_from_file``), every figure also
    written as a PNG (headless: the Agg backend when there is no display); returns the PNG paths.

    ``-e`` env ids with ``/`` are given as folder names (``/`` -> ``-``), which is what the scripts match.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    command = args.pop(0) if args and args[0] in PLOT_COMMANDS else "all_plots"
    png_dir = _pop_option(args, "--png-dir")
    import matplotlib

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    option = "-e" if "-e" in args else "--env"
    if option in args:
        i = args.index(option) + 1
        while i < len(args) and not args[i].startswith("-"):
            args[i] = args[i].replace("/", "-")
            i += 1
    if command == "all_plots":
        from rl_zoo3.plots.all_plots import all_plots as function

        out = _read_option(args, "-o", "--output")
        folders = _read_option(args, "-f", "--exp-folders")
        default_dir = os.path.dirname(os.path.abspath(out)) if out else folders
    elif command == "plot_train":
        from rl_zoo3.plots.plot_train import plot_train as function

        default_dir = _read_option(args, "-f", "--exp-folder")
    else:
        from rl_zoo3.plots.plot_from_file import plot_from_file as function

        source = _read_option(args, "-i", "--input")
        default_dir = os.path.dirname(os.path.abspath(source)) if source else None
        if source and not os.path.exists(source) and not os.path.exists(source + ".pkl"):
            raise SystemExit(f"plot_from_file: no file {source!r} (nor {source}.pkl)")
        if source:
            fixed = _results_with_run_axis(source if source.endswith(".pkl") else source + ".pkl")
            _pop_option(args, "-i", "--input")
            args.extend(["-i", fixed])
    png_dir = png_dir or default_dir or "."
    written: list[str] = []
    used: set[str] = set()
    show = plt.show

    def save_figures() -> None:
        os.makedirs(png_dir, exist_ok=True)
        for number in plt.get_fignums():
            figure = plt.figure(number)
            path = os.path.join(png_dir, _figure_file(figure, used, f"{command}_"))
            figure.savefig(path, dpi=100)
            written.append(path)
            plt.close(figure)

    def show_and_save(*show_args: Any, **show_kwargs: Any) -> None:
        save_figures()
        if matplotlib.get_backend().lower() != "agg":
            show(*show_args, **show_kwargs)

    plt.show = show_and_save  # type: ignore[assignment]
    try:
        _run_zoo(f"sb3-goalgan plots {command}", args, function, PLOTS_FLAGS)
        save_figures()  # all_plots --no-display never calls show()
    finally:
        plt.show = show  # type: ignore[assignment]
    for path in written:
        print(f"Saved {path}")
    return written


COMMANDS = {"train": train, "enjoy": enjoy, "plots": plots}


def main(argv: Sequence[str] | None = None) -> None:
    """``sb3-goalgan {train,enjoy,plots} [rl-zoo3 arguments]`` (no command: ``train``, like rl-zoo3's train.py)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in ("-h", "--help") and len(args) == 1:
        print(__doc__)
        return
    if args and not args[0].startswith("-") and args[0] not in COMMANDS:
        close = difflib.get_close_matches(args[0], list(COMMANDS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise SystemExit(f"unknown command {args[0]!r}{hint}; choose one of {', '.join(COMMANDS)}")
    command = args.pop(0) if args and args[0] in COMMANDS else "train"
    COMMANDS[command](args)
