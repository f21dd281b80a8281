"""``make demo`` end to end on a tiny budget: both agents train, the pictures and the comparison are written."""

from __future__ import annotations

import json

from sb3_goalgan import demo


def test_demo_writes_pictures_and_the_comparison(tmp_path, capsys):
    demo.main(["--steps", "1500", "--eval-every", "750", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "goalgan" in out and "uniform" in out and "GOID share" in out
    pictures = sorted(p.name for p in tmp_path.glob("goal_space_*.png"))
    goalgan_rows = (tmp_path / "coverage_goalgan.csv").read_text().splitlines()[1:]
    steps = [int(row.split(",")[3]) for row in goalgan_rows]
    assert pictures == [f"goal_space_{s:07d}.png" for s in steps[1:]]  # one per evaluation after training
    assert (tmp_path / "coverage_curve.png").stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == {"goalgan", "uniform", "settings"}
    assert summary["settings"]["curriculum"]["label_source"] == "predictor"
    for method in ("goalgan", "uniform"):
        assert summary[method]["env_steps"] >= 1500
        rows = (tmp_path / f"coverage_{method}.csv").read_text().splitlines()
        assert rows[0] == "method,env,seed,env_steps,coverage" and len(rows) >= 3  # header, 0, >= 1 after training
