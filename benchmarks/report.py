"""The one summary step: from the per-job CSV + JSON files of a results area, ``summary.md`` (every finished job),
``aggregate.md`` / ``aggregate.json`` (seed means and 95% intervals, :mod:`aggregate`), one plot per suite and env
(mean +- 95% interval bands), and the README's results rows (:data:`HEADLINES`). Run through
``python benchmarks/run.py --summary [--readme README.md]``.
"""

from __future__ import annotations

import glob
import json
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from aggregate import aggregate, finished_jobs, headline_table, load_groups
from suites import CRITIC, FRONTIER, MEDIUM_PRESET, PREDICTOR, ROLLOUT_LABELS
from targets import longest_goid_drought, stable, write_targets

from sb3_goalgan.common.io import atomic_write_text, read_json, replace_marked_block

_RUN = "python benchmarks/run.py"
_PREDICTOR_JSON = json.dumps(PREDICTOR)

#: The README's result rows per area: every method at the same env steps, on the finished jobs (a row appears once
#: a job of it has finished; a ``suite/method`` is a method of another suite, e.g. a ``--tag`` variant).
_GOALGAN_HEADLINES: list[dict[str, Any]] = [
    *(dict(title=f"Point mass {n}-D, TRPO", suite="pointmass", env=f"sb3_goalgan_PointMass{n}D-v0",
           methods=["goalgan", "uniform", "uniform_l2", "fit_all", "oracle"], threshold=0.95,
           command=f"{_RUN} --suite pointmass --envs sb3_goalgan/PointMass{n}D-v0 --methods goalgan uniform "
                   "uniform_l2 fit_all oracle --seeds 0 1 2"
                   # Three more Goal GAN seeds in 4-D, run to the same 600k as its variants.
                   + ("` and `" f"{_RUN} --suite pointmass --envs sb3_goalgan/PointMass4D-v0 --methods goalgan "
                      "--seeds 3 4 5 --steps 600000" if n == 4 else ""))
      for n in range(2, 7)),
    *(dict(title=f"Point mass {n}-D, PPO (8 envs)", suite="pointmass_ppo", env=f"sb3_goalgan_PointMass{n}D-v0",
           methods=["goalgan", "uniform", "uniform_l2", "fit_all", "oracle"], threshold=0.95,
           command=f"{_RUN} --suite pointmass_ppo --envs sb3_goalgan/PointMass{n}D-v0 --methods goalgan uniform "
                   "uniform_l2 fit_all oracle --seeds 0 1 2")
      for n in range(2, 7)),
    dict(title="U-maze, fixed start, TRPO", suite="umaze_trpo", env="PointMaze_UMaze-v3",
         methods=["goalgan", "uniform_feasible", "uniform_l2", "fit_all", "oracle"], threshold=0.95,
         command=f"{_RUN} --suite umaze_trpo --methods goalgan uniform_feasible uniform_l2 fit_all oracle "
                 "--seeds 0 1 2"),
    dict(title="U-maze, fixed start, PPO (8 envs)", suite="umaze_ppo", env="PointMaze_UMaze-v3",
         methods=["goalgan", "uniform_feasible", "uniform"], threshold=0.9,
         command=f"{_RUN} --suite umaze_ppo --seeds 0 1 2"),
    dict(title="U-maze, fixed start, PPO (8 envs): Goal GAN with the stall guard", suite="umaze_ppo",
         env="PointMaze_UMaze-v3", methods=["umaze_ppo-stall/goalgan", "goalgan", "uniform_feasible", "uniform"],
         threshold=0.9, command=f"{_RUN} --suite umaze_ppo --methods goalgan --seeds 0 1 2 --tag stall --overrides "
                                "'{\"curriculum\": {\"guards\": [{\"name\": \"stall\", \"patience\": 2, "
                                "\"threshold\": 0.1}]}}'"),
    dict(title="U-maze, fixed start, SAC + HER, -1 / 0 reward", suite="umaze_sac_neg", env="PointMaze_UMaze-v3",
         methods=["goalgan", "uniform_feasible", "uniform", "mega"], threshold=0.9,
         command=f"{_RUN} --suite umaze_sac_neg --seeds 0 1 2"),
    # The off-policy preset (the suite's own Goal GAN) beside the rows it replaces: the same settings measured as a
    # --tag variant before they became the default, and the earlier default (episode + rollout labels, no guards).
    dict(title="U-maze, fixed start, SAC + HER, -1 / 0: the off-policy preset vs the settings it replaces",
         suite="umaze_sac_neg", env="PointMaze_UMaze-v3",
         methods=["goalgan", "umaze_sac_neg-predictor/goalgan", "umaze_sac_neg-rollout-labels/goalgan",
                  "uniform_feasible"],
         # The suite's own seeds 0 and 1 stopped at 41k, after passing 0.9.
         threshold=0.9, command=f"{_RUN} --suite umaze_sac_neg --methods goalgan --seeds 0 1 --steps 40000` and "
                                f"`{_RUN} --suite umaze_sac_neg --methods goalgan --seeds 2` and `{_RUN} --suite "
                                f"umaze_sac_neg --methods goalgan --seeds 0 1 2 --tag rollout-labels --overrides "
                                f"'{json.dumps(ROLLOUT_LABELS)}'"),
    # The Goal GAN issue's curriculum options (success-model labels, stall push, goal replay) as a --tag variant.
    dict(title="U-maze, fixed start, TRPO: Goal GAN with success-model labels", suite="umaze_trpo",
         env="PointMaze_UMaze-v3", methods=["umaze_trpo-predictor/goalgan", "goalgan", "uniform_feasible"],
         threshold=0.95, command=f"{_RUN} --suite umaze_trpo --methods goalgan --seeds 0 1 2 --tag predictor "
                                 f"--overrides '{_PREDICTOR_JSON}'"),
    dict(title="Point mass 4-D, TRPO: Goal GAN with success-model labels", suite="pointmass",
         env="sb3_goalgan_PointMass4D-v0", methods=["pointmass-predictor/goalgan", "goalgan", "oracle"],
         threshold=0.95, command=f"{_RUN} --suite pointmass --envs sb3_goalgan/PointMass4D-v0 --methods goalgan "
                                 f"--seeds 0 1 2 --steps 600000 --tag predictor --overrides '{_PREDICTOR_JSON}'"),
    dict(title="U-maze, fixed start, SAC + HER, -1 / 0: Goal GAN with critic labels", suite="umaze_sac_neg",
         env="PointMaze_UMaze-v3", methods=["umaze_sac_neg-critic/goalgan", "goalgan", "uniform_feasible", "mega"],
         threshold=0.9, command=f"{_RUN} --suite umaze_sac_neg --methods goalgan --seeds 0 1 2 --tag critic "
                                f"--overrides '{json.dumps(CRITIC)}'"),
    dict(title="Multi-path maze (PointMaze_Medium), TRPO", suite="medium_trpo", env="PointMaze_Medium-v3",
         methods=["goalgan", "uniform", "uniform_feasible", "uniform_l2", "fit_all", "oracle"], threshold=0.9,
         command=f"{_RUN} --suite medium_trpo"),
    *(dict(title=title, suite=suite, env=env, methods=["goalgan", "uniform", "uniform_feasible", "mega"],
           threshold=0.9, command=f"{_RUN} --suite {suite}")
      for title, suite, env in [("Multi-path maze, SAC + HER", "medium_sac", "PointMaze_Medium-v3"),
                                ("Large maze, SAC + HER", "large_sac", "PointMaze_Large-v3"),
                                ("Ant U-maze, SAC + HER", "antumaze_sac", "AntMaze_UMaze-v5")]),
    # The suite's own Goal GAN (200 goals, frontier push, reflected goals) beside the rows it replaces: the same
    # settings measured as a --tag variant before they became the suite's own, 200 goals alone, the preset alone.
    dict(title="Multi-path maze, SAC + HER: the suite's Goal GAN vs the settings it replaces", suite="medium_sac",
         env="PointMaze_Medium-v3",
         methods=["goalgan", "medium_sac-ngoals200-frontier/goalgan", "medium_sac-ngoals200/goalgan",
                  "medium_sac-ngoals20/goalgan", "uniform_feasible"],
         # The suite's own jobs ran to their first evaluation >= 0.9 (seed 1: one more) and finished there.
         threshold=0.9, command=f"{_RUN} --suite medium_sac --methods goalgan --seeds 0 --steps 163000` and `{_RUN} "
                                f"--suite medium_sac --methods goalgan --seeds 1 --steps 83000` and `{_RUN} --suite "
                                f"medium_sac --methods goalgan --seeds 2 --steps 143000` and "
                                f"`{_RUN} --suite medium_sac --methods goalgan --seeds 0 1 2 --tag ngoals200-frontier "
                                f"--overrides '{json.dumps(FRONTIER)}'` and `{_RUN} --suite medium_sac --methods "
                                "goalgan --seeds 0 1 2 --tag ngoals200 --overrides '{\"curriculum\": {\"n_goals\": "
                                f"200}}}}'` and `{_RUN} --suite medium_sac --methods goalgan --seeds 0 --tag ngoals20 "
                                f"--overrides '{json.dumps(MEDIUM_PRESET)}'"),
    dict(title="Ant in free space (AntMaze_Open), SAC + HER", suite="antopen_sac", env="AntMaze_Open-v5",
         methods=["goalgan", "uniform"], threshold=0.9, command=f"{_RUN} --suite antopen_sac"),
    *(dict(title=f"Point mass {n}-D, SAC + HER", suite="pointmass_sac", env=f"sb3_goalgan_PointMass{n}D-v0",
           methods=["goalgan", "uniform"], threshold=0.95,
           command=f"{_RUN} --suite pointmass_sac --envs sb3_goalgan/PointMass{n}D-v0") for n in (4, 6)),
]
_GOALGAIL_HEADLINES: list[dict[str, Any]] = [
    dict(title="FetchPickAndPlace, 20 expert demos, DDPG", suite="expert", env="FetchPickAndPlace-v4",
         methods=["goalgail", "her", "her_bc", "gail", "goalgail_sag"], threshold=0.8,
         command=f"{_RUN} --suite expert --envs FetchPickAndPlace-v4 --methods goalgail her her_bc gail goalgail_sag"),
    # The goalGAIL issue asks for the ablation table at 100k and at 200k: one row each.
    *(dict(title="FetchPickAndPlace ablations: what each part of goalGAIL buys", suite="expert",
           env="FetchPickAndPlace-v4", at=at,
           methods=["goalgail", "goalgail_const", "goalgail_nodisc", "goalgail_norelabel", "gail_const"],
           threshold=0.8, command=f"{_RUN} --suite expert --envs FetchPickAndPlace-v4 --methods goalgail "
                                  "goalgail_const goalgail_nodisc goalgail_norelabel gail_const")
      for at in (100_000, 200_000)),
    dict(title="FetchPickAndPlace, 20 demos of a half-success expert", suite="noisy", env="FetchPickAndPlace-v4",
         methods=["goalgail", "her_bc"], threshold=0.8, command=f"{_RUN} --suite noisy"),
    dict(title="FetchPickAndPlace, 20 expert demos, TQC", suite="expert_tqc", env="FetchPickAndPlace-v4",
         methods=["goalgail_tqc", "tqc_her"], threshold=0.8, command=f"{_RUN} --suite expert_tqc"),
    dict(title="FetchPush, 20 expert demos, DDPG", suite="expert", env="FetchPush-v4",
         methods=["goalgail", "her", "her_bc"], threshold=0.8,
         command=f"{_RUN} --suite expert --envs FetchPush-v4 --methods goalgail her her_bc --seeds 0 1"),
]
#: Per area: the metric, the rows, and the README markers they go between.
HEADLINES: dict[str, tuple[str, list[dict[str, Any]]]] = {
    "goalgan": ("coverage", _GOALGAN_HEADLINES), "goalgail": ("success_rate", _GOALGAIL_HEADLINES)}
