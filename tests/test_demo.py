"""``make demo`` end to end, as a user runs it (``python -m sb3_goalgan.demo``), on a small budget: both methods
train on the point mass, the comparison is printed with its intervals, the pictures and the summary are written."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from sb3_goalgan import demo

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(args: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "sb3_goalgan.demo", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_demo_cli_compares_goalgan_with_uniform_and_draws_the_goal_space(tmp_path):
    done = _run(["--steps", "25000", "--eval-every", "25000", "--seeds", "0", "--out", str(tmp_path)])
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout
    assert "TRPO on sb3_goalgan/PointMass3D-v0" in out
    assert "GOID share of the labelled goals per outer iteration: 0." in out  # at least one outer iteration
    assert "mean [95% interval] over 1 seed(s)" in out
    assert "Goal GAN ahead of uniform by" in out or "Goal GAN behind uniform by" in out
    for method in demo.METHODS:
        for seed in (0,):
            rows = (tmp_path / f"coverage_{method}_s{seed}.csv").read_text().splitlines()
            assert rows[0] == "method,env,seed,env_steps,coverage" and len(rows) >= 2
    # Pictures of the first seed's curriculum after every evaluation past the first outer iteration.
    goalgan_rows = (tmp_path / "coverage_goalgan_s0.csv").read_text().splitlines()[1:]
    steps = [int(row.split(",")[3]) for row in goalgan_rows]
    assert sorted(p.name for p in tmp_path.glob("goal_space_*.png")) == [f"goal_space_{s:07d}.png" for s in steps[1:]]
    assert (tmp_path / "coverage_curve.png").stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["settings"]["algo"] == "trpo" and summary["settings"]["seeds"] == [0]
    assert set(summary["final_coverage"]) == set(demo.METHODS)
    assert all(0.0 <= c <= 1.0 for cs in summary["final_coverage"].values() for c in cs)


def test_demo_cli_refuses_a_bad_budget(tmp_path):
    done = _run(["--steps", "1000", "--eval-every", "5000", "--out", str(tmp_path)])
    assert done.returncode == 2 and "--eval-every" in done.stderr


def test_budget_reading_compares_at_the_budget():
    rows = [{"env_steps": 0, "coverage": 0.0}, {"env_steps": 149_000, "coverage": 0.6},
            {"env_steps": 213_000, "coverage": 0.9}]
    assert demo._at_budget(rows, 150_000) == 0.6
    assert demo._at_budget(rows[:1], 150_000) == 0.0
