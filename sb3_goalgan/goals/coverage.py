"""Coverage: the Goal GAN evaluation metric (Florensa et al., ICML 2018, Sec. 5).

Coverage is the policy's success rate over a fixed grid of *feasible* goals (:meth:`GoalAdapter.feasible_goals`),
one episode (or ``n_rollouts``) per goal from the adapter's start, where an episode succeeds if the agent is
within ``distance_threshold`` of the goal at *any* step of the horizon (not only at the last one).

Episodes stop at the first success: the outcome is settled then, and it keeps coverage cheap enough to evaluate
often. ``env_steps`` counts the steps actually simulated.
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

from sb3_goalgan.common.results import append_row
from sb3_goalgan.envs.point_mass import PointMassEnv
from sb3_goalgan.goals.base import GoalAdapter, check_goals, make_registered_env, unwrapped_chain

#: A policy: an SB3 model (anything with ``predict(obs, deterministic=...)``) or ``obs_batch -> actions``.
PolicyLike = Any

#: Columns of the project's shared results CSV.


@dataclass
class CoverageResult:
    """Outcome of :func:`evaluate_coverage`.

    :param coverage: mean success over the goals (and rollouts), in ``[0, 1]``
    :param per_goal: success rate of each goal over its rollouts, shape ``(n_goals,)``
    :param goals: the evaluated goals, shape ``(n_goals, goal_dim)``
    :param env_steps: environment steps simulated by the evaluation
    :param n_rollouts: episodes per goal
    """

    coverage: float
    per_goal: np.ndarray
    goals: np.ndarray
    env_steps: int
    n_rollouts: int = 1


def model_obs(model: Any, obs: Any) -> Any:
    """The env's own observations as ``model`` was trained on them: normalised with its training env's
    ``VecNormalize`` statistics where it has one (SB3's ``predict`` and policy calls do not normalise; its evaluation
    envs do), else unchanged."""
    vec_normalize = model.get_vec_normalize_env() if hasattr(model, "get_vec_normalize_env") else None
    return obs if vec_normalize is None else vec_normalize.normalize_obs(obs)


def predict_actions(policy: PolicyLike, obs: Any, deterministic: bool = True) -> np.ndarray:
    """Batch of actions from an SB3 model (``.predict``, on the observations :func:`model_obs` gives it) or a plain
    callable ``obs_batch -> actions``; ``obs`` are the env's own observations."""
    if hasattr(policy, "predict"):
        actions, _ = policy.predict(model_obs(policy, obs), deterministic=deterministic)
    elif callable(policy):
        actions = policy(obs)
    else:
        raise TypeError(f"policy must have .predict(obs, deterministic) or be callable, got {type(policy).__name__}")
    return np.asarray(actions)


def _stack(obs_list: Sequence[Any]) -> Any:
    if isinstance(obs_list[0], dict):
        return {key: np.stack([o[key] for o in obs_list]) for key in obs_list[0]}
    return np.stack(obs_list)


def episode_horizon(env: gym.Env) -> int | None:
    """``max_episode_steps`` of the env's ``TimeLimit`` (or its spec), ``None`` if it has none."""
    for wrapper in unwrapped_chain(env):
        if isinstance(wrapper, gym.wrappers.TimeLimit):
            return int(wrapper._max_episode_steps)
    spec = getattr(env, "spec", None)
    return None if spec is None or spec.max_episode_steps is None else int(spec.max_episode_steps)


def _has_transparent_wrappers(env: gym.Env) -> bool:
    """True if every wrapper of ``env`` leaves observations, actions and goals unchanged (coverage then gets the same
    numbers from copies of the registered env). A wrapper class can say so itself with a class attribute
    ``evaluation_transparent = True`` (e.g. one that only adds an ``info`` key)."""
    transparent: tuple[type, ...] = (
        gym.wrappers.TimeLimit,
        gym.wrappers.OrderEnforcing,
        gym.wrappers.PassiveEnvChecker,
        gym.wrappers.RecordEpisodeStatistics,
        Monitor,
    )
    return all(type(w) in transparent or getattr(type(w), "evaluation_transparent", False) is True
               for w in unwrapped_chain(env)[:-1])


def _is_plain_point_mass(env: gym.Env) -> bool:
    return isinstance(env.unwrapped, PointMassEnv) and _has_transparent_wrappers(env)


