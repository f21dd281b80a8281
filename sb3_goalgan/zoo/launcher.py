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

What :func:`register` adds to rl-zoo3 (in-process, idempotent), through its own extension points:

- ``ALGOS["goalgail"] = GoalGAIL`` (and ``goalgail_td3`` / ``_sac`` / ``_tqc``) and their Optuna samplers /
  converters in ``rl_zoo3.hyperparams_opt``; the Gymnasium-Robotics and ``sb3_goalgan/PointMass*`` env ids;
- the experiment manager :class:`~sb3_goalgan.zoo.manager.GoalExperimentManager`, an ``ExperimentManager`` subclass
  (the run recorded for the YAML's callbacks, checked YAML keys, demonstrations recorded on demand, the curriculum
  saved and continued, ``-i`` step counts, ``$SB3_GOALGAN_RUN_INFO``).

The few changes that cannot be extensions (the manager class ``train()`` builds, the Optuna trial evaluation,
``enjoy``'s loader, ``plt.show`` of the plot scripts, ``is_success`` under the mazes' Monitor) are all in
:mod:`sb3_goalgan.zoo.patches`, each with its reason.

Importing ``rl_zoo3`` patches Gymnasium's ``TimeLimit`` globally: that is why only this subpackage imports it.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import difflib
import functools
import io
import os
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import yaml

#: Algorithms this project adds to rl-zoo3's ``ALGOS``.
#: ``goalgail`` is GoalGAIL (DDPG); the others are the same parts on TD3, SAC and sb3-contrib's TQC.
PROJECT_ALGOS = ("goalgail", "goalgail_td3", "goalgail_sac", "goalgail_tqc")
#: Environment variable naming a JSON file the launcher writes the run folder to.
RUN_INFO_ENV = "SB3_GOALGAN_RUN_INFO"
#: Scripted-expert episodes recorded when a goalGAIL config's demonstrations are missing (``--demo-episodes``).
DEFAULT_DEMO_EPISODES = 20
_GOALGAN_CALLBACK_SUFFIX = "GoalGANCallback"

_registered = False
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


def register(demo_episodes: int = DEFAULT_DEMO_EPISODES) -> None:
    """Make rl-zoo3 know goalGAIL and this project's envs, and run its ``train()`` with this project's experiment
    manager (idempotent; ``demo_episodes`` is updated on every call).

    Through rl-zoo3's registries: ``ALGOS`` and the Optuna samplers / converters of ``rl_zoo3.hyperparams_opt``.
    The rest is :mod:`sb3_goalgan.zoo.patches` (every patch listed there, with its reason).

    :param demo_episodes: scripted-expert episodes recorded when a goalGAIL config's demonstrations are missing
    """
    global _registered
    gymnasium_robotics = import_robotics_quietly()  # before rl-zoo3, which may import it too
    from sb3_goalgan.zoo import patches
    from sb3_goalgan.zoo.manager import GoalExperimentManager

    patches.use_experiment_manager(functools.partial(GoalExperimentManager, demo_episodes=demo_episodes))
    if _registered:
        return
    import gymnasium as gym
    from rl_zoo3 import hyperparams_opt
    from rl_zoo3.utils import ALGOS as ZOO_ALGOS

    import sb3_goalgan.envs  # noqa: F401  (registers sb3_goalgan/PointMass*-v0)
    from sb3_goalgan.goalgail import ALGOS
    from sb3_goalgan.zoo.hyperparams import convert_goalgail_params, sample_goalgail_params
    from sb3_goalgan.zoo.trial import CoverageTrialEvalCallback

    gym.register_envs(gymnasium_robotics)
    for name, algo_class in ALGOS.items():
        learner = name.removeprefix("goalgail").removeprefix("_") or "td3"  # DDPG's sampler is TD3's
        ZOO_ALGOS.setdefault(name, algo_class)
        hyperparams_opt.HYPERPARAMS_SAMPLER.setdefault(
            name, functools.partial(sample_goalgail_params, learner=learner))
        hyperparams_opt.HYPERPARAMS_CONVERTER.setdefault(name, convert_goalgail_params)
    patches.use_trial_evaluation(CoverageTrialEvalCallback)  # -optimize: coverage for curriculum configs
    patches.add_success_info_to_mazes()  # training envs, eval envs and enjoy's test env
    _registered = True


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
    """The hyperparameters rl-zoo3 would use for ``env_id`` in a YAML file (its entry, else ``default``), read by
    the one reader of the format (:class:`sb3_goalgan.experiments.config.ZooEntry`)."""
    from sb3_goalgan.experiments.config import ZooEntry

    return ZooEntry.load(conf_file, env_id).hyperparams


