"""What the suites' curriculum jobs resolve to: the default Goal GAN jobs are the measured best settings (with no
``--tag`` or ``--overrides``), and each replaced setting is one ``--overrides`` away."""

from __future__ import annotations

import json

import pytest

from sb3_goalgan.experiments.curriculum import run_kwargs_from_entry
from sb3_goalgan.goalgan import GoalGANCallback
from sb3_goalgan.goalgan.samplers import switch_method


def _settings(bench, suite: str, env: str, method: str, overrides: dict | None = None) -> dict:
    """The resolved settings of a job's curriculum on its suite's learner family."""
    job = bench.Job(suite, env, method, 0, overrides=json.dumps(overrides) if overrides else "")
    kwargs = run_kwargs_from_entry(bench._entry(job), bench.SUITES[suite].algo)
    callback = dict(kwargs["callback_kwargs"])
    spec = switch_method(callback.pop("method", None), kwargs["method"])
    family = "off_policy_her" if bench.SUITES[suite].algo == "sac" else "on_policy"
    return GoalGANCallback(method=spec, preset=family, **callback).settings


def _guards(settings: dict) -> dict[str, dict]:
    return {g["name"]: {k: v for k, v in g.items() if k != "name"} for g in settings["guards"]}


def test_the_sac_u_mazes_default_goal_gan_is_its_measured_best(bench):
    suites = pytest.importorskip("suites")
    default = _settings(bench, "umaze_sac_neg", "PointMaze_UMaze-v3", "goalgan")
    assert default["labeler"]["name"] == "predictor" and default["gan_kwargs"] == {"c": 1.0}
    assert {k: v["patience"] for k, v in _guards(default).items() if "patience" in v} == {"stall": 2}
    assert default["method"]["goal_noise_std"] == 0.15 and default["n_goals"] == 20
    # The rows measured under --tag predictor ran exactly this.
    assert _settings(bench, "umaze_sac_neg", "PointMaze_UMaze-v3", "goalgan", suites.PREDICTOR) == default
    # The replaced setting, one option away: episode + rollout labels, no guards.
    earlier = _settings(bench, "umaze_sac_neg", "PointMaze_UMaze-v3", "goalgan", suites.ROLLOUT_LABELS)
    assert earlier["labeler"] == {"name": "both", "n_rollouts": 1, "deterministic": False, "success_model_kwargs": {}}
    assert earlier["guards"] == [] and earlier["method"] == default["method"]
    # The baselines keep their own settings.
    mega = _settings(bench, "umaze_sac_neg", "PointMaze_UMaze-v3", "mega")
    assert mega["guards"] == [] and mega["method"]["init_episodes"] == 5


def test_the_multi_path_mazes_default_goal_gan_keeps_the_entrys_noise_and_adds_its_own(bench):
    suites = pytest.importorskip("suites")
    default = _settings(bench, "medium_sac", "PointMaze_Medium-v3", "goalgan")
    assert default["n_goals"] == 200 and set(_guards(default)) == {"stall", "replay", "frontier"}
    # The suite's method settings merge into the entry's: the maze's goal noise stays.
    assert (default["method"]["goal_noise_std"], default["method"]["out_of_bounds"]) == (0.15, "reflect")
    earlier = _settings(bench, "medium_sac", "PointMaze_Medium-v3", "goalgan", suites.MEDIUM_PRESET)
    assert earlier["n_goals"] == 20 and set(_guards(earlier)) == {"stall", "replay"}
    assert (earlier["method"]["goal_noise_std"], earlier["method"]["out_of_bounds"]) == (0.15, "clip")
    uniform = _settings(bench, "medium_sac", "PointMaze_Medium-v3", "uniform")
    assert uniform["n_goals"] == 20 and uniform["guards"] == []


def test_the_on_policy_suites_keep_their_labels_and_the_oracles_rollouts(bench):
    point = _settings(bench, "pointmass", "sb3_goalgan/PointMass3D-v0", "goalgan")
    assert point["labeler"]["name"] == "both" and point["labeler"]["n_rollouts"] == 1 and point["guards"] == []
    assert point["gan_kwargs"] == {"c": 1.0} and point["method"]["init_episodes"] == 20
    maze = _settings(bench, "umaze_trpo", "PointMaze_UMaze-v3", "goalgan")
    assert maze["labeler"]["name"] == "episodes" and maze["method"]["goal_noise_std"] == 0.15
    fit_all = _settings(bench, "umaze_trpo", "PointMaze_UMaze-v3", "fit_all")
    assert (fit_all["method"]["goal_noise_std"], fit_all["method"]["init_episodes"]) == (0.15, 10)
    oracle = _settings(bench, "umaze_trpo", "PointMaze_UMaze-v3", "oracle")["method"]
    assert (oracle["n_rollouts"], oracle["max_batches"]) == (2, 2)
    oracle = _settings(bench, "pointmass", "sb3_goalgan/PointMass3D-v0", "oracle")["method"]
    assert (oracle["n_rollouts"], oracle["max_batches"]) == (1, 5)


def _fetch_settings(bench, suite: str, method: str, overrides: dict | None = None) -> tuple[dict, dict]:
    """The run kwargs and resolved curriculum settings of a FetchPickAndPlace job (an off-policy HER learner)."""
    job = bench.Job(suite, "FetchPickAndPlace-v4", method, 0, overrides=json.dumps(overrides) if overrides else "")
    kwargs = run_kwargs_from_entry(bench._entry(job), bench.SUITES[suite].algo)
    callback = dict(kwargs["callback_kwargs"])
    spec = switch_method(callback.pop("method", None), kwargs["method"])
    return kwargs, GoalGANCallback(method=spec, preset="off_policy_her", **callback).settings


def test_the_pick_and_place_suites_run_the_off_policy_preset_at_fetchs_scale(bench):
    kwargs, goalgan = _fetch_settings(bench, "pnp_curriculum", "goalgan")
    assert (kwargs["learner"], kwargs["reward_type"], kwargs["wrapper_kwargs"]) == (
        "tqc_her", "env", {"terminate_on_success": False})  # Fetch's own -1 / 0 reward and 50-step episodes
    assert kwargs["normalize_kwargs"] is None
    assert goalgan["labeler"]["name"] == "predictor" and goalgan["method"]["coll_eps"] == 0.05
    assert set(_guards(goalgan)) == {"stall", "replay"} and goalgan["method"]["seed_goals"] is None
    for method in ("uniform", "mega", "env_goals"):
        kwargs, settings = _fetch_settings(bench, "pnp_curriculum", method)
        assert kwargs["method"] == settings["method"]["name"] == method and settings["guards"] == []
    options = bench.SUITES["pnp_curriculum"].options
    assert options["success_episodes"] == 100 and "goalgan" in options["pictures"]

    kwargs, goalgan = _fetch_settings(bench, "pnp_goalgail_curriculum", "goalgan")
    assert kwargs["learner"] == "goalgail_tqc" and kwargs["learner_kwargs"]["mode"] == "goalgail"
    assert kwargs["normalize_kwargs"]["norm_obs"] is True
    assert goalgan["method"]["seed_goals"] is None  # off until measured; one override away:
    seeded = {"curriculum": {"method": {"name": "goalgan", "seed_goals": "demos"}}}
    _, seeded = _fetch_settings(bench, "pnp_goalgail_curriculum", "goalgan", seeded)
    assert seeded["method"] == {**goalgan["method"], "seed_goals": "demos"}
    assert bench.SUITES["pnp_goalgail_curriculum"].options["n_demos"] == 20
