"""Benchmark suites: methods x envs x seeds, each job one rl-zoo3 run of a ``zoo_configs/`` file, locally or on Ray.

Every job is ``python -m sb3_goalgan.zoo train --algo A -conf zoo_configs/X.yml --env E --seed S [-n N]
-f <suite>/runs/<method> -uuid --num-threads 1 ...`` in its own process (1 torch thread), so its folder is
rl-zoo3's layout (``rl_zoo3.plots.all_plots`` and ``enjoy`` read it unchanged). Suites (``--list``):

- ``coverage``: Goal GAN and its baselines (TRPO, ``--goal-method``), coverage of the feasible goals
  (``coverage.csv`` of each run, env steps counting the curriculum's labelling rollouts);
- ``fetch``: goalGAIL and its baselines (``mode``) on the Fetch tasks, success rate of rl-zoo3's EvalCallback
  (``evaluations.npz``);
- ``throughput``: a short fixed budget per configuration, learner env steps per second of training
  (``monitor.csv``);
- ``tiny``: two jobs of a few hundred steps (tests, smoke runs).

Resumable: a finished job leaves ``<suite>/jobs/<job>.done.json`` and is skipped next time (``--force`` reruns);
an interrupted job's partial run folder is removed before it runs again. Then the suite aggregates every finished
job into ``<suite>/results.csv`` (``method,env,seed,env_steps,<metric>``), writes ``<suite>/results.md`` (final
step: mean and 95 % bootstrap interval over seeds per method; rliable's IQM too if rliable is installed) and
``<suite>/<env>.png`` (:func:`sb3_goalgan.plotting.plot_curves`), and with ``--readme README.md`` refreshes the
table between ``<!-- suite-results:start -->`` and ``<!-- suite-results:end -->``.

::

    python benchmarks/suite.py --suite coverage                          # local pool, one worker per core
    python benchmarks/suite.py --suite fetch --seeds 0 1 2 --methods goalgail her
    python benchmarks/suite.py --suite coverage --ray-address auto       # the same jobs as Ray tasks on a cluster
    python benchmarks/suite.py --suite coverage --aggregate-only --readme README.md

On a cluster (``ray start --head`` on one node, ``ray start --address <head>:6379`` on the others, the repository
and its venv at the same path everywhere, ``--results`` on a shared filesystem), run the command above on the
head node; each job asks Ray for one CPU (``--ray-cpus-per-job``). ``--ray-address local`` starts a private
Ray instance on this machine (``ray.init()`` with no address).
"""

from __future__ import annotations

import argparse
import csv
import ctypes
import dataclasses
import fcntl
import functools
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

import numpy as np

from sb3_goalgan.common.io import DamagedFileError, atomic_write_json, read_json, replace_marked_block
from sb3_goalgan.common.stats import bootstrap_ci
from sb3_goalgan.goalgan import METHODS as CURRICULUM_METHODS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIGS = os.path.join(ROOT, "zoo_configs")
DEFAULT_RESULTS = os.path.join(ROOT, "benchmarks", "results")
# Its own markers: the README's Goal GAN rows between "goalgan-results" markers come from goalgan_coverage.py.
README_START, README_END = "<!-- suite-results:start -->", "<!-- suite-results:end -->"
METRICS = ("coverage", "success_rate", "steps_per_second")


@dataclasses.dataclass(frozen=True)
class Method:
    """How a method runs: the rl-zoo3 algo, the config file, and extra launcher arguments."""

    algo: str
    conf: str
    args: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Suite:
    name: str
    metric: str
    methods: dict[str, Method]
    envs: tuple[str, ...]
    seeds: tuple[int, ...]
    n_timesteps: dict[str, int] | None = None  # per env (None: the config's n_timesteps)
    args: tuple[str, ...] = ()  # extra launcher arguments of every job
    description: str = ""


def _goalgan(method: str, conf: str = "goalgan_trpo.yml", algo: str = "trpo") -> Method:
    return Method(algo, conf, ("--goal-method", method))


