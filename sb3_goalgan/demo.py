"""The main job: a short but real Goal GAN curriculum on PointMaze_UMaze with SAC + HER.

``python -m sb3_goalgan.demo --out demo_output`` (what ``make demo`` runs) prints the coverage of the fixed
112-goal grid before and after training, writes one goal-space picture per evaluation (maze walls, per-goal
success, the current goals coloured too easy / GOID / too hard) and a coverage curve, and a CSV of the curve.
"""

from __future__ import annotations

import argparse
import json
import os

import torch as th

from sb3_goalgan.experiments.curriculum import run_curriculum


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="PointMaze_UMaze-v3")
    parser.add_argument("--method", default="goalgan")
    parser.add_argument("--learner", default="sac_her")
    parser.add_argument("--steps", type=int, default=20_000, help="env steps, labelling included")
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="demo_output")
    args = parser.parse_args(argv)

    th.set_num_threads(1)
    os.makedirs(args.out, exist_ok=True)
    csv_path = os.path.join(args.out, "coverage.csv")
    if os.path.exists(csv_path):
        os.remove(csv_path)

    from sb3_goalgan.plotting import plot_curves, plot_goal_space

    def picture(run, model, callback) -> None:
        step = run.rows[-1]["env_steps"]
        adapter = callback.adapter
        fig = plot_goal_space(
            adapter,
            coverage_result=run.last_coverage,
            goals=callback.last_labelled_goals,
            labels=callback.last_labels,
            title=f"{args.method} on {args.env}: {step} env steps, coverage {run.rows[-1]['coverage']:.2f}",
        )
        fig.savefig(os.path.join(args.out, f"goal_space_{step:07d}.png"), dpi=100)
        fig.savefig(os.path.join(args.out, "goal_space.png"), dpi=100)
        import matplotlib.pyplot as plt

        plt.close(fig)

    run = run_curriculum(
        args.env,
        method=args.method,
        learner=args.learner,
        seed=args.seed,
        total_env_steps=args.steps,
        eval_every=args.eval_every,
        # c = 1, the original code's generator target: see benchmarks/goalgan_coverage.py for the measurement.
        # 20 goals and 5k steps (>= 16 episodes) per outer iteration: labels come from the training episodes.
        callback_kwargs=dict(n_goals=20, steps_per_iteration=5_000, label_source="episodes", n_rollouts=0,
                             gan_kwargs=dict(c=1.0)),
        adapter_kwargs={"start_cell": "first_free"} if "Maze" in args.env else None,
        # -1 / 0 instead of the maze's 0 / 1: with episodes ending on success, HER's relabelled transitions
        # (done = False past their goal) agree with the real ones only then (see GoalCurriculumWrapper).
        reward_type="negative_sparse" if args.learner.endswith("_her") else "env",
        csv_path=csv_path,
        on_eval=picture,
        verbose=1,
    )
    plot_curves([csv_path], metric="coverage", out=os.path.join(args.out, "coverage_curve.png"),
                title=f"Coverage on {args.env}")
    summary = run.summary()
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    print(f"coverage before: {run.rows[0]['coverage']:.3f}  after {summary['env_steps']} env steps: "
          f"{summary['final_coverage']:.3f}")
    print(f"curriculum overhead: {100 * summary['curriculum_share_of_train_time']:.1f}% of training wall time; "
          f"pictures in {args.out}/")


if __name__ == "__main__":
    main()
