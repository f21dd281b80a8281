"""A Goal GAN curriculum job, end to end: env copies, learner, curriculum, coverage every ``eval_every`` env steps.

Shared by ``make demo`` (:mod:`sb3_goalgan.demo`) and the benchmark runner, so both measure the same thing. The
budget counts *every* env step: the learner's plus the curriculum's own labelling / oracle rollouts, as the
paper's curves do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from sb3_goalgan.experiments.config import ZooEntry
from sb3_goalgan.experiments.evaluation import CoverageEvaluator
from sb3_goalgan.experiments.loop import LoopResult, fixed_chunks, run_resumable
from sb3_goalgan.goalgan.callback import GoalGANCallback
from sb3_goalgan.goalgan.samplers import sampler_class, switch_method
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper
from sb3_goalgan.goals.coverage import CoverageResult

LEARNERS = ("trpo", "ppo", "sac_her")


def is_maze(env_id: str) -> bool:
    return "Maze" in env_id


def default_env_kwargs(env_id: str) -> dict[str, Any]:
    """Maze envs: the episode ends on success (``continuing_task=False``) and the calibrated 300-step horizon."""
    if is_maze(env_id):
        return {"continuing_task": False, "max_episode_steps": 300}
    return {}


def make_curriculum_env(
    env_id: str,
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    adapter_kwargs: dict[str, Any] | None = None,
    terminate_on_success: bool = True,
    reward_type: str = "env",
) -> VecEnv:
    """``n_envs`` copies of ``env_id``, each wrapped in :class:`GoalCurriculumWrapper` (inside SB3's Monitor).

    :param reward_type: the wrappers' reward (see :class:`GoalCurriculumWrapper`; the ``uniform_l2`` method
        replaces it with its own)
    """
    import gymnasium_robotics  # (registers the maze / Fetch ids)

    import sb3_goalgan.envs  # noqa: F401  (registers the point-mass ids)

    gym.register_envs(gymnasium_robotics)
    return make_vec_env(
        env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs={**default_env_kwargs(env_id), **(env_kwargs or {})},
        wrapper_class=GoalCurriculumWrapper,
        wrapper_kwargs={"adapter_kwargs": adapter_kwargs or {}, "terminate_on_success": terminate_on_success,
                        "reward_type": reward_type},
    )


def make_learner(learner: str, env: VecEnv, seed: int | None, **kwargs: Any) -> BaseAlgorithm:
    """The learners of the benchmarks: sb3-contrib TRPO (the paper's), PPO, or SAC + HER; ``kwargs`` override the
    defaults (the benchmark suites pass their zoo config's)."""
    if learner == "trpo":
        from sb3_contrib import TRPO

        defaults: dict[str, Any] = dict(n_steps=20_000 // env.num_envs, batch_size=1000, gamma=0.99,
                                        policy_kwargs=dict(net_arch=[64, 64]))
        return TRPO("MultiInputPolicy", env, seed=seed, **{**defaults, **kwargs})
    if learner == "ppo":
        from stable_baselines3 import PPO

        defaults = dict(n_steps=2048 // env.num_envs, batch_size=256, policy_kwargs=dict(net_arch=[64, 64]))
        return PPO("MultiInputPolicy", env, seed=seed, **{**defaults, **kwargs})
    if learner == "sac_her":
        from stable_baselines3 import SAC, HerReplayBuffer

        defaults = dict(
            replay_buffer_class=HerReplayBuffer,
            replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
            learning_starts=max(1000, 2 * env.num_envs * 300),
            batch_size=256,
            policy_kwargs=dict(net_arch=[256, 256]),
        )
        return SAC("MultiInputPolicy", env, seed=seed, **{**defaults, **kwargs})
    raise ValueError(f"unknown learner {learner!r}; choose one of {LEARNERS}")


#: zoo ``--algo`` -> learner of :func:`make_learner`.
ZOO_LEARNERS = {"trpo": "trpo", "ppo": "ppo", "sac": "sac_her"}


def run_kwargs_from_entry(entry: ZooEntry, algo: str) -> dict[str, Any]:
    """The :func:`run_curriculum` arguments (learner, its kwargs, env / adapter / callback kwargs, reward, coverage
    rollouts) that train what ``python -m sb3_goalgan.zoo train --algo <algo>`` trains from ``entry``.

    :param entry: a zoo config entry with a ``GoalCurriculumWrapper`` and a ``GoalGANCallback``
    :param algo: the zoo ``--algo`` (``trpo``, ``ppo``, or ``sac`` with the entry's ``HerReplayBuffer``)
    """
    if algo not in ZOO_LEARNERS:
        raise ValueError(f"curriculum jobs run on {sorted(ZOO_LEARNERS)}, not {algo!r}")
    learner_kwargs = entry.learner_kwargs()
    if algo == "sac" and learner_kwargs.pop("replay_buffer_class", "HerReplayBuffer") != "HerReplayBuffer":
        raise ValueError(f"{entry.conf}: the sac learner of a curriculum job takes HerReplayBuffer")
    wrapper = entry.wrapper_kwargs()
    callback_kwargs = entry.curriculum_kwargs()
    method = callback_kwargs.pop("method", "goalgan")
    name = sampler_class(method).name
    if method != name:  # a spec with the method's own settings: run_curriculum builds it (switch_method)
        callback_kwargs["method"] = method
    return dict(
        method=name, learner=ZOO_LEARNERS[algo], learner_kwargs=learner_kwargs,
        callback_kwargs=callback_kwargs, env_kwargs=entry.env_kwargs(),
        adapter_kwargs=wrapper.get("adapter_kwargs") or None, reward_type=wrapper.get("reward_type", "env"),
        n_eval_rollouts=int(entry.coverage_kwargs().get("n_rollouts", 1)),
        n_envs=int(entry.hyperparams.get("n_envs", 1)),
    )


@dataclass
class CurriculumRun:
    """What a run produced: one row per evaluation point, plus the curriculum's cost."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    last_coverage: CoverageResult | None = None
    wall_seconds: float = 0.0
    curriculum_seconds: float = 0.0
    curriculum_env_steps: int = 0
    learner_env_steps: int = 0
    eval_seconds: float = 0.0
    resumed: int = 0  # how many times the run was resumed from a checkpoint
    model: Any = None
    callback: Any = None

    @property
    def labelling_share(self) -> float:
        total = self.curriculum_env_steps + self.learner_env_steps
        return self.curriculum_env_steps / total if total else 0.0

    def summary(self) -> dict[str, Any]:
        return {
            "final_coverage": self.rows[-1]["coverage"] if self.rows else None,
            "env_steps": self.rows[-1]["env_steps"] if self.rows else 0,
            "learner_env_steps": self.learner_env_steps,
            "curriculum_env_steps": self.curriculum_env_steps,
            "labelling_share_of_env_steps": self.labelling_share,
            "wall_seconds": self.wall_seconds,
            "curriculum_seconds": self.curriculum_seconds,
            "eval_seconds": self.eval_seconds,
            "resumed_from_checkpoint": self.resumed,
            # Share of the *training* wall time (coverage evaluation excluded) spent labelling and training the GAN.
            "curriculum_share_of_train_time": self.curriculum_seconds / train if (train := self.wall_seconds
                                                                                   - self.eval_seconds) else 0.0,
            "label_history": self.callback.label_history if self.callback is not None else [],
            # What the curriculum ran with: its preset and the resolved sampler, labeler, guards and GAN settings.
            "curriculum_settings": self.callback.settings if self.callback is not None else None,
            # Which goals the final policy misses: the per-goal map of the last coverage evaluation.
            "final_coverage_map": None if self.last_coverage is None else {
                "goals": np.round(self.last_coverage.goals, 3).tolist(),
                "success": np.round(self.last_coverage.per_goal, 3).tolist(),
            },
        }


def run_curriculum(
    env_id: str,
    method: str = "goalgan",
    learner: str = "trpo",
    seed: int = 0,
    total_env_steps: int = 200_000,
    eval_every: int = 20_000,
    n_envs: int = 1,
    n_eval_rollouts: int = 1,
    callback_kwargs: dict[str, Any] | None = None,
    learner_kwargs: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    adapter_kwargs: dict[str, Any] | None = None,
    reward_type: str = "env",
    csv_path: str | None = None,
    checkpoint_dir: str | None = None,
    keep_checkpoint: bool = False,
    on_eval: Any = None,
    verbose: int = 0,
) -> CurriculumRun:
    """Train ``learner`` with curriculum ``method`` on ``env_id`` and measure coverage every ``eval_every`` env steps.

    :param reward_type: the training envs' reward, ``"env"`` or ``"negative_sparse"`` (-1 / 0, for SAC + HER with
        termination on success: see :class:`GoalCurriculumWrapper`)
    :param csv_path: this CSV (``method,env,seed,env_steps,coverage``) is rewritten with every row so far after
        each evaluation
    :param checkpoint_dir: if set, the run is saved there after each evaluation and a call with the same
        arguments resumes from the last save instead of starting over (:func:`~sb3_goalgan.experiments.loop.
        run_resumable`); the folder is removed at the end unless ``keep_checkpoint``
    :param keep_checkpoint: also save after the last evaluation and keep the folder, so that a later call with a
        larger ``total_env_steps`` extends the finished run (and one with the same budget trains no further)
    :param on_eval: optional ``f(run, model, callback)`` called after each evaluation (pictures, logging)
    """
    th.manual_seed(seed)
    env = make_curriculum_env(env_id, n_envs, seed, env_kwargs, adapter_kwargs, reward_type=reward_type)
    # The inner env of a curriculum copy: same env and adapter, no curriculum bookkeeping.
    eval_env = make_curriculum_env(env_id, 1, seed + 10_000, env_kwargs, adapter_kwargs).envs[0].env
    model = make_learner(learner, env, seed, **(learner_kwargs or {}))
    callback_kwargs = dict(callback_kwargs or {})
    # ``callback_kwargs["method"]`` may be a method spec with settings (of this method or another: those this one
    # takes carry over).
    spec = switch_method(callback_kwargs.pop("method", None), method)
    callback = GoalGANCallback(method=spec, seed=seed, adapter_kwargs=adapter_kwargs, verbose=verbose,
                               **callback_kwargs)
    evaluator = CoverageEvaluator(eval_env, seed, n_eval_rollouts, adapter_kwargs)
    run = CurriculumRun()

    def sync(loop: LoopResult) -> None:
        run.rows, run.last_coverage, run.eval_seconds = loop.rows, evaluator.last, loop.eval_seconds
        if on_eval is not None:
            on_eval(run, loop.model, callback)

    # Chunks a multiple of the on-policy rollout so each learn() call ends on an update.
    chunk = eval_every
    rollout = getattr(model, "n_steps", 0) * n_envs
    if rollout:
        chunk = max(rollout, (eval_every // rollout) * rollout)
    loop = run_resumable(
        make_model=lambda venv: model, model_class=type(model), venv=env, evaluator=evaluator,
        key={"method": method, "env": env_id, "seed": seed}, total_env_steps=total_env_steps, eval_every=eval_every,
        chunk=fixed_chunks(chunk), env_steps=lambda m: callback.total_env_steps, callback=callback,
        csv_path=csv_path, checkpoint_dir=checkpoint_dir, keep_checkpoint=keep_checkpoint,
        # What the summary needs if a rerun finds the job already at its budget (a kill after the last save): the
        # callback's own state is applied only when training starts.
        extra=lambda: dict(seconds=callback.curriculum_seconds, env_steps=callback.curriculum_env_steps,
                           label_history=callback.label_history),
        on_eval=sync, verbose=verbose,
    )
    run.rows, run.last_coverage = loop.rows, evaluator.last
    run.wall_seconds, run.eval_seconds, run.resumed = loop.wall_seconds, loop.eval_seconds, loop.resumed
    if loop.trained or not loop.extra:
        run.curriculum_seconds = callback.curriculum_seconds
        run.curriculum_env_steps = callback.curriculum_env_steps
    else:
        run.curriculum_seconds = loop.extra["seconds"]
        run.curriculum_env_steps = loop.extra["env_steps"]
        callback.label_history = list(loop.extra["label_history"])
    run.learner_env_steps = int(loop.model.num_timesteps)
    run.model, run.callback = loop.model, callback
    loop.venv.close()
    return run
