"""rl-zoo3 launcher: registers this project's algorithms and envs, then runs rl-zoo3's own ``train`` / ``enjoy``.

::

    python -m sb3_goalgan.zoo train --algo goalgail --env FetchPickAndPlace-v4 -conf zoo_configs/goalgail.yml
    python -m sb3_goalgan.zoo train --algo trpo --env PointMaze_UMaze-v3 -conf zoo_configs/goalgan_trpo.yml \\
        --goal-method uniform_feasible --seed 1
    python -m sb3_goalgan.zoo enjoy --algo goalgail --env FetchReach-v4 -f logs --no-render -n 500
    python -m sb3_goalgan.zoo plots -a trpo -e PointMaze_UMaze-v3 -f logs   # = python -m rl_zoo3.plots.all_plots

Every rl-zoo3 flag keeps its meaning (``-n``, ``--seed``, ``--eval-freq``, ``-params``, ``-P``, ``--optimize``
with ``--storage`` / ``--study-name``, ...). The launcher adds two of its own, removed before rl-zoo3 sees the
arguments:

- ``--goal-method M`` (train): run the config's Goal GAN curriculum callback with ``method=M`` (a baseline such as
  ``uniform`` or ``oracle``), passed on to rl-zoo3 as a ``-params callback:[...]`` override, so the run's
  ``config.yml`` records it;
- ``--demo-episodes N`` (train, default 20): if the config's ``replay_buffer_kwargs: {demonstrations: PATH}``
  does not exist, record ``N`` scripted-expert episodes there first (:func:`sb3_goalgan.demos.record_demonstrations`).

What :func:`register` adds to rl-zoo3 (in-process, idempotent):

- ``ALGOS["goalgail"] = GoalGAIL`` and its Optuna sampler / converter in ``rl_zoo3.hyperparams_opt``;
- the Gymnasium-Robotics and ``sb3_goalgan/PointMass*`` env ids;
- ``DemoHerReplayBuffer`` as a name usable in the YAML's ``replay_buffer_class`` string (rl-zoo3 ``eval``s it);
- a hook on ``ExperimentManager`` that records the run for :mod:`sb3_goalgan.zoo.callbacks`, gives the eval env
  the YAML's ``env_kwargs`` (rl-zoo3 2.9.2 only does so when ``--env-kwargs`` is also given on the command line),
  records missing demonstrations, and writes ``$SB3_GOALGAN_RUN_INFO`` (JSON: the run folder) when that variable
  is set (the benchmark suite uses it to find each job's folder).

Importing ``rl_zoo3`` patches Gymnasium's ``TimeLimit`` globally: that is why only this subpackage imports it.
"""

from __future__ import annotations

import ast
import contextlib
import copy
import os
import sys
from collections.abc import Iterator, Sequence
from typing import Any

import yaml

from sb3_goalgan.checkpoint import atomic_write_json
from sb3_goalgan.zoo import context

#: Algorithms this project adds to rl-zoo3's ``ALGOS``.
PROJECT_ALGOS = ("goalgail",)
#: Environment variable naming a JSON file the launcher writes the run folder to.
RUN_INFO_ENV = "SB3_GOALGAN_RUN_INFO"
DEFAULT_DEMO_EPISODES = 20
_GOALGAN_CALLBACK_SUFFIX = "GoalGANCallback"

_registered = False
_demo_episodes = DEFAULT_DEMO_EPISODES


def register() -> None:
    """Make rl-zoo3 know goalGAIL and this project's envs (idempotent)."""
    global _registered
    if _registered:
        return
    import gymnasium as gym
    import gymnasium_robotics
    from rl_zoo3 import exp_manager, hyperparams_opt
    from rl_zoo3.utils import ALGOS

    import sb3_goalgan.envs  # noqa: F401  (registers sb3_goalgan/PointMass*-v0)
    from sb3_goalgan.goalgail import DemoHerReplayBuffer, GoalGAIL
    from sb3_goalgan.zoo.hyperparams import convert_goalgail_params, sample_goalgail_params

    gym.register_envs(gymnasium_robotics)
    ALGOS.setdefault("goalgail", GoalGAIL)
    hyperparams_opt.HYPERPARAMS_SAMPLER.setdefault("goalgail", sample_goalgail_params)
    hyperparams_opt.HYPERPARAMS_CONVERTER.setdefault("goalgail", convert_goalgail_params)
    exp_manager.DemoHerReplayBuffer = DemoHerReplayBuffer  # for `replay_buffer_class: DemoHerReplayBuffer`
    _install_hooks(exp_manager.ExperimentManager)
    _registered = True


def _install_hooks(manager_cls: type) -> None:
    if getattr(manager_cls, "_sb3_goalgan_hooked", False):
        return
    setup_experiment = manager_cls.setup_experiment
    preprocess = manager_cls._preprocess_hyperparams

    def hooked_setup_experiment(self: Any) -> Any:
        context.set_experiment(self)
        _write_run_info(self)
        return setup_experiment(self)

    def hooked_preprocess(self: Any, hyperparams: dict[str, Any]) -> Any:
        _prepare_demonstrations(self, hyperparams)
        result = preprocess(self, hyperparams)
        if self._eval_env_kwargs_args is None:
            self.eval_env_kwargs = self.env_kwargs
        return result

    manager_cls.setup_experiment = hooked_setup_experiment
    manager_cls._preprocess_hyperparams = hooked_preprocess
    manager_cls._sb3_goalgan_hooked = True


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

    with _argv("sb3-goalgan train", args):
        zoo_train()


class _EnjoyLoader:
    """Loads goalGAIL for ``enjoy`` with a one-transition replay buffer, as rl-zoo3 does for its off-policy
    algorithms (its list is a local of ``enjoy()``, so ``goalgail`` is not in it)."""

    def __init__(self, cls: type) -> None:
        self.cls = cls

    def load(self, path: str, **kwargs: Any) -> Any:
        kwargs.setdefault("buffer_size", 1)
        return self.cls.load(path, **kwargs)


def enjoy(argv: Sequence[str] | None = None) -> None:
    """``rl_zoo3.enjoy.enjoy()`` with this project registered."""
    args = list(sys.argv[1:] if argv is None else argv)
    register()
    from rl_zoo3.enjoy import enjoy as zoo_enjoy
    from rl_zoo3.utils import ALGOS

    saved = {name: ALGOS[name] for name in PROJECT_ALGOS}
    ALGOS.update({name: _EnjoyLoader(cls) for name, cls in saved.items()})  # type: ignore[misc]
    try:
        with _argv("sb3-goalgan enjoy", args):
            zoo_enjoy()
    finally:
        ALGOS.update(saved)


def plots(argv: Sequence[str] | None = None) -> None:
    """``rl_zoo3.plots.all_plots.all_plots()`` (nothing to register: it only reads ``evaluations.npz``)."""
    from rl_zoo3.plots.all_plots import all_plots

    with _argv("sb3-goalgan plots", list(sys.argv[1:] if argv is None else argv)):
        all_plots()


COMMANDS = {"train": train, "enjoy": enjoy, "plots": plots}


def main(argv: Sequence[str] | None = None) -> None:
    """``sb3-goalgan {train,enjoy,plots} [rl-zoo3 arguments]`` (no command: ``train``, like rl-zoo3's train.py)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in ("-h", "--help") and len(args) == 1:
        print(__doc__)
        return
    command = args.pop(0) if args and args[0] in COMMANDS else "train"
    COMMANDS[command](args)