README_MARKERS = {"goalgan": ("<!-- goalgan-results:start -->", "<!-- goalgan-results:end -->"),
                  "goalgail": ("<!-- goalgail-results:start -->", "<!-- goalgail-results:end -->")}

#: Paper reference points (Florensa et al. 2018): N-dim point mass coverage after 100 outer iterations.
PAPER_POINTMASS = {
    "goalgan": {2: 1.0, 3: 1.0, 4: 1.0, 5: 1.0, 6: 0.9},
    "uniform": {2: 0.58, 3: 0.13, 4: 0.05, 5: 0.0, 6: 0.0},
    "fit_all": {2: 0.99, 3: 0.85, 4: 0.42, 5: 0.33, 6: 0.13},
}
#: Aggregation grid and thresholds per area.
AGGREGATE = {"goalgan": dict(every=50_000, thresholds=[0.9, 0.95]),
             "goalgail": dict(every=10_000, thresholds=[0.6, 0.8, 0.9])}


def _curves(folder: str, metric: str) -> list[tuple[str, dict[str, Any], list[dict[str, Any]]]]:
    """:func:`aggregate.finished_jobs` whose rows are of ``metric`` (an area may hold other suites', e.g.
    throughput's)."""
    return [(p, info, rows) for p, info, rows in finished_jobs(folder) if rows and metric in rows[0]]