def _goalgail(mode: str) -> Method:
    return Method("goalgail", "goalgail.yml", ("-params", f"mode:'{mode}'"))


POINT_MASS = tuple(f"sb3_goalgan/PointMass{n}D-v0" for n in range(2, 7))
MAZES = ("PointMaze_UMaze-v3", "PointMaze_Medium-v3", "AntMaze_UMaze-v5")
FETCH = ("FetchReach-v4", "FetchPush-v4", "FetchPickAndPlace-v4")

SUITES: dict[str, Suite] = {
    suite.name: suite
    for suite in (
        Suite(
            "coverage",
            "coverage",
            {m: _goalgan(m) for m in CURRICULUM_METHODS},
            POINT_MASS + MAZES,
            (0, 1, 2, 3, 4),
            args=("--eval-freq", "100000", "--eval-episodes", "10"),
            description="Goal GAN vs baselines (TRPO): coverage of the feasible goal grid",
        ),
        Suite(
            "fetch",
            "success_rate",
            {m: _goalgail(m) for m in ("goalgail", "her", "gail", "her_bc")},
            FETCH,
            (0, 1, 2, 3, 4),
            args=("--eval-freq", "10000", "--eval-episodes", "20"),
            description="goalGAIL vs baselines on Fetch: success rate of the deterministic policy",
        ),
        Suite(
            "throughput",
            "steps_per_second",
            {
                "goalgail": _goalgail("goalgail"),
                "her": _goalgail("her"),
                "goalgan_trpo": _goalgan("goalgan"),
                "uniform_trpo": _goalgan("uniform"),
                "goalgan_sac": _goalgan("goalgan", "goalgan_sac.yml", "sac"),
            },
            ("FetchReach-v4", "sb3_goalgan/PointMass2D-v0", "PointMaze_UMaze-v3"),
            (0,),
            n_timesteps={"FetchReach-v4": 20_000, "sb3_goalgan/PointMass2D-v0": 40_000, "PointMaze_UMaze-v3": 40_000},
            args=("--eval-freq", "-1"),
            description="learner env steps per second of training, same budget per configuration",
        ),
        Suite(
            "tiny",
            "coverage",
            {m: _goalgan(m) for m in ("uniform", "uniform_feasible")},
            ("sb3_goalgan/PointMass2D-v0",),
            (0,),
            n_timesteps={"sb3_goalgan/PointMass2D-v0": 600},
            args=("--eval-freq", "300", "--eval-episodes", "2", "-params", "n_steps:300", "batch_size:100"),
            description="two jobs of a few hundred steps (tests)",
        ),
    )
}

# Which methods run on which envs (the others are skipped): goalGAIL needs a goal env, Goal GAN a goal adapter;
# both fit every env above, only the throughput suite pairs them selectively.
_THROUGHPUT_PAIRS = {
    "goalgail": ("FetchReach-v4",),
    "her": ("FetchReach-v4",),
    "goalgan_trpo": ("sb3_goalgan/PointMass2D-v0", "PointMaze_UMaze-v3"),
    "uniform_trpo": ("sb3_goalgan/PointMass2D-v0", "PointMaze_UMaze-v3"),
    "goalgan_sac": ("sb3_goalgan/PointMass2D-v0", "PointMaze_UMaze-v3"),
}


