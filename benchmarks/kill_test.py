"""Random SIGKILLs of a real benchmark job, then a rerun each time: does every job resume and end consistent?

For a runner (``goalgan``: a Goal GAN job of the SAC + HER U-maze suite; ``goalgail``: a goalGAIL job of the
``expert`` FetchPickAndPlace suite), the job's command through the benchmark runner (``run.py``, which runs the
job in a child process) is started in a fresh results folder and killed with SIGKILL (the runner's whole process
group: the runner, its pool worker and the job's process) ``--kills`` times: half of the kills at a random moment
(``--min-delay``-``--max-delay`` s after the start), half while a checkpoint is being written (the run's first or
second write, after a random further delay of 0-0.5 s once its staging folder appears). After
the last kill the command runs to the end. Counted as a failure: a rerun that exits with an error (unresumable),
and at the end a CSV with a repeated, missing or out-of-order evaluation, a summary JSON whose env steps differ
from the CSV's last row, or a damaged checkpoint. One JSON per runner (every kill: when, during a write or not,
where the next run resumed, as the job's log says) goes to ``benchmarks/results/robustness/`` (``--out``).

::

    python benchmarks/kill_test.py --runner goalgan --kills 20 --seed 0
    python benchmarks/kill_test.py --runner goalgail --kills 20 --seed 0
    python benchmarks/kill_test.py --runner goalgan --kills 2 --out /tmp/kill   # a smoke run
"""

from __future__ import annotations

import argparse
import csv
import fcntl
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from typing import Any

import numpy as np

from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.common.io import atomic_write_json

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results", "robustness")

#: runner -> (run.py arguments, results area, eval interval, env-step budget, job name). Small budgets of the real
#: settings; the goalGAIL job evaluates on 10 episodes instead of the suite's 100 (a job option override).
RUNNERS: dict[str, dict[str, Any]] = {
    "goalgan": dict(
        args=["run.py", "--suite", "umaze_sac_neg", "--methods", "goalgan", "--seeds", "0", "--steps", "12000",
              "--eval-every", "1000", "--workers", "1"],
        area="goalgan", eval_every=1000, steps=12000, job="umaze_sac_neg__PointMaze_UMaze-v3__goalgan__s0",
        metric="coverage", exact_grid=False),
    "goalgail": dict(
        # --envs: the expert suite also holds FetchPush-v4; the test is about one job.
        args=["run.py", "--suite", "expert", "--envs", "FetchPickAndPlace-v4", "--methods", "goalgail", "--seeds", "0",
              "--steps", "6000", "--eval-every", "500", "--workers", "1", "--overrides", '{"options": {"n_eval": 10}}'],
        area="goalgail", eval_every=500, steps=6000, job="expert__FetchPickAndPlace-v4__goalgail__s0",
        metric="success_rate", exact_grid=True),
}


def _staging(checkpoint: str, pgid: int) -> bool:
    """Whether a live process of the runner's group ``pgid`` (the job's process, a grandchild of the runner) is
    writing a checkpoint (its staging folder ``.staging-<pid>-...`` exists) in the job's folder ``checkpoint``; a
    killed run's staging folder stays until the next save clears it, so only a live writer's counts."""
    try:
        names = os.listdir(checkpoint)
    except (FileNotFoundError, NotADirectoryError):
        return False
    for name in names:
        match = re.match(r"^\.staging-(\d+)-", name)
        if match:
            try:
                if os.getpgid(int(match.group(1))) == pgid:
                    return True
            except ProcessLookupError:
                pass
    return False


def _wait_unlocked(lock_path: str, timeout: float = 60.0) -> bool:
    """Wait until no process holds the job's lock (all of the killed runner's processes are gone), so that the
    next run does not find the job busy and skip it."""
    deadline = time.time() + timeout
    while True:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.time() > deadline:
                return False
        finally:
            os.close(fd)
        time.sleep(0.05)


def _start(cmd: list[str], log_path: str) -> subprocess.Popen:
    # Unbuffered: the job's "resumed at" line reaches its log even when the job is killed right after it.
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONWARNINGS="ignore", PYTHONUNBUFFERED="1")
    log = open(log_path, "a")
    log.write(f"\n### {time.strftime('%H:%M:%S')} {shlex.join(cmd)}\n")
    log.flush()
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=HERE, start_new_session=True)


def _log_size(path: str) -> int:
    return os.path.getsize(path) if os.path.exists(path) else 0


