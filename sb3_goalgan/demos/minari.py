"""Load demonstrations from a local Minari dataset (no download), and write them as one.

Minari datasets of Gymnasium-Robotics goal envs store Dict observations with the keys
``observation`` / ``achieved_goal`` / ``desired_goal`` and ``T + 1`` observations per episode of
``T`` actions, which is exactly the layout of :class:`~sb3_goalgan.demos.dataset.Demonstrations`.

:func:`save_minari` writes :class:`~sb3_goalgan.demos.dataset.Demonstrations` (e.g. the scripted experts'
Fetch and maze episodes, for which Gymnasium-Robotics ships no Minari dataset) as a local Minari dataset under
``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``), readable by ``minari.load_dataset`` and by
:func:`load_minari`.

``minari`` is an optional dependency (``pip install -c constraints.txt -e ".[minari]"``); it is
imported only when :func:`load_minari` or :func:`save_minari` is called.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_goalgan.demos.dataset import OBS_KEYS, DemonstrationError, Demonstrations

SUCCESS_INFO_KEYS = ("is_success", "success")


def _import_minari(caller: str = "load_minari") -> Any:
    try:
        import minari
    except ImportError as exc:
        raise ImportError(
            f"{caller} needs the optional 'minari' package (with h5py): pip install -c constraints.txt -e '.[minari]'"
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
    :raises DemonstrationError: if the dataset is not in the goal-env layout (naming the field), or its files are
        damaged (naming the dataset); Minari's files are HDF5 arrays and JSON metadata, nothing is unpickled
    """
    minari = _import_minari()
    try:
        return _load_minari(minari, dataset_id_or_path, max_episodes, state_only)
    except (FileNotFoundError, DemonstrationError):
        raise
    except Exception as exc:  # a damaged dataset: h5py's OSError, KeyError of a missing group, JSON errors, ...
        raise DemonstrationError(
            f"{str(dataset_id_or_path)!r}: not a readable Minari dataset ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0][:200] if str(exc) else ''})"
        ) from exc


def _load_minari(minari: Any, dataset_id_or_path: str | os.PathLike, max_episodes: int | None,
                 state_only: bool) -> Demonstrations:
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


#: Default ``algorithm_name`` of the datasets :func:`save_minari` writes.
SCRIPTED_EXPERT = "sb3_goalgan scripted expert"


def save_minari(
    demos: Demonstrations,
    dataset_id: str,
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    algorithm_name: str = SCRIPTED_EXPERT,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    description: str | None = None,
) -> Any:
    """Write ``demos`` as the local Minari dataset ``dataset_id`` (under ``MINARI_DATASETS_PATH``).

    Each episode keeps its ``L + 1`` Dict observations and ``L`` actions; the rewards are the env's
    ``compute_reward`` of each step's achieved / desired goals (the demonstrations store none); an episode shorter
    than the env's time limit is marked terminated at its end, a full-length one truncated. ``infos["is_success"]``
    (``L + 1`` values, 0 but the last) holds the episode's success when the demonstrations have it, so that
    :func:`load_minari` gets it back. The metadata Minari asks for is filled in: env spec (also as the eval env),
    algorithm and description here, author, e-mail and code permalink from the arguments (Minari warns about
    those left out).

    :param demos: the episodes (with actions: Minari datasets have them)
    :param dataset_id: Minari id, ``namespace/name-v0`` style (e.g. ``fetch/reach/expert-v0``)
    :param env_id: the env the episodes come from (its spec is stored, for ``dataset.recover_environment()``)
    :param env_kwargs: the kwargs the env was made with (e.g. ``max_episode_steps``)
    :param algorithm_name: the dataset's ``algorithm_name``
    :param author: the dataset's author (who recorded it)
    :param author_email: the author's e-mail
    :param code_permalink: link to the code that produced the episodes (e.g. this package's version on GitHub)
    :param description: the dataset's description (None for one naming the env and the episodes)
    :return: the ``minari.MinariDataset`` written
    :raises DemonstrationError: if the demonstrations have no actions
    :raises ValueError: if a dataset ``dataset_id`` exists already (naming it)
    """
    minari = _import_minari("save_minari")
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    if not demos.has_actions:
        raise DemonstrationError("actions: Minari datasets need actions; these demonstrations are state only")
    if dataset_id in minari.list_local_datasets():
        raise ValueError(f"a local Minari dataset {dataset_id!r} exists already; delete it or choose another id")
    if env_id.startswith("sb3_goalgan/"):
        import sb3_goalgan.envs  # noqa: F401  (registers the point masses)
    else:
        from sb3_goalgan.demos.record import _make_env

        _make_env(env_id, {})[0].close()  # registers Gymnasium-Robotics' envs
    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        limit = env.spec.max_episode_steps if env.spec is not None else None
        buffers = []
        for i in range(demos.n_episodes):
            episode = demos.episode(i)
            n_steps = len(episode["actions"])
            achieved, desired = episode["achieved_goal"][1:], episode["desired_goal"][1:]
            rewards = np.asarray(env.unwrapped.compute_reward(achieved, desired, {}), dtype=np.float64).reshape(-1)
            ended_early = limit is None or n_steps < limit
            terminations = np.zeros(n_steps, dtype=bool)
            truncations = np.zeros(n_steps, dtype=bool)
            terminations[-1] = ended_early
            truncations[-1] = not ended_early
            infos: dict[str, Any] = {}
            if demos.success is not None:
                success = np.zeros(n_steps + 1, dtype=np.float64)
                success[-1] = float(demos.success[i])
                infos["is_success"] = success
            buffers.append(
                EpisodeBuffer(
                    id=i,
                    observations={key: np.asarray(episode[key]) for key in OBS_KEYS},
                    actions=np.asarray(episode["actions"]),
                    rewards=list(rewards),
                    terminations=list(terminations),
                    truncations=list(truncations),
                    infos=infos,
                )
            )
        if description is None:
            description = (
                f"{demos.n_episodes} episodes of {env_id} by {algorithm_name} ({demos.n_transitions} transitions), "
                "written by sb3_goalgan.demos.save_minari"
            )
        return minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            env=env,
            eval_env=env.spec,
            algorithm_name=algorithm_name,
            author=author,
            author_email=author_email,
            code_permalink=code_permalink,
            description=description,
        )
    finally:
        env.close()
