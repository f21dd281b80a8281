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
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_goalgan.demos.dataset import Demonstrations
from sb3_goalgan.experiments import build
from sb3_goalgan.experiments.config import ZooEntry
from sb3_goalgan.experiments.evaluation import CoverageEvaluator, evaluate_success
from sb3_goalgan.experiments.loop import LoopResult, fixed_chunks, run_resumable
from sb3_goalgan.goalgan.callback import GoalGANCallback
from sb3_goalgan.goalgan.samplers import sampler_class, switch_method
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper
from sb3_goalgan.goals.coverage import CoverageResult

LEARNERS = ("trpo", "ppo", "sac_her", "tqc_her", "goalgail_tqc")
#: Learners of :func:`make_learner` that train on demonstrations (a job gives them its own: ``demonstrations``).
DEMO_LEARNERS = ("goalgail_tqc",)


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
    wrapper_kwargs: dict[str, Any] | None = None,
    env_defaults: bool = True,
) -> VecEnv:
    """``n_envs`` copies of ``env_id``, each wrapped in :class:`GoalCurriculumWrapper` (inside SB3's Monitor).

    :param reward_type: the wrappers' reward (see :class:`GoalCurriculumWrapper`; the ``uniform_l2`` method
        replaces it with its own)
    :param wrapper_kwargs: the wrapper's other keyword arguments
    :param env_defaults: put ``env_kwargs`` over :func:`default_env_kwargs` (False: ``env_kwargs`` alone, as a zoo
        entry's parts give them)
    """
    import gymnasium_robotics  # (registers the maze / Fetch ids)

    import sb3_goalgan.envs  # noqa: F401  (registers the point-mass ids)

    gym.register_envs(gymnasium_robotics)
    return make_vec_env(
        env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs={**(default_env_kwargs(env_id) if env_defaults else {}), **(env_kwargs or {})},
        wrapper_class=GoalCurriculumWrapper,
        wrapper_kwargs={"adapter_kwargs": adapter_kwargs or {}, "terminate_on_success": terminate_on_success,
                        "reward_type": reward_type, **(wrapper_kwargs or {})},
    )


