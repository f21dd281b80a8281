"""The kernel goal-success model: calibrated, graded after one attempt per goal, used as a label source."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback, KernelSuccessModel
from sb3_goalgan.goalgan.success_model import brier_score

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"
LOW, HIGH = np.full(2, -5.0), np.full(2, 5.0)


def true_success(goals: np.ndarray) -> np.ndarray:
    """A known success map: mastered near the origin, failing beyond radius 3, graded in between."""
    return 1.0 / (1.0 + np.exp((np.linalg.norm(goals, axis=1) - 3.0) / 0.5))


def test_kernel_model_is_calibrated_on_a_known_success_map():
    rng = np.random.default_rng(0)
    goals = rng.uniform(LOW, HIGH, size=(4000, 2))
    model = KernelSuccessModel(LOW, HIGH)
    model.add(goals, rng.random(4000) < true_success(goals))
    test = rng.uniform(LOW, HIGH, size=(1000, 2))
    truth, predicted = true_success(test), model.predict(test)
    assert np.mean(np.abs(predicted - truth)) < 0.06
    # Reliability: among goals predicted in each band, the observed success rate matches the prediction.
    outcomes = (rng.random((50, 1000)) < truth).mean(axis=0)
    for lo, hi in [(0.0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 1.0)]:
        band = (predicted >= lo) & (predicted < hi)
        assert band.sum() > 10 and abs(outcomes[band].mean() - predicted[band].mean()) < 0.08
    single = rng.random(1000) < truth
    assert brier_score(predicted, single) < brier_score(truth, single) + 0.02


def test_one_attempt_per_goal_gives_graded_estimates():
    rng = np.random.default_rng(1)
    goals = rng.uniform(LOW, HIGH, size=(300, 2))
    outcome = rng.random(300) < true_success(goals)
    model = KernelSuccessModel(LOW, HIGH, bandwidth=0.15)
    model.add(goals, outcome)
    estimate = model.estimate(goals)
    truth = true_success(goals)
    middle = (truth > 0.2) & (truth < 0.8)
    # Per goal, one attempt labels every goal 0 or 1; pooled over neighbours, intermediate goals come out GOID.
    assert np.mean((estimate[middle] >= 0.1) & (estimate[middle] <= 0.9)) > 0.8
    assert len(np.unique(np.round(estimate, 3))) > 100
    assert np.corrcoef(estimate, truth)[0, 1] > 0.8


def test_model_window_support_and_state():
    model = KernelSuccessModel(LOW, HIGH, max_records=3, min_support=0.5)
    model.add(np.zeros((5, 2)), np.array([0, 0, 1, 1, 1]))
    assert len(model) == 3 and model.n_seen == 5
    p, support = model.predict_with_support(np.array([[0.0, 0.0], [4.0, 4.0]]))
    assert p[0] == pytest.approx((3 + 0.5) / 4) and support[0] == pytest.approx(3.0)
    assert p[1] == pytest.approx(0.5) and support[1] < 1e-6  # nothing tried nearby: the prior
    assert np.isnan(model.estimate(np.array([[4.0, 4.0]])))[0]
    other = KernelSuccessModel(LOW, HIGH)
    other.load_state_dict(model.state_dict())
    np.testing.assert_array_equal(other.predict(np.zeros((1, 2))), model.predict(np.zeros((1, 2))))
    with pytest.raises(ValueError, match="bandwidth"):
        KernelSuccessModel(LOW, HIGH, bandwidth=0.0)


def _ppo(seed: int = 0) -> PPO:
    env = make_vec_env(PM2, n_envs=1, seed=seed, wrapper_class=GoalCurriculumWrapper)
    return PPO("MultiInputPolicy", env, n_steps=128, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=seed)


def test_predictor_labels_cost_no_env_steps_and_rollouts_score_it(tmp_path):
    model = _ppo()
    cb = GoalGANCallback(n_goals=20, steps_per_iteration=128, label_source="predictor", n_rollouts=0,
                         gan_iterations=5, init_gan_iterations=5, init_episodes=1, seed=0)
    model.learn(512, callback=cb)
    assert cb.iteration >= 3
    assert cb.curriculum_env_steps == 100  # the one initial episode of the untrained policy, no labelling
    assert cb.success_model.n_seen > 0
    assert all("success_model_mean" in h for h in cb.label_history)
    assert cb.label_history[-1]["n_labelled"] > 0  # goals nobody tried are labelled from their neighbours

    model = _ppo()
    model.set_logger(configure(str(tmp_path), ["csv"]))
    cb = GoalGANCallback(n_goals=20, steps_per_iteration=128, n_rollouts=1, gan_iterations=5,
                         init_gan_iterations=5, init_episodes=1, seed=0)
    model.learn(512, callback=cb)
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert {"curriculum/success_model_brier", "curriculum/success_model_mean"} <= set(header)
    col = header.index("curriculum/success_model_brier")
    briers = [float(line.split(",")[col]) for line in lines[1:] if line.split(",")[col]]
    assert briers and all(0.0 <= b <= 1.0 for b in briers)


def test_predictor_label_source_needs_no_rollouts():
    GoalGANCallback(label_source="predictor", n_rollouts=0)
    with pytest.raises(ValueError, match="n_rollouts"):
        GoalGANCallback(label_source="rollouts", n_rollouts=0)