@dataclasses.dataclass(frozen=True)
class Job:
    suite: str
    method: str
    env: str
    seed: int
    algo: str
    conf: str
    metric: str
    n_timesteps: int | None = None
    args: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return f"{self.method}__{self.env.replace('/', '-')}__s{self.seed}"

    def log_folder(self, suite_dir: str) -> str:
        return os.path.join(suite_dir, "runs", self.method)

    def command(self, suite_dir: str) -> list[str]:
        cmd = [sys.executable, "-m", "sb3_goalgan.zoo", "train", "--algo", self.algo,
               "-conf", os.path.join(CONFIGS, self.conf), "--env", self.env, "--seed", str(self.seed),
               "-f", self.log_folder(suite_dir), "-uuid", "--num-threads", "1", "--verbose", "0"]
        if self.n_timesteps is not None:
            cmd += ["-n", str(self.n_timesteps)]
        # -params items of the suite and of the method go into one list (a second -params replaces the first).
        params: list[str] = []
        rest: list[str] = []
        in_params = False
        for arg in self.args:
            if arg in ("-params", "--hyperparams"):
                in_params = True
            elif in_params and not arg.startswith("-"):
                params.append(arg)
            else:
                in_params = False
                rest.append(arg)
        cmd += rest
        if params:
            cmd += ["-params", *params]
        return cmd


def make_jobs(
    suite: Suite,
    methods: Sequence[str] | None = None,
    envs: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    n_timesteps: int | None = None,
) -> list[Job]:
    """The suite's jobs (optionally a subset), env-major so early results cover every method."""
    unknown = set(methods or ()) - set(suite.methods)
    if unknown:
        raise SystemExit(f"suite {suite.name}: unknown methods {sorted(unknown)}; it has {sorted(suite.methods)}")
    jobs = []
    for env in envs or suite.envs:
        for seed in seeds if seeds is not None else suite.seeds:
            for name in methods or suite.methods:
                if suite.name == "throughput" and env not in _THROUGHPUT_PAIRS.get(name, (env,)):
                    continue
                method = suite.methods[name]
                steps = n_timesteps if n_timesteps is not None else (suite.n_timesteps or {}).get(env)
                jobs.append(Job(suite.name, name, env, int(seed), method.algo, method.conf, suite.metric, steps,
                                suite.args + method.args))
    return jobs


# -- running one job -----------------------------------------------------------------------------------------------
def _paths(suite_dir: str, job: Job) -> dict[str, str]:
    base = os.path.join(suite_dir, "jobs", job.name)
    return {"done": base + ".done.json", "run": base + ".run.json", "log": base + ".log"}


def _read_record(path: str) -> dict[str, Any] | None:
    """A job record (``.done.json`` / ``.run.json``), or ``None`` (reported) if it is damaged."""
    try:
        record = read_json(path)
        if not isinstance(record, dict):
            raise DamagedFileError(f"{path}: not a JSON object")
        return record
    except (DamagedFileError, OSError) as exc:
        print(f"warning: damaged job record ({exc}); the job will run again", file=sys.stderr, flush=True)
        return None


def is_done(suite_dir: str, job: Job) -> bool:
    path = _paths(suite_dir, job)["done"]
    if not os.path.exists(path):
        return False
    if _read_record(path) is None:
        os.remove(path)
        return False
    return True


#: Return code of a job that was not started because another live process holds its lock.
BUSY = -1000


def _libc() -> Any:
    """libc (Linux), for ``prctl``; ``None`` elsewhere. Loaded in the parent, before a fork: a ``dlopen`` in a
    freshly forked child of a multithreaded process (a Ray worker, the pool's manager thread) can deadlock."""
    return ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def die_with_parent(parent_pid: int, libc: Any) -> None:
    """Linux: this process gets SIGKILL when its parent dies, so that killing the suite (even with SIGKILL) takes
    its pool workers and their training processes down instead of leaving orphans that write into job folders.

    :param parent_pid: the pid of the parent that forked this process; if it is no longer the parent (it died
        before ``prctl`` took effect and this process was re-parented, to init or to a subreaper), exit now
    :param libc: :func:`_libc` of the parent
    """
    if libc is not None:
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        if os.getppid() != parent_pid:
            os._exit(1)


