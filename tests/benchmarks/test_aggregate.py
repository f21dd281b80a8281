"""benchmarks/aggregate.py on hand-made CSVs: common-step interpolation, bootstrap intervals, censored seeds."""

from __future__ import annotations

import importlib.util
import json
import os
import sys

import numpy as np
import pytest

from sb3_goalgan.common.stats import bootstrap_ci

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def agg():
    spec = importlib.util.spec_from_file_location("aggregate", os.path.join(ROOT, "benchmarks", "aggregate.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules["aggregate"] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("aggregate", None)


def _write(folder, suite, method, seed, rows):
    path = folder / f"{suite}__PointMaze_UMaze-v3__{method}__s{seed}.csv"
    path.write_text("method,env,seed,env_steps,coverage\n"
                    + "".join(f"{method},PointMaze_UMaze-v3,{seed},{s},{c}\n" for s, c in rows))


def test_aggregate_interpolates_censors_and_writes_tables(agg, tmp_path):
    # Seeds evaluated at different steps (a curriculum's labelling rollouts shift them); seed 2 stops earlier.
    _write(tmp_path, "umaze_sac_neg", "goalgan", 0, [(0, 0.2), (1000, 0.6), (2100, 0.96), (3000, 0.97)])
    _write(tmp_path, "umaze_sac_neg", "goalgan", 1, [(0, 0.2), (900, 0.5), (2000, 0.8), (3000, 0.85)])
    _write(tmp_path, "umaze_sac_neg", "goalgan", 2, [(0, 0.3), (1000, 0.9), (2500, 1.0)])
    _write(tmp_path, "umaze_sac_neg", "uniform", 0, [(0, 0.2), (1000, 0.9), (2000, 1.0)])
    (tmp_path / "umaze_sac_neg__PointMaze_UMaze-v3.png").write_text("not a job")  # ignored
    summaries = agg.aggregate(str(tmp_path), "coverage", every=1000, thresholds=[0.9, 0.95], include_running=True)
    goalgan, uniform = summaries
    assert (goalgan["method"], goalgan["seeds"], goalgan["common_end"]) == ("goalgan", [0, 1, 2], 2500)
    curve = goalgan["curve"]
    assert curve["env_steps"] == [0, 1000, 2000, 2500]
    # At 2000: seed 0 interpolated between 1000 (0.6) and 2100 (0.96), seed 1 exact, seed 2 between 1000 and 2500.
    at_2000 = [0.6 + (0.96 - 0.6) * 1000 / 1100, 0.8, 0.9 + 0.1 * 1000 / 1500]
    assert curve["mean"][2] == pytest.approx(np.mean(at_2000))
    lo, hi = bootstrap_ci(at_2000)
    assert (curve["ci95_low"][2], curve["ci95_high"][2]) == pytest.approx((lo, hi))
    to_95 = goalgan["steps_to"]["0.95"]
    # Seed 1 never reaches 0.95: censored at its last step, kept in the mean as a lower bound.
    assert to_95["per_seed"] == [2100, 3000, 2500] and to_95["censored"] == [False, True, False]
    assert to_95["n_censored"] == 1 and to_95["mean"] == pytest.approx(2533.333, abs=1e-2)
    assert goalgan["steps_to"]["0.9"]["per_seed"] == [2100, 3000, 1000]
    assert uniform["seeds"] == [0] and uniform["at_common_end"]["ci95"] == [1.0, 1.0]

    table = (tmp_path / "aggregate.md").read_text()
    assert "### umaze_sac_neg / PointMaze_UMaze-v3" in table
    assert "| goalgan | 3 | 2k |" in table and ">= 3k" in table and "3k+" in table
    assert "| uniform | 1 | 2k | 1.000 [-] |" in table
    assert json.loads((tmp_path / "aggregate.json").read_text())[0]["steps_to"]["0.95"]["n_censored"] == 1

    assert agg.separated({"ci95": [0.1, 0.2]}, {"ci95": [0.3, 0.4]})
    assert not agg.separated({"ci95": [0.1, 0.35]}, {"ci95": [0.3, 0.4]})


def test_bootstrap_ci_per_column_and_errors():
    values = np.array([[0.0, 1.0], [1.0, 1.0], [0.5, 1.0]])
    low, high = bootstrap_ci(values)
    assert low.shape == high.shape == (2,) and low[0] < 0.5 < high[0] and low[1] == high[1] == 1.0
    assert bootstrap_ci([0.7]) == (0.7, 0.7)
    with pytest.raises(ValueError, match="shape"):
        bootstrap_ci(np.zeros((2, 2, 2)))


def test_headline_table_claims_only_separated_intervals(agg, tmp_path):
    for seed, (a, b) in enumerate([(0.9, 0.3), (0.95, 0.35), (1.0, 0.25)]):
        _write(tmp_path, "s", "goalgan", seed, [(0, 0.1), (1000, a)])
        _write(tmp_path, "s", "uniform", seed, [(0, 0.1), (1000, b)])
        _write(tmp_path, "s", "fit_all", seed, [(0, 0.1), (1000, a - 0.3 * (seed == 0))])
        (tmp_path / f"s__PointMaze_UMaze-v3__goalgan__s{seed}.json").write_text("{}")
        (tmp_path / f"s__PointMaze_UMaze-v3__uniform__s{seed}.json").write_text("{}")
        (tmp_path / f"s__PointMaze_UMaze-v3__fit_all__s{seed}.json").write_text("{}")
    _write(tmp_path, "s", "oracle", 0, [(0, 0.1), (500, 0.2)])  # running (no JSON): left out
    for seed in range(2):  # finished, but on 2 seeds only: named under the table, no numbers, no claim
        _write(tmp_path, "s", "mega", seed, [(0, 0.1), (1000, 1.0)])
        (tmp_path / f"s__PointMaze_UMaze-v3__mega__s{seed}.json").write_text("{}")
    groups = agg.load_groups(str(tmp_path), "coverage", finished_only=True)
    assert ("s", "PointMaze_UMaze-v3", "oracle") not in groups
    table = agg.headline_table(groups, [dict(title="T", suite="s", env="PointMaze_UMaze-v3", threshold=0.9,
                                             methods=["goalgan", "uniform", "fit_all", "oracle", "mega"],
                                             command="cmd"),
                                        # one method on 3 seeds and nothing to compare it with: no row
                                        dict(title="Alone", suite="s", env="PointMaze_UMaze-v3", threshold=0.9,
                                             methods=["goalgan", "mega"], command="c2"),
                                        # the row's own method on 2 seeds: no row headed by the next one instead
                                        dict(title="Headless", suite="s", env="PointMaze_UMaze-v3", threshold=0.9,
                                             methods=["mega", "goalgan", "uniform"], command="c3")])
    lines = table.splitlines()
    row = lines[2]
    assert row.startswith("| T at 1k (`cmd`) | goalgan 3, uniform 3, fit_all 3 |") and "mega" not in row
    assert len(lines) == 5 and "Alone" not in "".join(lines[:3]) and "Headless" not in "".join(lines[:3])
    assert lines[4].startswith("Not in the table yet (fewer than 3 finished seeds")
    assert lines[4].endswith("): T: mega 2; Alone: goalgan 3, mega 2; Headless: mega 2, goalgan 3, uniform 3.")
    assert "1.000" not in lines[4]
    assert "goalgan > uniform" in row and "goalgan vs fit_all: not separated" in row
    assert "sooner" not in row  # nobody reaches 0.9 before the only evaluation after 0
    assert "goalgan 0.950 [" in row and "uniform 0.300 [" in row
    # ``at``: every method read at that step (interpolated), as the ablation rows at 100k and at 200k.
    row = agg.headline_table(groups, [dict(title="T", suite="s", env="PointMaze_UMaze-v3", threshold=0.9, at=500,
                                           methods=["goalgan", "uniform"], command="cmd")]).splitlines()[2]
    assert "goalgan 0.525 [" in row and "uniform 0.200 [" in row
    # A method of another suite (a --tag variant) under its suite/method name, compared the same way.
    for seed in range(3):
        _write(tmp_path, "s-v", "goalgan", seed, [(0, 0.1), (1000, 0.2)])
        (tmp_path / f"s-v__PointMaze_UMaze-v3__goalgan__s{seed}.json").write_text("{}")
    groups = agg.load_groups(str(tmp_path), "coverage", finished_only=True)
    row = agg.headline_table(groups, [dict(title="T", suite="s", env="PointMaze_UMaze-v3", threshold=0.9,
                                           methods=["s-v/goalgan", "goalgan"], command="c")]).splitlines()[2]
    assert "| s-v/goalgan 3, goalgan 3 |" in row and "s-v/goalgan 0.200 [" in row
    assert "s-v/goalgan < goalgan" in row


def test_steps_to_a_threshold_within_a_horizon(agg, tmp_path):
    _write(tmp_path, "h", "goalgan", 0, [(0, 0.1), (500, 0.5), (800, 0.96)])  # run longer, gets there at 800
    _write(tmp_path, "h", "uniform", 0, [(0, 0.1), (600, 0.7)])  # stops at 600 without getting there
    groups = agg.load_groups(str(tmp_path), "coverage")
    long_run = groups[("h", "PointMaze_UMaze-v3", "goalgan")]
    assert long_run.steps_to(0.95) == [(800, False)]
    assert long_run.steps_to(0.95, horizon=600) == [(600, True)]  # censored at the common horizon, not a "hit"
    row = agg.headline_table(groups, [dict(title="T", suite="h", env="PointMaze_UMaze-v3", threshold=0.95,
                                           methods=["goalgan", "uniform"], command="c")],
                             min_seeds=1).splitlines()[2]
    assert "goalgan >= 1k [-] (1k+); uniform >= 1k [-] (1k+)" in row  # both censored at 600 (shown as 1k)


def test_a_run_stopped_once_it_got_there_does_not_shorten_the_others_horizon(agg, tmp_path):
    _write(tmp_path, "e", "goalgan", 0, [(0, 0.1), (30_000, 0.96)])  # stopped at its first evaluation >= 0.95
    _write(tmp_path, "e", "uniform", 0, [(0, 0.1), (50_000, 0.5), (80_000, 0.97), (100_000, 0.97)])  # at 80k
    _write(tmp_path, "e", "mega", 0, [(0, 0.1), (90_000, 0.5)])  # never gets there: the horizon is its 90k
    groups = agg.load_groups(str(tmp_path), "coverage")
    row = agg.headline_table(groups, [dict(title="T", suite="e", env="PointMaze_UMaze-v3", threshold=0.95,
                                           methods=["goalgan", "uniform", "mega"], command="c")],
                             min_seeds=1).splitlines()[2]
    assert row.startswith("| T at 30k, steps to 0.95 within 90k (`c`)"), row
    assert "goalgan 30k [-] (30k); uniform 80k [-] (80k); mega >= 90k [-] (90k+)" in row, row


def test_headline_table_states_who_reaches_the_threshold_sooner(agg, tmp_path):
    # Both end at 1.0; "fast" reaches 0.9 at 1000-1200, "slow" at 2900-3100; "late" never on one seed (censored).
    for seed in range(3):
        for method, rows in [("fast", [(0, 0.1), (1000 + 100 * seed, 0.9), (4000, 1.0)]),
                             ("slow", [(0, 0.1), (2900 + 100 * seed, 0.9), (4000, 1.0)]),
                             ("late", [(0, 0.1), (500, 0.95 if seed else 0.5), (4000, 0.95 if seed else 0.5)])]:
            _write(tmp_path, "q", method, seed, rows)
            (tmp_path / f"q__PointMaze_UMaze-v3__{method}__s{seed}.json").write_text("{}")
    groups = agg.load_groups(str(tmp_path), "coverage", finished_only=True)
    row = agg.headline_table(groups, [dict(title="T", suite="q", env="PointMaze_UMaze-v3", threshold=0.9,
                                           methods=["slow", "fast", "late"], command="c")]).splitlines()[2]
    assert "slow vs fast: not separated (sooner to 0.9: fast)" in row
    # "late" is faster on two seeds, but its third never got there: no "sooner" either way.
    assert row.endswith("slow > late |") and "late)" not in row


def test_headline_title_links_to_its_curves(agg, tmp_path):
    for seed in range(3):
        for method, value in (("goalgan", 0.9 + 0.01 * seed), ("uniform", 0.2 + 0.01 * seed)):
            _write(tmp_path, "p", method, seed, [(0, 0.1), (1000, value)])
            (tmp_path / f"p__PointMaze_UMaze-v3__{method}__s{seed}.json").write_text("{}")
    groups = agg.load_groups(str(tmp_path), "coverage", finished_only=True)
    row = dict(title="T", suite="p", env="PointMaze_UMaze-v3", threshold=0.9, methods=["goalgan", "uniform"],
               command="c")
    assert agg.headline_table(groups, [row]).splitlines()[2].startswith("| T at 1k (`c`)")
    linked = agg.headline_table(groups, [dict(row, plot="benchmarks/results/goalgan/p.png")]).splitlines()[2]
    assert linked.startswith("| [T](benchmarks/results/goalgan/p.png) at 1k (`c`)")
