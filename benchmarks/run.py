"""The one benchmark runner: every suite of ``suites.py``, one job = suite x env x method x seed, resumable.

::

    python benchmarks/run.py --list
    python benchmarks/run.py --suite pointmass --envs sb3_goalgan/PointMass4D-v0 --methods goalgan uniform --seeds 0 1 2
    python benchmarks/run.py --suite umaze_trpo --methods goalgan oracle --workers 2
    python benchmarks/run.py --suite expert --methods goalgail her --seeds 0 1 2 --ray-address auto
    python benchmarks/run.py --summary --readme README.md    # tables, aggregates, plots and the README's rows
    python benchmarks/run.py --status --suite medium_sac     # done / running / partial / to do, env steps left

Each job runs in its own process (one torch thread), on a local pool of ``--workers`` processes (default: one per
core) or as Ray tasks (``--ray-address``; ``local`` starts a private instance). Its rows go to
``results/<area>/<job>.csv`` after every evaluation and its summary to ``<job>.json`` at the end, with the command
that reproduces it through this runner and the zoo command that trains the same model.

Resuming: after every evaluation a job saves an all-or-nothing checkpoint (``results/<area>/checkpoints/<job>/``,
git-ignored; :mod:`sb3_goalgan.checkpoint`), and rerunning the same command goes on from the newest complete one.
A job whose JSON exists is done and skipped; a Goal GAN job keeps its last checkpoint, so a larger ``--steps``
extends it. A job's process holds a lock (``flock``) for as long as it runs, so a second runner skips a job that is
still running instead of racing it; killing the runner (even with SIGKILL) takes its job processes down
(Linux ``PR_SET_PDEATHSIG``). Job logs: ``results/<area>/checkpoints/<job>.log``.
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import fcntl
import functools
import json
import os
import platform
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
if HERE not in sys.path:
    sys.path.insert(0, HERE)

from suites import SUITES, Suite  # noqa: E402  (beside this script)

from sb3_goalgan.common.io import DamagedFileError, read_json  # noqa: E402
from sb3_goalgan.common.results import DamagedResultsError, read_rows, write_rows, write_summary  # noqa: E402

RESULTS = os.path.join(HERE, "results")
OVERRIDE_SECTIONS = {"learner", "curriculum", "wrapper", "coverage", "options"}
#: Return code of a job that was not started because another live process holds its lock.
BUSY = -1000


@dataclasses.dataclass(frozen=True)
class Job:
    suite: str
    env: str
    method: str
    seed: int
    steps: int | None = None  # None: the suite's
    eval_every: int | None = None
    tag: str = ""  # a variant: job names get "<suite>-<tag>"
    overrides: str = ""  # JSON: {"learner": ..., "curriculum": ..., "wrapper": ..., "coverage": ...}

    @property
    def spec(self) -> Suite:
        return SUITES[self.suite]

    @property
    def name(self) -> str:
        suite = f"{self.suite}-{self.tag}" if self.tag else self.suite
        return f"{suite}__{self.env.replace('/', '_')}__{self.method}__s{self.seed}"

    @property
    def options(self) -> dict[str, Any]:
        """The suite's kind-specific options, with the job's ``"options"`` overrides (e.g. ``n_eval``)."""
        return {**self.spec.options, **(json.loads(self.overrides).get("options", {}) if self.overrides else {})}

    @property
    def budget(self) -> int:
        return int(self.steps or self.spec.steps or 0)

    def paths(self, results: str) -> dict[str, str]:
        area = os.path.join(results, self.spec.area)
        base = os.path.join(area, self.name)
        ckpt = os.path.join(area, "checkpoints")
        return {"csv": base + ".csv", "json": base + ".json", "checkpoint": os.path.join(ckpt, self.name),
                "lock": os.path.join(ckpt, self.name + ".lock"), "log": os.path.join(ckpt, self.name + ".log"),
                "zoo": os.path.join(ckpt, "zoo_runs", self.name),
                "pictures": os.path.join(area, "goal_space", self.name)}

    def command(self) -> str:
        """The runner command that makes (or resumes) this job alone."""
        args = ["python", "benchmarks/run.py", "--suite", self.suite, "--envs", self.env, "--methods", self.method,
                "--seeds", str(self.seed)]
        if self.steps:
            args += ["--steps", str(self.steps)]
        if self.eval_every:
            args += ["--eval-every", str(self.eval_every)]
        if self.tag:
            args += ["--tag", self.tag]
        if self.overrides:
            args += ["--overrides", self.overrides]
        return " ".join(shlex.quote(a) for a in args)


def make_jobs(suite: Suite, envs: Sequence[str] | None = None, methods: Sequence[str] | None = None,
              seeds: Sequence[int] | None = None, steps: int | None = None, eval_every: int | None = None,
              tag: str = "", overrides: str = "") -> list[Job]:
    """The suite's jobs (or a subset), env-major then seed, so early results cover every method. A method or env
    the suite does not list is an error: its results would land under the suite's name without being the suite's
    (a new env goes into the suite's ``envs``, with its ``zoo_configs`` entry)."""
    for what, given, known in (("methods", methods, list(suite.methods)), ("envs", envs, list(suite.envs))):
        unknown = sorted(set(given or ()) - set(known))
        if unknown:
            raise SystemExit(f"suite {suite.name}: unknown {what} {unknown}; it has {known}")
    return [Job(suite.name, env, method, int(seed), steps, eval_every, tag, overrides)
            for env in envs or suite.envs for seed in (seeds if seeds is not None else suite.seeds)
            for method in methods or suite.methods]


# -- one job, in its own process -------------------------------------------------------------------------------------
def _entry(job: Job) -> Any:
    from sb3_goalgan.experiments.config import ZooEntry

    suite = job.spec
    entry = ZooEntry.load(suite.conf, job.env)
    overrides: dict[str, dict[str, Any]] = {}
    for layer in (suite.overrides, suite.method_overrides.get(job.method, {}),
                  json.loads(job.overrides) if job.overrides else {}):
        for section, values in layer.items():
            if section != "options":
                overrides.setdefault(section, {}).update(values)
    if suite.kind == "curriculum":
        # The job's method, with the settings it takes of the entry's method spec and the overrides' (an override
        # of the same method merges its settings into the entry's).
        from sb3_goalgan.goalgan.parts import merge_spec
        from sb3_goalgan.goalgan.samplers import switch_method

        curriculum = overrides.setdefault("curriculum", {})
        spec = merge_spec(entry.curriculum_kwargs().get("method"), curriculum.get("method"), "method")
        curriculum["method"] = switch_method(spec, job.method)
        overrides.setdefault("coverage", {})["eval_freq"] = job.eval_every or suite.eval_every
    return entry.override(**overrides)


def _finished_steps(job: Job, paths: dict[str, str]) -> int | None:
    """Env steps of a finished job (its JSON), or None; a damaged JSON is reported and removed (the job reruns)."""
    if not os.path.exists(paths["json"]):
        return None
    try:
        return int(read_json(paths["json"])["env_steps"])
    except (DamagedFileError, KeyError, TypeError, ValueError) as exc:
        print(f"warning: {job.name}: its summary is unreadable ({exc!r}); running the job again", file=sys.stderr)
        os.remove(paths["json"])
        return None


def run_curriculum_job(job: Job, paths: dict[str, str], verbose: int) -> dict[str, Any]:
    from sb3_goalgan.experiments.config import zoo_command
    from sb3_goalgan.experiments.curriculum import run_curriculum, run_kwargs_from_entry

    entry, options = _entry(job), job.options
    kwargs = run_kwargs_from_entry(entry, job.spec.algo)
    on_eval = None
    if job.method in options.get("pictures", ()):
        on_eval = functools.partial(_goal_space_picture, folder=paths["pictures"])
    demos = demo_info = None
    if "demos" in options:  # a learner that trains on demonstrations (goalGAIL): the job's own, as goalGAIL jobs'
        from sb3_goalgan.experiments.goalgail import make_demos

        demos, demo_info = make_demos(options["demos"], int(options["n_demos"]), job.seed, job.env)
    run = run_curriculum(job.env, seed=job.seed, total_env_steps=job.budget,
                         eval_every=job.eval_every or job.spec.eval_every, demonstrations=demos,
                         n_success_episodes=int(options.get("success_episodes", 0)), csv_path=paths["csv"],
                         checkpoint_dir=paths["checkpoint"], keep_checkpoint=True, on_eval=on_eval, verbose=verbose,
                         **kwargs)
    return {"suite": job.suite, "tag": job.tag, "env": job.env, "method": job.method, "seed": job.seed,
            "learner": kwargs["learner"], "reward_type": kwargs["reward_type"],
            "callback_kwargs": kwargs["callback_kwargs"], "learner_kwargs": kwargs["learner_kwargs"], **run.summary(),
            **({"demos": demo_info} if demo_info is not None else {}),
            "zoo_command": zoo_command(job.spec.algo, entry, job.seed, job.budget)}


def _goal_space_picture(run: Any, model: Any, callback: Any, folder: str) -> None:
    """After an evaluation: the goals the curriculum labelled last, on the goal space (too easy / GOID / too hard),
    as ``<folder>/goals_<env steps>.png`` (a sequence of them shows the GOID goals moving outward)."""
    import matplotlib.pyplot as plt

    from sb3_goalgan.plotting import plot_curriculum_iteration

    if callback.last_labelled_goals is None or not callback.label_history:
        return  # no outer iteration yet
    os.makedirs(folder, exist_ok=True)
    out = os.path.join(folder, f"goals_{callback.total_env_steps:08d}.png")
    plt.close(plot_curriculum_iteration(callback, callback.label_history[-1]["goid"], out=out))


def _record_train_stats(loop: Any) -> None:
    """Keep the learner's last ``train/`` statistics (critic and actor loss, ``disc_acc_expert``, ``disc_acc_gen``,
    ``gail_reward_mean``, ...) with the evaluation row just measured: saved in the checkpoint with the rows, so a
    resumed job keeps them, and written to the job's JSON (the CSV keeps its columns)."""
    loop.rows[-1]["train_stats"] = dict(getattr(loop.model, "last_train_stats", {}))


def run_goalgail_job(job: Job, paths: dict[str, str], verbose: int) -> dict[str, Any]:
    import torch as th

    from sb3_goalgan.experiments import goalgail as gg
    from sb3_goalgan.experiments.config import zoo_command
    from sb3_goalgan.experiments.evaluation import SuccessEvaluator
    from sb3_goalgan.experiments.loop import run_resumable

    entry, options = _entry(job), job.options
    n_envs = int(options.get("n_envs", 1))
    demos, demo_info = gg.make_demos(options["demos"], int(options["n_demos"]), job.seed, job.env)
    venv = gg.make_env(entry, n_envs, job.seed, algo=job.spec.algo)
    evaluator = SuccessEvaluator(gg.make_env(entry, 10, 1_000_000 + job.seed, training=False, algo=job.spec.algo),
                                 int(options["n_eval"]))
    loop = run_resumable(
        make_model=lambda env: gg.make_model(entry, job.method, env, demos, job.seed, n_envs=n_envs,
                                             algo=job.spec.algo),
        model_class=gg.learner_class(job.method, job.spec.algo), venv=venv, evaluator=evaluator,
        key={"method": job.method, "env": job.env, "seed": job.seed}, total_env_steps=job.budget,
        eval_every=job.eval_every or job.spec.eval_every, csv_path=paths["csv"], checkpoint_dir=paths["checkpoint"],
        on_eval=_record_train_stats, verbose=verbose,
    )
    model, history = loop.model, [(r["env_steps"], r["success_rate"]) for r in loop.rows]
    final = history[-1][1]
    learner = gg.learner_kwargs(entry, n_envs, job.seed, algo=job.spec.algo)
    summary = dict(
        experiment=options["demos"], suite=job.suite, tag=job.tag, env=job.env, method=job.method, seed=job.seed,
        **gg.METHODS[job.method], env_steps=int(model.num_timesteps), final_success_rate=final,
        best_success_rate=max(r for _, r in history), curve=history, demos=demo_info,
        beats_demonstrator=(final > demo_info["expert_success_check"]) if options["demos"] == "noisy" else None,
        n_envs=n_envs, normalize_obs=entry.normalize_kwargs() is not None, n_eval_episodes=int(options["n_eval"]),
        eval_every=job.eval_every or job.spec.eval_every,
        learner=dict(learner, action_noise_std=entry.action_noise_std(),
                     her=entry.learner_kwargs().get("replay_buffer_kwargs")),
        goalgail=None if model.mode == "her" else {key: getattr(model, key) for key in gg.GOALGAIL_LOGGED},
        # The last train call's losses and discriminator statistics before each evaluation (none in rows that
        # were measured by an older runner and resumed from its checkpoint).
        train_stats=[[r["env_steps"], r["train_stats"]] for r in loop.rows if "train_stats" in r],
        elapsed_seconds=loop.wall_seconds, learn_seconds=loop.learn_seconds, eval_seconds=loop.eval_seconds,
        train_env_steps_per_second=model.num_timesteps / max(loop.learn_seconds, 1e-9),
        resumed_from_checkpoint=loop.resumed, threads=th.get_num_threads(),
        zoo_command=zoo_command(job.spec.algo, entry, job.seed, job.budget,
                                params=tuple(f"{k}:{v!r}" for k, v in gg.METHODS[job.method].items())),
    )
    loop.venv.close()
    evaluator.eval_env.close()
    return summary


def run_zoo_job(job: Job, paths: dict[str, str], verbose: int) -> dict[str, Any]:
    """The zoo command itself (rl-zoo3's layout under ``checkpoints/zoo_runs/<job>/``); rows from its files."""
    suite = job.spec
    folder = paths["zoo"]
    shutil.rmtree(folder, ignore_errors=True)  # a zoo run does not resume: an interrupted one starts over
    args = [sys.executable, "-m", "sb3_goalgan.zoo", "train", "--algo", suite.algo, "-conf",
            os.path.join(ROOT, "zoo_configs", suite.conf), "--env", job.env, "--seed", str(job.seed), "-f", folder,
            "--num-threads", "1", "--verbose", "0", "-n", str(job.budget), "--eval-freq",
            str(job.eval_every or suite.eval_every)]
    extra = list(suite.options.get("args", ())) + list(suite.methods[job.method])  # type: ignore[index]
    params = [a for i, a in enumerate(extra) if _is_param(extra, i)]
    args += [a for i, a in enumerate(extra) if not _is_param(extra, i) and a not in ("-params", "--hyperparams")]
    if params:
        args += ["-params", *params]
    run_info = paths["zoo"] + ".run.json"
    env = dict(os.environ, OMP_NUM_THREADS="1", SB3_GOALGAN_RUN_INFO=run_info)
    # The zoo run dies with this job process (which dies with the runner): no orphan writes into the results.
    subprocess.run(args, check=True, env=env, cwd=ROOT,
                   preexec_fn=functools.partial(die_with_parent, os.getpid(), _libc()))
    run_dir = read_json(run_info)["save_path"]
    rows = zoo_rows(run_dir, suite.metric, {"method": job.method, "env": job.env, "seed": job.seed}, job.budget)
    write_rows(paths["csv"], rows, suite.metric)
    return {"suite": job.suite, "env": job.env, "method": job.method, "seed": job.seed, "run_dir": run_dir,
            "env_steps": rows[-1]["env_steps"] if rows else 0,
            "zoo_command": " ".join(shlex.quote(a) for a in ["python", *args[1:]])}


def _is_param(args: Sequence[str], i: int) -> bool:
    """Whether ``args[i]`` is an item of a ``-params`` list (the suite's and the method's go into one list)."""
    j = i
    while j > 0 and not args[j - 1].startswith("-"):
        j -= 1
    return j > 0 and args[j - 1] in ("-params", "--hyperparams") and not args[i].startswith("-")


def zoo_rows(run_dir: str, metric: str, key: dict[str, Any], budget: int) -> list[dict[str, Any]]:
    """Rows ``method,env,seed,env_steps,<metric>`` of a zoo run folder."""
    import numpy as np

    if metric == "coverage":
        return [{**key, "env_steps": r["env_steps"], metric: r["coverage"]}
                for r in read_rows(os.path.join(run_dir, "coverage.csv"))]
    if metric == "success_rate":
        log = np.load(os.path.join(run_dir, "evaluations.npz"))
        if "successes" not in log or log["successes"].size == 0:
            raise ValueError(f"{run_dir}/evaluations.npz has no successes (the env reports no is_success)")
        return [{**key, "env_steps": int(t), metric: float(r)}
                for t, r in zip(log["timesteps"], log["successes"].mean(axis=1))]
    if metric == "steps_per_second":
        import csv

        steps, seconds = 0, 0.0
        for name in os.listdir(run_dir):
            if name.endswith("monitor.csv"):
                with open(os.path.join(run_dir, name)) as f:
                    rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
                steps += sum(int(float(r["l"])) for r in rows)
                seconds = max(seconds, float(rows[-1]["t"]) if rows else 0.0)
        return [{**key, "env_steps": budget, metric: steps / seconds if seconds else float("nan")}]
    raise ValueError(f"unknown metric {metric!r}")


def run_throughput_job(job: Job, paths: dict[str, str], verbose: int) -> dict[str, Any]:
    """One interleaved speed / memory comparison (``throughput.py``, beside this script)."""
    from throughput import run_throughput_job as run

    return run(job, paths, verbose)


KINDS = {"curriculum": run_curriculum_job, "goalgail": run_goalgail_job, "zoo": run_zoo_job,
         "throughput": run_throughput_job}


def _complete_steps(job: Job, paths: dict[str, str]) -> int | None:
    """Env steps of a job that is done for its budget; None while it has work left: unfinished, or a finished
    Goal GAN job whose budget was raised (an extension)."""
    done = _finished_steps(job, paths)
    if done is None or (job.spec.kind == "curriculum" and job.budget > done):
        return None
    return done


def _overrides_of(summary: dict[str, Any]) -> Any:
    """The ``--overrides`` a finished job ran with (parsed), from its JSON (older JSONs: from its command)."""
    text = summary.get("overrides")
    if text is None:
        args = shlex.split(str(summary.get("command", "")))
        text = args[args.index("--overrides") + 1] if "--overrides" in args[:-1] else ""
    return json.loads(text) if text else {}


def _check_same_overrides(job: Job, json_path: str) -> None:
    """Refuse to extend (or rerun) a finished job with other ``--overrides``: its CSV would mix two settings under
    one name, and its JSON would record only the new ones."""
    try:
        summary = read_json(json_path)
    except DamagedFileError:
        return  # reported and rerun by _finished_steps
    try:
        before = _overrides_of(summary)
    except (ValueError, IndexError) as exc:
        raise SystemExit(f"{json_path}: the overrides it ran with are unreadable ({exc}); not extending it") from exc
    now = json.loads(job.overrides) if job.overrides else {}
    if before != now:
        raise SystemExit(
            f"{job.name}: finished with --overrides {json.dumps(before) if before else '(none)'}; extending it with "
            f"--overrides {json.dumps(now) if now else '(none)'} would mix two settings in "
            f"{os.path.basename(json_path)[:-5]}"
            ".csv: give the new setting its own --tag (e.g. --tag <name>), or extend it with its own overrides"
        )


def run_one(job: Job, results: str, verbose: int = 1) -> int:
    """Run (or resume, or extend) one job in this process; returns 0, or 1 if it was already done (skipped)."""
    import torch as th

    th.set_num_threads(1)
    paths = job.paths(results)
    os.makedirs(os.path.dirname(paths["checkpoint"]), exist_ok=True)
    done = _finished_steps(job, paths)
    from sb3_goalgan.checkpoint import TrainingCheckpoint

    has_checkpoint = TrainingCheckpoint(paths["checkpoint"]).exists()
    if done is not None:
        # A finished Goal GAN job keeps its last checkpoint, so a larger budget extends it instead of starting over.
        if not (job.budget > done and has_checkpoint):
            print(f"skip {job.name} (done at {done} env steps)")
            return 1
        _check_same_overrides(job, paths["json"])
        print(f"extend {job.name} from {done} to {job.budget} env steps")
        os.remove(paths["json"])  # unfinished until the extension ends
    elif os.path.exists(paths["csv"]) and not has_checkpoint:
        os.remove(paths["csv"])  # an interrupted job without a checkpoint restarts from scratch
    print(f"run {job.name}", flush=True)
    start = time.time()
    summary = KINDS[job.spec.kind](job, paths, verbose)
    summary.update(overrides=job.overrides, elapsed_seconds_this_session=time.time() - start, command=job.command(),
                   host=platform.node(), python=platform.python_version())
    write_summary(paths["json"], summary)
    print(json.dumps({k: v for k, v in summary.items() if k not in ("curve", "final_coverage_map", "label_history",
                                                                    "learner")}), flush=True)
    return 0


# -- many jobs: local pool or Ray ------------------------------------------------------------------------------------
def _libc() -> Any:
    """libc (Linux), for ``prctl``; ``None`` elsewhere. Loaded in the parent, before a fork: a ``dlopen`` in a
    freshly forked child of a multithreaded process (a Ray worker, the pool's manager thread) can deadlock."""
    return ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def die_with_parent(parent_pid: int, libc: Any) -> None:
    """Linux: this process gets SIGKILL when its parent dies, so that killing the runner (even with SIGKILL) takes
    its pool workers and their job processes down instead of leaving orphans that write into results folders.

    :param parent_pid: the pid of the parent that forked this process; if it is no longer the parent (it died
        before ``prctl`` took effect and this process was re-parented), exit now
    :param libc: :func:`_libc` of the parent
    """
    if libc is not None:
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        if os.getppid() != parent_pid:
            os._exit(1)


def launch(job: Job, results: str, verbose: int = 1) -> dict[str, Any]:
    """Run one job in a fresh process that holds the job's lock; returns a record (``returncode``, times, log)."""
    paths = job.paths(results)
    os.makedirs(os.path.dirname(paths["lock"]), exist_ok=True)
    record: dict[str, Any] = {"name": job.name, "log": paths["log"], "start": time.time()}
    lock = os.open(paths["lock"], os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return {**record, "end": time.time(), "returncode": BUSY}
        cmd = [sys.executable, os.path.abspath(__file__), "--job", json.dumps(dataclasses.asdict(job)),
               "--results", results, "--verbose", str(verbose)]
        env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        env["PYTHONPATH"] = os.pathsep.join(p for p in (ROOT, env.get("PYTHONPATH")) if p)
        with open(paths["log"], "a") as log:
            proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT, pass_fds=(lock,),
                                  preexec_fn=functools.partial(die_with_parent, os.getpid(), _libc()))
        return {**record, "end": time.time(), "returncode": proc.returncode}
    finally:
        os.close(lock)


def _report(record: dict[str, Any], n_done: int, total: int) -> None:
    rc = record["returncode"]
    status = {0: "done", BUSY: "SKIPPED (locked by a live process)"}.get(
        rc, f"FAILED (rc {rc}, see {record['log']})")
    print(f"[{time.strftime('%H:%M:%S')}] {status}: {record['name']} ({record['end'] - record['start']:.0f} s) -- "
          f"{n_done}/{total}", flush=True)


def run_jobs(jobs: Sequence[Job], results: str, workers: int | None = None, ray_address: str | None = None,
             ray_cpus_per_job: float = 1.0, verbose: int = 1) -> list[dict[str, Any]]:
    """Every job not yet done, on ``workers`` local processes or as Ray tasks; returns their records."""
    todo = [job for job in jobs if _complete_steps(job, job.paths(results)) is None]
    print(f"{len(jobs)} jobs, {len(jobs) - len(todo)} already done", flush=True)
    records: list[dict[str, Any]] = []
    n_done = len(jobs) - len(todo)
    if ray_address:
        import ray

        if not ray.is_initialized():
            if ray_address == "local":
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=ray_address, log_to_driver=False)
        # Scripts beside each other, not modules the workers can import: shipped by value.
        ray.cloudpickle.register_pickle_by_value(sys.modules[launch.__module__])
        ray.cloudpickle.register_pickle_by_value(sys.modules[Suite.__module__])
        remote = ray.remote(num_cpus=ray_cpus_per_job)(launch)
        refs = [remote.remote(job, results, verbose) for job in todo]
        while refs:
            ready, refs = ray.wait(refs, num_returns=1)
            record = ray.get(ready[0])
            n_done += record["returncode"] == 0
            records.append(record)
            _report(record, n_done, len(jobs))
        return records
    with ProcessPoolExecutor(max_workers=max(1, workers or os.cpu_count() or 1), initializer=die_with_parent,
                             initargs=(os.getpid(), _libc())) as pool:
        pending = {pool.submit(launch, job, results, verbose) for job in todo}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                record = future.result()
                n_done += record["returncode"] == 0
                records.append(record)
                _report(record, n_done, len(jobs))
    return records