#: Lockstep copies made for single envs, kept alive with the env they copy (making a MuJoCo maze takes ~50 ms).
_EVAL_COPIES: weakref.WeakKeyDictionary[gym.Env, list[gym.Env]] = weakref.WeakKeyDictionary()

#: Envs run in lockstep by default when a single copyable env is given: one batched ``predict`` per step for
#: 16 goals. An SB3 ``predict`` call costs ~1 ms, far more than a MuJoCo maze step, so this is a ~5x speed-up.
DEFAULT_LOCKSTEP_ENVS = 16


def _lockstep_envs(env: gym.Env, n_envs: int | None) -> list[gym.Env]:
    """``n_envs`` copies of ``env`` re-made from its spec, so that ``env`` itself is never stepped; ``[env]`` if it
    can't be copied (no spec, or wrappers that may change observations) and is not a training env.

    :raises ValueError: ``n_envs > 1`` for an env that can't be copied, or an env that can't be copied and is
        wrapped in SB3's ``Monitor`` (a training env: stepping it would leave its episode changed under the learner)
    """
    copyable = getattr(env, "spec", None) is not None and _has_transparent_wrappers(env)
    if not copyable:
        if n_envs is not None and n_envs > 1:
            raise ValueError(
                f"evaluate_coverage: can't copy {type(env.unwrapped).__name__} for n_envs={n_envs}: it has no spec or "
                "wrappers that may change observations; pass a sequence of envs instead"
            )
        if any(isinstance(wrapper, Monitor) for wrapper in unwrapped_chain(env)):
            raise ValueError(
                f"evaluate_coverage: {_env_label(env)} is wrapped in SB3's Monitor, like a training env, and can't be "
                f"copied (wrappers {[type(w).__name__ for w in unwrapped_chain(env)[:-1]]}"
                f"{'' if getattr(env, 'spec', None) is not None else ', no spec'}): evaluating would step it and "
                "leave its episode changed under the learner (SB3's Monitor then fails with 'Tried to step environment "
                "that needs reset'). Pass an evaluation env of its own (e.g. gym.make(env_id) with the same "
                "wrappers, or a list of such envs), or an env whose wrappers leave observations unchanged (it is "
                "then evaluated on copies)"
            )
        return [env]
    n_envs = DEFAULT_LOCKSTEP_ENVS if n_envs is None else max(int(n_envs), 1)
    copies = _EVAL_COPIES.setdefault(env, [])
    while len(copies) < n_envs:
        # The wrappers are all transparent (checked above), so the registered env alone behaves the same.
        copies.append(make_registered_env(env.spec))
    return copies[:n_envs]


