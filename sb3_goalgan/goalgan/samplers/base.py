"""The goal-sampling interface of the curriculum and the registry of its methods.

Florensa et al. (ICML 2018), Sec. 4 and 5, compare Goal GAN with baselines that differ only in *how the next goal
set is chosen*: the labelling, the goal buffer, the env-step accounting and the logging of
:class:`~sb3_goalgan.goalgan.callback.GoalGANCallback` are shared. Each method is one :class:`GoalSampler`
subclass registered under its name, which owns the method's own settings (``MegaSampler(n_candidates=...)``);
``GoalGANCallback(method=spec)`` builds it from a name, a dict ``{"name": ..., **kwargs}`` or an instance
(:mod:`~sb3_goalgan.goalgan.parts`). A new method is one small module that subclasses :class:`GoalSampler`,
decorates it with :func:`register_sampler` and is imported by :mod:`sb3_goalgan.goalgan.samplers`.

A sampler sees the curriculum through its :class:`~sb3_goalgan.goalgan.context.CurriculumContext` (goal space, random
generator, goal buffer, GAN, rollout functions), never the callback.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from sb3_goalgan.goalgan.frontier import OUT_OF_BOUNDS, into_box
from sb3_goalgan.goalgan.parts import Part, PartSpec, Registry, parse_spec


class GoalSampler(Part):
    """How one curriculum method chooses its goals.

    The keyword arguments of a subclass are its settings (stored as attributes of the same name, so that
    :meth:`~sb3_goalgan.goalgan.parts.Part.config` rebuilds it); the curriculum's shared pieces come from the context
    given to :meth:`attach`. Any state of its own goes into :meth:`state_dict`.
    """

    #: Whether this method chooses goals by their difficulty labels (Sec. 4.1): it is then labelled by the
    #: callback's labeler; otherwise from its training episodes alone (free, for the logs), so that no
    #: baseline pays env steps for labelling rollouts it does not use.
    uses_labels: ClassVar[bool] = False
    #: Reward imposed on the training envs (``"l2"`` for the paper's uniform + L2 baseline); None keeps theirs.
    reward_type: ClassVar[str | None] = None
    #: Whether the stall and frontier guards may replace this method's goals: only for the methods that follow
    #: the policy's frontier (the GAN ones), not for fixed baselines.
    follows_frontier: ClassVar[bool] = False
    #: Whether the method pushes goal sets at all: False leaves every episode the env's own goal (``env_goals``), and
    #: no guard adds goals to it.
    sets_goals: ClassVar[bool] = True
    #: How noisy goals past the goal box are brought back (the GAN samplers take it as an argument).
    out_of_bounds: str = "clip"
    #: De-duplication distance of the GOID goal buffer (the GAN samplers take it as an argument).
    coll_eps: float = 0.3

    def __init__(self) -> None:
        self.ctx = None

    def check(self, n_goals: int) -> None:
        """Raise ``ValueError`` if the sampler's settings do not suit goal sets of ``n_goals``."""

    def setup(self) -> None:
        """Build what needs the goal space (``context.adapter`` is set); called once per callback."""

    def initialise(self) -> None:
        """Before the first goal set of a fresh run (e.g. fit the GAN to goals the untrained policy reaches)."""

    def update(self, goals: np.ndarray, labels: np.ndarray) -> dict[str, float]:
        """Learn from the labelled goals of the last outer iteration.

        :param goals: the attempted goals of the last set, shape ``(n, goal_dim)``
        :param labels: their difficulty labels (:data:`~sb3_goalgan.goalgan.labels.GOID` ...), shape ``(n,)``
        :return: losses to log (``d_loss``, ``g_loss``; NaN where the method trains nothing)
        """
        return {"d_loss": np.nan, "g_loss": np.nan}

    def sample(self, n: int) -> np.ndarray:
        """``n`` goals for the next set, in env units, shape ``(n, goal_dim)`` (or fewer for rejection samplers; none
        for a method that sets no goals, :attr:`sets_goals`)."""
        raise NotImplementedError

    def candidates(self, n: int, noise_std: float) -> np.ndarray:
        """``n`` candidate goals pushed past this method's own goals: :meth:`sample` plus Gaussian noise of
        ``noise_std`` goal-space half-widths, brought into the goal box (:meth:`into_box`). The stall guard keeps
        those the labeler rates GOID."""
        return self.into_box(self.perturbed(self.sample(n), noise_std))

    def perturbed(self, goals: np.ndarray, noise_std: float, scale: np.ndarray | None = None) -> np.ndarray:
        """``goals`` plus Gaussian noise (from the context's generator) of ``noise_std`` units of ``scale`` per
        dimension (default: the goal-space half-width), not yet brought into the box: the one way every sampler and
        guard puts goals past the ones they start from."""
        ctx = self.context
        if scale is None:
            scale = ctx.half_width
        return goals + ctx.rng.normal(size=goals.shape).astype(np.float32) * noise_std * scale

    def into_box(self, goals: np.ndarray) -> np.ndarray:
        """Noisy ``goals`` brought back into the goal box as :attr:`out_of_bounds` says (clipped onto its faces, or
        reflected inside: :func:`~sb3_goalgan.goalgan.frontier.into_box`)."""
        adapter = self.context.adapter
        assert adapter is not None
        return into_box(goals, adapter.goal_low, adapter.goal_high, self.out_of_bounds)

    def state_dict(self) -> dict[str, Any]:
        """The sampler's own state (shared pieces such as the GAN and the buffer are saved by the callback)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""


def check_out_of_bounds(out_of_bounds: str) -> None:
    if out_of_bounds not in OUT_OF_BOUNDS:
        raise ValueError(f"unknown out_of_bounds {out_of_bounds!r}; choose one of {OUT_OF_BOUNDS}")


#: The registered methods.
REGISTRY: Registry[GoalSampler] = Registry("method", GoalSampler)
#: Registered methods by name, in registration order.
SAMPLERS: dict[str, type[GoalSampler]] = REGISTRY.classes


def register_sampler(cls: type[GoalSampler]) -> type[GoalSampler]:
    """Class decorator: register ``cls`` under ``cls.name``."""
    return REGISTRY.register(cls)


def sampler_class(method: PartSpec) -> type[GoalSampler]:
    """The registered class of the method ``method`` names.

    :raises ValueError: unknown method
    """
    if isinstance(method, GoalSampler):
        return type(method)
    return REGISTRY.get(REGISTRY.name_of(method))


def make_sampler(method: PartSpec) -> GoalSampler:
    """The sampler of a method spec: a name, ``{"name": ..., **kwargs}`` or an instance.

    :raises ValueError: unknown method or argument (with the closest valid one)
    """
    return REGISTRY.build(method)


def switch_method(spec: PartSpec | None, method: str) -> PartSpec:
    """The spec of ``method`` that keeps the settings of ``spec`` (a spec of the same or another method) which
    ``method``'s class takes: how a config written for one method runs another (``--goal-method``, a suite's
    baselines), e.g. ``init_episodes`` and the GAN's schedule carry over from ``goalgan`` to ``fit_all``.

    :raises ValueError: unknown ``method``
    """
    cls = REGISTRY.get(method)
    if spec is None:
        return method
    name, kwargs = parse_spec(spec, "method")
    if name == method:
        return spec if isinstance(spec, (str, Mapping)) else {"name": name, **kwargs}
    kept = {k: v for k, v in kwargs.items() if k in cls.parameters()}
    return {"name": method, **kept} if kept else method
