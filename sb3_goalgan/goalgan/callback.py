"""Goal GAN curriculum as an SB3 callback (Florensa et al., ICML 2018, Algorithm 1).

Every outer iteration (``steps_per_iteration`` env steps of the learner):

1. label the goals of the current set as GOID or not (``label_source``): from the training episodes that
   targeted them and/or from ``n_rollouts`` extra evaluation rollouts per goal (counted as env steps), or from a
   goal-success model pooled over nearby goals that costs no env steps (``label_source="predictor"``,
   :class:`~sb3_goalgan.goalgan.success_model.KernelSuccessModel`), or from the learner's critic, calibrated on
   the training episodes (``label_source="critic"``, :mod:`~sb3_goalgan.goalgan.critic_labels`), also free;
2. train the GAN on the labelled goals (skipped, and logged, when no goal is GOID: normal early and late);
3. add GOID goals to the goal buffer (de-duplicated by ``coll_eps``);
4. sample the next set: 2/3 fresh GAN goals (plus Gaussian noise, clipped to the bounds or reflected back inside:
   ``out_of_bounds``) and 1/3 from the
   buffer, and push it to every env copy with ``env_method("set_goals", ...)``.

Observers (a goal-space picture per iteration, extra logs) subscribe with
:meth:`GoalGANCallback.add_iteration_listener`; the callback itself draws nothing
(:class:`sb3_goalgan.plotting.GoalSpacePlotCallback` is the picture, as a callback of its own).

Opt-in additions: when the GOID share stays low (``stall_patience``), the next set is rejection-sampled on the
success model from widely perturbed GAN / buffer goals, so that the curriculum keeps moving toward unsolved goals;
``replay_old_fraction`` keeps a share of old, mastered goals in every set against forgetting; when the goals found
so far stop spreading although they stay GOID (``frontier_patience``), part of every set is pushed outward from the
sparse rim of the goal buffer.

How each set is chosen is the method's :class:`~sb3_goalgan.goalgan.samplers.GoalSampler` (one class per method,
registered in :data:`~sb3_goalgan.goalgan.samplers.SAMPLERS`); the baselines run through the same loop, chosen by
``method``:

- ``goalgan``: the above;
- ``fit_all``: the GAN trained on every attempted goal, without GOID labels (the paper's ablation);
- ``uniform``: goals uniform over the goal-space box; ``uniform_feasible``: uniform over feasible goals;
- ``uniform_l2``: uniform goals with the reward ``-||achieved - desired||`` every step;
- ``oracle``: rejection sampling: uniform feasible goals kept when their estimated success is GOID,
  with the env steps of that estimation counted;
- ``mega``: a modern baseline, MEGA (Pitis et al., ICML 2020): the achieved goals of lowest estimated density that
  the learner's critic rates reachable (:class:`~sb3_goalgan.goalgan.samplers.MegaSampler`).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_goalgan.goalgan.critic_labels import PlattCalibration, has_critic, start_state_values
from sb3_goalgan.goalgan.frontier import OUT_OF_BOUNDS, lattice_cells, outermost, touched_cells
from sb3_goalgan.goalgan.gan import GoalGAN
from sb3_goalgan.goalgan.goal_buffer import GoalBuffer
from sb3_goalgan.goalgan.labels import (
    GOID,
    TOO_EASY,
    TOO_HARD,
    check_success_bounds,
    difficulty_labels,
    success_per_goal,
)
from sb3_goalgan.goalgan.samplers import GoalSampler, make_sampler, registered_methods, sampler_class
from sb3_goalgan.goalgan.success_model import KernelSuccessModel, brier_score
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper
from sb3_goalgan.goals.base import check_goals, make_registered_env
from sb3_goalgan.goals.coverage import evaluate_coverage

#: The registered goal-sampling methods (:mod:`sb3_goalgan.goalgan.samplers`), the paper's first.
METHODS = registered_methods()
LABEL_SOURCES = ("rollouts", "episodes", "both", "predictor", "critic")
GOAL_NOISE_SCALES = ("bounds", "spread")

#: An outer-iteration listener: called as ``listener(callback, goid_fraction)`` (see
#: :meth:`GoalGANCallback.add_iteration_listener`).
IterationListener = Callable[["GoalGANCallback", float], None]


class GoalGANCallback(BaseCallback):
    """Automatic goal curriculum for any SB3 learner whose env copies are wrapped in
    :class:`~sb3_goalgan.goalgan.wrapper.GoalCurriculumWrapper`.

    :param method: one of :data:`METHODS` (Goal GAN or a baseline of the paper): the name of a registered
        :class:`~sb3_goalgan.goalgan.samplers.GoalSampler`
    :param n_goals: size of the goal set pushed each outer iteration
    :param steps_per_iteration: learner env steps per outer iteration
    :param r_min: lower success bound of a GOID goal (paper: 0.1)
    :param r_max: upper success bound of a GOID goal (paper: 0.9)
    :param n_rollouts: extra labelling rollouts per goal (0: label from training episodes only)
    :param label_source: ``"rollouts"``, ``"episodes"``, ``"both"`` (pooled outcomes) or ``"predictor"``: the
        success model's estimate (below), which pools the training episodes of nearby goals, so that GOID labels
        (Sec. 4.1, Eq. 3) are graded rather than 0 / 1/2 / 1 from a goal's own few attempts, at no env steps;
        or ``"critic"``: the learner's value of each goal from the start state (``Q(s0, pi(s0, g), g)``, ``V(s0, g)``
        for on-policy learners), mapped to a success probability by a logistic fit to the last
        ``critic_calibration_records`` episode outcomes, refitted every outer iteration (a learner with a critic
        only; the stall and frontier pushes then rate their candidates by it too). Goal GAN's only: the baselines,
        which do not choose goals by label, label from their training episodes
        (free, logged only)
    :param gan_iterations: GAN minibatch steps per outer iteration (original code: 200-300)
    :param init_gan_iterations: GAN steps of the initial fit to goals the untrained policy reaches
    :param init_episodes: episodes of the untrained policy whose achieved goals initialise the GAN
    :param buffer_fraction: share of each goal set replayed from the goal buffer (paper: 1/3)
    :param coll_eps: a goal joins the buffer only if farther than this from every stored goal
    :param goal_noise_std: std of Gaussian noise added to generated goals, in units of the goal-space
        half-width per dimension (the GAN's normalised space). 0.1 = the original point_nd code's 0.5 on its
        [-5, 5] goal box: the noise is what puts goals past the policy's frontier, where the GOID goals are
        (the measured effect of this setting: ``benchmarks/results/goalgan/README.md``)
    :param goal_noise_scale: what ``goal_noise_std`` is a fraction of, per dimension: ``"bounds"`` (the goal-space
        half-width, the original code's fixed noise) or ``"spread"`` (the standard deviation of the goal buffer,
        i.e. of every GOID goal found so far; the generated goals' spread while it holds fewer than two). A fixed noise
        is the same in every dimension, so where the feasible goals fill only a thin slice of the box (the point
        mass's [-0.3, 0.3] dims) most noisy goals leave the feasible set. The buffer, unlike the freshly
        generated goals, only grows: scaling to the generated goals' own spread lets the noise shrink with a
        narrowing GAN, which can starve the curriculum of goals past the frontier (measured:
        ``benchmarks/results/goalgan/README.md``)
    :param oracle_max_batches: the oracle's rejection sampling draws at most this many batches of
        ``n_goals`` candidates per outer iteration
    :param mega_n_candidates: MEGA (Pitis et al., ICML 2020, Sec. 4-5): achieved goals drawn as candidates each
        outer iteration, of which the ``n_goals`` of lowest density are chosen (mrl: 500 per env and episode); at
        least ``n_goals``
    :param mega_kde_samples: MEGA: achieved goals the Gaussian kernel density estimate is fitted to (mrl: 10000)
    :param mega_bandwidth: MEGA: the KDE's bandwidth on achieved goals standardised by their mean and standard
        deviation (mrl: 0.1)
    :param mega_value_cutoff: MEGA: candidates whose critic value from the start state, ``Q(s0, pi(s0, g), g)`` (or
        ``V(s0, g)`` for on-policy learners), is below this are dropped as unreachable (mrl's ``cutoff``, here fixed,
        in the learner's return units); None: no absolute cutoff
    :param mega_value_quantile: MEGA: candidates whose critic value is below this quantile of the candidates' values
        are dropped too (a cutoff that needs no knowledge of the reward scale); 0: none
    :param label_env: env for labelling / initial / oracle rollouts: a gym env (wrapped here if needed),
        an env id, or None to build one from the training env's spec
    :param label_deterministic: whether labelling rollouts use the deterministic policy (the original code
        labels with the stochastic training policy)
    :param gan_kwargs: passed to :class:`~sb3_goalgan.goalgan.gan.GoalGAN` (noise_dim, hidden sizes, a, b, c,
        lr, batch_size)
    :param adapter_kwargs: passed to the label env's adapter (e.g. a fixed start)
    :param success_model_kwargs: passed to :class:`~sb3_goalgan.goalgan.success_model.KernelSuccessModel`
        (``bandwidth``, a number or ``"cv"``, ``max_records``, ``prior_weight``, ``prior_mean``, ``min_support``).
        The model is trained on every finished training episode (and labelling rollout) whatever the label source;
        where labelling rollouts run, its predictions are scored against them (``curriculum/success_model_brier``);
        the width in use is logged as ``curriculum/success_model_bandwidth``
    :param critic_calibration_records: ``label_source="critic"``: the most recent episode outcomes (of the success
        model's window) the critic's values are calibrated on
    :param stall_patience: after this many consecutive outer iterations with a GOID share below
        ``stall_threshold``, the next set is drawn from ``stall_candidates`` x as many candidates (the method's
        goals and buffer goals plus Gaussian noise of ``stall_noise_std``), kept where the success model rates them
        GOID: rejection sampling on the model, not on rollouts. Without it, a curriculum whose goals all became too
        easy stops training the GAN (no positives, Eq. 4) and idles. 0 (default): off. Only for methods that follow
        the policy's frontier (the GAN ones)
    :param stall_threshold: GOID share below which an outer iteration counts as stalled
    :param stall_noise_std: std of the stall candidates' noise, in units of ``goal_noise_scale`` (wider than
        ``goal_noise_std``: it must reach past the frontier the GAN no longer follows)
    :param stall_candidates: candidates per goal of a stalled iteration's set
    :param replay_old_fraction: share of every goal set replayed from old goals, every labelled goal that was GOID
        or too easy (de-duplicated by ``coll_eps``), as the original rllab-curriculum code replays old goals: the
        policy keeps practising what it has mastered, so coverage does not fall after its peak. 0 (default): off
    :param frontier_patience: after this many consecutive outer iterations in which the goal buffer (every GOID
        goal found so far) reached no new cell of a ``frontier_grid`` per dimension lattice over the goal box, a share
        ``frontier_fraction`` of every set is drawn (until it reaches a new cell; never once every cell holds one)
        from ``stall_candidates`` x as many candidates around the buffer's sparse rim (its goals farthest from
        their 5th nearest neighbour) plus noise of
        ``stall_noise_std``, kept where the success model rates them GOID (never-tried places get its prior, GOID),
        those in cells no buffer goal reached first. It covers what the stall rule cannot see: a GAN whose goals stay
        GOID but stop spreading, so that a region of the goal space is never proposed. 0 (default): off. Only for
        methods that follow the frontier; meant for low-dimensional goal spaces (a fine lattice in many dimensions
        gives every new goal a cell of its own)
    :param frontier_fraction: share of a pushed set's goals (after the replayed old ones) drawn at the frontier
    :param frontier_grid: cells per dimension of the lattice that measures how far the goal buffer reaches
    :param frontier_give_up: stop pushing once this many pushed iterations have gone by without the reach growing,
        until it grows again. In a maze the lattice also counts wall cells, so a reach can stop one cell short
        of saturation and the push would then take its share of every set for the rest of the run (measured on the
        multi-path maze: 99 of 100 cells, pushed at every iteration from 243k of 300k). 0 (default): never give up
    :param out_of_bounds: how noisy goals past the goal box are brought back: ``"clip"`` (default, the original
        code's: onto the box's faces, where in a maze they sit on a wall) or ``"reflect"`` (mirrored back inside)
    :param seed: seeds the GAN, the buffer and the goal sampling
    :param verbose: 1 prints one line per outer iteration
    """

    def __init__(
        self,
        method: str = "goalgan",
        n_goals: int = 300,
        steps_per_iteration: int = 10_000,
        r_min: float = 0.1,
        r_max: float = 0.9,
        n_rollouts: int = 3,
        label_source: str = "rollouts",
        gan_iterations: int = 200,
        init_gan_iterations: int = 500,
        init_episodes: int = 10,
        buffer_fraction: float = 1.0 / 3.0,
        coll_eps: float = 0.3,
        goal_noise_std: float = 0.1,
        goal_noise_scale: str = "bounds",
        oracle_max_batches: int = 5,
        mega_n_candidates: int = 500,
        mega_kde_samples: int = 10_000,
        mega_bandwidth: float = 0.1,
        mega_value_cutoff: float | None = None,
        mega_value_quantile: float = 0.25,
        success_model_kwargs: dict[str, Any] | None = None,
        critic_calibration_records: int = 2000,
        stall_patience: int = 0,
        stall_threshold: float = 0.1,
        stall_noise_std: float = 0.3,
        stall_candidates: int = 10,
        replay_old_fraction: float = 0.0,
        frontier_patience: int = 0,
        frontier_fraction: float = 0.5,
        frontier_grid: int = 10,
        frontier_give_up: int = 0,
        out_of_bounds: str = "clip",
        label_env: gym.Env | str | None = None,
        label_deterministic: bool = False,
        gan_kwargs: dict[str, Any] | None = None,
        adapter_kwargs: dict[str, Any] | None = None,
        seed: int | None = None,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        method_class = sampler_class(method)  # ValueError for an unknown method
        if label_source not in LABEL_SOURCES:
            raise ValueError(f"unknown label_source {label_source!r}; choose one of {LABEL_SOURCES}")
        if goal_noise_scale not in GOAL_NOISE_SCALES:
            raise ValueError(f"unknown goal_noise_scale {goal_noise_scale!r}; choose one of {GOAL_NOISE_SCALES}")
        check_success_bounds(r_min, r_max)
        if label_source in ("rollouts", "both") and n_rollouts < 1 and method_class.uses_labels:
            raise ValueError(f"label_source={label_source!r} needs n_rollouts >= 1")
        if not 0.0 <= buffer_fraction < 1.0:
            raise ValueError(f"buffer_fraction must be in [0, 1), got {buffer_fraction}")
        if not 0.0 <= replay_old_fraction < 1.0:
            raise ValueError(f"replay_old_fraction must be in [0, 1), got {replay_old_fraction}")
        if stall_patience < 0 or stall_candidates < 1 or stall_noise_std < 0:
            raise ValueError("need stall_patience >= 0, stall_candidates >= 1 and stall_noise_std >= 0")
        if frontier_patience < 0 or frontier_grid < 1 or not 0.0 < frontier_fraction <= 1.0:
            raise ValueError("need frontier_patience >= 0, frontier_grid >= 1 and 0 < frontier_fraction <= 1, got "
                             f"{frontier_patience}, {frontier_grid} and {frontier_fraction}")
        if frontier_give_up < 0:
            raise ValueError(f"frontier_give_up must be >= 0, got {frontier_give_up}")
        if out_of_bounds not in OUT_OF_BOUNDS:
            raise ValueError(f"unknown out_of_bounds {out_of_bounds!r}; choose one of {OUT_OF_BOUNDS}")
        if critic_calibration_records < 1:
            raise ValueError(f"critic_calibration_records must be >= 1, got {critic_calibration_records}")
        if n_goals < 1 or steps_per_iteration < 1:
            raise ValueError("n_goals and steps_per_iteration must be >= 1")
        self.method = method
        self.n_goals = n_goals
        self.steps_per_iteration = steps_per_iteration
        self.r_min, self.r_max = r_min, r_max
        self.n_rollouts = n_rollouts
        self.label_source = label_source
        self.gan_iterations = gan_iterations
        self.init_gan_iterations = init_gan_iterations
        self.init_episodes = init_episodes
        self.buffer_fraction = buffer_fraction
        self.coll_eps = coll_eps
        self.goal_noise_std = goal_noise_std
        self.goal_noise_scale = goal_noise_scale
        self.oracle_max_batches = oracle_max_batches
        self.mega_n_candidates = mega_n_candidates
        self.mega_kde_samples = mega_kde_samples
        self.mega_bandwidth = mega_bandwidth
        self.mega_value_cutoff = mega_value_cutoff
        self.mega_value_quantile = mega_value_quantile
        self.success_model_kwargs = success_model_kwargs or {}
        self.critic_calibration_records = critic_calibration_records
        self.stall_patience = stall_patience
        self.stall_threshold = stall_threshold
        self.stall_noise_std = stall_noise_std
        self.stall_candidates = stall_candidates
        self.replay_old_fraction = replay_old_fraction
        self.frontier_patience = frontier_patience
        self.frontier_fraction = frontier_fraction
        self.frontier_grid = frontier_grid
        self.frontier_give_up = frontier_give_up
        self.out_of_bounds = out_of_bounds
        self.label_deterministic = label_deterministic
        self.gan_kwargs = gan_kwargs or {}
        self.adapter_kwargs = adapter_kwargs or {}
        self.seed = seed
        self._label_env_arg = label_env

        self.rng = np.random.default_rng(seed)
        self.gan: GoalGAN | None = None
        self.buffer: GoalBuffer | None = None
        #: Old GOID / too-easy goals replayed against forgetting (``replay_old_fraction``).
        self.old_goals: GoalBuffer | None = None
        self.success_model: KernelSuccessModel | None = None
        #: ``label_source="critic"``: critic value -> success probability, refitted every outer iteration.
        self.critic_calibration = PlattCalibration()
        self.sampler: GoalSampler = make_sampler(method, self)
        method_class.check_kwargs(self)
        self.stall_count = 0  # consecutive outer iterations with a GOID share below stall_threshold
        self._stall_stats: dict[str, float] = {}
        self.frontier_reach = 0  # most lattice cells the goal buffer has reached (frontier_patience)
        self.frontier_count = 0  # consecutive outer iterations in which that reach did not grow
        self.frontier_pushes = 0  # pushed iterations since the reach last grew (frontier_give_up)
        self._success_model_stats: dict[str, float] = {}
        self.label_env: GoalCurriculumWrapper | None = None
        self.goals: np.ndarray | None = None
        self.iteration = 0
        self.curriculum_env_steps = 0  # labelling, initialisation and oracle rollouts
        self.curriculum_seconds = 0.0  # wall time spent in labelling and GAN training
        #: One entry per outer iteration: total env steps and the shares of GOID / too easy / too hard goals.
        self.label_history: list[dict[str, float]] = []
        self._last_iteration_step = 0
        self._pending_state: dict[str, Any] | None = None
        # Episode outcomes taken from the envs by state_dict() before the outer iteration that labels them.
        self._carried_records: list[dict[str, np.ndarray]] = []
        self.last_labels: np.ndarray | None = None  # difficulty labels of the last labelled set (for plots)
        self.last_labelled_goals: np.ndarray | None = None
        #: Non-finite goals (a diverged GAN's NaN) replaced before reaching the envs, over the whole run.
        self.n_nonfinite_goals = 0
        self._warned: set[str] = set()  # which of the once-per-run warnings were given
        # Observers of the outer iterations (add_iteration_listener); not part of state_dict().
        self._iteration_listeners: list[IterationListener] = []

    # -- observers --------------------------------------------------------------------------------------------
    def add_iteration_listener(self, listener: IterationListener) -> IterationListener:
        """Call ``listener(self, goid_fraction)`` after every outer iteration.

        It is called once the iteration's goals are labelled and the next set is pushed, before the iteration's
        values are logged: :attr:`iteration` is already the new count, :attr:`last_labelled_goals` /
        :attr:`last_labels` are the goals just labelled (and their too hard / GOID / too easy labels),
        :attr:`goals` the set just pushed and ``goid_fraction`` the GOID share of the labelled goals. This is how
        pictures and other observers attach without the curriculum knowing about them (e.g.
        :class:`sb3_goalgan.plotting.GoalSpacePlotCallback`). A listener should only read: what it changes in the
        callback changes the curriculum.

        Listeners are not part of :meth:`state_dict` (a loaded curriculum has the listeners of the callback it is
        loaded into). Adding one twice registers it once.

        :param listener: called as ``listener(callback, goid_fraction)``
        :return: ``listener`` (so that the method can be used as a decorator)
        """
        if not callable(listener):
            raise TypeError(f"add_iteration_listener: {listener!r} is not callable")
        if listener not in self._iteration_listeners:
            self._iteration_listeners.append(listener)
        return listener

    def remove_iteration_listener(self, listener: IterationListener) -> None:
        """Stop calling ``listener`` (nothing happens if it was not registered)."""
        if listener in self._iteration_listeners:
            self._iteration_listeners.remove(listener)

    @property
    def iteration_listeners(self) -> tuple[IterationListener, ...]:
        """The registered outer-iteration listeners, in calling order."""
        return tuple(self._iteration_listeners)

    # -- set-up -----------------------------------------------------------------------------------------------
    def _make_label_env(self) -> GoalCurriculumWrapper:
        env = self._label_env_arg
        if env is None:
            spec = self.training_env.get_attr("spec", indices=[0])[0]
            if spec is None:
                raise ValueError("the training env has no spec: pass label_env to GoalGANCallback")
            env = make_registered_env(spec)
        elif isinstance(env, str):
            env = gym.make(env)
        if not isinstance(env, GoalCurriculumWrapper):
            env = GoalCurriculumWrapper(env, adapter_kwargs=self.adapter_kwargs)
        return env

    def _init_callback(self) -> None:
        # Every copy, not only env 0: goals are pushed to (and outcomes read from) all of them with env_method.
        wrapped = self.training_env.env_is_wrapped(GoalCurriculumWrapper)
        missing = [i for i, ok in enumerate(wrapped) if not ok]
        if missing:
            raise ValueError(
                f"GoalGANCallback needs every training env wrapped in GoalCurriculumWrapper "
                f"(e.g. make_vec_env(..., wrapper_class=GoalCurriculumWrapper)): training env indices {missing} "
                f"of {len(wrapped)} are not"
            )
        # learn() may be called several times (chunked training, resumed runs): set up once.
        if self.label_env is None:
            self.label_env = self._make_label_env()
            if self.seed is not None:
                self.label_env.reset(seed=self.seed)
        adapter = self.adapter = self.label_env.adapter
        if self._uses_critic_labels and not has_critic(self.model):
            raise ValueError(f"label_source='critic' needs a learner with a critic (policy.critic or "
                             f"policy.predict_values); {type(self.model).__name__} has neither")
        self.sampler.setup()
        if self.buffer is None:
            self.buffer = GoalBuffer(adapter.goal_dim, coll_eps=self.coll_eps, seed=self.seed)
        if self.old_goals is None:
            self.old_goals = GoalBuffer(adapter.goal_dim, coll_eps=self.coll_eps, seed=self.seed)
        if self.success_model is None:
            self.success_model = KernelSuccessModel(adapter.goal_low, adapter.goal_high, **self.success_model_kwargs)
        if self._pending_state is not None:
            self._apply_state(self._pending_state)
            self._pending_state = None
        if self.sampler.reward_type is not None:
            # The baseline's reward (uniform_l2); other methods keep the reward the wrappers were built with.
            self.training_env.env_method("set_reward_type", self.sampler.reward_type)

    def _on_training_start(self) -> None:
        # The outer-iteration clock runs on across learn() calls (chunked training, reset_num_timesteps=False);
        # it restarts only with the first call or when SB3 restarts num_timesteps.
        if self.goals is None or self.num_timesteps < self._last_iteration_step:
            self._last_iteration_step = self.num_timesteps
        if self.goals is None:
            start = time.perf_counter()
            self.sampler.initialise()
            self.goals = self._next_goals()
            self.curriculum_seconds += time.perf_counter() - start
        self._push_goals()

    # -- the outer iteration ----------------------------------------------------------------------------------
    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        # At a rollout's end the learner is between collection and update: a safe point for new goals.
        if self.num_timesteps - self._last_iteration_step >= self.steps_per_iteration:
            self._last_iteration_step = self.num_timesteps
            self.outer_iteration()

    def outer_iteration(self) -> None:
        """Label the current goals, train the GAN, sample and push the next goal set."""
        assert self.goals is not None and self.buffer is not None
        start = time.perf_counter()
        records = self._carried_records + self.training_env.env_method("pop_episode_records")
        self._carried_records = []
        success = self._estimate_success(self.goals, records)
        attempted = ~np.isnan(success)
        goals, success = self.goals[attempted], success[attempted]
        self.last_labelled_goals = goals
        self.last_labels = difficulty_labels(success, self.r_min, self.r_max) if len(goals) else np.zeros(0, int)
        labels = (self.last_labels == GOID).astype(np.float32)  # the GAN's binary labels (goid_labels)
        goid_fraction = float(labels.mean()) if len(labels) else 0.0

        losses = self.sampler.update(goals, self.last_labels)
        if self.replay_old_fraction > 0 and len(goals):
            assert self.old_goals is not None
            self.old_goals.add(goals[self.last_labels != TOO_HARD])
        stalled = False
        if self.stall_patience > 0 and self.sampler.follows_frontier:
            self.stall_count = self.stall_count + 1 if goid_fraction < self.stall_threshold else 0
            stalled = self.stall_count >= self.stall_patience
        pushed = False
        if self.frontier_patience > 0 and self.sampler.follows_frontier:
            reach = touched_cells(self.buffer.goals, self.adapter.goal_low, self.adapter.goal_high, self.frontier_grid)
            grew = reach > self.frontier_reach
            self.frontier_count = 0 if grew else self.frontier_count + 1
            self.frontier_pushes = 0 if grew else self.frontier_pushes
            self.frontier_reach = max(self.frontier_reach, reach)
            # Once every lattice cell holds a buffer goal there is nothing left to reach (in a maze, wall cells
            # included): pushing on would replace half of every set for good. frontier_give_up covers a reach that
            # stops short of that (cells no goal can be in).
            saturated = reach >= self.frontier_grid ** self.adapter.goal_dim
            gave_up = 0 < self.frontier_give_up <= self.frontier_pushes
            pushed = (self.frontier_count >= self.frontier_patience and not stalled and not saturated
                      and not gave_up and len(self.buffer) > 0)
            self.frontier_pushes += int(pushed)
        self.goals = self._next_goals(stalled=stalled, frontier=pushed)
        self._push_goals()
        self.iteration += 1
        self.curriculum_seconds += time.perf_counter() - start
        for listener in list(self._iteration_listeners):
            listener(self, goid_fraction)

        self.logger.record("curriculum/iteration", self.iteration)
        self.logger.record("curriculum/goid_fraction", goid_fraction)
        # The other two classes of the paper's goal-label plots: which way a collapsing GOID share went.
        too_easy = float(np.mean(self.last_labels == TOO_EASY)) if len(goals) else 0.0
        too_hard = float(np.mean(self.last_labels == TOO_HARD)) if len(goals) else 0.0
        self.logger.record("curriculum/too_easy_fraction", too_easy)
        self.logger.record("curriculum/too_hard_fraction", too_hard)
        self.logger.record("curriculum/attempted_fraction", len(goals) / max(len(attempted), 1))
        entry = dict(env_steps=self.total_env_steps, goid=goid_fraction, too_easy=too_easy, too_hard=too_hard,
                     n_labelled=len(labels))
        if (self.label_source in ("predictor", "critic") or self.stall_patience > 0 or self.replay_old_fraction > 0
                or self.frontier_patience > 0):
            # Opt-in features only, so that default runs keep the summaries they had.
            entry.update({k: v for k, v in self._success_model_stats.items() if np.isfinite(v)})
            entry.update(self._stall_stats)
        self.label_history.append(entry)
        for key, value in {**self._success_model_stats, **self._stall_stats}.items():
            self.logger.record(f"curriculum/{key}", value)
        self.logger.record("curriculum/n_goals", len(self.goals))
        self.logger.record("curriculum/n_labelled", len(labels))
        self.logger.record("curriculum/buffer_size", len(self.buffer))
        self.logger.record("curriculum/gan_d_loss", losses["d_loss"])
        self.logger.record("curriculum/gan_g_loss", losses["g_loss"])
        self.logger.record("curriculum/label_env_steps", self.curriculum_env_steps)
        self.logger.record("curriculum/total_env_steps", self.total_env_steps)
        self.logger.record("curriculum/overhead_seconds", self.curriculum_seconds)
        if self.verbose:
            print(
                f"[GoalGAN] it {self.iteration} steps {self.total_env_steps} goid {goid_fraction:.2f} "
                f"easy {too_easy:.2f} hard {too_hard:.2f} buffer {len(self.buffer)} d_loss {losses['d_loss']:.3f}"
            )

    @property
    def total_env_steps(self) -> int:
        """Learner env steps plus the curriculum's own rollouts: the budget the paper's curves count."""
        return int(self.num_timesteps + self.curriculum_env_steps)

    # -- pieces ------------------------------------------------------------------------------------------------
    def _rollout_success(self, goals: np.ndarray) -> np.ndarray:
        assert self.label_env is not None
        # The wrapper's own goal bookkeeping (and terminate-on-success) must not interfere: roll out the inner env.
        result = evaluate_coverage(
            self.model,
            self.label_env.env,
            goals=goals,
            n_rollouts=self.n_rollouts,
            deterministic=self.label_deterministic,
            seed=int(self.rng.integers(2**31)),
            require_feasible=False,  # a curriculum's goals may all be infeasible (early, or the uniform baseline)
        )
        self.curriculum_env_steps += int(result.env_steps)
        return np.asarray(result.per_goal, dtype=np.float64)

    def _estimate_success(self, goals: np.ndarray, records: list[dict[str, np.ndarray]]) -> np.ndarray:
        """Success rate per goal (NaN where nothing is known), pooled over the chosen label sources.

        Every episode outcome trains the success model first; where labelling rollouts run, the model's predictions
        for the labelled goals are scored against them (Brier score) before they are added to it.
        """
        assert self.success_model is not None
        n = len(goals)
        wins = np.zeros(n)
        tries = np.zeros(n)
        if records:
            self.success_model.add(np.concatenate([r["goal"] for r in records]),
                                   np.concatenate([r["success"] for r in records]))
        label_source = self.label_source if self.sampler.uses_labels else "episodes"
        predicted = self.success_model.predict(goals) if n else np.zeros(0)
        self._success_model_stats = {
            "success_model_mean": float(predicted.mean()) if n else float("nan"),
            "success_model_records": float(len(self.success_model)),
            "success_model_bandwidth": self.success_model.current_bandwidth,
        }
        if label_source == "predictor":
            return self.success_model.estimate(goals)
        if label_source == "critic":
            return self._critic_success(goals, records)
        if label_source in ("episodes", "both"):
            ids = np.concatenate([r["goal_id"] for r in records]) if records else np.zeros(0, np.int64)
            ok = np.concatenate([r["success"] for r in records]) if records else np.zeros(0, bool)
            valid = (ids >= 0) & (ids < n)
            rate, counts = success_per_goal(ids[valid], ok[valid], n)
            wins += np.nan_to_num(rate) * counts
            tries += counts
        if label_source in ("rollouts", "both"):
            observed = self._rollout_success(goals)
            self._success_model_stats["success_model_brier"] = brier_score(predicted, observed)
            self._success_model_stats["success_model_observed_mean"] = float(observed.mean()) if n else float("nan")
            self.success_model.add(goals, observed, self.n_rollouts)
            wins += observed * self.n_rollouts
            tries += self.n_rollouts
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(tries > 0, wins / np.maximum(tries, 1), np.nan)

    @property
    def _uses_critic_labels(self) -> bool:
        return self.label_source == "critic" and self.sampler.uses_labels

    def goal_values(self, goals: np.ndarray) -> np.ndarray | None:
        """The learner's critic value of pursuing each goal from a start state of the label env (a reset, no env
        step): :func:`~sb3_goalgan.goalgan.critic_labels.start_state_values`; None for a learner without a critic."""
        assert self.label_env is not None
        if not has_critic(self.model):
            return None
        return start_state_values(self.model, self.label_env.env, goals, seed=int(self.rng.integers(2**31)))

    def _predict_success(self, goals: np.ndarray) -> np.ndarray:
        """Estimated success per goal by the label source's model: the calibrated critic (``"critic"``) or the
        kernel success model (every other source)."""
        if self._uses_critic_labels:
            return self.critic_calibration.predict(self.goal_values(goals)) if len(goals) else np.zeros(0)
        assert self.success_model is not None
        return self.success_model.predict(goals)

    def _critic_success(self, goals: np.ndarray, records: list[dict[str, np.ndarray]]) -> np.ndarray:
        """``label_source="critic"``: refit the calibration on the recent outcomes with the current critic and rate
        ``goals`` by it.

        Two out-of-sample scores on the episodes that just finished: ``curriculum/critic_brier``, the last
        iteration's fit (with the current critic: it includes the critic's drift since), and
        ``curriculum/critic_brier_held_out``, a fit on the earlier outcomes only, with the current critic, which is
        how good the labels are on goals the fit has not seen.
        """
        assert self.success_model is not None
        stats = self._success_model_stats
        new_goals = np.concatenate([r["goal"] for r in records]) if records else np.zeros((0, self.adapter.goal_dim))
        observed = np.concatenate([r["success"] for r in records]).astype(np.float64) if records else np.zeros(0)
        past, outcomes, attempts = self.success_model.records()
        recent = slice(max(0, len(outcomes) - self.critic_calibration_records), None)
        past, outcomes, attempts = past[recent], outcomes[recent], attempts[recent]
        # One critic pass from one start state for all three goal sets, so that the scores, the fit and the labels
        # all use the same s0 (each reset of the label env draws its own start).
        every_goal = np.concatenate([new_goals, past, goals]).astype(np.float64)
        all_values = self.goal_values(every_goal) if len(every_goal) else np.zeros(0)
        new_values, values, goal_values = np.split(all_values, [len(new_goals), len(new_goals) + len(past)])
        if len(observed) and self.critic_calibration.n_fitted:
            before = self.critic_calibration.predict(new_values)
            stats.update(critic_brier=brier_score(before, observed), critic_observed_mean=float(observed.mean()),
                         critic_predicted_mean=float(before.mean()))
        if len(outcomes):
            n_new = min(len(observed), len(outcomes))  # the newest records are these episodes (add appends)
            if 0 < n_new < len(outcomes):
                held_out = PlattCalibration().fit(values[:-n_new], outcomes[:-n_new], attempts[:-n_new])
                stats["critic_brier_held_out"] = brier_score(held_out.predict(values[-n_new:]), outcomes[-n_new:])
            self.critic_calibration.fit(values, outcomes, attempts)
        predicted = self.critic_calibration.predict(goal_values) if len(goals) else np.zeros(0)
        stats.update(critic_slope=self.critic_calibration.slope, critic_records=float(self.critic_calibration.n_fitted),
                     success_model_mean=float(predicted.mean()) if len(goals) else float("nan"))
        return predicted

    def _achieved_goals_of_current_policy(self, n_episodes: int) -> np.ndarray:
        """Every achieved goal along ``n_episodes`` rollouts of the current policy towards the env's goals."""
        assert self.label_env is not None
        env = self.label_env
        env.set_goals(None)
        achieved = []
        for _ in range(n_episodes):
            obs, _ = env.reset(seed=int(self.rng.integers(2**31)))
            done = False
            while not done:
                achieved.append(np.array(obs["achieved_goal"], dtype=np.float32))
                action, _ = self.model.predict(obs, deterministic=False)
                obs, _, terminated, truncated, _ = env.step(action)
                self.curriculum_env_steps += 1
                done = terminated or truncated
            achieved.append(np.array(obs["achieved_goal"], dtype=np.float32))
        env.pop_episode_records()
        return np.stack(achieved)

    def _next_goals(self, stalled: bool = False, frontier: bool = False) -> np.ndarray:
        """The next goal set: the method's goals (or, ``stalled``, goals rejection-sampled on the success model; or,
        ``frontier``, a share of them pushed out from the goal buffer's rim) and a share ``replay_old_fraction`` of
        old goals."""
        assert self.old_goals is not None
        n_old = int(round(self.replay_old_fraction * self.n_goals)) if len(self.old_goals) else 0
        n_main = self.n_goals - n_old
        n_front = min(n_main, max(1, int(round(self.frontier_fraction * n_main)))) if frontier else 0
        self._stall_stats = {}
        if stalled:
            main = self._stall_goals(n_main)
        elif n_front:
            main = np.concatenate([self.sampler.sample(n_main - n_front), self._frontier_goals(n_front)])
        else:
            main = self.sampler.sample(n_main)
        if self.stall_patience > 0:
            self._stall_stats.update(stall_action=float(stalled), stall_count=float(self.stall_count))
        if self.frontier_patience > 0:
            self._stall_stats.update(frontier_action=float(n_front), frontier_count=float(self.frontier_count),
                                     frontier_reach=float(self.frontier_reach))
            if self.frontier_give_up > 0:  # opt-in: default runs keep the summaries they had
                self._stall_stats["frontier_pushes"] = float(self.frontier_pushes)
        if self.replay_old_fraction > 0:
            self._stall_stats["replayed_old"] = float(n_old)
        if n_old == 0:
            return main
        return np.concatenate([main, self.old_goals.sample(n_old)]).astype(np.float32)

    def _stall_goals(self, n: int) -> np.ndarray:
        """``n`` goals for a stalled curriculum: of ``stall_candidates * n`` candidates (the method's goals and
        goal-buffer goals, plus noise of ``stall_noise_std``), those the success model rates GOID, in random order;
        if too few, the candidates whose predicted success is closest to the middle of [r_min, r_max].

        Candidates far from every attempted goal get the model's prior (0.5, GOID), so the frontier just past the
        mastered region, where the policy was never sent, is what a stalled set is made of."""
        candidates = self.sampler.candidates(self.stall_candidates * n, self.stall_noise_std)
        candidates = candidates[np.isfinite(candidates).all(axis=1)]  # a diverged GAN's NaN goals
        if len(candidates) == 0:
            return self.sampler.sample(n)
        goals, goid_share = self._model_goid_goals(candidates, n)
        # Logged as curriculum/stall_model_goid_fraction: how much of the candidates' space the model rates GOID.
        self._stall_stats["stall_model_goid_fraction"] = goid_share
        return goals

    def _frontier_goals(self, n: int) -> np.ndarray:
        """``n`` goals pushed outward from a goal buffer that stopped spreading (``frontier_patience``): of
        ``stall_candidates * n`` candidates around the buffer's sparse rim (:func:`~sb3_goalgan.goalgan.frontier.
        outermost`) plus noise of ``stall_noise_std`` goal-box half-widths, those the success model rates GOID,
        the ones in lattice cells no buffer goal has reached first."""
        assert self.buffer is not None
        low, high = self.adapter.goal_low, self.adapter.goal_high
        rim = outermost(self.buffer.goals, low, high)
        candidates = rim[self.rng.integers(len(rim), size=self.stall_candidates * n)]
        candidates = self.sampler.into_box(self.sampler.perturbed(candidates, self.stall_noise_std))
        known = {tuple(c) for c in lattice_cells(self.buffer.goals, low, high, self.frontier_grid)}
        novel = np.array([tuple(c) not in known for c in lattice_cells(candidates, low, high, self.frontier_grid)])
        goals, goid_share = self._model_goid_goals(candidates, n, prefer=novel)
        self._stall_stats["frontier_model_goid_fraction"] = goid_share
        self._stall_stats["frontier_novel_fraction"] = float(novel.mean())
        return goals

    def _model_goid_goals(self, candidates: np.ndarray, n: int,
                          prefer: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """``n`` of ``candidates`` by the success model: those it rates GOID in random order (the ``prefer``-red
        ones first), then the others by how close their predicted success is to the middle of [r_min, r_max].

        :return: the goals and the share of candidates the model rates GOID
        """
        p = self._predict_success(candidates)
        is_goid = (p >= self.r_min) & (p <= self.r_max)
        order = self.rng.permutation(np.flatnonzero(is_goid))
        if prefer is not None:
            order = order[np.argsort(~prefer[order], kind="stable")]
        if len(order) < n:
            rest = np.flatnonzero(~is_goid)
            rest = rest[np.argsort(np.abs(p[rest] - 0.5 * (self.r_min + self.r_max)), kind="stable")]
            order = np.concatenate([order, rest])
        return candidates[order[:n]].astype(np.float32), float(is_goid.mean())

    def _push_goals(self) -> None:
        assert self.goals is not None
        self.goals = self._finite_goals(self.goals)
        self.training_env.env_method("set_goals", self.goals)

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(message, RuntimeWarning, stacklevel=3)
        if self.verbose:
            print(f"[GoalGAN] {message}")

    def _finite_goals(self, goals: np.ndarray) -> np.ndarray:
        """``goals`` with every non-finite goal replaced, logged as ``curriculum/nonfinite_goals``.

        A diverged GAN samples NaN goals; pushed to the envs they reach the policy's observations and crash the
        learner inside torch. They are replaced by goals from the goal buffer (GOID goals found so far) or, while
        it is empty, by uniform goals in the goal box, and the run goes on; a warning is given once per run.
        """
        goals = check_goals(goals, self.adapter.goal_dim, name="goals", owner="GoalGANCallback", finite=False).copy()
        bad = ~np.isfinite(goals).all(axis=1)
        n_bad = int(bad.sum())
        self.logger.record("curriculum/nonfinite_goals", n_bad)
        if n_bad == 0:
            return goals
        assert self.buffer is not None
        source = "goal buffer" if len(self.buffer) else "uniform goals in the goal box"
        goals[bad] = self.buffer.sample(n_bad) if len(self.buffer) else self.adapter.sample_uniform(self.rng, n_bad)
        self.n_nonfinite_goals += n_bad
        self._warn_once(
            "nonfinite_goals",
            f"GoalGANCallback: {n_bad} of {len(goals)} goals of iteration {self.iteration} are not finite (NaN / inf: "
            f"has the GAN diverged?); replaced by goals from the {source} (logged as curriculum/nonfinite_goals, "
            "warned once)",
        )
        return goals

    def _check_gan_losses(self, losses: dict[str, float], stage: str) -> None:
        """Say so (warn once, log ``curriculum/gan_nonfinite_loss``) when the GAN's losses are NaN / inf."""
        finite = bool(np.isfinite([losses["d_loss"], losses["g_loss"]]).all())
        self.logger.record("curriculum/gan_nonfinite_loss", int(not finite))
        if not finite:
            self._warn_once(
                "nonfinite_loss",
                f"GoalGANCallback: the GAN's losses are not finite at {stage} (d_loss={losses['d_loss']}, "
                f"g_loss={losses['g_loss']}): the GAN has diverged and its goals are no longer a curriculum; "
                "non-finite goals are replaced (curriculum/nonfinite_goals). Try a lower gan_kwargs['lr'].",
            )

    # -- persistence --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything a resumed run needs to continue the same curriculum.

        That includes the outer-iteration clock and, during training, the outcomes of the episodes finished since
        the last outer iteration (read from the envs, which keep them until that iteration labels them), so that a
        run resumed from a checkpoint saved mid-iteration labels its goals from the same episodes. Reading changes
        nothing: saving twice, or saving and going on, labels each episode once.
        """
        records = list(self._carried_records)
        if getattr(self, "model", None) is not None and self.model.get_env() is not None and self.goals is not None:
            records += self.training_env.env_method("episode_records")
        return {
            "method": self.method,
            "gan": None if self.gan is None else self.gan.state_dict(),
            "buffer": None if self.buffer is None else self.buffer.state_dict(),
            "goals": self.goals,
            "rng": self.rng.bit_generator.state,
            "iteration": self.iteration,
            "curriculum_env_steps": self.curriculum_env_steps,
            "curriculum_seconds": self.curriculum_seconds,
            "label_history": list(self.label_history),
            "last_iteration_step": self._last_iteration_step,
            "episode_records": records,
            "sampler": self.sampler.state_dict(),
            "success_model": None if self.success_model is None else self.success_model.state_dict(),
            "critic_calibration": self.critic_calibration.state_dict(),
            "old_goals": None if self.old_goals is None else self.old_goals.state_dict(),
            "stall_count": self.stall_count,
            "frontier_reach": self.frontier_reach,
            "frontier_count": self.frontier_count,
            "frontier_pushes": self.frontier_pushes,
        }

    def _apply_state(self, state: dict[str, Any]) -> None:
        if state["method"] != self.method:
            raise ValueError(f"saved curriculum is {state['method']!r}, this callback is {self.method!r}")
        if state["gan"] is not None:
            assert self.gan is not None
            self.gan.load_state_dict(state["gan"])
        if state["buffer"] is not None:
            assert self.buffer is not None
            self.buffer.load_state_dict(state["buffer"])
        self.goals = None if state["goals"] is None else np.asarray(state["goals"], dtype=np.float32)
        self.rng.bit_generator.state = state["rng"]
        self.iteration = state["iteration"]
        self.curriculum_env_steps = state["curriculum_env_steps"]
        self.curriculum_seconds = state["curriculum_seconds"]
        self.label_history = list(state.get("label_history", []))
        self._last_iteration_step = state.get("last_iteration_step", 0)
        self._carried_records = list(state.get("episode_records", []))
        # Saved by later versions only: older checkpoints resume with an empty success model / old-goal buffer.
        self.sampler.load_state_dict(state.get("sampler", {}))
        if state.get("success_model") is not None:
            assert self.success_model is not None
            self.success_model.load_state_dict(state["success_model"])
        if state.get("old_goals") is not None:
            assert self.old_goals is not None
            self.old_goals.load_state_dict(state["old_goals"])
        if state.get("critic_calibration") is not None:
            self.critic_calibration.load_state_dict(state["critic_calibration"])
        self.stall_count = int(state.get("stall_count", 0))
        self.frontier_reach = int(state.get("frontier_reach", 0))
        self.frontier_count = int(state.get("frontier_count", 0))
        self.frontier_pushes = int(state.get("frontier_pushes", 0))

    def save(self, path: str) -> None:
        th.save(self.state_dict(), path)

    def load(self, path: str) -> None:
        """Load a saved curriculum; applied now if the callback is set up, else when training starts."""
        state = th.load(path, weights_only=False)
        if self.buffer is None or self.success_model is None:  # not set up yet (_init_callback builds both)
            self._pending_state = state
        else:
            self._apply_state(state)
