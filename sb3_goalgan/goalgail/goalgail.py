"""goalGAIL on SB3's DDPG, TD3, SAC and sb3-contrib's TQC: one :class:`~sb3_goalgan.goalgail.mixin.GoalGAILMixin`.

Ding, Florensa, Phielipp, Abbeel, "Goal-conditioned Imitation Learning", NeurIPS 2019
(https://arxiv.org/abs/1906.05838), Algorithm 1. One class per learner, several modes (``mode=``):

==============  =====================  ==================  ====================  ========================
mode            agent HER relabelling  demos in the batch  discriminator reward  behaviour cloning loss
==============  =====================  ==================  ====================  ========================
``goalgail``    yes                    yes (relabelled)    yes                   no
``gail``        no (p = 0)             yes (relabelled)    yes                   no
``her``         yes                    no                  no                    no (= SB3 learner + HER)
``her_bc``      yes                    yes (relabelled)    no                    yes, with Q-filter [1]
==============  =====================  ==================  ====================  ========================

[1] Nair, McGrew, Andrychowicz, Zaremba, Abbeel, "Overcoming Exploration in Reinforcement Learning with
Demonstrations", ICRA 2018.

The table is :data:`~sb3_goalgan.goalgail.mixin.MODES` (a :class:`~sb3_goalgan.goalgail.mixin.ModeParts` per
mode): the mixin, and code that picks a method's inputs, ask it what a mode turns on instead of testing its name.

:class:`GoalGAIL` is the paper's learner (DDPG); :class:`GoalGAILTD3`, :class:`GoalGAILSAC` and
:class:`GoalGAILTQC` (what SB3 users pick for Fetch: rl-zoo3's FetchPickAndPlace config is TQC + HER) run the same
parts. None of them has a ``train`` loop of its own: the learner's SB3 ``train`` runs unchanged, goalGAIL enters
through the replay buffer's sample hook, a discriminator step before it, and a gradient hook on the actor's
optimiser (see :mod:`sb3_goalgan.goalgail.mixin`). The constructors take the learner's own arguments first, in
its order, then the goalGAIL ones (keyword only).
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from sb3_contrib import TQC
from sb3_contrib.tqc.policies import MultiInputPolicy as TQCMultiInputPolicy
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.sac.policies import MultiInputPolicy as SACMultiInputPolicy
from stable_baselines3.td3.policies import MultiInputPolicy as TD3MultiInputPolicy

from sb3_goalgan.goalgail.mixin import MODES, GoalGAILMixin
from sb3_goalgan.goalgail.saving import DISCRIMINATOR_MEMBER

__all__ = [
    "ALGOS",
    "DISCRIMINATOR_MEMBER",
    "LEARNERS",
    "MODES",
    "GoalGAIL",
    "GoalGAILMixin",
    "GoalGAILSAC",
    "GoalGAILTD3",
    "GoalGAILTQC",
]


class GoalGAIL(GoalGAILMixin, DDPG):
    """goalGAIL (Ding et al. 2019) on SB3's DDPG, the learner of the paper: ``GoalGAIL(policy, env, <DDPG's
    arguments>, demonstrations=..., mode=..., <goalGAIL's arguments>)``, see :class:`GoalGAILMixin` for the
    goalGAIL arguments and :class:`~stable_baselines3.DDPG` for the others. ``mode="her"`` with
    ``policy_kwargs=dict(optimizer_kwargs={})`` is SB3's DDPG + ``HerReplayBuffer``, bit for bit.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": TD3MultiInputPolicy}


class GoalGAILTD3(GoalGAILMixin, TD3):
    """goalGAIL (Ding et al. 2019) on SB3's TD3 (see :class:`GoalGAILMixin`, :class:`~stable_baselines3.TD3`).

    The BC term (``her_bc``) joins TD3's delayed actor updates; its Q-filter uses Q1, as TD3's actor loss.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": TD3MultiInputPolicy}


class GoalGAILSAC(GoalGAILMixin, SAC):
    """goalGAIL (Ding et al. 2019) on SB3's SAC (see :class:`GoalGAILMixin`, :class:`~stable_baselines3.SAC`).

    BC (``her_bc``, Nair et al. 2018) clones with the deterministic action tanh(mean); the Q-filter compares the
    minimum over the critics, the value SAC's actor loss uses.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": SACMultiInputPolicy}

    def _bc_actions(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return self.actor(observations, deterministic=True)

    def _bc_q_values(self, observations: dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
        return th.cat(self.critic(observations, actions), dim=1).min(dim=1, keepdim=True).values


class GoalGAILTQC(GoalGAILMixin, TQC):
    """goalGAIL (Ding et al. 2019) on sb3-contrib's TQC (see :class:`GoalGAILMixin`, :class:`~sb3_contrib.TQC`).

    BC (``her_bc``, Nair et al. 2018) clones with the deterministic action tanh(mean); the Q-filter compares the
    mean over the critics' quantiles, the value TQC's actor loss uses.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": TQCMultiInputPolicy}

    def _bc_actions(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return self.actor(observations, deterministic=True)

    def _bc_q_values(self, observations: dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
        return self.critic(observations, actions).mean(dim=2).mean(dim=1, keepdim=True)


#: The goalGAIL learners by the name of their SB3 learner.
LEARNERS: dict[str, type[Any]] = {"ddpg": GoalGAIL, "td3": GoalGAILTD3, "sac": GoalGAILSAC, "tqc": GoalGAILTQC}
#: The same by their rl-zoo3 ``--algo`` name: ``goalgail`` (DDPG, the paper's) and ``goalgail_<learner>``.
ALGOS: dict[str, type[Any]] = {("goalgail" if k == "ddpg" else f"goalgail_{k}"): v for k, v in LEARNERS.items()}
