"""The target checks (``benchmarks/targets.py``) on hand-made results folders."""

from __future__ import annotations

import json
import os

import pytest

from sb3_goalgan.common.results import write_rows

PREDICTOR_KWARGS = dict(label_source="predictor", n_rollouts=0, stall_patience=2, stall_threshold=0.1,
                        replay_old_fraction=0.2)


@pytest.fixture
def targets(bench):  # ``bench`` puts benchmarks/ on sys.path
    import targets

    return targets


def _job(folder, suite, env, method, seed, rows, metric="coverage", finished=True, **summary):
    os.makedirs(folder, exist_ok=True)
    base = os.path.join(folder, f"{suite}__{env.replace('/', '_')}__{method}__s{seed}")
    write_rows(base + ".csv", [dict(method=method, env=env, seed=seed, env_steps=s, **{metric: v}) for s, v in rows],
               metric)
    if finished:
        with open(base + ".json", "w") as f:
            json.dump(dict(env=env, method=method, seed=seed, env_steps=rows[-1][0], **summary), f)


def _curve(reach_at, end=300_000, every=20_000, top=0.95):
    """A coverage curve that first reaches 0.9 at ``reach_at`` (never, if None) and ends at ``end``."""
    steps = range(0, end + 1, every)
    return [(s, top if reach_at is not None and s >= reach_at else 0.5) for s in steps]


def _ratio(targets, folder, goalgan, uniform):
    for seed, (a, b) in enumerate(zip(goalgan, uniform)):
        _job(folder, "medium_sac", "PointMaze_Medium-v3", "goalgan", seed, _curve(a))
        _job(folder, "medium_sac", "PointMaze_Medium-v3", "uniform", seed, _curve(b))
    groups = targets.load_groups(folder, "coverage", finished_only=True)
    return targets.steps_ratio(groups, "medium_sac", "PointMaze_Medium-v3", "goalgan", "uniform", 0.9, 0.5)


@pytest.mark.parametrize("goalgan, uniform, status", [
    ((40_000, 60_000, 80_000), (160_000, 160_000, 180_000), "met"),  # 60k vs 167k: 0.36x
    ((100_000, 100_000, 120_000), (160_000, 160_000, 180_000), "not met"),  # 0.64x
    # uniform censored at 300k (a lower bound): 0.36x of a lower bound is still <= 0.5x
    ((100_000, 100_000, 120_000), (None, None, None), "met"),
    # ... but 0.8x of a lower bound decides nothing
    ((240_000, 240_000, 240_000), (None, None, None), "not shown"),
    # goalgan censored: its true mean is larger, so 0.6x of it already misses ...
    ((None, 100_000, 100_000), (300_000, 300_000, 300_000), "not met"),
    # ... while 0.4x of a lower bound could still go either way
    ((None, 20_000, 20_000), (300_000, 300_000, 300_000), "not shown"),
])
def test_steps_ratio_decides_censored_means_in_one_direction_only(targets, tmp_path, goalgan, uniform, status):
    verdict = _ratio(targets, str(tmp_path), goalgan, uniform)
    assert verdict.status == status, verdict.figure


def test_a_mean_waits_for_every_seed_of_the_suite(targets, tmp_path):
    folder = str(tmp_path)
    _ratio(targets, folder, (40_000, 60_000, 80_000), (160_000, 160_000, 180_000))
    os.remove(os.path.join(folder, "medium_sac__PointMaze_Medium-v3__uniform__s2.json"))  # seed 2 still running
    groups = targets.load_groups(folder, "coverage", finished_only=True)
    verdict = targets.steps_ratio(groups, "medium_sac", "PointMaze_Medium-v3", "goalgan", "uniform", 0.9, 0.5)
    assert verdict.status == "not measured" and "uniform: seeds [0, 1] of [0, 1, 2]" in verdict.figure


def test_levels_and_ratios_at_a_step(targets, tmp_path):
    folder, env = str(tmp_path), "FetchPush-v4"
    for seed, final in enumerate((0.86, 0.96)):
        _job(folder, "expert", env, "goalgail", seed, [(0, 0.0), (100_000, 0.5), (200_000, final)], "success_rate")
        _job(folder, "expert", env, "her", seed, [(0, 0.0), (200_000, 0.25)], "success_rate")
    groups = targets.load_groups(folder, "success_rate", finished_only=True)
    mean = targets.level_at(groups, "expert", env, "goalgail", 200_000, 0.9, seeds=(0, 1))
    each = targets.level_at(groups, "expert", env, "goalgail", 200_000, 0.9, every_seed=True, seeds=(0, 1))
    assert (mean.status, each.status) == ("met", "not met")  # mean 0.91, seed 0 at 0.86
    assert targets.level_at(groups, "expert", env, "goalgail", 150_000, 0.7, seeds=(0, 1)).status == "met"  # 0.7
    assert targets.level_at(groups, "expert", env, "goalgail", 250_000, 0.7, seeds=(0, 1)).status == "not measured"
    assert targets.level_at(groups, "expert", env, "goalgail", 200_000, 0.8).status == "not measured"  # seed 2
    ratio = targets.value_ratio_at(groups, "expert", env, "goalgail", "her", 200_000, 3.0, seeds=(0, 1))
    assert ratio.status == "met" and ratio.figure.endswith("3.6x")  # 0.91 vs 0.25
    compared = targets.compared_at(groups, "expert", env, "goalgail", "her", 200_000, seeds=(0, 1))
    assert compared.status == "met" and "goalgail ahead (intervals separate)" in compared.figure
    assert targets.value_ratio_at(groups, "expert", env, "goalgail", "her", 200_000, 5.0, seeds=(0, 1)).status \
        == "not met"


