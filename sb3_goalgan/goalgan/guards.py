"""What keeps the curriculum's goal set moving: the guards, objects in a list, each owning its settings.

Three failure modes of a curriculum measured with SAC + HER (``benchmarks/results/goalgan/README.md``), each with a
guard against it:

- ``"stall"`` (:class:`StallGuard`): a curriculum whose goals all became too easy stops training the GAN (no
  positives, Eq. 4 of Florensa et al. 2018) and idles; after ``patience`` iterations with a low GOID share the next
  set is rejection-sampled on the labeler's estimate from widely perturbed method / buffer goals;
- ``"frontier"`` (:class:`FrontierGuard`): a GAN whose goals stay GOID but stop spreading, so that a region of the
  goal space is never proposed, which the stall rule cannot see; part of every set is pushed out from the goal
  buffer's sparse rim;
- ``"replay"`` (:class:`ReplayGuard`): forgetting; a share of every set replays old, mastered goals, as the
  original rllab-curriculum code does.

Every outer iteration each guard first *observes* the labelled goals, then claims its part of the next set in a
:class:`GoalPlan` (in the order of their :attr:`Guard.priority`, whatever the list's order: the replayed share first,
then a stalled set's take-over, then the frontier's share of what is left), then *proposes* the goals it claimed.
Stall and frontier act only with the methods that follow the policy's frontier (the GAN ones). A guard sees the
curriculum through its :class:`~sb3_goalgan.goalgan.context.CurriculumContext`, never the callback.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from sb3_goalgan.goalgan.context import CurriculumContext
from sb3_goalgan.goalgan.frontier import lattice_cells, outermost, touched_cells
from sb3_goalgan.goalgan.goal_buffer import GoalBuffer
from sb3_goalgan.goalgan.labels import TOO_HARD
from sb3_goalgan.goalgan.parts import Part, PartSpec, Registry


@dataclasses.dataclass
class GoalPlan:
    """Who supplies which part of the next goal set of ``n_goals``.

    :param n_goals: the set's size
    """

    n_goals: int
    #: Guards whose goals follow the main set, with how many each.
    tail: list[tuple[Guard, int]] = dataclasses.field(default_factory=list)
    #: A guard that supplies the whole main set instead of the method.
    takeover: Guard | None = None
    #: Guards that supply part of the main set after the method's own goals, with how many each.
    shares: list[tuple[Guard, int]] = dataclasses.field(default_factory=list)

    @property
    def n_main(self) -> int:
        """Goals of the main set (the method's, a take-over's or the shares')."""
        return self.n_goals - sum(k for _, k in self.tail)


class Guard(Part):
    """A guard of the goal set (module docstring)."""

    #: Order in which guards claim their part of the next set (lower first).
    priority: ClassVar[int] = 0
    #: Whether the guard acts only with methods that follow the policy's frontier (the GAN ones).
    frontier_only: ClassVar[bool] = True

    def __init__(self) -> None:
        self.ctx = None
        #: This iteration's values, logged as ``curriculum/<key>`` (and kept in the label history).
        self.stats: dict[str, float] = {}

    def setup(self) -> None:
        """Build what needs the goal space (``context.adapter`` is set); called once per callback."""

    def observe(self, goals: np.ndarray, labels: np.ndarray, goid_fraction: float) -> None:
        """The goals just labelled, their difficulty labels and their GOID share (after the method's update)."""

    def plan(self, plan: GoalPlan) -> None:
        """Claim a part of the next goal set, or none (the earlier guards' claims are in ``plan``)."""

    def propose(self, n: int) -> np.ndarray:
        """The ``n`` goals this guard claimed."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


def _check(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise ValueError(f"guard {name!r}: {message}")


def model_goid_goals(ctx: CurriculumContext, candidates: np.ndarray, n: int,
                     prefer: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """``n`` of ``candidates`` by the labeler's estimate (:meth:`~sb3_goalgan.goalgan.labelers.Labeler.predict`):
    those it rates GOID in random order (the ``prefer``-red ones first), then the others by how close their
    estimated success is to the middle of [r_min, r_max].

    Candidates far from every attempted goal get the success model's prior (0.5, GOID), so the frontier just past
    the mastered region, where the policy was never sent, is what these goals are made of.

    :return: the goals and the share of candidates rated GOID
    """
    p = ctx.labeler.predict(candidates)
    is_goid = (p >= ctx.r_min) & (p <= ctx.r_max)
    order = ctx.rng.permutation(np.flatnonzero(is_goid))
    if prefer is not None:
        order = order[np.argsort(~prefer[order], kind="stable")]
    if len(order) < n:
        rest = np.flatnonzero(~is_goid)
        rest = rest[np.argsort(np.abs(p[rest] - 0.5 * (ctx.r_min + ctx.r_max)), kind="stable")]
        order = np.concatenate([order, rest])
    return candidates[order[:n]].astype(np.float32), float(is_goid.mean())


#: The registered guards.
REGISTRY: Registry[Guard] = Registry("guard", Guard)
#: Registered guards by name, in registration order.
GUARDS: dict[str, type[Guard]] = REGISTRY.classes
register_guard = REGISTRY.register


def make_guards(specs: list[PartSpec] | tuple[PartSpec, ...]) -> list[Guard]:
    """The guards of a list of specs (names, ``{"name": ..., **kwargs}`` or instances), at most one of each kind,
    in the order they claim their goals.

    :raises ValueError: unknown guard or argument (with the closest valid one), or a guard given twice
    """
    if isinstance(specs, (str, dict)) or not isinstance(specs, (list, tuple)):
        raise TypeError(f"guards must be a list of guard specs, got {type(specs).__name__} {specs!r}")
    guards = [REGISTRY.build(spec) for spec in specs]
    names = [g.name for g in guards]
    for name in names:
        if names.count(name) > 1:
            raise ValueError(f"guard {name!r} is given {names.count(name)} times in guards")
    return sorted(guards, key=lambda g: g.priority)


@register_guard
class ReplayGuard(Guard):
    """A share ``fraction`` of every goal set replayed from old goals, every labelled goal that was GOID or too easy
    (de-duplicated by ``coll_eps``), as the original rllab-curriculum code replays old goals: the policy keeps
    practising what it has mastered, so coverage does not fall after its peak. For every method.

    Logged: ``curriculum/replayed_old`` (goals replayed this iteration).

    :param fraction: share of every goal set replayed, in (0, 1)
    :param coll_eps: an old goal is stored only if farther than this from every stored one
    """

    name = "replay"
    priority = 0
    frontier_only = False

    def __init__(self, fraction: float = 0.2, coll_eps: float = 0.3):
        super().__init__()
        _check(0.0 < fraction < 1.0, self.name, f"fraction must be in (0, 1), got {fraction}")
        _check(coll_eps >= 0, self.name, f"coll_eps must be >= 0, got {coll_eps}")
        self.fraction = float(fraction)
        self.coll_eps = float(coll_eps)
        #: Old GOID / too-easy goals.
        self.old_goals: GoalBuffer | None = None

    def setup(self) -> None:
        ctx = self.context
        assert ctx.adapter is not None
        if self.old_goals is None:
            self.old_goals = GoalBuffer(ctx.adapter.goal_dim, coll_eps=self.coll_eps, seed=ctx.seed)

    def observe(self, goals: np.ndarray, labels: np.ndarray, goid_fraction: float) -> None:
        assert self.old_goals is not None
        if len(goals):
            self.old_goals.add(goals[labels != TOO_HARD])

    def plan(self, plan: GoalPlan) -> None:
        assert self.old_goals is not None
        n_old = int(round(self.fraction * plan.n_goals)) if len(self.old_goals) else 0
        self.stats = {"replayed_old": float(n_old)}
        if n_old:
            plan.tail.append((self, n_old))

    def propose(self, n: int) -> np.ndarray:
        assert self.old_goals is not None
        return self.old_goals.sample(n)

    def state_dict(self) -> dict[str, Any]:
        return {"old_goals": None if self.old_goals is None else self.old_goals.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("old_goals") is not None:
            assert self.old_goals is not None
            self.old_goals.load_state_dict(state["old_goals"])


@register_guard
class StallGuard(Guard):
    """After ``patience`` consecutive outer iterations with a GOID share below ``threshold``, the next set is drawn
    from ``candidates`` x as many candidates (the method's goals and buffer goals plus Gaussian noise of
    ``noise_std``), kept where the labeler rates them GOID: rejection sampling on the success model, not on rollouts.
    Without it, a curriculum whose goals all became too easy stops training the GAN (no positives, Eq. 4) and
    idles.

    Logged: ``curriculum/stall_action`` (1 when the set was replaced), ``curriculum/stall_count``,
    ``curriculum/stall_model_goid_fraction`` (how much of the candidates' space is rated GOID).

    :param patience: low-GOID iterations before the set is replaced, at least 1
    :param threshold: GOID share below which an outer iteration counts as stalled
    :param noise_std: std of the candidates' noise, in units of the method's goal noise scale (wider than its goal
        noise: it must reach past the frontier the GAN no longer follows)
    :param candidates: candidates per goal, at least 1
    """

    name = "stall"
    priority = 1

    def __init__(self, patience: int = 2, threshold: float = 0.1, noise_std: float = 0.3, candidates: int = 10):
        super().__init__()
        _check(patience >= 1 and candidates >= 1 and noise_std >= 0, self.name,
               f"need patience >= 1, candidates >= 1 and noise_std >= 0, got {patience}, {candidates} and {noise_std}")
        _check(0.0 <= threshold <= 1.0, self.name, f"threshold must be in [0, 1], got {threshold}")
        self.patience = int(patience)
        self.threshold = float(threshold)
        self.noise_std = float(noise_std)
        self.candidates = int(candidates)
        #: Consecutive outer iterations with a GOID share below ``threshold``.
        self.count = 0

    def observe(self, goals: np.ndarray, labels: np.ndarray, goid_fraction: float) -> None:
        self.count = self.count + 1 if goid_fraction < self.threshold else 0

    def plan(self, plan: GoalPlan) -> None:
        stalled = self.count >= self.patience and plan.takeover is None
        self.stats = {"stall_action": float(stalled), "stall_count": float(self.count)}
        if stalled:
            plan.takeover = self

    def propose(self, n: int) -> np.ndarray:
        ctx = self.context
        candidates = ctx.sampler.candidates(self.candidates * n, self.noise_std)
        candidates = candidates[np.isfinite(candidates).all(axis=1)]  # a diverged GAN's NaN goals
        if len(candidates) == 0:
            return ctx.sampler.sample(n)
        goals, goid_share = model_goid_goals(ctx, candidates, n)
        self.stats = {"stall_model_goid_fraction": goid_share, **self.stats}
        return goals

    def state_dict(self) -> dict[str, Any]:
        return {"count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.count = int(state.get("count", 0))


@register_guard
class FrontierGuard(Guard):
    """After ``patience`` consecutive outer iterations in which the goal buffer (every GOID goal found so far)
    reached no new cell of a ``grid`` per dimension lattice over the goal box, a share ``fraction`` of every set is
    drawn (until it reaches a new cell; never once every cell holds one) from ``candidates`` x as many candidates
    around the buffer's sparse rim (its goals farthest from their 5th nearest neighbour) plus noise of ``noise_std``
    goal-box half-widths, kept where the labeler rates them GOID (never-tried places get the success model's prior,
    GOID), those in cells no buffer goal reached first. Meant for low-dimensional goal spaces (a fine lattice in many
    dimensions gives every new goal a cell of its own). Not while a stalled set is replaced.

    Logged: ``curriculum/frontier_action`` (goals pushed), ``curriculum/frontier_count``,
    ``curriculum/frontier_reach`` (cells reached), ``curriculum/frontier_model_goid_fraction``,
    ``curriculum/frontier_novel_fraction`` and, with ``give_up``, ``curriculum/frontier_pushes``.

    :param patience: iterations without a new cell before pushing, at least 1
    :param fraction: share of a pushed set's goals (after the replayed ones) drawn at the frontier, in (0, 1]
    :param grid: cells per dimension of the lattice that measures how far the goal buffer reaches
    :param give_up: stop pushing once this many pushed iterations have gone by without the reach growing, until it
        grows again. In a maze the lattice also counts wall cells, so a reach can stop one cell short of saturation
        and the push would then take its share of every set for the rest of the run (measured on the multi-path
        maze: 99 of 100 cells, pushed at every iteration from 243k of 300k). 0: never give up
    :param noise_std: std of the candidates' noise, in goal-box half-widths
    :param candidates: candidates per goal, at least 1
    """

    name = "frontier"
    priority = 2

    def __init__(self, patience: int = 2, fraction: float = 0.5, grid: int = 10, give_up: int = 0,
                 noise_std: float = 0.3, candidates: int = 10):
        super().__init__()
        _check(patience >= 1 and grid >= 1 and 0.0 < fraction <= 1.0, self.name,
               f"need patience >= 1, grid >= 1 and 0 < fraction <= 1, got {patience}, {grid} and {fraction}")
        _check(give_up >= 0 and candidates >= 1 and noise_std >= 0, self.name,
               f"need give_up >= 0, candidates >= 1 and noise_std >= 0, got {give_up}, {candidates} and {noise_std}")
        self.patience = int(patience)
        self.fraction = float(fraction)
        self.grid = int(grid)
        self.give_up = int(give_up)
        self.noise_std = float(noise_std)
        self.candidates = int(candidates)
        self.reach = 0  # most lattice cells the goal buffer has reached
        self.count = 0  # consecutive outer iterations in which that reach did not grow
        self.pushes = 0  # pushed iterations since the reach last grew (give_up)
        self._reach_now = 0

    def observe(self, goals: np.ndarray, labels: np.ndarray, goid_fraction: float) -> None:
        ctx = self.context
        assert ctx.buffer is not None and ctx.adapter is not None
        reach = touched_cells(ctx.buffer.goals, ctx.adapter.goal_low, ctx.adapter.goal_high, self.grid)
        grew = reach > self.reach
        self.count = 0 if grew else self.count + 1
        self.pushes = 0 if grew else self.pushes
        self.reach = max(self.reach, reach)
        self._reach_now = reach

    def plan(self, plan: GoalPlan) -> None:
        ctx = self.context
        assert ctx.buffer is not None and ctx.adapter is not None
        # Once every lattice cell holds a buffer goal there is nothing left to reach (in a maze, wall cells
        # included): pushing on would replace part of every set for good. give_up covers a reach that stops short
        # of that (cells no goal can be in).
        saturated = self._reach_now >= self.grid ** ctx.adapter.goal_dim
        gave_up = 0 < self.give_up <= self.pushes
        pushed = (self.count >= self.patience and plan.takeover is None and not saturated and not gave_up
                  and len(ctx.buffer) > 0)
        self.pushes += int(pushed)
        n_main = plan.n_main
        n_front = min(n_main, max(1, int(round(self.fraction * n_main)))) if pushed else 0
        self.stats = {"frontier_action": float(n_front), "frontier_count": float(self.count),
                      "frontier_reach": float(self.reach)}
        if self.give_up > 0:
            self.stats["frontier_pushes"] = float(self.pushes)
        if n_front:
            plan.shares.append((self, n_front))

    def propose(self, n: int) -> np.ndarray:
        ctx = self.context
        assert ctx.buffer is not None and ctx.adapter is not None
        low, high = ctx.adapter.goal_low, ctx.adapter.goal_high
        rim = outermost(ctx.buffer.goals, low, high)
        candidates = rim[ctx.rng.integers(len(rim), size=self.candidates * n)]
        candidates = ctx.sampler.into_box(ctx.sampler.perturbed(candidates, self.noise_std))
        known = {tuple(c) for c in lattice_cells(ctx.buffer.goals, low, high, self.grid)}
        novel = np.array([tuple(c) not in known for c in lattice_cells(candidates, low, high, self.grid)])
        goals, goid_share = model_goid_goals(ctx, candidates, n, prefer=novel)
        self.stats = {"frontier_model_goid_fraction": goid_share, "frontier_novel_fraction": float(novel.mean()),
                      **self.stats}
        return goals

    def state_dict(self) -> dict[str, Any]:
        return {"reach": self.reach, "count": self.count, "pushes": self.pushes}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.reach = int(state.get("reach", 0))
        self.count = int(state.get("count", 0))
        self.pushes = int(state.get("pushes", 0))
