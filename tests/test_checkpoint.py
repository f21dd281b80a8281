"""TrainingCheckpoint is all-or-nothing: a damaged snapshot is reported and the previous one used, and a job
killed (SIGKILL) in the middle of any write resumes and finishes with consistent counts and CSV rows."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from stable_baselines3 import SAC, HerReplayBuffer

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.checkpoint import CheckpointError, TrainingCheckpoint
from sb3_goalgan.common.io import atomic_write_text
from sb3_goalgan.experiments.curriculum import make_curriculum_env

PM2 = "sb3_goalgan/PointMass2D-v0"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _sac(env, steps: int):
    # learning_starts beyond the budget: the model only collects (a checkpoint test needs no gradient step).
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=10_000, batch_size=16,
                buffer_size=2_000, policy_kwargs=dict(net_arch=[8]), seed=0, device="cpu")
    return model.learn(steps)


def test_damaged_newest_snapshot_falls_back_to_the_previous_one(tmp_path):
    env = make_curriculum_env(PM2, seed=0)
    model = _sac(env, 100)
    ckpt = TrainingCheckpoint(str(tmp_path / "job"), keep=2)
    first = ckpt.save(model, {"step": 100})
    model.learn(100, reset_num_timesteps=False)
    second = ckpt.save(model, {"step": 200})
    model.learn(100, reset_num_timesteps=False)
    third = ckpt.save(model, {"step": 300})
    assert not os.path.exists(first) and os.path.isdir(second)  # only the newest two are kept

    for damage, expected in [
        (lambda p: open(os.path.join(p, "model.zip"), "r+b").truncate(10), "model.zip: 10 bytes"),
        (lambda p: os.remove(os.path.join(p, "rng.pt")), "rng.pt: missing"),
        (lambda p: _flip_byte(os.path.join(p, "replay_buffer.pkl")), "replay_buffer.pkl: content differs"),
        (lambda p: open(os.path.join(p, "manifest.json"), "r+b").truncate(20), "manifest.json: not valid JSON"),
    ]:
        _copy_tree(third, third + ".good")
        damage(third)
        fresh = TrainingCheckpoint(ckpt.folder)
        with pytest.warns(UserWarning, match=expected):
            assert fresh.latest() == second
        loaded, _, meta = fresh.load(SAC, make_curriculum_env(PM2, seed=0))
        assert meta["step"] == 200 and loaded.num_timesteps == 200 and loaded.replay_buffer.pos == 200
        assert not os.path.exists(third)
        _restore(third)

    # A damaged newest snapshot is dropped once the previous one has loaded, so that the next save keeps that
    # good one as its fallback (instead of the damaged one).
    _copy_tree(third, third + ".good")
    open(os.path.join(third, "rng.pt"), "r+b").truncate(3)
    fresh = TrainingCheckpoint(ckpt.folder, keep=2)
    with pytest.warns(UserWarning, match="rng.pt"):
        loaded, _, _ = fresh.load(SAC, make_curriculum_env(PM2, seed=0))
    newest = fresh.save(loaded, {"step": 200})
    assert sorted(os.listdir(ckpt.folder)) == sorted(
        [os.path.basename(second), os.path.basename(newest), os.path.basename(third) + ".good"])
    shutil.rmtree(newest)
    os.rename(third + ".good", third)

    # Both damaged: nothing to resume from, and load says what is wrong with each.
    os.remove(os.path.join(third, "model.zip"))
    open(os.path.join(second, "replay_buffer.pkl"), "r+b").truncate(100)
    fresh = TrainingCheckpoint(ckpt.folder)
    with pytest.warns(UserWarning):
        assert not fresh.exists()
    with pytest.warns(UserWarning), pytest.raises(CheckpointError, match="model.zip: missing(.|\n)*replay_buffer"):
        fresh.load(SAC, make_curriculum_env(PM2, seed=0))
    fresh.remove()
    assert not os.path.exists(ckpt.folder)


def _flip_byte(path: str) -> None:
    with open(path, "r+b") as f:
        f.seek(os.path.getsize(path) // 2)
        byte = f.read(1)
        f.seek(-1, os.SEEK_CUR)
        f.write(bytes([byte[0] ^ 0xFF]))


def _copy_tree(src: str, dst: str) -> None:
    shutil.copytree(src, dst)


def _restore(path: str) -> None:
    shutil.rmtree(path, ignore_errors=True)  # a damaged snapshot is dropped by the load that fell back
    os.rename(path + ".good", path)


def test_atomic_write_text_keeps_the_old_file_when_killed(tmp_path):
    path = tmp_path / "rows.csv"
    atomic_write_text(str(path), "old\n")
    code = textwrap.dedent(f"""
        import os, signal
        import sb3_goalgan.common.io as io_module
        def kill(*args):
            os.kill(os.getpid(), signal.SIGKILL)
        io_module.os.replace = kill
        io_module.atomic_write_text({str(path)!r}, "new\\n" * 1000)
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT)
    assert proc.returncode == -signal.SIGKILL
    assert path.read_text() == "old\n"


