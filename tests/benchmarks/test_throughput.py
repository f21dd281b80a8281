"""benchmarks/throughput.py through the runner: an interleaved comparison of real runs, each in its own process."""

from __future__ import annotations

import json

from sb3_goalgan.common.io import read_json
from sb3_goalgan.common.results import read_rows

#: Small networks and buffer, one repeat: seconds per run, and every run still trains in its timed steps.
TINY = {"learner": {"buffer_size": 2000, "learning_starts": 50, "policy_kwargs": "dict(net_arch=[32], n_critics=2)"},
        "options": {"warmup": 100, "repeats": 1}}


def test_tqc_comparison_runs_sb3_contrib_tqc_against_goalgail_on_it(bench, tmp_path):
    job = bench.Job("throughput_tqc", "FetchPickAndPlace-v4", "goalgail_tqc_vs_tqc", 0, steps=100,
                    overrides=json.dumps(TINY))
    results = str(tmp_path)
    assert bench.run_one(job, results, verbose=0) == 0
    paths = job.paths(results)
    summary = read_json(paths["json"])
    runs = {name: rs[0] for name, rs in summary["runs"].items()}
    # The reference is sb3-contrib's own TQC + HerReplayBuffer, not a goalGAIL class in her mode.
    assert {n: r["learner"] for n, r in runs.items()} == {"sb3": "TQC", "sb3_352": "TQC", "goalgail": "GoalGAILTQC"}
    assert {n: r["rows_per_gradient_step"] for n, r in runs.items()} == {"sb3": 256, "sb3_352": 352, "goalgail": 352}
    assert all(r["gradient_steps"] == 40 and r["env_steps_per_second"] > 0 for r in runs.values())
    assert summary["ratios"]["goalgail/sb3_352"]["same_rows"] and not summary["ratios"]["goalgail/sb3"]["same_rows"]
    assert summary["sb3_learner"] == "sb3_contrib.TQC" and summary["conf"] == "goalgail_tqc.yml"
    rows = read_rows(paths["csv"])
    assert [r["method"] for r in rows] == ["sb3", "sb3_352", "goalgail"] and all(r["env_steps"] == 100 for r in rows)
    assert "--algo goalgail_tqc" in summary["zoo_command"]