def evaluate_coverage(
    model_or_policy: PolicyLike,
    env: gym.Env | Sequence[gym.Env],
    adapter: GoalAdapter | None = None,
    goals: np.ndarray | None = None,
    n_rollouts: int = 1,
    deterministic: bool = True,
    seed: int | None = 0,
    max_steps: int | None = None,
    batched: bool | None = None,
    n_envs: int | None = None,
    require_feasible: bool = True,
) -> CoverageResult:
    """Success rate of a policy over a fixed set of goals (Goal GAN's coverage).

    Three ways to run, all giving the same numbers for a deterministic policy:

    - point-mass fast path (default when ``env`` is an unmodified point mass): all goals x rollouts advance
      together through the env's own vectorised dynamics, one ``predict`` call per time step;
    - lockstep: ``len(envs)`` goals at a time, one batched ``predict`` per step. ``env`` may be a sequence of
      identical envs (stepped: they are the caller's evaluation envs); a single env whose wrappers don't touch
      observations is evaluated on copies re-made from its spec (``n_envs``, default 16, cached);
    - one goal at a time on the single env given, if it can't be copied (a flattening wrapper, no spec).

    A single env given is never changed when it can be copied (e.g. ``vec_env.envs[0].env``, the Monitor-wrapped
    env under a curriculum wrapper): it may be a training env in the middle of an episode. One that can't be
    copied is stepped, and refused if it is wrapped in SB3's ``Monitor`` (a training env).

    :param model_or_policy: SB3 model, or callable mapping a batch of observations to a batch of actions
    :param env: the evaluation env, or a sequence of identical envs to run in lockstep
    :param adapter: goal adapter; ``None`` for :func:`~sb3_goalgan.goals.make_adapter` on ``env``
    :param goals: goals to evaluate, shape ``(n, goal_dim)``; ``None`` for ``adapter.feasible_goals()``
    :param n_rollouts: episodes per goal (> 1 only matters for stochastic policies or envs)
    :param deterministic: passed to ``predict``
    :param seed: episode ``k`` (goal-major, then rollout) is reset with ``seed + k``, so each goal's result does not
        depend on the evaluation order; ``None`` leaves the env's RNG alone
    :param max_steps: horizon; ``None`` for the env's time limit (the episode also ends when the env says so)
    :param batched: force (``True``) or forbid (``False``) the point-mass fast path; ``None`` = auto
    :param n_envs: lockstep copies of a single ``env`` outside the fast path; ``None`` = 16 if it can be copied
    :param require_feasible: raise if no goal is feasible (``adapter.is_feasible``): coverage is measured on
        feasible goals, and a grid without one would report a meaningless 0.0. ``False`` for other success
        estimates, e.g. labelling a curriculum's goals, which may all lie outside the feasible set
    :raises ValueError: goals of the wrong shape or not finite; empty goals or no feasible goal when
        ``require_feasible``; a single env that can't be copied and is wrapped in SB3's ``Monitor``
    """
    envs = list(env) if isinstance(env, Sequence) else [env]
    single = not isinstance(env, Sequence)
    if not envs:
        raise ValueError("evaluate_coverage: got an empty sequence of envs")
    if adapter is None:
        from sb3_goalgan.goals import make_adapter

        adapter = make_adapter(envs[0])
    goals = coverage_goals(adapter, goals, _env_label(envs[0]), "evaluate_coverage", require_feasible)
    if n_rollouts < 1:
        raise ValueError(f"n_rollouts must be >= 1, got {n_rollouts}")
    horizon = max_steps if max_steps is not None else episode_horizon(envs[0])

    use_fast = batched if batched is not None else (len(envs) == 1 and _is_plain_point_mass(envs[0]))
    if use_fast:
        if not isinstance(envs[0].unwrapped, PointMassEnv):
            raise ValueError("evaluate_coverage: batched=True needs a point-mass env")
        if horizon is None:
            raise ValueError("evaluate_coverage: the point-mass env has no time limit; pass max_steps")
        success, steps = _rollout_point_mass(
            model_or_policy, envs[0].unwrapped, goals, n_rollouts, deterministic, horizon
        )
    else:
        if single:
            envs = _lockstep_envs(envs[0], n_envs)
        success, steps = _rollout_lockstep(
            model_or_policy, envs, adapter, goals, n_rollouts, deterministic, seed, horizon
        )
    per_goal = success.reshape(len(goals), n_rollouts).mean(axis=1)
    return CoverageResult(
        coverage=float(per_goal.mean()) if len(goals) else 0.0,
        per_goal=per_goal,
        goals=goals,
        env_steps=int(steps),
        n_rollouts=n_rollouts,
    )


def _env_label(env: Any) -> str:
    """The env's registered id or class name, for error messages."""
    from sb3_goalgan.goals import env_name

    try:
        return env_name(env)
    except AttributeError:
        return type(env).__name__


def coverage_goals(
    adapter: GoalAdapter, goals: np.ndarray | None, env_label: str, owner: str, require_feasible: bool = True
) -> np.ndarray:
    """The goals to evaluate, shape ``(n, goal_dim)`` float32: ``goals`` or, if ``None``, the adapter's grid.

    Checked with :func:`~sb3_goalgan.goals.base.check_goals` and, if ``require_feasible``,
    :func:`check_coverage_grid`.
    """
    if goals is None:
        name = f"{type(adapter).__name__}.feasible_goals()"
        goals = check_goals(adapter.feasible_goals(), adapter.goal_dim, name=name, owner=owner)
    else:
        goals = check_goals(goals, adapter.goal_dim, name="goals", owner=owner)
    if require_feasible:
        check_coverage_grid(adapter, goals, env_label, owner)
    return goals


