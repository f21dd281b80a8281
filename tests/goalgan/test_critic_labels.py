"""Goal labels from the learner's critic (``labeler="critic"``): the logistic calibration of critic values on
episode outcomes, labels that follow the critic, and runs through the callback with SAC + HER and TRPO."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback
from sb3_goalgan.goalgan.critic_labels import PlattCalibration
from sb3_goalgan.goalgan.labels import GOID, TOO_EASY, TOO_HARD

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"  # goal box [-5, 5]^2


def _true_success(values: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-0.2 * (values + 20.0)))  # 1/2 at a value of -20


def test_calibration_recovers_a_known_success_curve():
    rng = np.random.default_rng(0)
    values = rng.uniform(-50.0, 0.0, 20_000)
    outcomes = rng.random(len(values)) < _true_success(values)
    calibration = PlattCalibration().fit(values, outcomes)
    grid = np.linspace(-50.0, 0.0, 11)
    np.testing.assert_allclose(calibration.predict(grid), _true_success(grid), atol=0.03)
    assert calibration.n_fitted == len(values) and calibration.slope > 0
    # The same outcomes as success rates over 4 attempts each (weights) give the same fit, within noise.
    rates = np.mean(rng.random((4, 5000)) < _true_success(values[:5000]), axis=0)
    by_rate = PlattCalibration().fit(values[:5000], rates, np.full(5000, 4.0))
    np.testing.assert_allclose(by_rate.predict(grid), _true_success(grid), atol=0.05)


def test_calibration_stays_graded_when_every_outcome_is_a_success_and_never_falls():
    unfitted = PlattCalibration()
    np.testing.assert_array_equal(unfitted.predict(np.array([-40.0, 0.0])), [0.5, 0.5])  # undecided before a fit
    values = np.linspace(-10.0, 0.0, 50)
    all_wins = PlattCalibration().fit(values, np.ones(50))
    p = all_wins.predict(values)
    assert np.isfinite(p).all() and (p > 0.5).all() and (p < 1.0).all()  # Platt's targets keep it off 1
    falling = PlattCalibration().fit(values, values < -5.0)  # success where the value is *low*: noise
    assert falling.slope == 0.0
    np.testing.assert_allclose(falling.predict(values), 26 / 52)  # the smoothed base rate, (25 + 1) / (50 + 2)
    state = all_wins.state_dict()
    copy = PlattCalibration()
    copy.load_state_dict(state)
    np.testing.assert_array_equal(copy.predict(values), p)
    with pytest.raises(ValueError, match="ridge"):
        PlattCalibration(ridge=-1.0)
    with pytest.raises(ValueError, match="values"):
        PlattCalibration().fit(np.zeros(3), np.zeros(2))


class _DistanceCritic(th.nn.Module):
    """Q = -10 ||g||: the farther the goal, the lower its value; two critics as SAC's."""

    def forward(self, obs: dict[str, th.Tensor], actions: th.Tensor) -> tuple[th.Tensor, ...]:
        q = -10.0 * obs["desired_goal"].norm(dim=1, keepdim=True)
        return q, q + 1.0


def _sac(n_envs: int = 1) -> SAC:
    env = make_vec_env(PM2, n_envs=n_envs, seed=0, wrapper_class=GoalCurriculumWrapper)
    return SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=200, batch_size=32,
               gradient_steps=1, train_freq=4, buffer_size=5_000, policy_kwargs=dict(net_arch=[16]), seed=0)


