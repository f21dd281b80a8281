"""The open issues' targets checked on the finished jobs of a results area: each one **met**, **not met**, **not
shown** (the data cannot decide it) or **not measured** (a job it needs has not finished), with the figure it rests
on. Written as ``targets.md`` / ``targets.json`` beside ``summary.md`` by ``python benchmarks/run.py --summary``.

Rules, so that a verdict is the same whoever reads the CSVs:

- a mean over seeds is taken only once every seed the suite names has finished (more finished seeds are used too);
- env steps to a threshold: a seed that never got there counts at its last step and is *censored*, so a mean with a
  censored seed is a lower bound. A ratio "A <= r x B" is then decided in one direction only: A censored can still
  prove "not met", B censored can still prove "met"; otherwise it is "not shown";
- a value "at" an env-step count is each seed's curve interpolated there (as in ``aggregate.md``); a seed whose
  curve ends before it has not been measured there.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from aggregate import Group, _interval, finished_jobs, load_groups, separated
from suites import SUITES

from sb3_goalgan.common.io import atomic_write_json, atomic_write_text, read_json
from sb3_goalgan.common.results import read_rows
from sb3_goalgan.common.stats import bootstrap_ci

MET, NOT_MET, NOT_SHOWN, NOT_MEASURED = "met", "not met", "not shown", "not measured"


@dataclass
class Verdict:
    """One target: its wording, its status and the figure it rests on; ``topic``: set by the list it is in."""

    target: str
    status: str
    figure: str
    topic: str = ""


Groups = dict[tuple[str, str, str], Group]


def _of_topic(topic: str, verdicts: list[Verdict]) -> list[Verdict]:
    for verdict in verdicts:
        verdict.topic = topic
    return verdicts


def _file_env(env: str) -> str:
    return env.replace("/", "_")


def _group(groups: Groups, suite: str, env: str, method: str,
           seeds: Sequence[int] | None = None) -> tuple[Group | None, str]:
    """The finished group of ``method`` (``"<suite>/<method>"``: of another suite, e.g. a ``--tag`` variant) if every
    one of ``seeds`` (default: its suite's) has finished, else ``(None, why)``."""
    if "/" in method:
        suite, method = method.split("/", 1)
    wanted = set(SUITES[suite.split("-")[0]].seeds if seeds is None else seeds)
    group = groups.get((suite, _file_env(env), method))
    have = set(group.seeds) if group else set()
    if not wanted <= have:
        return None, f"{suite} {method}: seeds {sorted(have)} of {sorted(wanted)} finished"
    return group, ""


def _steps_to(group: Group, threshold: float) -> tuple[float, bool, str]:
    """Mean env steps to ``threshold`` over the seeds, whether any seed is censored, and the figure's text."""
    hits = group.steps_to(threshold)
    mean = float(np.mean([s for s, _ in hits]))
    censored = any(c for _, c in hits)
    per_seed = ", ".join(f"{s / 1000:.0f}k{'+' if c else ''}" for s, c in hits)
    return mean, censored, f"{'>= ' if censored else ''}{mean / 1000:.0f}k ({per_seed})"


def steps_ratio(groups: Groups, suite: str, env: str, method: str, other: str, threshold: float,
                at_most: float, seeds: Sequence[int] | None = None) -> Verdict:
    """Target: env steps to ``threshold``, mean over seeds, ``method`` <= ``at_most`` x ``other``."""
    target = f"{suite}: env steps to {threshold}, {method} <= {at_most:g}x {other}"
    (a, why_a), (b, why_b) = _group(groups, suite, env, method, seeds), _group(groups, suite, env, other, seeds)
    if a is None or b is None:
        return Verdict(target, NOT_MEASURED, "; ".join(w for w in (why_a, why_b) if w))
    (mean_a, cens_a, text_a), (mean_b, cens_b, text_b) = _steps_to(a, threshold), _steps_to(b, threshold)
    ratio = mean_a / mean_b
    figure = f"{method} {text_a} vs {other} {text_b}: {ratio:.2f}x"
    if not cens_a and not cens_b:
        status = MET if ratio <= at_most else NOT_MET
    elif cens_a and not cens_b:  # the true ratio is larger than the one computed
        status = NOT_MET if ratio > at_most else NOT_SHOWN
    elif cens_b and not cens_a:  # the true ratio is smaller
        status = MET if ratio <= at_most else NOT_SHOWN
    else:
        status = NOT_SHOWN
    if status == NOT_SHOWN:
        figure += " (a censored mean: the ratio is only bounded)"
    return Verdict(target, status, figure)


def steps_at_most(groups: Groups, suite: str, env: str, method: str, threshold: float, at_most: float) -> Verdict:
    """Target: env steps to ``threshold``, mean over seeds, <= ``at_most`` (a censored mean can only prove "not
    met")."""
    target = f"{suite}: env steps to {threshold}, {method} mean <= {at_most / 1000:.0f}k"
    group, why = _group(groups, suite, env, method)
    if group is None:
        return Verdict(target, NOT_MEASURED, why)
    mean, censored, text = _steps_to(group, threshold)
    if not censored:
        return Verdict(target, MET if mean <= at_most else NOT_MET, text)
    return Verdict(target, NOT_MET if mean > at_most else NOT_SHOWN, text)


def _values_at(group: Group, steps: float) -> np.ndarray | None:
    """Each seed's metric at ``steps`` (interpolated), or None if a seed's curve ends before it."""
    if group.common_end < steps:
        return None
    return group.on_grid(np.array([float(steps)]))[:, 0]


def _interval_text(values: np.ndarray) -> str:
    low, high = bootstrap_ci(values)
    return f"{np.mean(values):.3f} [{low:.3f}, {high:.3f}] ({', '.join(f'{v:.2f}' for v in values)})"


def level_at(groups: Groups, suite: str, env: str, method: str, steps: float, at_least: float,
             every_seed: bool = False, seeds: Sequence[int] | None = None) -> Verdict:
    """Target: ``method``'s metric at ``steps`` >= ``at_least``, the mean over seeds or (``every_seed``) each seed's."""
    what = "every seed" if every_seed else "mean"
    target = f"{suite} {env}: {method} at {steps / 1000:.0f}k >= {at_least:g} ({what})"
    group, why = _group(groups, suite, env, method, seeds)
    values = None if group is None else _values_at(group, steps)
    if values is None:
        return Verdict(target, NOT_MEASURED, why or f"a seed ends before {steps / 1000:.0f}k")
    ok = bool(np.all(values >= at_least)) if every_seed else bool(np.mean(values) >= at_least)
    return Verdict(target, MET if ok else NOT_MET, _interval_text(values))


def _pair_at(groups: Groups, suite: str, env: str, method: str, other: str, steps: float,
             seeds: Sequence[int] | None = None) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """Both methods' per-seed values at ``steps`` (None where not measured there) and why one is missing."""
    (a, why_a), (b, why_b) = _group(groups, suite, env, method, seeds), _group(groups, suite, env, other, seeds)
    va = None if a is None else _values_at(a, steps)
    vb = None if b is None else _values_at(b, steps)
    return va, vb, "; ".join(w for w in (why_a, why_b) if w) or f"a curve ends before {steps / 1000:.0f}k"


def value_ratio_at(groups: Groups, suite: str, env: str, method: str, other: str, steps: float,
                   at_least: float, seeds: Sequence[int] | None = None) -> Verdict:
    """Target: ``method``'s mean at ``steps`` >= ``at_least`` x ``other``'s."""
    target = f"{suite} {env}: {method} >= {at_least:g}x {other} at {steps / 1000:.0f}k"
    va, vb, why = _pair_at(groups, suite, env, method, other, steps, seeds)
    if va is None or vb is None:
        return Verdict(target, NOT_MEASURED, why)
    ratio = float(np.mean(va) / np.mean(vb)) if np.mean(vb) > 0 else float("inf")
    return Verdict(target, MET if ratio >= at_least else NOT_MET,
                   f"{method} {_interval_text(va)} vs {other} {_interval_text(vb)}: {ratio:.1f}x")


def compared_at(groups: Groups, suite: str, env: str, method: str, other: str, steps: float,
                seeds: Sequence[int] | None = None) -> Verdict:
    """A comparison the issue asks to *report* (no threshold): met once both are measured; the figure says whether
    the 95% intervals separate."""
    target = f"{suite} {env}: {method} vs {other} at {steps / 1000:.0f}k reported"
    va, vb, why = _pair_at(groups, suite, env, method, other, steps, seeds)
    if va is None or vb is None:
        return Verdict(target, NOT_MEASURED, why)
    verdict = (f"{method if np.mean(va) > np.mean(vb) else other} ahead (intervals separate)"
               if separated(_interval(va), _interval(vb)) else "not separated")
    return Verdict(target, MET, f"{method} {_interval_text(va)} vs {other} {_interval_text(vb)}: {verdict}")


def not_below_interval(groups: Groups, suite: str, env: str, method: str, reference: str, steps: float) -> Verdict:
    """Target: a rerun loses nothing: ``method``'s mean at ``steps`` is not below the 95% interval of
    ``reference`` there (above it counts as kept)."""
    target = f"{suite} {env}: {method} at {steps / 1000:.0f}k not below {reference}'s 95% interval"
    va, vb, why = _pair_at(groups, suite, env, method, reference, steps)
    if va is None or vb is None:
        return Verdict(target, NOT_MEASURED, why)
    low, _ = bootstrap_ci(vb)
    return Verdict(target, MET if np.mean(va) >= low else NOT_MET,
                   f"{method} {_interval_text(va)} vs {reference} {_interval_text(vb)}")


def separated_above(groups: Groups, suite: str, env: str, method: str, others: Sequence[str], steps: float) -> Verdict:
    """Target: ``method``'s 95% interval at ``steps`` above each of ``others``' (no overlap)."""
    target = f"{suite} {env}: {method} at {steps / 1000:.0f}k separated above {', '.join(others)}"
    figures, ok, va = [], True, None
    for other in others:
        va, vb, why = _pair_at(groups, suite, env, method, other, steps)
        if va is None or vb is None:
            return Verdict(target, NOT_MEASURED, why)
        above = np.mean(va) > np.mean(vb) and separated(_interval(va), _interval(vb))
        ok &= bool(above)
        figures.append(f"{other} {_interval_text(vb)}{'' if above else ' (not separated)'}")
    assert va is not None, "separated_above needs at least one other method"
    return Verdict(target, MET if ok else NOT_MET, f"{method} {_interval_text(va)} vs " + "; ".join(figures))


def every_seed_steady(groups: Groups, suite: str, env: str, method: str,
                      seeds: Sequence[int] | None = None, within: float = 0.05) -> Verdict:
    """Target: no forgetting at the end: each of every seed's last three evaluations within ``within`` of its best."""
    target = f"{suite} {env}: every {method} seed's last 3 evaluations within {within:g} of its best"
    group, why = _group(groups, suite, env, method, seeds)
    if group is None:
        return Verdict(target, NOT_MEASURED, why)
    chosen = group.seeds if seeds is None else list(seeds)
    misses = [f"seed {seed}: best {values.max():.2f}, last 3 {', '.join(f'{v:.2f}' for v in values[-3:])}"
              for seed in chosen for values in [group.curves[seed][1]] if values[-3:].min() < values.max() - within]
    return Verdict(target, NOT_MET if misses else MET,
                   "; ".join(misses) or f"{len(chosen)} of {len(chosen)} seeds steady")


def _job_prefix(suite: str, tag: str) -> str:
    return f"{suite}-{tag}" if tag else suite


def reruns_identical(folder: str, suite: str, rerun_tag: str = "rerun", original_tag: str = "",
                     method: str = "goalgan") -> Verdict:
    """Target: every finished ``method`` job of ``suite`` under ``rerun_tag`` (the same settings run again on the
    current code) has the rows of the committed job under ``original_tag`` it repeats, evaluation for evaluation
    (env steps and metric equal, up to the rerun's last row)."""
    rerun, original = _job_prefix(suite, rerun_tag), _job_prefix(suite, original_tag)
    target = f"{suite}: every finished {rerun} {method} job repeats the rows of {original} exactly"
    reruns = finished_jobs(folder, f"{rerun}__*__{method}__s*.json")
    if not reruns:
        return Verdict(target, NOT_MEASURED, f"no finished {rerun} {method} job")
    same, differ = [], []
    for csv_path, _, rows in reruns:
        job = os.path.basename(csv_path)[len(rerun) + 2: -len(".csv")]  # <env>__<method>__s<seed>
        before_path = os.path.join(folder, f"{original}__{job}.csv")
        before = read_rows(before_path) if os.path.exists(before_path) else []
        equal = bool(before) and len(rows) <= len(before) and all(
            a["env_steps"] == b["env_steps"] and a.get(key) == b.get(key)
            for a, b in zip(rows, before) for key in ("coverage", "success_rate"))
        (same if equal else differ).append(f"{job} ({len(rows)} rows)" if before else f"{job} (no {original} job)")
    figure = f"{len(same)} of {len(reruns)} identical" + (": " + ", ".join(same) if same else "")
    if differ:
        figure += "; differ: " + ", ".join(differ)
    return Verdict(target, NOT_MET if differ else MET, figure)


def all_finished(groups: Groups, suite: str, env: str, methods: Sequence[str], target: str,
                 seeds: Sequence[int] | None = None) -> Verdict:
    """Target: every one of ``methods`` finished on ``seeds`` (default: its suite's): a table the issue asks for."""
    missing = [why for m in methods for g, why in [_group(groups, suite, env, m, seeds)] if g is None]
    return Verdict(target, NOT_MEASURED if missing else MET,
                   "; ".join(missing) or f"{', '.join(methods)}: every seed finished")


def with_issue_options(info: dict[str, Any]) -> bool:
    """Whether a Goal GAN job ran with the Goal GAN issue's curriculum (free graded labels, from the success model or
    the calibrated critic; stall push; goal replay: ``suites.PREDICTOR``) rather than an earlier setting."""
    settings = info.get("curriculum_settings")
    if settings:  # the resolved settings (jobs run since the curriculum's presets)
        guards = {g["name"] for g in settings.get("guards", [])}
        return settings["labeler"]["name"] in ("predictor", "critic") and {"stall", "replay"} <= guards
    kwargs = info.get("callback_kwargs") or {}
    return kwargs.get("label_source") in ("predictor", "critic") and bool(kwargs.get("stall_patience")) \
        and bool(kwargs.get("replay_old_fraction"))


def _goalgan_jobs(folder: str, issue_options: bool) -> list[tuple[str, dict[str, Any], list[dict[str, Any]]]]:
    """(job, summary, rows) of every finished Goal GAN job of a suite's own settings or of its ``-predictor`` tag
    (the suite with ``--overrides`` :data:`suites.PREDICTOR`) that ran with the issue's curriculum options, or
    (``issue_options=False``) without them. Other ``--tag`` variants are one-off experiments (each in the results
    README), not what the targets are about."""
    out = []
    for csv_path, info, rows in finished_jobs(folder, "*__goalgan__s*.json"):
        suite, _, tag = os.path.basename(csv_path).split("__")[0].partition("-")
        if (suite in SUITES and SUITES[suite].kind == "curriculum"
                and tag in ("", "predictor")
                and with_issue_options(info) == issue_options):
            out.append((os.path.basename(csv_path)[: -len(".csv")], info, rows))
    return out


def per_job(folder: str, target: str, failed: Any) -> list[Verdict]:
    """A target on every Goal GAN job, one verdict for the jobs with the issue's curriculum options and one for the
    others: ``failed(summary, rows)`` is None where a job meets it, else its figure."""
    out = []
    for issue_options, which in ((True, "the issue's curriculum options"), (False, "earlier settings")):
        jobs = _goalgan_jobs(folder, issue_options)
        if not jobs:
            out.append(Verdict(f"{target}, {which}", NOT_MEASURED, "no finished Goal GAN job"))
            continue
        misses = [f"{job} ({why})" for job, info, rows in jobs for why in [failed(info, rows)] if why is not None]
        figure = f"{len(jobs) - len(misses)} of {len(jobs)} jobs" + (": misses " + "; ".join(misses) if misses else "")
        out.append(Verdict(f"{target}, {which}", NOT_MET if misses else MET, figure))
    return out


def longest_goid_drought(label_history: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]],
                         below: float = 0.95) -> int:
    """The most consecutive outer iterations with a GOID share of 0 while coverage (the last evaluation at or before
    the iteration) was below ``below``: the Goal GAN issue's stall measure (target: at most 2)."""
    longest = run = 0
    for entry in label_history:
        before = [r["coverage"] for r in rows if r["env_steps"] <= entry["env_steps"]]
        if entry["goid"] <= 0.0 and (not before or before[-1] < below):
            run += 1
            longest = max(longest, run)
        else:
            run = 0
    return longest


