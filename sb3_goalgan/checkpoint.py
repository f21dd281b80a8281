"""All-or-nothing training checkpoints, and atomic results files, for long jobs that may be killed at any moment.

A job's checkpoint folder holds numbered snapshots ``ckpt-000001``, ``ckpt-000002``, ... Each is written into a
private staging folder, every file flushed to disk (``fsync``), then a ``manifest.json`` with each file's size and
SHA-256 and the step counts, and only then renamed into place (``os.rename`` of a folder is atomic on POSIX). A kill
therefore leaves either the old snapshots or the old ones plus a complete new one, never a half-written one in
their place; the previous snapshot is kept until the next one is complete. At load, the newest snapshot whose
manifest matches its files (and whose loaded parts agree with the manifest's counts) is used; a damaged one is
reported, naming the file and what is wrong, and the previous one is tried.

Every part the package writes itself (``rng.pt``, the curriculum's ``callback.pt``) is read back with
``torch.load(weights_only=True)``: tensors and plain containers only, so a snapshot taken from someone else cannot
run code through them; a part that does not load that way is refused, naming it. Only the files the manifest lists
are ever read, each after its size and SHA-256 are checked. The SB3 model zip, the replay buffer and VecNormalize's
statistics are pickles by SB3's design (``model.zip``'s ``data`` holds cloudpickled objects): take those only from
people you trust.

Results files (CSV, JSON) that a job rewrites are written the same way
(:func:`sb3_goalgan.common.io.atomic_write_text`): a reader sees the old file or the new one.

Used by the experiment loop (:func:`sb3_goalgan.experiments.loop.run_resumable`) that every benchmark job runs,
whose 200k-1M env-step jobs outlast one session.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import re
import shutil
import warnings
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_goalgan.common.io import DamagedFileError, fsync_dir, read_json

MANIFEST = "manifest.json"
FORMAT = 1
_SNAPSHOT = re.compile(r"^ckpt-(\d{6,})$")
#: The files a snapshot may hold: a manifest listing any other name (a path, a file of another kind) is refused.
PART_NAMES = ("model.zip", "replay_buffer.pkl", "vecnormalize.pkl", "callback.pt", "rng.pt")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be restored: the message names the folder, the file and what is wrong."""


def _read_manifest(path: str) -> Any:
    try:
        return read_json(path)
    except DamagedFileError as exc:
        raise CheckpointError(str(exc)) from exc


def _digest(path: str) -> tuple[int, str]:
    """Size and SHA-256 of ``path``, after flushing it to disk (``fsync`` works on a read-only descriptor)."""
    sha = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            sha.update(block)
        os.fsync(f.fileno())
        size = f.tell()
    return size, sha.hexdigest()


def _to_json(value: Any) -> Any:
    """numpy scalars and arrays in a job's ``meta`` (e.g. an RNG state, a coverage map) as JSON values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"checkpoint meta: {type(value).__name__} is not JSON-serialisable")


def _normalizer_count(venv: VecNormalize) -> float:
    """Observations seen by a VecNormalize's statistics (the first key's, for Dict observations)."""
    rms = venv.obs_rms
    return float(next(iter(rms.values())).count if isinstance(rms, dict) else rms.count)


def _sweep_dead_writers(folder: str) -> None:
    """Delete the staging / trash folders under ``folder`` whose writer (the pid in the name) is gone."""
    for name in os.listdir(folder):
        match = re.match(r"^\.(?:staging|trash)-(\d+)-", name)
        if match and int(match.group(1)) != os.getpid() and not _pid_alive(int(match.group(1))):
            shutil.rmtree(os.path.join(folder, name), ignore_errors=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _rng_states() -> dict[str, Any]:
    """The global torch / numpy / python RNG states as a tensor and plain containers (``weights_only``-loadable):
    numpy's is its bit generator's state dict with the key as a list of ints, python's a tuple of ints."""
    numpy_state = np.random.get_state(legacy=False)
    numpy_state["state"] = dict(numpy_state["state"], key=[int(k) for k in numpy_state["state"]["key"]])
    version, internal, gauss = random.getstate()
    return {"torch": th.get_rng_state(), "numpy": numpy_state, "python": (version, tuple(internal), gauss)}