# -- a job killed in the middle of a write -----------------------------------------------------------------------
#: The child: a small SAC + HER curriculum job on the 2-D point mass, saved after each of its evaluations at
#: 500, 1000 and 1500 env steps; with KILL set, the process SIGKILLs itself in the middle of one write of the
#: ``at``-th checkpoint (the first one at ``at=1``).
CHILD = textwrap.dedent("""
    import json, os, signal, sys
    import sb3_goalgan.checkpoint as ckpt_module
    from sb3_goalgan.goalgan.callback import GoalGANCallback
    from sb3_goalgan.experiments.curriculum import run_curriculum
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    out, kill = sys.argv[1], json.loads(sys.argv[2])
    saves = {"n": 0}

    def die():
        os.kill(os.getpid(), signal.SIGKILL)

    def half_written(original):
        # Writes the file, cuts it to half its size (a write in progress) and dies: at the kill point only.
        def write(self, path, *args, **kwargs):
            original(self, path, *args, **kwargs)
            if saves["n"] == kill["at"]:
                size = os.path.getsize(path)
                with open(path, "r+b") as f:
                    f.truncate(size // 2)
                die()
        return write

    real_save = ckpt_module.TrainingCheckpoint.save
    def counted_save(self, *args, **kwargs):
        saves["n"] += 1
        return real_save(self, *args, **kwargs)
    ckpt_module.TrainingCheckpoint.save = counted_save
    stage = kill.get("stage")
    if stage == "model":
        BaseAlgorithm.save = half_written(BaseAlgorithm.save)
    elif stage == "replay_buffer":
        OffPolicyAlgorithm.save_replay_buffer = half_written(OffPolicyAlgorithm.save_replay_buffer)
    elif stage == "callback":
        GoalGANCallback.save = half_written(GoalGANCallback.save)
    elif stage in ("manifest", "commit", "garbage"):
        real_rename, real_gc = ckpt_module.os.rename, ckpt_module.TrainingCheckpoint._collect_garbage
        def rename(src, dst):
            if saves["n"] == kill["at"] and stage == "commit":
                die()
            return real_rename(src, dst)
        def gc(self, *args):
            if saves["n"] == kill["at"] and stage == "garbage":
                die()
            return real_gc(self, *args)
        real_fsync_dir = ckpt_module.fsync_dir
        def fsync_dir(path):
            if saves["n"] == kill["at"] and stage == "manifest" and ".staging" in path:
                with open(os.path.join(path, "manifest.json"), "r+b") as f:
                    f.truncate(os.path.getsize(f.name) // 2)
                die()
            return real_fsync_dir(path)
        ckpt_module.os.rename, ckpt_module.TrainingCheckpoint._collect_garbage = rename, gc
        ckpt_module.fsync_dir = fsync_dir
    elif stage == "csv":
        import sb3_goalgan.common.results as results
        real_write = results.atomic_write_text
        def partial_csv(path, text):
            if saves["n"] == kill["at"] - 1 and path.endswith(".csv") and text.count("\\n") == kill["at"] + 2:
                with open(path + ".partial", "w") as f:
                    f.write(text[: len(text) // 2])
                die()
            return real_write(path, text)
        results.atomic_write_text = partial_csv
    run = run_curriculum(
        "sb3_goalgan/PointMass2D-v0", method="goalgan", learner="sac_her", seed=0, total_env_steps=1_500,
        eval_every=500, n_eval_rollouts=1,
        callback_kwargs=dict(n_goals=10, steps_per_iteration=700, labeler="episodes",
                             method=dict(name="goalgan", gan_iterations=3, init_gan_iterations=3, init_episodes=1)),
        learner_kwargs=dict(learning_starts=200, batch_size=16, buffer_size=5_000, policy_kwargs=dict(net_arch=[8])),
        csv_path=os.path.join(out, "job.csv"), checkpoint_dir=os.path.join(out, "ckpt"), keep_checkpoint=True,
    )
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(dict(run.summary(), learner_steps=run.model.num_timesteps,
                       buffer_pos=int(run.model.replay_buffer.pos)), f)
""")


def _run_child(out: str, kill: dict) -> int:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-c", CHILD, out, json.dumps(kill)], cwd=ROOT, env=env,
                          capture_output=True).returncode


