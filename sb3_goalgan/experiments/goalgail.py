"""A goalGAIL job (Ding et al., NeurIPS 2019): demonstrations, env, learner from a zoo entry, success rate curve.

The learner's settings are the ``zoo_configs/goalgail.yml`` entry of the env (``normalize`` gives the
``VecNormalize`` of observations, ``noise_type`` / ``noise_std`` the Gaussian action noise, ``train_freq`` /
``gradient_steps`` the ratio of gradient steps to env steps); a method (``goalgail``, ``her``, ``gail``,
``her_bc``, ...) is a set of GoalGAIL arguments on top (:data:`METHODS`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_goalgan.demos.dataset import Demonstrations
from sb3_goalgan.demos.experts import HALF_SUCCESS_PERTURBATION
from sb3_goalgan.demos.record import record_demonstrations
from sb3_goalgan.experiments import build
from sb3_goalgan.experiments.config import ZooEntry
from sb3_goalgan.goalgail import ALGOS, GoalGAILMixin

#: method -> GoalGAIL arguments. ``her`` is GoalGAIL(mode="her"), which samples exactly like SB3's DDPG + HER.
#: The ablations take one part away or hold it fixed: the discriminator reward's weight delta constant (as the
#: original's stored runs), delta = 0 (demo rows in the batch, no discriminator reward), no expert relabelling.
METHODS: dict[str, dict[str, Any]] = {
    "goalgail": dict(mode="goalgail", disc_input="s_s_g"),
    "goalgail_sag": dict(mode="goalgail", disc_input="s_a_g"),
    "her": dict(mode="her"),
    "gail": dict(mode="gail", disc_input="s_s_g"),
    "her_bc": dict(mode="her_bc"),
    "goalgail_const": dict(mode="goalgail", disc_input="s_s_g", gail_weight_schedule="constant"),
    "goalgail_nodisc": dict(mode="goalgail", disc_input="s_s_g", gail_weight=0.0),
    "goalgail_norelabel": dict(mode="goalgail", disc_input="s_s_g", demo_relabel_prob=0.0),
    "gail_const": dict(mode="gail", disc_input="s_s_g", gail_weight_schedule="constant"),
    # On sb3-contrib's TQC (zoo algo goalgail_tqc): goalGAIL, and TQC + HER (mode "her" samples as SB3's HER).
    "goalgail_tqc": dict(mode="goalgail", disc_input="s_s_g"),
    "tqc_her": dict(mode="her"),
}
#: The learner (zoo ``--algo``, :data:`sb3_goalgan.goalgail.ALGOS`) of every method not on DDPG's ``goalgail``.
METHOD_ALGOS: dict[str, str] = {"goalgail_tqc": "goalgail_tqc", "tqc_her": "goalgail_tqc"}
DEMO_KINDS = ("expert", "noisy")
#: GoalGAIL settings copied into each job's JSON.
GOALGAIL_LOGGED = ("demo_batch_size", "demo_relabel_prob", "n_disc_updates", "disc_train_freq", "gail_reward_kind",
                   "gail_reward_scale", "gail_reward_combine", "gail_weight", "gail_weight_schedule",
                   "gail_weight_decay", "anneal_every", "bc_weight", "bc_q_filter", "disc_grad_penalty")
#: Entry keys that are GoalGAIL's, the buffer's or the policy's, not the learner's (as a job's JSON records them).
_NOT_LEARNER = ("policy", "mode", "replay_buffer_class", "replay_buffer_kwargs", "demo_batch_size", "gail_weight",
             "gail_weight_decay", "anneal_every")


def make_demos(kind: str, n_episodes: int, seed: int, env_id: str,
               n_check: int = 100) -> tuple[Demonstrations, dict[str, Any]]:
    """``n_episodes`` demos of the scripted expert (``"expert"``) or of the half-success one (``"noisy"``).

    The recording seed is ``10_000 + seed`` (never a training or eval seed). Returns the demos and a record of
    how they were made, with the expert's success over the demos and over ``n_check`` further episodes.
    """
    if kind not in DEMO_KINDS:
        raise ValueError(f"unknown demo kind {kind!r}; choose one of {DEMO_KINDS}")
    family = env_id.split("-")[0]
    if kind == "noisy" and family not in HALF_SUCCESS_PERTURBATION:
        raise ValueError(f"no half-success perturbation of the {family} expert; there are "
                         f"{sorted(HALF_SUCCESS_PERTURBATION)}")
    noise = dict(HALF_SUCCESS_PERTURBATION[family]) if kind == "noisy" else {}
    record_seed = 10_000 + seed
    demos = record_demonstrations(env_id, n_episodes, seed=record_seed, **noise)
    check = record_demonstrations(env_id, n_check, seed=20_000 + seed, **noise) if n_check else None
    info = dict(
        kind=kind,
        n_episodes=n_episodes,
        record_seed=record_seed,
        perturbation=noise,
        expert_success_demos=float(np.mean(demos.success)) if demos.success is not None else None,
        expert_success_check=float(np.mean(check.success)) if check is not None and check.success is not None else None,
        n_check_episodes=n_check,
        demo_transitions=int(demos.n_transitions),
        demo_bytes=int(sum(a.nbytes for a in (demos.observation, demos.achieved_goal, demos.desired_goal))
                       + (demos.actions.nbytes if demos.actions is not None else 0)),
    )
    return demos, info


def make_env(entry: ZooEntry, n_envs: int, seed: int, normalize: bool = True, training: bool = True,
             algo: str = "goalgail") -> VecEnv:
    """``n_envs`` copies of the entry's env (its parts' ``env_kwargs``, :func:`~sb3_goalgan.experiments.build.
    job_parts`), in ``VecNormalize`` with the parts' ``normalize`` kwargs if they have them (and ``normalize``); an
    eval env (``training=False``) keeps its statistics fixed, copied from the training env at each evaluation."""
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    parts = build.job_parts(entry, algo, n_envs)
    venv = make_vec_env(entry.env_id, n_envs=n_envs, seed=seed, env_kwargs=parts.env_kwargs)
    norm = parts.normalize_kwargs
    if normalize and norm is not None:
        if not training:
            norm = {k: v for k, v in norm.items() if k != "gamma"}
        venv = VecNormalize(venv, training=training, **norm)
    return venv


def method_parts(entry: ZooEntry, method: str, n_envs: int = 1, algo: str = "goalgail") -> build.JobParts:
    """The builder's parts of ``method`` on ``entry``: the method's GoalGAIL arguments (:data:`METHODS`) over the
    entry's, as the zoo command's ``-params`` put them (:func:`~sb3_goalgan.experiments.config.zoo_command`)."""
    learner_class(method, algo)  # a known method, on its algo
    return build.job_parts(entry.override(learner=METHODS[method]), algo, n_envs)


def learner_kwargs(entry: ZooEntry, n_envs: int, seed: int, algo: str = "goalgail") -> dict[str, Any]:
    """The entry's learner kwargs as the builder gives them (``train_freq`` per step of ``n_envs`` copies: the
    gradient steps per env step stay the entry's), GoalGAIL's and the buffer's left out, ``seed``, CPU (the action
    noise needs the env: :func:`make_model`)."""
    kwargs = build.job_parts(entry, algo, n_envs).learner_kwargs
    return dict({k: v for k, v in kwargs.items() if k not in _NOT_LEARNER}, seed=seed, device="cpu")


def learner_class(method: str, algo: str = "goalgail") -> type[GoalGAILMixin]:
    """The goalGAIL learner class of ``method`` for a job of the zoo algo ``algo`` (ValueError if they disagree:
    the entry's settings belong to the algo's config)."""
    if method not in METHODS:
        raise ValueError(f"unknown goalGAIL method {method!r}; choose one of {sorted(METHODS)}")
    if algo not in ALGOS:
        raise ValueError(f"unknown goalGAIL algo {algo!r}; choose one of {sorted(ALGOS)}")
    wanted = METHOD_ALGOS.get(method, "goalgail")
    if algo != wanted:
        raise ValueError(f"method {method!r} runs on --algo {wanted}, not {algo}")
    return ALGOS[algo]


def make_model(entry: ZooEntry, method: str, venv: VecEnv, demos: Demonstrations | None, seed: int,
               n_envs: int = 1, algo_kwargs: dict[str, Any] | None = None, algo: str = "goalgail") -> GoalGAILMixin:
    """The goalGAIL learner of ``method`` (on the zoo algo ``algo``'s learner) on ``venv``, built from the parts the
    zoo command's launcher builds it from (:func:`method_parts`; ``algo_kwargs`` override them).

    The job's own demonstrations replace the entry's ``.npz`` path, for the modes that use demonstrations (decided by
    the method's mode: ``her`` and ``tqc_her`` get none).
    """
    cls = learner_class(method, algo)
    parts = method_parts(entry, method, n_envs, algo)
    kwargs = parts.constructor_kwargs()
    policy = kwargs.pop("policy", "MultiInputPolicy")
    buffer_kwargs = {k: v for k, v in dict(kwargs.pop("replay_buffer_kwargs", None) or {}).items()
                     if k != "demonstrations"}
    kwargs.pop("demonstrations", None)
    kwargs.update(action_noise=parts.action_noise(venv.action_space), seed=seed, device="cpu")
    kwargs.update(algo_kwargs or {})
    return cls(policy, venv, demonstrations=demos if parts.uses_demonstrations else None,
               replay_buffer_kwargs=buffer_kwargs, **kwargs)