def stable(values: Sequence[float]) -> bool:
    """The Goal GAN issue's stability measure: the mean of the last 3 evaluations >= the best - 0.05."""
    return float(np.mean(values[-3:])) >= max(values) - 0.05


def _unstable(info: dict[str, Any], rows: list[dict[str, Any]]) -> str | None:
    values = [r["coverage"] for r in rows]
    return None if stable(values) else f"best {max(values):.2f}, last 3 {np.mean(values[-3:]):.2f}"


def _stalled(info: dict[str, Any], rows: list[dict[str, Any]]) -> str | None:
    run = longest_goid_drought(info.get("label_history") or [], rows)
    return None if run <= 2 else f"{run} GOID-0 iterations in a row"


def _costly(info: dict[str, Any], rows: list[dict[str, Any]]) -> str | None:
    steps, time = info.get("labelling_share_of_env_steps", 0.0), info.get("curriculum_share_of_train_time", 0.0)
    return None if steps <= 0.15 and time <= 0.15 else f"{steps:.0%} of env steps, {time:.0%} of train time"


def goalgan_targets(folder: str, groups: Groups | None = None) -> list[Verdict]:
    """The first Goal GAN targets: the mazes' ratios to the baselines, stability, no stall, the curriculum's cost."""
    groups = groups if groups is not None else load_groups(folder, "coverage", finished_only=True)
    out = [steps_ratio(groups, suite, env, "goalgan", "uniform", 0.9, 0.5)
           for suite, env in (("medium_sac", "PointMaze_Medium-v3"), ("large_sac", "PointMaze_Large-v3"),
                              ("antumaze_sac", "AntMaze_UMaze-v5"))]
    for suite, env in (("umaze_sac_neg", "PointMaze_UMaze-v3"), ("medium_sac", "PointMaze_Medium-v3"),
                       ("large_sac", "PointMaze_Large-v3")):
        out += [steps_ratio(groups, suite, env, "goalgan", other, 0.9, 1.0)
                for other in ("uniform_feasible", "mega")]
    out += [
        *per_job(folder, "stability: on every Goal GAN job the mean of the last 3 evaluations >= best - 0.05",
                 _unstable),
        *per_job(folder, "no stall: GOID share 0 for at most 2 consecutive iterations while coverage < 0.95",
                 _stalled),
        *per_job(folder, "curriculum cost <= 15% of env steps and <= 15% of training wall time", _costly),
    ]
    out += [level_at(groups, "pointmass", f"sb3_goalgan/PointMass{n}D-v0", "goalgan", 500_000, 0.95)
            for n in (2, 3, 4)]
    out.append(level_at(groups, "umaze_trpo", "PointMaze_UMaze-v3", "goalgan", 350_000, 0.95))
    return _of_topic("Goal GAN", out)