@pytest.mark.slow
@pytest.mark.parametrize("stage, at", [
    ("model", 1),  # the first checkpoint half-written: nothing to resume, the job starts over
    ("replay_buffer", 2),
    ("callback", 3),
    ("manifest", 2),
    ("commit", 2),  # killed just before the staging folder is renamed into place
    ("garbage", 3),  # killed after the commit, before the old snapshot is dropped
    ("csv", 2),  # killed while the results CSV is being rewritten
])
def test_job_killed_during_a_write_resumes_consistently(tmp_path, stage, at):
    out = str(tmp_path)
    assert _run_child(out, {"stage": stage, "at": at}) == -signal.SIGKILL
    assert _run_child(out, {}) == 0
    with open(os.path.join(out, "job.csv")) as f:
        rows = list(csv.DictReader(f))
    steps = [int(r["env_steps"]) for r in rows]
    summary = json.load(open(os.path.join(out, "summary.json")))
    # No lost, repeated or out-of-order row; the CSV ends where the job's counters do.
    assert steps[0] == 0 and steps == sorted(set(steps)) and steps[-1] >= 1_500
    assert [s // 500 for s in steps] == list(range(len(steps)))
    assert summary["env_steps"] == steps[-1]
    assert summary["learner_steps"] == summary["buffer_pos"]
    assert summary["learner_env_steps"] + summary["curriculum_env_steps"] == steps[-1]
    # Resumed exactly when a complete checkpoint existed at the kill.
    assert summary["resumed_from_checkpoint"] == (0 if at == 1 else 1)
    ckpt = TrainingCheckpoint(os.path.join(out, "ckpt"))
    assert ckpt.exists() and ckpt.read_meta()["rows"][-1]["env_steps"] == steps[-1]
    leftovers = [n for n in os.listdir(ckpt.folder) if not n.startswith("ckpt-")]
    assert leftovers == [] and len(os.listdir(ckpt.folder)) <= 2
    assert np.isfinite(float(rows[-1]["coverage"]))


class _WritesMarker:
    """Unpickling this object calls ``open(marker, "w")``, creating the marker file: proof that code ran."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (self.marker, "w")


def test_parts_load_without_running_code_and_only_listed_files_are_read(tmp_path, relist):
    import pickle

    import torch as th

    env = make_curriculum_env(PM2, seed=0)
    model = _sac(env, 100)
    ckpt = TrainingCheckpoint(str(tmp_path / "job"))
    first = ckpt.save(model, {"step": 100})
    model.learn(100, reset_num_timesteps=False)
    second = ckpt.save(model, {"step": 200})
    marker = tmp_path / "marker"

    # The RNG states are plain containers: they load with weights_only=True and restore exactly.
    rng = th.load(os.path.join(second, "rng.pt"), weights_only=True)
    assert isinstance(rng["numpy"]["state"]["key"], list) and isinstance(rng["python"], tuple)

    # A file the manifest does not list is never read, whatever its name.
    for name in ("callback.pt", "payload.pkl"):
        with open(os.path.join(second, name), "wb") as f:
            pickle.dump(_WritesMarker(str(marker)), f)
    loaded, _, meta = TrainingCheckpoint(ckpt.folder).load(SAC, make_curriculum_env(PM2, seed=0))
    assert meta["step"] == 200 and not marker.exists()
    for name in ("callback.pt", "payload.pkl"):
        os.remove(os.path.join(second, name))

    # An rng.pt replaced by a pickle payload, with the manifest edited to match: refused by weights_only, nothing
    # runs, the previous snapshot is used and stays intact.
    before = {n: open(os.path.join(first, n), "rb").read() for n in os.listdir(first)}
    with open(os.path.join(second, "rng.pt"), "wb") as f:
        th.save({"torch": _WritesMarker(str(marker))}, f)
    relist(second, "rng.pt")
    with pytest.warns(UserWarning, match=r"rng.pt: not loadable with torch.load\(weights_only=True\)"):
        _, _, meta = TrainingCheckpoint(ckpt.folder).load(SAC, make_curriculum_env(PM2, seed=0))
    assert meta["step"] == 100 and not marker.exists()
    assert {n: open(os.path.join(first, n), "rb").read() for n in os.listdir(first)} == before

    # A manifest naming a path or an unknown part is refused before anything is read.
    manifest_path = os.path.join(first, "manifest.json")
    manifest = json.load(open(manifest_path))
    for bad_name in ("../../elsewhere.pkl", "extra.pkl"):
        edited = dict(manifest, files={**manifest["files"], bad_name: {"size": 1, "sha256": "0" * 64}})
        atomic_write_text(manifest_path, json.dumps(edited))
        with pytest.raises(CheckpointError, match="not a checkpoint part"):
            TrainingCheckpoint.verify(first)
    for bad_entry in ({"size": "1"}, None, {"size": 1, "sha256": "x"}):
        edited = dict(manifest, files={**manifest["files"], "model.zip": bad_entry})
        atomic_write_text(manifest_path, json.dumps(edited))
        with pytest.raises(CheckpointError, match="the entry of model.zip must be"):
            TrainingCheckpoint.verify(first)
    atomic_write_text(manifest_path, json.dumps(dict(manifest, counts=[])))
    with pytest.raises(CheckpointError, match="'counts' must be an object"):
        TrainingCheckpoint.verify(first)
