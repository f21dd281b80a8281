"""The one resumable training loop of the benchmarks: train in chunks, evaluate, write the rows, checkpoint.

::

    evaluate at 0 env steps (unless resumed)
    while env steps < budget:
        model.learn(chunk)                       # SB3's own loop, the job's callbacks (e.g. the curriculum)
        if an evaluation point was crossed:      # every ``eval_every`` env steps, and at the end
            row = evaluate(model); rewrite the CSV
            checkpoint (learner, replay buffer, VecNormalize, callback, evaluator, rows, RNG states)

A rerun of the same job finds its newest complete checkpoint (:class:`~sb3_goalgan.checkpoint.TrainingCheckpoint`)
and goes on from there: it rewrites the CSV from the checkpoint's rows (dropping any row measured after it, before
a kill) and trains on, so an interrupted job ends with the same rows as an uninterrupted one.

"Env steps" are what the job says they are (``env_steps``): the learner's ``num_timesteps`` by default, the
learner's plus the curriculum's own labelling rollouts for Goal GAN (the paper's x-axis).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.common.results import write_rows
from sb3_goalgan.experiments.evaluation import Evaluator


@dataclass
class LoopResult:
    """What a job produced: one row per evaluation, the model, and the time spent (summed over resumed sessions)."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    model: Any = None
    venv: Any = None
    wall_seconds: float = 0.0  # training + evaluation
    learn_seconds: float = 0.0  # inside model.learn (the curriculum's own work included)
    eval_seconds: float = 0.0
    resumed: int = 0  # sessions that resumed from a checkpoint
    trained: bool = False  # whether this call trained at all (False: the job was already at its budget)
    extra: dict[str, Any] = field(default_factory=dict)  # the job's own record at its last checkpoint


def fixed_chunks(size: int) -> Callable[[BaseAlgorithm, int, int], int]:
    """Learn ``size`` learner steps per call (e.g. a multiple of an on-policy rollout, so each call ends on an
    update); evaluate whenever the env steps cross an evaluation point."""
    return lambda model, env_steps, next_eval: size


def chunks_to_next_eval(budget: int) -> Callable[[BaseAlgorithm, int, int], int]:
    """Learn exactly up to the next evaluation point (where env steps are the learner's own steps)."""
    return lambda model, env_steps, next_eval: min(next_eval, budget) - env_steps


def run_resumable(
    make_model: Callable[[VecEnv], BaseAlgorithm],
    model_class: type[BaseAlgorithm],
    venv: VecEnv,
    evaluator: Evaluator,
    key: dict[str, Any],
    total_env_steps: int,
    eval_every: int,
    chunk: Callable[[BaseAlgorithm, int, int], int] | None = None,
    env_steps: Callable[[BaseAlgorithm], int] | None = None,
    callback: Any = None,
    csv_path: str | None = None,
    checkpoint_dir: str | None = None,
    keep_checkpoint: bool = False,
    extra: Callable[[], dict[str, Any]] | None = None,
    on_eval: Callable[[LoopResult], None] | None = None,
    verbose: int = 0,
) -> LoopResult:
    """Train ``make_model(venv)`` to ``total_env_steps``, evaluating every ``eval_every`` env steps.

    :param make_model: builds the fresh learner on ``venv`` (not called when a checkpoint is resumed)
    :param model_class: the learner's class, to load a checkpoint
    :param evaluator: gives each row's metric (:mod:`sb3_goalgan.experiments.evaluation`)
    :param key: the rows' ``method``, ``env`` and ``seed``
    :param chunk: learner steps of each ``learn`` call (:func:`fixed_chunks`, :func:`chunks_to_next_eval`; default
        the latter)
    :param env_steps: the job's env-step count (default: the learner's ``num_timesteps``)
    :param callback: passed to every ``learn`` call (saved in the checkpoint if it has a ``state_dict``)
    :param csv_path: rewritten with every row so far after each evaluation
    :param checkpoint_dir: save a checkpoint there after each evaluation and resume from it; removed at the end
        unless ``keep_checkpoint`` (which also saves after the last evaluation, so that a rerun with a larger
        budget extends the finished job)
    :param extra: the job's own record to save with each checkpoint (returned as ``LoopResult.extra`` by a rerun
        that finds the job finished, when its callbacks' state was not applied because nothing was trained)
    :param on_eval: called after each evaluation that follows training (pictures, logging)
    """
    env_steps = env_steps or (lambda model: int(model.num_timesteps))
    chunk = chunk or chunks_to_next_eval(total_env_steps)
    checkpoint = TrainingCheckpoint(checkpoint_dir) if checkpoint_dir else None
    result = LoopResult()
    if checkpoint is not None and checkpoint.exists():
        model, venv, meta = checkpoint.load(model_class, venv, callback=callback)
        evaluator.load_state_dict(meta["evaluator"])
        result.rows = [dict(row) for row in meta["rows"]]
        result.wall_seconds, result.learn_seconds = meta["wall_seconds"], meta["learn_seconds"]
        result.eval_seconds, result.resumed = meta["eval_seconds"], meta["resumed"]
        result.extra = meta.get("extra", {})
        if verbose:
            print(f"[{key['method']}/{key['env']}/seed {key['seed']}] resumed at {model.num_timesteps} learner steps",
                  flush=True)
        if csv_path:
            write_rows(csv_path, result.rows, evaluator.metric)  # drops any row measured after the checkpoint
    else:
        model = make_model(venv)
    result.model, result.venv = model, venv
    start = time.perf_counter() - result.wall_seconds

    def evaluate(steps: int) -> None:
        t = time.perf_counter()
        value = evaluator(model)
        result.eval_seconds += time.perf_counter() - t
        result.rows.append({**key, "env_steps": int(steps), evaluator.metric: value})
        if csv_path:
            write_rows(csv_path, result.rows, evaluator.metric)
        if verbose:
            print(f"[{key['method']}/{key['env']}/seed {key['seed']}] env steps {steps}: {evaluator.metric} "
                  f"{value:.3f}", flush=True)

    if not result.rows:
        evaluate(0)
    total = result.rows[-1]["env_steps"]  # a checkpoint is saved right after an evaluation: where training stood
    next_eval = (total // eval_every + 1) * eval_every
    while total < total_env_steps:
        result.trained = True
        t = time.perf_counter()
        model.learn(chunk(model, total, next_eval), callback=callback, reset_num_timesteps=False)
        result.learn_seconds += time.perf_counter() - t
        total = env_steps(model)
        if total < next_eval and total < total_env_steps:
            continue
        result.wall_seconds = time.perf_counter() - start
        evaluate(total)
        if on_eval is not None:
            on_eval(result)
        next_eval = (total // eval_every + 1) * eval_every
        if checkpoint is not None and (keep_checkpoint or total < total_env_steps):
            result.wall_seconds = time.perf_counter() - start
            meta = dict(rows=result.rows, wall_seconds=result.wall_seconds, learn_seconds=result.learn_seconds,
                        eval_seconds=result.eval_seconds, resumed=result.resumed, evaluator=evaluator.state_dict(),
                        extra=extra() if extra is not None else {})
            checkpoint.save(model, meta, venv=venv, callback=callback)
    result.wall_seconds = time.perf_counter() - start
    if checkpoint is not None and not keep_checkpoint:
        checkpoint.remove()
    return result
