"""Checks of an rl-zoo3 YAML entry's kwargs dicts, before rl-zoo3 builds anything from them.

A misspelled key (``n_goalz``, ``eval_freqq``, ``demonstration``) would otherwise surface as a long ``TypeError``
from deep inside rl-zoo3 that names neither the file nor the entry. Every kwargs dict is checked against the
signature of what it is passed to (its class's ``__init__`` and, through ``**kwargs``, its bases'): the callbacks
and env wrappers, the learner's hyperparameters and ``replay_buffer_kwargs`` / ``policy_kwargs``' buffer; the error
names the file (or ``-params``), the entry, the key and the closest valid name.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import textwrap
from dataclasses import dataclass, field
from typing import Any

#: Arguments the caller passes itself (rl-zoo3, SB3, gymnasium), not the YAML.
_PASSED_BY_CALLER = frozenset({"self", "env", "venv"})
#: The same for a replay buffer (SB3's off-policy algorithms build it).
_PASSED_TO_BUFFERS = frozenset({*_PASSED_BY_CALLER, "observation_space", "action_space", "buffer_size", "device",
                                "n_envs"})
#: Hyperparameters rl-zoo3 turns into the action noise (``_preprocess_action_noise``), not learner arguments.
_NOISE_KEYS = {"noise_type", "noise_std"}


class YamlKeyError(SystemExit):
    """An unknown key in a kwargs dict of an rl-zoo3 YAML entry (exits with its message, no traceback)."""


@dataclass
class Source:
    """Where an entry's hyperparameters come from, for the error message.

    :param config: the YAML file
    :param entry: the entry (env id)
    :param overridden: the top-level keys set by ``-params`` (reported as coming from the command line)
    """

    config: str
    entry: str
    overridden: set[str] = field(default_factory=set)

    def where(self, key: str) -> str:
        origin = "-params" if key in self.overridden else self.config
        return f"{origin}, entry {self.entry!r}"


def accepted_keywords(target: Any) -> set[str] | None:
    """The keyword arguments ``target`` (a class or function) takes; None if it takes any (``**kwargs`` that no base
    class resolves).

    For a class, a ``**kwargs`` of its ``__init__`` is followed to the next ``__init__`` of its bases, as passing
    them on with ``super().__init__(**kwargs)`` does.
    """
    if not isinstance(target, type):
        try:
            parameters = inspect.signature(target).parameters.values()
        except (TypeError, ValueError):
            return None
        if any(p.kind is p.VAR_KEYWORD for p in parameters):
            return None
        return {p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    names: set[str] = set()
    for cls in target.__mro__:
        init = cls.__dict__.get("__init__")
        if init is None:
            continue
        if cls is object:
            return names
        try:
            parameters = list(inspect.signature(init).parameters.values())
        except (TypeError, ValueError):
            return None
        names |= {p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            return names
    return None


def check_keys(kwargs: Any, target: Any, what: str, where: str, passed: frozenset[str] = _PASSED_BY_CALLER) -> None:
    """Stop with a message naming ``where``, ``what`` and the closest valid key for each unknown key of ``kwargs``.

    :param kwargs: the kwargs dict (anything else is left alone: rl-zoo3 evaluates strings itself)
    :param target: the class or function the dict is passed to
    :param what: what the dict is, e.g. ``"callback sb3_goalgan.zoo.callbacks.GoalGANCallback"``
    :param where: the file and entry (:meth:`Source.where`)
    :param passed: arguments of ``target`` its caller passes (not valid in the YAML)
    """
    if not isinstance(kwargs, dict) or not kwargs:
        return
    known = accepted_keywords(target)
    if known is None:
        return
    known = known - passed
    unknown = [key for key in kwargs if key not in known]
    if not unknown:
        return
    lines = []
    for key in unknown:
        close = difflib.get_close_matches(str(key), sorted(known), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        lines.append(f"  unknown key {key!r}{hint}")
    name = getattr(target, "__name__", str(target))
    valid = textwrap.fill(f"valid keys of {name}: " + ", ".join(sorted(known)), width=116, initial_indent="  ",
                          subsequent_indent="    ")
    raise YamlKeyError(f"{where}: {what}:\n" + "\n".join(lines) + "\n" + valid)


def _class_by_name(name: str) -> Any:
    module, _, attr = name.rpartition(".")
    if not module:
        return None
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError):
        return None  # rl-zoo3 reports it with its own error


def _class_entries(value: Any) -> list[tuple[str, Any]]:
    """``(name, kwargs)`` of a YAML ``callback`` / ``env_wrapper`` value (a name, a ``{name: kwargs}`` or a list)."""
    items = value if isinstance(value, list) else [value] if value else []
    entries = []
    for item in items:
        if isinstance(item, dict) and len(item) == 1:
            (name, kwargs), = item.items()
            entries.append((name, kwargs))
    return entries


def check_yaml_classes(hyperparams: dict[str, Any], source: Source) -> None:
    """Check the kwargs of the entry's ``callback`` and ``env_wrapper`` / ``vec_env_wrapper`` classes.

    :param hyperparams: the entry's hyperparameters as rl-zoo3 read them (``-params`` applied)
    :param source: where they come from
    """
    for key, kind in (("callback", "callback"), ("env_wrapper", "env_wrapper"), ("vec_env_wrapper", "vec_env_wrapper")):
        for name, kwargs in _class_entries(hyperparams.get(key)):
            target = _class_by_name(name) if isinstance(name, str) else name if isinstance(name, type) else None
            if target is not None:
                check_keys(kwargs, target, f"{kind} {name}", source.where(key))


def check_learner_kwargs(algo_class: type, hyperparams: dict[str, Any], source: Source) -> None:
    """Check the learner's hyperparameters (what rl-zoo3 passes to the algorithm) and the replay buffer's kwargs.

    :param algo_class: the algorithm (rl-zoo3's ``ALGOS[--algo]``)
    :param hyperparams: the hyperparameters after rl-zoo3's preprocessing (its own keys removed)
    :param source: where they come from
    """
    learner = {key: value for key, value in hyperparams.items() if key not in _NOISE_KEYS}
    known = accepted_keywords(algo_class)
    first_unknown = next((key for key in learner if known is not None and key not in known), None)
    if first_unknown is not None:
        check_keys(learner, algo_class, f"hyperparameters of {algo_class.__name__}", source.where(first_unknown))
    buffer_class = hyperparams.get("replay_buffer_class")
    if isinstance(buffer_class, type):
        check_keys(hyperparams.get("replay_buffer_kwargs"), buffer_class,
                   f"replay_buffer_kwargs of {buffer_class.__name__}", source.where("replay_buffer_kwargs"),
                   passed=_PASSED_TO_BUFFERS)
