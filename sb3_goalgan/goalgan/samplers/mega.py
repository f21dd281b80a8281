"""MEGA, Maximum Entropy Gain Exploration (Pitis, Chan, Zhao, Stadie, Ba, ICML 2020): a modern baseline.

MEGA sets as behaviour goals the *achieved goals of lowest density*: goals the agent has already reached (so they are
achievable) but rarely, at the frontier of its achieved-goal distribution. Pursuing them and exploring from there
increases the entropy of that distribution (Sec. 4 of the paper). A Gaussian kernel density estimate is fitted to
achieved goals from the learner's experience; candidates, also achieved goals, are scored by it; the learner's critic
removes candidates it rates unreachable from the start state (Sec. 5, "we use the Q-function to eliminate goals").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_goalgan.goalgan.samplers.base import GoalSampler, register_sampler


def gaussian_kde_log_density(points: np.ndarray, samples: np.ndarray, bandwidth: float) -> np.ndarray:
    """Log density at ``points`` of the Gaussian kernel density estimate of ``samples`` (isotropic, ``bandwidth``).

    :param points: where to evaluate, shape ``(n, d)``
    :param samples: the kernel centres, shape ``(m, d)``, ``m >= 1``
    :param bandwidth: the kernels' standard deviation
    :return: shape ``(n,)``
    """
    points = np.asarray(points, dtype=np.float64)
    samples = np.asarray(samples, dtype=np.float64)
    m, d = samples.shape
    log_norm = -np.log(m) - 0.5 * d * np.log(2.0 * np.pi * bandwidth**2)
    s_sq = (samples**2).sum(axis=1)
    out = np.empty(len(points))
    chunk = max(1, 2_000_000 // max(m, 1))  # keeps the (chunk, m) distance block small
    for i in range(0, len(points), chunk):
        p = points[i : i + chunk]
        sq = np.maximum((p**2).sum(axis=1)[:, None] + s_sq[None] - 2.0 * p @ samples.T, 0.0)
        logits = -0.5 * sq / bandwidth**2
        top = logits.max(axis=1)
        out[i : i + chunk] = top + np.log(np.exp(logits - top[:, None]).sum(axis=1)) + log_norm
    return out


def select_low_density(
    log_density: np.ndarray,
    n: int,
    values: np.ndarray | None = None,
    value_cutoff: float | None = None,
    value_quantile: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the ``n`` lowest-density candidates among those the critic rates reachable.

    A candidate is kept if its value is ``>= value_cutoff`` (when set) and ``>=`` the ``value_quantile`` quantile of
    all candidates' values (when > 0). If fewer than ``n`` are kept, the dropped ones follow, highest value first
    (as in mrl, where an unreachable candidate is chosen only when none is reachable, the most reachable one). If
    there are fewer than ``n`` candidates, the chosen ones repeat.

    :param log_density: the candidates' log densities, shape ``(k,)``
    :param n: how many to choose
    :param values: the critic's value of each candidate from the start state, shape ``(k,)``; None: no cutoff
    :param value_cutoff: absolute value threshold (the learner's return units)
    :param value_quantile: relative threshold, in [0, 1)
    :return: the chosen indices, shape ``(n,)``, and the boolean mask of kept candidates, shape ``(k,)``
    """
    k = len(log_density)
    keep = np.ones(k, dtype=bool)
    if values is not None and k:
        values = np.asarray(values, dtype=np.float64)
        if value_cutoff is not None:
            keep &= values >= value_cutoff
        if value_quantile > 0:
            keep &= values >= np.quantile(values, value_quantile)
    kept = np.flatnonzero(keep)
    order = kept[np.argsort(log_density[kept], kind="stable")]
    if len(order) < n and values is not None:
        dropped = np.flatnonzero(~keep)
        order = np.concatenate([order, dropped[np.argsort(-values[dropped], kind="stable")]])
    if len(order) == 0:
        return order.astype(np.int64), keep
    return np.resize(order, n).astype(np.int64), keep