def check_coverage_grid(adapter: GoalAdapter, goals: np.ndarray, env_label: str, owner: str) -> None:
    """Raise ``ValueError`` if the coverage grid ``goals`` is empty or holds no feasible goal of ``adapter``.

    A coverage of 0.0 on such a grid says nothing about the policy; it is an adapter / goal-grid mistake (a wrong
    maze, goals meant for another env), reported here with the env and the adapter named.
    """
    where = f"{owner}: the goal grid of {env_label} ({type(adapter).__name__})"
    if len(goals) == 0:
        raise ValueError(f"{where} is empty: there is no goal to measure coverage on")
    if not np.asarray(adapter.is_feasible(goals)).any():
        raise ValueError(
            f"{where} has no feasible goal ({len(goals)} goals, none feasible according to the adapter): "
            "coverage would always be 0.0; pass goals inside the env's feasible set"
        )


def _rollout_point_mass(
    policy: PolicyLike, env: PointMassEnv, goals: np.ndarray, n_rollouts: int, deterministic: bool, horizon: int
) -> tuple[np.ndarray, int]:
    desired = np.repeat(goals, n_rollouts, axis=0).astype(np.float32)
    pos = np.broadcast_to(env.start, desired.shape).astype(np.float32)
    pos = np.minimum(np.maximum(pos, env.feasible_low), env.feasible_high)
    success = np.zeros(len(desired), dtype=bool)
    steps = 0
    for _ in range(horizon):
        active = ~success
        if not active.any():
            break
        # The whole batch goes through predict (a single forward pass); finished rows simply do not move.
        obs = {"observation": pos.copy(), "achieved_goal": pos.copy(), "desired_goal": desired}
        actions = predict_actions(policy, obs, deterministic).reshape(len(desired), env.n_dims)
        pos = np.where(active[:, None], env.move(pos, actions), pos)
        steps += int(active.sum())
        success |= active & env.is_success(pos, desired)
    return success, steps


def _rollout_lockstep(
    policy: PolicyLike,
    envs: list[gym.Env],
    adapter: GoalAdapter,
    goals: np.ndarray,
    n_rollouts: int,
    deterministic: bool,
    seed: int | None,
    horizon: int | None,
) -> tuple[np.ndarray, int]:
    episodes = np.repeat(goals, n_rollouts, axis=0)
    success = np.zeros(len(episodes), dtype=bool)
    steps = 0
    for start in range(0, len(episodes), len(envs)):
        idx = list(range(start, min(start + len(envs), len(episodes))))
        obs = []
        for env, k in zip(envs, idx):
            o, _ = adapter.reset_to_goal(env, episodes[k], seed=None if seed is None else seed + k)
            obs.append(o)
        active = np.ones(len(idx), dtype=bool)
        t = 0
        while active.any() and (horizon is None or t < horizon):
            actions = predict_actions(policy, _stack(obs), deterministic)
            for j, (env, k) in enumerate(zip(envs, idx)):
                if not active[j]:
                    continue
                o, _, terminated, truncated, info = env.step(actions[j])
                obs[j] = o
                steps += 1
                if _episode_success(adapter, o, info, episodes[k]):
                    success[k] = True
                    active[j] = False
                elif terminated or truncated:
                    active[j] = False
            t += 1
    return success, steps


def _episode_success(adapter: GoalAdapter, obs: Any, info: dict[str, Any], goal: np.ndarray) -> bool:
    if isinstance(obs, dict) and "achieved_goal" in obs:
        # The adapter's own criterion (<= epsilon), the same for every env family.
        return bool(adapter.success(obs["achieved_goal"], goal))
    # Observation flattened by a wrapper: fall back on the env's own flag.
    return bool(info.get("is_success", info.get("success", False)))