def test_per_job_targets_split_the_issue_options_from_earlier_settings(targets, tmp_path):
    folder, env = str(tmp_path), "PointMaze_UMaze-v3"
    history = [dict(env_steps=s, goid=0.0 if 30_000 <= s <= 60_000 else 0.5) for s in range(10_000, 100_000, 10_000)]
    rows = [(s, 0.5 + s / 250_000) for s in range(0, 100_001, 10_000)]  # rising: stable, below 0.95 throughout
    # With the issue's options (success-model labels etc.): 4 GOID-0 iterations in a row, a stall.
    _job(folder, "umaze_sac_neg-predictor", env, "goalgan", 0, rows, callback_kwargs=PREDICTOR_KWARGS,
         label_history=history, labelling_share_of_env_steps=0.0, curriculum_share_of_train_time=0.01)
    # Earlier settings: labelling rollouts cost 30% of the env steps, and the curve falls from its best.
    _job(folder, "umaze_sac_neg", env, "goalgan", 0, [*rows[:-3], (80_000, 0.6), (90_000, 0.6), (100_000, 0.6)],
         callback_kwargs=dict(label_source="both", n_rollouts=1), label_history=history[:2],
         labelling_share_of_env_steps=0.3, curriculum_share_of_train_time=0.01)
    # A one-off --tag experiment counts for neither.
    _job(folder, "umaze_sac_neg-other", env, "goalgan", 0, rows, callback_kwargs=PREDICTOR_KWARGS,
         label_history=history, labelling_share_of_env_steps=0.9)
    verdicts = {v.target: v for v in targets.goalgan_targets(folder)}

    def verdict(start, which):
        return next(v for t, v in verdicts.items() if t.startswith(start) and t.endswith(which))

    new, old = "the issue's curriculum options", "earlier settings"
    assert verdict("no stall", new).status == "not met" and "4 GOID-0 iterations" in verdict("no stall", new).figure
    assert verdict("no stall", old).status == "met"
    assert verdict("stability", new).status == "met" and verdict("stability", old).status == "not met"
    assert verdict("curriculum cost", new).status == "met"
    assert verdict("curriculum cost", old).status == "not met" and "30% of env steps" in verdict(
        "curriculum cost", old).figure
    assert all("other" not in v.figure for v in verdicts.values())
    # Nothing of the multi-path maze has run: its ratios are not measured.
    assert verdicts["medium_sac: env steps to 0.9, goalgan <= 0.5x uniform"].status == "not measured"


def test_the_presets_targets_read_the_suites_own_goalgan_and_the_rerun(targets, tmp_path):
    """The presets' targets are on each suite's own Goal GAN (a ``--tag`` variant does not count for them), and a
    rerun is kept when its mean is not below the earlier rows' interval."""
    folder, maze = str(tmp_path), "PointMaze_Medium-v3"
    for seed, reach in enumerate((100_000, 120_000, 140_000)):
        _job(folder, "medium_sac", maze, "goalgan", seed, _curve(reach))
        _job(folder, "medium_sac-ngoals200-frontier", maze, "goalgan", seed, _curve(20_000))
        _job(folder, "umaze_sac_neg", "PointMaze_UMaze-v3", "goalgan", seed, _curve(40_000 if seed else 200_000))
    env = "sb3_goalgan/PointMass3D-v0"
    for seed, (before, now) in enumerate(((0.97, 0.98), (0.99, 0.90), (0.98, 0.96))):
        _job(folder, "pointmass", env, "goalgan", seed, [(0, 0.1), (500_000, before)])
        _job(folder, "pointmass-rerun", env, "goalgan", seed, [(0, 0.1), (500_000, now)])
    verdicts = {v.target: v for v in targets.preset_targets(folder)}
    medium = verdicts["medium_sac: env steps to 0.9, goalgan mean <= 130k"]
    assert medium.status == "met" and medium.figure.startswith("120k (100k, 120k, 140k)"), medium.figure
    umaze = verdicts["umaze_sac_neg: env steps to 0.9, goalgan mean <= 55k"]
    assert umaze.status == "not met" and umaze.figure.startswith("93k"), umaze.figure
    kept = verdicts[f"pointmass {env}: pointmass-rerun/goalgan at 500k not below goalgan's 95% interval"]
    assert kept.status == "not met", kept.figure  # 0.947 against an interval from 0.97
    assert all(v.topic == "presets" for v in verdicts.values())


