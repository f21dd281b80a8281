"""benchmarks/run.py, the one benchmark runner: jobs, their commands, resume / skip / extend / restart, the local
pool and Ray, the job lock, processes dying with the runner, zoo rows and summaries; real tiny jobs of each kind."""

from __future__ import annotations

import ast
import dataclasses
import fcntl
import functools
import json
import os
import shlex
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import torch as th

from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.common.io import read_json
from sb3_goalgan.common.results import read_rows, write_rows

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BENCHMARKS = os.path.join(ROOT, "benchmarks")
COLUMNS = ["method", "env", "seed", "env_steps"]

#: A Goal GAN job of a few seconds on the 2-D point mass (a coarse coverage grid), through the committed
#: ``pointmass`` suite: the overrides travel in the job's JSON to its process, which re-imports the suites.
TINY_CURRICULUM = {
    "learner": {"n_steps": 250, "batch_size": 50, "policy_kwargs": "dict(net_arch=[16])"},
    "curriculum": {"n_goals": 10, "steps_per_iteration": 250,
                   "method": {"name": "goalgan", "gan_iterations": 2, "init_gan_iterations": 2, "init_episodes": 1}},
    "wrapper": {"adapter_kwargs": {"grid_spacing": 2.0}},
}


def _lock_is_free(path: str) -> bool:
    fd = os.open(path, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    finally:
        os.close(fd)


# -- jobs and their commands -----------------------------------------------------------------------------------------
def test_job_names_paths_and_subsets(bench, tmp_path):
    suites, results = bench.SUITES, str(tmp_path)
    job = bench.Job("pointmass", "sb3_goalgan/PointMass2D-v0", "uniform", 1)
    assert job.name == "pointmass__sb3_goalgan_PointMass2D-v0__uniform__s1"
    assert bench.Job("umaze_sac", "PointMaze_UMaze-v3", "goalgan", 0, tag="pred").name == (
        "umaze_sac-pred__PointMaze_UMaze-v3__goalgan__s0")
    assert job.budget == suites["pointmass"].steps and dataclasses.replace(job, steps=1234).budget == 1234
    area, ckpt = tmp_path / "goalgan", tmp_path / "goalgan" / "checkpoints"
    assert job.paths(results) == {
        "csv": str(area / f"{job.name}.csv"), "json": str(area / f"{job.name}.json"),
        "checkpoint": str(ckpt / job.name), "lock": str(ckpt / f"{job.name}.lock"),
        "log": str(ckpt / f"{job.name}.log"), "zoo": str(ckpt / "zoo_runs" / job.name),
        "pictures": str(area / "goal_space" / job.name)}
    assert bench.Job("expert", "FetchPickAndPlace-v4", "her", 2).paths(results)["csv"] == str(
        tmp_path / "goalgail" / "expert__FetchPickAndPlace-v4__her__s2.csv")

    pointmass = suites["pointmass"]
    jobs = bench.make_jobs(pointmass)
    assert len(jobs) == len(pointmass.envs) * len(pointmass.seeds) * len(pointmass.methods) == 5 * 3 * 6
    assert len({j.name for j in jobs}) == len(jobs) and "mega" not in pointmass.methods
    # Env-major, then seed: the first jobs are every method on the first env and seed.
    first = jobs[: len(pointmass.methods)]
    assert [j.method for j in first] == list(pointmass.methods)
    assert {(j.env, j.seed) for j in first} == {(pointmass.envs[0], pointmass.seeds[0])}
    subset = bench.make_jobs(pointmass, envs=["sb3_goalgan/PointMass4D-v0"], methods=["goalgan", "uniform"],
                             seeds=[7, 8], steps=100, eval_every=50, tag="t", overrides='{"learner": {}}')
    assert [(j.env, j.method, j.seed, j.steps, j.eval_every, j.tag, j.overrides) for j in subset] == [
        ("sb3_goalgan/PointMass4D-v0", m, s, 100, 50, "t", '{"learner": {}}')
        for s in (7, 8) for m in ("goalgan", "uniform")]
    with pytest.raises(SystemExit, match="no_such_method"):
        bench.make_jobs(pointmass, methods=["goalgan", "no_such_method"])
    with pytest.raises(SystemExit, match=r"suite pointmass: unknown envs \['PointMaze_UMaze-v3'\]"):
        bench.make_jobs(pointmass, envs=["PointMaze_UMaze-v3"])  # has a YAML entry, but is not the suite's
    assert sorted(j.method for j in bench.make_jobs(suites["tiny"])) == ["uniform", "uniform_feasible"]
    for suite in suites.values():  # every suite makes its jobs, of a kind the runner runs
        assert suite.kind in bench.KINDS and bench.make_jobs(suite), suite.name


@pytest.mark.parametrize("job", [
    dict(suite="pointmass", env="sb3_goalgan/PointMass3D-v0", method="goalgan", seed=0),
    dict(suite="umaze_sac_neg", env="PointMaze_UMaze-v3", method="mega", seed=2, steps=12_000, eval_every=1000,
         tag="pred", overrides=json.dumps({"curriculum": {"labeler": "predictor", "note": "a b's \"c\""}})),
    dict(suite="tiny", env="sb3_goalgan/PointMass2D-v0", method="uniform_feasible", seed=5),
])
def test_job_command_round_trips_through_main(bench, tmp_path, monkeypatch, job):
    job = bench.Job(**job)
    seen = []
    monkeypatch.setattr(bench, "run_jobs", lambda jobs, results, *args, **kwargs: seen.append((jobs, results)) or [])
    argv = shlex.split(job.command())
    assert argv[:2] == ["python", "benchmarks/run.py"]
    assert bench.main([*argv[2:], "--results", str(tmp_path)]) == 0
    assert seen == [([job], str(tmp_path))]

    # The internal form of a job process: the job as JSON.
    ran = []
    monkeypatch.setattr(bench, "run_one", lambda *args: ran.append(args))
    assert bench.main(["--job", json.dumps(dataclasses.asdict(job)), "--results", str(tmp_path),
                       "--verbose", "0"]) == 0
    assert ran == [(job, str(tmp_path), 0)]


def test_main_exit_status_and_bad_overrides(bench, tmp_path, monkeypatch, capsys):
    returncodes = []
    monkeypatch.setattr(bench, "run_jobs", lambda jobs, *args, **kwargs: [
        dict(name=j.name, log="x.log", returncode=rc) for j, rc in zip(jobs, returncodes)])
    argv = ["--suite", "tiny", "--results", str(tmp_path)]
    returncodes[:] = [0, bench.BUSY]  # a job locked by a live process is no failure
    assert bench.main(argv) == 0
    returncodes[:] = [0, 1]
    assert bench.main(argv) == 1 and "FAILED: tiny__" in capsys.readouterr().err
    for bad in ("{not json", '{"learners": {}}'):  # a bad JSON or section fails at once, not in every job
        with pytest.raises(SystemExit):
            bench.main([*argv, "--overrides", bad])
    assert "--overrides" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.main(["--results", str(tmp_path)])  # no --suite
    assert bench.main(["--list"]) == 0 and "tiny (zoo, coverage, 2 jobs)" in capsys.readouterr().out


# -- resume, skip, extend, restart -----------------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:skipping a damaged checkpoint")  # the snapshot whose manifest is removed
def test_run_one_resumes_skips_extends_or_restarts(bench, tmp_path, monkeypatch, capsys):
    import sb3_goalgan.experiments.curriculum as curriculum

    calls = []

    def fake_run_curriculum(env_id, **kwargs):  # the training itself: test_curriculum_job_end_to_end below
        calls.append(dict(kwargs, csv_existed=os.path.exists(kwargs["csv_path"])))
        return curriculum.CurriculumRun(rows=[dict(method=kwargs["method"], env=env_id, seed=kwargs["seed"],
                                                   env_steps=kwargs["total_env_steps"], coverage=0.5)])

    monkeypatch.setattr(curriculum, "run_curriculum", fake_run_curriculum)
    results = str(tmp_path)
    job = bench.Job("umaze_sac", "PointMaze_UMaze-v3", "goalgan", 0, steps=300_000)
    paths = job.paths(results)
    # A complete (empty) snapshot, as TrainingCheckpoint.save leaves it, and the rows of the interrupted run.
    manifest = os.path.join(paths["checkpoint"], "ckpt-000001", "manifest.json")
    os.makedirs(os.path.dirname(manifest))
    with open(manifest, "w") as f:
        json.dump(dict(format=1, number=1, files={}, counts={}, meta={}), f)
    with open(paths["csv"], "w") as f:
        f.write("rows measured before the interruption\n")

    assert bench.run_one(job, results, verbose=0) == 0  # resumes: its CSV kept
    call = calls[-1]
    assert call["csv_existed"] and call["checkpoint_dir"] == paths["checkpoint"] and call["keep_checkpoint"]
    assert call["total_env_steps"] == 300_000 and call["eval_every"] == bench.SUITES["umaze_sac"].eval_every
    assert call["method"] == "goalgan" and call["learner"] == "sac_her" and call["reward_type"] == "env"
    assert call["callback_kwargs"]["labeler"] == {"name": "both", "n_rollouts": 1}
    assert call["callback_kwargs"]["method"] == {"name": "goalgan", "goal_noise_std": 0.15}  # the entry's settings
    assert "replay_buffer_class" not in call["learner_kwargs"]  # the learner's own HerReplayBuffer
    summary = read_json(paths["json"])
    assert summary["final_coverage"] == 0.5 and summary["env_steps"] == 300_000
    assert summary["command"] == job.command() and summary["callback_kwargs"]["labeler"]["name"] == "both"
    zoo = shlex.split(summary["zoo_command"])
    assert zoo[:6] == ["python", "-m", "sb3_goalgan.zoo", "train", "--algo", "sac"]
    assert zoo[zoo.index("-n") + 1] == "300000" and zoo[zoo.index("-conf") + 1] == "zoo_configs/goalgan_sac.yml"

    assert bench.run_one(job, results, verbose=0) == 1 and len(calls) == 1  # done: skipped
    longer = dataclasses.replace(job, steps=400_000)
    assert bench.run_one(longer, results, verbose=0) == 0  # a larger budget extends the finished job
    assert len(calls) == 2 and calls[-1]["total_env_steps"] == 400_000 and calls[-1]["csv_existed"]
    assert "extend " + job.name + " from 300000 to 400000" in capsys.readouterr().out

    os.remove(manifest)
    assert bench.run_one(dataclasses.replace(job, steps=500_000), results, verbose=0) == 1  # nothing to extend
    assert len(calls) == 2
    os.remove(paths["json"])
    assert bench.run_one(job, results, verbose=0) == 0  # no checkpoint: the stale CSV dropped, a restart
    assert len(calls) == 3 and not calls[-1]["csv_existed"]

    with open(paths["json"], "w") as f:
        f.write('{"env_st')  # a truncated summary: reported, the job is not done
    assert bench.run_one(job, results, verbose=0) == 0 and len(calls) == 4
    assert "unreadable" in capsys.readouterr().err and read_json(paths["json"])["env_steps"] == 300_000


def test_run_jobs_skips_finished_jobs_without_a_process(bench, tmp_path, capsys):
    results = str(tmp_path)
    jobs = [bench.Job("umaze_sac", "PointMaze_UMaze-v3", "goalgan", 0, steps=1000),
            bench.Job("expert", "FetchPickAndPlace-v4", "her", 0, steps=2000)]
    for job, done in zip(jobs, (1000, 1000)):  # goalGAIL jobs keep no checkpoint: a larger budget is no extension
        os.makedirs(os.path.dirname(job.paths(results)["json"]), exist_ok=True)
        with open(job.paths(results)["json"], "w") as f:
            json.dump({"env_steps": done}, f)
    assert bench.run_jobs(jobs, results, workers=1) == []
    assert "2 jobs, 2 already done" in capsys.readouterr().out


def test_status_tells_done_running_partial_and_todo_jobs_apart(bench, tmp_path, capsys):
    results = str(tmp_path)
    done, running, partial, todo = (bench.Job("medium_sac", "PointMaze_Medium-v3", method, 0)
                                    for method in ("goalgan", "uniform", "uniform_feasible", "mega"))
    for job in (done, running, partial, todo):
        os.makedirs(os.path.dirname(job.paths(results)["lock"]), exist_ok=True)
    with open(done.paths(results)["json"], "w") as f:
        json.dump({"env_steps": 300_000}, f)
    for job, steps in ((running, 40_000), (partial, 60_000)):
        write_rows(job.paths(results)["csv"], [{"method": job.method, "env": job.env, "seed": 0, "env_steps": s,
                                                "coverage": 0.5} for s in (0, steps)], "coverage")
    lock = os.open(running.paths(results)["lock"], os.O_RDWR | os.O_CREAT)
    fcntl.flock(lock, fcntl.LOCK_EX)  # a live process (here: this test) runs the job
    try:
        statuses = bench.print_status([done, running, partial, todo], results)
    finally:
        os.close(lock)
    assert [(st["state"], st["env_steps"]) for st in statuses] == [
        ("done", 300_000), ("running", 40_000), ("partial", 60_000), ("todo", 0)]
    out = capsys.readouterr().out
    assert "medium_sac: 4 jobs, 1 done, 1 running, 1 partial, 1 todo; 800k env steps left" in out
    assert out.splitlines()[2].startswith("partial     60k /   300k  python benchmarks/run.py --suite medium_sac")
    # Released lock: the same job now reads as interrupted, and the CLI prints the same table.
    assert bench.job_status(running, results)["state"] == "partial"
    assert bench.main(["--status", "--suite", "medium_sac", "--seeds", "0", "--results", results]) == 0
    assert "medium_sac: 4 jobs, 1 done, 0 running, 2 partial, 1 todo" in capsys.readouterr().out


# -- real jobs -------------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_curriculum_job_end_to_end(bench, tmp_path, capsys):
    """A real Goal GAN job in its own process (the local pool), skipped when rerun, then extended in-process."""
    results = str(tmp_path)
    job = bench.Job("pointmass", "sb3_goalgan/PointMass2D-v0", "goalgan", 0, steps=500, eval_every=250,
                    overrides=json.dumps({**TINY_CURRICULUM, "options": {"pictures": ["goalgan"]}}))
    paths = job.paths(results)
    records = bench.run_jobs([job], results, workers=1)
    assert [r["returncode"] for r in records] == [0], open(paths["log"]).read()
    rows = read_rows(paths["csv"])
    assert list(rows[0]) == [*COLUMNS, "coverage"]
    assert {(r["method"], r["env"], r["seed"]) for r in rows} == {("goalgan", job.env, "0")}
    steps = [r["env_steps"] for r in rows]
    assert steps[0] == 0 and steps == sorted(set(steps)) and steps[-1] >= 500
    assert all(0.0 <= r["coverage"] <= 1.0 for r in rows)
    summary = read_json(paths["json"])
    assert summary["command"] == job.command() and summary["env_steps"] == steps[-1]
    assert summary["learner_env_steps"] + summary["curriculum_env_steps"] == steps[-1]
    zoo = shlex.split(summary["zoo_command"])
    assert zoo[:6] == ["python", "-m", "sb3_goalgan.zoo", "train", "--algo", "trpo"] and "n_steps:250" in zoo
    callbacks = ast.literal_eval(next(a for a in zoo if a.startswith("callback:"))[len("callback:"):])
    assert [next(iter(c.values()))["adapter_kwargs"] for c in callbacks] == [{"grid_spacing": 2.0}] * 2
    assert next(iter(callbacks[0].values()))["method"]["name"] == "goalgan"
    assert TrainingCheckpoint(paths["checkpoint"]).exists()  # kept: the job can be extended
    # The goal-space pictures (the option): one after every evaluation that follows an outer iteration.
    pictures = sorted(os.listdir(paths["pictures"]))
    assert pictures and all(p.startswith("goals_") and p.endswith(".png") for p in pictures)
    assert f"run {job.name}" in open(paths["log"]).read() and _lock_is_free(paths["lock"])

    assert bench.run_jobs([job], results, workers=1) == []  # done: no process started
    assert "1 jobs, 1 already done" in capsys.readouterr().out

    longer = dataclasses.replace(job, steps=steps[-1] + 250)
    assert bench.run_one(longer, results, verbose=1) == 0
    out = capsys.readouterr().out
    assert f"extend {job.name} from {steps[-1]} to {longer.steps}" in out and "resumed at 250 learner steps" in out
    extended = read_rows(paths["csv"])
    assert extended[: len(rows)] == rows and extended[-1]["env_steps"] >= longer.steps
    summary = read_json(paths["json"])
    assert summary["env_steps"] == extended[-1]["env_steps"] and summary["resumed_from_checkpoint"] == 1
    assert summary["command"] == longer.command()


@pytest.mark.slow
def test_tiny_zoo_suite_local_resume_and_ray(bench, tmp_path, monkeypatch, capsys):
    """The committed ``tiny`` suite (two zoo runs of 600 steps) on 2 local workers, rerun, then one job again as
    a Ray task on a private local instance."""
    results = str(tmp_path / "results")
    assert bench.main(["--suite", "tiny", "--results", results, "--workers", "2"]) == 0
    jobs = bench.make_jobs(bench.SUITES["tiny"])
    out = capsys.readouterr().out
    assert len(jobs) == 2 and "2 jobs, 0 already done" in out and out.count("done: tiny__") == 2
    for job in jobs:
        paths = job.paths(results)
        rows = read_rows(paths["csv"])
        assert list(rows[0]) == [*COLUMNS, "coverage"]
        assert {r["method"] for r in rows} == {job.method}  # the job's method, not the zoo CSV's
        assert rows[0]["env_steps"] == 0 and rows[-1]["env_steps"] >= 600
        assert all(0.0 <= r["coverage"] <= 1.0 for r in rows)
        summary = read_json(paths["json"])
        assert summary["command"] == job.command() and summary["env_steps"] == rows[-1]["env_steps"]
        assert f"'method': '{job.method}'" in shlex.split(summary["zoo_command"])[-1]
        assert os.path.exists(os.path.join(summary["run_dir"], "evaluations.npz"))  # rl-zoo3's layout

    assert bench.main(["--suite", "tiny", "--results", results]) == 0  # nothing runs again
    assert "2 jobs, 2 already done" in capsys.readouterr().out

    pytest.importorskip("ray")
    # The Ray workers unpickle the jobs' suites from ``suites`` by name: run.py's folder on their path, as Ray
    # puts it there when run.py itself is the driver.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (BENCHMARKS, os.environ.get("PYTHONPATH")) if p))
    os.remove(jobs[1].paths(results)["json"])
    kept = os.path.getmtime(jobs[0].paths(results)["json"])
    try:
        assert bench.main(["--suite", "tiny", "--results", results, "--workers", "1", "--ray-address", "local"]) == 0
    finally:
        import ray

        ray.shutdown()
    out = capsys.readouterr().out
    assert "2 jobs, 1 already done" in out and f"done: {jobs[1].name}" in out and jobs[0].name not in out
    assert os.path.getmtime(jobs[0].paths(results)["json"]) == kept
    runs = os.path.join(jobs[1].paths(results)["zoo"], "trpo")
    assert len(os.listdir(runs)) == 1  # the rerun replaced the earlier attempt's zoo run
    assert read_rows(jobs[1].paths(results)["csv"])[-1]["env_steps"] >= 600


@pytest.mark.slow
def test_goalgail_checkpoint_round_trip(tmp_path):
    """TrainingCheckpoint on a goalGAIL job's learner: model, replay buffer, demos, VecNormalize, RNG states."""
    from sb3_goalgan.demos.record import record_demonstrations
    from sb3_goalgan.experiments import goalgail as gg
    from sb3_goalgan.experiments.config import ZooEntry
    from sb3_goalgan.goalgail import GoalGAIL

    # FetchReach's entry has no VecNormalize: added here, with a small learner.
    entry = ZooEntry.load("goalgail.yml", "FetchReach-v4").override(learner=dict(
        normalize="{'norm_obs': True, 'norm_reward': False, 'clip_obs': 5.0}", batch_size=32, demo_batch_size=16,
        policy_kwargs="dict(net_arch=[32])"))
    assert entry.normalize_kwargs() == {"norm_obs": True, "norm_reward": False, "clip_obs": 5.0, "gamma": 0.98}
    assert "normalize" not in entry.learner_kwargs()
    demos = record_demonstrations(entry.env_id, 2, seed=1)
    venv = gg.make_env(entry, 1, seed=0)
    model = gg.make_model(entry, "goalgail", venv, demos, seed=0,
                          algo_kwargs=dict(buffer_size=1_000, learning_starts=50))
    model.learn(200, reset_num_timesteps=False)
    ckpt = TrainingCheckpoint(str(tmp_path / "job"))
    assert not ckpt.exists()
    ckpt.save(model, dict(rows=[{"env_steps": 0}, {"env_steps": 200}], resumed=0), venv=venv)
    assert ckpt.exists()
    expected_noise = th.rand(3), np.random.rand(3)

    loaded, loaded_env, meta = ckpt.load(GoalGAIL, gg.make_env(entry, 1, seed=0))
    # RNG states are the saved ones, not the job seed that SB3's load re-applies.
    assert th.equal(th.rand(3), expected_noise[0]) and np.array_equal(np.random.rand(3), expected_noise[1])
    assert meta["rows"] == [{"env_steps": 0}, {"env_steps": 200}] and meta["resumed"] == 1
    assert loaded.num_timesteps == 200 and loaded._n_updates == model._n_updates > 0
    assert loaded.replay_buffer.pos == model.replay_buffer.pos == 200
    for key in ("observation", "achieved_goal", "desired_goal"):
        assert np.array_equal(loaded.replay_buffer.observations[key], model.replay_buffer.observations[key])
    assert loaded.replay_buffer.demonstrations.n_transitions == model.replay_buffer.demonstrations.n_transitions > 0
    np.testing.assert_allclose(loaded_env.obs_rms["observation"].mean, venv.obs_rms["observation"].mean)
    for a, b in zip(loaded.discriminator.state_dict().values(), model.discriminator.state_dict().values()):
        assert th.equal(a, b)
    obs = venv.reset()
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    loaded.learn(100, reset_num_timesteps=False)  # resumes: a fresh episode on the new env
    assert loaded.num_timesteps == 300 and loaded.replay_buffer.pos == 300
    ckpt.remove()
    assert not ckpt.exists() and not os.path.exists(ckpt.folder)


@pytest.mark.slow
def test_goalgail_job_end_to_end(bench, tmp_path, monkeypatch):
    """A real goalGAIL job of a test suite (FetchReach, 2 demos), in-process: success-rate rows, no checkpoint left."""
    from sb3_goalgan.experiments import goalgail as gg

    # The expert's success is checked on 5 further episodes instead of 100 (seconds of scripted rollouts).
    monkeypatch.setattr(gg, "make_demos", functools.partial(gg.make_demos, n_check=5))
    suite = dataclasses.replace(
        bench.SUITES["expert"], name="tiny_goalgail", envs=("FetchReach-v4",), steps=200, eval_every=100,
        options=dict(demos="expert", n_demos=2, n_eval=100, n_envs=1),
        overrides={"learner": {"learning_starts": 50, "buffer_size": 1000, "batch_size": 32, "demo_batch_size": 16,
                               "policy_kwargs": "dict(net_arch=[32])"}})
    monkeypatch.setitem(bench.SUITES, suite.name, suite)
    # The job's own "options" override the suite's (here: 10 evaluation episodes instead of 100).
    job = bench.make_jobs(suite, methods=["goalgail"], seeds=[0], overrides='{"options": {"n_eval": 10}}')[0]
    results = str(tmp_path)
    assert bench.run_one(job, results, verbose=0) == 0
    paths = job.paths(results)
    rows = read_rows(paths["csv"])
    assert list(rows[0]) == [*COLUMNS, "success_rate"]
    assert [(r["method"], r["env"], r["seed"], r["env_steps"]) for r in rows] == [
        ("goalgail", "FetchReach-v4", "0", s) for s in (0, 100, 200)]
    assert all(r["success_rate"] in np.arange(11) / 10 for r in rows)  # 10 episodes each
    summary = read_json(paths["json"])
    assert summary["command"] == job.command() and summary["env_steps"] == 200
    assert summary["curve"] == [[r["env_steps"], r["success_rate"]] for r in rows]
    assert summary["demos"]["n_episodes"] == 2 and summary["demos"]["n_check_episodes"] == 5
    assert summary["n_eval_episodes"] == 10
    # The learner's last train/ statistics before each evaluation after training (not at 0 env steps).
    assert [steps for steps, _ in summary["train_stats"]] == [100, 200]
    for _, stats in summary["train_stats"]:
        assert {"critic_loss", "actor_loss", "disc_loss", "disc_acc_expert", "disc_acc_gen",
                "gail_weight"} <= set(stats)
        assert 0.0 <= stats["disc_acc_expert"] <= 1.0 and 0.0 <= stats["disc_acc_gen"] <= 1.0
    zoo = shlex.split(summary["zoo_command"])
    assert zoo[:6] == ["python", "-m", "sb3_goalgan.zoo", "train", "--algo", "goalgail"]
    assert "mode:'goalgail'" in zoo and "batch_size:32" in zoo
    assert not os.path.exists(paths["checkpoint"])  # a goalGAIL job removes its checkpoint at the end
    assert bench.run_one(job, results, verbose=0) == 1  # done: skipped


# -- the lock and the processes --------------------------------------------------------------------------------------
def test_a_locked_job_is_left_alone_and_a_failed_one_reported(bench, tmp_path, capsys):
    results = str(tmp_path)
    job = bench.Job("tiny", "sb3_goalgan/PointMass2D-v0", "uniform", 0)
    paths = job.paths(results)
    os.makedirs(os.path.dirname(paths["lock"]))
    lock = os.open(paths["lock"], os.O_RDWR | os.O_CREAT)
    fcntl.flock(lock, fcntl.LOCK_EX)  # a live process (here: this test) runs the job
    try:
        record = bench.launch(job, results)
        assert record["returncode"] == bench.BUSY and not os.path.exists(paths["log"])
        assert bench.main(["--suite", "tiny", "--methods", "uniform", "--results", results, "--workers", "1"]) == 0
        assert "SKIPPED (locked by a live process)" in capsys.readouterr().out
    finally:
        os.close(lock)
    assert not os.path.exists(paths["json"]) and not os.path.exists(paths["zoo"])

    # A job that fails in its process: its return code, the traceback in its log, the lock released.
    bad = dataclasses.replace(job, method="no_such_method")
    record = bench.launch(bad, results, verbose=0)
    assert record["returncode"] == 1 and "KeyError: 'no_such_method'" in open(record["log"]).read()
    assert _lock_is_free(bad.paths(results)["lock"]) and not os.path.exists(bad.paths(results)["json"])


def test_die_with_parent(bench):
    libc = bench._libc()
    for parent, status in ((os.getpid(), 0), (os.getpid() + 1_000_000, 1)):  # the parent's pid, or a dead one's
        pid = os.fork()
        if pid == 0:  # the child: gone at once if its expected parent is not its parent
            bench.die_with_parent(parent, libc)
            os._exit(0)
        assert os.waitpid(pid, 0)[1] >> 8 == status


def _descendants(pid: int) -> dict[int, str]:
    """pid -> command line of every live descendant of ``pid`` (zombies left out)."""
    children: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":
                children.setdefault(int(fields[1]), []).append(int(name))
    found, todo = {}, list(children.get(pid, []))
    while todo:
        child = todo.pop()
        try:
            with open(f"/proc/{child}/cmdline", "rb") as f:
                found[child] = f.read().replace(b"\0", b" ").decode()
        except OSError:
            continue
        todo += children.get(child, [])
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_killing_the_runner_takes_its_job_processes_down(tmp_path):
    """SIGKILL of the runner: its pool worker, the job's process and the zoo training process under it all die."""
    results = str(tmp_path / "results")
    runner = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {BENCHMARKS!r})
        import run
        run.run_jobs(run.make_jobs(run.SUITES["tiny"], methods=["uniform"], steps=10**6), {results!r}, workers=1)
        """)], cwd=ROOT, env=dict(os.environ, OMP_NUM_THREADS="1"))
    tree: dict[int, str] = {}
    try:
        deadline = time.time() + 120
        while not any("sb3_goalgan.zoo" in cmd for cmd in tree.values()):
            assert time.time() < deadline and runner.poll() is None, "no zoo training process started"
            time.sleep(0.2)
            tree = _descendants(runner.pid)
        assert any("--job" in cmd for cmd in tree.values())  # runner -> pool worker -> job -> zoo run
        runner.send_signal(signal.SIGKILL)
        runner.wait()
        deadline = time.time() + 30  # (a zoo run of 10**6 steps does not end by itself meanwhile)
        while any(_alive(pid) for pid in tree) and time.time() < deadline:
            time.sleep(0.1)
        survivors = {pid: cmd for pid, cmd in tree.items() if _alive(pid)}
        assert not survivors, f"processes outlived the killed runner: {survivors}"
    finally:
        runner.kill()
        for pid in tree:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


# -- rows of zoo runs, summaries -------------------------------------------------------------------------------------
def test_zoo_rows_of_each_metric(bench, tmp_path):
    key = {"method": "goalgail", "env": "E-v0", "seed": 0}
    coverage = [dict(method="ignored", env="E-v0", seed=0, env_steps=s, coverage=c) for s, c in ((0, 0.0), (300, 0.5))]
    write_rows(tmp_path / "coverage.csv", coverage, "coverage")
    assert bench.zoo_rows(str(tmp_path), "coverage", key, 300) == [
        {**key, "env_steps": 0, "coverage": 0.0}, {**key, "env_steps": 300, "coverage": 0.5}]  # the job's method

    np.savez(tmp_path / "evaluations.npz", timesteps=np.array([10, 20]), results=np.zeros((2, 4)),
             ep_lengths=np.ones((2, 4)), successes=np.array([[0, 0, 1, 0], [1, 1, 1, 0]], dtype=float))
    assert bench.zoo_rows(str(tmp_path), "success_rate", key, 20) == [
        {**key, "env_steps": 10, "success_rate": 0.25}, {**key, "env_steps": 20, "success_rate": 0.75}]
    np.savez(tmp_path / "evaluations.npz", timesteps=np.array([10]), results=np.zeros((1, 4)),
             ep_lengths=np.ones((1, 4)))
    with pytest.raises(ValueError, match="no successes"):
        bench.zoo_rows(str(tmp_path), "success_rate", key, 20)

    for name, lengths, times in (("0.monitor.csv", (50, 50), (1.0, 2.0)), ("1.monitor.csv", (50, 50), (1.5, 4.0))):
        (tmp_path / name).write_text('#{"t_start": 0, "env_id": "E-v0"}\nr,l,t\n'
                                     + "".join(f"-1.0,{n},{t}\n" for n, t in zip(lengths, times)))
    assert bench.zoo_rows(str(tmp_path), "steps_per_second", key, 200) == [
        {**key, "env_steps": 200, "steps_per_second": 200 / 4.0}]  # all envs' steps over the longest monitor
    with pytest.raises(ValueError, match="unknown metric"):
        bench.zoo_rows(str(tmp_path), "reward", key, 200)


def _finished_job(folder, suite, env, method, seed, metric, rows, **summary):
    os.makedirs(folder, exist_ok=True)
    base = os.path.join(folder, f"{suite}__{env.replace('/', '_')}__{method}__s{seed}")
    write_rows(base + ".csv", [dict(method=method, env=env, seed=seed, env_steps=s, **{metric: v}) for s, v in rows],
               metric)
    with open(base + ".json", "w") as f:
        json.dump(dict(env=env, method=method, seed=seed, env_steps=rows[-1][0], **summary), f)


def test_goal_space_strips_put_a_jobs_pictures_side_by_side(bench, tmp_path):
    import matplotlib.pyplot as plt
    import report

    job_dir = tmp_path / "goal_space" / "medium_trpo__PointMaze_Medium-v3__goalgan__s0"
    job_dir.mkdir(parents=True)
    for steps in range(0, 900_000, 100_000):  # 9 pictures, of which 6 are shown
        fig, ax = plt.subplots(figsize=(2, 2))
        ax.plot([0, steps], [0, 1])
        fig.savefig(job_dir / f"goals_{steps:08d}.png")
        plt.close(fig)
    (tmp_path / "goal_space" / "empty_job").mkdir()
    written = report.goal_space_strips(str(tmp_path))
    assert written == [str(tmp_path / "medium_trpo__PointMaze_Medium-v3__goalgan__s0__goal_space.png")]
    strip = plt.imread(written[0])
    assert strip.shape[1] > 5 * strip.shape[0]  # six panels in a row


def test_longest_goid_drought_counts_zero_goid_iterations_below_the_coverage_bar(bench):
    import report

    rows = [dict(env_steps=s, coverage=c) for s, c in [(0, 0.1), (100, 0.5), (300, 0.96), (500, 0.9)]]
    goid = [(50, 0.0), (150, 0.0), (250, 0.0), (350, 0.0), (450, 0.0), (550, 0.0), (650, 0.0), (750, 0.3), (850, 0.0)]
    history = [dict(env_steps=s, goid=g) for s, g in goid]
    # 50-250: three at coverage < 0.95; 350, 450 at 0.96 do not count and break the run; 550-650: two more.
    assert report.longest_goid_drought(history, rows) == 3
    assert report.longest_goid_drought(history, rows, below=0.0) == 0
    assert report.longest_goid_drought([], rows) == 0


def test_summary_tables_plots_and_readme(bench, tmp_path):
    results = tmp_path / "results"
    goalgan = str(results / "goalgan")
    finals = {"goalgan": [0.9, 0.95, 1.0], "uniform_feasible": [0.2, 0.4, 0.3]}
    for method, values in finals.items():
        for seed, value in enumerate(values):
            _finished_job(goalgan, "umaze_sac_neg", "PointMaze_UMaze-v3", method, seed, "coverage",
                          [(0, 0.0), (50_000 + seed, value / 2), (100_000 + seed, value)],
                          labelling_share_of_env_steps=0.1, curriculum_share_of_train_time=0.2)
    # A running job (a CSV without its JSON) is left out of every table.
    write_rows(os.path.join(goalgan, "umaze_sac_neg__PointMaze_UMaze-v3__uniform__s0.csv"),
               [dict(method="uniform", env="PointMaze_UMaze-v3", seed=0, env_steps=0, coverage=0.0)], "coverage")
    _finished_job(str(results / "goalgail"), "expert", "FetchPickAndPlace-v4", "goalgail", 0, "success_rate",
                  [(0, 0.0), (10_000, 0.5), (20_000, 0.9)], train_env_steps_per_second=100.0)
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n<!-- goalgan-results:start -->\nold\n<!-- goalgan-results:end -->\n\n"
                      "<!-- goalgail-results:start -->\nold\n<!-- goalgail-results:end -->\nrest\n")

    assert bench.main(["--summary", "--results", str(results), "--readme", str(readme)]) == 0
    table = open(os.path.join(goalgan, "summary.md")).read()
    assert "| umaze_sac_neg | PointMaze_UMaze-v3 | goalgan | 1 | 100k | 0.950 | 0.950 |" in table
    assert "| 0.475 | 100k | no | - | 10.0% | 20.0% |" in table  # last 3 below best - 0.05; no label history
    assert table.count("| umaze_sac_neg |") == 6 and "| uniform |" not in table
    assert os.path.exists(os.path.join(goalgan, "aggregate.md")) and os.path.exists(
        os.path.join(goalgan, "aggregate.json"))
    assert os.path.exists(os.path.join(goalgan, "umaze_sac_neg__PointMaze_UMaze-v3.png"))
    fetch = open(results / "goalgail" / "summary.md").read()
    assert "| expert | FetchPickAndPlace-v4 | goalgail | 0 | 20k | 0.900 |" in fetch and "| 100 |" in fetch
    assert os.path.exists(results / "goalgail" / "expert__FetchPickAndPlace-v4.png")
    text = readme.read_text()
    assert "\nold\n" not in text and "U-maze, fixed start, SAC + HER, -1 / 0 reward" in text and text.endswith("rest\n")
    assert "goalgan 3, uniform_feasible 3" in text
    # One goalGAIL seed: named under its table, no row, no numbers.
    assert "| FetchPickAndPlace, 20 expert demos, DDPG at" not in text and "goalgail 0.900" not in text
    assert "fewer than 3 finished seeds" in text and "FetchPickAndPlace, 20 expert demos, DDPG: goalgail 1;" in text
