"""Success probabilities from the learner's critic, at no env step (``GoalGANCallback(label_source="critic")``).

The kernel success model (:mod:`~sb3_goalgan.goalgan.success_model`) knows only the goals the training episodes
were sent to: in a long maze an outer iteration of 10k steps holds some 13 episodes for a set of 200 goals, so most
goals are rated from the prior or from a few neighbours, and almost every goal comes out GOID. An off-policy HER
learner's critic has been trained on every achieved goal of every stored transition, so its value of pursuing a goal
from the start state, ``Q(s0, pi(s0, g), g)`` (``V(s0, g)`` for on-policy learners), is an estimate for every goal.
It is not a probability: with the sparse -1 / 0 reward it is about ``-(1 - gamma^T) / (1 - gamma)`` for a goal ``T``
steps away, and its scale changes as the critic learns. So it is mapped to one by a logistic fit on the episodes'
outcomes, refitted every outer iteration with the current critic (Platt, "Probabilistic outputs for support vector
machines", 1999: a sigmoid of the score, fitted by maximum likelihood with the smoothed targets
``(N+ + 1) / (N+ + 2)`` and ``1 / (N- + 2)``, which keeps the fit finite when every outcome is a success).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_goalgan.goals.coverage import model_obs


def has_critic(model: BaseAlgorithm) -> bool:
    """Whether :func:`start_state_values` can score goals with ``model``: an actor-critic off-policy learner (SAC,
    TD3, TQC: ``policy.critic``) or an on-policy one (PPO, TRPO: ``policy.predict_values``)."""
    return getattr(model.policy, "critic", None) is not None or hasattr(model.policy, "predict_values")


def start_state_values(model: BaseAlgorithm, env: gym.Env, goals: np.ndarray, seed: int) -> np.ndarray | None:
    """The critic's value of pursuing each goal from a start state of ``env`` (one reset, no env step):
    ``min_i Q_i(s0, pi(s0, g), g)`` with the deterministic action for off-policy actor-critics (TQC: the quantiles'
    mean), ``V(s0, g)`` for on-policy ones, None for a learner with neither (DQN).

    :param env: a goal env whose reset gives the start state (its desired goal is replaced by each of ``goals``)
    :param seed: the reset's seed
    """
    policy = model.policy
    critic = getattr(policy, "critic", None)
    if not has_critic(model):
        return None
    start, _ = env.reset(seed=seed)
    obs = {key: np.repeat(np.asarray(value)[None], len(goals), axis=0) for key, value in start.items()}
    obs["desired_goal"] = np.asarray(goals, dtype=obs["desired_goal"].dtype)
    obs = model_obs(model, obs)
    with th.no_grad():
        obs_tensor, _ = policy.obs_to_tensor(obs)
        if critic is not None:
            actions = policy._predict(obs_tensor, deterministic=True)
            q = critic(obs_tensor, actions)
            if isinstance(q, (tuple, list)):  # SAC / TD3: one (batch, 1) tensor per critic
                value = th.cat(list(q), dim=1).min(dim=1).values
            else:  # TQC: (batch, n_critics, n_quantiles)
                value = q.reshape(len(goals), q.shape[1], -1).mean(dim=2).min(dim=1).values
        else:
            value = policy.predict_values(obs_tensor).reshape(-1)
    return value.cpu().numpy().astype(np.float64)


class PlattCalibration:
    """``p = sigmoid(a * (v - mean) / std + b)``: a success probability from a critic value ``v``, fitted by
    weighted logistic regression (Newton's method) on observed outcomes with Platt's smoothed targets.

    The slope is kept >= 0: a higher value never means a lower success probability (a negative fitted slope is
    noise, e.g. early, when the critic is still flat; the fit then falls back to the base rate).

    :param ridge: L2 penalty on the slope and intercept (keeps Newton's steps finite on separable data)
    :param max_iter: Newton steps per fit
    """

    def __init__(self, ridge: float = 1e-3, max_iter: int = 50):
        if ridge < 0 or max_iter < 1:
            raise ValueError(f"PlattCalibration: need ridge >= 0 and max_iter >= 1, got {ridge} and {max_iter}")
        self.ridge = float(ridge)
        self.max_iter = int(max_iter)
        self.mean, self.std = 0.0, 1.0
        self.slope, self.intercept = 0.0, 0.0  # sigmoid(0) = 0.5 before any fit: undecided, as the kernel's prior
        self.n_fitted = 0  # outcomes behind the current fit

    def fit(self, values: np.ndarray, successes: np.ndarray, weights: np.ndarray | None = None) -> PlattCalibration:
        """Fit to outcomes ``successes`` (0/1 or rates) of goals with critic values ``values``, ``weights`` attempts
        behind each (default 1). Nothing to fit (no outcome) keeps the previous fit."""
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        y = np.clip(np.asarray(successes, dtype=np.float64).reshape(-1), 0.0, 1.0)
        w = np.ones_like(v) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
        if not len(v) == len(y) == len(w):
            raise ValueError(f"PlattCalibration.fit: {len(v)} values, {len(y)} successes and {len(w)} weights")
        keep = np.isfinite(v) & np.isfinite(y) & (w > 0)
        v, y, w = v[keep], y[keep], w[keep]
        if len(v) == 0:
            return self
        n_pos, n_neg = float((w * y).sum()), float((w * (1 - y)).sum())
        # Platt's targets: the outcomes pulled towards 1/2 by one pseudo-attempt of each kind.
        target = y * (n_pos + 1) / (n_pos + 2) + (1 - y) / (n_neg + 2)
        self.mean, self.std = float(v.mean()), float(v.std()) or 1.0
        x = np.stack([(v - self.mean) / self.std, np.ones_like(v)], axis=1)
        theta = np.array([0.0, np.log((n_pos + 1) / (n_neg + 1))])  # start at the base rate
        for _ in range(self.max_iter):
            p = _sigmoid(x @ theta)
            grad = x.T @ (w * (p - target)) + self.ridge * theta
            hess = (x * (w * p * (1 - p))[:, None]).T @ x + self.ridge * np.eye(2)
            step = np.linalg.solve(hess, grad)
            theta -= step
            if np.abs(step).max() < 1e-8:
                break
        if theta[0] < 0:  # a falling calibration is noise: use the (smoothed) base rate
            theta = np.array([0.0, np.log((n_pos + 1) / (n_neg + 1))])
        self.slope, self.intercept = float(theta[0]), float(theta[1])
        self.n_fitted = int(len(v))
        return self

    def predict(self, values: np.ndarray) -> np.ndarray:
        """Success probability per critic value."""
        v = np.asarray(values, dtype=np.float64)
        return _sigmoid(self.slope * (v - self.mean) / self.std + self.intercept)

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "std": self.std, "slope": self.slope, "intercept": self.intercept,
                "n_fitted": self.n_fitted}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mean, self.std = float(state["mean"]), float(state["std"])
        self.slope, self.intercept = float(state["slope"]), float(state["intercept"])
        self.n_fitted = int(state.get("n_fitted", 0))


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))  # = 1 / (1 + exp(-z)), without overflow
