"""benchmarks/goalgan_coverage.py: a job with a checkpoint resumes (its partial CSV kept) or, once finished, extends
to a larger budget; one without restarts."""

from __future__ import annotations

import importlib.util
import json
import os

from sb3_goalgan.goalgan.experiment import CurriculumRun

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _load_script():
    spec = importlib.util.spec_from_file_location("goalgan_coverage", os.path.join(ROOT, "benchmarks",
                                                                                   "goalgan_coverage.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_job_resumes_from_its_checkpoint_or_restarts(tmp_path, monkeypatch):
    bench = _load_script()
    monkeypatch.setattr(bench, "RESULTS", str(tmp_path))
    calls = []

    def fake_run_curriculum(env_id, **kwargs):  # the training itself is tested in tests/goalgan
        calls.append(dict(kwargs, csv_existed=os.path.exists(kwargs["csv_path"])))
        return CurriculumRun(rows=[dict(method="goalgan", env=env_id, seed=0, env_steps=kwargs["total_env_steps"],
                                        coverage=0.5)])

    monkeypatch.setattr(bench, "run_curriculum", fake_run_curriculum)
    name = bench.job_name("umaze_sac", "PointMaze_UMaze-v3", "goalgan", 0)
    csv_path, checkpoints = tmp_path / f"{name}.csv", tmp_path / "checkpoints"
    # A complete (empty) snapshot, as TrainingCheckpoint.save leaves it.
    (checkpoints / name / "ckpt-000001").mkdir(parents=True)
    (checkpoints / name / "ckpt-000001" / "manifest.json").write_text(
        json.dumps(dict(format=1, number=1, files={}, counts={}, meta={})))
    csv_path.write_text("rows measured before the interruption\n")

    args = ("umaze_sac", "PointMaze_UMaze-v3", "goalgan", 0, 300_000, None, 0)
    bench.run_job(*args, checkpoints=str(checkpoints))
    assert calls[-1]["csv_existed"] and calls[-1]["checkpoint_dir"] == str(checkpoints / name)
    assert calls[-1]["total_env_steps"] == 300_000
    summary = json.loads((tmp_path / f"{name}.json").read_text())
    assert summary["final_coverage"] == 0.5 and summary["callback_kwargs"]["label_source"] == "both"

    assert calls[-1]["keep_checkpoint"]  # so a finished job can be extended
    bench.run_job(*args, checkpoints=str(checkpoints))  # done: skipped
    assert len(calls) == 1
    longer = ("umaze_sac", "PointMaze_UMaze-v3", "goalgan", 0, 400_000, None, 0)
    bench.run_job(*longer, checkpoints=str(checkpoints))  # a larger budget extends the finished job
    assert len(calls) == 2 and calls[-1]["total_env_steps"] == 400_000 and calls[-1]["csv_existed"]

    (checkpoints / name / "ckpt-000001" / "manifest.json").unlink()
    bench.run_job(*longer, checkpoints=str(checkpoints))  # done, no checkpoint to extend: skipped
    assert len(calls) == 2
    (tmp_path / f"{name}.json").unlink()
    bench.run_job(*args, checkpoints=str(checkpoints))  # no checkpoint: a stale CSV is dropped, the job restarts
    assert len(calls) == 3 and not calls[-1]["csv_existed"]
