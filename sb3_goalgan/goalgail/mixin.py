"""goalGAIL's parts as pieces any SB3 off-policy learner can use: :class:`GoalGAILMixin`.

Ding, Florensa, Phielipp, Abbeel, "Goal-conditioned Imitation Learning", NeurIPS 2019
(https://arxiv.org/abs/1906.05838), Algorithm 1, with the behaviour-cloning baseline of Nair, McGrew, Andrychowicz,
Zaremba, Abbeel, "Overcoming Exploration in Reinforcement Learning with Demonstrations", ICRA 2018.

The mixin adds goalGAIL to a learner (DDPG, TD3, SAC, sb3-contrib's TQC, see :mod:`sb3_goalgan.goalgail.goalgail`)
without a copy of the learner's ``train``: that loop stays SB3's own, and goalGAIL enters at three places it
already has.

1. **The batch** (demonstrations, expert relabelling, discriminator reward). Every SB3 ``train`` calls
   ``self.replay_buffer.sample(batch_size, env=...)`` once per gradient step. The
   :class:`~sb3_goalgan.goalgail.DemoHerReplayBuffer` returns the HER-relabelled agent rows followed by the
   relabelled demonstration rows, and hands that batch to its ``sample_hook`` (:meth:`GoalGAILMixin._on_sample`),
   which replaces every row's reward by ``r_env + delta * f(D)`` (or the ``mix`` combination) with the *current*
   discriminator, before the learner computes its critic target. The learner is asked for
   ``batch_size + demo_batch_size`` rows (``batch_size_includes_demos``), so that its ``batch_size`` is the number
   of rows it gets (TQC reshapes its target quantiles with it).
2. **The discriminator update** is its own step: :meth:`GoalGAILMixin.train` first runs the discriminator updates
   due in this call (``n_disc_updates`` every ``disc_train_freq`` gradient steps, counted with ``_n_updates``), as
   Algorithm 1 updates D before the policy, then the learner's ``train``.
3. **Behaviour cloning with the Q-filter** (``mode="her_bc"``) is an actor-loss term. The learners build their
   actor loss inside ``train``, so the term is added where its gradient goes: an optimiser step pre-hook on
   ``actor.optimizer`` (``register_step_pre_hook``) runs after SB3's ``actor_loss.backward()`` and before its
   ``step()``, and back-propagates ``bc_weight * L_BC`` on the demonstration rows of the same batch, which adds
   its gradient to the actor loss's. The step is then the one of the summed loss ``L_actor + bc_weight * L_BC``
   (Nair et al., Eq. 5-6), not a second, sequential update; it also follows the learner's schedule (TD3's
   ``policy_delay``). ``train/actor_loss`` is the learner's own term, the BC term is ``train/bc_loss``. For the
   stochastic actors (SAC, TQC) the cloned action is the deterministic one (tanh of the mean) and the Q-filter
   uses the value the learner's actor loss uses (SAC: min over the critics, TQC: mean of the quantiles).

Without demonstrations and discriminator (``mode="her"``) no hook is set: the learner runs exactly as SB3's
learner + ``HerReplayBuffer``.
"""

from __future__ import annotations

import io
import math
import numbers
import os
import pathlib
import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NamedTuple, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file, recursive_getattr
from stable_baselines3.common.type_aliases import DictReplayBufferSamples, GymEnv, MaybeCallback
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer
from torch import nn

from sb3_goalgan.demos.dataset import DemonstrationError, Demonstrations
from sb3_goalgan.goalgail.buffers import DemoHerReplayBuffer, as_demonstrations
from sb3_goalgan.goalgail.discriminator import (
    DISC_INPUTS,
    DISCRIMINATOR_KWARGS,
    GAIL_REWARDS,
    GoalDiscriminator,
    discriminator_loss,
    gail_reward,
)
from sb3_goalgan.goalgail.saving import (
    DISCRIMINATOR_MEMBER,
    DISCRIMINATOR_STATE,
    check_saved_by,
    describe_path,
    read_zip,
    write_zip,
)
from sb3_goalgan.goals.base import check_goal_observation_space

SelfGoalGAIL = TypeVar("SelfGoalGAIL", bound="GoalGAILMixin")


class ModeParts(NamedTuple):
    """What a ``mode`` turns on (the table of :mod:`sb3_goalgan.goalgail.goalgail`); every mode-dependent branch
    of the mixin reads one of these."""

    #: The agent's transitions are HER-relabelled (off: the buffer's ``n_sampled_goal=0``)
    agent_her: bool
    #: Demonstrations are needed and relabelled into every batch
    demos: bool
    #: A discriminator is trained and its reward replaces the env reward
    discriminator: bool
    #: Behaviour cloning with the Q-filter on the demonstration rows
    bc: bool


#: The modes and what each turns on.
MODES: dict[str, ModeParts] = {
    "goalgail": ModeParts(agent_her=True, demos=True, discriminator=True, bc=False),
    "gail": ModeParts(agent_her=False, demos=True, discriminator=True, bc=False),
    "her": ModeParts(agent_her=True, demos=False, discriminator=False, bc=False),
    "her_bc": ModeParts(agent_her=True, demos=True, discriminator=False, bc=True),
}
_DISCRIMINATOR_MODES = tuple(mode for mode, parts in MODES.items() if parts.discriminator)
REWARD_COMBINES = ("mix", "add")
WEIGHT_SCHEDULES = ("constant", "exponential", "linear")
# Buffer arguments GoalGAIL sets itself; passing them in replay_buffer_kwargs too would be ambiguous.
_OWN_BUFFER_KWARGS = ("demo_batch_size", "demo_relabel_prob")
# The discriminator settings of zips saved before ``discriminator_kwargs``, and their keys there.
_FLAT_DISCRIMINATOR_SETTINGS = {f"disc_{key}": key for key in ("net_arch", "activation_fn", "use_achieved_goal",
                                                                "normalize_input")}
