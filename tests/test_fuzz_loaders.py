"""Fuzz tests of the package's loaders (the curriculum file excepted: tests/goalgan): training checkpoints, the
goalGAIL zip's discriminator member, demonstration archives, local Minari datasets and results CSV / JSON files.

Every damaged input (random bytes, truncations, edited manifests, pickle payloads) must give a clear error of the
loader's own kind, naming the file; no foreign code may run (a pickle payload that would create a marker file must
not create it); and every other file must stay as it was. Deterministic (seeded) and small: a few seconds.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import shutil
import sys
import warnings
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC, HerReplayBuffer

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.checkpoint import CheckpointError, TrainingCheckpoint
from sb3_goalgan.common.io import DamagedFileError, atomic_write_text, read_json
from sb3_goalgan.common.results import DamagedResultsError, read_rows, write_rows
from sb3_goalgan.demos import DemonstrationError, Demonstrations
from sb3_goalgan.experiments.curriculum import make_curriculum_env

PM2 = "sb3_goalgan/PointMass2D-v0"
RNG = np.random.default_rng(2026)


class _WritesMarker:
    """Unpickling this object calls ``open(marker, "w")``, creating the marker file: proof that code ran."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (self.marker, "w")


def _snapshot_bytes(folder: str) -> dict[str, bytes]:
    return {os.path.join(root, name): open(os.path.join(root, name), "rb").read()
            for root, _, names in os.walk(folder) for name in names}