def goal_method_override(conf_file: str, env_id: str, method: str) -> str:
    """A ``-params`` item (``callback:[...]``) that runs the config's callbacks with the curriculum ``method``."""
    from sb3_goalgan.goalgan import METHODS
    from sb3_goalgan.goalgan.samplers import switch_method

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
                kwargs["method"] = switch_method(kwargs.get("method"), method)  # keeps the settings it takes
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


def _positive_int(value: str) -> int:
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not an integer") from None
    if number < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {number}")
    return number


def train_parser() -> argparse.ArgumentParser:
    """The launcher's own ``train`` flags (removed before rl-zoo3 parses the rest); choices from the registries."""
    from sb3_goalgan.goalgan.samplers import registered_methods

    methods = registered_methods()
    parser = argparse.ArgumentParser(prog="sb3-goalgan train", add_help=False, allow_abbrev=False,
                                     description="sb3-goalgan train options (besides rl-zoo3's above)")
    parser.add_argument("--goal-method", choices=methods, metavar="M",
                        help=f"run the config's GoalGANCallback with method M (one of {', '.join(methods)}); "
                             "recorded in config.yml as a -params override")
    parser.add_argument("--demo-episodes", type=_positive_int, default=DEFAULT_DEMO_EPISODES, metavar="N",
                        help="episodes recorded when the config's demonstrations .npz is missing "
                             f"(default {DEFAULT_DEMO_EPISODES})")
    parser.epilog = ("-i MODEL.zip (rl-zoo3's) also continues the curriculum saved beside the model and the step "
                     "counts, logging to a new tensorboard folder")
    return parser


def enjoy_parser() -> argparse.ArgumentParser:
    """The launcher's own ``enjoy`` flags (removed before rl-zoo3 parses the rest)."""
    parser = argparse.ArgumentParser(prog="sb3-goalgan enjoy", add_help=False, allow_abbrev=False,
                                     description="sb3-goalgan enjoy options (besides rl-zoo3's above)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--coverage", action="store_true", default=None,
                       help="also report Goal GAN coverage on the coverage grid (default for curriculum runs)")
    group.add_argument("--no-coverage", dest="coverage", action="store_false", help="do not")
    parser.add_argument("--coverage-rollouts", type=_positive_int, default=1, metavar="K",
                        help="rollouts per goal of that coverage (default 1)")
    return parser


def plots_parser() -> argparse.ArgumentParser:
    """The launcher's own ``plots`` flags."""
    parser = argparse.ArgumentParser(prog=f"sb3-goalgan plots [{'|'.join(PLOT_COMMANDS)}] [rl-zoo3 arguments]",
                                     add_help=False, allow_abbrev=False,
                                     description="env ids with '/' are accepted as given "
                                                 "(sb3_goalgan/PointMass2D-v0 = sb3_goalgan-PointMass2D-v0)")
    parser.add_argument("--png-dir", metavar="DIR",
                        help="every figure is also written as DIR/<command>_<figure name>.png (default: beside -o, "
                             "else the -f / -i folder)")
    return parser


