"""Goal-conditioned discriminators D(s, a, g) / D(s, s', g) for goalGAIL.

Ding, Florensa, Phielipp, Abbeel, "Goal-conditioned Imitation Learning", NeurIPS 2019, Sec. 4.1:
the GAIL discriminator is conditioned on the goal, trained to tell expert (label 1) from agent (label 0)
transitions, and its output is turned into a reward that is mixed with the sparse env reward.
The released configurations use the state-only input (s, s', g), which also works with demonstrations
that carry no actions.

The abstraction follows ``imitation``'s reward nets in spirit: a small ``nn.Module`` that turns the
(already normalised) batch into one input vector (:meth:`GoalRewardNet.make_input`) and maps it to a logit
(:meth:`GoalRewardNet.forward`). Keeping the input a single tensor makes the gradient penalty on
interpolated inputs straightforward.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn
from torch.nn import functional as F

DISC_INPUTS = ("s_a_g", "s_s_g")
GAIL_REWARDS = ("log_d", "neg_log_1m_d", "logit")
#: The settings of a :class:`GoalDiscriminator` that GoalGAIL's ``discriminator_kwargs`` may give (the
#: dimensions come from the env's spaces, ``disc_input`` is an argument of its own).
DISCRIMINATOR_KWARGS = ("net_arch", "activation_fn", "use_achieved_goal", "normalize_input", "clip_input")

# The original code's log(sigmoid(logit) + 1e-8): keeps the reward finite when D -> 0.
_LOG_EPS = 1e-8


class GoalRewardNet(nn.Module, ABC):
    """A goal-conditioned reward network: batch -> one input vector -> a logit per transition.

    :param state_dim: Dimension of the state s
    :param goal_dim: Dimension of the goal g
    :param action_dim: Dimension of the (scaled) action a
    :param disc_input: ``"s_a_g"`` for D(s, a, g) or ``"s_s_g"`` for the state-only D(s, s', g)
    :param use_achieved_goal: State s = concat(observation, achieved_goal) if True, else the observation only
    :param normalize_input: Standardise the inputs with running statistics (updated by
        :meth:`update_normalizer`) and clip them to ``[-clip_input, clip_input]``. The original code feeds D
        the inputs of HER's normaliser (clip 5); without it, the two-sided gradient penalty (gradient norm 1
        w.r.t. *raw* inputs) forbids D from separating transitions whose raw inputs differ by centimetres
    :param clip_input: Clip range of the standardised inputs
    """

    def __init__(
        self,
        state_dim: int,
        goal_dim: int,
        action_dim: int,
        disc_input: str = "s_s_g",
        use_achieved_goal: bool = True,
        normalize_input: bool = True,
        clip_input: float = 5.0,
    ) -> None:
        super().__init__()
        if disc_input not in DISC_INPUTS:
            raise ValueError(f"disc_input must be one of {DISC_INPUTS}, got {disc_input!r}")
        self.state_dim = state_dim
        self.goal_dim = goal_dim
        self.action_dim = action_dim
        self.disc_input = disc_input
        self.use_achieved_goal = use_achieved_goal
        self.normalize_input = normalize_input
        self.clip_input = clip_input
        # Running mean / variance of the raw inputs (buffers: saved in the state dict, moved with .to()).
        self.register_buffer("input_mean", th.zeros(self.input_dim))
        self.register_buffer("input_var", th.ones(self.input_dim))
        self.register_buffer("input_count", th.zeros(()))

    @property
    def needs_actions(self) -> bool:
        return self.disc_input == "s_a_g"

    @property
    def input_dim(self) -> int:
        second = self.action_dim if self.needs_actions else self.state_dim
        return self.state_dim + second + self.goal_dim

    def _state(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        if self.use_achieved_goal:
            return th.cat([obs["observation"], obs["achieved_goal"]], dim=-1)
        return obs["observation"]

    def make_input(
        self,
        observations: dict[str, th.Tensor],
        next_observations: dict[str, th.Tensor],
        actions: th.Tensor | None,
    ) -> th.Tensor:
        """The discriminator input [s, a, g] or [s, s', g] for a batch (float32).

        :param observations: Dict observations, ``desired_goal`` being the (possibly relabelled) goal g
        :param next_observations: Dict next observations (used for s')
        :param actions: Scaled actions (used for a); may be None for ``s_s_g``
        """
        state = self._state(observations)
        if self.needs_actions:
            if actions is None:
                raise ValueError("disc_input='s_a_g' needs actions, the batch has none (state-only demonstrations?)")
            second = actions
        else:
            second = self._state(next_observations)
        return th.cat([state, second.to(state.dtype), observations["desired_goal"]], dim=-1).float()

    @th.no_grad()
    def update_normalizer(self, inputs: th.Tensor) -> None:
        """Merge the batch statistics of raw ``inputs`` into the running mean / variance (Chan et al.)."""
        if not self.normalize_input:
            return
        n_b = float(inputs.shape[0])
        mean_b = inputs.mean(dim=0)
        var_b = inputs.var(dim=0, unbiased=False)
        n_a = float(self.input_count)
        total = n_a + n_b
        delta = mean_b - self.input_mean
        self.input_mean += delta * (n_b / total)
        self.input_var.copy_((self.input_var * n_a + var_b * n_b + delta**2 * (n_a * n_b / total)) / total)
        self.input_count.fill_(total)

    def preprocess(self, inputs: th.Tensor) -> th.Tensor:
        """Raw inputs -> the network's (standardised, clipped) inputs."""
        if not self.normalize_input or float(self.input_count) == 0:
            return inputs
        normed = (inputs - self.input_mean) / th.sqrt(self.input_var + 1e-8)
        return normed.clamp(-self.clip_input, self.clip_input)

    @abstractmethod
    def logits_from_preprocessed(self, inputs: th.Tensor) -> th.Tensor:
        """Logits, shape ``(batch, 1)``, of preprocessed inputs; sigmoid(logit) = D = P(expert)."""

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        """Logits of raw inputs (as built by :meth:`make_input`)."""
        return self.logits_from_preprocessed(self.preprocess(inputs))

    def logits(
        self,
        observations: dict[str, th.Tensor],
        next_observations: dict[str, th.Tensor],
        actions: th.Tensor | None,
    ) -> th.Tensor:
        return self(self.make_input(observations, next_observations, actions))


class GoalDiscriminator(GoalRewardNet):
    """MLP discriminator, 256-tanh-256-tanh-1 by default as in the original goalGAIL code.

    Weights use orthogonal initialisation (gain 1), biases zero, like the original.

    :param state_dim: Dimension of the state s
    :param goal_dim: Dimension of the goal g
    :param action_dim: Dimension of the action a
    :param disc_input: ``"s_a_g"`` or ``"s_s_g"``
    :param use_achieved_goal: Include the achieved goal in the state s
    :param normalize_input: Standardise the inputs with running statistics (see :class:`GoalRewardNet`)
    :param clip_input: Clip range of the standardised inputs
    :param net_arch: Hidden layer sizes
    :param activation_fn: Hidden activation
    """

    def __init__(
        self,
        state_dim: int,
        goal_dim: int,
        action_dim: int,
        disc_input: str = "s_s_g",
        use_achieved_goal: bool = True,
        normalize_input: bool = True,
        clip_input: float = 5.0,
        net_arch: Sequence[int] = (256, 256),
        activation_fn: type[nn.Module] = nn.Tanh,
    ) -> None:
        super().__init__(state_dim, goal_dim, action_dim, disc_input, use_achieved_goal, normalize_input, clip_input)
        layers: list[nn.Module] = []
        last = self.input_dim
        for width in net_arch:
            layers += [nn.Linear(last, width), activation_fn()]
            last = width
        layers.append(nn.Linear(last, 1))
        self.net = nn.Sequential(*layers)
        for module in self.net:
            if isinstance(module, nn.Linear):
                nn.init.orthogonal_(module.weight, gain=1.0)
                nn.init.zeros_(module.bias)

    @classmethod
    def from_spaces(
        cls, observation_space: spaces.Space, action_space: spaces.Space, disc_input: str = "s_s_g", **kwargs: Any
    ) -> GoalDiscriminator:
        """The discriminator for a goal env's Dict observation space and its action space.

        :param observation_space: Dict space with ``observation``, ``achieved_goal`` and ``desired_goal``
        :param action_space: The env's (Box) action space
        :param disc_input: ``"s_a_g"`` or ``"s_s_g"``
        :param kwargs: The other settings (:data:`DISCRIMINATOR_KWARGS`)
        """
        assert isinstance(observation_space, spaces.Dict)
        state_dim = int(np.prod(observation_space["observation"].shape))
        if kwargs.get("use_achieved_goal", True):
            state_dim += int(np.prod(observation_space["achieved_goal"].shape))
        goal_dim = int(np.prod(observation_space["desired_goal"].shape))
        action_dim = int(np.prod(action_space.shape))  # type: ignore[arg-type]
        return cls(state_dim, goal_dim, action_dim, disc_input=disc_input, **kwargs)

    def logits_from_preprocessed(self, inputs: th.Tensor) -> th.Tensor:
        return self.net(inputs)


def gradient_penalty(disc: GoalRewardNet, expert_inputs: th.Tensor, gen_inputs: th.Tensor) -> th.Tensor:
    """WGAN-GP penalty E[(||grad_x D(x)||_2 - 1)^2] on random interpolates of expert and agent inputs.

    The inputs are the *preprocessed* (standardised) ones, as in the original, where D sees normalised inputs.

    Gulrajani et al. 2017; goalGAIL uses it (lambda = 10) to keep the discriminator smooth so that the
    reward it induces does not saturate. One interpolation factor per row, drawn from torch's RNG
    (seeded by SB3's ``set_random_seed``).
    """
    if expert_inputs.shape != gen_inputs.shape:
        raise ValueError(
            f"the gradient penalty needs expert and agent batches of equal shape, got {tuple(expert_inputs.shape)} "
            f"and {tuple(gen_inputs.shape)}"
        )
    alpha = th.rand(expert_inputs.shape[0], 1, device=expert_inputs.device)
    inter = (alpha * expert_inputs + (1.0 - alpha) * gen_inputs).detach().requires_grad_(True)
    out = disc.logits_from_preprocessed(inter)
    (grad,) = th.autograd.grad(out.sum(), inter, create_graph=True)
    return ((grad.norm(2, dim=-1) - 1.0) ** 2).mean()


def discriminator_loss(
    disc: GoalRewardNet,
    expert_inputs: th.Tensor,
    gen_inputs: th.Tensor,
    grad_penalty_coef: float = 10.0,
) -> tuple[th.Tensor, dict[str, float]]:
    """BCE-with-logits loss (expert = 1, agent = 0) plus ``grad_penalty_coef`` times the gradient penalty.

    :param expert_inputs: Raw expert inputs (from :meth:`GoalRewardNet.make_input`)
    :param gen_inputs: Raw agent inputs, same shape

    :return: the total loss (to minimise) and statistics for logging: ``disc_loss`` (BCE part),
        ``disc_grad_penalty``, ``disc_acc_expert``, ``disc_acc_gen``, ``disc_entropy``
    """
    expert_inputs, gen_inputs = disc.preprocess(expert_inputs), disc.preprocess(gen_inputs)
    # One forward pass for both halves: half the kernel launches of two passes.
    logits = disc.logits_from_preprocessed(th.cat([expert_inputs, gen_inputs]))
    n_exp = expert_inputs.shape[0]
    labels = th.cat([th.ones(n_exp, 1, device=logits.device), th.zeros(len(logits) - n_exp, 1, device=logits.device)])
    bce = F.binary_cross_entropy_with_logits(logits, labels)
    loss = bce
    gp = th.zeros((), device=logits.device)
    if grad_penalty_coef > 0:
        gp = gradient_penalty(disc, expert_inputs, gen_inputs)
        loss = bce + grad_penalty_coef * gp
    with th.no_grad():
        detached = logits.detach()
        # Bernoulli entropy of D's prediction: -(p log p + (1-p) log(1-p)) computed stably from the logit.
        entropy = F.binary_cross_entropy_with_logits(detached, th.sigmoid(detached))
        stats = {
            "disc_loss": bce.item(),
            "disc_grad_penalty": gp.item(),
            "disc_acc_expert": (detached[:n_exp] > 0).float().mean().item(),
            "disc_acc_gen": (detached[n_exp:] < 0).float().mean().item(),
            "disc_entropy": entropy.item(),
        }
    return loss, stats


def gail_reward(logits: th.Tensor, kind: str = "log_d") -> th.Tensor:
    """Reward f(D) from discriminator logits (D = sigmoid(logit) = P(expert)).

    :param logits: Discriminator logits
    :param kind: ``"log_d"``: log(D + 1e-8) (the original code's default, <= 0, pessimistic: a survival
        penalty); ``"neg_log_1m_d"``: -log(1 - D + 1e-8) (GAIL's >= 0 reward); ``"logit"``: the logit itself,
        log D - log(1 - D) (AIRL-style)
    """
    if kind == "log_d":
        return th.log(th.sigmoid(logits) + _LOG_EPS)
    if kind == "neg_log_1m_d":
        return -th.log(1.0 - th.sigmoid(logits) + _LOG_EPS)
    if kind == "logit":
        return logits
    raise ValueError(f"gail reward must be one of {GAIL_REWARDS}, got {kind!r}")
