"""A stalled curriculum moves outward; old goals are replayed; the new state survives save / load."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"
SOLVED_RADIUS = 2.0  # the synthetic policy reaches every goal closer than this to the origin, no other


def _stuck_curriculum(tmp_path, guards: list | None = None) -> GoalGANCallback:
    """A curriculum whose GAN only ever generates goals near the origin (all too easy) and never learns."""
    env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = TRPO("MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    cb = GoalGANCallback(method=dict(name="goalgan", buffer_fraction=0.0, goal_noise_std=0.0),
                         labeler="predictor", guards=guards or [], n_goals=60, steps_per_iteration=10**9, seed=0,
                         preset="paper")
    cb.init_callback(model)
    rng = np.random.default_rng(0)
    cb.gan.sample = lambda n: rng.normal(0.0, 0.3, size=(n, 2)).astype(np.float32)
    cb.gan.train = lambda *args, **kw: {"d_loss": 0.0, "g_loss": 0.0}
    cb.goals = cb._next_goals()
    return cb


def _iterate(cb: GoalGANCallback, n: int) -> list[float]:
    """``n`` outer iterations, each goal of the set attempted once by the synthetic policy; mean goal radius."""
    radii = []
    for _ in range(n):
        radius = np.linalg.norm(cb.goals, axis=1)
        cb._carried_records = [dict(goal_id=np.arange(len(cb.goals)), goal=cb.goals, success=radius < SOLVED_RADIUS)]
        cb.outer_iteration()
        radii.append(float(np.linalg.norm(cb.goals, axis=1).mean()))
    return radii


def test_a_curriculum_of_too_easy_goals_moves_outward(tmp_path):
    idle = _stuck_curriculum(tmp_path / "idle")
    assert max(_iterate(idle, 3)) < 0.6  # without the stall rule it stays on the mastered goals
    assert all(h["too_easy"] > 0.9 for h in idle.label_history[1:])

    cb = _stuck_curriculum(tmp_path / "stall", [{"name": "stall", "patience": 1, "threshold": 0.2}])
    radii = _iterate(cb, 3)
    assert cb.label_history[0]["goid"] < 0.2 and cb.label_history[0]["stall_action"] == 1.0
    assert radii[0] > 1.5  # the next set went past the mastered region, toward the solved radius and beyond
    # Tried, the goals of the stalled set are of intermediate difficulty: positives the GAN can move to.
    assert cb.label_history[1]["goid"] > 0.5 and cb.label_history[1]["stall_action"] == 0.0
    assert {"stall_action", "stall_count", "stall_model_goid_fraction"} <= set(cb.label_history[0])
    assert "curriculum/stall_action" in cb.logger.name_to_value


def test_old_goals_are_replayed(tmp_path):
    cb = _stuck_curriculum(tmp_path, [{"name": "replay", "fraction": 0.25}])
    _iterate(cb, 2)
    old_goals = cb.guard("replay").old_goals
    assert len(old_goals) > 0 and cb.label_history[-1]["replayed_old"] == 15
    old = cb.goals[-15:]
    assert all(np.min(np.linalg.norm(old_goals.goals - g, axis=1)) < 1e-6 for g in old)
    assert (np.linalg.norm(old_goals.goals, axis=1) < SOLVED_RADIUS + 0.5).all()  # mastered / GOID goals only
    with pytest.raises(ValueError, match="guard 'replay': fraction"):
        GoalGANCallback(guards=[{"name": "replay", "fraction": 1.0}], preset="paper")


def test_state_round_trip_keeps_success_model_old_goals_and_stall_clock(tmp_path):
    cb = _stuck_curriculum(tmp_path, [{"name": "stall", "patience": 2}, {"name": "replay", "fraction": 0.2}])
    _iterate(cb, 2)
    cb.save(tmp_path / "curriculum.pt")
    resumed = GoalGANCallback(labeler="predictor",
                              guards=[{"name": "replay", "fraction": 0.2}, {"name": "stall", "patience": 2}],
                              n_goals=60, seed=5, preset="paper")
    resumed.load(tmp_path / "curriculum.pt")
    env = make_vec_env(PM2, n_envs=1, wrapper_class=GoalCurriculumWrapper)
    resumed.init_callback(TRPO("MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[8])))
    assert resumed.success_model.n_seen == cb.success_model.n_seen > 0
    probe = np.random.default_rng(0).uniform(-5, 5, size=(20, 2))
    np.testing.assert_array_equal(resumed.success_model.predict(probe), cb.success_model.predict(probe))
    np.testing.assert_array_equal(resumed.guard("replay").old_goals.goals, cb.guard("replay").old_goals.goals)
    assert resumed.guard("stall").count == cb.guard("stall").count and resumed.iteration == cb.iteration == 2
    np.testing.assert_array_equal(resumed.goals, cb.goals)
    # A state without the parts' keys still applies (empty model, empty old goals, stall clock at 0).
    state = cb.state_dict()
    for key in ("sampler", "labeler", "guards"):
        state.pop(key)
    older = GoalGANCallback(labeler="predictor", guards=["stall", "replay"], n_goals=60, seed=0, preset="paper")
    older.init_callback(TRPO("MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[8])))
    older._apply_state(state)
    assert len(older.success_model) == 0 and older.guard("stall").count == 0 and older.iteration == 2


@pytest.mark.parametrize("learner", ["trpo", "sac_her"])
def test_predictor_stall_and_replay_train_end_to_end(learner):
    from stable_baselines3 import SAC, HerReplayBuffer

    env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    if learner == "trpo":
        model = TRPO("MultiInputPolicy", env, n_steps=128, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=0)
    else:
        model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=200, batch_size=32,
                    train_freq=4, policy_kwargs=dict(net_arch=[16]), seed=0)
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler="predictor",
                         guards=[{"name": "replay", "fraction": 0.2}, {"name": "stall", "patience": 1}], n_goals=10,
                         steps_per_iteration=128, seed=0, preset="paper")
    model.learn(512, callback=cb)
    assert cb.iteration >= 2 and cb.curriculum_env_steps == 100  # the initial episode only
    assert all("stall_action" in h for h in cb.label_history)
    goals = env.get_attr("goals")[0]
    assert 1 <= len(goals) <= 10 and np.isfinite(goals).all()