def _damages(data: bytes, flips: int = 3) -> list[tuple[str, bytes]]:
    """Random bytes of a few sizes, truncations at several places, and single-byte flips."""
    out = [(f"random{n}", RNG.bytes(n)) for n in (0, 1, 7, 64, 1000)]
    out += [(f"cut{k}", data[: len(data) * k // 8]) for k in (0, 1, 4, 7)]
    for i in RNG.integers(0, len(data), size=flips):
        flipped = bytearray(data)
        flipped[i] ^= 0xFF
        out.append((f"flip{i}", bytes(flipped)))
    return out


# -- checkpoints -----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def checkpoint_folder(tmp_path_factory) -> str:
    """Two complete snapshots (100 and 200 env steps) of a tiny SAC + HER job: the pristine copy."""
    env = make_curriculum_env(PM2, seed=0)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=10_000, batch_size=16,
                buffer_size=500, policy_kwargs=dict(net_arch=[8]), seed=0, device="cpu").learn(100)
    folder = str(tmp_path_factory.mktemp("ckpt") / "job")
    ckpt = TrainingCheckpoint(folder)
    ckpt.save(model, {"step": 100})
    model.learn(100, reset_num_timesteps=False)
    ckpt.save(model, {"step": 200})
    return folder


def _fresh(checkpoint_folder: str, tmp_path) -> tuple[str, str, str]:
    folder = str(tmp_path / "job")
    os.makedirs(tmp_path, exist_ok=True)
    shutil.copytree(checkpoint_folder, folder)
    older, newer = sorted(os.path.join(folder, n) for n in os.listdir(folder))
    return folder, older, newer


def _load_falls_back(folder: str, older: str, newer: str) -> None:
    """The newer snapshot is refused with a message naming it; the older one loads and stays byte-identical."""
    kept = _snapshot_bytes(older)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, _, meta = TrainingCheckpoint(folder).load(SAC, make_curriculum_env(PM2, seed=0))
    assert meta["step"] == 100
    assert any(newer in str(w.message) for w in caught), [str(w.message) for w in caught]
    assert _snapshot_bytes(older) == kept


@pytest.mark.parametrize("part", ["manifest.json", "rng.pt", "model.zip", "replay_buffer.pkl"])
def test_damaged_checkpoint_parts_are_refused(checkpoint_folder, tmp_path, part):
    pristine = open(os.path.join(checkpoint_folder, os.listdir(checkpoint_folder)[-1], part), "rb").read()
    for i, (label, data) in enumerate(_damages(pristine, flips=1)):
        folder, older, newer = _fresh(checkpoint_folder, tmp_path / f"{label}-{i}")
        with open(os.path.join(newer, part), "wb") as f:
            f.write(data)
        with pytest.raises(CheckpointError, match=os.path.basename(newer)):
            TrainingCheckpoint.verify(newer)  # caught by the manifest (size / SHA-256) or the manifest's own check
        _load_falls_back(folder, older, newer)


@pytest.mark.parametrize("part", ["rng.pt", "replay_buffer.pkl"])
def test_forged_checkpoint_parts_are_refused_by_their_loader(checkpoint_folder, tmp_path, part, relist):
    """Damage that a forger vouches for in the manifest: the part's own loader refuses it, naming the snapshot
    (``model.zip`` is SB3's pickle by design: not to be taken from others, README)."""
    pristine = open(os.path.join(checkpoint_folder, os.listdir(checkpoint_folder)[-1], part), "rb").read()
    for i, (label, data) in enumerate(_damages(pristine, flips=0)[::2]):
        folder, older, newer = _fresh(checkpoint_folder, tmp_path / f"{label}-{i}")
        with open(os.path.join(newer, part), "wb") as f:
            f.write(data)
        relist(newer, part)
        _load_falls_back(folder, older, newer)


@pytest.mark.parametrize("edit", ["files_not_a_dict", "entry_not_a_dict", "size_string", "bad_sha", "path_name",
                                  "unknown_part", "no_counts", "meta_list", "format_2", "not_an_object",
                                  "drop_rng", "wrong_counts"])
def test_edited_manifests_are_refused(checkpoint_folder, tmp_path, edit):
    folder, older, newer = _fresh(checkpoint_folder, tmp_path)
    path = os.path.join(newer, "manifest.json")
    manifest = json.load(open(path))
    files = manifest["files"]
    edited: object = {
        "files_not_a_dict": {**manifest, "files": list(files)},
        "entry_not_a_dict": {**manifest, "files": {**files, "rng.pt": "abc"}},
        "size_string": {**manifest, "files": {**files, "rng.pt": {**files["rng.pt"], "size": "12"}}},
        "bad_sha": {**manifest, "files": {**files, "rng.pt": {**files["rng.pt"], "sha256": "zz"}}},
        "path_name": {**manifest, "files": {**files, "../../outside.pkl": files["rng.pt"]}},
        "unknown_part": {**manifest, "files": {**files, "extra.pkl": files["rng.pt"]}},
        "no_counts": {k: v for k, v in manifest.items() if k != "counts"},
        "meta_list": {**manifest, "meta": [1, 2]},
        "format_2": {**manifest, "format": 2},
        "not_an_object": [manifest],
        "drop_rng": {**manifest, "files": {k: v for k, v in files.items() if k != "rng.pt"}},
        "wrong_counts": {**manifest, "counts": {**manifest["counts"], "num_timesteps": 7}},
    }[edit]
    atomic_write_text(path, json.dumps(edited))
    _load_falls_back(folder, older, newer)


def test_checkpoint_payloads_run_no_code(checkpoint_folder, tmp_path, relist):
    marker = tmp_path / "marker"
    folder, older, newer = _fresh(checkpoint_folder, tmp_path)
    # rng.pt as a plain pickle and as a torch file holding the payload, each with a forged manifest.
    for writer in (lambda f: pickle.dump(_WritesMarker(str(marker)), f),
                   lambda f: th.save({"torch": _WritesMarker(str(marker)), "numpy": {}, "python": ()}, f)):
        with open(os.path.join(newer, "rng.pt"), "wb") as f:
            writer(f)
        relist(newer, "rng.pt")
        _load_falls_back(folder, older, newer)
        assert not marker.exists()
        folder, older, newer = _fresh(checkpoint_folder, tmp_path / f"again{len(os.listdir(tmp_path))}")
        marker_left = marker.exists()
        assert not marker_left
    # Files the manifest does not list are never read, whatever their names.
    for name in ("callback.pt", "vecnormalize.pkl", "notes.pkl"):
        with open(os.path.join(newer, name), "wb") as f:
            pickle.dump(_WritesMarker(str(marker)), f)
    _, _, meta = TrainingCheckpoint(folder).load(SAC, make_curriculum_env(PM2, seed=0))
    assert meta["step"] == 200 and not marker.exists()


# -- the goalGAIL zip's discriminator member -------------------------------------------------------------------------
def test_goalgail_discriminator_member_runs_no_code(tmp_path):
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "goalgail"))
    from goalgail_helpers import EP_LEN, TINY, CountingGoalEnv, counting_demos
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_goalgan.goalgail import GoalGAIL
    from sb3_goalgan.goalgail.goalgail import DISCRIMINATOR_MEMBER

    venv = DummyVecEnv([lambda: CountingGoalEnv(EP_LEN)])
    path, forged = tmp_path / "g.zip", tmp_path / "forged.zip"
    GoalGAIL("MultiInputPolicy", venv, demonstrations=counting_demos(), **TINY).save(path)
    marker = tmp_path / "marker"
    payload = io.BytesIO()
    th.save({"discriminator": _WritesMarker(str(marker))}, payload)
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(forged, "w") as dst:
        for name in src.namelist():
            dst.writestr(name, payload.getvalue() if name == DISCRIMINATOR_MEMBER else src.read(name))
    with pytest.raises(Exception, match="Weights only load failed"):
        GoalGAIL.load(forged, env=venv, device="cpu")
    assert not marker.exists()
    GoalGAIL.load(path, env=venv, device="cpu")  # the original is intact


