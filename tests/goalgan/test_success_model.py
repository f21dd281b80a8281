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


def _slab_success(goals: np.ndarray) -> np.ndarray:
    """The 4-D point mass's reachable set: within eps = 0.42 of the slab [-1, 1] x [-5, 5] x [-0.3, 0.3]^2."""
    slab = np.array([1.0, 5.0, 0.3, 0.3])
    return (np.linalg.norm(goals - np.clip(goals, -slab, slab), axis=1) <= 0.3 * np.sqrt(2)).astype(float)


def test_cross_validated_bandwidth_resolves_a_thin_feasible_region():
    # Goals as the 4-D curriculum attempted them (most near the slab, many just outside it), each tried twice:
    # success is 1 within eps of the slab and 0 beyond, a jump over 0.3 units in a goal box 10 wide.
    rng = np.random.default_rng(0)
    low, high = np.full(4, -5.0), np.full(4, 5.0)
    goals = np.concatenate([rng.normal(0, [0.8, 2.0, 0.7, 0.7], size=(1500, 4))] * 2)
    test = rng.normal(0, [0.8, 2.0, 0.7, 0.7], size=(2000, 4))
    feasible = _slab_success(test) == 1
    shares = {}
    for bandwidth in (0.1, "cv"):
        # No pseudo-count: with one at 0.5, a goal needs > 4 effective failures nearby to be rated too hard.
        model = KernelSuccessModel(low, high, bandwidth=bandwidth, prior_weight=0.0)
        model.add(goals, _slab_success(goals))
        p = model.predict(test)
        shares[bandwidth] = (np.mean(p[~feasible] < 0.1), np.mean(p[feasible] > 0.9), np.mean(p[feasible] < 0.1))
    assert model.current_bandwidth < 0.1
    assert model.current_bandwidth == model.bandwidth_grid[int(np.argmin(model.cv_scores()))]
    (hard_fixed, easy_fixed, _), (hard_cv, easy_cv, wrong_cv) = shares[0.1], shares["cv"]
    # The fixed width rates almost every goal on either side GOID; the chosen one labels the two sides apart.
    assert hard_fixed < 0.15 and easy_fixed < 0.05
    assert hard_cv > 0.3 and easy_cv > 0.3 and wrong_cv < 0.05
    # Noisy outcomes of a smooth map: the smallest width would fit the noise, cross-validation does not take it.
    smooth = KernelSuccessModel(LOW, HIGH, bandwidth="cv")
    g2 = rng.uniform(LOW, HIGH, size=(3000, 2))
    smooth.add(g2, rng.random(3000) < true_success(g2))
    assert smooth.current_bandwidth > smooth.bandwidth_grid[0]
    # Chosen again only when outcomes arrive; the same choice after a save / load.
    other = KernelSuccessModel(LOW, HIGH, bandwidth="cv")
    other.load_state_dict(smooth.state_dict())
    assert other.current_bandwidth == smooth.current_bandwidth
    few = KernelSuccessModel(LOW, HIGH, bandwidth="cv")
    few.add(g2[:10], np.ones(10))
    assert few.current_bandwidth == few.bandwidth_grid[len(few.bandwidth_grid) // 2]
    # Without a prior, a goal far from every record gets the prior mean, not NaN.
    lone = KernelSuccessModel(LOW, HIGH, prior_weight=0.0)
    lone.add(np.array([[4.0, 4.0]]), np.array([1.0]))
    assert lone.predict(np.array([[-4.0, -4.0], [4.0, 4.0]])).tolist() == [0.5, 1.0]
    with pytest.raises(ValueError, match="bandwidth must be a number > 0 or 'cv'"):
        KernelSuccessModel(LOW, HIGH, bandwidth="auto")
    with pytest.raises(ValueError, match="bandwidth_grid"):
        KernelSuccessModel(LOW, HIGH, bandwidth="cv", bandwidth_grid=())


def _ppo(seed: int = 0) -> PPO:
    env = make_vec_env(PM2, n_envs=1, seed=seed, wrapper_class=GoalCurriculumWrapper)
    return PPO("MultiInputPolicy", env, n_steps=128, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=seed)


def test_predictor_labels_cost_no_env_steps_and_rollouts_score_it(tmp_path):
    model = _ppo()
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler="predictor", n_goals=20, steps_per_iteration=128, seed=0, preset="paper")
    model.learn(512, callback=cb)
    assert cb.iteration >= 3
    assert cb.curriculum_env_steps == 100  # the one initial episode of the untrained policy, no labelling
    assert cb.success_model.n_seen > 0
    assert all("success_model_mean" in h for h in cb.label_history)
    assert cb.label_history[-1]["n_labelled"] > 0  # goals nobody tried are labelled from their neighbours
    assert {h["success_model_bandwidth"] for h in cb.label_history} == {0.1}

    # A cross-validated width (few records here: the grid's middle value until 50 are in) is logged with the labels.
    model = _ppo()
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler={"name": "predictor", "success_model_kwargs": dict(bandwidth="cv", prior_weight=0.0)},
                         n_goals=20, steps_per_iteration=128, seed=0, preset="paper")
    model.learn(512, callback=cb)
    assert cb.success_model.bandwidth == "cv"
    assert all(h["success_model_bandwidth"] in cb.success_model.bandwidth_grid for h in cb.label_history)

    model = _ppo()
    model.set_logger(configure(str(tmp_path), ["csv"]))
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=20, steps_per_iteration=128, seed=0,
                         preset="paper")
    model.learn(512, callback=cb)
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert {"curriculum/success_model_brier", "curriculum/success_model_mean"} <= set(header)
    col = header.index("curriculum/success_model_brier")
    briers = [float(line.split(",")[col]) for line in lines[1:] if line.split(",")[col]]
    assert briers and all(0.0 <= b <= 1.0 for b in briers)


def test_predictor_label_source_needs_no_rollouts():
    GoalGANCallback(labeler="predictor", preset="paper")
    with pytest.raises(ValueError, match="n_rollouts"):
        GoalGANCallback(labeler={"name": "rollouts", "n_rollouts": 0}, preset="paper")