def _throughput(folder: str, suite: str, what: str) -> list[Verdict]:
    paths = sorted(glob.glob(os.path.join(folder, f"{suite}__*__s0.json")))
    speed, memory = f"throughput {what} >= 1.0x at the default rows", f"peak memory {what} <= 1.2x"
    if not paths:
        return [Verdict(speed, NOT_MEASURED, f"no {suite} job"), Verdict(memory, NOT_MEASURED, "")]
    ratio = read_json(paths[0])["ratios"]["goalgail/sb3"]
    source = f"`{os.path.basename(paths[0])}`"
    return [Verdict(speed, MET if ratio["ratio"] >= 1.0 else NOT_MET, f"{ratio['ratio']:.2f}x ({source})"),
            Verdict(memory, MET if ratio["memory_ratio"] <= 1.2 else NOT_MET,
                    f"{ratio['memory_ratio']:.2f}x ({source})")]


def goalgail_targets(folder: str) -> list[Verdict]:
    """The first goalGAIL targets: expert and noisy-expert PickAndPlace, TQC, FetchPush, throughput."""
    groups = load_groups(folder, "success_rate", finished_only=True)
    pnp, push = "FetchPickAndPlace-v4", "FetchPush-v4"
    out = [
        level_at(groups, "expert", pnp, "goalgail", 200_000, 0.8, every_seed=True),
        level_at(groups, "expert", pnp, "goalgail", 200_000, 0.9),
        all_finished(groups, "expert", pnp, ["goalgail", "goalgail_const", "goalgail_nodisc", "goalgail_norelabel",
                                             "gail_const"], "the ablation table (expert demos), seeds 0 1 2"),
        all_finished(groups, "noisy", pnp, ["goalgail", "her_bc"], "the ablation table (noisy expert), seeds 0 1 2"),
        level_at(groups, "expert_tqc", pnp, "goalgail_tqc", 200_000, 0.9),
        value_ratio_at(groups, "expert_tqc", pnp, "goalgail_tqc", "tqc_her", 200_000, 3.0),
        # FetchPush: seeds 0 1, as the issue asks (the expert suite's default is 0 1 2).
        all_finished(groups, "expert", push, ["goalgail", "her", "her_bc"], "FetchPush runs: goalgail, her, her_bc, "
                     "seeds 0 1", seeds=(0, 1)),
        level_at(groups, "expert", push, "goalgail", 200_000, 0.8, seeds=(0, 1)),
        value_ratio_at(groups, "expert", push, "goalgail", "her", 200_000, 3.0, seeds=(0, 1)),
        compared_at(groups, "noisy", pnp, "goalgail", "her_bc", 200_000),
        *_throughput(folder, "throughput", "vs SB3 DDPG + HER"),
        *_throughput(folder, "throughput_tqc", "vs sb3-contrib TQC + HER"),
    ]
    return _of_topic("goalGAIL", out)


def preset_targets(folder: str, groups: Groups | None = None) -> list[Verdict]:
    """The presets' targets: each suite's own Goal GAN (no ``--tag``: the preset, plus the multi-path maze's own
    settings) as fast as the variants it replaced, and the on-policy rows kept on a rerun of the current code
    (``--tag rerun``, the same command)."""
    groups = groups if groups is not None else load_groups(folder, "coverage", finished_only=True)
    out = [steps_at_most(groups, "umaze_sac_neg", "PointMaze_UMaze-v3", "goalgan", 0.9, 55_000),
           steps_at_most(groups, "medium_sac", "PointMaze_Medium-v3", "goalgan", 0.9, 130_000)]
    out += [not_below_interval(groups, "pointmass", f"sb3_goalgan/PointMass{n}D-v0", "pointmass-rerun/goalgan",
                               "goalgan", 500_000) for n in range(2, 7)]
    out.append(not_below_interval(groups, "umaze_trpo", "PointMaze_UMaze-v3", "umaze_trpo-rerun/goalgan", "goalgan",
                                  1_000_000))
    out += [reruns_identical(folder, "pointmass"), reruns_identical(folder, "umaze_trpo"),
            reruns_identical(folder, "medium_sac", rerun_tag="", original_tag="ngoals200-frontier")]
    return _of_topic("presets", out)