# -- demonstrations --------------------------------------------------------------------------------------------------
def test_demonstration_archives_are_refused_without_running_code(tmp_path):
    lengths = np.array([3, 2])
    demos = Demonstrations(observation=np.zeros((7, 2), np.float32), achieved_goal=np.zeros((7, 2), np.float32),
                           desired_goal=np.zeros((7, 2), np.float32), episode_lengths=lengths,
                           actions=np.zeros((5, 2), np.float32))
    good = tmp_path / "good.npz"
    demos.save(good)
    kept = good.read_bytes()
    marker = tmp_path / "marker"
    cases = _damages(kept)
    evil = io.BytesIO()
    with zipfile.ZipFile(evil, "w") as archive:
        archive.writestr("observation.npy", pickle.dumps(_WritesMarker(str(marker))))
    cases.append(("pickle_member", evil.getvalue()))
    cases.append(("plain_pickle", pickle.dumps(_WritesMarker(str(marker)))))
    for i, (label, data) in enumerate(cases):
        path = tmp_path / f"{label}-{i}.npz"
        path.write_bytes(data)
        try:
            loaded = Demonstrations.load(path)
        except DemonstrationError as exc:
            assert str(path) in str(exc)
        else:  # a flip inside a stored number: still a valid, finite dataset of the same layout
            assert label.startswith("flip") and loaded.n_episodes == 2
    assert not marker.exists() and good.read_bytes() == kept


# -- Minari in -------------------------------------------------------------------------------------------------------
def test_damaged_minari_datasets_are_refused(tmp_path, monkeypatch, random_steps):
    minari = pytest.importorskip("minari")
    from minari.data_collector import EpisodeBuffer

    from sb3_goalgan.demos import load_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    env = gym.make(PM2)
    buffers = []
    for i in range(2):
        observations, actions = random_steps(env, 3, seed=i)
        buffers.append(EpisodeBuffer(id=i, seed=i, observations={k: np.stack([o[k] for o in observations])
                                                                 for k in observations[0]},
                                     actions=np.stack(actions), rewards=[0.0] * 3, terminations=[False] * 3,
                                     truncations=[False, False, True], infos={}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers("fuzz/pm/expert-v0", buffers, env=env, algorithm_name="scripted")
    root = tmp_path / "datasets" / "fuzz" / "pm" / "expert-v0"
    assert load_minari(root).n_episodes == 2
    pristine = tmp_path / "pristine"
    shutil.copytree(root, pristine)
    for part in ("data/main_data.hdf5", "data/metadata.json"):
        original = (pristine / part).read_bytes()
        for _label, data in _damages(original)[:9]:  # random bytes and truncations
            (root / part).write_bytes(data)
            with pytest.raises(DemonstrationError, match="fuzz/pm/expert-v0"):
                load_minari(root)
        (root / part).write_bytes(original)
    assert load_minari(root).n_episodes == 2


# -- results CSV / JSON ----------------------------------------------------------------------------------------------
def test_damaged_results_files_are_refused(tmp_path):
    path = tmp_path / "job.csv"
    rows = [dict(method="goalgan", env="E", seed="0", env_steps=s, coverage=c) for s, c in ((0, 0.1), (5000, 0.9))]
    write_rows(path, rows, "coverage")
    good = path.read_bytes()
    for _label, data in _damages(good) + [("nul", good.replace(b"0.9", b"0\x009")),
                                         ("latin1", good.replace(b"goalgan", b"goal\xe9an"))]:
        path.write_bytes(data)
        try:
            parsed = read_rows(path)
        except DamagedResultsError as exc:
            assert str(path) in str(exc)
        else:  # a cut at a line end, or a flip inside a text field or a digit: well-formed rows
            assert all(isinstance(r["env_steps"], int) and isinstance(r["coverage"], float) for r in parsed)
    summary = tmp_path / "job.json"
    summary.write_text(json.dumps({"env_steps": 5000, "final_coverage": 0.9}))
    good = summary.read_bytes()
    for label, data in _damages(good):
        summary.write_bytes(data)
        try:
            read_json(summary)
        except DamagedFileError as exc:
            assert str(summary) in str(exc)
        else:  # a flip inside a number or a name can leave valid JSON; nothing else may
            assert label.startswith("flip")
