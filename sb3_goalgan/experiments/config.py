"""A job's hyperparameters come from one place: an entry of a ``zoo_configs/`` YAML (rl-zoo3's schema).

A benchmark suite names a config file and, per job, the entry's env id, the method and a few overrides. This module
reads the entry (:class:`ZooEntry`, the one reader: the launcher reads entries through it too), applies the
overrides, and gives the zoo command that trains the same model (:func:`zoo_command`), recorded in each result's
JSON. What the entry builds -- the learner's, the envs' and the callbacks' keyword arguments -- comes from the one
builder both the launcher and the harness use, :func:`sb3_goalgan.experiments.build.job_parts`.
Overrides are explicit and visible in that command (``-params``), so a user who runs the YAML
gets the README's settings, and a suite cannot drift from the YAML unnoticed.

Only the parts of the schema that the configs use are read: learner kwargs (``policy_kwargs`` / ``replay_buffer_kwargs``
as rl-zoo3's ``"dict(...)"`` strings or mappings), ``env_kwargs``, ``normalize``, ``noise_type`` / ``noise_std``,
``env_wrapper`` (the curriculum wrapper's kwargs) and ``callback`` (``GoalGANCallback`` / ``CoverageEvalCallback``).
"""

from __future__ import annotations

import ast
import copy
import os
import shlex
from dataclasses import dataclass
from typing import Any

import yaml

#: The repository's configs (beside the package in a checkout).
CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "zoo_configs")

#: Keys of an entry that are not learner constructor kwargs (rl-zoo3 consumes them itself).
_NOT_LEARNER = {"n_timesteps", "policy", "env_wrapper", "callback", "env_kwargs", "monitor_kwargs", "normalize",
                "n_envs", "noise_type", "noise_std", "frame_stack", "vec_env_wrapper", "eval_env_kwargs"}
_GOALGAN_CALLBACK = "GoalGANCallback"
_COVERAGE_CALLBACK = "CoverageEvalCallback"
_CURRICULUM_WRAPPER = "GoalCurriculumWrapper"


def _literal(value: Any) -> Any:
    """rl-zoo3's ``"dict(a=1, b=[2, 3])"`` strings as values (literals only: nothing is executed)."""
    if not isinstance(value, str):
        return value
    text = value.strip()
    try:
        tree = ast.parse(text, mode="eval").body
    except SyntaxError:
        return value
    if isinstance(tree, ast.Call) and isinstance(tree.func, ast.Name) and tree.func.id == "dict" and not tree.args:
        return {kw.arg: ast.literal_eval(kw.value) for kw in tree.keywords}
    try:
        return ast.literal_eval(tree)
    except ValueError:
        return value


def _items(section: Any) -> list[tuple[str, dict[str, Any]]]:
    """``env_wrapper`` / ``callback`` of an entry as ``(dotted name, kwargs)`` pairs."""
    if not section:
        return []
    entries = section if isinstance(section, list) else [section]
    out = []
    for entry in entries:
        if isinstance(entry, str):
            out.append((entry, {}))
        else:
            ((name, kwargs),) = entry.items()
            out.append((str(name), dict(kwargs or {})))
    return out


def _find(items: list[tuple[str, dict[str, Any]]], suffix: str) -> dict[str, Any] | None:
    return next((kwargs for name, kwargs in items if name.endswith(suffix)), None)