def run_job(job: Job, suite_dir: str) -> dict[str, Any]:
    """Run one job in a fresh process; returns its record (also written as the done-marker when it succeeded).

    The job's lock file is held (``flock``) by this process and inherited by the training process, so it stays
    held while either lives: a second runner (a rerun while an orphan still trains) skips the job instead of
    deleting the folder it is writing.
    """
    paths = _paths(suite_dir, job)
    os.makedirs(os.path.dirname(paths["done"]), exist_ok=True)
    record: dict[str, Any] = {**dataclasses.asdict(job), "name": job.name, "log": paths["log"],
                              "host": os.uname().nodename}
    lock = os.open(paths["done"][: -len(".done.json")] + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(lock)
        now = time.time()
        print(f"skip {job.name}: another live process holds its lock (still running?)", file=sys.stderr)
        return {**record, "command": [], "start": now, "end": now, "duration": 0.0, "returncode": BUSY}
    try:
        if os.path.exists(paths["run"]):  # an interrupted attempt: drop its partial run folder
            stale = (_read_record(paths["run"]) or {}).get("save_path")
            if stale and os.path.isdir(stale):
                shutil.rmtree(stale)
            elif not stale:
                print(f"warning: {job.name}: the interrupted attempt's run folder is unknown; it stays under "
                      f"{job.log_folder(suite_dir)} (never aggregated)", file=sys.stderr)
            os.remove(paths["run"])
        env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", SB3_GOALGAN_RUN_INFO=paths["run"])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (ROOT, env.get("PYTHONPATH")) if p)
        cmd = job.command(suite_dir)
        start = time.time()
        with open(paths["log"], "w") as log:
            log.write(" ".join(cmd) + "\n")
            log.flush()
            proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT, pass_fds=(lock,),
                                  preexec_fn=functools.partial(die_with_parent, os.getpid(), _libc()))
        end = time.time()
        record.update(command=cmd, start=start, end=end, duration=end - start, returncode=proc.returncode)
        run_info = _read_record(paths["run"]) if os.path.exists(paths["run"]) else None
        if run_info is not None and "save_path" in run_info:
            record["run_dir"] = run_info["save_path"]
        if proc.returncode == 0 and "run_dir" in record:
            atomic_write_json(paths["done"], record, indent=2)
        return record
    finally:
        os.close(lock)


def _fmt(t: float) -> str:
    return time.strftime("%H:%M:%S", time.localtime(t))


def _report(record: dict[str, Any], done: int, total: int) -> None:
    status = ("done" if record["returncode"] == 0 else "SKIPPED (locked by a live process)"
              if record["returncode"] == BUSY else f"FAILED (rc {record['returncode']}, see {record['log']})")
    print(f"[{_fmt(record['end'])}] {status}: {record['name']} (started {_fmt(record['start'])}, "
          f"{record['duration']:.1f} s) -- {done}/{total} jobs done", flush=True)


def run_local(jobs: Sequence[Job], suite_dir: str, workers: int, total: int, n_done: int) -> list[dict[str, Any]]:
    """Jobs in a process pool of ``workers`` processes (each job's own training process has 1 torch thread)."""
    records = []
    with ProcessPoolExecutor(max_workers=max(1, workers), initializer=die_with_parent,
                             initargs=(os.getpid(), _libc())) as pool:
        pending = {}
        for job in jobs:
            pending[pool.submit(run_job, job, suite_dir)] = job
        for job in jobs[: max(1, workers)]:
            print(f"[{_fmt(time.time())}] start: {job.name}", flush=True)
        started = min(len(jobs), max(1, workers))
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                pending.pop(future)
                record = future.result()
                n_done += record["returncode"] == 0
                records.append(record)
                _report(record, n_done, total)
                if started < len(jobs):
                    print(f"[{_fmt(time.time())}] start: {jobs[started].name}", flush=True)
                    started += 1
    return records


