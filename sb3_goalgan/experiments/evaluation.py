"""The two evaluators of the benchmarks: coverage of a goal grid (Goal GAN) and success rate (goal reaching).

An evaluator is called with the model after each training chunk and returns one number, the row's metric. Its own
randomness is part of its state (:meth:`state_dict`), so a resumed job evaluates exactly as an uninterrupted one.
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, sync_envs_normalization

from sb3_goalgan.goals import make_adapter
from sb3_goalgan.goals.coverage import CoverageResult, evaluate_coverage


class Evaluator(Protocol):
    metric: str

    def __call__(self, model: BaseAlgorithm) -> float: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class CoverageEvaluator:
    """Coverage (Florensa et al. 2018, Sec. 5): success over the adapter's feasible goal grid, one episode per goal.

    Each evaluation resets its episodes from a fresh seed drawn from its own generator (seeded with ``seed``), so
    evaluations differ from one another but a rerun repeats them.

    :param env: the evaluation env (a plain env: the curriculum wrapper's inner env, not a training copy)
    :param seed: seed of the evaluation generator
    :param n_rollouts: episodes per goal
    :param adapter_kwargs: the goal adapter's kwargs (the same as the training wrappers')
    """

    metric = "coverage"

    def __init__(self, env: gym.Env, seed: int, n_rollouts: int = 1,
                 adapter_kwargs: dict[str, Any] | None = None) -> None:
        self.env = env
        self.n_rollouts = n_rollouts
        self.adapter = make_adapter(env, **(adapter_kwargs or {}))
        self.goals = self.adapter.feasible_goals()
        self.rng = np.random.default_rng(seed)
        self.last: CoverageResult | None = None

    def __call__(self, model: BaseAlgorithm) -> float:
        self.last = evaluate_coverage(model, self.env, adapter=self.adapter, goals=self.goals,
                                      n_rollouts=self.n_rollouts, deterministic=True,
                                      seed=int(self.rng.integers(2**31)))
        return self.last.coverage

    def state_dict(self) -> dict[str, Any]:
        last = self.last
        return {"rng": self.rng.bit_generator.state, "last": None if last is None else dict(
            coverage=last.coverage, per_goal=last.per_goal.tolist(), goals=last.goals.tolist(),
            env_steps=last.env_steps, n_rollouts=last.n_rollouts)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        last = state.get("last")
        self.last = None if last is None else CoverageResult(
            **{k: np.asarray(v) if k in ("per_goal", "goals") else v for k, v in last.items()})


def evaluate_success(model: BaseAlgorithm, eval_env: VecEnv, n_episodes: int) -> float:
    """Deterministic success rate over ``n_episodes`` (``info["is_success"]`` at each episode's end).

    The eval env's observation statistics are first synchronised with the training env's
    (:func:`~stable_baselines3.common.vec_env.sync_envs_normalization`, as SB3's ``EvalCallback`` does), so a
    ``VecNormalize`` eval env sees observations as the policy was trained on them. Its envs run in lockstep:
    with fixed-length episodes (Fetch: 50 steps) each round of resets yields ``eval_env.num_envs`` episodes.
    """
    train_env = model.get_env()
    if train_env is not None:
        sync_envs_normalization(train_env, eval_env)
    successes: list[float] = []
    obs = eval_env.reset()
    while len(successes) < n_episodes:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = eval_env.step(action)
        for done, info in zip(dones, infos):
            if done:
                if "is_success" not in info:
                    raise ValueError("evaluate_success: the eval env reports no info['is_success']")
                successes.append(float(info["is_success"]))
    return float(np.mean(successes[:n_episodes]))


class SuccessEvaluator:
    """:func:`evaluate_success` on ``eval_env`` (seeded once at construction: episodes continue across evaluations,
    as the eval env's state is part of what a checkpoint does *not* hold, it is re-made and re-seeded on resume)."""

    metric = "success_rate"

    def __init__(self, eval_env: VecEnv, n_episodes: int) -> None:
        self.eval_env = eval_env
        self.n_episodes = n_episodes

    def __call__(self, model: BaseAlgorithm) -> float:
        return evaluate_success(model, self.eval_env, self.n_episodes)

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass
