"""How the curriculum's parts are named and built: one registry per kind of part, and the spec of a part.

:class:`~sb3_goalgan.goalgan.callback.GoalGANCallback` is assembled from three kinds of small parts, each a class
that owns its settings: a *sampler* (which goals to propose, :mod:`~sb3_goalgan.goalgan.samplers`), a *labeler* (how
each goal's success is estimated, :mod:`~sb3_goalgan.goalgan.labelers`) and *guards* (what keeps the goal set moving,
:mod:`~sb3_goalgan.goalgan.guards`). A part is given by its *spec*, one of

- its registered name, ``"mega"``;
- a dict with the name under ``"name"`` and the class's keyword arguments beside it,
  ``{"name": "mega", "n_candidates": 1000}`` (what a YAML file writes);
- an instance, ``MegaSampler(n_candidates=1000)``.

Specs are checked when they are built: an unknown name or keyword argument is a ``ValueError`` that names it and
the closest valid one.
"""

from __future__ import annotations

import copy
import difflib
import inspect
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar

if TYPE_CHECKING:
    from sb3_goalgan.goalgan.context import CurriculumContext


class Part:
    """A part of the curriculum: a registered name, the keyword arguments it was built with (:meth:`config`) and the
    curriculum's context (:meth:`attach`)."""

    #: Name in its registry (what a spec names).
    name: ClassVar[str] = ""
    #: The curriculum's :class:`~sb3_goalgan.goalgan.context.CurriculumContext` (set by :meth:`attach`).
    ctx: CurriculumContext | None = None

    def attach(self, ctx: CurriculumContext) -> None:
        """Give the part the curriculum's context (when the callback is built)."""
        self.ctx = ctx

    @property
    def context(self) -> CurriculumContext:
        """The context given to :meth:`attach`."""
        if self.ctx is None:
            raise RuntimeError(f"{type(self).__name__} is not attached to a curriculum")
        return self.ctx

    @classmethod
    def parameters(cls) -> tuple[str, ...]:
        """The keyword arguments of the class (each stored as an attribute of the same name)."""
        return tuple(p for p in inspect.signature(cls.__init__).parameters if p != "self")

    def config(self) -> dict[str, Any]:
        """The spec that builds this part again: ``{"name": ..., **kwargs}`` (plain values, saved with the
        curriculum)."""
        return {"name": self.name, **{p: copy.deepcopy(getattr(self, p)) for p in self.parameters()}}

    def __repr__(self) -> str:
        kwargs = ", ".join(f"{k}={v!r}" for k, v in self.config().items() if k != "name")
        return f"{type(self).__name__}({kwargs})"


P = TypeVar("P", bound=Part)
#: A part given by name, by ``{"name": ..., **kwargs}`` or as an instance.
PartSpec = str | Mapping[str, Any] | Part


def closest(name: str, valid: tuple[str, ...] | list[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``valid`` to ``name``, or ``""``."""
    match = difflib.get_close_matches(str(name), list(valid), n=1, cutoff=0.5)
    return f" (did you mean {match[0]!r}?)" if match else ""


def check_keys(kwargs: Mapping[str, Any], valid: tuple[str, ...], owner: str) -> None:
    """Raise ``ValueError`` naming the first key of ``kwargs`` that is not in ``valid`` and the closest valid one."""
    for key in kwargs:
        if key not in valid:
            raise ValueError(f"{owner}: unknown argument {key!r}{closest(key, valid)}; valid: {', '.join(valid)}")


class Registry(Generic[P]):
    """The registered classes of one kind of part, by name, in registration order.

    :param kind: what the parts are (``"method"``, ``"labeler"``, ``"guard"``), for messages
    :param base: the class every registered part subclasses
    """

    def __init__(self, kind: str, base: type[P]):
        self.kind = kind
        self.base = base
        self.classes: dict[str, type[P]] = {}

    def register(self, cls: type[P]) -> type[P]:
        """Class decorator: register ``cls`` under ``cls.name``."""
        if not cls.name:
            raise ValueError(f"{cls.__name__} has no name")
        if cls.name in self.classes and self.classes[cls.name] is not cls:
            raise ValueError(f"a {self.kind} named {cls.name!r} is already registered "
                             f"({self.classes[cls.name].__name__})")
        self.classes[cls.name] = cls
        return cls

    def get(self, name: str) -> type[P]:
        """The class registered as ``name``.

        :raises ValueError: unknown name (with the closest registered one)
        """
        if name not in self.classes:
            raise ValueError(f"unknown {self.kind} {name!r}{closest(name, tuple(self.classes))}; choose one of "
                             f"{tuple(self.classes)}")
        return self.classes[name]

    def name_of(self, spec: PartSpec) -> str:
        """The registered name a spec refers to."""
        return parse_spec(spec, self.kind)[0]

    def build(self, spec: PartSpec) -> P:
        """The part of ``spec`` (an instance is returned as it is).

        :raises ValueError: unknown name or keyword argument, or a value the class refuses
        :raises TypeError: a spec of another type
        """
        if isinstance(spec, Part):
            if not isinstance(spec, self.base):
                raise TypeError(f"{self.kind}: {spec!r} is not a {self.base.__name__}")
            return spec  # type: ignore[return-value]
        name, kwargs = parse_spec(spec, self.kind)
        cls = self.get(name)
        check_keys(kwargs, cls.parameters(), f"{self.kind} {name!r}")
        return cls(**kwargs)


def parse_spec(spec: PartSpec, kind: str) -> tuple[str, dict[str, Any]]:
    """``(name, kwargs)`` of a spec given by name or as a dict (an instance: its :meth:`Part.config`)."""
    if isinstance(spec, Part):
        config = spec.config()
        return config.pop("name"), config
    if isinstance(spec, str):
        return spec, {}
    if isinstance(spec, Mapping):
        if "name" not in spec:
            raise ValueError(f"{kind} {dict(spec)!r}: a dict spec needs the part's 'name'")
        kwargs = {k: copy.deepcopy(v) for k, v in spec.items() if k != "name"}
        return str(spec["name"]), kwargs
    raise TypeError(f"{kind}: expected a name, a dict with a 'name' or a part, got {type(spec).__name__} {spec!r}")


def merge_spec(base: PartSpec | None, override: PartSpec | None, kind: str) -> PartSpec | None:
    """``override`` on top of ``base`` (a preset's spec): the same name merges their keyword arguments, with
    ``override``'s winning; another name, or an instance, replaces ``base``; None keeps it."""
    if override is None:
        return copy.deepcopy(base) if isinstance(base, Mapping) else base
    if base is None or isinstance(override, Part) or isinstance(base, Part):
        return override
    base_name, base_kwargs = parse_spec(base, kind)
    name, kwargs = parse_spec(override, kind)
    if name != base_name:
        return override
    return {"name": name, **base_kwargs, **kwargs}
