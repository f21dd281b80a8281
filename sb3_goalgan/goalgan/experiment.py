"""One curriculum run, end to end: env copies, learner, curriculum, periodic coverage, CSV rows.

Shared by ``python -m sb3_goalgan.demo`` and ``benchmarks/goalgan_coverage.py`` so both measure the same thing.
The budget counts *every* env step: the learner's plus the curriculum's own labelling / oracle rollouts, as the
paper's curves do.
"""

from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.common.io import atomic_write_text
from sb3_goalgan.goalgan.callback import GoalGANCallback
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper
from sb3_goalgan.goals import make_adapter
from sb3_goalgan.goals.coverage import CoverageResult, evaluate_coverage

LEARNERS = ("trpo", "ppo", "sac_her")
RESULT_FIELDS = ("method", "env", "seed", "env_steps", "coverage")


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
    import gymnasium_robotics  # noqa: F401  (registers the maze / Fetch ids)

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
    """The learners of the benchmarks: sb3-contrib TRPO (the paper's), PPO, or SAC + HER."""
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
        from stable_baselines3 import HerReplayBuffer

        defaults = dict(
            replay_buffer_class=HerReplayBuffer,
            replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
            learning_starts=max(1000, 2 * env.num_envs * 300),
            batch_size=256,
            policy_kwargs=dict(net_arch=[256, 256]),
        )
        return SAC("MultiInputPolicy", env, seed=seed, **{**defaults, **kwargs})
    raise ValueError(f"unknown learner {learner!r}; choose one of {LEARNERS}")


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
    :param checkpoint_dir: if set, the run is saved there after each evaluation (learner, replay buffer,
        curriculum, RNG states, rows: a :class:`~sb3_goalgan.checkpoint.TrainingCheckpoint`) and a call with the
        same arguments resumes from the last save instead of starting over; the folder is removed at the end
        (unless ``keep_checkpoint``)
    :param keep_checkpoint: also save after the last evaluation and keep the folder, so that a later call with a
        larger ``total_env_steps`` extends the finished run (and one with the same budget trains no further)
    :param on_eval: optional ``f(run, model, callback)`` called after each evaluation (pictures, logging)
    """
    th.manual_seed(seed)
    checkpoint = TrainingCheckpoint(checkpoint_dir) if checkpoint_dir else None
    env = make_curriculum_env(env_id, n_envs, seed, env_kwargs, adapter_kwargs, reward_type=reward_type)
    # The inner env of a curriculum copy: same env and adapter, no curriculum bookkeeping.
    eval_env = make_curriculum_env(env_id, 1, seed + 10_000, env_kwargs, adapter_kwargs).envs[0].env
    model = make_learner(learner, env, seed, **(learner_kwargs or {}))
    callback = GoalGANCallback(method=method, seed=seed, adapter_kwargs=adapter_kwargs, verbose=verbose,
                               **(callback_kwargs or {}))
    run = CurriculumRun()
    rng = np.random.default_rng(seed)
    meta: dict[str, Any] = {"resumed": 0}
    if checkpoint is not None and checkpoint.exists():
        model, env, meta = checkpoint.load(type(model), env, callback=callback)
        rng.bit_generator.state = meta["eval_rng"]
        run.rows, run.wall_seconds, run.eval_seconds = meta["rows"], meta["wall_seconds"], meta["eval_seconds"]
        run.resumed = meta["resumed"]
        if meta.get("last_coverage") is not None:
            run.last_coverage = CoverageResult(**{k: np.asarray(v) if k in ("per_goal", "goals") else v
                                                  for k, v in meta["last_coverage"].items()})
        if verbose:
            print(f"[{method}/{learner}/{env_id}/seed {seed}] resumed at {model.num_timesteps} learner env steps")
    eval_adapter = make_adapter(eval_env, **(adapter_kwargs or {}))
    eval_goals = eval_adapter.feasible_goals()
    start = time.perf_counter() - run.wall_seconds

    def write_csv() -> None:
        # Rewritten whole (and atomically), so a resumed run never repeats a row measured after its last
        # checkpoint and a kill mid-write never leaves a torn file.
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=RESULT_FIELDS)
        writer.writeheader()
        writer.writerows(run.rows)
        atomic_write_text(csv_path, text.getvalue())

    if csv_path and run.resumed:
        write_csv()  # the checkpoint's rows: drops any row measured after it, before the kill

    def evaluate(env_steps: int) -> None:
        eval_start = time.perf_counter()
        result = evaluate_coverage(model, eval_env, adapter=eval_adapter, goals=eval_goals,
                                   n_rollouts=n_eval_rollouts, deterministic=True, seed=int(rng.integers(2**31)))
        run.last_coverage = result
        run.eval_seconds += time.perf_counter() - eval_start
        row = {"method": method, "env": env_id, "seed": seed, "env_steps": env_steps, "coverage": result.coverage}
        run.rows.append(row)
        if csv_path:
            write_csv()
        if verbose:
            print(f"[{method}/{learner}/{env_id}/seed {seed}] env steps {env_steps}: coverage {result.coverage:.3f}")

    if not run.rows:
        evaluate(0)
    # Chunks a multiple of the on-policy rollout so each learn() call ends on an update.
    chunk = eval_every
    rollout = getattr(model, "n_steps", 0) * n_envs
    if rollout:
        chunk = max(rollout, (eval_every // rollout) * rollout)
    total = run.rows[-1]["env_steps"]  # a checkpoint is saved right after an evaluation: where training stood
    next_eval = (total // eval_every + 1) * eval_every
    trained = False
    while total < total_env_steps:
        trained = True
        model.learn(chunk, callback=callback, reset_num_timesteps=False)
        total = callback.total_env_steps
        if total >= next_eval or total >= total_env_steps:
            run.wall_seconds = time.perf_counter() - start
            evaluate(total)
            if on_eval is not None:
                on_eval(run, model, callback)
            next_eval = (total // eval_every + 1) * eval_every
            if checkpoint is not None and (keep_checkpoint or total < total_env_steps):
                last = run.last_coverage
                meta.update(rows=run.rows, wall_seconds=time.perf_counter() - start, eval_seconds=run.eval_seconds,
                            eval_rng=rng.bit_generator.state,
                            # What the summary needs if a rerun finds the job already at its budget (a kill after
                            # the last save): the callback's own state is applied only when training starts.
                            curriculum=dict(seconds=callback.curriculum_seconds,
                                            env_steps=callback.curriculum_env_steps,
                                            label_history=callback.label_history),
                            last_coverage=None if last is None else dict(
                                coverage=last.coverage, per_goal=last.per_goal.tolist(), goals=last.goals.tolist(),
                                env_steps=last.env_steps, n_rollouts=last.n_rollouts))
                checkpoint.save(model, meta, venv=env, callback=callback)
    run.wall_seconds = time.perf_counter() - start
    if trained or "curriculum" not in meta:
        run.curriculum_seconds = callback.curriculum_seconds
        run.curriculum_env_steps = callback.curriculum_env_steps
    else:
        run.curriculum_seconds = meta["curriculum"]["seconds"]
        run.curriculum_env_steps = meta["curriculum"]["env_steps"]
        callback.label_history = list(meta["curriculum"]["label_history"])
    run.learner_env_steps = int(model.num_timesteps)
    run.model, run.callback = model, callback
    env.close()
    if checkpoint is not None and not keep_checkpoint:
        checkpoint.remove()
    return run