def run_ray(jobs: Sequence[Job], suite_dir: str, address: str, cpus_per_job: float, total: int, n_done: int,
            num_cpus: int | None = None) -> list[dict[str, Any]]:
    """The same jobs as Ray tasks (``address="local"``: a private instance on this machine)."""
    import ray

    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    # This file is a script, not an importable module on the workers: ship run_job by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[run_job.__module__])
    remote = ray.remote(num_cpus=cpus_per_job)(run_job)
    refs = {remote.remote(job, suite_dir): job for job in jobs}
    print(f"[{_fmt(time.time())}] submitted {len(refs)} Ray tasks to {address}", flush=True)
    records = []
    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1)
        for ref in ready:
            refs.pop(ref)
            record = ray.get(ref)
            n_done += record["returncode"] == 0
            records.append(record)
            _report(record, n_done, total)
    return records


def run_suite(
    jobs: Sequence[Job],
    suite_dir: str,
    workers: int | None = None,
    ray_address: str | None = None,
    ray_cpus_per_job: float = 1.0,
    force: bool = False,
) -> list[dict[str, Any]]:
    """Run the jobs that have no done-marker (all of them with ``force``); returns the records of those run."""
    os.makedirs(suite_dir, exist_ok=True)
    if force:
        for job in jobs:
            paths = _paths(suite_dir, job)
            if os.path.exists(paths["done"]):
                os.remove(paths["done"])
    todo = [job for job in jobs if not is_done(suite_dir, job)]
    n_done = len(jobs) - len(todo)
    print(f"{len(jobs)} jobs: {n_done} already done (skipped), {len(todo)} to run", flush=True)
    if not todo:
        return []
    if ray_address:
        return run_ray(todo, suite_dir, ray_address, ray_cpus_per_job, len(jobs), n_done, num_cpus=workers)
    return run_local(todo, suite_dir, workers or os.cpu_count() or 1, len(jobs), n_done)


# -- aggregation -----------------------------------------------------------------------------------------------------
def _run_steps(run_dir: str, env: str) -> int | None:
    import yaml

    params = os.path.join(run_dir, env.replace("/", "-"))
    with open(os.path.join(params, "args.yml")) as f:
        args = yaml.load(f, Loader=yaml.UnsafeLoader)
    if int(args.get("n_timesteps", -1)) > 0:
        return int(args["n_timesteps"])
    with open(os.path.join(params, "config.yml")) as f:
        config = yaml.load(f, Loader=yaml.UnsafeLoader)
    return int(float(dict(config)["n_timesteps"]))


