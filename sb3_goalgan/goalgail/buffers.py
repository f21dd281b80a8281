"""Hindsight replay of agent episodes *and* demonstration episodes, for goalGAIL.

Ding, Florensa, Phielipp, Abbeel, "Goal-conditioned Imitation Learning", NeurIPS 2019
(https://arxiv.org/abs/1906.05838), Section 4.2 "expert relabelling": a demonstration that reached
``g'`` is also a demonstration for every goal it achieved later on, so demonstrations are relabelled
with their own future achieved goals exactly as HER relabels agent transitions.
"""

from __future__ import annotations

import copy
import os
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.her.goal_selection_strategy import GoalSelectionStrategy
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_goalgan.common.finite import check_finite_values, maybe_all_finite
from sb3_goalgan.demos.dataset import Demonstrations

RELABEL_DONE_MODES = ("stored", "success")


class GoalTransitionBatch(NamedTuple):
    """Transitions for the discriminator: no reward, no done (neither is an input of D(s, a, g) / D(s, s', g)).

    ``observations["desired_goal"]`` (= ``next_observations["desired_goal"]``) is the possibly relabelled goal.
    ``actions`` is None for state-only demonstrations.
    """

    observations: dict[str, th.Tensor]
    next_observations: dict[str, th.Tensor]
    actions: th.Tensor | None


class _Gathered(NamedTuple):
    """Numpy arrays of one sampled batch, before the reward call, normalisation and the torch conversion."""

    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    actions: np.ndarray | None
    rewards: np.ndarray  # stored rewards (agent, real part); to be overwritten where ``needs_reward``
    dones: np.ndarray
    needs_reward: slice  # rows whose reward must be recomputed for their (new) goal
    infos: list[dict[str, Any]]  # one info per row of ``needs_reward``


def as_demonstrations(demonstrations: Demonstrations | str | os.PathLike | None) -> Demonstrations | None:
    """Accept a :class:`Demonstrations`, a path to its ``.npz`` file, or None."""
    if demonstrations is None or isinstance(demonstrations, Demonstrations):
        return demonstrations
    if isinstance(demonstrations, (str, os.PathLike)):
        return Demonstrations.load(demonstrations)
    raise TypeError(
        f"demonstrations must be a Demonstrations, a path to a .npz file or None, got {type(demonstrations).__name__}"
    )


