"""The goal-sampling interface of the curriculum and the registry of its methods.

Florensa et al. (ICML 2018), Sec. 4 and 5, compare Goal GAN with baselines that differ only in *how the next goal
set is chosen*: the labelling, the goal buffer, the env-step accounting and the logging of
:class:`~sb3_goalgan.goalgan.callback.GoalGANCallback` are shared. Each method is one :class:`GoalSampler`
subclass registered under its name; ``GoalGANCallback(method=name)`` builds it. A new method is one small module
that subclasses :class:`GoalSampler`, decorates it with :func:`register_sampler` and is imported by
:mod:`sb3_goalgan.goalgan.samplers`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from sb3_goalgan.goalgan.frontier import into_box

if TYPE_CHECKING:
    from sb3_goalgan.goalgan.callback import GoalGANCallback

#: Registered methods by name, in registration order.
SAMPLERS: dict[str, type[GoalSampler]] = {}


class GoalSampler:
    """How one curriculum method chooses its goals.

    The sampler reads the callback's shared pieces (``callback.adapter``, ``callback.rng``, ``callback.buffer``,
    ``callback.gan``, its kwargs) and keeps any state of its own in :meth:`state_dict`.

    :param callback: the curriculum that owns this sampler
    """

    #: Name in the registry (the callback's ``method``).
    name: ClassVar[str] = ""
    #: Whether this method chooses goals by their difficulty labels (Sec. 4.1): it is then labelled from the
    #: callback's ``label_source``; otherwise from its training episodes alone (free, for the logs), so that no
    #: baseline pays env steps for labelling rollouts it does not use.
    uses_labels: ClassVar[bool] = False
    #: Whether the method needs ``n_rollouts >= 1`` whatever the label source (it estimates success itself).
    needs_rollouts: ClassVar[bool] = False
    #: Reward imposed on the training envs (``"l2"`` for the paper's uniform + L2 baseline); None keeps theirs.
    reward_type: ClassVar[str | None] = None
    #: Whether the callback's stall rule (``stall_patience``) may replace this method's goals when GOID goals
    #: run out: only for the methods that follow the policy's frontier (the GAN ones), not for fixed baselines.
    follows_frontier: ClassVar[bool] = False

    def __init__(self, callback: GoalGANCallback):
        self.callback = callback

    @classmethod
    def check_kwargs(cls, callback: GoalGANCallback) -> None:
        """Raise ``ValueError`` if the callback's kwargs do not suit this method (called at construction)."""
        if cls.needs_rollouts and callback.n_rollouts < 1:
            raise ValueError(f"method {cls.name!r} estimates success with rollouts: it needs n_rollouts >= 1")

    def setup(self) -> None:
        """Build what needs the goal space (``callback.adapter`` is set); called once per callback."""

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
        """``n`` goals for the next set, in env units, shape ``(n, goal_dim)`` (or fewer for rejection samplers)."""
        raise NotImplementedError

    def candidates(self, n: int, noise_std: float) -> np.ndarray:
        """``n`` candidate goals pushed past this method's own goals: :meth:`sample` plus Gaussian noise of
        ``noise_std`` goal-space half-widths, brought into the goal box (:meth:`into_box`). The callback's stall
        rule keeps those the success model rates GOID."""
        return self.into_box(self.perturbed(self.sample(n), noise_std))

    def perturbed(self, goals: np.ndarray, noise_std: float, scale: np.ndarray | None = None) -> np.ndarray:
        """``goals`` plus Gaussian noise (from ``callback.rng``) of ``noise_std`` units of ``scale`` per dimension
        (default: the goal-space half-width), not yet brought into the box: the one way every sampler and the
        callback's pushes put goals past the ones they start from."""
        cb = self.callback
        if scale is None:
            scale = 0.5 * (cb.adapter.goal_high - cb.adapter.goal_low)
        return goals + cb.rng.normal(size=goals.shape).astype(np.float32) * noise_std * scale

    def into_box(self, goals: np.ndarray) -> np.ndarray:
        """Noisy ``goals`` brought back into the goal box as the callback's ``out_of_bounds`` says (clipped onto
        its faces, or reflected inside: :func:`~sb3_goalgan.goalgan.frontier.into_box`)."""
        cb = self.callback
        return into_box(goals, cb.adapter.goal_low, cb.adapter.goal_high, cb.out_of_bounds)

    def state_dict(self) -> dict[str, Any]:
        """The sampler's own state (shared pieces such as the GAN and the buffer are saved by the callback)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""


def register_sampler(cls: type[GoalSampler]) -> type[GoalSampler]:
    """Class decorator: register ``cls`` under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    if cls.name in SAMPLERS and SAMPLERS[cls.name] is not cls:
        raise ValueError(f"a goal sampler named {cls.name!r} is already registered ({SAMPLERS[cls.name].__name__})")
    SAMPLERS[cls.name] = cls
    return cls


def sampler_class(method: str) -> type[GoalSampler]:
    """The registered class of ``method``.

    :raises ValueError: unknown method
    """
    if method not in SAMPLERS:
        raise ValueError(f"unknown method {method!r}; choose one of {tuple(SAMPLERS)}")
    return SAMPLERS[method]


def make_sampler(method: str, callback: GoalGANCallback) -> GoalSampler:
    """Build the registered sampler of ``method`` for ``callback``."""
    return sampler_class(method)(callback)