# Per-call training statistics, recorded as ``train/<name>`` at the end of ``train``.
_SAMPLE_STATS = ("gail_reward_mean", "bc_loss", "bc_q_filter_accept", "target_q_clipped")


def _fused_adam_available(device: th.device) -> bool:
    """PyTorch's fused Adam runs on CPU (torch >= 2.4) and CUDA; other devices keep the default Adam."""
    return device.type in ("cpu", "cuda")


class GoalGAILMixin(OffPolicyAlgorithm):
    """goalGAIL (Ding et al. 2019) for an SB3 off-policy learner: put it before the learner,
    ``class GoalGAILSAC(GoalGAILMixin, SAC)``, and give the class ``policy_aliases`` with its ``MultiInputPolicy``.

    Each gradient step trains the learner on ``batch_size`` agent transitions (HER-relabelled) plus
    ``demo_batch_size`` demonstration transitions relabelled with their own future achieved goals (expert
    relabelling, Sec. 4.2). In the ``goalgail`` and ``gail`` modes the reward of every row is replaced, at sample
    time and with the current discriminator, by

    * ``gail_reward_combine="add"`` (the released code, the default): ``r = r_env + delta * f(D)``
    * ``gail_reward_combine="mix"`` (Algorithm 1 of the paper): ``r = (1 - delta) * r_env + delta * f(D)``

    where ``f(D) = clip(gail_reward_scale * f_kind(D(s, a|s', g)))`` and ``delta`` is annealed so the agent can
    outgrow the demonstrator. An annealing **epoch** is ``anneal_every`` environment steps, counted over all
    envs (``num_timesteps``): ``k = num_timesteps // anneal_every``; ``delta_k = gail_weight * decay**k``
    (``exponential``), ``gail_weight * max(0, 1 - k / gail_weight_anneal_epochs)`` (``linear``),
    ``gail_weight`` (``constant``), or ``schedule(k)`` for a callable.

    ``"add"`` is the default: it keeps the sparse env reward at full weight from the start, whereas with ``mix``
    and delta_0 = 1 the env reward is switched off at first (weight 1 - delta), so the agent learns only from
    f(D) until delta has decayed. Normalise the observations (``VecNormalize(norm_obs=True, norm_reward=False)``,
    the counterpart of the original's normaliser). Measured (both choices):
    ``benchmarks/results/goalgail/README.md``, section 5.

    The discriminator is trained ``n_disc_updates`` times every ``disc_train_freq`` gradient steps, on fresh
    balanced batches (``disc_batch_size`` agent and as many expert transitions, both relabelled like the
    policy batches, no reward computation), with BCE (expert = 1) plus a gradient penalty; the updates due in a
    ``train`` call run before the learner's gradient steps (see the module docstring).

    :param policy: The policy model to use (``MultiInputPolicy``, the only alias: goal envs have Dict observations)
    :param env: The environment (a goal env with Dict observations)
    :param args: The learner's own arguments after ``env``, in its order (e.g. DDPG's ``learning_rate``,
        ``buffer_size``, ...)
    :param demonstrations: Expert episodes: a :class:`~sb3_goalgan.demos.Demonstrations`, the path of its
        ``.npz``, or None (only for ``mode="her"``). Validated against the env's spaces. They may also be
        passed as ``replay_buffer_kwargs=dict(demonstrations=...)``. They are saved with the model.
    :param mode: ``"goalgail"``, ``"gail"``, ``"her"`` or ``"her_bc"`` (see :mod:`sb3_goalgan.goalgail.goalgail`)
    :param demo_batch_size: Demonstration transitions added to every gradient step's batch (96 as the
        original next to 256 agent transitions); 0 to keep demos out of the learner's update. They are sampled
        with replacement: more than there are demonstration transitions is allowed, with a warning
    :param demo_relabel_prob: Probability of relabelling a demonstration with a future achieved goal (0.8)
    :param disc_input: ``"s_s_g"`` (state-only D(s, s', g), the original's released configs) or ``"s_a_g"``
    :param discriminator_kwargs: Keyword arguments of the :class:`~sb3_goalgan.goalgail.GoalDiscriminator`, as
        ``policy_kwargs`` are the policy's: ``net_arch`` (hidden layers, (256, 256)), ``activation_fn`` (tanh),
        ``use_achieved_goal`` (state s = concat(observation, achieved_goal), True), ``normalize_input``
        (standardise D's inputs with running statistics of its training batches, as the original's inputs went
        through HER's normaliser; needed for the gradient penalty to leave D room to separate raw inputs that
        differ by centimetres, True) and ``clip_input`` (5)
    :param disc_learning_rate: Adam learning rate of the discriminator (1e-3, TF's default used originally)
    :param disc_grad_penalty: Gradient penalty coefficient lambda (10)
    :param n_disc_updates: Discriminator updates per trigger
    :param disc_train_freq: Trigger the discriminator updates every this many gradient steps. The original
        trains 20 times per cycle of 40 gradient steps: ``n_disc_updates=1, disc_train_freq=2`` (the default)
        keeps that ratio at SB3's default of one gradient step per env step
    :param disc_batch_size: Agent (and expert) transitions per discriminator update; None: ``demo_batch_size``
        (or 96 if that is 0)
    :param gail_reward_kind: f: ``"log_d"`` (log D, the original's default), ``"neg_log_1m_d"`` (-log(1-D)) or
        ``"logit"``
    :param gail_reward_scale: Multiplies f(D) (0.1 in the original)
    :param gail_reward_clip: If set, f(D) (after scaling) is clipped to ``[-clip, clip]``
    :param gail_reward_combine: ``"add"`` (released code, default) or ``"mix"`` (paper), see above
    :param gail_weight: delta_0, the initial weight of the discriminator reward
    :param gail_weight_schedule: ``"exponential"``, ``"linear"``, ``"constant"`` or a callable epoch -> delta
    :param gail_weight_decay: Per-epoch factor of the exponential schedule (0.9 as in the paper)
    :param gail_weight_anneal_epochs: Epochs for the linear schedule to reach 0
    :param anneal_every: Environment steps per annealing epoch (1000: 10 cycles x 2 episodes x 50 steps,
        one epoch of the original Fetch setup on one worker)
    :param bc_weight: lambda_bc of the ``her_bc`` mode: actor loss += lambda_bc * (1 / N_D) * sum over demo rows
        (Q-filtered) of ||pi(s) - a_demo||^2 (Nair et al. use lambda_2 = 1 / N_D, hence the normalisation)
    :param bc_q_filter: Only clone demo actions the critic rates higher than the policy's, Q(s, a_demo) >
        Q(s, pi(s)) (Nair et al.'s Q-filter)
    :param target_q_clip: ``(low, high)``, either may be None: clamp the target critic's values to this range
        before the learner builds its TD target ``r + gamma * Q'(s', a')``, HER's target clipping (Andrychowicz et
        al. 2017; the released goalGAIL code clips the target too). With the env's -1 / 0 reward and ``f(D) <= 0``
        (``log_d``) every return is <= 0, so ``(None, 0.0)`` only removes values no policy can reach: without it a
        critic can bootstrap its own over-estimate of the actor's actions upwards (the deadly triad) far above 0.
        It acts on every learner's target critic (a forward hook; SAC / TQC then subtract their entropy term);
        ``train/target_q_clipped`` logs the share of target values it clamped. None (default): no clipping
    :param kwargs: The learner's own keyword arguments (all keep their meaning and default). One difference in
        ``policy_kwargs``: without ``optimizer_kwargs`` the actor's and critic's Adam (and the discriminator's)
        use PyTorch's fused implementation on CPU / CUDA, the same update in one kernel per step (timings:
        ``benchmarks/results/goalgail/throughput.md``); ``optimizer_kwargs={}`` gives SB3's default Adam.
        ``_init_setup_model``: whether or not to build the networks at the creation of the instance

    No goalGAIL setting overrides one of the learner's the user passed: ``mode="gail"`` sets the buffer's
    ``n_sampled_goal=0`` (and refuses another value), ``mode="her"`` drops given demonstrations with a warning.

    Every goalGAIL argument is checked by the constructor (ValueError naming it: finite numbers, probabilities in
    [0, 1], decay in (0, 1], weights and scales >= 0, counts as ints), and so is the env (a goal env with
    ``compute_reward``; also by ``set_env`` and ``load``). ``save`` is SB3's, plus the discriminator and its
    optimiser in a zip member of their own, so that the ``.pth`` entries are the learner's and e.g. ``DDPG.load``
    reads a GoalGAIL zip (its policy; see :mod:`sb3_goalgan.goalgail.saving`); ``load`` refuses zips of other
    algorithms and of other goalGAIL learners.
    """

    replay_buffer: DemoHerReplayBuffer | HerReplayBuffer  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str,
        *args: Any,
        demonstrations: Demonstrations | str | os.PathLike | None = None,
        mode: str = "goalgail",
        demo_batch_size: int = 96,
        demo_relabel_prob: float = 0.8,
        disc_input: str = "s_s_g",
        discriminator_kwargs: dict[str, Any] | None = None,
        disc_learning_rate: float = 1e-3,
        disc_grad_penalty: float = 10.0,
        n_disc_updates: int = 1,
        disc_train_freq: int = 2,
        disc_batch_size: int | None = None,
        gail_reward_kind: str = "log_d",
        gail_reward_scale: float = 0.1,
        gail_reward_clip: float | None = None,
        gail_reward_combine: str = "add",
        gail_weight: float = 1.0,
        gail_weight_schedule: str | Callable[[int], float] = "exponential",
        gail_weight_decay: float = 0.9,
        gail_weight_anneal_epochs: int = 10,
        anneal_every: int = 1000,
        bc_weight: float = 1.0,
        bc_q_filter: bool = True,
        target_q_clip: Sequence[float | None] | None = None,
        **kwargs: Any,
    ):
        init_setup_model = kwargs.pop("_init_setup_model", True)
        if kwargs.get("policy_kwargs") is not None:  # SB3's learners add entries (SAC: use_sde), not to the user's
            kwargs["policy_kwargs"] = dict(kwargs["policy_kwargs"])
        super().__init__(policy, env, *args, _init_setup_model=False, **kwargs)  # type: ignore[misc, call-arg]
        if _fused_adam_available(self.device) and "optimizer_kwargs" not in self.policy_kwargs and (
            self.policy_kwargs.get("optimizer_class", th.optim.Adam) is th.optim.Adam
        ):
            self.policy_kwargs = {**self.policy_kwargs, "optimizer_kwargs": {"fused": True}}
        # Demonstrations and our own buffer settings may come through replay_buffer_kwargs (SB3 style); take
        # them out so that they are stored once (``self.demonstrations``), not pickled twice with the kwargs.
        self.replay_buffer_kwargs = dict(self.replay_buffer_kwargs)
        if "demonstrations" in self.replay_buffer_kwargs:
            from_kwargs = self.replay_buffer_kwargs.pop("demonstrations")
            if demonstrations is not None and from_kwargs is not None:
                raise ValueError("demonstrations given twice: as an argument and in replay_buffer_kwargs")
            demonstrations = demonstrations if demonstrations is not None else from_kwargs
        for key in _OWN_BUFFER_KWARGS:
            if key in self.replay_buffer_kwargs:
                raise ValueError(f"pass {key} to {type(self).__name__} directly, not in replay_buffer_kwargs")

        self.demonstrations = as_demonstrations(demonstrations)
        self.mode = mode
        self.demo_batch_size = demo_batch_size
        self.demo_relabel_prob = demo_relabel_prob
        self.disc_input = disc_input
        self.discriminator_kwargs = dict(discriminator_kwargs or {})
        self.disc_learning_rate = disc_learning_rate
        self.disc_grad_penalty = disc_grad_penalty
        self.n_disc_updates = n_disc_updates
        self.disc_train_freq = disc_train_freq
        self.disc_batch_size = disc_batch_size
        self.gail_reward_kind = gail_reward_kind
        self.gail_reward_scale = gail_reward_scale
        self.gail_reward_clip = gail_reward_clip
        self.gail_reward_combine = gail_reward_combine
        self.gail_weight = gail_weight
        self.gail_weight_schedule = gail_weight_schedule
        self.gail_weight_decay = gail_weight_decay
        self.gail_weight_anneal_epochs = gail_weight_anneal_epochs
        self.anneal_every = anneal_every
        self.bc_weight = bc_weight
        self.bc_q_filter = bc_q_filter
        self.target_q_clip = None if target_q_clip is None else tuple(target_q_clip)
        self.discriminator: GoalDiscriminator | None = None
        #: The learner class, saved in the zip's ``data`` so that ``load`` by another goalGAIL learner is refused
        #: (DDPG and TD3 share one policy class, so the policy alone cannot tell them apart).
        self.goalgail_learner = type(self).__qualname__
        # Set up by ``_setup_model`` (not saved): the BC hook's handle, the demo rows of the last sampled batch
        # (for the BC term), and the statistics of the current ``train`` call.
        self._bc_hook: th.utils.hooks.RemovableHandle | None = None
        self._target_q_hook: th.utils.hooks.RemovableHandle | None = None
        self._pending_demo: tuple[dict[str, th.Tensor], th.Tensor] | None = None
        self._sample_stats: dict[str, list[float]] = {key: [] for key in _SAMPLE_STATS}
        #: What the last ``train`` call logged under ``train/`` (the learner's own losses included), keys without the
        #: prefix: read by the benchmarks at each evaluation (SB3's logger clears its values at every dump).
        self.last_train_stats: dict[str, float] = {}
        # Argument checks that do not need the env or the demonstrations (again in ``_setup_model``, for the
        # values ``load`` restores); the defaults are valid, so they pass when ``load`` builds an empty instance.
        self._check_arguments()
        if self.env is not None:
            _check_goal_env(self.env)

        if init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup

    def _get_policy_from_name(self, policy_name: str) -> type[BasePolicy]:
        if policy_name not in self.policy_aliases:
            raise ValueError(
                f"{type(self).__name__} needs a goal env (Dict observations with 'observation', 'achieved_goal' and "
                f"'desired_goal'), hence one of the policies {sorted(self.policy_aliases)}: got {policy_name!r}"
            )
        return self.policy_aliases[policy_name]

    @property
    def parts(self) -> ModeParts:
        """What the ``mode`` turns on (:data:`MODES`)."""
        return MODES[self.mode]

    def _check_arguments(self) -> None:
        """Check every goalGAIL setting (not the learner's): finite numbers in range, counts as ints, known names.

        Run by the constructor and again by ``_setup_model``, so that values restored by ``load`` (or passed to it
        as keyword arguments) are checked too. A bad value raises ValueError naming the argument and the value:
        NaN weights made the actor and critic NaN without an error, a decay > 1 overflowed in the middle of a run.
        """
        _check_choice("mode", self.mode, tuple(MODES))
        _check_choice("disc_input", self.disc_input, DISC_INPUTS)
        _check_choice("gail_reward_kind", self.gail_reward_kind, GAIL_REWARDS)
        _check_choice("gail_reward_combine", self.gail_reward_combine, REWARD_COMBINES)
        if not callable(self.gail_weight_schedule):
            _check_choice("gail_weight_schedule", self.gail_weight_schedule, WEIGHT_SCHEDULES)
        _check_int("demo_batch_size", self.demo_batch_size, 0)
        _check_int("n_disc_updates", self.n_disc_updates, 0)
        _check_int("disc_train_freq", self.disc_train_freq, 1)
        _check_int("disc_batch_size", self.disc_batch_size, 1, allow_none=True)
        _check_int("gail_weight_anneal_epochs", self.gail_weight_anneal_epochs, 1)
        _check_int("anneal_every", self.anneal_every, 1)
        unknown = sorted(set(self.discriminator_kwargs) - set(DISCRIMINATOR_KWARGS))
        if unknown:
            raise ValueError(f"unknown discriminator_kwargs {unknown}: expected some of {DISCRIMINATOR_KWARGS}")
        net_arch = self.discriminator_kwargs.get("net_arch", ())
        if not isinstance(net_arch, (list, tuple)):
            raise ValueError(f"discriminator_kwargs['net_arch'] must be a list of layer sizes, got {net_arch!r}")
        for i, units in enumerate(net_arch):
            _check_int(f"discriminator_kwargs['net_arch'][{i}]", units, 1)
        _check_number("demo_relabel_prob", self.demo_relabel_prob, 0.0, 1.0)
        _check_number("disc_learning_rate", self.disc_learning_rate, 0.0, low_open=True)
        _check_number("disc_grad_penalty", self.disc_grad_penalty, 0.0)
        _check_number("gail_reward_scale", self.gail_reward_scale, 0.0)
        if self.gail_reward_clip is not None:
            _check_number("gail_reward_clip", self.gail_reward_clip, 0.0, low_open=True)
        # With "mix" delta weighs the env reward by 1 - delta: a convex combination only for delta in [0, 1].
        _check_number("gail_weight", self.gail_weight, 0.0, 1.0 if self.gail_reward_combine == "mix" else None)
        _check_number("gail_weight_decay", self.gail_weight_decay, 0.0, 1.0, low_open=True)
        _check_number("bc_weight", self.bc_weight, 0.0)
        if self.target_q_clip is not None:
            self.target_q_clip = tuple(self.target_q_clip)  # (``load`` gives back the list SB3's JSON stored)
            if len(self.target_q_clip) != 2:
                raise ValueError(f"target_q_clip must be (low, high), got {self.target_q_clip!r}")
            low, high = self.target_q_clip
            for name, bound in (("target_q_clip[0]", low), ("target_q_clip[1]", high)):
                if bound is not None:
                    _check_number(name, bound, -math.inf)
            if low is not None and high is not None and not low < high:
                raise ValueError(f"target_q_clip must have low < high, got {self.target_q_clip!r}")

    def _check_setup(self) -> None:
        """Checks that need the env's spaces and the demonstrations (run in ``_setup_model``)."""
        self._check_arguments()
        check_goal_observation_space(self.observation_space, "GoalGAIL")
        parts = self.parts
        if not parts.demos:
            if self.demonstrations is not None:
                warnings.warn(f"mode={self.mode!r} uses no demonstrations: the given demonstrations are ignored",
                              stacklevel=3)
                self.demonstrations = None
            return
        if self.demonstrations is None:
            raise ValueError(f"mode={self.mode!r} needs demonstrations (a Demonstrations or an .npz path)")
        try:
            self.demonstrations.validate(self.observation_space, self.action_space)  # type: ignore[arg-type]
        except DemonstrationError as exc:
            raise DemonstrationError(f"the demonstrations do not match the env: {exc}") from exc
        if parts.bc:
            if not self.demonstrations.has_actions:
                raise ValueError(f"mode={self.mode!r} clones demonstrated actions: the demonstrations are state-only")
            if self.demo_batch_size < 1:
                raise ValueError(f"mode={self.mode!r} needs demo_batch_size >= 1")
        if parts.discriminator and self.disc_input == "s_a_g" and not self.demonstrations.has_actions:
            raise ValueError("disc_input='s_a_g' needs demonstrations with actions; use disc_input='s_s_g'")
        n_expert = self._disc_batch_size()
        n_transitions = self.demonstrations.n_transitions
        # DemoHerReplayBuffer warns about demo_batch_size; this is the discriminator's own expert batch.
        if parts.discriminator and n_expert > n_transitions and not (
            self.demonstrations.has_actions and n_expert == self.demo_batch_size
        ):
            warnings.warn(
                f"the discriminator's expert batch ({n_expert} transitions: disc_batch_size={self.disc_batch_size}, "
                f"demo_batch_size={self.demo_batch_size}) is larger than the {n_transitions} demonstration "
                "transitions: they are sampled with replacement, so every batch repeats some",
                stacklevel=3,
            )
        if self.replay_buffer_class is not None and not issubclass(self.replay_buffer_class, DemoHerReplayBuffer):
            raise ValueError(
                f"mode={self.mode!r} needs a DemoHerReplayBuffer (sub)class, got {self.replay_buffer_class.__name__}"
            )

    def _setup_model(self) -> None:
        # A zip saved before ``discriminator_kwargs`` restores the four flat settings it replaced: move them there.
        for old, key in _FLAT_DISCRIMINATOR_SETTINGS.items():
            if old in self.__dict__:
                self.discriminator_kwargs = {**self.discriminator_kwargs, key: self.__dict__.pop(old)}
        self._check_setup()
        if self.replay_buffer_class is None:
            self.replay_buffer_class = DemoHerReplayBuffer
        if self.replay_buffer is None and issubclass(self.replay_buffer_class, DemoHerReplayBuffer):
            # Built here rather than by OffPolicyAlgorithm so that the demonstrations reach the buffer without
            # being added to self.replay_buffer_kwargs (which is pickled on save). Same arguments as SB3's.
            kwargs = dict(self.replay_buffer_kwargs)
            if not self.parts.agent_her:
                if kwargs.get("n_sampled_goal", 0) != 0:
                    raise ValueError(f"mode={self.mode!r} has no agent relabelling: do not set n_sampled_goal")
                kwargs["n_sampled_goal"] = 0
            self.replay_buffer = self.replay_buffer_class(
                self.buffer_size,
                self.observation_space,
                self.action_space,
                env=self.env,
                device=self.device,
                n_envs=self.n_envs,
                optimize_memory_usage=self.optimize_memory_usage,
                demonstrations=self.demonstrations,
                demo_batch_size=self.demo_batch_size,
                demo_relabel_prob=self.demo_relabel_prob,
                **kwargs,
            )
        # Seeds, lr schedule, policy (built after the buffer, which draws no random numbers, so the policy's
        # initial weights are those SB3's learner would draw for the same seed).
        super()._setup_model()
        if self.parts.discriminator:
            self.discriminator = GoalDiscriminator.from_spaces(
                self.observation_space, self.action_space, disc_input=self.disc_input, **self.discriminator_kwargs
            ).to(self.device)
            # SB3 convention (actor.optimizer, critic.optimizer): the optimiser lives on the module (saved with it,
            # see ``save``). Fused (else foreach): one update of the six small tensors instead of six (same
            # arithmetic).
            fused = _fused_adam_available(self.device)
            self.discriminator.optimizer = th.optim.Adam(  # type: ignore[assignment]
                self.discriminator.parameters(), lr=self.disc_learning_rate,
                **(dict(fused=True) if fused else dict(foreach=True)),
            )
        else:
            self.discriminator = None
        self._pending_demo = None
        self._sample_stats = {key: [] for key in _SAMPLE_STATS}
        # The BC term joins the gradient of the learner's actor loss just before its optimiser step.
        self._bc_hook = self.actor.optimizer.register_step_pre_hook(self._add_bc_gradient) if self.parts.bc else None
        # The target clipping acts where every learner computes Q'(s', a'): the target critic's forward.
        self._target_q_hook = (self.critic_target.register_forward_hook(self._clip_target_q)
                               if self.target_q_clip is not None else None)
        self._connect_buffer()

    def _connect_buffer(self) -> None:
        """Hand the buffer the sample hook and the batch layout the learner's ``train`` needs (also after
        ``load_replay_buffer``: the hook is not pickled with the buffer)."""
        if isinstance(self.replay_buffer, DemoHerReplayBuffer):
            self.replay_buffer.batch_size_includes_demos = True
            needs_hook = self.discriminator is not None or self.parts.bc
            self.replay_buffer.sample_hook = self._on_sample if needs_hook else None

    @property
    def n_demo_rows(self) -> int:
        """Demonstration rows in every batch the learner's ``train`` samples (the last rows)."""
        return self.replay_buffer.n_demo_samples if isinstance(self.replay_buffer, DemoHerReplayBuffer) else 0

    def _disc_batch_size(self) -> int:
        """Agent (and expert) transitions per discriminator update."""
        return self.disc_batch_size or self.demo_batch_size or 96

    # ------------------------------------------------------------------ reward

    def current_gail_weight(self) -> float:
        """delta for the current annealing epoch ``k = num_timesteps // anneal_every``.

        :raises ValueError: if a callable ``gail_weight_schedule`` returns a weight that is not finite and >= 0
        """
        epoch = self.num_timesteps // self.anneal_every
        schedule = self.gail_weight_schedule
        if callable(schedule):
            delta = float(schedule(epoch))
            if not (math.isfinite(delta) and delta >= 0.0):
                raise ValueError(f"gail_weight_schedule returned {delta} for epoch {epoch}: must be finite and >= 0")
            return delta
        if schedule == "constant":
            return float(self.gail_weight)
        if schedule == "exponential":
            return float(self.gail_weight * self.gail_weight_decay**epoch)
        return float(self.gail_weight * max(0.0, 1.0 - epoch / max(self.gail_weight_anneal_epochs, 1)))

    def discriminator_reward(self, data: DictReplayBufferSamples) -> th.Tensor:
        """Scaled (and clipped) f(D(s, a|s', g)) for every row of a batch, without gradient."""
        assert self.discriminator is not None
        with th.no_grad():
            logits = self.discriminator.logits(data.observations, data.next_observations, data.actions)
            reward = self.gail_reward_scale * gail_reward(logits, self.gail_reward_kind)
            if self.gail_reward_clip is not None:
                reward = reward.clamp(-self.gail_reward_clip, self.gail_reward_clip)
        return reward

    def _combine_rewards(self, env_reward: th.Tensor, disc_reward: th.Tensor, delta: float) -> th.Tensor:
        if self.gail_reward_combine == "mix":
            return (1.0 - delta) * env_reward + delta * disc_reward
        return env_reward + delta * disc_reward

    # ------------------------------------------------------------------ the three goalGAIL parts

    def _on_sample(self, batch: DictReplayBufferSamples) -> DictReplayBufferSamples:
        """The buffer's ``sample_hook``: every batch the learner's ``train`` samples (agent rows, then demo rows).

        With a discriminator, every row's reward becomes the combination of its env reward (recomputed by the
        buffer for relabelled goals) and ``f(D)`` of the *current* discriminator (Algorithm 1), before the learner
        computes its critic target. With BC, the demonstration rows are kept for :meth:`_add_bc_gradient`.

        :param batch: The batch the buffer sampled (already normalised, as the learner sees it)
        :return: The batch with the rewards the learner is to use
        """
        if self.discriminator is not None:
            disc_reward = self.discriminator_reward(batch)
            self._sample_stats["gail_reward_mean"].append(disc_reward.mean().item())
            rewards = self._combine_rewards(batch.rewards, disc_reward, self.current_gail_weight())
            batch = batch._replace(rewards=rewards)
        n_demo = self.n_demo_rows
        if self.parts.bc and n_demo > 0:
            demo_obs = {key: obs[-n_demo:] for key, obs in batch.observations.items()}
            self._pending_demo = (demo_obs, batch.actions[-n_demo:])
        return batch

    def _train_discriminator(self, n_updates: int) -> dict[str, float]:
        """``n_updates`` Adam steps on fresh balanced agent / expert batches; returns averaged statistics."""
        assert self.discriminator is not None and isinstance(self.replay_buffer, DemoHerReplayBuffer)
        n = self._disc_batch_size()
        sums: dict[str, float] = {}
        for _ in range(n_updates):
            agent, expert = self.replay_buffer.sample_discriminator(n, n, env=self._vec_normalize_env)
            gen_x = self.discriminator.make_input(agent.observations, agent.next_observations, agent.actions)
            exp_x = self.discriminator.make_input(expert.observations, expert.next_observations, expert.actions)
            self.discriminator.update_normalizer(th.cat([exp_x, gen_x]))
            loss, stats = discriminator_loss(self.discriminator, exp_x, gen_x, self.disc_grad_penalty)
            self.discriminator.optimizer.zero_grad()
            loss.backward()
            self.discriminator.optimizer.step()
            for key, value in stats.items():
                sums[key] = sums.get(key, 0.0) + value
        return {key: value / max(n_updates, 1) for key, value in sums.items()}

    def _bc_actions(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        """pi(s), the action behaviour cloning pulls towards the demonstrated one (deterministic actors)."""
        return self.actor(observations)

    def _bc_q_values(self, observations: dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
        """Q(s, a) of the Q-filter, shape ``(n, 1)``: the value the learner's actor loss maximises (TD3: Q1)."""
        return self.critic.q1_forward(observations, actions)

    def bc_loss(self, observations: dict[str, th.Tensor], demo_actions: th.Tensor) -> tuple[th.Tensor, float]:
        """Nair et al. 2018: (1 / N_D) * sum over demo rows with Q(s, a_demo) > Q(s, pi(s)) of ||pi(s) - a_demo||^2.

        :param observations: The demonstration rows' observations (as the learner sees them)
        :param demo_actions: Their demonstrated (scaled) actions
        :return: The loss (with gradient w.r.t. the actor) and the share of rows the Q-filter kept
        """
        pi = self._bc_actions(observations)
        sq_err = ((pi - demo_actions) ** 2).sum(dim=-1, keepdim=True)
        if self.bc_q_filter:
            with th.no_grad():
                mask = (self._bc_q_values(observations, demo_actions) > self._bc_q_values(observations, pi)).float()
        else:
            mask = th.ones_like(sq_err)
        return (mask * sq_err).sum() / len(demo_actions), mask.mean().item()

    def _add_bc_gradient(self, optimizer: th.optim.Optimizer, args: Any, kwargs: Any) -> None:
        """Step pre-hook of ``actor.optimizer``: add the gradient of ``bc_weight * L_BC`` on the demo rows of the
        batch the learner is training on, so the step is that of the summed loss (see the module docstring)."""
        if self._pending_demo is None:
            return
        observations, demo_actions = self._pending_demo
        self._pending_demo = None  # one BC term per sampled batch
        with th.enable_grad():
            loss, accepted = self.bc_loss(observations, demo_actions)
            (self.bc_weight * loss).backward()
        self._sample_stats["bc_loss"].append(loss.item())
        self._sample_stats["bc_q_filter_accept"].append(accepted)

    def _clip_target_q(self, module: nn.Module, inputs: Any, output: th.Tensor | tuple[th.Tensor, ...]) -> Any:
        """Forward hook of ``critic_target``: its values clamped to ``target_q_clip`` (a tensor for TQC's
        quantiles, a tuple of one tensor per critic for DDPG / TD3 / SAC)."""
        assert self.target_q_clip is not None
        low, high = self.target_q_clip
        values = output if isinstance(output, tuple) else (output,)
        clipped = tuple(q.clamp(min=low, max=high) for q in values)
        n_changed = sum(int((c != q).sum()) for c, q in zip(clipped, values))
        self._sample_stats["target_q_clipped"].append(n_changed / max(sum(q.numel() for q in values), 1))
        return clipped if isinstance(output, tuple) else clipped[0]

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """The discriminator updates due in this call, then the learner's own ``train`` on batches of
        ``batch_size`` agent rows plus the demo rows (rewards and BC term added by the hooks), then logging.

        :param gradient_steps: Gradient steps of the learner
        :param batch_size: Agent transitions per gradient step (the learner gets ``batch_size + demo_batch_size``
            rows)
        """
        disc_stats: list[dict[str, float]] = []
        if self.discriminator is not None and self.n_disc_updates > 0:
            # Triggers at the gradient steps n with n % disc_train_freq == 0, n counted over the whole run.
            freq = self.disc_train_freq
            n_triggers = (self._n_updates + gradient_steps) // freq - self._n_updates // freq
            disc_stats = [self._train_discriminator(self.n_disc_updates) for _ in range(n_triggers)]
        self._sample_stats = {key: [] for key in _SAMPLE_STATS}
        super().train(gradient_steps, batch_size + self.n_demo_rows)
        self._pending_demo = None

        if self.discriminator is not None:
            self.logger.record("train/gail_weight", self.current_gail_weight())
            for key in disc_stats[0] if disc_stats else ():
                self.logger.record(f"train/{key}", np.mean([s[key] for s in disc_stats]))
        for key, values in self._sample_stats.items():
            if values:
                self.logger.record(f"train/{key}", np.mean(values))
        self.last_train_stats = {key[len("train/"):]: float(value) for key, value in self.logger.name_to_value.items()
                                 if key.startswith("train/") and np.isscalar(value)}

    def learn(
        self: SelfGoalGAIL,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfGoalGAIL:
        """The learner's ``learn``; ``tb_log_name`` defaults to the class name (e.g. ``GoalGAILSAC``)."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ------------------------------------------------------------------ env

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``, after checking that ``env`` is a goal env (see :func:`_check_goal_env`).

        :param env: The new environment (a goal env with Dict observations and ``compute_reward``)
        :param force_reset: Reset the env before the next ``learn`` (SB3's meaning)
        """
        wrapped = self._wrap_env(env, self.verbose)
        _check_goal_env(wrapped)
        super().set_env(wrapped, force_reset=force_reset)

    # ------------------------------------------------------------------ save / load
    #
    # SB3's ``save`` / ``load`` store everything but the discriminator (attributes in ``data``; hooks and per-call
    # statistics left out by ``_excluded_save_params``). The discriminator is one zip member of its own, so that
    # ``DDPG.load`` still reads a GoalGAIL zip (see :mod:`sb3_goalgan.goalgail.saving`).

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "discriminator", "_bc_hook", "_target_q_hook", "_pending_demo",
                "_sample_stats", "last_train_stats"]

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save``, plus the discriminator and its optimiser in the member ``goalgail_discriminator.pt``.

        :param path: Where to save (a ``.zip`` suffix is added as by SB3), or a writable file object
        :param exclude: Attributes to leave out, on top of the default ones (SB3's meaning)
        :param include: Attributes to save although excluded by default (SB3's meaning)
        """
        if self.discriminator is None:
            return super().save(path, exclude=exclude, include=include)
        archive = io.BytesIO()
        super().save(archive, exclude=exclude, include=include)
        write_zip(path, archive, {name: recursive_getattr(self, name).state_dict() for name in DISCRIMINATOR_STATE})

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfGoalGAIL],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfGoalGAIL:
        """SB3's ``load`` of a zip saved by this class, discriminator and demonstrations included.

        :param path: The zip saved by :meth:`save` (or a readable file object)
        :param env: The env to continue on (a goal env; HER needs it for ``learn``)
        :param device: Device of the loaded model
        :param custom_objects: Saved attributes to replace instead of deserialising them (SB3's meaning)
        :param print_system_info: Print the saved and current system info
        :param force_reset: Reset the env before the next ``learn`` (SB3's meaning)
        :param kwargs: Attributes to change on the loaded model (SB3's meaning)
        :raises ValueError: if the file was saved by another algorithm (e.g. DDPG or SAC) or another goalGAIL
            learner (e.g. ``GoalGAILSAC`` for ``GoalGAIL.load``), or lacks the state of the discriminator its settings
            need
        """
        members, data, disc_state = read_zip(path, get_device(device))
        name = describe_path(path)
        if data is not None:
            check_saved_by(cls, data, name)
        model = super().load(path, env=env, device=device, custom_objects=custom_objects,
                             print_system_info=print_system_info, force_reset=force_reset, **kwargs)
        if disc_state and model.discriminator is None:
            warnings.warn(f"{name}: the saved discriminator is ignored (mode={model.mode!r} has none)", stacklevel=2)
        elif disc_state:
            model._set_discriminator_state(disc_state, source=name)
        elif data is not None and "discriminator.pth" not in members and data["mode"] in _DISCRIMINATOR_MODES:
            # (earlier layout: discriminator.pth, loaded by set_parameters; a model saved in mode "her" and loaded
            # with a discriminator mode starts with a fresh discriminator)
            raise ValueError(
                f"{name} is a {cls.__name__} model in mode {data['mode']!r} but holds no discriminator state "
                f"(neither {DISCRIMINATOR_MEMBER} nor discriminator.pth): the file is incomplete"
            )
        return model

    def set_parameters(
        self,
        load_path_or_dict: str | pathlib.Path | io.BufferedIOBase | dict[str, Any],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """SB3's ``set_parameters`` that also takes the discriminator's state: the entries ``"discriminator"`` and
        ``"discriminator.optimizer"`` of a dict or of a zip (its member, or its ``.pth`` in the earlier layout) go to
        the discriminator, the rest to SB3's (``exact_match`` then checks the learner's parts).

        :param load_path_or_dict: A zip saved by :meth:`save`, or a dict of state dicts
        :param exact_match: Require every part of the learner (and every discriminator parameter given) to be present
        :param device: Device to load the tensors on
        """
        if isinstance(load_path_or_dict, dict):
            params = dict(load_path_or_dict)
        else:
            params = load_from_zip_file(load_path_or_dict, device=device, load_data=False)[1]
            params.update(read_zip(load_path_or_dict, get_device(device))[2])
        disc_state = {key: params.pop(key) for key in DISCRIMINATOR_STATE if key in params}
        super().set_parameters(params, exact_match=exact_match, device=device)
        if disc_state:
            self._set_discriminator_state(disc_state, strict=exact_match)

    def _set_discriminator_state(self, state: dict[str, Any], strict: bool = True, source: str = "") -> None:
        """Load the discriminator's (and, if given, its optimiser's) state dict.

        :param state: ``{"discriminator": ..., "discriminator.optimizer": ...}``
        :param strict: ``load_state_dict``'s ``strict`` for the discriminator module
        :param source: Where the state comes from, for the error message
        """
        if self.discriminator is None:
            raise ValueError(
                f"{source or 'the parameters'} hold a discriminator, but this {type(self).__name__} "
                f"(mode={self.mode!r}) has none"
            )
        self.discriminator.load_state_dict(state["discriminator"], strict=strict)
        if "discriminator.optimizer" in state:
            self.discriminator.optimizer.load_state_dict(state["discriminator.optimizer"])

    def load_replay_buffer(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        truncate_last_traj: bool = True,
    ) -> None:
        """SB3's ``load_replay_buffer``, refusing a buffer the mode cannot train from.

        Every mode with demonstrations needs a :class:`DemoHerReplayBuffer` (it holds and relabels the demonstrations):
        a plain ``HerReplayBuffer`` (saved by SB3's DDPG / SAC + HER) would make ``learn`` fail later. The buffer in
        use is kept in that case.

        :param path: The pickled replay buffer
        :param truncate_last_traj: Close the last (unfinished) episode (SB3's meaning)
        :raises ValueError: if the file's buffer is not a DemoHerReplayBuffer and the mode needs one
        """
        previous = self.replay_buffer
        super().load_replay_buffer(path, truncate_last_traj=truncate_last_traj)
        if self.parts.demos and not isinstance(self.replay_buffer, DemoHerReplayBuffer):
            found = type(self.replay_buffer).__name__
            self.replay_buffer = previous
            raise ValueError(
                f"{describe_path(path)} holds a {found}, but {type(self).__name__} mode={self.mode!r} needs a "
                "DemoHerReplayBuffer (it holds and relabels the demonstrations): load the buffer saved by a goalGAIL "
                "model, or use mode='her'"
            )
        self._connect_buffer()


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}: expected one of {choices}")


def _check_int(name: str, value: Any, low: int, allow_none: bool = False) -> None:
    """Raise ValueError unless ``value`` is an int >= ``low`` (or None where allowed)."""
    if value is None and allow_none:
        return
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value < low:
        raise ValueError(f"{name} must be an int >= {low}{' or None' if allow_none else ''}, got {value!r}")


def _check_number(
    name: str, value: Any, low: float, high: float | None = None, low_open: bool = False, high_open: bool = False
) -> None:
    """Raise ValueError unless ``value`` is a finite real number in the range (``low`` / ``high`` open or closed)."""
    if high is None:
        allowed = f"{'>' if low_open else '>='} {low:g}"
    else:
        allowed = f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    is_real = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    ok = is_real and math.isfinite(value) and (value > low if low_open else value >= low)
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        raise ValueError(f"{name} must be finite and {allowed}, got {value if is_real else repr(value)}")


def _check_goal_env(env: VecEnv) -> None:
    """Raise ValueError unless ``env`` is a goal env: Dict observations and a ``compute_reward`` method.

    HER and the demonstrations' relabelling recompute rewards with ``compute_reward``; without it the first
    gradient step (after ``learning_starts``) failed instead of the construction.
    """
    check_goal_observation_space(env.observation_space, "GoalGAIL")
    if not env.has_attr("compute_reward"):
        try:
            spec = env.get_attr("spec", indices=[0])[0]
        except Exception:  # only for the message
            spec = None
        which = f"the env {spec.id!r}" if getattr(spec, "id", None) else "the env"
        raise ValueError(
            f"GoalGAIL needs a goal env with compute_reward(achieved_goal, desired_goal, info) (HER and the "
            f"demonstrations' relabelling recompute rewards with it): {which} has no compute_reward"
        )