@dataclass
class ZooEntry:
    """One env's entry of a zoo config, with the job's overrides applied.

    :param conf: path of the YAML file
    :param env_id: the entry (rl-zoo3 falls back on ``default``)
    :param hyperparams: the entry's mapping (anchors and merges resolved)
    """

    conf: str
    env_id: str
    hyperparams: dict[str, Any]

    @classmethod
    def load(cls, conf: str, env_id: str) -> ZooEntry:
        if not os.path.isabs(conf) and not os.path.exists(conf):
            conf = os.path.join(CONFIGS, conf)
        if not os.path.isfile(conf):
            raise FileNotFoundError(f"zoo config {conf} does not exist")
        with open(conf) as f:
            config = yaml.safe_load(f)  # what rl-zoo3 reads it with (!!float is a standard tag): no code runs
        if env_id in config:
            entry = config[env_id]
        elif "default" in config:
            entry = config["default"]
        else:
            raise KeyError(f"{conf} has no entry for {env_id} (and no 'default')")
        return cls(conf, env_id, copy.deepcopy(dict(entry)))

    # -- what the learner, the wrappers and the callbacks get --------------------------------------------------
    @property
    def n_timesteps(self) -> int:
        return int(float(self.hyperparams["n_timesteps"]))

    def learner_kwargs(self) -> dict[str, Any]:
        """Constructor kwargs of the learner (``policy_kwargs`` etc. as values; ``replay_buffer_class`` as named)."""
        return {k: _literal(v) for k, v in self.hyperparams.items() if k not in _NOT_LEARNER}

    def env_kwargs(self) -> dict[str, Any]:
        return dict(_literal(self.hyperparams.get("env_kwargs")) or {})

    def normalize_kwargs(self) -> dict[str, Any] | None:
        """VecNormalize kwargs (rl-zoo3: ``normalize: true`` or a dict string; ``gamma`` from the entry), or None."""
        value = _literal(self.hyperparams.get("normalize", False))
        if not value:
            return None
        kwargs = dict(value) if isinstance(value, dict) else {}
        if "gamma" in self.hyperparams:
            kwargs.setdefault("gamma", float(self.hyperparams["gamma"]))
        return kwargs

    def action_noise_std(self) -> float | None:
        if self.hyperparams.get("noise_type") in (None, "None"):
            return None
        if self.hyperparams["noise_type"] != "normal":
            raise ValueError(f"{self.conf}: noise_type {self.hyperparams['noise_type']!r} is not supported here")
        return float(self.hyperparams["noise_std"])

    def wrapper_kwargs(self) -> dict[str, Any]:
        """The curriculum wrapper's kwargs (``adapter_kwargs``, ``reward_type``, ...)."""
        return dict(_find(_items(self.hyperparams.get("env_wrapper")), _CURRICULUM_WRAPPER) or {})

    def curriculum_kwargs(self) -> dict[str, Any]:
        """``GoalGANCallback`` kwargs, ``method`` included (``adapter_kwargs`` and ``plot_dir`` left out)."""
        kwargs = _find(_items(self.hyperparams.get("callback")), _GOALGAN_CALLBACK)
        if kwargs is None:
            raise KeyError(f"the {self.env_id} entry of {self.conf} has no {_GOALGAN_CALLBACK} callback")
        return {k: v for k, v in kwargs.items() if k not in ("adapter_kwargs", "plot_dir")}

    def coverage_kwargs(self) -> dict[str, Any]:
        return dict(_find(_items(self.hyperparams.get("callback")), _COVERAGE_CALLBACK) or {})

    # -- overrides ---------------------------------------------------------------------------------------------
    def override(self, learner: dict[str, Any] | None = None, curriculum: dict[str, Any] | None = None,
                 wrapper: dict[str, Any] | None = None, coverage: dict[str, Any] | None = None) -> ZooEntry:
        """A copy with learner keys, ``GoalGANCallback`` / ``CoverageEvalCallback`` kwargs or the curriculum
        wrapper's kwargs replaced (``adapter_kwargs`` given to the wrapper go to the callbacks too)."""
        hp = copy.deepcopy(self.hyperparams)
        hp.update(copy.deepcopy(learner or {}))
        if wrapper and "adapter_kwargs" in wrapper:  # one goal adapter for the wrapper and the callbacks
            callbacks = _items(hp.get("callback"))
            if _find(callbacks, _GOALGAN_CALLBACK) is not None:
                curriculum = {"adapter_kwargs": wrapper["adapter_kwargs"], **(curriculum or {})}
            if _find(callbacks, _COVERAGE_CALLBACK) is not None:
                coverage = {"adapter_kwargs": wrapper["adapter_kwargs"], **(coverage or {})}
        for section, suffix, values in (("callback", _GOALGAN_CALLBACK, curriculum),
                                        ("callback", _COVERAGE_CALLBACK, coverage),
                                        ("env_wrapper", _CURRICULUM_WRAPPER, wrapper)):
            if not values:
                continue
            items = _items(hp.get(section))
            if _find(items, suffix) is None:
                raise KeyError(f"the {self.env_id} entry of {self.conf} has no {suffix} to override")
            hp[section] = [{name: {**kwargs, **copy.deepcopy(values)} if name.endswith(suffix) else kwargs}
                           for name, kwargs in items]
        return ZooEntry(self.conf, self.env_id, hp)

    def params_items(self, base: ZooEntry) -> list[str]:
        """rl-zoo3 ``-params`` items that turn ``base`` (the YAML as written) into this entry."""
        items = []
        for key, value in self.hyperparams.items():
            if key in ("callback", "env_wrapper"):
                if value != base.hyperparams.get(key):
                    items.append(f"{key}:{value!r}")
            elif key not in base.hyperparams or base.hyperparams[key] != value:
                items.append(f"{key}:{value!r}")
        return items


def zoo_command(algo: str, entry: ZooEntry, seed: int, n_timesteps: int | None = None,
                extra: tuple[str, ...] = (), params: tuple[str, ...] = ()) -> str:
    """The ``python -m sb3_goalgan.zoo train`` command that trains ``entry`` (its overrides as ``-params``).

    :param extra: more launcher arguments
    :param params: more ``key:value`` items of the one ``-params`` list (rl-zoo3 keeps only the last ``-params``)
    """
    base = ZooEntry.load(entry.conf, entry.env_id)
    conf = os.path.relpath(entry.conf, os.path.dirname(CONFIGS)) if entry.conf.startswith(
        os.path.dirname(CONFIGS)) else entry.conf
    args = ["python", "-m", "sb3_goalgan.zoo", "train", "--algo", algo, "--env", entry.env_id, "-conf", conf,
            "--seed", str(seed)]
    if n_timesteps is not None:
        args += ["-n", str(int(n_timesteps))]
    args += list(extra)
    items = [*entry.params_items(base), *params]
    if items:
        args += ["-params", *items]
    return " ".join(shlex.quote(a) for a in args)
