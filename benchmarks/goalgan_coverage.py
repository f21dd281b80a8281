"""Goal GAN coverage benchmark: every method, same learner, same budget (all env steps, labelling included).

One job = one (env, method, seed). Each job appends rows ``method,env,seed,env_steps,coverage`` to its own CSV in
``benchmarks/results/goalgan/`` and writes a JSON summary (labelling share of env steps, curriculum share of
wall time, the command); a job whose JSON exists is skipped. After every evaluation a job saves a checkpoint
(learner, replay buffer, curriculum state, RNG states; under ``RESULTS/checkpoints/``, git-ignored), and rerunning
the same command resumes an interrupted job from its last evaluation, so long jobs can span sessions. A finished
job keeps its last checkpoint: rerun with a larger ``--steps`` to extend it (its CSV and JSON are then updated).

Examples::

    python benchmarks/goalgan_coverage.py --suite pointmass --dims 2 3 4 5 6 --methods goalgan uniform --seeds 0
    python benchmarks/goalgan_coverage.py --suite umaze_trpo --methods goalgan uniform_feasible oracle --seeds 0
    python benchmarks/goalgan_coverage.py --plot   # only (re)draw the plots from the CSVs
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import shlex
import sys
import time
from typing import Any

import numpy as np
import torch as th

from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.common.io import DamagedFileError, atomic_write_json, read_json, replace_marked_block
from sb3_goalgan.goalgan.callback import METHODS
from sb3_goalgan.goalgan.experiment import run_curriculum

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "goalgan")

# Learner and curriculum settings per suite. Goal GAN's labels come from the training episodes (free) topped up
# with one extra rollout per goal (the baselines label from episodes only); the oracle's rejection sampling pays for
# its own rollouts.
# GAN: c = 1 (the original code's generator target): with the paper's c = 0, D(g) = 0 is also met far from the
# data and the generator can drift out of the feasible set (measured: results/goalgan/README.md, "Why these
# settings").
GAN = dict(c=1.0)
SUITES: dict[str, dict[str, Any]] = {
    "pointmass": dict(
        learner="trpo",
        total_env_steps=500_000,
        eval_every=50_000,
        learner_kwargs=dict(n_steps=10_000, batch_size=1000),
        # goal_noise_std 0.1 of the half-width = 0.5 absolute, the original point_nd setting (goal_noise_level
        # 0.5, goal range 5): the noise puts goals past the policy's frontier (0.05 vs 0.1: results README).
        callback_kwargs=dict(n_goals=200, steps_per_iteration=20_000, label_source="both", n_rollouts=1,
                             gan_iterations=200, init_gan_iterations=500, init_episodes=20, gan_kwargs=GAN,
                             goal_noise_std=0.1),
    ),
    "umaze_trpo": dict(
        env="PointMaze_UMaze-v3",
        learner="trpo",
        total_env_steps=1_000_000,
        eval_every=100_000,
        learner_kwargs=dict(n_steps=20_000, batch_size=1000),
        adapter_kwargs=dict(start_cell="first_free"),
        # Labels from the training episodes alone (free): 40k steps of <= 300-step episodes give each of the 50
        # goals >= 2.7 attempts, enough for a success estimate strictly between 0 and 1.
        # Goal noise 0.15 of the half-width (1.5) = 0.225, a quarter of a maze cell as in the original maze runs
        # (goal_noise_level 0.5 with 2-unit cells); see the point-mass note on why the noise matters.
        callback_kwargs=dict(n_goals=50, steps_per_iteration=40_000, label_source="episodes", n_rollouts=0,
                             gan_iterations=200, init_gan_iterations=500, init_episodes=10, gan_kwargs=GAN,
                             goal_noise_std=0.15),
    ),
    "umaze_sac": dict(
        env="PointMaze_UMaze-v3",
        learner="sac_her",
        total_env_steps=150_000,
        eval_every=10_000,
        adapter_kwargs=dict(start_cell="first_free"),
        # Labels from the training episodes topped up with one rollout per goal: 20 goals per 10k steps get 1-3
        # episodes each, so episode labels alone are 0, 1/2 or 1 (umaze_sac_episode_labels/ in the results). The
        # baselines label from episodes only either way, so their runs are unchanged by this.
        callback_kwargs=dict(n_goals=20, steps_per_iteration=10_000, label_source="both", n_rollouts=1,
                             gan_iterations=100, init_gan_iterations=300, init_episodes=5, gan_kwargs=GAN,
                             goal_noise_std=0.15),
    ),
}
# SAC + HER with the HER paper's -1 / 0 reward instead of the maze's 0 / 1: why it matters with episodes that end
# on success is in GoalCurriculumWrapper's docstring (HerReplayBuffer's stored dones).
SUITES["umaze_sac_neg"] = {**SUITES["umaze_sac"], "reward_type": "negative_sparse"}

# The oracle estimates the success of its candidate goals with rollouts (counted as env steps) even where the
# other methods label from training episodes alone.
ORACLE_OVERRIDES = dict(n_rollouts=2, oracle_max_batches=2)

# Paper reference points (Florensa et al. 2018): N-dim point mass coverage after 100 outer iterations.
PAPER_POINTMASS = {
    "goalgan": {2: 1.0, 3: 1.0, 4: 1.0, 5: 1.0, 6: 0.9},
    "uniform": {2: 0.58, 3: 0.13, 4: 0.05, 5: 0.0, 6: 0.0},
    "fit_all": {2: 0.99, 3: 0.85, 4: 0.42, 5: 0.33, 6: 0.13},
}


_ALL = ["goalgan", "uniform", "uniform_feasible", "uniform_l2", "fit_all", "oracle"]
#: The README's Goal GAN result rows (``--summary --readme README.md``): every method at the same env steps.
HEADLINES: list[dict[str, Any]] = [
    *(dict(title=f"Point mass {n}-D, TRPO", suite="pointmass", env=f"sb3_goalgan_PointMass{n}D-v0",
           methods=["goalgan", "uniform", "uniform_l2", "fit_all", "oracle"], threshold=0.95,
           command=f"python benchmarks/goalgan_coverage.py --suite pointmass --dims {n} --methods goalgan uniform "
                   "uniform_l2 fit_all oracle --seeds 0 1 2 --steps 600000")
      for n in range(2, 7)),
    dict(title="U-maze, fixed start, TRPO", suite="umaze_trpo", env="PointMaze_UMaze-v3",
         methods=["goalgan", "uniform_feasible", "uniform_l2", "fit_all", "oracle"], threshold=0.95,
         command="python benchmarks/goalgan_coverage.py --suite umaze_trpo --methods goalgan uniform_feasible "
                 "uniform_l2 fit_all oracle --seeds 0 1 2"),
    dict(title="U-maze, fixed start, SAC + HER, -1 / 0 reward", suite="umaze_sac_neg", env="PointMaze_UMaze-v3",
         methods=["goalgan", "uniform_feasible"], threshold=0.9,
         command="python benchmarks/goalgan_coverage.py --suite umaze_sac_neg --methods goalgan uniform_feasible "
                 "--seeds 0 1 2"),
]
README_MARKERS = ("<!-- goalgan-results:start -->", "<!-- goalgan-results:end -->")


def write_readme_table(readme: str) -> None:
    """The Goal GAN rows of ``readme`` (between :data:`README_MARKERS`) regenerated from the CSVs."""
    from aggregate import headline_table, load_groups  # benchmarks/aggregate.py, beside this script

    table = headline_table(load_groups(RESULTS, "coverage", finished_only=True), HEADLINES)
    if not replace_marked_block(readme, *README_MARKERS, table):
        raise SystemExit(f"{readme} has no {README_MARKERS[0]} / {README_MARKERS[1]} markers")
    print(f"wrote the Goal GAN results table of {readme}")


def job_name(suite: str, env_id: str, method: str, seed: int) -> str:
    return f"{suite}__{env_id.replace('/', '_')}__{method}__s{seed}"


def run_job(
    suite: str,
    env_id: str,
    method: str,
    seed: int,
    steps: int | None,
    eval_every: int | None,
    verbose: int,
    callback_overrides: dict[str, Any] | None = None,
    tag: str = "",
    checkpoints: str | None = None,
) -> None:
    cfg = SUITES[suite]
    name = job_name(suite + (f"-{tag}" if tag else ""), env_id, method, seed)
    csv_path, json_path = os.path.join(RESULTS, name + ".csv"), os.path.join(RESULTS, name + ".json")
    checkpoint_dir = os.path.join(checkpoints, name) if checkpoints else None
    has_checkpoint = checkpoint_dir is not None and TrainingCheckpoint(checkpoint_dir).exists()
    budget = steps or cfg["total_env_steps"]
    if os.path.exists(json_path):
        try:
            done_steps = read_json(json_path)["env_steps"]
        except (DamagedFileError, KeyError, TypeError) as exc:
            # Written atomically, so only a damaged disk or a hand edit gets here: the job reruns (or resumes).
            print(f"warning: {name}: its summary is unreadable ({exc!r}); running the job again", file=sys.stderr)
            os.remove(json_path)
            done_steps = None
        # A finished job keeps its last checkpoint, so a larger --steps extends it instead of starting over.
        if done_steps is not None and not (budget > done_steps and has_checkpoint):
            print(f"skip {name} (done at {done_steps} env steps)")
            return
        if done_steps is not None:
            print(f"extend {name} from {done_steps} to {budget} env steps")
            # Until the extension ends the job is unfinished (its CSV grows past the JSON's env steps): the
            # summary goes, and comes back from the run's own record when the extended job ends.
            os.remove(json_path)
    if os.path.exists(csv_path) and not has_checkpoint:
        os.remove(csv_path)  # an interrupted job without a checkpoint restarts from scratch
    callback_kwargs = {**cfg["callback_kwargs"], **(callback_overrides or {})}
    reward_type = cfg.get("reward_type", "env")
    if method == "oracle" and not callback_kwargs["n_rollouts"]:
        callback_kwargs.update(ORACLE_OVERRIDES)
    print(f"run {name}", flush=True)
    start = time.time()
    run = run_curriculum(
        env_id,
        method=method,
        learner=cfg["learner"],
        seed=seed,
        total_env_steps=budget,
        eval_every=eval_every or cfg["eval_every"],
        callback_kwargs=callback_kwargs,
        learner_kwargs=cfg.get("learner_kwargs"),
        adapter_kwargs=cfg.get("adapter_kwargs"),
        reward_type=reward_type,
        csv_path=csv_path,
        checkpoint_dir=checkpoint_dir,
        keep_checkpoint=True,
        verbose=verbose,
    )
    summary = {"suite": suite, "tag": tag, "env": env_id, "method": method, "seed": seed, "learner": cfg["learner"],
               "reward_type": reward_type, "callback_kwargs": callback_kwargs,
               **run.summary(), "elapsed_seconds": time.time() - start,
               "command": "python " + " ".join(shlex.quote(a) for a in sys.argv)}
    atomic_write_json(json_path, summary, indent=2)
    print(json.dumps(summary), flush=True)


def summarize(threshold: float = 0.95) -> str:
    """Markdown table of every job in RESULTS (one row per suite / env / method / seed), written to summary.md.

    Coverage oscillates from one evaluation to the next (most likely the policy forgetting goals), so
    besides the final value the table gives the best, the mean of the last three evaluations and the first
    env-step count at which coverage reached ``threshold``.
    """
    lines = [
        f"| suite | env | method | seed | env steps | final | best | mean of last 3 | first >= {threshold} at "
        "| labelling share of env steps | curriculum share of train time |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for json_path in sorted(glob.glob(os.path.join(RESULTS, "*__s*.json"))):  # one per job
        with open(json_path) as f:
            info = json.load(f)
        csv_path = json_path[: -len(".json")] + ".csv"
        with open(csv_path) as f:
            rows = [(int(r["env_steps"]), float(r["coverage"])) for r in csv.DictReader(f)]
        suite = os.path.basename(json_path).split("__")[0]
        covs = [c for _, c in rows]
        first = next((f"{steps / 1000:.0f}k" for steps, c in rows if c >= threshold), "-")
        lines.append(
            f"| {suite} | {info['env']} | {info['method']} | {info['seed']} | {rows[-1][0] / 1000:.0f}k "
            f"| {covs[-1]:.3f} | {max(covs):.3f} | {np.mean(covs[-3:]):.3f} | {first} "
            f"| {info['labelling_share_of_env_steps']:.1%} | {info['curriculum_share_of_train_time']:.1%} |"
        )
    table = "\n".join(lines) + "\n"
    with open(os.path.join(RESULTS, "summary.md"), "w") as f:
        f.write("Generated by `python benchmarks/goalgan_coverage.py --summary` from the JSON + CSV files here.\n\n")
        f.write(table)
    return table


def plot_all() -> None:
    from sb3_goalgan.plotting import plot_curves

    csvs = sorted(glob.glob(os.path.join(RESULTS, "*.csv")))
    groups: dict[tuple[str, str], list[str]] = {}
    for path in csvs:
        suite, env_id = os.path.basename(path).split("__")[:2]
        groups.setdefault((suite, env_id), []).append(path)
    for (suite, env_id), paths in groups.items():
        reference = None
        base = suite.split("-")[0]  # "pointmass-<tag>": a variant of the pointmass suite
        if base == "pointmass":
            n = int(env_id.split("PointMass")[1][0])
            reference = {f"paper {m}": v[n] for m, v in PAPER_POINTMASS.items()}
        out = os.path.join(RESULTS, f"{suite}__{env_id}.png")
        variant = f", {suite}" if base != suite else ""
        fig = plot_curves(paths, metric="coverage", out=out, reference=reference, band="ci95",
                          title=f"{env_id} ({SUITES[base]['learner']}{variant}): coverage vs env steps")
        import matplotlib.pyplot as plt

        plt.close(fig)
        print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", choices=sorted(SUITES), default="pointmass")
    parser.add_argument("--dims", type=int, nargs="+", default=[2], help="point-mass dimensions (pointmass suite)")
    parser.add_argument("--methods", nargs="+", default=["goalgan", "uniform"], choices=METHODS)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--steps", type=int, default=None, help="override the suite's env-step budget")
    parser.add_argument("--eval-every", type=int, default=None, help="override the suite's evaluation interval")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--callback-kwargs", type=json.loads, default=None,
                        help='JSON overriding the suite\'s GoalGANCallback kwargs, e.g. \'{"n_rollouts": 2}\'')
    parser.add_argument("--tag", default="", help="suffix of the suite in the job names (for variants)")
    parser.add_argument("--plot", action="store_true", help="only draw the plots")
    parser.add_argument("--summary", action="store_true",
                        help="only write summary.md (a table of every job) and aggregate.md (seed means, intervals)")
    parser.add_argument("--readme", default=None,
                        help="with --summary: also regenerate this README's Goal GAN results table (between "
                             f"{README_MARKERS[0]} and {README_MARKERS[1]})")
    parser.add_argument("--verbose", type=int, default=1)
    parser.add_argument("--results", default=RESULTS, help="folder for the CSV / JSON / PNG files")
    parser.add_argument("--checkpoints", default=None,
                        help="folder for resumable job checkpoints (default: RESULTS/checkpoints, git-ignored); "
                             "'' disables them")
    args = parser.parse_args()
    if args.checkpoints is None:
        args.checkpoints = os.path.join(args.results, "checkpoints")
    globals()["RESULTS"] = args.results
    os.makedirs(RESULTS, exist_ok=True)
    if args.summary:
        from aggregate import aggregate  # benchmarks/aggregate.py, beside this script

        print(summarize())
        aggregate(RESULTS, "coverage", every=50_000, thresholds=[0.9, 0.95])
        if args.readme:
            write_readme_table(args.readme)
        return
    if not args.plot:
        th.set_num_threads(args.threads)
        envs = ([f"sb3_goalgan/PointMass{n}D-v0" for n in args.dims] if args.suite == "pointmass"
                else [SUITES[args.suite]["env"]])
        for env_id in envs:
            for method in args.methods:
                for seed in args.seeds:
                    run_job(args.suite, env_id, method, seed, args.steps, args.eval_every, args.verbose,
                            args.callback_kwargs, args.tag, args.checkpoints)
    plot_all()


if __name__ == "__main__":
    main()
