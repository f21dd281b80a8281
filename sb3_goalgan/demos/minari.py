"""Load demonstrations from a local Minari dataset (no download).

Minari datasets of Gymnasium-Robotics goal envs store Dict observations with the keys
``observation`` / ``achieved_goal`` / ``desired_goal`` and ``T + 1`` observations per episode of
``T`` actions, which is exactly the layout of :class:`~sb3_goalgan.demos.dataset.Demonstrations`.

``minari`` is an optional dependency (``pip install -c constraints.txt -e ".[minari]"``); it is
imported only when :func:`load_minari` is called.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_goalgan.demos.dataset import OBS_KEYS, DemonstrationError, Demonstrations

SUCCESS_INFO_KEYS = ("is_success", "success")


def _import_minari() -> Any:
    try:
        import minari
    except ImportError as exc:
        raise ImportError(
            "load_minari needs the optional 'minari' package (with h5py): pip install -c constraints.txt -e '.[minari]'"
        ) from exc
    return minari


def _open_dataset(minari: Any, dataset_id_or_path: str | os.PathLike) -> Any:
    path = Path(dataset_id_or_path)
    if path.is_dir():
        # Either a dataset's root folder (with metadata and a ``data`` folder) or the ``data``
        # folder itself, which is what MinariDataset reads.
        data_path = path / "data" if (path / "data").is_dir() else path
        return minari.MinariDataset(data_path)
    # Never download: this package must work (and be tested) offline, and a silent multi-GB
    # download from a loader call would be a surprise.
    try:
        return minari.load_dataset(str(dataset_id_or_path), download=False)
    except FileNotFoundError as exc:
        root = os.environ.get("MINARI_DATASETS_PATH", "~/.minari/datasets")
        raise FileNotFoundError(
            f"no local Minari dataset {str(dataset_id_or_path)!r} (looked in {root}); download it first "
            "with `minari download <id>` or pass the dataset's folder"
        ) from exc


def _success(infos: dict[str, Any] | None) -> bool | None:
    if not infos:
        return None
    for key in SUCCESS_INFO_KEYS:
        if key in infos:
            values = np.asarray(infos[key])
            if values.size:
                return bool(values.reshape(-1)[-1])
    return None


def load_minari(
    dataset_id_or_path: str | os.PathLike,
    max_episodes: int | None = None,
    state_only: bool = False,
) -> Demonstrations:
    """Convert a local Minari dataset of a goal-conditioned env to :class:`Demonstrations`.

    ``success`` is the last recorded value of ``infos["is_success"]`` (or ``infos["success"]``)
    per episode when the dataset recorded infos, and is left out otherwise.

    :param dataset_id_or_path: a dataset id (looked up under ``MINARI_DATASETS_PATH``, never
        downloaded) or the path of a dataset folder
    :param max_episodes: load only the first episodes
    :param state_only: drop the actions
    :raises ImportError: if ``minari`` is not installed
    :raises FileNotFoundError: if no such local dataset exists
    :raises DemonstrationError: if the dataset is not in the goal-env layout (naming the field)
    """
    minari = _import_minari()
    dataset = _open_dataset(minari, dataset_id_or_path)
    obs_space = dataset.observation_space
    if not isinstance(obs_space, spaces.Dict) or any(key not in obs_space.spaces for key in OBS_KEYS):
        raise DemonstrationError(
            f"observation: the dataset's observation space must be a Dict with keys {list(OBS_KEYS)}, got {obs_space}"
        )
    indices = np.asarray(dataset.episode_indices)
    if max_episodes is not None:
        indices = indices[:max_episodes]

    episodes: list[dict[str, Any]] = []
    for episode in dataset.iterate_episodes(indices):
        observations = episode.observations
        entry: dict[str, Any] = {key: np.asarray(observations[key]) for key in OBS_KEYS}
        n_steps = len(episode)
        if len(entry["observation"]) != n_steps + 1:
            raise DemonstrationError(
                f"observation: episode {episode.id} has {len(entry['observation'])} observations for "
                f"{n_steps} actions, expected {n_steps + 1}"
            )
        if not state_only:
            entry["actions"] = np.asarray(episode.actions).reshape(n_steps, -1)
        success = _success(episode.infos)
        if success is not None:
            entry["success"] = success
        episodes.append(entry)
    if not episodes:
        raise DemonstrationError(f"episode_lengths: the dataset {str(dataset_id_or_path)!r} has no episodes")
    if not all("success" in ep for ep in episodes):
        for ep in episodes:
            ep.pop("success", None)
    demos = Demonstrations.from_episodes(episodes)
    action_space = dataset.action_space if not state_only and isinstance(dataset.action_space, spaces.Box) else None
    return demos.validate(observation_space=obs_space, action_space=action_space)
