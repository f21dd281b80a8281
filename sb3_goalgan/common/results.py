"""The one results format of the project: ``method,env,seed,env_steps,<metric>`` CSV rows plus a JSON per job.

``<metric>`` is ``coverage`` (curricula: mean success over the feasible goal grid) or ``success_rate`` (goal
reaching: the deterministic policy's success over evaluation episodes); one row per evaluation. Every writer in
the project (the benchmark runner, the zoo's ``coverage.csv``, the demo) goes through here, and so does every
reader (aggregation, plots).

Files are always rewritten whole and atomically (:func:`~sb3_goalgan.common.io.atomic_write_text`), never appended
to: a kill in the middle of a write leaves the previous rows, never a torn last line, and a resumed job that
rewrites its rows from its checkpoint never repeats a row measured after that checkpoint.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from sb3_goalgan.common.io import atomic_write_json, atomic_write_text

#: The key columns, before the metric column.
KEY_COLUMNS = ("method", "env", "seed", "env_steps")
METRICS = ("coverage", "success_rate", "steps_per_second")

PathLike = str | os.PathLike[str]


def columns(metric: str) -> tuple[str, ...]:
    """``method,env,seed,env_steps,<metric>``."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; choose one of {METRICS}")
    return (*KEY_COLUMNS, metric)


def rows_text(rows: Iterable[Mapping[str, Any]], metric: str) -> str:
    """The CSV text (header included) of ``rows``; extra keys are ignored, a missing column is an error."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns(metric), extrasaction="ignore", lineterminator="\r\n")
    writer.writeheader()
    for row in rows:
        missing = [c for c in columns(metric) if c not in row]
        if missing:
            raise ValueError(f"results row {dict(row)} lacks the column(s) {missing}")
        writer.writerow({**row, "seed": "" if row["seed"] is None else row["seed"],
                         "env_steps": int(row["env_steps"])})
    return text.getvalue()


def write_rows(path: PathLike, rows: Iterable[Mapping[str, Any]], metric: str) -> None:
    """(Re)write the whole CSV ``path`` with ``rows``, atomically."""
    atomic_write_text(os.fspath(path), rows_text(rows, metric))


def append_row(path: PathLike, row: Mapping[str, Any], metric: str) -> None:
    """Add one row to ``path`` (created with its header if new or empty), by an atomic rewrite of the file.

    :raises ValueError: the existing file has other columns (another metric: a different results file)
    """
    path = os.fspath(path)
    old = read_rows(path) if os.path.exists(path) and os.path.getsize(path) else []
    if old and tuple(old[0]) != columns(metric):
        raise ValueError(f"{path}: columns {tuple(old[0])}, not {columns(metric)}; is it another results file?")
    write_rows(path, [*old, row], metric)


def read_rows(paths: PathLike | Sequence[PathLike]) -> list[dict[str, Any]]:
    """Rows of one or more results CSVs as dicts (``method``, ``env``, ``seed`` strings, ``env_steps`` int, the
    metric and any other number float)."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    rows: list[dict[str, Any]] = []
    for path in paths:
        with open(path, newline="") as f:
            rows.extend(_parse_row(row) for row in csv.DictReader(f))
    return rows


def _parse_row(row: Mapping[str, str]) -> dict[str, Any]:
    parsed: dict[str, Any] = {}
    for key, value in row.items():
        if key in ("method", "env", "seed"):
            parsed[key] = value
        elif key == "env_steps":
            parsed[key] = int(float(value))
        else:
            try:
                parsed[key] = float(value)
            except (TypeError, ValueError):
                parsed[key] = value
    return parsed


def write_summary(path: PathLike, summary: Mapping[str, Any]) -> None:
    """The job's JSON summary (its settings, cost and the command that made it), atomically. Its existence marks
    the job finished: readers take a CSV without its JSON for a job still running or interrupted."""
    atomic_write_json(os.fspath(path), dict(summary), indent=2)


__all__ = ["KEY_COLUMNS", "METRICS", "columns", "rows_text", "write_rows", "append_row", "read_rows", "write_summary"]