# -- where the jobs stand --------------------------------------------------------------------------------------------
def _lock_held(path: str) -> bool:
    """Whether a live process holds the job lock at ``path`` (see :func:`launch`)."""
    if not os.path.exists(path):
        return False
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def job_status(job: Job, results: str) -> dict[str, Any]:
    """Where one job stands: ``state`` is ``done`` (its JSON), ``running`` (a live process holds its lock),
    ``partial`` (rows or a checkpoint from an interrupted run: rerunning its command resumes it) or ``todo``;
    ``env_steps`` is the finished job's count, else its last evaluation's (0 if none)."""
    paths = job.paths(results)
    steps = _complete_steps(job, paths)
    if steps is not None:
        return {"job": job, "state": "done", "env_steps": steps}
    try:
        rows = read_rows(paths["csv"]) if os.path.exists(paths["csv"]) else []
    except DamagedResultsError as exc:  # rewritten from the checkpoint's rows when the job resumes
        print(f"warning: {exc}", file=sys.stderr)
        rows = []
    last = max((int(float(r["env_steps"])) for r in rows if r.get("env_steps") not in (None, "")), default=0)
    if _lock_held(paths["lock"]):
        state = "running"
    else:
        from sb3_goalgan.checkpoint import TrainingCheckpoint

        state = "partial" if rows or TrainingCheckpoint(paths["checkpoint"]).exists() else "todo"
    return {"job": job, "state": state, "env_steps": last}