def _resumed_at(job_log: str, offset: int) -> int | None:
    """The learner steps the run whose job log starts at ``offset`` resumed at (``None``: it started from scratch,
    or it was killed before it said): ``[method/env/seed N] resumed at N learner steps``."""
    if not os.path.exists(job_log):
        return None
    with open(job_log, errors="replace") as f:
        f.seek(offset)
        match = re.search(r"\] resumed at (\d+) learner steps", f.read())
    return None if match is None else int(match.group(1))


def check_results(results: str, runner: dict[str, Any], committed_rows: list[list[dict[str, Any]]],
                  loads: list[int]) -> list[str]:
    """What is inconsistent in the finished job's CSV, JSON and checkpoint (an empty list: nothing);
    ``committed_rows``: the rows of the newest complete checkpoint at each kill, which must all survive; the job's
    own count of checkpoint loads is appended to ``loads``."""
    problems = []
    name, metric, area = runner["job"], runner["metric"], os.path.join(results, runner["area"])
    csv_path, json_path = os.path.join(area, name + ".csv"), os.path.join(area, name + ".json")
    if not os.path.exists(json_path):
        return [f"{json_path}: missing (the job did not finish)"]
    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    steps = [int(r["env_steps"]) for r in rows]
    values = [float(r[metric]) for r in rows]
    if steps != sorted(set(steps)) or steps[0] != 0:
        problems.append(f"CSV env steps repeated or out of order: {steps}")
    # One evaluation per eval_every interval at most; exactly one each where the budget counts learner steps
    # alone (goalGAIL). Goal GAN's labelling rollouts make its steps jump past an interval now and then.
    intervals = [s // runner["eval_every"] for s in steps]
    if intervals != sorted(set(intervals)) or (runner["exact_grid"] and intervals != list(range(len(steps)))):
        problems.append(f"CSV evaluations missing or doubled per {runner['eval_every']}-step interval: {steps}")
    for kill, committed in enumerate(committed_rows, 1):
        if [(int(r["env_steps"]), round(float(r[metric]), 4)) for r in committed] != [
                (s, round(v, 4)) for s, v in zip(steps, values)][: len(committed)]:
            problems.append(f"rows of the checkpoint at kill {kill} are not a prefix of the final CSV (lost rows)")
    if steps[-1] < runner["steps"]:
        problems.append(f"CSV ends at {steps[-1]} < {runner['steps']} env steps")
    if not all(np.isfinite(values)):
        problems.append(f"CSV has non-finite {metric}")
    with open(json_path) as f:
        summary = json.load(f)
    loads.append(int(summary.get("resumed_from_checkpoint", 0)))
    if summary["env_steps"] != steps[-1]:
        problems.append(f"JSON env steps {summary['env_steps']} != CSV last row {steps[-1]}")
    ckpt_dir = os.path.join(area, "checkpoints", name)
    if os.path.isdir(ckpt_dir):  # goalgan keeps its last checkpoint; goalgail removes it at the end
        ckpt = TrainingCheckpoint(ckpt_dir)
        if not ckpt.exists():
            problems.append(f"{ckpt_dir}: no complete checkpoint left")
        elif ckpt.read_meta()["rows"][-1]["env_steps"] != steps[-1]:
            problems.append(f"{ckpt_dir}: checkpoint rows end at {ckpt.read_meta()['rows'][-1]['env_steps']}")
    return problems


def run(runner_name: str, kills: int, seed: int, workdir: str, min_delay: float, max_delay: float) -> dict[str, Any]:
    runner = RUNNERS[runner_name]
    rng = np.random.default_rng(seed)
    results = os.path.join(workdir, "results")
    os.makedirs(results, exist_ok=True)
    checkpoints = os.path.join(results, runner["area"], "checkpoints")
    job_dir = os.path.join(checkpoints, runner["job"])
    job_log, lock = job_dir + ".log", job_dir + ".lock"  # (run.py's Job.paths)
    cmd = [sys.executable, *runner["args"], "--results", results]
    log_path = os.path.join(workdir, "log.txt")  # the runner's output; the job's own is job_log
    events: list[dict[str, Any]] = []
    failures: list[str] = []
    committed_rows: list[list[dict[str, Any]]] = []
    loads: list[int] = []
    start = time.time()
    while len(events) < kills:
        offset = _log_size(job_log)
        proc = _start(cmd, log_path)
        if events:
            events[-1]["next_run_resumed_at"] = None  # filled in below, once the run has printed it
        during_write = bool(rng.random() < 0.5)
        # A random moment after start-up, or the 1st / 2nd checkpoint write of this run (the 2nd: a complete
        # snapshot of this run exists, so both "nothing new to resume" and "resume the newest" are exercised).
        delay = float(rng.uniform(min_delay, max_delay))
        target_write = int(rng.integers(1, 3))
        started = time.time()
        killed_in_write = False
        writes_seen, in_write = 0, False
        while proc.poll() is None:
            now = time.time() - started
            if during_write:
                staging = _staging(job_dir, proc.pid)
                if staging and not in_write:
                    writes_seen += 1
                in_write = staging
                if staging and writes_seen == target_write:
                    time.sleep(float(rng.uniform(0.0, 0.5)))
                    killed_in_write = _staging(job_dir, proc.pid)
                    break
                if now > 10 * max_delay:  # no write seen for long: kill anyway
                    break
            elif now > delay:
                killed_in_write = _staging(job_dir, proc.pid)
                break
            time.sleep(0.005)
        if proc.poll() is not None:  # it ended by itself: a crash (unresumable) or the job finished
            if proc.returncode != 0:
                failures.append(f"run after kill {len(events)} exited with {proc.returncode} (see {log_path} and "
                                f"{job_log})")
                break
            print(f"job finished after {len(events)} kills; starting it over to place the remaining kills")
            shutil.rmtree(results)
            os.makedirs(results)
            offset = 0
            committed_rows.clear()  # the earlier job's checkpoints are gone with it
            continue
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if not _wait_unlocked(lock):
            failures.append(f"the job's lock is still held 60 s after kill {len(events) + 1}")
            break
        ckpt = TrainingCheckpoint(job_dir)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a snapshot torn by this kill: exactly what the rerun must survive
            meta = ckpt.read_meta() if ckpt.exists() else {}
        rows = meta.get("rows") or [dict(env_steps=s, **{runner["metric"]: v}) for s, v in meta.get("history", [])]
        committed_rows.append(rows)
        if events:
            events[-1]["next_run_resumed_at"] = _resumed_at(job_log, offset)
        events.append(dict(kill=len(events) + 1, seconds_after_start=round(time.time() - started, 2),
                           aimed_at_write=during_write, during_checkpoint_write=killed_in_write))
        print(f"kill {len(events)}: {events[-1]}", flush=True)
    if not failures:
        offset = _log_size(job_log)
        proc = _start(cmd, log_path)
        proc.wait()
        if events:
            events[-1]["next_run_resumed_at"] = _resumed_at(job_log, offset)
        if proc.returncode != 0:
            failures.append(f"final run exited with {proc.returncode} (see {log_path} and {job_log})")
        else:
            failures += check_results(results, runner, committed_rows, loads)
    return dict(
        runner=runner_name, kills=len(events), kills_during_checkpoint_write=sum(e["during_checkpoint_write"]
                                                                               for e in events),
        resumed_runs=sum(e.get("next_run_resumed_at") is not None for e in events),
        checkpoint_loads_in_job=loads[0] if loads else None,
        failures=failures, corrupt_or_unresumable=len(failures), events=events, seed=seed,
        seconds=round(time.time() - start, 1), job_command=shlex.join(["python", "benchmarks/" + runner["args"][0],
                                                                       *runner["args"][1:]]),
        command="python " + shlex.join(["benchmarks/kill_test.py", *sys.argv[1:]]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runner", choices=sorted(RUNNERS), required=True)
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-delay", type=float, default=8.0, help="shortest random delay before a kill (s)")
    parser.add_argument("--max-delay", type=float, default=40.0, help="longest random delay before a kill (s)")
    parser.add_argument("--workdir", default=None, help="scratch folder (default: a fresh temporary one)")
    parser.add_argument("--out", "--results", dest="out", default=RESULTS,
                        help="folder of the record kill_<runner>_s<seed>.json (default benchmarks/results/robustness)")
    args = parser.parse_args()
    workdir = args.workdir or tempfile.mkdtemp(prefix=f"kill_{args.runner}_")
    record = run(args.runner, args.kills, args.seed, workdir, args.min_delay, args.max_delay)
    record["workdir"] = workdir
    out = os.path.join(args.out, f"kill_{args.runner}_s{args.seed}.json")
    atomic_write_json(out, record, indent=2)
    print(json.dumps({k: v for k, v in record.items() if k != "events"}, indent=2))
    print(f"wrote {out}")
    sys.exit(1 if record["failures"] else 0)


if __name__ == "__main__":
    main()