def payoff_targets(folder: str, groups: Groups | None = None) -> list[Verdict]:
    """Where the curriculum pays off: the large maze on 3 seeds, PPO on the point mass, no forgetting in 4-D."""
    groups = groups if groups is not None else load_groups(folder, "coverage", finished_only=True)
    large = ("large_sac", "PointMaze_Large-v3")
    out = [steps_ratio(groups, *large, "goalgan", "uniform", 0.8, 0.7, seeds=(0, 1, 2)),
           steps_ratio(groups, *large, "goalgan", "mega", 0.8, 1.0, seeds=(0, 1, 2))]
    for n in range(2, 7):
        env = f"sb3_goalgan/PointMass{n}D-v0"
        out += [level_at(groups, "pointmass_ppo", env, "goalgan", 500_000, 0.9 if n == 6 else 0.95),
                separated_above(groups, "pointmass_ppo", env, "goalgan", ("uniform", "uniform_l2", "fit_all"),
                                500_000),
                every_seed_steady(groups, "pointmass_ppo", env, "goalgan")]
    four = ("pointmass", "sb3_goalgan/PointMass4D-v0")
    out += [level_at(groups, *four, "goalgan", 600_000, 0.95, seeds=(0, 1, 2)),
            every_seed_steady(groups, *four, "goalgan", seeds=(0, 1, 2))]
    return _of_topic("where the curriculum pays off", out)


def coverage_targets(folder: str) -> list[Verdict]:
    """Every coverage topic's targets, on the area's finished jobs read once."""
    groups = load_groups(folder, "coverage", finished_only=True)
    return goalgan_targets(folder, groups) + preset_targets(folder, groups) + payoff_targets(folder, groups)


TARGETS = {"goalgan": coverage_targets, "goalgail": goalgail_targets}


def markdown(verdicts: Sequence[Verdict]) -> str:
    lines = ["| topic | target | status | figure |", "|---|---|---|---|"]
    lines += [f"| {v.topic} | {v.target} | **{v.status}** | {v.figure} |" for v in verdicts]
    return "\n".join(lines) + "\n"


def write_targets(folder: str, area: str) -> list[Verdict]:
    """``targets.md`` and ``targets.json`` of ``folder`` (the results of ``area``)."""
    verdicts = TARGETS[area](folder)
    head = ("Generated by `python benchmarks/run.py --summary` from the finished jobs here; the rules are in "
            "`benchmarks/targets.py`.\n\n")
    atomic_write_text(os.path.join(folder, "targets.md"), head + markdown(verdicts))
    atomic_write_json(os.path.join(folder, "targets.json"), [asdict(v) for v in verdicts])
    return verdicts