class DemoHerReplayBuffer(HerReplayBuffer):
    """HER replay buffer that also holds demonstration episodes and relabels both (goalGAIL, Ding et al. 2019).

    Agent episodes are stored and relabelled exactly as SB3's :class:`HerReplayBuffer` does (same random draws,
    same row order: real transitions first, then the relabelled ones), so without demonstrations this buffer
    samples the very batches ``HerReplayBuffer`` samples for the same seed. Demonstration episodes are kept
    separately (they are never overwritten) and appended to every batch returned by :meth:`sample`.

    Goals are only ever taken from the same episode and never across the wrap-around of the circular buffer:
    agent episodes being overwritten are invalidated by ``HerReplayBuffer.add`` and unfinished ones are not
    sampled; demonstration goals come from the flat demo arrays between the transition and its episode's last
    observation.

    Rewards of relabelled transitions (agent and demonstrations) are recomputed with the env's
    ``compute_reward`` in **one** ``env_method`` call per :meth:`sample` (agent rows and demo rows together),
    since with a ``SubprocVecEnv`` every call is a round trip.

    Two attributes connect the buffer to a goalGAIL learner (set by :class:`~sb3_goalgan.goalgail.GoalGAILMixin`,
    not constructor arguments): ``sample_hook``, a callable that every batch returned by :meth:`sample` goes
    through (the learner's discriminator reward, and its behaviour-cloning rows; not pickled), and
    ``batch_size_includes_demos``: if True, ``sample(n)`` returns ``n`` rows in all, ``n - n_demo_samples`` of them
    agent rows, so that an SB3 ``train`` asked for ``batch_size`` rows gets that many (TQC reshapes with it).

    :param buffer_size: Max number of agent transitions (per env) in the buffer
    :param observation_space: Dict observation space with ``observation``, ``achieved_goal``, ``desired_goal``
    :param action_space: Box action space
    :param env: The training VecEnv (its first env's ``compute_reward`` is used)
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Not supported by HER (kept for the SB3 signature)
    :param handle_timeout_termination: Treat time-limit truncations as non-terminal (SB3 semantics)
    :param n_sampled_goal: Virtual transitions per real agent transition; the agent relabelling probability is
        ``p = 1 - 1 / (n_sampled_goal + 1)`` (4 gives SB3's and the paper's 0.8; 0 disables agent relabelling,
        the ``gail`` mode of goalGAIL)
    :param goal_selection_strategy: HER strategy for agent transitions (``future``, ``final`` or ``episode``)
    :param copy_info_dict: Store the info dicts and pass them to ``compute_reward`` (demo rows get ``{}``)
    :param demonstrations: Demonstration episodes (a :class:`Demonstrations` or the path of its ``.npz``), or None
    :param demo_batch_size: Demonstration transitions appended to each :meth:`sample` batch (the original
        goalGAIL used 96 next to 256 agent transitions). Only used when the demonstrations have actions
        (state-only demos cannot enter the critic update; they still feed :meth:`sample_discriminator`).
        Demonstrations are sampled with replacement; more than there are demonstration transitions gives a warning
    :param demo_relabel_prob: Share of the demonstration rows relabelled with a future achieved goal of the
        same demo episode ("expert relabelling", Sec. 4.2; 0.8 as in the original code, 1 allowed)
    :param relabel_done: Done flag of relabelled transitions. ``"stored"`` (SB3's behaviour): keep the stored
        done of agent transitions, and use 0 for demonstrations (the demo format stores no termination; for
        Fetch envs, which only truncate, this is exact). ``"success"``: done = 1 where the recomputed reward
        shows success for the new goal (``reward >= success_reward``) and 0 otherwise, applied to relabelled
        agent rows and to all demonstration rows: the consistent choice for envs that terminate on success
        (e.g. a non-continuing PointMaze), where a stored done belongs to the *original* goal
    :param success_reward: With ``relabel_done="success"``: the smallest reward that means success
        (Fetch sparse: 0, PointMaze sparse: 1)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        env: VecEnv,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_sampled_goal: int = 4,
        goal_selection_strategy: GoalSelectionStrategy | str = "future",
        copy_info_dict: bool = False,
        demonstrations: Demonstrations | str | os.PathLike | None = None,
        demo_batch_size: int = 96,
        demo_relabel_prob: float = 0.8,
        relabel_done: str = "stored",
        success_reward: float = 0.0,
    ):
        if not isinstance(observation_space, spaces.Dict) or not {
            "observation",
            "achieved_goal",
            "desired_goal",
        } <= set(observation_space.spaces):
            raise ValueError(
                "DemoHerReplayBuffer needs a Dict observation space with 'observation', 'achieved_goal' and "
                f"'desired_goal' keys, got {observation_space}"
            )
        if n_sampled_goal < 0:
            raise ValueError(f"n_sampled_goal must be >= 0, got {n_sampled_goal}")
        if demo_batch_size < 0:
            raise ValueError(f"demo_batch_size must be >= 0, got {demo_batch_size}")
        if not 0.0 <= demo_relabel_prob <= 1.0:
            raise ValueError(f"demo_relabel_prob must be in [0, 1], got {demo_relabel_prob}")
        if relabel_done not in RELABEL_DONE_MODES:
            raise ValueError(f"relabel_done must be one of {RELABEL_DONE_MODES}, got {relabel_done!r}")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            env,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
            n_sampled_goal=n_sampled_goal,
            goal_selection_strategy=goal_selection_strategy,
            copy_info_dict=copy_info_dict,
        )
        self.demo_batch_size = demo_batch_size
        self.demo_relabel_prob = demo_relabel_prob
        self.relabel_done = relabel_done
        self.sample_hook: Callable[[DictReplayBufferSamples], DictReplayBufferSamples] | None = None
        self.batch_size_includes_demos = False
        self.success_reward = success_reward
        self.demonstrations: Demonstrations | None = None
        self.set_demonstrations(demonstrations)
        #: Calls of :meth:`add` so far (vec-env steps stored), named by the non-finite check.
        self.n_adds = 0
        self._check_obs = True  # the next add's obs is a reset observation (not a checked next_obs)
        # Flat indices of the sampleable agent transitions (ep_length > 0), cached: SB3 rescans the whole
        # (buffer_size, n_envs) array on every sample, which dominates sampling for a 1e6 buffer.
        self._valid_indices: np.ndarray | None = None

    def __getstate__(self) -> dict[str, Any]:
        # The sample hook is a method of the model (not pickled with the buffer; the model sets it again).
        state = super().__getstate__()
        state["sample_hook"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        # (buffers pickled before these attributes existed)
        super().__setstate__({"sample_hook": None, "batch_size_includes_demos": False, "n_adds": 0, "_check_obs": True,
                              **state})

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """SB3's ``add``, refusing non-finite observations and rewards.

        :raises NonFiniteError: naming the key (e.g. ``next_obs['achieved_goal']``, ``reward``), the env index and
            the step (the count of ``add`` calls of this buffer): stored, a NaN reaches the critic's targets and
            turns every weight into NaN within a few gradient steps
        """
        # Checked where they come from the env: the reward and next_obs every step, obs only when it is not the
        # previous step's next_obs (the first add, and after an episode ended: a reset observation). One sum per
        # array on the fast path; the message is built only when one fails.
        check_obs = self._check_obs
        self._check_obs = bool(np.any(done))
        if not (maybe_all_finite((reward, *next_obs.values())) and (not check_obs or maybe_all_finite(obs.values()))):
            values: dict[str, Any] = {"reward": reward}
            values.update({f"obs[{key!r}]": value for key, value in obs.items()})
            values.update({f"next_obs[{key!r}]": value for key, value in next_obs.items()})
            check_finite_values(type(self).__name__ + ".add", f"step {self.n_adds} (buffer row {self.pos})", values,
                                per_env=True)
        self.n_adds += 1
        # ep_length changes only when an episode ends, or when an old episode is overwritten (full buffer).
        if self.full or np.any(done):
            self._valid_indices = None
        super().add(obs, next_obs, action, reward, done, infos)

    def _compute_episode_length(self, env_idx: int) -> None:
        # Also reached through truncate_last_trajectory (load_replay_buffer).
        self._valid_indices = None
        super()._compute_episode_length(env_idx)

    def reset(self) -> None:
        """Empty the agent part of the buffer (the demonstrations stay): afterwards it samples as a fresh buffer.

        SB3's ``reset`` only rewinds ``pos`` / ``full``: the episode bookkeeping (``ep_start``, ``ep_length``,
        the current episodes' starts) and the cache of sampleable rows kept describing the old episodes, so that
        after ``reset()`` + ``add()`` the new episodes got wrong starts ("future": ``ValueError: low >= high``,
        "final" / "episode": goals from the wrong rows) and the old rows stayed sampleable.
        """
        super().reset()
        self.ep_start.fill(0)
        self.ep_length.fill(0)
        self._current_ep_start.fill(0)
        if self.copy_info_dict:
            self.infos = np.array([[{} for _ in range(self.n_envs)] for _ in range(self.buffer_size)])
        self._valid_indices = None

    # ------------------------------------------------------------------ demonstrations

    def set_demonstrations(self, demonstrations: Demonstrations | str | os.PathLike | None) -> None:
        """Validate the demonstrations against the buffer's spaces and index them for sampling.

        The observation arrays are referenced, not copied; the actions are rescaled once to ``[-1, 1]``
        because the buffer (like SB3's) stores the policy's *scaled* actions.
        """
        demos = as_demonstrations(demonstrations)
        self.demonstrations = demos
        if demos is None:
            self._demo_obs_index = self._demo_last_obs = self._demo_actions = None
            return
        assert isinstance(self.action_space, spaces.Box), "demonstrations need a Box action space"
        demos.validate(self.observation_space, self.action_space)  # type: ignore[arg-type]
        obs_index, episode, _ = demos.transition_indices()
        self._demo_obs_index = obs_index
        # Index of each transition's episode's last observation: the last goal it may be relabelled with.
        self._demo_last_obs = (demos.obs_starts + demos.episode_lengths)[episode]
        if demos.actions is not None:
            low, high = self.action_space.low, self.action_space.high
            scaled = 2.0 * (demos.actions - low) / (high - low) - 1.0
            self._demo_actions = np.clip(scaled, -1.0, 1.0).astype(self.actions.dtype)
        else:
            self._demo_actions = None
        if self.n_demo_samples > demos.n_transitions:
            warnings.warn(
                f"demo_batch_size={self.demo_batch_size} is larger than the {demos.n_transitions} demonstration "
                "transitions: they are sampled with replacement, so every batch repeats some",
                stacklevel=2,
            )

    @property
    def n_demo_samples(self) -> int:
        """Rows of each :meth:`sample` batch that are demonstrations (they are the last rows)."""
        if self.demonstrations is None or self._demo_actions is None:
            return 0
        return self.demo_batch_size

    # ------------------------------------------------------------------ gathering (numpy)

    def _gather_agent(self, batch_size: int, with_rewards: bool) -> _Gathered:
        """Sample agent transitions and relabel a share ``her_ratio`` of them, like ``HerReplayBuffer.sample``.

        The random draws and the row order (real first, relabelled last) are SB3's, so that the ``her`` mode
        reproduces SB3's DDPG + HerReplayBuffer exactly for the same seed.
        """
        if self._valid_indices is None:
            self._valid_indices = np.flatnonzero(self.ep_length > 0)
        valid_indices = self._valid_indices
        if len(valid_indices) == 0:
            raise RuntimeError(
                "Unable to sample before the end of the first episode. We recommend choosing a value "
                "for learning_starts that is greater than the maximum number of timesteps in the environment."
            )
        sampled_indices = np.random.choice(valid_indices, size=batch_size, replace=True)
        batch_indices, env_indices = np.unravel_index(sampled_indices, self.ep_length.shape)
        nb_virtual = int(self.her_ratio * batch_size)
        n_real = batch_size - nb_virtual
        new_goals = self._sample_goals(batch_indices[:nb_virtual], env_indices[:nb_virtual])
        # Put the real rows first (SB3's order): one fancy-index gather per key instead of two plus a concat.
        rows = np.concatenate([batch_indices[nb_virtual:], batch_indices[:nb_virtual]])
        cols = np.concatenate([env_indices[nb_virtual:], env_indices[:nb_virtual]])
        obs = {key: arr[rows, cols] for key, arr in self.observations.items()}
        next_obs = {key: arr[rows, cols] for key, arr in self.next_observations.items()}
        obs["desired_goal"][n_real:] = new_goals
        # The desired goal for the next observation must be the same as for the observation.
        next_obs["desired_goal"][n_real:] = new_goals
        dones = self.dones[rows, cols] * (1 - self.timeouts[rows, cols])
        rewards = self.rewards[rows, cols]
        if with_rewards and self.copy_info_dict:
            infos = list(copy.deepcopy(self.infos[rows[n_real:], cols[n_real:]]))
        else:
            infos = [{} for _ in range(nb_virtual)] if with_rewards else []
        return _Gathered(obs, next_obs, self.actions[rows, cols], rewards, dones, slice(n_real, batch_size), infos)

    def _gather_demos(self, n: int) -> _Gathered:
        """Sample demonstration transitions; relabel the first ``int(demo_relabel_prob * n)`` rows.

        A transition with observation index ``i`` in an episode whose last observation is ``j`` gets the
        achieved goal of an observation in ``[i + 1, j]``: the future strategy, inclusive of its own next
        achieved goal (as SB3's), and never beyond its episode.
        """
        assert self.demonstrations is not None and self._demo_obs_index is not None
        demos = self.demonstrations
        t = np.random.randint(0, len(self._demo_obs_index), size=n)
        obs_index = self._demo_obs_index[t]
        n_relabel = int(self.demo_relabel_prob * n)
        future = np.random.randint(obs_index[:n_relabel] + 1, self._demo_last_obs[t[:n_relabel]] + 1)
        goals = demos.desired_goal[obs_index]
        goals[:n_relabel] = demos.achieved_goal[future]
        next_index = obs_index + 1
        obs = {"observation": demos.observation[obs_index], "achieved_goal": demos.achieved_goal[obs_index]}
        next_obs = {"observation": demos.observation[next_index], "achieved_goal": demos.achieved_goal[next_index]}
        obs["desired_goal"] = goals
        next_obs["desired_goal"] = goals
        actions = None if self._demo_actions is None else self._demo_actions[t]
        # Every demo row gets its reward from compute_reward (demos store none); dones: see ``relabel_done``.
        zeros = np.zeros(n, np.float32)
        return _Gathered(obs, next_obs, actions, zeros, zeros.copy(), slice(0, n), [{} for _ in range(n)])

    def _compute_rewards(self, parts: list[_Gathered]) -> None:
        """Recompute the rewards of the rows that need it, in all parts, with a single ``env_method`` call.

        r_t = compute_reward(achieved_goal of s_{t+1}, new goal), as in SB3 (the next achieved goal depends on
        the action taken). With ``relabel_done="success"`` the done flags of those rows are recomputed as well.
        """
        achieved = [p.next_obs["achieved_goal"][p.needs_reward] for p in parts]
        desired = [p.obs["desired_goal"][p.needs_reward] for p in parts]
        infos = [info for p in parts for info in p.infos]
        n_rows = sum(len(a) for a in achieved)
        if n_rows == 0:
            return
        assert (
            self.env is not None
        ), "You must initialize DemoHerReplayBuffer with a VecEnv so it can compute rewards for relabelled transitions"
        rewards = self.env.env_method(
            "compute_reward",
            achieved[0] if len(parts) == 1 else np.concatenate(achieved),
            desired[0] if len(parts) == 1 else np.concatenate(desired),
            infos,
            # All envs are assumed identical: use the first one's reward function (SB3 does the same).
            indices=[0],
        )[0]
        rewards = np.asarray(rewards, dtype=np.float32).reshape(-1)
        start = 0
        for p, a in zip(parts, achieved):
            r = rewards[start : start + len(a)]
            start += len(a)
            p.rewards[p.needs_reward] = r
            if self.relabel_done == "success":
                p.dones[p.needs_reward] = (r >= self.success_reward).astype(p.dones.dtype)

    # ------------------------------------------------------------------ sampling (torch)

    def _to_samples(self, parts: list[_Gathered], env: VecNormalize | None) -> DictReplayBufferSamples:
        def cat(arrays: list[np.ndarray]) -> np.ndarray:
            return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)

        obs = self._normalize_obs({key: cat([p.obs[key] for p in parts]) for key in parts[0].obs}, env)
        next_obs = self._normalize_obs({key: cat([p.next_obs[key] for p in parts]) for key in parts[0].next_obs}, env)
        assert isinstance(obs, dict) and isinstance(next_obs, dict)
        actions = cat([p.actions for p in parts])  # type: ignore[misc]
        rewards = self._normalize_reward(cat([p.rewards for p in parts]).reshape(-1, 1), env)
        # The gathered arrays are fresh copies (fancy indexing), so no second copy into torch is needed.
        return DictReplayBufferSamples(
            observations={key: self.to_torch(v, copy=False) for key, v in obs.items()},
            actions=self.to_torch(actions, copy=False),
            next_observations={key: self.to_torch(v, copy=False) for key, v in next_obs.items()},
            dones=self.to_torch(cat([p.dones for p in parts]).reshape(-1, 1), copy=False),
            rewards=self.to_torch(rewards, copy=False),
        )

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        """Sample ``batch_size`` agent transitions plus :attr:`n_demo_samples` demonstration transitions
        (``batch_size`` rows in all with ``batch_size_includes_demos``), passed through ``sample_hook`` if set.

        The demonstration rows are the last :attr:`n_demo_samples` rows of the returned batch.

        :param batch_size: Number of agent transitions (of rows with ``batch_size_includes_demos``)
        :param env: Associated VecNormalize to normalize the observations/rewards when sampling
        :return: Samples of ``batch_size + n_demo_samples`` rows (``batch_size`` with ``batch_size_includes_demos``)
        """
        n_agent = batch_size - self.n_demo_samples if self.batch_size_includes_demos else batch_size
        if n_agent < 1:
            raise ValueError(
                f"sample({batch_size}) leaves no agent rows next to the {self.n_demo_samples} demonstration rows"
            )
        parts = [self._gather_agent(n_agent, with_rewards=True)]
        if self.n_demo_samples > 0:
            parts.append(self._gather_demos(self.n_demo_samples))
        self._compute_rewards(parts)
        samples = self._to_samples(parts, env)
        return samples if self.sample_hook is None else self.sample_hook(samples)

    def sample_discriminator(
        self, n_agent: int, n_expert: int, env: VecNormalize | None = None
    ) -> tuple[GoalTransitionBatch, GoalTransitionBatch]:
        """Agent and expert transitions for a discriminator update, relabelled as in :meth:`sample`.

        No reward is computed (no ``env_method`` call): the discriminator needs only s, a or s', and g.

        :param n_agent: Number of agent transitions
        :param n_expert: Number of demonstration transitions
        :param env: Associated VecNormalize to normalize the observations
        :return: ``(agent_batch, expert_batch)``
        """
        if self.demonstrations is None:
            raise RuntimeError("sample_discriminator needs demonstrations in the buffer")
        batches = []
        for part in (self._gather_agent(n_agent, with_rewards=False), self._gather_demos(n_expert)):
            obs = self._normalize_obs(part.obs, env)
            next_obs = self._normalize_obs(part.next_obs, env)
            assert isinstance(obs, dict) and isinstance(next_obs, dict)
            batches.append(
                GoalTransitionBatch(
                    observations={key: self.to_torch(v, copy=False) for key, v in obs.items()},
                    next_observations={key: self.to_torch(v, copy=False) for key, v in next_obs.items()},
                    actions=None if part.actions is None else self.to_torch(part.actions, copy=False),
                )
            )
        return batches[0], batches[1]
