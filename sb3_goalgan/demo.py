"""The main job: the Goal GAN curriculum where it pays off, beside uniform goals, on three seeds.

``python -m sb3_goalgan.demo --out demo_output`` (what ``make demo`` runs) trains an on-policy learner (sb3-contrib
TRPO, the paper's) on the 3-D point mass of the paper (goal box [-5, 5]^3, feasible goals a thin slab
[-1, 1] x [-5, 5] x [-0.3, 0.3] of it) for the same env-step budget, labelling included, twice per seed: with the
Goal GAN curriculum and with goals drawn uniformly from the goal box (the paper's baseline). Uniform goals fall
almost all outside the slab, where no episode can succeed; the curriculum proposes goals of intermediate
difficulty (GOID) at the edge of what the policy reaches and spreads out with it. The settings are the
``zoo_configs/`` entry's (the ``pointmass`` benchmark suite's), evaluated more often for the pictures.

It prints the coverage (mean success over the fixed feasible-goal grid) of every seed at every evaluation, the mean
and 95% interval per method, and the benchmark's own 3-seed figures at the same budget where the checkout has them,
and writes into ``--out``:

- ``goal_space_<steps>.png`` (Goal GAN, first seed): the coverage grid coloured by the policy's success and the goals
  the curriculum labelled last, too easy / GOID / too hard (projected on the first two dims);
- ``coverage_curve.png``: both methods' mean coverage with a band over the seeds; ``coverage_<method>_s<seed>.csv``
  and ``summary.json``.

``--maze`` runs the other comparison instead: SAC + HER on PointMaze_UMaze (one seed, 20k env steps), where uniform
goals are a strong baseline because HER relabels every episode onto the goals it reached.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

#: The two demos: env, zoo config and algo, methods' budget and evaluation interval, seeds.
DEMOS: dict[str, dict[str, Any]] = {
    "pointmass": dict(env="sb3_goalgan/PointMass3D-v0", conf="goalgan_trpo.yml", algo="trpo", learner="TRPO",
                      steps=150_000, eval_every=25_000, seeds=(0, 1, 2), suite="pointmass", curriculum={}),
    # Shorter outer iterations (5k env steps) for the short budget.
    "maze": dict(env="PointMaze_UMaze-v3", conf="goalgan_sac.yml", algo="sac", learner="SAC + HER",
                 steps=20_000, eval_every=5_000, seeds=(0,), suite="umaze_sac_neg",
                 curriculum=dict(n_goals=20, steps_per_iteration=5_000)),
}
METHODS = ("goalgan", "uniform")


def _picture(out: str, env_id: str, run: Any, model: Any, callback: Any) -> None:
    import matplotlib.pyplot as plt

    from sb3_goalgan.plotting import plot_goal_space

    if callback.last_labelled_goals is None:
        return  # no outer iteration yet
    step = run.rows[-1]["env_steps"]
    fig = plot_goal_space(
        callback.adapter,
        coverage_result=run.last_coverage,
        goals=callback.last_labelled_goals,
        labels=callback.last_labels,
        title=f"Goal GAN, {env_id.split('/')[-1]}: {step} env steps, coverage {run.rows[-1]['coverage']:.2f}",
    )
    fig.savefig(os.path.join(out, f"goal_space_{step:07d}.png"), dpi=100)
    fig.savefig(os.path.join(out, "goal_space.png"), dpi=100)
    plt.close(fig)


def run_job(demo: str, method: str, seed: int, steps: int, eval_every: int, out: str,
            picture: bool) -> dict[str, Any]:
    """One agent of the demo (in its own process, one torch thread): its coverage rows and curriculum record."""
    import torch as th

    from sb3_goalgan.experiments.config import ZooEntry
    from sb3_goalgan.experiments.curriculum import run_curriculum, run_kwargs_from_entry

    th.set_num_threads(1)
    spec = DEMOS[demo]
    entry = ZooEntry.load(spec["conf"], spec["env"]).override(curriculum=dict(spec["curriculum"], method=method))
    kwargs = run_kwargs_from_entry(entry, spec["algo"])
    csv_path = os.path.join(out, f"coverage_{method}_s{seed}.csv")
    if os.path.exists(csv_path):
        os.remove(csv_path)
    on_eval = functools.partial(_picture, out, spec["env"]) if picture else None
    run = run_curriculum(spec["env"], seed=seed, total_env_steps=steps, eval_every=eval_every,
                         csv_path=csv_path, on_eval=on_eval, **kwargs)
    summary = {k: v for k, v in run.summary().items() if k != "final_coverage_map"}
    return {"method": method, "seed": seed, "csv": csv_path, "rows": run.rows, "summary": summary}


def _mean_ci(values: list[float]) -> str:
    from sb3_goalgan.common.stats import bootstrap_ci

    if len(values) < 2:
        return f"{values[0]:.3f}"
    low, high = bootstrap_ci(values)
    return f"{np.mean(values):.3f} [{low:.3f}, {high:.3f}]"


def _at_budget(rows: list[dict[str, Any]], steps: int) -> float:
    """Coverage of the last evaluation at or before ``steps`` env steps (the run's last one past its budget)."""
    before = [r for r in rows if r["env_steps"] <= steps * 1.05]
    return float((before or rows)[-1]["coverage"])


def benchmark_reference(demo: str, steps: int) -> dict[str, list[float]]:
    """The benchmark suite's own per-seed coverage at ``steps`` where the checkout has its result CSVs (else ``{}``):
    what the demo's seeds are compared with."""
    from sb3_goalgan.common.results import read_rows

    spec = DEMOS[demo]
    folder = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks", "results",
                          "goalgan")
    found: dict[str, list[float]] = {}
    for method in METHODS:
        for seed in spec["seeds"]:
            path = os.path.join(folder, f"{spec['suite']}__{spec['env'].replace('/', '_')}__{method}__s{seed}.csv")
            if not os.path.exists(path):
                return {}
            found.setdefault(method, []).append(_at_budget(read_rows(path), steps))
    return found


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--maze", action="store_true", help="SAC + HER on PointMaze_UMaze instead (one seed)")
    parser.add_argument("--steps", type=int, default=None, help="env steps per agent, labelling included")
    parser.add_argument("--eval-every", type=int, default=None, help="env steps between coverage evaluations")
    parser.add_argument("--seeds", type=int, nargs="+", default=None)
    parser.add_argument("--workers", type=int, default=2, help="agents trained at once (one core each)")
    parser.add_argument("--out", default="demo_output")
    args = parser.parse_args(argv)
    demo = "maze" if args.maze else "pointmass"
    spec = DEMOS[demo]
    steps = args.steps or spec["steps"]
    eval_every = args.eval_every or spec["eval_every"]
    seeds = tuple(args.seeds or spec["seeds"])
    if eval_every < 1 or steps < eval_every:
        parser.error(f"need 1 <= --eval-every <= --steps, got {eval_every} and {steps}")
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    os.makedirs(args.out, exist_ok=True)

    print(f"training {spec['learner']} on {spec['env']} for {steps} env steps per agent (labelling included): "
          f"{' and '.join(METHODS)} goals, seeds {', '.join(map(str, seeds))} ...", flush=True)
    jobs = [(m, s) for s in seeds for m in METHODS]
    with ProcessPoolExecutor(max_workers=min(args.workers, len(jobs))) as pool:
        futures = [pool.submit(run_job, demo, m, s, steps, eval_every, args.out, m == "goalgan" and s == seeds[0])
                   for m, s in jobs]
        runs = [f.result() for f in futures]
    by = {(r["method"], r["seed"]): r for r in runs}

    from sb3_goalgan.plotting import plot_curves

    plot_curves([r["csv"] for r in runs], metric="coverage", out=os.path.join(args.out, "coverage_curve.png"),
                band="minmax" if len(seeds) > 1 else "std",
                title=f"Coverage on {spec['env']} ({spec['learner']}, seeds {', '.join(map(str, seeds))})")

    print("\ncoverage of the feasible-goal grid at each evaluation (env steps, labelling included):")
    for method in METHODS:
        for seed in seeds:
            rows = by[(method, seed)]["rows"]
            print(f"  {method:8s} seed {seed}: " + ", ".join(f"{r['coverage']:.3f} at {r['env_steps']}" for r in rows))
    history = by[("goalgan", seeds[0])]["summary"]["label_history"]
    print(f"Goal GAN (seed {seeds[0]}), GOID share of the labelled goals per outer iteration: "
          + ", ".join(f"{h['goid']:.2f}" for h in history))

    # The loop ends on a whole learner update, so a run can pass its budget: compare both at the budget.
    final = {m: [_at_budget(by[(m, s)]["rows"], steps) for s in seeds] for m in METHODS}
    print(f"\nafter {steps} env steps, mean [95% interval] over {len(seeds)} seed(s):")
    for method in METHODS:
        print(f"  {method:8s} {_mean_ci(final[method])}   (per seed: "
              + ", ".join(f"{c:.3f}" for c in final[method]) + ")")
    ahead = float(np.mean(final["goalgan"]) - np.mean(final["uniform"]))
    print(f"Goal GAN {'ahead of' if ahead > 0 else 'behind'} uniform by {abs(ahead):.3f} coverage.")
    reference = benchmark_reference(demo, steps) if seeds == spec["seeds"] else {}
    if reference:
        gap = float(np.mean(reference["goalgan"]) - np.mean(reference["uniform"]))
        print(f"The '{spec['suite']}' benchmark's own seeds at this budget: "
              + "; ".join(f"{m} {_mean_ci(reference[m])}" for m in METHODS)
              + f" (a gap of {gap:.3f}; benchmarks/results/goalgan/).")
    if demo == "pointmass":
        print(f"\nPictures in {args.out}/: goal_space_<steps>.png shows the point mass's goal box projected on its "
              "first two dims, the feasible slab's grid coloured by the policy's success, and the goals the curriculum "
              "labelled last: the GOID goals (between too easy and too hard) sit at the edge of the region the policy "
              "already reaches, and that region widens from picture to picture; uniform goals land mostly outside "
              "the slab, where no episode can succeed. coverage_curve.png: both methods over the seeds.")
    else:
        print(f"\nPictures in {args.out}/: goal_space_<steps>.png (Goal GAN's labelled goals on the maze), "
              "coverage_curve.png.")
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(dict(settings=dict(demo=demo, env=spec["env"], conf=spec["conf"], algo=spec["algo"], steps=steps,
                                     seeds=list(seeds), curriculum=spec["curriculum"]),
                       final_coverage=final, reference=reference,
                       runs=[{k: r[k] for k in ("method", "seed", "rows", "summary")} for r in runs]),
                  f, indent=2, default=float)


if __name__ == "__main__":
    main()