def test_labels_follow_the_calibrated_critic(tmp_path):
    """Episode outcomes succeed with probability sigmoid(-3 (||g|| - 2)) and the critic falls with ||g||: the
    calibrated labels are too easy near the start, GOID around ||g|| = 2 and too hard far out, with no env step
    spent on labelling. Every past episode went to the left half (x < 0) and every labelled goal is in the right
    half, where the kernel success model knows nothing (its prior: all GOID): the grades come from the critic."""
    model = _sac()
    model.policy.critic = _DistanceCritic()
    model.set_logger(configure(str(tmp_path), ["csv"]))
    cb = GoalGANCallback(labeler="critic", n_goals=30, steps_per_iteration=10**9, seed=0, preset="paper")
    cb.init_callback(model)
    rng = np.random.default_rng(1)
    past = rng.uniform([-5.0, -5.0], [-0.5, 5.0], size=(3000, 2)).astype(np.float32)
    wins = rng.random(len(past)) < 1.0 / (1.0 + np.exp(3.0 * (np.linalg.norm(past, axis=1) - 2.0)))
    cb._carried_records = [dict(goal_id=np.full(len(past), -1), goal=past, success=wins)]
    radii = np.repeat([0.3, 2.0, 4.5], 10)
    angles = np.tile(np.linspace(-0.4 * np.pi, 0.4 * np.pi, 10), 3)
    cb.goals = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1).astype(np.float32)
    steps_before = cb.curriculum_env_steps
    cb.outer_iteration()
    kernel = cb.success_model.predict(cb.last_labelled_goals[20:])
    assert ((kernel > 0.1) & (kernel < 0.9)).all()  # the kernel model, knowing nothing there, rates them GOID
    labels = cb.last_labels.reshape(3, 10)
    assert (labels[0] == TOO_EASY).all() and (labels[1] == GOID).all() and (labels[2] == TOO_HARD).all()
    assert cb.curriculum_env_steps == steps_before
    stats = cb.label_history[-1]
    assert stats["critic_slope"] > 0 and stats["critic_records"] == 2000  # the default window
    assert "curriculum/critic_slope" in model.logger.name_to_value
    # The next iteration scores this fit on the episodes that finished meanwhile, before refitting.
    fresh = rng.uniform(-5.0, 5.0, size=(500, 2)).astype(np.float32)
    fresh_wins = rng.random(500) < 1.0 / (1.0 + np.exp(3.0 * (np.linalg.norm(fresh, axis=1) - 2.0)))
    cb._carried_records = [dict(goal_id=np.full(500, -1), goal=fresh, success=fresh_wins)]
    passes = []
    critic_pass = cb.context.goal_values  # what the labeler calls
    cb.context.goal_values = lambda goals: passes.append(len(goals)) or critic_pass(goals)
    cb.outer_iteration()
    # The score, the refit and the labels come from one critic pass (one start state): new episodes, the
    # calibration window, the goal set.
    assert passes == [500 + 2000 + 30]
    assert cb.label_history[-1]["critic_brier"] < 0.15  # a coin would score 0.25
    assert cb.label_history[-1]["critic_brier_held_out"] < 0.15
    # The stall and frontier pushes rate their candidates with the same model.
    p = cb.labeler.predict(np.array([[0.0, 0.3], [0.0, 4.8]], dtype=np.float32))
    assert p[0] > 0.9 > 0.1 > p[1]


def test_a_learner_without_a_critic_is_refused():
    model = _sac()
    model.policy.critic = None  # SAC's policy has no predict_values either
    with pytest.raises(ValueError, match="labeler 'critic' needs a learner with a critic"):
        GoalGANCallback(labeler="critic", preset="paper").init_callback(model)
    with pytest.raises(ValueError, match="calibration_records"):
        GoalGANCallback(labeler={"name": "critic", "calibration_records": 0})


@pytest.mark.parametrize("algo", ["sac", "trpo"])
def test_critic_labels_train_end_to_end_and_survive_save_load(tmp_path, algo):
    if algo == "sac":
        model = _sac(n_envs=2)
    else:
        env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
        model = TRPO("MultiInputPolicy", env, n_steps=128, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=0)
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler="critic", guards=[{"name": "stall", "patience": 1}], n_goals=10,
                         steps_per_iteration=256, seed=0, preset="paper")
    model.learn(1536, callback=cb)
    assert cb.iteration >= 4 and cb.labeler.calibration.n_fitted > 0
    assert all("critic_slope" in h for h in cb.label_history)
    assert any("critic_brier" in h and "critic_brier_held_out" in h for h in cb.label_history)
    means = [h["success_model_mean"] for h in cb.label_history]
    assert all(0.0 < m < 1.0 for m in means)  # graded, not 0 / 1
    cb.save(tmp_path / "curriculum.pt")
    resumed = GoalGANCallback(labeler="critic", n_goals=10, seed=3, preset="paper")
    resumed.load(tmp_path / "curriculum.pt")
    resumed.init_callback(model)
    assert resumed.labeler.calibration.state_dict() == cb.labeler.calibration.state_dict()
