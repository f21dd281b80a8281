"""benchmarks/label_diagnosis.py on a hand-made checkpoint: reachable shares and the labels of each setting."""

from __future__ import annotations

import importlib
import json
import os
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import KernelSuccessModel

BENCHMARKS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks")


@pytest.fixture(scope="module")
def diag():
    if BENCHMARKS not in sys.path:
        sys.path.insert(0, BENCHMARKS)
    return importlib.import_module("label_diagnosis")


def test_label_diagnosis_reads_a_checkpoint_and_scores_each_setting(diag, tmp_path):
    # 2-D point mass: slab [-1, 1] x [-5, 5], success radius 0.3. Goals on the slab succeed, goals 2 away fail.
    rng = np.random.default_rng(0)
    inside = np.stack([rng.uniform(-1, 1, 400), rng.uniform(-5, 5, 400)], axis=1)
    outside = inside + np.array([3.0, 0.0]) * np.sign(inside[:, :1] + 1e-9)
    model = KernelSuccessModel(np.full(2, -5.0), np.full(2, 5.0))
    model.add(np.concatenate([inside, outside]), np.concatenate([np.ones(400), np.zeros(400)]))
    goals = np.concatenate([inside[:10], outside[:30]]).astype(np.float32)
    env = gym.make("sb3_goalgan/PointMass2D-v0").unwrapped
    assert diag.reachable(goals, env).tolist() == [True] * 10 + [False] * 30

    job = "pointmass-x__sb3_goalgan_PointMass2D-v0__goalgan__s0"
    ckpt = tmp_path / "goalgan" / "checkpoints" / job / "ckpt-000003"
    ckpt.mkdir(parents=True)
    # A curriculum file of the earlier layout (numpy arrays, the success model at the top level).
    th.save({"method": "goalgan", "gan": None, "buffer": None, "goals": goals, "rng": {}, "iteration": 3,
             "curriculum_env_steps": 0, "curriculum_seconds": 0.0, "success_model": model.state_dict()},
            ckpt / "callback.pt")
    assert diag.main([job, "--results", str(tmp_path), "--bandwidths", "0.05", "cv", "--prior-weights", "0"]) == 0
    result = json.loads((tmp_path / "goalgan" / "label_diagnosis" / f"{job}.json").read_text())
    assert result["records"] == 800 and result["attempted_reachable_share"] == 0.5
    assert (result["success_reachable"], result["success_unreachable"]) == (1.0, 0.0)
    assert result["goal_set_reachable_share"] == 0.25
    fixed, cv = result["settings"]
    assert (fixed["bandwidth"], fixed["chosen_bandwidth"], cv["bandwidth"]) == ("0.05", 0.05, "cv")
    # The two sides are 2 apart (0.2 of the half-width): a narrow kernel labels every goal right.
    assert fixed["unreachable_too_hard"] == 1.0 and fixed["reachable_too_easy"] == 1.0 and fixed["goid_share"] == 0
    assert result["command"].startswith("python benchmarks/label_diagnosis.py " + job)
    table = (tmp_path / "goalgan" / "label_diagnosis" / f"{job}.md").read_text()
    assert "| 0.05 | 0.05 | 0 | 100% | 100% | 0% | 0% |" in table
    with pytest.raises(SystemExit, match="no checkpoint"):
        diag.main(["pointmass__sb3_goalgan_PointMass2D-v0__goalgan__s9", "--results", str(tmp_path)])
    with pytest.raises(SystemExit, match="only point-mass and maze jobs"):
        diag.main(["fetch__FetchReach-v4__goalgan__s0", "--results", str(tmp_path)])


def test_maze_goals_are_within_reach_up_to_the_success_radius_from_where_the_ball_can_be(diag):
    # U-maze: free cells centred at (-1, 1), (0, 1), (1, 1), (1, 0), (-1, -1), (0, -1), (1, -1); (-1, 0) and (0, 0)
    # are walls. The ball (radius 0.1) gets within 0.1 of a wall; success is within 0.45 of its centre.
    within_reach, low, high = diag.ground_truth("PointMaze_UMaze-v3")
    goals = np.array([[-1.0, 1.0], [1.0, 0.0], [-1.0, 0.0], [-1.0, 0.2], [-1.0, 0.1], [0.0, -0.2]])
    assert within_reach(goals).tolist() == [True, True, False, True, False, True]
    assert low.tolist() == [-1.5, -1.5] and high.tolist() == [1.5, 1.5]
