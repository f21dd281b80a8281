"""The main job: a short but real Goal GAN curriculum on PointMaze_UMaze with SAC + HER, beside uniform goals.

``python -m sb3_goalgan.demo --out demo_output`` (what ``make demo`` runs) trains two SAC + HER agents on the
U-maze for the same env-step budget (labelling included), one with the Goal GAN curriculum and one with goals
drawn uniformly from the goal box (the paper's baseline), in two processes side by side. It prints coverage of the
fixed 112-goal grid for both at every evaluation and the curriculum's GOID share per outer iteration, and writes:

- ``goal_space_<steps>.png`` (Goal GAN): maze walls, per-goal success of the current policy, and the goals the
  curriculum just labelled, coloured too easy / GOID / too hard: the GOID goals sit at the frontier of what the
  agent reaches and move outward from picture to picture;
- ``coverage_curve.png``: both coverage curves; ``coverage_goalgan.csv``, ``coverage_uniform.csv``; ``summary.json``.

Settings: the ``zoo_configs/goalgan_sac.yml`` U-maze entry (as the ``umaze_sac_neg`` benchmark suite) with the
curriculum's free, graded success estimates (``label_source="predictor"``), its stall and replay options, and
shorter outer iterations (5k env steps) for the short budget. Results of the full runs:
``benchmarks/results/goalgan/README.md``.
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

ENV_ID = "PointMaze_UMaze-v3"
#: The curriculum of the demo, over the config entry's (see the module docstring).
CURRICULUM = dict(n_goals=20, steps_per_iteration=5_000, label_source="predictor", n_rollouts=0,
                  stall_patience=2, stall_threshold=0.1, replay_old_fraction=0.2)


def _picture(out: str, method: str, run: Any, model: Any, callback: Any) -> None:
    import matplotlib.pyplot as plt

    from sb3_goalgan.plotting import plot_goal_space

    step = run.rows[-1]["env_steps"]
    fig = plot_goal_space(
        callback.adapter,
        coverage_result=run.last_coverage,
        goals=callback.last_labelled_goals,
        labels=callback.last_labels,
        title=f"{method} on {ENV_ID}: {step} env steps, coverage {run.rows[-1]['coverage']:.2f}",
    )
    fig.savefig(os.path.join(out, f"goal_space_{step:07d}.png"), dpi=100)
    fig.savefig(os.path.join(out, "goal_space.png"), dpi=100)
    plt.close(fig)


def run_method(method: str, steps: int, eval_every: int, seed: int, out: str) -> dict[str, Any]:
    """One agent of the demo (in its own process): returns its coverage rows and curriculum record."""
    import functools

    import torch as th

    from sb3_goalgan.experiments.config import ZooEntry
    from sb3_goalgan.experiments.curriculum import run_curriculum, run_kwargs_from_entry

    th.set_num_threads(1)
    entry = ZooEntry.load("goalgan_sac.yml", ENV_ID).override(curriculum=dict(CURRICULUM, method=method))
    kwargs = run_kwargs_from_entry(entry, "sac")
    csv_path = os.path.join(out, f"coverage_{method}.csv")
    if os.path.exists(csv_path):
        os.remove(csv_path)
    run = run_curriculum(ENV_ID, seed=seed, total_env_steps=steps, eval_every=eval_every, csv_path=csv_path,
                         on_eval=functools.partial(_picture, out, method) if method == "goalgan" else None,
                         **kwargs)
    return {"method": method, "csv": csv_path, "rows": run.rows, "summary": run.summary()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per agent, labelling included")
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline", default="uniform", help="the curriculum method to compare with ('' for none)")
    parser.add_argument("--out", default="demo_output")
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)

    methods = ["goalgan"] + ([args.baseline] if args.baseline else [])
    print(f"training {' and '.join(methods)} (SAC + HER) on {ENV_ID} for {args.steps} env steps each ...", flush=True)
    with ProcessPoolExecutor(max_workers=len(methods)) as pool:
        futures = [pool.submit(run_method, m, args.steps, args.eval_every, args.seed, args.out) for m in methods]
        runs = {f.result()["method"]: f.result() for f in futures}

    from sb3_goalgan.plotting import plot_curves

    plot_curves([runs[m]["csv"] for m in methods], metric="coverage", out=os.path.join(args.out, "coverage_curve.png"),
                title=f"Coverage on {ENV_ID} (SAC + HER, seed {args.seed})")
    print("\ncoverage of the 112-goal grid at each evaluation (at env steps, labelling included):")
    for rows in zip(*(runs[m]["rows"] for m in methods)):
        print("  " + " | ".join(f"{m} {r['coverage']:.3f} at {r['env_steps']:>6d}" for m, r in zip(methods, rows)))
    history = runs["goalgan"]["summary"]["label_history"]
    print("Goal GAN, per outer iteration: GOID share of the labelled goals "
          + ", ".join(f"{h['goid']:.2f}" for h in history))
    summary = {m: {k: v for k, v in runs[m]["summary"].items() if k != "final_coverage_map"} for m in methods}
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(dict(summary, settings=dict(env=ENV_ID, steps=args.steps, seed=args.seed, curriculum=CURRICULUM)),
                  f, indent=2)
    final = ", ".join(f"{m} {runs[m]['rows'][-1]['coverage']:.3f}" for m in methods)
    print(f"final coverage after {args.steps} env steps: {final}; pictures in {args.out}/")


if __name__ == "__main__":
    main()