def test_steadiness_and_separation_are_per_seed_and_per_baseline(targets, tmp_path):
    folder, env = str(tmp_path), "sb3_goalgan/PointMass5D-v0"
    for seed in (0, 1, 2):
        end = [(400_000, 0.97), (450_000, 0.96), (500_000, 0.97)] if seed else [(400_000, 0.99), (450_000, 0.80),
                                                                                 (500_000, 0.97)]
        _job(folder, "pointmass_ppo", env, "goalgan", seed, [(0, 0.1), (350_000, 0.9), *end])
        _job(folder, "pointmass_ppo", env, "uniform", seed, [(0, 0.05), (500_000, 0.05 + 0.01 * seed)])
        _job(folder, "pointmass_ppo", env, "fit_all", seed, [(0, 0.05), (500_000, (0.7, 0.99, 0.5)[seed])])
    groups = targets.load_groups(folder, "coverage", finished_only=True)
    steady = targets.every_seed_steady(groups, "pointmass_ppo", env, "goalgan")
    assert steady.status == "not met" and steady.figure == "seed 0: best 0.99, last 3 0.99, 0.80, 0.97"
    assert targets.separated_above(groups, "pointmass_ppo", env, "goalgan", ("uniform",), 500_000).status == "met"
    both = targets.separated_above(groups, "pointmass_ppo", env, "goalgan", ("uniform", "fit_all"), 500_000)
    assert both.status == "not met" and "fit_all" in both.figure and "(not separated)" in both.figure
    assert targets.separated_above(groups, "pointmass_ppo", env, "goalgan", ("uniform_l2",), 500_000).status \
        == "not measured"


def test_write_targets_reads_the_throughput_ratios(targets, tmp_path):
    folder = str(tmp_path)
    with open(os.path.join(folder, "throughput__FetchPickAndPlace-v4__goalgail_vs_ddpg__s0.json"), "w") as f:
        json.dump({"ratios": {"goalgail/sb3": {"ratio": 1.04, "memory_ratio": 1.3}}}, f)
    verdicts = targets.write_targets(folder, "goalgail")
    by_target = {v.target: v for v in verdicts}
    assert by_target["throughput vs SB3 DDPG + HER >= 1.0x at the default rows"].status == "met"
    assert by_target["peak memory vs SB3 DDPG + HER <= 1.2x"].status == "not met"
    assert by_target["throughput vs sb3-contrib TQC + HER >= 1.0x at the default rows"].status == "not measured"
    pushes = by_target["FetchPush runs: goalgail, her, her_bc, seeds 0 1"]
    assert pushes.status == "not measured" and "expert her_bc: seeds [] of [0, 1] finished" in pushes.figure
    text = open(os.path.join(folder, "targets.md")).read()
    assert "| goalGAIL | peak memory vs SB3 DDPG + HER <= 1.2x | **not met** | 1.30x" in text
    with open(os.path.join(folder, "targets.json")) as f:
        assert len(json.load(f)) == len(verdicts)


def test_issue_options_are_read_from_the_resolved_settings_or_an_earlier_jobs_keywords(targets):
    from sb3_goalgan.goalgan import GoalGANCallback

    preset = GoalGANCallback(method="goalgan", preset="off_policy_her").settings
    assert targets.with_issue_options({"curriculum_settings": preset, "callback_kwargs": {}})
    earlier = GoalGANCallback(labeler={"name": "both", "n_rollouts": 1}, guards=[], preset="off_policy_her").settings
    assert not targets.with_issue_options({"curriculum_settings": earlier})
    assert targets.with_issue_options({"callback_kwargs": PREDICTOR_KWARGS})  # a job JSON written before presets


def test_a_rerun_is_identical_only_if_every_row_repeats(targets, tmp_path):
    folder, env = str(tmp_path), "sb3_goalgan/PointMass4D-v0"
    rows = [(0, 0.01), (83_000, 0.46), (164_000, 0.71)]
    for seed in (0, 1):
        _job(folder, "pointmass", env, "goalgan", seed, rows)
    _job(folder, "pointmass-rerun", env, "goalgan", 0, rows[:2])  # shorter, the same rows: identical
    verdict = targets.reruns_identical(folder, "pointmass")
    assert verdict.status == "met" and verdict.figure.startswith("1 of 1 identical"), verdict.figure
    _job(folder, "pointmass-rerun", env, "goalgan", 1, [*rows[:2], (164_000, 0.72)])  # one coverage differs
    verdict = targets.reruns_identical(folder, "pointmass")
    assert verdict.status == "not met" and "differ: sb3_goalgan_PointMass4D-v0__goalgan__s1" in verdict.figure
    # The suite's own job against a tag's (a variant whose settings became the suite's own).
    _job(folder, "medium_sac-frontier", "PointMaze_Medium-v3", "goalgan", 0, rows)
    _job(folder, "medium_sac", "PointMaze_Medium-v3", "goalgan", 0, rows)
    assert targets.reruns_identical(folder, "medium_sac", rerun_tag="", original_tag="frontier").status == "met"