def _read_rng_states(path: str) -> dict[str, Any]:
    """The RNG states of ``rng.pt``, loaded with ``weights_only=True`` and checked, so that restoring them cannot
    fail after the model has loaded. Files of the earlier layout (numpy's legacy tuple holding an array) load
    through torch's safe globals for plain numpy arrays."""
    try:
        with th.serialization.safe_globals([np._core.multiarray._reconstruct, np.ndarray, np.dtype,
                                            type(np.dtype(np.uint32))]):
            rng = th.load(path, weights_only=True)
    except Exception as exc:  # weights_only refusals are UnpicklingError, damage many kinds
        raise CheckpointError(f"{path}: not loadable with torch.load(weights_only=True) ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0][:200]})") from exc
    if not (isinstance(rng, dict) and {"torch", "numpy", "python"} <= set(rng)):
        raise CheckpointError(f"{path}: not an RNG state file (expected a dict with torch, numpy, python)")
    if not (isinstance(rng["torch"], th.Tensor) and rng["torch"].dtype == th.uint8):
        raise CheckpointError(f"{path}: torch: expected a uint8 tensor, got {type(rng['torch']).__name__}")
    # Restored on scratch generators first: a malformed state raises here, naming the file.
    for key, check in (("numpy", lambda state: np.random.RandomState().set_state(state)),
                       ("python", lambda state: random.Random().setstate(state))):
        try:
            state = rng[key]
            if key == "numpy" and isinstance(state, dict) and isinstance(state.get("state"), dict):
                state = dict(state, state=dict(state["state"], key=np.asarray(state["state"]["key"], np.uint32)))
                rng[key] = state
            check(state)
        except (TypeError, ValueError, KeyError, OverflowError) as exc:
            raise CheckpointError(f"{path}: {key}: not a valid RNG state ({exc})") from exc
    try:
        th.Generator().set_state(rng["torch"])
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: torch: not a valid RNG state ({exc})") from exc
    return rng


def _set_rng_states(rng: dict[str, Any]) -> None:
    th.set_rng_state(rng["torch"])
    np.random.set_state(rng["numpy"])
    random.setstate(rng["python"])