def job_rows(record: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows ``method,env,seed,env_steps,<metric>`` of one finished job, read from its run folder."""
    run_dir, metric = record["run_dir"], record["metric"]
    key = {"method": record["method"], "env": record["env"], "seed": record["seed"]}
    if metric == "coverage":
        from sb3_goalgan.goals.coverage import read_results

        return [{**key, "env_steps": int(r["env_steps"]), metric: float(r["coverage"])}
                for r in read_results(os.path.join(run_dir, "coverage.csv"))]
    if metric == "success_rate":
        log = np.load(os.path.join(run_dir, "evaluations.npz"))
        if "successes" not in log or log["successes"].size == 0:
            raise ValueError(f"{run_dir}/evaluations.npz has no successes (the env reports no is_success)")
        rates = log["successes"].mean(axis=1)
        return [{**key, "env_steps": int(t), metric: float(r)} for t, r in zip(log["timesteps"], rates)]
    if metric == "steps_per_second":
        steps, seconds = 0, 0.0
        for name in os.listdir(run_dir):
            if name.endswith("monitor.csv"):
                with open(os.path.join(run_dir, name)) as f:
                    rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
                steps += sum(int(float(r["l"])) for r in rows)
                seconds = max(seconds, float(rows[-1]["t"]) if rows else 0.0)
        total = _run_steps(run_dir, record["env"]) or steps
        return [{**key, "env_steps": total, metric: steps / seconds if seconds else float("nan")}]
    raise ValueError(f"unknown metric {metric!r}; choose one of {METRICS}")


def finished_records(suite_dir: str) -> list[dict[str, Any]]:
    folder = os.path.join(suite_dir, "jobs")
    if not os.path.isdir(folder):
        return []
    records = []
    for name in sorted(os.listdir(folder)):
        if name.endswith(".done.json") and (record := _read_record(os.path.join(folder, name))) is not None:
            records.append(record)
    return records


def write_csv(rows: Sequence[dict[str, Any]], path: str, metric: str) -> None:
    fields = ("method", "env", "seed", "env_steps", metric)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        for row in sorted(rows, key=lambda r: (r["env"], r["method"], int(r["seed"]), int(r["env_steps"]))):
            writer.writerow(row)


def read_csv(path: str) -> list[dict[str, Any]]:
    from sb3_goalgan.goals.coverage import read_results

    return read_results(path)


def final_values(rows: Iterable[dict[str, Any]], metric: str) -> dict[tuple[str, str], dict[str, tuple[int, float]]]:
    """``{(env, method): {seed: (env_steps, value)}}`` at each seed's last step."""
    out: dict[tuple[str, str], dict[str, tuple[int, float]]] = defaultdict(dict)
    for r in rows:
        key, seed = (str(r["env"]), str(r["method"])), str(r["seed"])
        point = (int(r["env_steps"]), float(r[metric]))
        if seed not in out[key] or point[0] >= out[key][seed][0]:
            out[key][seed] = point
    return out


def _iqm(values: np.ndarray) -> float | None:
    try:
        from rliable import metrics
    except ImportError:
        return None
    return float(metrics.aggregate_iqm(values.reshape(-1, 1)))


def markdown_table(rows: Sequence[dict[str, Any]], metric: str, title: str) -> str:
    finals = final_values(rows, metric)
    iqm_on = _iqm(np.zeros(4)) is not None
    head = ["env", "method", "seeds", "env steps", f"{metric} (mean)", "95% bootstrap CI"] + (["IQM"] if iqm_on else [])
    lines = [f"### {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (env, method) in sorted(finals):
        points = finals[(env, method)]
        values = np.array([v for _, v in points.values()])
        steps = int(np.median([s for s, _ in points.values()]))
        lo, hi = bootstrap_ci(values)
        cells = [env, method, str(len(values)), f"{steps:,}", f"{values.mean():.3f}", f"[{lo:.3f}, {hi:.3f}]"]
        if iqm_on:
            cells.append(f"{_iqm(values):.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Final evaluation of each seed; interval: percentile bootstrap of the mean over seeds "
              f"(10,000 resamples){'; IQM: rliable' if iqm_on else ''}."]
    return "\n".join(lines) + "\n"


def aggregate(suite: Suite, suite_dir: str, plots: bool = True) -> list[dict[str, Any]]:
    """results.csv, results.md and plots of every finished job of the suite."""
    rows: list[dict[str, Any]] = []
    for record in finished_records(suite_dir):
        try:
            rows += job_rows(record)
        except (OSError, ValueError, KeyError) as exc:
            print(f"warning: {record['name']}: no results ({exc})", file=sys.stderr)
    if not rows:
        print(f"{suite.name}: no finished job to aggregate")
        return rows
    write_csv(rows, os.path.join(suite_dir, "results.csv"), suite.metric)
    table = markdown_table(rows, suite.metric, f"{suite.name}: {suite.description}")
    with open(os.path.join(suite_dir, "results.md"), "w") as f:
        f.write(table)
    if plots and suite.metric != "steps_per_second":
        from sb3_goalgan.plotting import plot_curves

        for env in sorted({r["env"] for r in rows}):
            out = os.path.join(suite_dir, env.replace("/", "-") + ".png")
            plot_curves(rows, metric=suite.metric, env=env, out=out, band="ci95",
                        title=f"{suite.name}: {suite.metric} on {env}")
    print(f"wrote {suite_dir}/results.csv ({len(rows)} rows), results.md" + (", plots" if plots else ""))
    return rows


def all_plots_command(jobs: Sequence[Job], suite_dir: str) -> str:
    """The ``rl_zoo3.plots.all_plots`` command that reads the suite's runs (rl-zoo3's own evaluations.npz)."""
    methods = sorted({j.method for j in jobs})
    algos = sorted({j.algo for j in jobs})
    envs = sorted({j.env.replace("/", "-") for j in jobs})
    folders = [os.path.join(suite_dir, "runs", m) for m in methods]
    return (f"python -m rl_zoo3.plots.all_plots -a {' '.join(algos)} -e {' '.join(envs)} -f {' '.join(folders)} "
            f"-l {' '.join(methods)} --no-display")


def refresh_readme(readme: str, results_root: str) -> bool:
    """Replace the text between the results markers of ``readme`` with every suite's results.md."""
    tables = []
    for name in sorted(os.listdir(results_root)):
        path = os.path.join(results_root, name, "results.md")
        if os.path.isfile(path):
            with open(path) as f:
                tables.append(f.read().strip())
    body = "\n\n".join(tables) if tables else "_No benchmark results yet._"
    if not replace_marked_block(readme, README_START, README_END, body):
        print(f"{readme} has no {README_START} / {README_END} markers: not changed", file=sys.stderr)
        return False
    return True


def main(argv: Sequence[str] | None = None, run: Callable[..., Any] = run_suite) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", choices=sorted(SUITES), help="the suite to run")
    parser.add_argument("--list", action="store_true", help="list the suites and their jobs, then exit")
    parser.add_argument("--methods", nargs="+", help="subset of the suite's methods")
    parser.add_argument("--envs", nargs="+", help="subset (or other envs with an entry in the configs)")
    parser.add_argument("--seeds", type=int, nargs="+", help="seeds (default: the suite's)")
    parser.add_argument("-n", "--n-timesteps", type=int, help="override every job's budget")
    parser.add_argument("--results", default=DEFAULT_RESULTS, help="results root (the suite writes to ROOT/<suite>)")
    parser.add_argument("--workers", type=int, default=None, help="local processes (default: one per core)")
    parser.add_argument("--ray-address", help="run the jobs as Ray tasks: 'auto', 'ray://host:10001', ... "
                        "or 'local' for a private instance on this machine")
    parser.add_argument("--ray-cpus-per-job", type=float, default=1.0)
    parser.add_argument("--force", action="store_true", help="rerun finished jobs too")
    parser.add_argument("--aggregate-only", action="store_true", help="do not run: aggregate what is finished")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--readme", help="refresh the results table of this README (between the markers)")
    args = parser.parse_args(argv)

    if args.list:
        for suite in SUITES.values():
            jobs = make_jobs(suite)
            print(f"{suite.name} ({suite.metric}, {len(jobs)} jobs): {suite.description}\n"
                  f"  methods {', '.join(suite.methods)}\n  envs {', '.join(suite.envs)}\n  seeds {list(suite.seeds)}")
        return 0
    if args.suite is None:
        parser.error("--suite is required (or --list)")
    suite = SUITES[args.suite]
    suite_dir = os.path.join(os.path.abspath(args.results), suite.name)
    jobs = make_jobs(suite, args.methods, args.envs, args.seeds, args.n_timesteps)
    failed = 0
    if not args.aggregate_only:
        start = time.time()
        records = run(jobs, suite_dir, workers=args.workers, ray_address=args.ray_address,
                      ray_cpus_per_job=args.ray_cpus_per_job, force=args.force)
        failed = sum(r["returncode"] != 0 for r in records)
        print(f"suite {suite.name}: {sum(is_done(suite_dir, j) for j in jobs)}/{len(jobs)} jobs done, {failed} failed, "
              f"{time.time() - start:.1f} s")
    aggregate(suite, suite_dir, plots=not args.no_plots)
    print("rl-zoo3 plots of the same runs:\n  " + all_plots_command(jobs, suite_dir))
    if args.readme:
        refresh_readme(args.readme, os.path.abspath(args.results))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
