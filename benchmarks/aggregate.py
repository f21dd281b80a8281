"""Aggregate over seeds: mean and 95% bootstrap interval of a metric at each evaluation step, and of the env steps
to reach a threshold (a seed that never gets there is *censored*: counted at its last step, flagged, never dropped).

Reads every per-job CSV (``method,env,seed,env_steps,<metric>``, named ``<suite>__<env>__<method>__s<seed>.csv``)
in a results folder and writes ``aggregate.md`` (one table per suite and env) and ``aggregate.json`` there. Seeds
are compared at common steps only: each seed's curve is interpolated linearly between its evaluations onto a grid
of multiples of ``--every`` up to the last step every seed of the group has reached.

::

    python benchmarks/aggregate.py benchmarks/results/goalgan --metric coverage --every 50000 --thresholds 0.9 0.95
    python benchmarks/aggregate.py benchmarks/results/goalgail --metric success_rate --every 10000 --thresholds 0.6
"""

from __future__ import annotations

import argparse
import glob
import math
import os
import re
import warnings
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_goalgan.common.io import atomic_write_json, atomic_write_text, read_json
from sb3_goalgan.common.results import METRICS, DamagedResultsError, read_rows, write_rows
from sb3_goalgan.common.stats import bootstrap_ci

#: ``<suite>__<env>__<method>__s<seed>.csv``: the fields never contain a double underscore.
_JOB = re.compile(r"^(?P<suite>.+?)__(?P<env>.+?)__(?P<method>.+?)__s(?P<seed>\d+)\.csv$")


@dataclass
class Group:
    """One (suite, env, method): a curve per seed."""

    suite: str
    env: str
    method: str
    curves: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def seeds(self) -> list[int]:
        return sorted(self.curves)

    @property
    def common_end(self) -> int:
        """The last env step every seed has reached."""
        return int(min(steps[-1] for steps, _ in self.curves.values()))

    def on_grid(self, grid: np.ndarray) -> np.ndarray:
        """``(n_seeds, len(grid))``: each seed's metric interpolated between its evaluations."""
        return np.stack([np.interp(grid, steps, values) for steps, values in
                         (self.curves[s] for s in self.seeds)])

    def steps_to(self, threshold: float, horizon: float | None = None) -> list[tuple[int, bool]]:
        """Per seed: ``(env steps of the first evaluation >= threshold, False)`` or, if it never got there,
        ``(last step, True)`` (censored). With ``horizon`` only evaluations up to it count and every seed that
        misses is censored there, so that methods run for different budgets compare on the same footing."""
        out = []
        for seed in self.seeds:
            steps, values = self.curves[seed]
            if horizon is not None:
                steps, values = steps[steps <= horizon], values[steps <= horizon]
            hit = np.flatnonzero(values >= threshold)
            end = int(horizon) if horizon is not None else int(steps[-1])
            out.append((int(steps[hit[0]]), False) if len(hit) else (end, True))
        return out


def _rows_from_summary(info: dict[str, Any], metric: str) -> list[dict[str, Any]] | None:
    """The rows a job's JSON records itself (goalGAIL jobs keep their whole ``curve``), or None."""
    curve = info.get("curve")
    if not isinstance(curve, list) or not all(isinstance(p, list) and len(p) == 2 for p in curve):
        return None
    key = {"method": str(info.get("method", "")), "env": str(info.get("env", "")), "seed": str(info.get("seed", ""))}
    return [{**key, "env_steps": int(steps), metric: float(value)} for steps, value in curve]


def _rows_from_checkpoint(csv_path: str) -> list[dict[str, Any]] | None:
    """The rows saved in the job's newest complete checkpoint (``checkpoints/<job>/`` beside its CSV), or None."""
    from sb3_goalgan.checkpoint import CheckpointError, TrainingCheckpoint

    folder = os.path.join(os.path.dirname(csv_path), "checkpoints", os.path.basename(csv_path)[: -len(".csv")])
    if not os.path.isdir(folder):
        return None
    try:
        rows = TrainingCheckpoint(folder).read_meta().get("rows")
    except CheckpointError:
        return None
    return [dict(r) for r in rows] if isinstance(rows, list) and rows else None


