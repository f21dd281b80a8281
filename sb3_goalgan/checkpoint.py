"""A long training job saved between chunks, so that it can stop (a session's end) and resume where it stopped.

Used by the benchmark runners (``benchmarks/goalgail_fetch.py``, ``benchmarks/goalgan_coverage.py`` through
:func:`sb3_goalgan.goalgan.experiment.run_curriculum`), whose 200k-1M env-step jobs outlast one session.
"""

from __future__ import annotations

import json
import os
import random
import shutil
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize


class TrainingCheckpoint:
    """Model, replay buffer, VecNormalize statistics, a curriculum callback, RNG states and the job's own progress
    (``meta``, JSON), in one folder.

    Save only at a chunk boundary, when ``learn`` has returned (an on-policy update or an off-policy train step is
    complete). The envs are not saved: a resumed job starts fresh episodes on freshly created envs, so it is not
    bit-identical to an uninterrupted run. An episode cut by the checkpoint is closed in the replay buffer as a
    time-out (SB3's ``load_replay_buffer(truncate_last_traj=True)``), so HER never relabels across the cut. SB3's
    ``load`` reseeds torch / numpy and the envs with the model's seed, which would replay the first chunk's noise
    and episodes: the global RNG states are restored after loading, and the envs' next reset is seeded with
    ``seed + 1_000_003 * resumed``, where ``meta["resumed"]`` counts the loads (kept here).

    :param folder: the job's checkpoint folder (created on save)
    """

    def __init__(self, folder: str) -> None:
        self.folder = folder
        self.meta_path = os.path.join(folder, "meta.json")

    def _path(self, name: str) -> str:
        return os.path.join(self.folder, name)

    def exists(self) -> bool:
        return os.path.exists(self.meta_path)

    def read_meta(self) -> dict[str, Any]:
        with open(self.meta_path) as f:
            return json.load(f)

    def save(self, model: BaseAlgorithm, meta: dict[str, Any], venv: VecEnv | None = None,
             callback: Any = None) -> None:
        """Save everything; ``callback`` is anything with ``save(path)`` (e.g. a ``GoalGANCallback``)."""
        os.makedirs(self.folder, exist_ok=True)
        model.save(self._path("model.zip"))
        if isinstance(model, OffPolicyAlgorithm):
            model.save_replay_buffer(self._path("replay_buffer.pkl"))
        if isinstance(venv, VecNormalize):
            venv.save(self._path("vecnormalize.pkl"))
        if callback is not None:
            callback.save(self._path("callback.pt"))
        th.save(dict(torch=th.get_rng_state(), numpy=np.random.get_state(), python=random.getstate()),
                self._path("rng.pt"))
        tmp = self.meta_path + ".tmp"
        with open(tmp, "w") as f:
            json.dump(meta, f)
        os.replace(tmp, self.meta_path)  # meta last: a checkpoint without meta.json is incomplete, never loaded

    def load(self, model_class: type[BaseAlgorithm], venv: VecEnv, callback: Any = None,
             **load_kwargs: Any) -> tuple[Any, VecEnv, dict[str, Any]]:
        """The saved model on ``venv`` (re-wrapped in the saved VecNormalize if ``venv`` is one), the callback's
        state loaded into ``callback``, the RNG states restored; returns ``(model, venv, meta)`` with
        ``meta["resumed"]`` incremented."""
        if isinstance(venv, VecNormalize):
            venv = VecNormalize.load(self._path("vecnormalize.pkl"), venv.venv)
        model = model_class.load(self._path("model.zip"), env=venv, **{"device": "cpu", **load_kwargs})
        if isinstance(model, OffPolicyAlgorithm):
            model.load_replay_buffer(self._path("replay_buffer.pkl"))
        if callback is not None:
            callback.load(self._path("callback.pt"))
        rng = th.load(self._path("rng.pt"), weights_only=False)
        th.set_rng_state(rng["torch"])
        np.random.set_state(rng["numpy"])
        random.setstate(rng["python"])
        meta = self.read_meta()
        meta["resumed"] = meta.get("resumed", 0) + 1
        venv.seed((model.seed or 0) + 1_000_003 * meta["resumed"])
        return model, venv, meta

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