class CoverageEvalCallback(BaseCallback):
    """Evaluates coverage every ``eval_freq`` environment steps of training.

    Logs ``eval/coverage`` to the SB3 logger, appends ``method,env,seed,env_steps,coverage`` rows to ``log_path``
    (the project's shared results CSV; header written when the file is new), and keeps the latest result in
    :attr:`last_result` (per-goal map for :func:`sb3_goalgan.plotting.plot_goal_space`) and all points in
    :attr:`history`.

    :param eval_env: evaluation env (not the training env: evaluation resets it), or a sequence of copies
    :param eval_freq: evaluate whenever the model's ``num_timesteps`` (summed over its envs) crosses a multiple of it
    :param n_rollouts: episodes per goal
    :param log_path: CSV file to append to; ``None`` to skip
    :param method: value of the ``method`` column (e.g. ``"goalgan"``, ``"uniform"``)
    :param env_id: value of the ``env`` column; ``None`` for the eval env's id
    :param seed: value of the ``seed`` column; ``None`` for the model's ``seed``
    :param adapter: goal adapter; ``None`` for ``make_adapter(eval_env)``
    :param goals: goals to evaluate; ``None`` for ``adapter.feasible_goals()``
    :param deterministic: evaluate the deterministic policy
    :param eval_seed: ``seed`` of :func:`evaluate_coverage` (episode resets)
    :param eval_at_start: also evaluate before the first step (the curve's point at 0 steps)
    :param eval_at_end: also evaluate at the end of training if the last evaluation was earlier
    :param verbose: 1 prints each coverage
    """

    def __init__(
        self,
        eval_env: gym.Env | Sequence[gym.Env],
        eval_freq: int,
        n_rollouts: int = 1,
        log_path: str | os.PathLike[str] | None = None,
        method: str = "goalgan",
        env_id: str | None = None,
        seed: int | None = None,
        adapter: GoalAdapter | None = None,
        goals: np.ndarray | None = None,
        deterministic: bool = True,
        eval_seed: int | None = 0,
        eval_at_start: bool = True,
        eval_at_end: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        if eval_freq < 1:
            raise ValueError(f"eval_freq must be >= 1, got {eval_freq}")
        self.eval_env = eval_env
        first_env = eval_env[0] if isinstance(eval_env, Sequence) else eval_env
        if adapter is None:
            from sb3_goalgan.goals import make_adapter

            adapter = make_adapter(first_env)
        if env_id is None:
            from sb3_goalgan.goals import env_name

            env_id = env_name(first_env)
        self.adapter = adapter
        # Checked now rather than at the first evaluation, possibly hours into training.
        self.goals = coverage_goals(adapter, goals, env_id, "CoverageEvalCallback")
        self.eval_freq = int(eval_freq)
        self.n_rollouts = int(n_rollouts)
        self.log_path = None if log_path is None else os.fspath(log_path)
        self.method = method
        self.env_id = env_id
        self.seed = seed
        self.deterministic = deterministic
        self.eval_seed = eval_seed
        self.eval_at_start = eval_at_start
        self.eval_at_end = eval_at_end
        self.last_result: CoverageResult | None = None
        self.history: list[tuple[int, float]] = []
        self._next_eval = self.eval_freq
        self._last_eval_step = -1

    def _init_callback(self) -> None:
        if self.seed is None:
            self.seed = getattr(self.model, "seed", None)
        # Resume-safe: continue from the model's current step count.
        self._next_eval = (self.model.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def _on_training_start(self) -> None:
        if self.eval_at_start and self.num_timesteps == 0:
            self.evaluate()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval:
            self.evaluate()
            while self._next_eval <= self.num_timesteps:
                self._next_eval += self.eval_freq
        return True

    def _on_training_end(self) -> None:
        if self.eval_at_end and self._last_eval_step != self.num_timesteps:
            self.evaluate()

    def evaluate(self) -> CoverageResult:
        """Run one coverage evaluation now, log it and append it to the CSV."""
        result = evaluate_coverage(
            self.model,
            self.eval_env,
            adapter=self.adapter,
            goals=self.goals,
            n_rollouts=self.n_rollouts,
            deterministic=self.deterministic,
            seed=self.eval_seed,
        )
        self.last_result = result
        self._last_eval_step = self.num_timesteps
        self.history.append((self.num_timesteps, result.coverage))
        self.logger.record("eval/coverage", result.coverage)
        if self.log_path is not None:
            append_row(self.log_path, {"method": self.method, "env": self.env_id or "", "seed": self.seed,
                                       "env_steps": self.num_timesteps, "coverage": result.coverage}, "coverage")
        if self.verbose >= 1:
            print(f"Coverage at {self.num_timesteps} steps: {result.coverage:.3f} ({len(result.goals)} goals)")
        return result


__all__ = [
    "CoverageResult",
    "CoverageEvalCallback",
    "evaluate_coverage",
    "check_coverage_grid",
    "predict_actions",
    "episode_horizon",
]