def _parse_own(parser: argparse.ArgumentParser, args: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """Parse the launcher's own flags out of ``args`` (argparse errors for bad values); the rest is rl-zoo3's."""
    helps = [a for a in args if a in ("-h", "--help")]
    own, rest = parser.parse_known_args([a for a in args if a not in helps])  # add_help=False: -h is rl-zoo3's
    return own, rest + helps


def _run_zoo(prog: str, args: Sequence[str], function: Callable[[], Any], parser: argparse.ArgumentParser) -> Any:
    """Run an rl-zoo3 entry point with ``args``; with ``-h``, add this launcher's own flags to its help."""
    with _argv(prog, args):
        if not _help_requested(args):
            return function()
        try:
            function()
        finally:
            print()
            print(parser.format_help())


# -- commands ----------------------------------------------------------------------------------------------------
def train(argv: Sequence[str] | None = None) -> None:
    """``rl_zoo3.train.train()`` with this project registered (``argv``: rl-zoo3's train arguments)."""
    parser = train_parser()
    own, args = _parse_own(parser, list(sys.argv[1:] if argv is None else argv))
    if own.goal_method is not None:
        conf = _read_option(args, "-conf", "--conf-file")
        env_id = _read_option(args, "--env")
        if conf is None or env_id is None:
            parser.error("--goal-method needs -conf FILE.yml and --env ENV_ID")
        try:
            item = goal_method_override(conf, env_id, own.goal_method)
            _check_literal(item)
            _add_hyperparam(args, item)
        except (SystemExit, KeyError, FileNotFoundError) as exc:  # the entry has no curriculum, or -params sets it
            parser.error(str(exc.args[0] if exc.args else exc))
    register(demo_episodes=own.demo_episodes)
    from rl_zoo3.train import train as zoo_train

    _quote_bare_words(args)
    _run_zoo("sb3-goalgan train", args, zoo_train, parser)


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


class _RunYamlLoader(yaml.SafeLoader):
    """YAML's safe loader plus the one Python tag rl-zoo3 writes into a run's ``config.yml`` / ``args.yml``
    (``!!python/object/apply:collections.OrderedDict``, read as a dict): nothing in the file runs."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    pairs = loader.construct_sequence(node, deep=True)
    items = pairs[0] if len(pairs) == 1 and isinstance(pairs[0], list) else pairs
    return {key: value for key, value in items}


_RunYamlLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def read_run_yaml(path: str) -> dict[str, Any]:
    """A run's ``config.yml`` / ``args.yml`` as a dict (``{}`` if missing), read without running code.

    :raises SystemExit: naming the file, if it holds other Python objects
    """
    if not os.path.isfile(path):
        return {}
    with open(path) as f:
        try:
            return dict(yaml.load(f, Loader=_RunYamlLoader) or {})  # a SafeLoader subclass
        except yaml.YAMLError as exc:
            raise SystemExit(f"{path}: not a run file this launcher reads without running code ({exc})") from exc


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

    from sb3_goalgan.goals import make_adapter
    from sb3_goalgan.goals.coverage import evaluate_coverage
    from sb3_goalgan.zoo.callbacks import curriculum_path

    run = os.path.dirname(os.path.abspath(model_path))
    params = os.path.join(run, env_id.replace("/", "-"))
    hyperparams = read_run_yaml(os.path.join(params, "config.yml"))
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    saved_args = read_run_yaml(os.path.join(params, "args.yml"))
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
        state = _read_curriculum_state(state_path)
        buffer = state.get("buffer") or {}
        n_buffer = len(buffer.get("goals", [])) if isinstance(buffer, dict) else 0
        print(f"Curriculum ({state_path}): {state['method']}, iteration {state['iteration']}, "
              f"{state['curriculum_env_steps']} labelling env steps, goal buffer {n_buffer} goals")
    return float(result.coverage)


def _read_curriculum_state(path: str) -> dict[str, Any]:
    """The state saved in a ``<model>_curriculum.pt``, read by the curriculum's own reader (``weights_only``: no
    pickled code runs); a file it cannot read stops the command naming it.

    :param path: the file
    """
    from sb3_goalgan.goalgan.callback import read_curriculum_file

    try:
        return read_curriculum_file(path)
    except ValueError as exc:
        raise SystemExit(f"{path}: cannot read the curriculum state ({exc})") from exc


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
    parser = enjoy_parser()
    own, args = _parse_own(parser, list(sys.argv[1:] if argv is None else argv))
    register()
    from rl_zoo3.enjoy import enjoy as zoo_enjoy
    from rl_zoo3.utils import ALGOS

    from sb3_goalgan.zoo import patches

    algo = _read_option(args, "--algo") or "ppo"
    env_id = _read_option(args, "--env") or "CartPole-v1"
    if algo not in ALGOS:
        return _run_zoo("sb3-goalgan enjoy", args, zoo_enjoy, parser)  # rl-zoo3 reports the unknown --algo
    loader = _EnjoyLoader(ALGOS[algo], small_buffer=algo in PROJECT_ALGOS)
    with patches.enjoy_loader(ALGOS, algo, loader):
        _run_zoo("sb3-goalgan enjoy", args, zoo_enjoy, parser)
    if loader.model is None or loader.path is None:
        return None
    want = own.coverage if own.coverage is not None else _is_curriculum_run(loader.path, env_id)
    if want:
        seed = _read_option(args, "--seed")
        report_coverage(loader.model, loader.path, env_id, n_rollouts=own.coverage_rollouts,
                        deterministic="--stochastic" not in args, seed=int(seed or 0))
    return None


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
    parser = plots_parser()
    own, args = _parse_own(parser, list(sys.argv[1:] if argv is None else argv))
    command = args.pop(0) if args and args[0] in PLOT_COMMANDS else "all_plots"
    png_dir = own.png_dir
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

    def save_figures() -> None:
        os.makedirs(png_dir, exist_ok=True)
        for number in plt.get_fignums():
            figure = plt.figure(number)
            path = os.path.join(png_dir, _figure_file(figure, used, f"{command}_"))
            figure.savefig(path, dpi=100)
            written.append(path)
            plt.close(figure)

    from sb3_goalgan.zoo import patches

    with patches.figures_saved_on_show(save_figures):
        _run_zoo(f"sb3-goalgan plots {command}", args, function, parser)
        save_figures()  # all_plots --no-display never calls show()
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