def print_status(jobs: Sequence[Job], results: str) -> list[dict[str, Any]]:
    """One line per job (state, env steps done / budget, the command that runs or resumes it), then per suite the
    counts and the env steps left: what a session has to plan its cores with."""
    statuses = [job_status(job, results) for job in jobs]
    for st in statuses:
        job = st["job"]
        budget = f"{job.budget // 1000}k" if job.budget else "-"
        print(f"{st['state']:8} {st['env_steps'] // 1000:>5}k / {budget:>6}  {job.command()}")
    by_suite: dict[str, list[dict[str, Any]]] = {}
    for st in statuses:
        by_suite.setdefault(st["job"].suite, []).append(st)
    for suite, group in by_suite.items():
        counts = {state: sum(st["state"] == state for st in group) for state in ("done", "running", "partial", "todo")}
        left = sum(max(st["job"].budget - st["env_steps"], 0) for st in group if st["state"] != "done")
        print(f"{suite}: {len(group)} jobs, " + ", ".join(f"{n} {state}" for state, n in counts.items())
              + f"; {left // 1000}k env steps left")
    return statuses


# -- summaries, plots, README ----------------------------------------------------------------------------------------
def summarize(results: str, readme: str | None = None) -> None:
    """Per area: ``summary.md`` (every finished job), ``aggregate.md/json`` (seed means and intervals), the plots;
    with ``readme``, its results tables (between their markers) regenerated."""
    import report

    for area, metric in (("goalgan", "coverage"), ("goalgail", "success_rate")):
        folder = os.path.join(results, area)
        if os.path.isdir(folder):
            report.write_area(folder, area, metric)
    if readme:
        report.write_readme(readme, results)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", choices=sorted(SUITES))
    parser.add_argument("--envs", nargs="+", help="subset of the suite's envs")
    parser.add_argument("--methods", nargs="+", help="subset of the suite's methods")
    parser.add_argument("--seeds", type=int, nargs="+", help="seeds (default: the suite's)")
    parser.add_argument("--steps", type=int, help="env-step budget of every job (default: the suite's)")
    parser.add_argument("--eval-every", type=int, help="env steps between evaluations (default: the suite's)")
    parser.add_argument("--tag", default="", help="a variant: job names get <suite>-<tag>")
    parser.add_argument("--overrides", default="",
                        help='JSON of further overrides of the zoo entry ("learner", "curriculum", "wrapper", '
                             '"coverage") or of the suite\'s "options", e.g. \'{"curriculum": {"labeler": '
                             '"critic"}}\' or \'{"options": {"n_eval": 10}}\'')
    parser.add_argument("--workers", type=int, help="local processes (default: one per core)")
    parser.add_argument("--ray-address", help="Ray: 'auto', 'ray://host:10001', ... or 'local'")
    parser.add_argument("--ray-cpus-per-job", type=float, default=1.0)
    parser.add_argument("--results", default=RESULTS, help="results root (the jobs write to ROOT/<area>/)")
    parser.add_argument("--list", action="store_true", help="list the suites, then exit")
    parser.add_argument("--status", action="store_true",
                        help="where the selected jobs stand (every suite's if no --suite), then exit")
    parser.add_argument("--summary", action="store_true", help="only write the summaries and plots")
    parser.add_argument("--readme", help="with --summary: regenerate this README's results tables")
    parser.add_argument("--verbose", type=int, default=1)
    parser.add_argument("--job", help=argparse.SUPPRESS)  # internal: one job, in this process
    args = parser.parse_args(argv)
    results = os.path.abspath(args.results)

    if args.job:
        run_one(Job(**json.loads(args.job)), results, args.verbose)
        return 0
    if args.list:
        for suite in SUITES.values():
            print(f"{suite.name} ({suite.kind}, {suite.metric}, {len(make_jobs(suite))} jobs): {suite.description}\n"
                  f"  config zoo_configs/{suite.conf} (--algo {suite.algo}); envs {', '.join(suite.envs)}\n"
                  f"  methods {', '.join(suite.methods)}; seeds {list(suite.seeds)}")
        return 0
    if args.summary:
        summarize(results, args.readme)
        return 0
    if args.status and args.suite is None:
        print_status([job for suite in SUITES.values() for job in make_jobs(suite)], results)
        return 0
    if args.suite is None:
        parser.error("--suite is required (or --list / --status / --summary)")
    if args.overrides:  # a bad JSON fails here, not in every job
        try:
            sections = json.loads(args.overrides)
        except json.JSONDecodeError as exc:
            parser.error(f"--overrides: not JSON ({exc})")
        unknown = sorted(set(sections) - OVERRIDE_SECTIONS) if isinstance(sections, dict) else ["(not an object)"]
        if unknown:
            parser.error(f"--overrides: unknown sections {unknown}; use {sorted(OVERRIDE_SECTIONS)}")
    jobs = make_jobs(SUITES[args.suite], args.envs, args.methods, args.seeds, args.steps, args.eval_every, args.tag,
                     args.overrides)
    if args.status:
        print_status(jobs, results)
        return 0
    for job in jobs:  # before any job starts: a finished job under this name holds another setting
        if os.path.exists(job.paths(results)["json"]):
            _check_same_overrides(job, job.paths(results)["json"])
    records = run_jobs(jobs, results, args.workers, args.ray_address, args.ray_cpus_per_job, args.verbose)
    failed = [r for r in records if r["returncode"] not in (0, BUSY)]
    for record in failed:
        print(f"FAILED: {record['name']} (log: {record['log']})", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

