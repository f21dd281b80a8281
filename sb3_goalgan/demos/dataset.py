"""Demonstration episodes for goal-conditioned imitation, stored as a flat ``.npz`` (no pickle).

Layout (the same as Minari's: an episode of ``L`` actions has ``L + 1`` observations):

==================  ============================  =========================================
key                 shape                         meaning
==================  ============================  =========================================
``observation``     ``(sum(L_i + 1), obs_dim)``   float, episodes one after the other
``achieved_goal``   ``(sum(L_i + 1), goal_dim)``  float
``desired_goal``    ``(sum(L_i + 1), goal_dim)``  float, the goal the expert was given
``actions``         ``(sum(L_i), act_dim)``       float, optional (state-only demonstrations)
``episode_lengths`` ``(n_episodes,)``             int, ``L_i >= 1`` actions per episode
``success``         ``(n_episodes,)``             bool, optional: did the expert reach its goal
==================  ============================  =========================================
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

OBS_KEYS = ("observation", "achieved_goal", "desired_goal")


class DemonstrationError(ValueError):
    """A demonstration file or array is malformed; the message names the offending field."""


@dataclass
class Demonstrations:
    """Demonstration episodes in the flat layout described in this module's docstring."""

    observation: np.ndarray
    achieved_goal: np.ndarray
    desired_goal: np.ndarray
    episode_lengths: np.ndarray
    actions: np.ndarray | None = None
    success: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.validate()

    @property
    def n_episodes(self) -> int:
        return int(len(self.episode_lengths))

    @property
    def n_transitions(self) -> int:
        return int(self.episode_lengths.sum())

    @property
    def has_actions(self) -> bool:
        return self.actions is not None

    @property
    def obs_starts(self) -> np.ndarray:
        """Index of each episode's first observation in the flat observation arrays."""
        return np.concatenate([[0], np.cumsum(self.episode_lengths + 1)[:-1]]).astype(np.int64)

    def transition_indices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every transition: (index of its observation, its episode, its step within the episode)."""
        episode = np.repeat(np.arange(self.n_episodes), self.episode_lengths)
        act_starts = np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]])
        step = np.arange(self.n_transitions) - act_starts[episode]
        obs_index = self.obs_starts[episode] + step
        return obs_index.astype(np.int64), episode.astype(np.int64), step.astype(np.int64)

    def validate(
        self,
        observation_space: spaces.Dict | None = None,
        action_space: spaces.Box | None = None,
    ) -> Demonstrations:
        """Check every array (keys, shapes, dtypes, finite values, episode boundaries).

        :param observation_space: if given, the env's Dict observation space the demos must match
        :param action_space: if given, the env's action space the actions must match
        :raises DemonstrationError: naming the offending field
        """
        lengths = np.asarray(self.episode_lengths)
        if lengths.ndim != 1 or lengths.size == 0 or not np.issubdtype(lengths.dtype, np.integer):
            raise DemonstrationError(
                "episode_lengths must be a non-empty 1-D integer array, "
                f"got shape {lengths.shape} dtype {lengths.dtype}"
            )
        if (lengths < 1).any():
            raise DemonstrationError("episode_lengths: every episode needs at least one action")
        self.episode_lengths = lengths.astype(np.int64)
        n_obs = int((lengths + 1).sum())
        for key in OBS_KEYS:
            arr = np.asarray(getattr(self, key))
            if arr.ndim != 2:
                raise DemonstrationError(f"{key} must be 2-D (steps, dim), got shape {arr.shape}")
            if arr.shape[0] != n_obs:
                raise DemonstrationError(
                    f"{key} has {arr.shape[0]} rows but episode_lengths implies {n_obs} (sum of L_i + 1)"
                )
            if not np.issubdtype(arr.dtype, np.floating):
                raise DemonstrationError(f"{key} must be a float array, got dtype {arr.dtype}")
            if not np.isfinite(arr).all():
                raise DemonstrationError(f"{key} contains NaN or inf")
            setattr(self, key, arr.astype(np.float32))
        if self.achieved_goal.shape[1] != self.desired_goal.shape[1]:
            raise DemonstrationError(
                f"achieved_goal dim {self.achieved_goal.shape[1]} != desired_goal dim {self.desired_goal.shape[1]}"
            )
        if self.actions is not None:
            act = np.asarray(self.actions)
            if act.ndim != 2 or act.shape[0] != self.n_transitions:
                raise DemonstrationError(
                    f"actions must have shape ({self.n_transitions}, act_dim) (sum of L_i), got {act.shape}"
                )
            if not np.issubdtype(act.dtype, np.floating):
                raise DemonstrationError(f"actions must be a float array, got dtype {act.dtype}")
            if not np.isfinite(act).all():
                raise DemonstrationError("actions contains NaN or inf")
            self.actions = act.astype(np.float32)
        if self.success is not None:
            succ = np.asarray(self.success)
            if succ.shape != lengths.shape:
                raise DemonstrationError(f"success must have shape {lengths.shape}, got {succ.shape}")
            # Only exact 0/1 values are flags: casting e.g. NaN or 0.5 to bool would silently give True.
            if succ.dtype != bool and not (np.issubdtype(succ.dtype, np.number) and np.isin(succ, (0, 1)).all()):
                raise DemonstrationError(f"success must be a bool (or 0/1) array, got dtype {succ.dtype}")
            self.success = succ.astype(bool)
        if observation_space is not None:
            for key in OBS_KEYS:
                if key not in observation_space.spaces:
                    raise DemonstrationError(f"the env's observation space has no '{key}' key")
                want = observation_space.spaces[key].shape
                if getattr(self, key).shape[1:] != want:
                    raise DemonstrationError(
                        f"{key} rows have shape {getattr(self, key).shape[1:]}, env expects {want}"
                    )
        if action_space is not None and self.actions is not None:
            if self.actions.shape[1:] != action_space.shape:
                raise DemonstrationError(
                    f"actions rows have shape {self.actions.shape[1:]}, env expects {action_space.shape}"
                )
            # float32 storage may round a bound by one ulp; anything beyond that is a real violation.
            tol = 1e-5
            low, high = np.asarray(action_space.low), np.asarray(action_space.high)
            if (self.actions < low - tol).any() or (self.actions > high + tol).any():
                raise DemonstrationError(
                    f"actions lie outside the action space bounds [{low.min()}, {high.max()}] "
                    f"(range found [{self.actions.min()}, {self.actions.max()}])"
                )
        return self

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """The arrays of episode ``i`` (observations ``L + 1`` rows, actions ``L`` rows)."""
        start = int(self.obs_starts[i])
        length = int(self.episode_lengths[i])
        out = {key: getattr(self, key)[start : start + length + 1] for key in OBS_KEYS}
        if self.actions is not None:
            act_start = int(self.episode_lengths[:i].sum())
            out["actions"] = self.actions[act_start : act_start + length]
        return out

    def subset(self, n_episodes: int) -> Demonstrations:
        """The first ``n_episodes`` episodes."""
        if not 1 <= n_episodes <= self.n_episodes:
            raise DemonstrationError(f"asked for {n_episodes} episodes, the demonstrations have {self.n_episodes}")
        n_obs = int((self.episode_lengths[:n_episodes] + 1).sum())
        n_act = int(self.episode_lengths[:n_episodes].sum())
        return Demonstrations(
            observation=self.observation[:n_obs],
            achieved_goal=self.achieved_goal[:n_obs],
            desired_goal=self.desired_goal[:n_obs],
            episode_lengths=self.episode_lengths[:n_episodes],
            actions=None if self.actions is None else self.actions[:n_act],
            success=None if self.success is None else self.success[:n_episodes],
        )

    def without_actions(self) -> Demonstrations:
        """The same episodes as state-only demonstrations (actions dropped)."""
        return Demonstrations(
            observation=self.observation,
            achieved_goal=self.achieved_goal,
            desired_goal=self.desired_goal,
            episode_lengths=self.episode_lengths,
            actions=None,
            success=self.success,
        )

    @classmethod
    def from_episodes(cls, episodes: list[dict[str, np.ndarray]]) -> Demonstrations:
        """Build from per-episode dicts with keys of :data:`OBS_KEYS` (``L + 1`` rows), optional
        ``actions`` (``L`` rows) and optional ``success`` (a bool).

        :param episodes: the episodes; ``actions`` and ``success`` must be in all of them or in none
        :raises DemonstrationError: naming the offending field
        """
        if not episodes:
            raise DemonstrationError("episodes: no episodes given")
        for i, ep in enumerate(episodes):
            missing = [key for key in OBS_KEYS if key not in ep]
            if missing:
                raise DemonstrationError(f"episode {i} has no {missing} key(s)")
        has_actions = all("actions" in ep for ep in episodes)
        has_success = all("success" in ep for ep in episodes)
        # Silently dropping the actions of all episodes because one lacks them would turn a bug into
        # state-only demonstrations.
        for key, has_all in (("actions", has_actions), ("success", has_success)):
            if not has_all and any(key in ep for ep in episodes):
                raise DemonstrationError(f"{key}: given for some episodes but not for all")
        return cls(
            **{key: np.concatenate([np.asarray(ep[key], dtype=np.float32) for ep in episodes]) for key in OBS_KEYS},
            episode_lengths=np.array([len(ep["observation"]) - 1 for ep in episodes], dtype=np.int64),
            actions=np.concatenate([np.asarray(ep["actions"], dtype=np.float32) for ep in episodes])
            if has_actions
            else None,
            success=np.array([bool(ep["success"]) for ep in episodes]) if has_success else None,
        )

    def save(self, path: str | os.PathLike) -> None:
        """Write the compressed ``.npz`` layout of this module (plain arrays, loadable without pickle).

        :param path: the file path (``numpy`` appends ``.npz`` if it has another suffix)
        """
        arrays = {key: getattr(self, key) for key in OBS_KEYS}
        arrays["episode_lengths"] = self.episode_lengths
        if self.actions is not None:
            arrays["actions"] = self.actions
        if self.success is not None:
            arrays["success"] = self.success
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Demonstrations:
        """Load the ``.npz`` layout of this module (``allow_pickle=False``)."""
        try:
            data = np.load(path, allow_pickle=False)
        except (ValueError, EOFError, OSError) as exc:
            # A pickle (or garbage) file ends up here: numpy refuses to unpickle with allow_pickle=False.
            raise DemonstrationError(f"{path}: not a pickle-free .npz file ({exc})") from exc
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise DemonstrationError(f"{path}: a single .npy array, expected a .npz archive of named arrays")
        with data:
            missing = [key for key in (*OBS_KEYS, "episode_lengths") if key not in data.files]
            if missing:
                raise DemonstrationError(f"{path}: missing key(s) {missing}; found {sorted(data.files)}")
            unknown = set(data.files) - {*OBS_KEYS, "episode_lengths", "actions", "success"}
            if unknown:
                raise DemonstrationError(f"{path}: unknown key(s) {sorted(unknown)}")
            arrays: dict[str, np.ndarray] = {}
            for key in data.files:
                try:
                    arrays[key] = data[key]
                except ValueError as exc:
                    # An object array inside the archive is only unpickled on access.
                    raise DemonstrationError(f"{key}: stored as pickled objects, not a plain array ({exc})") from exc
            return cls(
                **{key: arrays[key] for key in OBS_KEYS},
                episode_lengths=arrays["episode_lengths"],
                actions=arrays.get("actions"),
                success=arrays.get("success"),
            )