def make_learner(learner: str, env: VecEnv, seed: int | None, defaults: bool = True, **kwargs: Any) -> BaseAlgorithm:
    """The learners of the benchmarks: sb3-contrib TRPO (the paper's), PPO, SAC + HER, sb3-contrib TQC + HER (what
    rl-zoo3 trains on Fetch), or goalGAIL on TQC (:class:`~sb3_goalgan.goalgail.GoalGAILTQC`, which needs
    ``demonstrations``).

    :param kwargs: constructor kwargs (``policy`` included, default ``MultiInputPolicy``; a ``replay_buffer_class``
        named as in a zoo YAML is resolved), over the defaults below
    :param defaults: fill in the defaults below; False for a zoo entry's parts (:func:`run_kwargs_from_entry`),
        which are complete: the learner then gets exactly what the zoo command's learner gets
    """
    kwargs = dict(kwargs)
    policy = kwargs.pop("policy", "MultiInputPolicy")
    if "replay_buffer_class" in kwargs:
        kwargs["replay_buffer_class"] = build.buffer_class(kwargs["replay_buffer_class"])
    if learner == "trpo":
        from sb3_contrib import TRPO as cls

        default: dict[str, Any] = dict(n_steps=20_000 // env.num_envs, batch_size=1000, gamma=0.99,
                                       policy_kwargs=dict(net_arch=[64, 64]))
    elif learner == "ppo":
        from stable_baselines3 import PPO as cls

        default = dict(n_steps=2048 // env.num_envs, batch_size=256, policy_kwargs=dict(net_arch=[64, 64]))
    elif learner in ("sac_her", "tqc_her"):
        from sb3_contrib import TQC
        from stable_baselines3 import SAC, HerReplayBuffer

        cls = SAC if learner == "sac_her" else TQC
        kwargs.setdefault("replay_buffer_class", HerReplayBuffer)  # what makes the learner "SAC / TQC + HER"
        default = dict(
            replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
            learning_starts=max(1000, 2 * env.num_envs * 300),
            batch_size=256,
            policy_kwargs=dict(net_arch=[256, 256]),
        )
    elif learner == "goalgail_tqc":
        from sb3_goalgan.goalgail import GoalGAILTQC as cls

        default = dict(batch_size=256, policy_kwargs=dict(net_arch=[256, 256]))
    else:
        raise ValueError(f"unknown learner {learner!r}; choose one of {LEARNERS}")
    return cls(policy, env, seed=seed, **({**default, **kwargs} if defaults else kwargs))


#: zoo ``--algo`` -> learner of :func:`make_learner`.
ZOO_LEARNERS = {"trpo": "trpo", "ppo": "ppo", "sac": "sac_her", "tqc": "tqc_her", "goalgail_tqc": "goalgail_tqc"}
#: zoo ``--algo`` -> the replay buffer class its entries name (by the name a zoo YAML uses); None: no replay buffer.
_ZOO_BUFFERS = {"trpo": None, "ppo": None, "sac": "HerReplayBuffer", "tqc": "HerReplayBuffer",
                "goalgail_tqc": "DemoHerReplayBuffer"}


def run_kwargs_from_entry(entry: ZooEntry, algo: str) -> dict[str, Any]:
    """The :func:`run_curriculum` arguments (learner, its kwargs, env / wrapper / adapter / callback kwargs, reward,
    coverage rollouts, env copies) that train what ``python -m sb3_goalgan.zoo train --algo <algo>`` trains from
    ``entry``: the parts of :func:`~sb3_goalgan.experiments.build.job_parts`, the builder the launcher uses.

    :param entry: a zoo config entry with a ``GoalCurriculumWrapper`` and a ``GoalGANCallback``
    :param algo: the zoo ``--algo`` (``trpo``, ``ppo``, ``sac`` or ``tqc`` with the entry's ``HerReplayBuffer``,
        ``goalgail_tqc`` with its ``DemoHerReplayBuffer``)
    """
    if algo not in ZOO_LEARNERS:
        raise ValueError(f"curriculum jobs run on {sorted(ZOO_LEARNERS)}, not {algo!r}")
    parts = build.job_parts(entry, algo)
    where = f"{entry.conf}, entry {entry.env_id!r}"
    learner_kwargs = parts.constructor_kwargs()
    # The learner's identity, fixed by make_learner: a "MultiInputPolicy" and, for sac / tqc, HER.
    policy = learner_kwargs.pop("policy", "MultiInputPolicy")
    if policy != "MultiInputPolicy":
        raise ValueError(f"{where}: a curriculum job's learner takes policy MultiInputPolicy, not {policy!r}")
    wanted = _ZOO_BUFFERS[algo]
    expected = None if wanted is None else build.buffer_class(wanted)
    buffer = learner_kwargs.pop("replay_buffer_class", expected)
    if buffer is not expected:
        raise ValueError(f"{where}: the {algo} learner of a curriculum job takes "
                         f"{wanted or 'no replay_buffer_class'}, not {buffer!r}")
    if parts.noise is not None:
        raise ValueError(f"{where}: curriculum jobs take no action noise (noise_type {parts.noise[0]!r})")
    wrapper = parts.wrapper_kwargs(build.CURRICULUM_WRAPPER)
    callback_kwargs = parts.callback_kwargs(build.CURRICULUM_CALLBACK)
    if wrapper is None or callback_kwargs is None:
        raise KeyError(f"{where} has no {build.CURRICULUM_WRAPPER} env wrapper and {build.CURRICULUM_CALLBACK} "
                       "callback")
    coverage = parts.callback_kwargs(build.COVERAGE_CALLBACK) or {}
    adapter_kwargs = wrapper.pop("adapter_kwargs", None) or None
    for name, kwargs in ((build.CURRICULUM_CALLBACK, callback_kwargs), (build.COVERAGE_CALLBACK, coverage)):
        if (kwargs.get("adapter_kwargs") or None) != adapter_kwargs and (kwargs or name == build.CURRICULUM_CALLBACK):
            raise ValueError(f"{where}: the {name}'s adapter_kwargs differ from the {build.CURRICULUM_WRAPPER}'s "
                             "(one goal adapter for the envs, the curriculum and the coverage)")
    callback_kwargs = {k: v for k, v in callback_kwargs.items() if k not in ("adapter_kwargs", "plot_dir")}
    method = callback_kwargs.pop("method", "goalgan")
    name = sampler_class(method).name
    if method != name:  # a spec with the method's own settings: run_curriculum builds it (switch_method)
        callback_kwargs["method"] = method
    return dict(
        method=name, learner=ZOO_LEARNERS[algo], learner_kwargs=learner_kwargs, learner_defaults=False,
        callback_kwargs=callback_kwargs, env_kwargs=parts.env_kwargs, adapter_kwargs=adapter_kwargs,
        reward_type=wrapper.pop("reward_type", "env"), wrapper_kwargs=wrapper,
        n_eval_rollouts=int(coverage.get("n_rollouts", 1)), n_envs=parts.n_envs,
        normalize_kwargs=parts.normalize_kwargs,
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
        # The env's own success rate, where the run measured it (``n_success_episodes``): after every training chunk.
        success = [[row["env_steps"], row["success_rate"]] for row in self.rows if "success_rate" in row]
        own_goals = {"final_success_rate": success[-1][1], "success_curve": success} if success else {}
        return {
            "final_coverage": self.rows[-1]["coverage"] if self.rows else None,
            **own_goals,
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
    wrapper_kwargs: dict[str, Any] | None = None,
    learner_defaults: bool = True,
    normalize_kwargs: dict[str, Any] | None = None,
    demonstrations: Demonstrations | None = None,
    n_success_episodes: int = 0,
    csv_path: str | None = None,
    checkpoint_dir: str | None = None,
    keep_checkpoint: bool = False,
    on_eval: Any = None,
    verbose: int = 0,
) -> CurriculumRun:
    """Train ``learner`` with curriculum ``method`` on ``env_id`` and measure coverage every ``eval_every`` env steps.

    :param reward_type: the training envs' reward, ``"env"`` or ``"negative_sparse"`` (-1 / 0, for SAC + HER with
        termination on success: see :class:`GoalCurriculumWrapper`)
    :param wrapper_kwargs: the training envs' other :class:`GoalCurriculumWrapper` kwargs
    :param learner_defaults: fill in :func:`make_learner`'s defaults of the learner and :func:`default_env_kwargs`;
        False for the complete parts of a zoo entry (:func:`run_kwargs_from_entry`)
    :param normalize_kwargs: ``VecNormalize`` kwargs of the training envs (a zoo entry's ``normalize``), or None;
        coverage and the curriculum's rollouts normalise the policy's observations with its statistics
    :param demonstrations: the demonstrations of a learner of :data:`DEMO_LEARNERS` (replacing the entry's
        ``.npz`` path); refused for the others
    :param n_success_episodes: if > 0, also measure the env's own success rate at every evaluation: the
        deterministic policy's ``info["is_success"]`` at the end of that many episodes towards the env's own goals
        (its goal distribution and horizon, no curriculum wrapper: what a goal-reaching benchmark reports), kept in
        each row as ``success_rate`` (the CSV keeps its columns; :meth:`CurriculumRun.summary` lists them)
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
    env = make_curriculum_env(env_id, n_envs, seed, env_kwargs, adapter_kwargs, reward_type=reward_type,
                              wrapper_kwargs=wrapper_kwargs, env_defaults=learner_defaults)
    if normalize_kwargs is not None:
        env = VecNormalize(env, **normalize_kwargs)
    # The inner env of a curriculum copy: same env and adapter, no curriculum bookkeeping.
    eval_env = make_curriculum_env(env_id, 1, seed + 10_000, env_kwargs, adapter_kwargs,
                                   env_defaults=learner_defaults).envs[0].env
    learner_kwargs = dict(learner_kwargs or {})
    if learner in DEMO_LEARNERS:
        if demonstrations is None:
            raise ValueError(f"learner {learner!r} trains on demonstrations: pass demonstrations")
        buffer_kwargs = dict(learner_kwargs.get("replay_buffer_kwargs") or {})
        buffer_kwargs["demonstrations"] = demonstrations  # the job's own, not the entry's .npz path
        learner_kwargs["replay_buffer_kwargs"] = buffer_kwargs
    elif demonstrations is not None:
        raise ValueError(f"learner {learner!r} takes no demonstrations (those of {DEMO_LEARNERS} do)")
    model = make_learner(learner, env, seed, defaults=learner_defaults, **learner_kwargs)
    success_env = None
    if n_success_episodes > 0:
        success_env = make_vec_env(env_id, n_envs=min(10, n_success_episodes), seed=seed + 20_000,
                                   env_kwargs={**(default_env_kwargs(env_id) if learner_defaults else {}),
                                               **(env_kwargs or {})})
        if normalize_kwargs is not None:
            success_env = VecNormalize(success_env, training=False,
                                       **{k: v for k, v in normalize_kwargs.items() if k != "gamma"})
    callback_kwargs = dict(callback_kwargs or {})
    # ``callback_kwargs["method"]`` may be a method spec with settings (of this method or another: those this one
    # takes carry over).
    spec = switch_method(callback_kwargs.pop("method", None), method)
    callback = GoalGANCallback(method=spec, seed=seed, adapter_kwargs=adapter_kwargs, verbose=verbose,
                               **callback_kwargs)
    evaluator = CoverageEvaluator(eval_env, seed, n_eval_rollouts, adapter_kwargs)
    run = CurriculumRun()

    def sync(loop: LoopResult) -> None:
        if success_env is not None:  # kept in the row, so that the checkpoint saved after this keeps it too
            loop.rows[-1]["success_rate"] = evaluate_success(loop.model, success_env, n_success_episodes)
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
    if success_env is not None:
        success_env.close()
    return run