@register_sampler
class MegaSampler(GoalSampler):
    """MEGA (Pitis et al., ICML 2020): each goal set is the ``n`` achieved goals of lowest estimated density.

    Every outer iteration:

    1. *achieved goals*: off-policy learners' replay buffer (``model.replay_buffer.observations["achieved_goal"]``,
       every step the learner stored); on-policy learners, which keep no replay buffer, use a bank of achieved
       goals of their own rollouts: each outer iteration adds the achieved goals of the learner's last rollout
       (``model.rollout_buffer``, still full at the callback's rollout end), first in first out,
       ``bank_size`` at most. The bank also holds the achieved goals of ``init_episodes`` episodes of the untrained
       policy (env steps counted, as Goal GAN's initial fit, Sec. 4.3), which give the first goal set, while the
       replay buffer is still empty. The wrapper's episode records hold desired goals, not achieved ones: they are
       not used. With no achieved goal at all (``init_episodes=0``), the first set is uniform in the goal box;
    2. *density*: a Gaussian KDE with bandwidth ``bandwidth`` fitted to ``kde_samples`` achieved goals
       drawn with replacement, standardised by their mean and standard deviation (mrl's ``RawKernelDensity``: the
       bandwidth is relative to the achieved goals' spread, so one value suits every goal space);
    3. *candidates*: ``n_candidates`` achieved goals drawn without replacement (as many as there are, if
       fewer), scored by the KDE;
    4. *value cutoff*: the critic's value of each candidate from a start state of the label env (a fresh reset:
       no env step): ``min_i Q_i(s0, pi(s0, g), g)`` with the deterministic action for actor-critic off-policy
       learners (SAC, TD3; TQC: the quantiles' mean), ``V(s0, g)`` for on-policy actor-critics (PPO, TRPO); a
       learner with neither (DQN) gets no cutoff. Candidates below ``value_cutoff`` or the
       ``value_quantile`` quantile of the candidates' values are dropped (used only if too few remain);
    5. *selection*: the ``n`` lowest-density remaining candidates, clipped to the goal box. mrl takes the argmin
       of density per env and episode; here the callback sets one goal set per iteration and every episode draws a
       goal from it uniformly, so the ``n`` lowest-density candidates make every episode's goal one of the rarest
       reachable ones, deterministically. Sampling in proportion to inverse density (mrl's ``randomize``) would
       mostly return the bulk of the achieved-goal distribution when ``n`` is large, which MEGA is designed to avoid.

    Not included: mrl's "go explore". Once the behaviour goal is reached, mrl makes random actions more likely with
    every further step (``go_eexplore``). That is exploration in the learner's action sampling: the random action
    must be the one stored in the replay buffer. A goal sampler, or the wrapper that resets episodes to its goals,
    cannot do that, because SB3 stores the action it chose. It also needs episodes that go on after the goal is
    reached; the benchmarks' maze episodes end there.

    Logged: ``curriculum/mega_log_density_mean`` (chosen goals), ``curriculum/mega_candidate_log_density_mean``,
    ``curriculum/mega_value_kept_fraction`` (candidates that passed the cutoff; NaN without a critic) and
    ``curriculum/mega_achieved_goals`` (how many achieved goals the density is estimated from).

    :param n_candidates: achieved goals drawn as candidates each outer iteration, of which the ``n_goals`` of lowest
        density are chosen (mrl: 500 per env and episode); at least ``n_goals``
    :param kde_samples: achieved goals the Gaussian kernel density estimate is fitted to (mrl: 10000)
    :param bandwidth: the KDE's bandwidth on achieved goals standardised by their mean and standard deviation
        (mrl: 0.1)
    :param value_cutoff: candidates whose critic value from the start state is below this are dropped as
        unreachable (mrl's ``cutoff``, here fixed, in the learner's return units); None: no absolute cutoff
    :param value_quantile: candidates whose critic value is below this quantile of the candidates' values are
        dropped too (a cutoff that needs no knowledge of the reward scale); 0: none
    :param init_episodes: episodes of the untrained policy whose achieved goals give the first goal set (env steps
        counted); 0: the first set is uniform in the goal box
    """

    name = "mega"
    #: Capacity of the on-policy achieved-goal bank (first in, first out).
    bank_size: int = 100_000

    def __init__(
        self,
        n_candidates: int = 500,
        kde_samples: int = 10_000,
        bandwidth: float = 0.1,
        value_cutoff: float | None = None,
        value_quantile: float = 0.25,
        init_episodes: int = 10,
    ):
        super().__init__()
        if n_candidates < 1 or kde_samples < 1 or not bandwidth > 0:
            raise ValueError(f"method 'mega' needs n_candidates >= 1, kde_samples >= 1 and bandwidth > 0, got "
                             f"{n_candidates}, {kde_samples} and {bandwidth}")
        if not 0.0 <= value_quantile < 1.0:
            raise ValueError(f"method 'mega': value_quantile must be in [0, 1), got {value_quantile}")
        if init_episodes < 0:
            raise ValueError(f"method 'mega': init_episodes must be >= 0, got {init_episodes}")
        self.n_candidates = int(n_candidates)
        self.kde_samples = int(kde_samples)
        self.bandwidth = float(bandwidth)
        self.value_cutoff = None if value_cutoff is None else float(value_cutoff)
        self.value_quantile = float(value_quantile)
        self.init_episodes = int(init_episodes)
        self.bank: np.ndarray | None = None

    def check(self, n_goals: int) -> None:
        if self.n_candidates < n_goals:
            raise ValueError(f"method 'mega' chooses n_goals={n_goals} of n_candidates={self.n_candidates} "
                             "candidates: need n_candidates >= n_goals")

    # -- achieved goals ---------------------------------------------------------------------------------------------
    def setup(self) -> None:
        ctx = self.context
        if self.bank is None:
            self.bank = np.zeros((0, ctx.adapter.goal_dim), dtype=np.float32)
        model = ctx.model
        buffer = getattr(model, "replay_buffer", None)
        if buffer is None:
            buffer = getattr(model, "rollout_buffer", None)
        if buffer is None:
            raise ValueError(
                f"method 'mega' reads achieved goals from the learner's replay or rollout buffer: "
                f"{type(model).__name__} has neither"
            )
        observations = getattr(buffer, "observations", None)
        if not isinstance(observations, dict) or "achieved_goal" not in observations:
            raise ValueError(
                f"method 'mega' needs the achieved goals in {type(model).__name__}'s {type(buffer).__name__}: "
                "a Dict observation space with an 'achieved_goal' key (MultiInputPolicy on the goal env)"
            )

    def _replay_buffer(self) -> Any | None:
        """The learner's replay buffer when it holds a transition, else None."""
        buffer = getattr(self.context.model, "replay_buffer", None)
        if buffer is None or (not buffer.full and buffer.pos == 0):
            return None
        return buffer

    def _add_to_bank(self, achieved: np.ndarray) -> None:
        assert self.bank is not None
        achieved = np.asarray(achieved, dtype=np.float32).reshape(-1, self.context.adapter.goal_dim)
        self.bank = np.concatenate([self.bank, achieved])[-self.bank_size :]

    def _draw(self, k: int, replace: bool) -> np.ndarray:
        """``k`` achieved goals (fewer, without replacement, if there are fewer), from the replay buffer or the bank."""
        ctx = self.context
        buffer = self._replay_buffer()
        if buffer is None:
            assert self.bank is not None
            total = len(self.bank)
        else:
            rows = buffer.buffer_size if buffer.full else buffer.pos
            total = rows * buffer.n_envs
        if total == 0:
            return np.zeros((0, ctx.adapter.goal_dim), dtype=np.float32)
        idx = ctx.rng.integers(total, size=k) if replace else ctx.rng.choice(total, size=min(k, total), replace=False)
        if buffer is None:
            return self.bank[idx]
        return buffer.observations["achieved_goal"][idx // buffer.n_envs, idx % buffer.n_envs].reshape(len(idx), -1)

    def n_achieved(self) -> int:
        """How many achieved goals the density is estimated from."""
        buffer = self._replay_buffer()
        if buffer is None:
            assert self.bank is not None
            return len(self.bank)
        return (buffer.buffer_size if buffer.full else buffer.pos) * buffer.n_envs

    def initialise(self) -> None:
        ctx = self.context
        if self.init_episodes > 0:
            self._add_to_bank(ctx.achieved_goals(self.init_episodes))

    def update(self, goals: np.ndarray, labels: np.ndarray) -> dict[str, float]:
        """On-policy learners: add the achieved goals of the last rollout to the bank (once per outer iteration)."""
        model = self.context.model
        rollout = getattr(model, "rollout_buffer", None)
        if getattr(model, "replay_buffer", None) is None and rollout is not None and rollout.full:
            achieved = np.asarray(rollout.observations["achieved_goal"], dtype=np.float32)
            vec_normalize = model.get_vec_normalize_env()
            if vec_normalize is not None and vec_normalize.norm_obs and "achieved_goal" in (vec_normalize.norm_obs_keys
                                                                                           or []):
                # The rollout buffer stores normalised observations; the replay buffer, the original ones.
                achieved = vec_normalize._unnormalize_obs(achieved, vec_normalize.obs_rms["achieved_goal"])
            self._add_to_bank(achieved)
        return super().update(goals, labels)

    # -- scoring ----------------------------------------------------------------------------------------------------
    def log_density(self, points: np.ndarray, kde_samples: np.ndarray) -> np.ndarray:
        """Log density of ``points`` under the KDE of ``kde_samples``, both standardised by ``kde_samples``' mean
        and standard deviation (+ 1e-4, as mrl)."""
        mean = kde_samples.mean(axis=0)
        std = kde_samples.std(axis=0) + 1e-4
        return gaussian_kde_log_density((points - mean) / std, (kde_samples - mean) / std, self.bandwidth)

    def goal_values(self, goals: np.ndarray) -> np.ndarray | None:
        """The critic's value of pursuing each goal from a start state of the label env (a reset, no env step):
        the context's ``goal_values``."""
        return self.context.goal_values(goals)

    def sample(self, n: int) -> np.ndarray:
        ctx = self.context
        kde_samples = self._draw(self.kde_samples, replace=True)
        ctx.record("curriculum/mega_achieved_goals", self.n_achieved())
        if len(kde_samples) == 0:  # nothing achieved yet (init_episodes=0 and an empty buffer)
            return ctx.adapter.sample_uniform(ctx.rng, n)
        candidates = self._draw(self.n_candidates, replace=False).astype(np.float64)
        log_density = self.log_density(candidates, kde_samples.astype(np.float64))
        use_cutoff = self.value_cutoff is not None or self.value_quantile > 0
        values = self.goal_values(candidates.astype(np.float32)) if use_cutoff else None
        chosen, keep = select_low_density(log_density, n, values, self.value_cutoff, self.value_quantile)
        ctx.record("curriculum/mega_log_density_mean", float(log_density[chosen].mean()))
        ctx.record("curriculum/mega_candidate_log_density_mean", float(log_density.mean()))
        ctx.record("curriculum/mega_value_kept_fraction", float(keep.mean()) if values is not None else np.nan)
        goals = np.clip(candidates[chosen], ctx.adapter.goal_low, ctx.adapter.goal_high)
        return goals.astype(np.float32)

    # -- persistence ------------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The on-policy achieved-goal bank (the replay buffer is the learner's, saved with it)."""
        return {"bank": None if self.bank is None else self.bank.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("bank") is not None:
            self.bank = np.asarray(state["bank"], dtype=np.float32)
