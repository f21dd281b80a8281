"""Goal GAN (Florensa et al. 2018, Sec. 4.2-4.3, Algorithm 1): goals from a GAN trained on GOID labels."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.gan import GoalGAN
from sb3_goalgan.goalgan.labels import GOID
from sb3_goalgan.goalgan.samplers.base import GoalSampler, check_out_of_bounds, register_sampler

GOAL_NOISE_SCALES = ("bounds", "spread")
#: Where the initial goals may come from besides the untrained policy's achieved goals (``seed_goals``).
SEED_GOALS = (None, "demos")


@register_sampler
class GoalGANSampler(GoalSampler):
    """Fresh GAN goals plus Gaussian noise (brought into the goal box as ``out_of_bounds`` says), and a share
    ``buffer_fraction`` replayed from the GOID goal buffer.

    The GAN (``context.gan``, built from the callback's ``gan_kwargs``) is fitted at the start to goals the untrained
    policy reaches (Sec. 4.3) and then trained every outer iteration on the labelled goals, GOID ones as positives
    (Eq. 4-5); GOID goals join the goal buffer. With no GOID goal the update is skipped and logged
    (``curriculum/gan_skipped``).

    :param gan_iterations: GAN minibatch steps per outer iteration (original code: 200-300)
    :param init_gan_iterations: GAN steps of the initial fit to goals the untrained policy reaches
    :param init_episodes: episodes of the untrained policy whose achieved goals initialise the GAN (env steps
        counted), at least 1
    :param buffer_fraction: share of each goal set replayed from the goal buffer (paper: 1/3)
    :param coll_eps: a goal joins the buffer only if farther than this from every stored goal
    :param goal_noise_std: std of Gaussian noise added to generated goals, in units of ``goal_noise_scale``. 0.1 of
        the goal-space half-width = the original point_nd code's 0.5 on its [-5, 5] goal box: the noise is what
        puts goals past the policy's frontier, where the GOID goals are (``benchmarks/results/goalgan/README.md``)
    :param goal_noise_scale: what ``goal_noise_std`` is a fraction of, per dimension: ``"bounds"`` (the goal-space
        half-width, the original code's fixed noise) or ``"spread"`` (the standard deviation of the goal buffer,
        i.e. of every GOID goal found so far; the generated goals' spread while it holds fewer than two). A fixed
        noise is the same in every dimension, so where the feasible goals fill only a thin slice of the box (the
        point mass's [-0.3, 0.3] dims) most noisy goals leave the feasible set. The buffer, unlike the freshly
        generated goals, only grows: scaling to the generated goals' own spread lets the noise shrink with a
        narrowing GAN, which can starve the curriculum of goals past the frontier
    :param out_of_bounds: how noisy goals past the goal box are brought back: ``"clip"`` (the original code's: onto
        the box's faces, where in a maze they sit on a wall) or ``"reflect"`` (mirrored back inside)
    :param seed_goals: what else starts the curriculum besides the goals the untrained policy reaches (Sec. 4.3):
        None (the paper: nothing) or ``"demos"``, the final achieved goals of the learner's demonstrations (a
        goalGAIL learner's, ``model.demonstrations``; brought into the goal box), added to the goal buffer as GOID
        goals and to the GAN's first fit, repeated to as many as the untrained policy's achieved goals there, so that
        they are half of what the GAN starts from. Where the untrained policy reaches one small region only (Fetch
        PickAndPlace: the object where it lies, never in the air), the GAN otherwise starts from that region alone,
        while the demonstrations show goals the policy can learn to reach with their help. Logged as
        ``curriculum/seed_goals`` (how many demonstration goals)
    """

    name = "goalgan"
    uses_labels = True
    follows_frontier = True

    def __init__(
        self,
        gan_iterations: int = 200,
        init_gan_iterations: int = 500,
        init_episodes: int = 10,
        buffer_fraction: float = 1.0 / 3.0,
        coll_eps: float = 0.3,
        goal_noise_std: float = 0.1,
        goal_noise_scale: str = "bounds",
        out_of_bounds: str = "clip",
        seed_goals: str | None = None,
    ):
        super().__init__()
        owner = f"method {self.name!r}"
        if gan_iterations < 1 or init_gan_iterations < 0:
            raise ValueError(f"{owner}: need gan_iterations >= 1 and init_gan_iterations >= 0, got {gan_iterations} "
                             f"and {init_gan_iterations}")
        if init_episodes < 1:
            raise ValueError(f"{owner}: init_episodes must be >= 1 (the GAN is first fitted to the goals of that many "
                             f"episodes of the untrained policy), got {init_episodes}")
        if not 0.0 <= buffer_fraction < 1.0:
            raise ValueError(f"{owner}: buffer_fraction must be in [0, 1), got {buffer_fraction}")
        if coll_eps < 0 or goal_noise_std < 0:
            raise ValueError(f"{owner}: need coll_eps >= 0 and goal_noise_std >= 0, got {coll_eps} and "
                             f"{goal_noise_std}")
        if goal_noise_scale not in GOAL_NOISE_SCALES:
            raise ValueError(f"unknown goal_noise_scale {goal_noise_scale!r}; choose one of {GOAL_NOISE_SCALES}")
        check_out_of_bounds(out_of_bounds)
        if seed_goals not in SEED_GOALS:
            raise ValueError(f"{owner}: unknown seed_goals {seed_goals!r}; choose one of {SEED_GOALS}")
        self.gan_iterations = int(gan_iterations)
        self.init_gan_iterations = int(init_gan_iterations)
        self.init_episodes = int(init_episodes)
        self.buffer_fraction = float(buffer_fraction)
        self.coll_eps = float(coll_eps)
        self.goal_noise_std = float(goal_noise_std)
        self.goal_noise_scale = goal_noise_scale
        self.out_of_bounds = out_of_bounds
        self.seed_goals = seed_goals

    def setup(self) -> None:
        ctx = self.context
        assert ctx.adapter is not None
        if ctx.gan is None:
            ctx.gan = GoalGAN(ctx.adapter.goal_low, ctx.adapter.goal_high, seed=ctx.seed, **ctx.gan_kwargs)

    def initialise(self) -> None:
        ctx = self.context
        assert ctx.gan is not None
        achieved = ctx.achieved_goals(self.init_episodes)
        if self.seed_goals == "demos":
            assert ctx.buffer is not None
            demo = ctx.demo_goals()
            if demo is None or len(demo) == 0:
                raise ValueError(f"method {self.name!r} with seed_goals='demos' needs a learner with demonstrations "
                                 f"(a goalGAIL learner); {type(ctx.model).__name__} has none")
            demo = self.into_box(np.asarray(demo, dtype=np.float32))
            ctx.buffer.add(demo)
            ctx.record("curriculum/seed_goals", len(demo))
            repeats = max(1, -(-len(achieved) // len(demo)))  # ceil: as many demonstration goals as achieved ones
            achieved = np.concatenate([achieved, np.tile(demo, (repeats, 1))[: max(len(achieved), len(demo))]])
        ctx.check_gan_losses(ctx.gan.pretrain(achieved, self.init_gan_iterations), "pretraining")

    def positives(self, labels: np.ndarray) -> np.ndarray:
        """The GAN's binary labels: 1 for GOID goals (``goid_labels``)."""
        return (labels == GOID).astype(np.float32)

    def update(self, goals: np.ndarray, labels: np.ndarray) -> dict[str, float]:
        ctx = self.context
        assert ctx.gan is not None and ctx.buffer is not None
        positive = self.positives(labels)
        if positive.sum() == 0:
            ctx.record("curriculum/gan_skipped", 1)
            if ctx.verbose:
                print(f"[GoalGAN] iteration {ctx.iteration}: no GOID goal, GAN update skipped")
            return {"d_loss": np.nan, "g_loss": np.nan}
        losses = ctx.gan.train(goals, positive, self.gan_iterations)
        ctx.check_gan_losses(losses, f"iteration {ctx.iteration}")
        ctx.buffer.add(goals[positive > 0])
        return losses

    def generate(self, n: int, noise_std: float) -> np.ndarray:
        """``n`` GAN goals plus Gaussian noise of ``noise_std`` (in units of ``goal_noise_scale``), not clipped."""
        ctx = self.context
        assert ctx.gan is not None and ctx.buffer is not None
        new = ctx.gan.sample(n)
        return self.perturbed(new, noise_std, self._noise_scale(new)) if noise_std > 0 else new

    def _noise_scale(self, generated: np.ndarray) -> np.ndarray:
        """Per-dimension unit of the goal noise (``goal_noise_scale``)."""
        ctx = self.context
        assert ctx.buffer is not None
        if self.goal_noise_scale == "spread":
            return (ctx.buffer.goals if len(ctx.buffer) >= 2 else generated).std(axis=0)
        return ctx.half_width

    def sample(self, n: int) -> np.ndarray:
        buffer = self.context.buffer
        assert buffer is not None
        n_old = min(int(round(self.buffer_fraction * n)), len(buffer))
        goals = np.concatenate([self.generate(n - n_old, self.goal_noise_std), buffer.sample(n_old)])
        return self.into_box(goals)

    def candidates(self, n: int, noise_std: float) -> np.ndarray:
        """Candidates of a stalled curriculum: GAN goals and goal-buffer goals (the frontier found so far) in the
        proportions of :meth:`sample`, all with noise of ``noise_std`` (in ``goal_noise_scale`` units), in the box."""
        buffer = self.context.buffer
        assert buffer is not None
        n_old = min(int(round(self.buffer_fraction * n)), len(buffer))
        goals = self.generate(n - n_old, noise_std)
        if n_old:
            old = self.perturbed(buffer.sample(n_old), noise_std, self._noise_scale(goals))
            goals = np.concatenate([goals, old])
        return self.into_box(goals)
