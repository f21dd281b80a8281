"""One builder: what a zoo config entry (with its overrides) builds, for the launcher and the benchmarks alike.

:func:`job_parts` turns an entry of a ``zoo_configs/`` YAML, an algorithm, and the job's number of env copies into
the keyword arguments of everything a run is built from: the learner's constructor (``policy_kwargs`` /
``replay_buffer_kwargs`` as values, the replay buffer class resolved, ``train_freq`` per step of all env copies),
the action noise, ``VecNormalize``, the env (``env_kwargs``, ``monitor_kwargs``), the YAML's env wrappers and
callbacks. Both consumers go through it:

- the rl-zoo3 launcher's ``ExperimentManager`` subclass (:mod:`sb3_goalgan.zoo.manager`) hands rl-zoo3 the
  hyperparameters of :meth:`JobParts.zoo_hyperparams` and the action noise of :meth:`JobParts.action_noise`;
  rl-zoo3 then builds the envs, the wrappers, the callbacks and the model from them (with its own ``VecNormalize``
  statistics files, eval env, Optuna and ``-i`` on top);
- the benchmark harness (:mod:`~sb3_goalgan.experiments.curriculum`, :mod:`~sb3_goalgan.experiments.goalgail`)
  builds the same learner, envs and callbacks from the same parts.

So the zoo command that a benchmark job's JSON records (:func:`~sb3_goalgan.experiments.config.zoo_command`)
builds the job's model by construction. This module does not import rl-zoo3: a value rl-zoo3 would ``eval`` (a
Python expression that is not a literal, e.g. ``dict(activation_fn=nn.Tanh)``) is left to the launcher, and the
harness, which evaluates no code, refuses it naming the key (:meth:`JobParts.constructor_kwargs`).
"""

from __future__ import annotations

import copy
import importlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_goalgan.experiments.config import _NOT_LEARNER, ZooEntry, _find, _items, _literal
from sb3_goalgan.goalgail.goalgail import MODES as GOALGAIL_MODES

#: Learner kwargs whose YAML value may be an rl-zoo3 ``"dict(...)"`` / class-name string.
EVALUATED_KEYS = ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs")
#: Replay buffer classes a YAML may name without a module: name -> ``module:attribute``.
BUFFER_CLASSES = {"HerReplayBuffer": "stable_baselines3:HerReplayBuffer",
                  "DemoHerReplayBuffer": "sb3_goalgan.goalgail:DemoHerReplayBuffer"}
#: Action noise types (rl-zoo3's ``noise_type`` names) -> ``stable_baselines3.common.noise`` class.
NOISE_TYPES = {"normal": "NormalActionNoise", "ornstein-uhlenbeck": "OrnsteinUhlenbeckActionNoise"}
#: goalGAIL modes without demonstrations (``"her"`` is DDPG / TD3 / SAC / TQC + HER), from goalGAIL's mode table:
#: the YAML's shared ``demonstrations`` are left out.
MODES_WITHOUT_DEMOS = tuple(mode for mode, parts in GOALGAIL_MODES.items() if not parts.demos)
#: goalGAIL modes without agent HER relabelling (their buffer takes no ``n_sampled_goal`` /
#: ``goal_selection_strategy``: the YAML's shared ones are left out).
MODES_WITHOUT_AGENT_HER = tuple(mode for mode, parts in GOALGAIL_MODES.items() if not parts.agent_her)
_AGENT_HER_KEYS = ("n_sampled_goal", "goal_selection_strategy")
CURRICULUM_WRAPPER = "GoalCurriculumWrapper"
CURRICULUM_CALLBACK = "GoalGANCallback"
COVERAGE_CALLBACK = "CoverageEvalCallback"


def _value(value: Any) -> Any:
    """A literal string as its value; an expression that is not a literal stays a string (rl-zoo3 ``eval``s it)."""
    try:
        return _literal(value)
    except (ValueError, SyntaxError):
        return value


def buffer_class(name: Any) -> Any:
    """The replay buffer class a YAML's ``replay_buffer_class`` names: one of :data:`BUFFER_CLASSES`, a dotted path
    (``package.module.Class``), or the value itself if it is not a string (a class) or names neither (a string rl-zoo3
    evaluates in its own namespace)."""
    if not isinstance(name, str):
        return name
    if name in BUFFER_CLASSES:
        module, _, attr = BUFFER_CLASSES[name].partition(":")
        return getattr(importlib.import_module(module), attr)
    if "." in name and name.replace(".", "").replace("_", "").isalnum():
        module, _, attr = name.rpartition(".")
        return getattr(importlib.import_module(module), attr)
    return name


