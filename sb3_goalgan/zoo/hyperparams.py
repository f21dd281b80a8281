"""Optuna samplers for rl-zoo3's ``--optimize`` (registered in ``rl_zoo3.hyperparams_opt`` by the launcher)."""

from __future__ import annotations

from typing import Any


def sample_goalgail_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict,
                           learner: str = "td3") -> dict[str, Any]:
    """rl-zoo3's search space of the underlying learner (TD3's for DDPG, or SAC's / TQC's) plus goalGAIL's own
    knobs; ``replay_buffer_kwargs`` (the demonstrations) are left as the YAML sets them.

    :param learner: ``"td3"`` (also for the DDPG ``goalgail``), ``"sac"`` or ``"tqc"``
    """
    from rl_zoo3 import hyperparams_opt

    sampler = getattr(hyperparams_opt, f"sample_{learner}_params")
    hyperparams = sampler(trial, n_actions, n_envs, {**additional_args, "using_her_replay_buffer": False})
    hyperparams["gail_weight_decay"] = trial.suggest_float("gail_weight_decay", 0.8, 0.99)
    hyperparams["gail_reward_scale"] = trial.suggest_float("gail_reward_scale", 0.01, 1.0, log=True)
    hyperparams["demo_batch_size"] = trial.suggest_categorical("demo_batch_size", [32, 64, 96, 128])
    return hyperparams


def convert_goalgail_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Trial params (as stored by Optuna) -> GoalGAIL kwargs, for ``--trial-id`` / ``load_trial``.

    The trial's ``noise_type`` / ``noise_std`` are kept: rl-zoo3 turns them into the action noise, as for the
    YAML's own keys (a trial without noise has ``noise_type: None``, which the launcher turns into no noise).

    :param sampled_params: the trial's ``params``
    """
    from rl_zoo3.hyperparams_opt import convert_offpolicy_params

    params = dict(sampled_params)
    noise = {key: params.pop(key) for key in ("noise_type", "noise_std") if key in params}
    hyperparams = convert_offpolicy_params(params)
    if "noise_type" in noise:
        hyperparams["noise_type"] = noise["noise_type"]
        hyperparams["noise_std"] = float(noise.get("noise_std", 0.0))
    return hyperparams