# -- checkpoints ----------------------------------------------------------------------------------------------------
class TrainingCheckpoint:
    """Model, replay buffer, VecNormalize statistics, a curriculum callback, RNG states and the job's own progress
    (``meta``, JSON), saved as one all-or-nothing snapshot (see the module docstring).

    Save only at a chunk boundary, when ``learn`` has returned (an on-policy update or an off-policy train step is
    complete). The envs are not saved: a resumed job starts fresh episodes on freshly created envs, so it is not
    bit-identical to an uninterrupted run. An episode cut by the checkpoint is closed in the replay buffer as a
    time-out (SB3's ``load_replay_buffer(truncate_last_traj=True)``), so HER never relabels across the cut. SB3's
    ``load`` reseeds torch / numpy and the envs with the model's seed, which would replay the first chunk's noise
    and episodes: the global RNG states are restored after loading, and the envs' next reset is seeded with
    ``seed + 1_000_003 * resumed``, where ``meta["resumed"]`` counts the loads (kept here).

    :param folder: the job's checkpoint folder (created on save)
    :param keep: complete snapshots kept (>= 1); with the default 2 the previous one survives until the next one
        is complete, so that a snapshot damaged later (a disk error, a partial copy) still has a fallback
    """

    def __init__(self, folder: str, keep: int = 2) -> None:
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.folder = folder
        self.keep = keep
        self._verified: tuple[str, dict[str, Any]] | None = None

    # -- listing and verifying -------------------------------------------------------------------------------------
    def _snapshots(self) -> list[tuple[int, str]]:
        """``(number, path)`` of every snapshot folder, newest first."""
        if not os.path.isdir(self.folder):
            return []
        found = [(int(m.group(1)), os.path.join(self.folder, name))
                 for name in os.listdir(self.folder) if (m := _SNAPSHOT.match(name))]
        return sorted(found, reverse=True)

    @staticmethod
    def verify(path: str) -> dict[str, Any]:
        """The manifest of snapshot ``path`` after checking that every file it lists is there, whole and unaltered;
        raises :class:`CheckpointError` saying which file is wrong and how."""
        manifest_path = os.path.join(path, MANIFEST)
        if not os.path.exists(manifest_path):
            raise CheckpointError(f"{path}: no {MANIFEST} (an incomplete snapshot)")
        manifest = _read_manifest(manifest_path)
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or not isinstance(
                manifest.get("files"), dict):
            raise CheckpointError(f"{manifest_path}: not a format-{FORMAT} checkpoint manifest")
        for key in ("counts", "meta"):
            if not isinstance(manifest.get(key), dict):
                raise CheckpointError(f"{manifest_path}: '{key}' must be an object, got {manifest.get(key)!r:.80}")
        for name, expected in manifest["files"].items():
            if name not in PART_NAMES:
                raise CheckpointError(f"{manifest_path}: lists {name!r:.80}, not a checkpoint part (one of "
                                      f"{', '.join(PART_NAMES)})")
            if not (isinstance(expected, dict) and isinstance(expected.get("size"), int)
                    and isinstance(expected.get("sha256"), str) and _SHA256.match(expected["sha256"])):
                raise CheckpointError(f"{manifest_path}: the entry of {name} must be {{\"size\": int, \"sha256\": "
                                      f"64 hex digits}}, got {expected!r:.120}")
            file_path = os.path.join(path, name)
            if not os.path.exists(file_path):
                raise CheckpointError(f"{file_path}: missing (listed in {MANIFEST})")
            size, sha = _digest(file_path)
            if size != expected["size"]:
                raise CheckpointError(f"{file_path}: {size} bytes, the manifest says {expected['size']} (truncated?)")
            if sha != expected["sha256"]:
                raise CheckpointError(f"{file_path}: content differs from the manifest's SHA-256 (altered)")
        return manifest

    def latest(self) -> str | None:
        """The newest complete, verified snapshot (``None`` if there is none); damaged ones are reported."""
        if self._verified is not None and os.path.isdir(self._verified[0]):
            return self._verified[0]
        self._verified = None
        for _, path in self._snapshots():
            try:
                self._verified = (path, self.verify(path))
                return path
            except CheckpointError as exc:
                warnings.warn(f"skipping a damaged checkpoint: {exc}", stacklevel=2)
        if os.path.exists(os.path.join(self.folder, "meta.json")):
            warnings.warn(f"{self.folder}: a checkpoint of the old format (no manifest) is ignored", stacklevel=2)
        return None

    def exists(self) -> bool:
        """Whether a complete snapshot can be resumed from."""
        return self.latest() is not None

    def read_meta(self) -> dict[str, Any]:
        """The job's progress record of the newest complete snapshot."""
        if self.latest() is None:
            raise CheckpointError(f"{self.folder}: no complete checkpoint")
        assert self._verified is not None
        return dict(self._verified[1]["meta"])

    # -- saving -----------------------------------------------------------------------------------------------------
    def _collect_garbage(self, anchor: str) -> None:
        """Keep ``anchor`` (the snapshot just saved or loaded), anything newer and the ``keep - 1`` snapshots just
        before it; drop older ones, and the staging / trash folders of writers that are gone (killed midway)."""
        anchor_number = int(_SNAPSHOT.match(os.path.basename(anchor)).group(1))  # type: ignore[union-attr]
        older = [path for number, path in self._snapshots() if number < anchor_number]
        for path in older[self.keep - 1:]:
            self._remove_tree(path)
        _sweep_dead_writers(self.folder)

    @staticmethod
    def _remove_tree(path: str) -> None:
        # Renamed away first, so that a kill during the removal never leaves a half-deleted snapshot under its name.
        trash = os.path.join(os.path.dirname(path), f".trash-{os.getpid()}-{os.path.basename(path)}")
        os.rename(path, trash)
        shutil.rmtree(trash, ignore_errors=True)

    def save(self, model: BaseAlgorithm, meta: dict[str, Any], venv: VecEnv | None = None,
             callback: Any = None) -> str:
        """Save everything as a new snapshot and return its path; ``callback`` is anything with ``save(path)``
        (e.g. a ``GoalGANCallback``). ``meta`` must be JSON-serialisable."""
        os.makedirs(self.folder, exist_ok=True)
        snapshots = self._snapshots()
        number = (snapshots[0][0] if snapshots else 0) + 1
        staging = os.path.join(self.folder, f".staging-{os.getpid()}-{number:06d}")
        shutil.rmtree(staging, ignore_errors=True)
        os.makedirs(staging)
        model.save(os.path.join(staging, "model.zip"))
        counts: dict[str, Any] = {"num_timesteps": int(model.num_timesteps)}
        if isinstance(model, OffPolicyAlgorithm) and model.replay_buffer is not None:
            model.save_replay_buffer(os.path.join(staging, "replay_buffer.pkl"))
            counts.update(replay_buffer_pos=int(model.replay_buffer.pos), replay_buffer_full=bool(
                model.replay_buffer.full))
        if isinstance(venv, VecNormalize):
            venv.save(os.path.join(staging, "vecnormalize.pkl"))
            counts["vecnormalize_count"] = _normalizer_count(venv)
        if callback is not None:
            callback.save(os.path.join(staging, "callback.pt"))
        th.save(_rng_states(), os.path.join(staging, "rng.pt"))
        files = {}
        for name in sorted(os.listdir(staging)):
            size, sha = _digest(os.path.join(staging, name))
            files[name] = {"size": size, "sha256": sha}
        manifest = {"format": FORMAT, "number": number, "files": files, "counts": counts, "meta": meta}
        with open(os.path.join(staging, MANIFEST), "w") as f:
            json.dump(manifest, f, default=_to_json)
            f.flush()
            os.fsync(f.fileno())
        fsync_dir(staging)
        final = os.path.join(self.folder, f"ckpt-{number:06d}")
        os.rename(staging, final)  # the commit point
        fsync_dir(self.folder)
        self._verified = (final, manifest)
        self._collect_garbage(final)
        return final

    # -- loading ----------------------------------------------------------------------------------------------------
    def _load_snapshot(self, path: str, manifest: dict[str, Any], model_class: type[BaseAlgorithm], venv: VecEnv,
                       callback: Any, load_kwargs: dict[str, Any]) -> tuple[Any, VecEnv, dict[str, Any]]:
        files = manifest["files"]

        def need(name: str) -> str:
            if name not in files:
                raise CheckpointError(f"{path}: no {name}, which this job needs")
            return os.path.join(path, name)

        counts = manifest["counts"]
        if isinstance(venv, VecNormalize):
            venv = VecNormalize.load(need("vecnormalize.pkl"), venv.venv)
            if _normalizer_count(venv) != counts.get("vecnormalize_count"):
                raise CheckpointError(f"{path}/vecnormalize.pkl: statistics of {_normalizer_count(venv)} observations, "
                                      f"the manifest says {counts.get('vecnormalize_count')}")
        model = model_class.load(need("model.zip"), env=venv, **{"device": "cpu", **load_kwargs})
        if int(model.num_timesteps) != counts.get("num_timesteps"):
            raise CheckpointError(f"{path}/model.zip: {model.num_timesteps} env steps, the manifest says "
                                  f"{counts.get('num_timesteps')}")
        if isinstance(model, OffPolicyAlgorithm):
            model.load_replay_buffer(need("replay_buffer.pkl"))
            buffer = model.replay_buffer
            if (int(buffer.pos), bool(buffer.full)) != (counts.get("replay_buffer_pos"),
                                                         counts.get("replay_buffer_full")):
                raise CheckpointError(f"{path}/replay_buffer.pkl: position {buffer.pos} (full={buffer.full}), the "
                                      f"manifest says {counts.get('replay_buffer_pos')} "
                                      f"(full={counts.get('replay_buffer_full')})")
        if callback is not None:
            callback.load(need("callback.pt"))
        return model, venv, _read_rng_states(need("rng.pt"))

    def load(self, model_class: type[BaseAlgorithm], venv: VecEnv, callback: Any = None,
             **load_kwargs: Any) -> tuple[Any, VecEnv, dict[str, Any]]:
        """The newest complete snapshot's model on ``venv`` (re-wrapped in the saved VecNormalize if ``venv`` is
        one), the callback's state loaded into ``callback``, the RNG states restored; returns
        ``(model, venv, meta)`` with ``meta["resumed"]`` incremented. A snapshot that fails to load is reported
        and the previous one tried; :class:`CheckpointError` if none loads."""
        errors: list[str] = []
        failed: list[str] = []
        for _, path in self._snapshots():
            try:
                cached = self._verified is not None and self._verified[0] == path
                manifest = self._verified[1] if cached else self.verify(path)  # type: ignore[index]
                model, loaded_venv, rng = self._load_snapshot(path, manifest, model_class, venv, callback,
                                                              load_kwargs)
            except Exception as exc:  # noqa: BLE001 - a part that does not load, whatever its loader raises
                if not isinstance(exc, CheckpointError):
                    exc = CheckpointError(f"{path}: does not load ({type(exc).__name__}: {str(exc)[:300]})")
                errors.append(str(exc))
                failed.append(path)
                warnings.warn(f"skipping a checkpoint that does not load: {exc}", stacklevel=2)
                continue
            _set_rng_states(rng)
            self._verified = (path, manifest)
            # Newer snapshots that failed are dropped (reported above): left in place they would count among the
            # ``keep`` newest at the next save and push the good one just loaded out.
            for damaged in failed:
                self._remove_tree(damaged)
            self._collect_garbage(path)
            meta = dict(manifest["meta"])
            meta["resumed"] = meta.get("resumed", 0) + 1
            loaded_venv.seed((model.seed or 0) + 1_000_003 * meta["resumed"])
            return model, loaded_venv, meta
        raise CheckpointError(f"{self.folder}: no checkpoint loads" + "".join(f"\n  {e}" for e in errors))

    def remove(self) -> None:
        """Delete the whole checkpoint folder (renamed away first: a kill midway leaves no half folder)."""
        self._verified = None
        if os.path.isdir(self.folder):
            self._remove_tree(self.folder)
        parent = os.path.dirname(os.path.abspath(self.folder))
        if os.path.isdir(parent):
            _sweep_dead_writers(parent)  # a whole folder left in the trash by a kill during an earlier remove()
