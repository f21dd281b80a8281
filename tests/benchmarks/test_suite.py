"""benchmarks/suite.py: jobs as launcher runs, local pool and Ray, resume, aggregation from known logs."""

from __future__ import annotations

import importlib.util
import json
import os
import sys

import numpy as np
import pytest

from sb3_goalgan.common.stats import bootstrap_ci

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def suite():
    spec = importlib.util.spec_from_file_location("benchmark_suite", os.path.join(ROOT, "benchmarks", "suite.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules["benchmark_suite"] = module  # the process pool pickles run_job by reference
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("benchmark_suite", None)


def test_jobs_are_launcher_runs(suite):
    jobs = suite.make_jobs(suite.SUITES["fetch"], methods=["her"], envs=["FetchReach-v4"], seeds=[3])
    assert len(jobs) == 1
    cmd = jobs[0].command("/r/fetch")
    assert cmd[1:4] == ["-m", "sb3_goalgan.zoo", "train"]
    assert cmd[cmd.index("--algo") + 1] == "goalgail" and cmd[cmd.index("--seed") + 1] == "3"
    assert cmd[cmd.index("-conf") + 1].endswith("zoo_configs/goalgail.yml")
    assert cmd[cmd.index("-f") + 1] == "/r/fetch/runs/her" and "-uuid" in cmd
    assert cmd.count("-params") == 1 and "mode:'her'" in cmd
    coverage = suite.make_jobs(suite.SUITES["coverage"])
    assert len(coverage) == 7 * 8 * 5  # the paper's six methods and MEGA, 8 envs, 5 seeds
    assert {j.env for j in coverage} >= {"PointMaze_UMaze-v3", "AntMaze_UMaze-v5", "sb3_goalgan/PointMass6D-v0"}
    tiny = suite.make_jobs(suite.SUITES["tiny"])[0].command("/r")
    assert tiny.count("-params") == 1 and "--goal-method" in tiny and "-n" in tiny


def test_tiny_suite_local_resume_and_ray(suite, tmp_path, capsys):
    results = str(tmp_path / "results")
    assert suite.main(["--suite", "tiny", "--results", results, "--workers", "1", "--no-plots"]) == 0
    suite_dir = os.path.join(results, "tiny")
    jobs = suite.make_jobs(suite.SUITES["tiny"])
    assert len(jobs) == 2 and all(suite.is_done(suite_dir, j) for j in jobs)
    out = capsys.readouterr().out
    assert "2/2 jobs done" in out and "start: " in out
    rows = suite.read_csv(os.path.join(suite_dir, "results.csv"))
    assert {r["method"] for r in rows} == {"uniform", "uniform_feasible"}
    assert all(0.0 <= r["coverage"] <= 1.0 for r in rows) and max(r["env_steps"] for r in rows) >= 600
    run_dirs = [json.load(open(suite._paths(suite_dir, j)["done"]))["run_dir"] for j in jobs]
    assert all(os.path.exists(os.path.join(d, "evaluations.npz")) for d in run_dirs)  # rl-zoo3's layout

    # Resume: nothing is rerun.
    ran = []
    assert suite.main(["--suite", "tiny", "--results", results, "--no-plots"],
                      run=lambda todo, *a, **k: ran.append(todo) or suite.run_suite(todo, *a, **k)) == 0
    assert "2 already done (skipped), 0 to run" in capsys.readouterr().out

    # One marker removed: only that job runs again, as a Ray task on a private local instance.
    pytest.importorskip("ray")
    os.remove(suite._paths(suite_dir, jobs[1])["done"])
    kept = os.path.getmtime(suite._paths(suite_dir, jobs[0])["done"])
    try:
        assert suite.main(["--suite", "tiny", "--results", results, "--workers", "1", "--ray-address", "local",
                           "--no-plots"]) == 0
    finally:
        import ray

        ray.shutdown()
    out = capsys.readouterr().out
    assert "1 already done (skipped), 1 to run" in out and "Ray tasks" in out
    assert os.path.getmtime(suite._paths(suite_dir, jobs[0])["done"]) == kept
    assert not os.path.exists(run_dirs[1])  # the replaced attempt's folder is gone, one run per job remains
    assert len(suite.read_csv(os.path.join(suite_dir, "results.csv"))) == len(rows)


def _fake_job(suite, suite_dir, method, seed, metric, env="E-v0"):
    run_dir = os.path.join(suite_dir, "runs", method, f"{env}_{seed}")
    os.makedirs(run_dir)
    record = {"name": f"{method}__{env}__s{seed}", "method": method, "env": env, "seed": seed, "metric": metric,
              "run_dir": run_dir, "returncode": 0}
    os.makedirs(os.path.join(suite_dir, "jobs"), exist_ok=True)
    with open(os.path.join(suite_dir, "jobs", record["name"] + ".done.json"), "w") as f:
        json.dump(record, f)
    return run_dir


def test_aggregate_known_logs(suite, tmp_path):
    from sb3_goalgan.goals.coverage import append_result_row

    suite_dir = str(tmp_path / "coverage")
    finals = {"goalgan": [0.8, 0.9, 1.0], "uniform": [0.2, 0.4, 0.3]}
    for method, values in finals.items():
        for seed, value in enumerate(values):
            run_dir = _fake_job(suite, suite_dir, method, seed, "coverage")
            for steps, cov in ((0, 0.0), (1000 + seed, value / 2), (2000 + seed, value)):
                append_result_row(os.path.join(run_dir, "coverage.csv"), "ignored", "E-v0", seed, steps, cov)
    rows = suite.aggregate(suite.SUITES["coverage"], suite_dir, plots=True)
    assert len(rows) == 18
    csv_rows = suite.read_csv(os.path.join(suite_dir, "results.csv"))
    assert list(csv_rows[0]) == ["method", "env", "seed", "env_steps", "coverage"]
    assert {r["method"] for r in csv_rows} == {"goalgan", "uniform"}  # the job's method, not the CSV's
    final = suite.final_values(csv_rows, "coverage")
    assert final[("E-v0", "goalgan")] == {"0": (2000, 0.8), "1": (2001, 0.9), "2": (2002, 1.0)}
    table = open(os.path.join(suite_dir, "results.md")).read()
    assert "| E-v0 | goalgan | 3 | 2,001 | 0.900 |" in table and "| E-v0 | uniform | 3 | 2,001 | 0.300 |" in table
    lo, hi = bootstrap_ci(finals["goalgan"])
    assert 0.8 <= lo < 0.9 < hi <= 1.0 and f"[{lo:.3f}, {hi:.3f}]" in table
    assert os.path.exists(os.path.join(suite_dir, "E-v0.png"))

    fetch_dir = str(tmp_path / "fetch")
    run_dir = _fake_job(suite, fetch_dir, "goalgail", 0, "success_rate", env="FetchReach-v4")
    np.savez(os.path.join(run_dir, "evaluations.npz"), timesteps=np.array([10, 20]),
             results=np.zeros((2, 4)), ep_lengths=np.ones((2, 4)),
             successes=np.array([[0, 0, 1, 0], [1, 1, 1, 0]], dtype=float))
    rows = suite.aggregate(suite.SUITES["fetch"], fetch_dir, plots=False)
    assert [(r["env_steps"], r["success_rate"]) for r in rows] == [(10, 0.25), (20, 0.75)]

    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\nintro\n\n{suite.README_START}\nold\n{suite.README_END}\n\nrest\n")
    assert suite.refresh_readme(str(readme), str(tmp_path))
    text = readme.read_text()
    assert "old" not in text and "### coverage" in text and "### fetch" in text and text.endswith("rest\n")


#: A stand-in training process: reports a run folder as the launcher does, writes its pid, then sleeps.
_SLEEPER = (
    "import json, os, sys, time\n"
    "run_dir = os.path.join(sys.argv[1], 'run'); os.makedirs(run_dir, exist_ok=True)\n"
    "json.dump({'save_path': run_dir}, open(os.environ['SB3_GOALGAN_RUN_INFO'], 'w'))\n"
    "open(os.path.join(sys.argv[1], 'child.pid'), 'w').write(str(os.getpid()))\n"
    "time.sleep(float(sys.argv[2]))\n"
)


def _sleeper_job(suite, tmp_path, monkeypatch, seconds):
    job = suite.make_jobs(suite.SUITES["tiny"])[0]
    monkeypatch.setattr(type(job), "command", lambda self, d: [sys.executable, "-c", _SLEEPER, str(tmp_path),
                                                               str(seconds)])
    return job


def test_damaged_records_are_rerun_and_a_locked_job_is_left_alone(suite, tmp_path, monkeypatch):
    import fcntl

    suite_dir = str(tmp_path / "tiny")
    job = _sleeper_job(suite, tmp_path, monkeypatch, 0)
    paths = suite._paths(suite_dir, job)
    os.makedirs(os.path.dirname(paths["done"]))
    with open(paths["done"], "w") as f:
        f.write('{"name": "trunc')  # a truncated done-marker: reported, the job is not done
    assert not suite.is_done(suite_dir, job) and not os.path.exists(paths["done"])
    assert suite.finished_records(suite_dir) == []

    # A live process (here: this test) holds the job's lock: the job is skipped and its folder kept.
    live_folder = tmp_path / "live_run"
    live_folder.mkdir()
    with open(paths["run"], "w") as f:
        json.dump({"save_path": str(live_folder)}, f)
    lock = os.open(paths["done"][: -len(".done.json")] + ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(lock, fcntl.LOCK_EX)
    try:
        record = suite.run_job(job, suite_dir)
    finally:
        os.close(lock)
    assert record["returncode"] == suite.BUSY and live_folder.exists() and os.path.exists(paths["run"])

    # Lock released, run record truncated: the job runs again and finishes.
    with open(paths["run"], "w") as f:
        f.write('{"save_pa')
    record = suite.run_job(job, suite_dir)
    assert record["returncode"] == 0 and record["run_dir"] == str(tmp_path / "run") and suite.is_done(suite_dir, job)


def test_killing_the_suite_takes_its_training_processes_down(suite, tmp_path):
    import signal
    import subprocess
    import time

    script = os.path.join(ROOT, "benchmarks", "suite.py")
    parent = subprocess.Popen([sys.executable, "-c", (
        "import importlib.util, os, sys\n"
        f"spec = importlib.util.spec_from_file_location('benchmark_suite', {script!r})\n"
        "suite = importlib.util.module_from_spec(spec); sys.modules['benchmark_suite'] = suite\n"
        "spec.loader.exec_module(suite)\n"
        "job = suite.make_jobs(suite.SUITES['tiny'])[0]\n"
        f"type(job).command = lambda self, d: [sys.executable, '-c', {_SLEEPER!r}, {str(tmp_path)!r}, '600']\n"
        f"suite.run_local([job], {str(tmp_path / 'tiny')!r}, workers=1, total=1, n_done=0)\n")], cwd=ROOT)
    pid_file = tmp_path / "child.pid"
    for _ in range(600):
        if pid_file.exists() and pid_file.read_text():
            break
        time.sleep(0.1)
    child = int(pid_file.read_text())
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    for _ in range(300):  # the pool worker dies with the suite, the training process with the worker
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(child, signal.SIGKILL)
        pytest.fail("the training process outlived the killed suite")
