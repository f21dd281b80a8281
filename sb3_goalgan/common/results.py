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

from sb3_goalgan.common.io import DamagedFileError, atomic_write_json, atomic_write_text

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


class DamagedResultsError(DamagedFileError):
    """A results CSV with a damaged row (cut short, a field that is not a number): the message names the file and
    the line."""


def read_rows(paths: PathLike | Sequence[PathLike]) -> list[dict[str, Any]]:
    """Rows of one or more results CSVs as dicts (``method``, ``env``, ``seed`` strings, ``env_steps`` int, the
    metric and any other number float).

    Every row is checked: all columns present, ``env_steps`` an integer, the other numbers numbers, and the file's
    last line complete (the writer ends every line with a line break; a last line without one was cut, e.g. a
    coverage ``0.`` left of ``0.95``).

    :raises DamagedResultsError: naming the file and the line of the first damaged row
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    rows: list[dict[str, Any]] = []
    for path in paths:
        try:
            with open(path, newline="") as f:
                text = f.read()
        except UnicodeDecodeError as exc:
            raise DamagedResultsError(f"{os.fspath(path)}: not a text file ({exc})") from exc
        rows.extend(parse_rows(text, os.fspath(path)))
    return rows


def parse_rows(text: str, source: str) -> list[dict[str, Any]]:
    """The rows of the CSV ``text`` (read from ``source``, named in errors); see :func:`read_rows`."""
    reader = csv.DictReader(io.StringIO(text, newline=""))
    rows = []
    try:
        for row in reader:
            rows.append(_checked_row(reader, row, source))
    except csv.Error as exc:  # a NUL byte, an unterminated quote
        raise DamagedResultsError(f"{source}, line {reader.line_num}: not CSV ({exc})") from exc
    if text and not text.endswith("\n"):
        raise DamagedResultsError(f"{source}, line {reader.line_num}: the last line has no line break: it was cut "
                                  f"short ({text.splitlines()[-1][-80:]!r})")
    return rows


def _checked_row(reader: csv.DictReader, row: dict[Any, Any], source: str) -> dict[str, Any]:
    """One row, checked (all columns there) and parsed; the header must be the results format's."""
    line = reader.line_num
    if tuple(reader.fieldnames or ())[: len(KEY_COLUMNS)] != KEY_COLUMNS:
        raise DamagedResultsError(f"{source}, line 1: header {reader.fieldnames}, expected "
                                  f"{','.join(KEY_COLUMNS)},<metric>")
    if None in row or any(value is None for value in row.values()):
        n_given = sum(value is not None for key, value in row.items() if key is not None)
        raise DamagedResultsError(f"{source}, line {line}: {n_given} values for {len(reader.fieldnames or ())} "
                                  f"columns ({_line_text(row)}): a row cut short or garbled")
    return _parse_row(row, source, line)


def _line_text(row: Mapping[Any, Any]) -> str:
    return ",".join(str(v) for k, v in row.items() if k is not None and v is not None)[:80]


def _parse_row(row: Mapping[str, str], source: str = "", line: int = 0) -> dict[str, Any]:
    parsed: dict[str, Any] = {}
    for key, value in row.items():
        if key in ("method", "env", "seed"):
            parsed[key] = value
            continue
        try:
            number = float(value)
            parsed[key] = int(number) if key == "env_steps" else number
        except (TypeError, ValueError, OverflowError):
            if key in KEY_COLUMNS or key in METRICS:
                raise DamagedResultsError(f"{source}, line {line}: {key} is {value!r}, not a number") from None
            parsed[key] = value
    return parsed


def write_summary(path: PathLike, summary: Mapping[str, Any]) -> None:
    """The job's JSON summary (its settings, cost and the command that made it), atomically. Its existence marks
    the job finished: readers take a CSV without its JSON for a job still running or interrupted."""
    atomic_write_json(os.fspath(path), dict(summary), indent=2)


__all__ = ["KEY_COLUMNS", "METRICS", "DamagedResultsError", "columns", "rows_text", "write_rows", "append_row",
           "read_rows", "parse_rows", "write_summary"]
