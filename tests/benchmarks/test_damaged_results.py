"""A damaged results CSV is reported (file, line) and repaired from the job's JSON or checkpoint, or refused; a
finished job is not extended with other ``--overrides`` under the same name."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import sys

import pytest

from sb3_goalgan.common.results import DamagedResultsError, read_rows, write_rows

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
JOB = "umaze_sac__PointMaze_UMaze-v3__goalgan__s0"


@pytest.fixture(scope="module")
def agg():
    spec = importlib.util.spec_from_file_location("aggregate", os.path.join(ROOT, "benchmarks", "aggregate.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules["aggregate"] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("aggregate", None)


def _rows(steps=(0, 9_000, 18_000, 27_000, 31_000), coverage=(0.1, 0.4, 0.8, 0.95, 1.0)):
    return [dict(method="goalgan", env="PointMaze_UMaze-v3", seed="0", env_steps=s, coverage=c)
            for s, c in zip(steps, coverage)]


def _job(folder, curve: bool = False) -> tuple[str, str]:
    csv_path, json_path = os.path.join(folder, JOB + ".csv"), os.path.join(folder, JOB + ".json")
    write_rows(csv_path, _rows(), "coverage")
    summary = dict(method="goalgan", env="PointMaze_UMaze-v3", seed=0, env_steps=31_000, final_coverage=1.0)
    if curve:
        summary["curve"] = [[r["env_steps"], r["coverage"]] for r in _rows()]
    with open(json_path, "w") as f:
        json.dump(summary, f)
    return csv_path, json_path


def _cut(path: str, n_bytes: int) -> None:
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) - n_bytes)


@pytest.mark.parametrize("cut, message", [
    (3, r"line 6: the last line has no line break"),  # "...,31000,1." : coverage 1.0 would read as 1.
    (5, r"line 6: coverage is '', not a number"),  # "...,31000,"
    (10, r"line 6: 4 values for 5 columns"),  # "...,0,31", inside env_steps: was a TypeError in report.py
])
def test_a_cut_csv_is_named_with_its_line(tmp_path, cut, message):
    csv_path, _ = _job(tmp_path)
    _cut(csv_path, cut)
    with pytest.raises(DamagedResultsError, match=f"{csv_path}, {message}"):
        read_rows(csv_path)


def test_garbled_number_is_named(tmp_path):
    csv_path, _ = _job(tmp_path)
    text = open(csv_path).read().replace("18000,0.8", "18000,0.8x")
    open(csv_path, "w").write(text)
    with pytest.raises(DamagedResultsError, match=r"line 4: coverage is '0.8x', not a number"):
        read_rows(csv_path)


def test_finished_job_is_repaired_from_its_json_or_checkpoint_or_refused(agg, tmp_path):
    # From the JSON's curve (goalGAIL jobs keep one).
    csv_path, json_path = _job(tmp_path, curve=True)
    _cut(csv_path, 10)
    with pytest.warns(UserWarning, match=r"line 6: 4 values for 5 columns.*repaired from its JSON's curve"):
        info, rows = agg.read_finished_job(csv_path, json_path)
    assert rows[-1]["env_steps"] == 31_000 and rows[-1]["coverage"] == 1.0
    assert [r["env_steps"] for r in read_rows(csv_path)] == [0, 9_000, 18_000, 27_000, 31_000]  # rewritten

    # From the checkpoint's rows (Goal GAN jobs keep their last checkpoint).
    folder = tmp_path / "ckpt_case"
    folder.mkdir()
    csv_path, json_path = _job(folder)
    snapshot = folder / "checkpoints" / JOB / "ckpt-000001"
    snapshot.mkdir(parents=True)
    (snapshot / "manifest.json").write_text(json.dumps(dict(format=1, number=1, files={},
                                                            counts={"num_timesteps": 30_000},
                                                            meta={"rows": _rows()})))
    _cut(csv_path, 3)
    with pytest.warns(UserWarning, match="repaired from its checkpoint"):
        groups = agg.load_groups(str(folder), "coverage", finished_only=True)
    steps, values = groups[("umaze_sac", "PointMaze_UMaze-v3", "goalgan")].curves[0]
    assert steps[-1] == 31_000 and values[-1] == 1.0  # not 0.000 at 27k

    # A CSV that reads but ends where the JSON does not (rows lost): repaired the same way, else refused.
    write_rows(csv_path, _rows()[:-1], "coverage")
    with pytest.warns(UserWarning, match="its last row is at 27000 env steps, the JSON says 31000"):
        agg.read_finished_job(csv_path, json_path)
    os.remove(snapshot / "manifest.json")
    _cut(csv_path, 10)
    before = open(csv_path, "rb").read()
    with pytest.raises(DamagedResultsError, match=r"line 6: 4 values for 5 columns.*refused"):
        agg.finished_jobs(str(folder))
    assert open(csv_path, "rb").read() == before  # refused: left as it was


def test_extending_a_finished_job_with_other_overrides_is_refused(bench, tmp_path, monkeypatch):
    import sb3_goalgan.experiments.curriculum as curriculum

    def fake_run_curriculum(env_id, **kwargs):
        return curriculum.CurriculumRun(rows=[dict(method=kwargs["method"], env=env_id, seed=kwargs["seed"],
                                                   env_steps=kwargs["total_env_steps"], coverage=0.5)])

    monkeypatch.setattr(curriculum, "run_curriculum", fake_run_curriculum)
    results = str(tmp_path)
    job = bench.Job("umaze_sac", "PointMaze_UMaze-v3", "goalgan", 0, steps=1000,
                    overrides='{"curriculum": {"n_goals": 20}}')
    paths = job.paths(results)
    manifest = os.path.join(paths["checkpoint"], "ckpt-000001", "manifest.json")
    os.makedirs(os.path.dirname(manifest))
    with open(manifest, "w") as f:
        json.dump(dict(format=1, number=1, files={}, counts={"num_timesteps": 0}, meta={}), f)
    assert bench.run_one(job, results, verbose=0) == 0
    assert json.loads(read_json_overrides(paths["json"])) == {"curriculum": {"n_goals": 20}}
    other = dataclasses.replace(job, steps=2000, overrides='{"curriculum": {"n_goals": 50}}')
    with pytest.raises(SystemExit, match=r'finished with --overrides \{"curriculum": \{"n_goals": 20\}\}; extending '
                                         r'it with --overrides \{"curriculum": \{"n_goals": 50\}\}.*own --tag'):
        bench.run_one(other, results, verbose=0)
    argv = ["--suite", "umaze_sac", "--envs", "PointMaze_UMaze-v3", "--methods", "goalgan", "--seeds", "0",
            "--steps", "2000", "--results", results]
    with pytest.raises(SystemExit, match="extending it with --overrides \\(none\\)"):
        bench.main(argv)  # refused before any job starts
    assert bench.run_one(dataclasses.replace(job, steps=2000), results, verbose=0) == 0  # same overrides: extends
    # A JSON of an older runner (no "overrides" key): read from its command.
    summary = json.load(open(paths["json"]))
    del summary["overrides"]
    json.dump(summary, open(paths["json"], "w"))
    with pytest.raises(SystemExit, match="finished with --overrides"):
        bench.run_one(dataclasses.replace(other, steps=3000), results, verbose=0)


def read_json_overrides(path: str) -> str:
    return json.load(open(path))["overrides"]