def summary_table(folder: str, metric: str, threshold: float) -> str:
    """Markdown: one line per finished job. Curves oscillate from one evaluation to the next (a policy forgetting
    goals), so besides the final value: the best, the mean of the last three and the first step >= ``threshold``.
    Curriculum jobs also get the Goal GAN issue's per-job targets: stable (mean of the last 3 >= best - 0.05), the
    longest run of GOID-0 iterations below coverage 0.95, and the curriculum's share of env steps and time."""
    coverage = metric == "coverage"
    head = ["suite", "env", "method", "seed", "env steps", "final", "best", "mean of last 3", f"first >= {threshold}"]
    head += (["stable", "GOID-0 run", "labelling share of env steps", "curriculum share of train time"] if coverage
             else ["train env steps/s"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for csv_path, info, rows in _curves(folder, metric):
        values = [r[metric] for r in rows]
        first = next((f"{r['env_steps'] / 1000:.0f}k" for r in rows if r[metric] >= threshold), "-")
        suite = os.path.basename(csv_path).split("__")[0]
        cells = [suite, str(info["env"]), str(info["method"]), str(info["seed"]),
                 f"{rows[-1]['env_steps'] / 1000:.0f}k",
                 f"{values[-1]:.3f}", f"{max(values):.3f}", f"{np.mean(values[-3:]):.3f}", first]
        if coverage:
            history = info.get("label_history") or []
            cells += ["yes" if stable(values) else "no",
                      str(longest_goid_drought(history, rows)) if history else "-",
                      f"{info.get('labelling_share_of_env_steps', 0):.1%}",
                      f"{info.get('curriculum_share_of_train_time', 0):.1%}"]
        else:
            cells.append(f"{info.get('train_env_steps_per_second', float('nan')):.0f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_area(folder: str, area: str, metric: str) -> list[str]:
    """One PNG per (suite, env) of ``folder``: each method's mean over its finished seeds, 95% interval band."""
    import matplotlib.pyplot as plt

    from sb3_goalgan.plotting import plot_curves

    groups: dict[tuple[str, str], list[str]] = {}
    for csv_path, _, _ in _curves(folder, metric):
        suite, env = os.path.basename(csv_path).split("__")[:2]
        groups.setdefault((suite, env), []).append(csv_path)
    written = []
    for (suite, env), paths in sorted(groups.items()):
        reference = None
        if suite.split("-")[0] == "pointmass" and "PointMass" in env:
            n = int(env.split("PointMass")[1][0])
            reference = {f"paper {m}": v[n] for m, v in PAPER_POINTMASS.items()}
        if area == "goalgail" and suite == "noisy":
            expert = [read_json(p[: -len(".csv")] + ".json")["demos"]["expert_success_check"] for p in paths]
            reference = {"noisy expert": float(np.mean(expert))}
        out = os.path.join(folder, f"{suite}__{env}.png")
        fig = plot_curves(paths, metric=metric, out=out, reference=reference, band="ci95",
                          title=f"{env} ({suite}): {metric} vs env steps\nmean and 95% interval over seeds")
        plt.close(fig)
        written.append(out)
    return written


def goal_space_strips(folder: str, n_panels: int = 6) -> list[str]:
    """For every job with goal-space pictures (``<folder>/goal_space/<job>/goals_<steps>.png``, drawn after each
    evaluation): ``<folder>/<job>__goal_space.png``, ``n_panels`` of them evenly spaced from first to last side by
    side, so that one figure shows the GOID goals moving outward (the paper's Fig. 2 sequence)."""
    import matplotlib.pyplot as plt

    written = []
    for job_dir in sorted(glob.glob(os.path.join(folder, "goal_space", "*"))):
        pictures = sorted(glob.glob(os.path.join(job_dir, "goals_*.png")))
        if not pictures:
            continue
        chosen = [pictures[i] for i in sorted(set(np.linspace(0, len(pictures) - 1, n_panels).round().astype(int)))]
        images = [plt.imread(path) for path in chosen]
        aspect = images[0].shape[1] / images[0].shape[0]  # Fetch's pictures hold two projections side by side
        fig, axes = plt.subplots(1, len(chosen), figsize=(2.7 * aspect * len(chosen), 3.0), squeeze=False)
        for ax, image in zip(axes[0], images):
            ax.imshow(image)
            ax.set_axis_off()
        fig.suptitle(f"{os.path.basename(job_dir)}: goals after evaluations (too easy / GOID / too hard)", fontsize=9)
        fig.tight_layout()
        out = os.path.join(folder, f"{os.path.basename(job_dir)}__goal_space.png")
        fig.savefig(out, dpi=110)
        plt.close(fig)
        written.append(out)
    return written


def write_area(folder: str, area: str, metric: str) -> None:
    threshold = 0.95 if metric == "coverage" else 0.8
    text = (f"Generated by `{_RUN} --summary` from the finished jobs here (a CSV with its JSON).\n\n"
            + summary_table(folder, metric, threshold))
    atomic_write_text(os.path.join(folder, "summary.md"), text)
    aggregate(folder, metric, **AGGREGATE[area])
    plots = plot_area(folder, area, metric) + goal_space_strips(folder)
    verdicts = write_targets(folder, area)
    print(f"{folder}: summary.md, aggregate.md/json, {len(plots)} plots, targets.md "
          f"({sum(v.status == 'met' for v in verdicts)} of {len(verdicts)} met)")


def write_readme(readme: str, results: str, areas: Sequence[str] = ("goalgan", "goalgail")) -> None:
    """The README's results rows (between the area's markers) regenerated from the finished jobs."""
    for area in areas:
        metric, rows = HEADLINES[area]
        groups = load_groups(os.path.join(results, area), metric, finished_only=True)
        # Each row's title links to its curves (plot_area's PNG of the suite and env), relative to the README.
        pngs = {id(row): os.path.join(results, area, f"{row['suite']}__{row['env']}.png") for row in rows}
        rows = [dict(row, plot=os.path.relpath(pngs[id(row)], os.path.dirname(os.path.abspath(readme))))
                if os.path.exists(pngs[id(row)]) else row for row in rows]
        if not replace_marked_block(readme, *README_MARKERS[area], headline_table(groups, rows, metric)):
            raise SystemExit(f"{readme} has no {' / '.join(README_MARKERS[area])} markers")
        print(f"wrote the {area} results rows of {readme}")