def _disagreement(rows: list[dict[str, Any]], info: dict[str, Any]) -> str | None:
    """How the last row contradicts the job's JSON (its ``env_steps``, ``final_<metric>``), or None."""
    if not rows:
        return "no rows"
    last = rows[-1]
    metric = next((m for m in METRICS if m in last), None)
    if isinstance(info.get("env_steps"), (int, float)) and last["env_steps"] != int(info["env_steps"]):
        return f"its last row is at {last['env_steps']} env steps, the JSON says {int(info['env_steps'])}"
    final = info.get(f"final_{metric}") if metric else None
    if isinstance(final, (int, float)) and not math.isclose(float(last[metric]), float(final), abs_tol=1e-9):
        return f"its last {metric} is {last[metric]}, the JSON's final_{metric} is {final}"
    return None


def read_finished_job(csv_path: str, json_path: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The summary and rows of a finished job, its JSON the authority: a CSV with a damaged row (cut short, a
    garbled number) or whose last row contradicts the JSON is reported (file, line) and repaired from the rows the
    JSON or the job's checkpoint keep, when those agree with the JSON (the CSV is rewritten); otherwise refused.

    :raises DamagedResultsError: the CSV is damaged and nothing to repair it from agrees with the JSON
    """
    info = read_json(json_path)
    problem: str | None = None
    rows: list[dict[str, Any]] = []
    try:
        rows = read_rows(csv_path)
        problem = _disagreement(rows, info)
        if problem is not None:
            problem = f"{csv_path}: {problem}"
    except DamagedResultsError as exc:
        problem = str(exc)
    if problem is None:
        return info, rows
    metric = next((m for m in METRICS if f"final_{m}" in info), None)
    for source, repaired in (("its JSON's curve", _rows_from_summary(info, metric) if metric else None),
                             ("its checkpoint", _rows_from_checkpoint(csv_path))):
        if repaired and _disagreement(repaired, info) is None:
            metric_of_rows = next(m for m in METRICS if m in repaired[-1])
            write_rows(csv_path, repaired, metric_of_rows)
            warnings.warn(f"{problem}; repaired from {source} ({len(repaired)} rows, ending as {json_path} says)",
                          stacklevel=2)
            return info, repaired
    raise DamagedResultsError(f"{problem}; nothing agreeing with {json_path} to repair it from (no curve in the "
                              "JSON, no checkpoint): refused. Restore the CSV (e.g. from git) or rerun the job with "
                              "the JSON's command after deleting both files")


def finished_jobs(folder: str, pattern: str = "*__s*.json") -> list[tuple[str, dict[str, Any], list[dict[str, Any]]]]:
    """(csv path, summary, rows) of every finished job of ``folder`` whose summary JSON matches ``pattern``: a job
    is finished once its JSON (written when it ends) exists beside its CSV; read by :func:`read_finished_job`."""
    out = []
    for json_path in sorted(glob.glob(os.path.join(folder, pattern))):
        csv_path = json_path[: -len(".json")] + ".csv"
        if os.path.exists(csv_path):
            out.append((csv_path, *read_finished_job(csv_path, json_path)))
    return out


def load_groups(folder: str, metric: str, finished_only: bool = False) -> dict[tuple[str, str, str], Group]:
    """Every per-job CSV of ``folder``, grouped by (suite, env, method); ``finished_only``: only the jobs whose
    summary JSON (written when a job ends) exists, so that a running job's partial curve counts nowhere. A finished
    job is read by :func:`read_finished_job`; a running job's damaged CSV is reported and left out."""
    groups: dict[tuple[str, str, str], Group] = {}
    for path in sorted(glob.glob(os.path.join(folder, "*__s*.csv"))):
        match = _JOB.match(os.path.basename(path))
        json_path = path[: -len(".csv")] + ".json"
        finished = os.path.exists(json_path)
        if match is None or (finished_only and not finished):
            continue
        if finished:
            job_rows = read_finished_job(path, json_path)[1]
        else:
            try:
                job_rows = read_rows(path)
            except DamagedResultsError as exc:
                warnings.warn(f"{exc}; a running job's rows, left out", stacklevel=2)
                continue
        rows = [(int(r["env_steps"]), float(r[metric])) for r in job_rows if metric in r]  # (other metrics:
        # e.g. the throughput suite's steps_per_second beside the goalGAIL curves)
        if not rows:
            continue
        rows.sort()
        key = (match["suite"], match["env"], match["method"])
        group = groups.setdefault(key, Group(*key))
        group.curves[int(match["seed"])] = (np.array([s for s, _ in rows], dtype=np.float64),
                                            np.array([v for _, v in rows], dtype=np.float64))
    return groups


def _interval(values: np.ndarray) -> dict[str, Any]:
    low, high = bootstrap_ci(values)
    return {"mean": float(np.mean(values)), "ci95": [float(low), float(high)], "per_seed": values.tolist()}


def summarize_group(group: Group, every: int, thresholds: Sequence[float],
                    horizon: float | None = None) -> dict[str, Any]:
    """The aggregate of one group (JSON-ready); ``horizon``: see :meth:`Group.steps_to`."""
    end = group.common_end
    grid = np.arange(0, end + 1, every, dtype=np.float64)
    if grid[-1] != end:
        grid = np.append(grid, end)
    values = group.on_grid(grid)
    low, high = bootstrap_ci(values)
    out: dict[str, Any] = {
        "suite": group.suite, "env": group.env, "method": group.method, "seeds": group.seeds,
        "common_end": end,
        "curve": {"env_steps": grid.astype(int).tolist(), "mean": values.mean(axis=0).tolist(),
                  "ci95_low": np.atleast_1d(low).tolist(), "ci95_high": np.atleast_1d(high).tolist()},
        "at_common_end": _interval(values[:, -1]),
        "best": _interval(np.array([group.curves[s][1].max() for s in group.seeds])),
        "steps_to": {},
    }
    for threshold in thresholds:
        hits = group.steps_to(threshold, horizon)
        steps = np.array([s for s, _ in hits], dtype=np.float64)
        out["steps_to"][str(threshold)] = {**_interval(steps), "censored": [c for _, c in hits],
                                          "n_censored": int(sum(c for _, c in hits))}
    return out


def _k(steps: float) -> str:
    return f"{steps / 1000:.0f}k"


def _ci(entry: dict[str, Any], fmt: Any) -> str:
    """``[low, high]``, or ``[-]`` for one seed (nothing to resample)."""
    return "[-]" if len(entry["per_seed"]) == 1 else f"[{fmt(entry['ci95'][0])}, {fmt(entry['ci95'][1])}]"


def _steps_cell(entry: dict[str, Any]) -> str:
    seeds = ", ".join(_k(s) + ("+" if c else "") for s, c in zip(entry["per_seed"], entry["censored"]))
    prefix = ">= " if entry["n_censored"] else ""
    return f"{prefix}{_k(entry['mean'])} {_ci(entry, _k)} ({seeds})"


def markdown(summaries: Sequence[dict[str, Any]], metric: str, thresholds: Sequence[float]) -> str:
    """One table per (suite, env): a row per method."""
    by_env: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for s in summaries:
        by_env[(s["suite"], s["env"])].append(s)
    lines = []
    for (suite, env), rows in sorted(by_env.items()):
        lines += [f"### {suite} / {env}", "",
                  f"| method | seeds | common end | {metric} there: mean [95% CI] | best: mean [95% CI] | "
                  + " | ".join(f"env steps to {t}: mean [95% CI] (per seed)" for t in thresholds) + " |",
                  "|---|---|---|---|---|" + "---|" * len(thresholds)]
        for s in sorted(rows, key=lambda r: r["method"]):
            at, best = s["at_common_end"], s["best"]
            cells = [s["method"], str(len(s["seeds"])), _k(s["common_end"]),
                     f"{at['mean']:.3f} {_ci(at, '{:.3f}'.format)}", f"{best['mean']:.3f} {_ci(best, '{:.3f}'.format)}"]
            cells += [_steps_cell(s["steps_to"][str(t)]) for t in thresholds]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("Intervals: percentile bootstrap of the mean over seeds (10,000 resamples); one seed gives no "
                 "interval (`[-]`). `+`: the seed never reached the threshold (censored at its last "
                 "step, so the mean is a lower bound, shown `>=`). Curves are compared at common steps only "
                 "(linear interpolation between evaluations).")
    return "\n".join(lines) + "\n"


def separated(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two aggregates' 95% intervals do not overlap (the README's rule for claiming "A beats B")."""
    return a["ci95"][1] < b["ci95"][0] or b["ci95"][1] < a["ci95"][0]


def sooner(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether ``a`` reaches a threshold sooner than ``b`` by the README's rule: both on at least 3 seeds, every seed
    of ``a`` got there (a censored seed is only a lower bound) and ``a``'s 95% interval of env steps ends below
    ``b``'s (``b``'s censored seeds are lower bounds too, which can only move ``b`` later)."""
    return (min(len(a["per_seed"]), len(b["per_seed"])) >= 3 and a["n_censored"] == 0
            and a["ci95"][1] < b["ci95"][0])


def _at(group: Group, steps: float) -> dict[str, Any]:
    return _interval(group.on_grid(np.array([float(steps)]))[:, 0])


def headline_table(groups: dict[tuple[str, str, str], Group], rows: Sequence[dict[str, Any]],
                   metric: str = "coverage", min_seeds: int = 3) -> str:
    """The README's results table: one row per headline comparison, every method at the same env-step count.

    Each ``rows`` entry: ``title``, ``suite``, ``env`` (as in the CSV names), ``methods`` (the first is the one
    compared with each other), ``threshold``, ``command`` and optionally ``at`` (env steps; default: the last step
    every seed of every method reached) and ``plot`` (a path the title links to: the comparison's curves). A
    method ``"<suite>/<method>"`` is read from another suite of the same
    env (e.g. a ``--tag`` variant, ``"umaze_trpo-predictor/goalgan"``) and shown under that name. A comparison is
    stated only where the 95% intervals separate: of the values at that step, and (:func:`sooner`) of the env steps
    to the threshold.

    Only methods with at least ``min_seeds`` finished seeds enter a row, and only rows whose first method and at
    least one other are such methods (a comparison of the row's own method) enter the table: the README states
    nothing that rests on fewer seeds. What is left out is listed under the table with its seed counts and no
    numbers (those are in ``aggregate.md``).
    """
    lines = [f"| benchmark | seeds | {metric} at the same env steps: mean [95% CI] | env steps to the threshold "
             "within them: mean [95% CI] (per seed; + not reached) | verdict (95% intervals) |",
             "|---|---|---|---|---|"]
    pending: list[str] = []
    for row in rows:
        keys = {m: tuple(m.split("/", 1)) if "/" in m else (row["suite"], m) for m in row["methods"]}
        present = [(m, groups[(suite, row["env"], method)]) for m, (suite, method) in keys.items()
                   if (suite, row["env"], method) in groups]
        found = [(m, g) for m, g in present if len(g.seeds) >= min_seeds]
        if len(found) < 2 or found[0][0] != row["methods"][0]:  # no comparison, or not of the row's own method
            found = []
        shown = {m for m, _ in found}
        short = f"{row['title']}: " + ", ".join(f"{m} {len(g.seeds)}" for m, g in present if m not in shown)
        if len(shown) < len(present) and short not in pending:  # the rows of one table at two steps: once
            pending.append(short)
        if not found:
            continue
        at = row.get("at") or min(g.common_end for _, g in found)
        values = {m: _at(g, at) for m, g in found}
        # Steps to the threshold within the same horizon for every method, so that a method run longer is not
        # penalised: the shortest run among the methods with a seed that never got there within its own run (a
        # method whose every seed got there, e.g. a run stopped once it did, bounds nothing: its steps are known).
        unfinished = [g.common_end for _, g in found if any(c for _, c in g.steps_to(row["threshold"]))]
        horizon = min(unfinished) if unfinished else max(g.common_end for _, g in found)
        horizon = max(horizon, at)
        to = {m: summarize_group(g, max(1, at), [row["threshold"]], horizon=horizon)["steps_to"][
            str(row["threshold"])] for m, g in found}
        seeds = ", ".join(f"{m} {len(g.seeds)}" for m, g in found)
        at_cell = "; ".join(f"{m} {v['mean']:.3f} {_ci(v, '{:.3f}'.format)}" for m, v in values.items())
        to_cell = "; ".join(f"{m} {_steps_cell(t)}" for m, t in to.items())
        head, rest = found[0][0], [m for m, _ in found[1:]]
        verdicts = []
        for other in rest:
            a, b = values[head], values[other]
            if min(len(a["per_seed"]), len(b["per_seed"])) < 3:
                verdicts.append(f"{head} vs {other}: no claim (< 3 seeds)")
                continue
            if separated(a, b):
                verdicts.append(f"{head} {'>' if a['mean'] > b['mean'] else '<'} {other}")
            else:
                verdicts.append(f"{head} vs {other}: not separated")
            # The sample-efficiency claim, stated on its own: two methods can end level and still differ in speed.
            for first, second in ((head, other), (other, head)):
                if sooner(to[first], to[second]):
                    verdicts[-1] += f" (sooner to {row['threshold']}: {first})"
        title = f"[{row['title']}]({row['plot']})" if row.get("plot") else row["title"]  # its curves' PNG
        within = "" if horizon == at else f", steps to {row['threshold']} within {_k(horizon)}"
        lines.append(f"| {title} at {_k(at)}{within} (`{row['command']}`) | {seeds} | {at_cell} | {to_cell} "
                     f"| {'; '.join(verdicts) or '-'} |")
    if len(lines) == 2:
        lines = [f"No comparison rests on {min_seeds} finished seeds yet."]
    if pending:
        lines += ["", f"Not in the table yet (fewer than {min_seeds} finished seeds, or no method to compare with; "
                  "their numbers are in `aggregate.md`, with no claim): " + "; ".join(pending) + "."]
    return "\n".join(lines) + "\n"


def aggregate(folder: str, metric: str, every: int, thresholds: Sequence[float],
              include_running: bool = False) -> list[dict[str, Any]]:
    """Write ``aggregate.md`` and ``aggregate.json`` of every finished job in ``folder`` (``include_running``: also
    of the jobs still running, whose curves stop early); returns the summaries."""
    groups = load_groups(folder, metric, finished_only=not include_running)
    summaries = [summarize_group(g, every, thresholds) for _, g in sorted(groups.items())]
    header = (f"Generated by `python benchmarks/aggregate.py {os.path.relpath(folder)} --metric {metric} "
              f"--every {every} --thresholds {' '.join(map(str, thresholds))}"
              f"{' --include-running' if include_running else ''}` from the per-job CSVs here "
              f"({'all jobs' if include_running else 'finished jobs: those with a summary JSON'}).\n\n")
    atomic_write_text(os.path.join(folder, "aggregate.md"), header + markdown(summaries, metric, thresholds))
    atomic_write_json(os.path.join(folder, "aggregate.json"), summaries, indent=1)
    return summaries


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder")
    parser.add_argument("--metric", default="coverage")
    parser.add_argument("--every", type=int, default=50_000, help="grid of the mean curves (env steps)")
    parser.add_argument("--thresholds", type=float, nargs="+", default=[0.9, 0.95])
    parser.add_argument("--include-running", action="store_true", help="also jobs without a summary JSON yet")
    args = parser.parse_args()
    summaries = aggregate(args.folder, args.metric, args.every, args.thresholds, args.include_running)
    print(f"wrote {args.folder}/aggregate.md and aggregate.json ({len(summaries)} groups)")


if __name__ == "__main__":
    main()