def _scaled_train_freq(freq: Any, entry_envs: int, n_envs: int, where: str) -> Any:
    """``train_freq`` as rl-zoo3 passes it (a list as a tuple), a step count rescaled from the entry's ``n_envs`` to
    the job's: SB3 counts one "step" per step of every env copy, so the gradient steps per env step stay the entry's.
    """
    frequency, unit = (freq, "step") if isinstance(freq, int) else tuple(freq)
    if unit != "step" or n_envs == entry_envs:
        return freq if isinstance(freq, int) else tuple(freq)
    if (frequency * entry_envs) % n_envs:
        raise ValueError(f"{where}: n_envs={n_envs} must divide the entry's train_freq {frequency} "
                         f"(x its n_envs {entry_envs})")
    return (int(frequency * entry_envs // n_envs), unit)


@dataclass
class JobParts:
    """What one run is built from (see the module docstring); values as YAML-serialisable as the entry's.

    :param entry: the entry (with its overrides) the parts were read from
    :param algo: the zoo ``--algo``
    :param n_envs: env copies of the training env
    :param learner_kwargs: the learner's constructor kwargs except ``env``, ``seed``, ``device``, ``verbose``,
        ``tensorboard_log`` and the action noise (``policy`` included; ``replay_buffer_class`` as the YAML names it,
        resolved by :meth:`constructor_kwargs`)
    :param env_kwargs: kwargs of every env copy (training and evaluation)
    :param monitor_kwargs: kwargs of SB3's ``Monitor`` around each copy
    :param normalize_kwargs: ``VecNormalize`` kwargs (``gamma`` the learner's), or None for no normalisation
    :param noise: ``(noise_type, noise_std)`` of the action noise, or None
    :param env_wrappers: the YAML's ``env_wrapper`` entries as ``(dotted name, kwargs)``, innermost first
    :param callbacks: the YAML's ``callback`` entries as ``(dotted name, kwargs)``
    :param unparsed: keys whose value is an expression that is not a literal, left to rl-zoo3 (which ``eval``s it)
    """

    entry: ZooEntry
    algo: str
    n_envs: int
    learner_kwargs: dict[str, Any]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    monitor_kwargs: dict[str, Any] = field(default_factory=dict)
    normalize_kwargs: dict[str, Any] | None = None
    noise: tuple[str, float] | None = None
    env_wrappers: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    callbacks: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    unparsed: set[str] = field(default_factory=set)

    # -- the curriculum's and goalGAIL's parts ------------------------------------------------------------------------
    def wrapper_kwargs(self, suffix: str = CURRICULUM_WRAPPER) -> dict[str, Any] | None:
        """The kwargs of the env wrapper whose dotted name ends with ``suffix`` (None if the entry has none)."""
        kwargs = _find(self.env_wrappers, suffix)
        return None if kwargs is None else copy.deepcopy(kwargs)

    def callback_kwargs(self, suffix: str) -> dict[str, Any] | None:
        """The kwargs of the callback whose dotted name ends with ``suffix`` (None if the entry has none)."""
        kwargs = _find(self.callbacks, suffix)
        return None if kwargs is None else copy.deepcopy(kwargs)

    @property
    def mode(self) -> str | None:
        """The goalGAIL mode (None for other learners' entries)."""
        return self.learner_kwargs.get("mode")

    @property
    def uses_demonstrations(self) -> bool:
        """Whether the learner trains on demonstrations (a goalGAIL mode other than :data:`MODES_WITHOUT_DEMOS`)."""
        return self.mode is not None and self.mode not in MODES_WITHOUT_DEMOS

    # -- what the learner gets ----------------------------------------------------------------------------------------
    def constructor_kwargs(self) -> dict[str, Any]:
        """:attr:`learner_kwargs` with the replay buffer class resolved, for a caller that evaluates no code (the
        harness): a value left as an expression is refused, naming the file, the entry and the key."""
        kwargs = copy.deepcopy(self.learner_kwargs)
        if "replay_buffer_class" in kwargs:
            kwargs["replay_buffer_class"] = buffer_class(kwargs["replay_buffer_class"])
        unparsed = sorted(self.unparsed | {key for key in EVALUATED_KEYS if isinstance(kwargs.get(key), str)})
        if unparsed:
            key = unparsed[0]
            raise ValueError(f"{self.entry.conf}, entry {self.entry.env_id!r}: {key} "
                             f"{self.entry.hyperparams.get(key)!r} is not a literal (only rl-zoo3's launcher "
                             "evaluates Python expressions)")
        return kwargs

    def action_noise(self, action_space: Any) -> Any:
        """The learner's action noise on ``action_space`` (rl-zoo3's ``noise_type`` / ``noise_std``), or None."""
        if self.noise is None:
            return None
        from stable_baselines3.common import noise

        noise_type, std = self.noise
        n_actions = int(np.prod(action_space.shape))
        return getattr(noise, NOISE_TYPES[noise_type])(mean=np.zeros(n_actions), sigma=std * np.ones(n_actions))

    # -- what rl-zoo3 gets ------------------------------------------------------------------------------------------
    def zoo_hyperparams(self, hyperparams: dict[str, Any]) -> dict[str, Any]:
        """``hyperparams`` (what rl-zoo3 read: the YAML entry and ``-params``) with the values of these parts, for
        rl-zoo3's ``_preprocess_hyperparams``: the learner's kwargs (a replay buffer class the module names
        resolved), ``n_envs``, ``env_kwargs``, ``monitor_kwargs``, ``normalize``, the wrappers and callbacks. Keys
        that are rl-zoo3's alone (schedules, ``frame_stack``, ...) and the noise keys (see :meth:`action_noise`)
        are left as they are.
        """
        out = {k: v for k, v in hyperparams.items() if k in _NOT_LEARNER or k in self.learner_kwargs}
        for key, value in self.learner_kwargs.items():
            out[key] = buffer_class(value) if key == "replay_buffer_class" else copy.deepcopy(value)
        if "n_envs" in out or self.n_envs != 1:
            out["n_envs"] = self.n_envs
        for key, value in (("env_kwargs", self.env_kwargs), ("monitor_kwargs", self.monitor_kwargs)):
            if key in out and key not in self.unparsed:
                out[key] = copy.deepcopy(value)
        if "normalize" in out and "normalize" not in self.unparsed:
            # rl-zoo3 adds the learner's gamma itself.
            out["normalize"] = False if self.normalize_kwargs is None else {
                k: v for k, v in self.normalize_kwargs.items() if k != "gamma"}
        for key, items in (("env_wrapper", self.env_wrappers), ("callback", self.callbacks)):
            if key in out and out[key] is not None and key not in self.unparsed:
                out[key] = [{name: copy.deepcopy(kwargs)} for name, kwargs in items]
        return out


def job_parts(entry: ZooEntry, algo: str, n_envs: int | None = None) -> JobParts:
    """The parts a run of ``entry`` with the zoo algo ``algo`` is built from (the one builder: module docstring).

    :param entry: a zoo config entry with the job's overrides (:meth:`ZooEntry.override`)
    :param algo: the zoo ``--algo`` (e.g. ``trpo``, ``sac``, ``goalgail``, ``goalgail_tqc``)
    :param n_envs: env copies of the job; None for the entry's ``n_envs`` (rl-zoo3's); another number rescales a
        ``train_freq`` counted in steps so that the gradient steps per env step stay the entry's
    """
    hp = entry.hyperparams
    where = f"{entry.conf}, entry {entry.env_id!r}"
    entry_envs = int(hp.get("n_envs", 1))
    n_envs = entry_envs if n_envs is None else int(n_envs)
    learner = {k: _value(v) for k, v in hp.items() if k not in _NOT_LEARNER}
    if "policy" in hp:
        learner = {"policy": hp["policy"], **learner}
    if "train_freq" in learner and not isinstance(learner["train_freq"], str):
        learner["train_freq"] = _scaled_train_freq(learner["train_freq"], entry_envs, n_envs, where)
    buffer_kwargs = learner.get("replay_buffer_kwargs")
    if learner.get("mode") in MODES_WITHOUT_AGENT_HER and isinstance(buffer_kwargs, dict):
        learner["replay_buffer_kwargs"] = {k: v for k, v in buffer_kwargs.items() if k not in _AGENT_HER_KEYS}
    if learner.get("mode") in MODES_WITHOUT_DEMOS:
        # The config's shared demonstrations are not this mode's: not loaded (nor recorded when missing).
        learner.pop("demonstrations", None)
        if isinstance(buffer_kwargs, dict):
            learner["replay_buffer_kwargs"] = {k: v for k, v in buffer_kwargs.items() if k != "demonstrations"}
    noise = None
    if hp.get("noise_type") not in (None, "None"):
        noise_type = str(hp["noise_type"]).strip()
        if noise_type not in NOISE_TYPES:
            raise ValueError(f"{where}: noise_type {noise_type!r} is not one of {sorted(NOISE_TYPES)}")
        if "noise_std" not in hp:
            raise ValueError(f"{where}: noise_type {noise_type!r} needs noise_std")
        noise = (noise_type, float(hp["noise_std"]))
    unparsed = set()
    monitor = _value(hp.get("monitor_kwargs"))
    if isinstance(monitor, str):
        unparsed.add("monitor_kwargs")
    try:
        normalize = entry.normalize_kwargs()
    except (ValueError, TypeError):
        normalize = None
        unparsed.add("normalize")
    sections = {}
    for key in ("env_wrapper", "callback"):
        try:
            sections[key] = _items(hp.get(key))
        except (AttributeError, ValueError):  # objects rather than YAML (a caller's own instances): rl-zoo3's
            sections[key] = []
            unparsed.add(key)
    return JobParts(
        entry=entry, algo=algo, n_envs=n_envs, learner_kwargs=learner, env_kwargs=entry.env_kwargs(),
        monitor_kwargs=dict(monitor) if isinstance(monitor, dict) else {}, normalize_kwargs=normalize, noise=noise,
        env_wrappers=sections["env_wrapper"], callbacks=sections["callback"], unparsed=unparsed,
    )
