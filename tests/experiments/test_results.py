"""The one results format: ``method,env,seed,env_steps,<metric>`` rows, rewritten whole and atomically."""

from __future__ import annotations

import pytest

from sb3_goalgan.common.results import append_row, columns, read_rows, rows_text, write_rows


def _row(steps: int, value: float, seed: int | None = 0) -> dict:
    return {"method": "goalgan", "env": "sb3_goalgan/PointMass2D-v0", "seed": seed, "env_steps": steps,
            "coverage": value, "extra": "ignored"}


def test_write_append_read_round_trip(tmp_path):
    path = tmp_path / "sub" / "job.csv"
    write_rows(path, [_row(0, 0.25), _row(1000, 0.5)], "coverage")
    append_row(path, _row(2000, 1.0), "coverage")
    text = path.read_text()
    assert text.splitlines()[0] == ",".join(columns("coverage")) and text.count("method") == 1
    rows = read_rows(path)
    assert [(r["env_steps"], r["coverage"]) for r in rows] == [(0, 0.25), (1000, 0.5), (2000, 1.0)]
    assert rows[0]["seed"] == "0" and "extra" not in rows[0]
    other = tmp_path / "other.csv"
    append_row(other, _row(5, 0.1, seed=None), "coverage")  # a new file gets its header; no seed: empty cell
    assert read_rows(other)[0]["seed"] == ""
    assert len(read_rows([path, other])) == 4


def test_bad_rows_and_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown metric"):
        columns("accuracy")
    with pytest.raises(ValueError, match="lacks the column"):
        rows_text([{"method": "m", "env": "e", "seed": 0, "env_steps": 1}], "coverage")
    path = tmp_path / "success.csv"
    write_rows(path, [{"method": "her", "env": "E", "seed": 0, "env_steps": 0, "success_rate": 0.0}], "success_rate")
    with pytest.raises(ValueError, match="another results file"):
        append_row(path, _row(1, 0.5), "coverage")
    assert len(read_rows(path)) == 1  # unchanged


def test_a_failed_write_leaves_the_previous_file(tmp_path, monkeypatch):
    import sb3_goalgan.common.io as io_module

    path = tmp_path / "job.csv"
    write_rows(path, [_row(0, 0.25)], "coverage")
    before = path.read_text()

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(io_module.os, "replace", failing_replace)
    with pytest.raises(OSError):
        write_rows(path, [_row(0, 0.25), _row(1, 0.5)], "coverage")
    assert path.read_text() == before
