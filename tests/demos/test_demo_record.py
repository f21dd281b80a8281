"""Recording demonstrations: layout, determinism, filtering, the CLI."""

import numpy as np
import pytest

from sb3_goalgan.demos import Demonstrations, make_expert, record_demonstrations
from sb3_goalgan.demos.record import main


def test_layout_matches_the_env(make_env):
    demos = record_demonstrations("FetchReach-v4", 3, seed=0, max_episode_steps=7)
    np.testing.assert_array_equal(demos.episode_lengths, [7, 7, 7])
    assert demos.observation.shape == (3 * 8, 10) and demos.actions.shape == (3 * 7, 4)
    env = make_env("FetchReach-v4", max_episode_steps=7)
    demos.validate(env.observation_space, env.action_space)


def test_recorded_observations_are_the_ones_the_expert_saw(make_env):
    env = make_env("FetchPickAndPlace-v4", max_episode_steps=15)
    reset_obs = []

    def spy(obs):
        reset_obs.append(obs)
        return expert(obs)

    expert = make_expert(env)
    demos = record_demonstrations(env, 1, expert=spy, seed=3)
    episode = demos.episode(0)
    np.testing.assert_allclose(episode["observation"][:-1], np.array([o["observation"] for o in reset_obs]), atol=1e-6)
    np.testing.assert_allclose(episode["desired_goal"], np.repeat(episode["desired_goal"][:1], 16, axis=0))


def test_deterministic_for_a_seed():
    kwargs = dict(noise_std=0.2, epsilon=0.1, max_episode_steps=20)
    a = record_demonstrations("FetchPush-v4", 2, seed=5, **kwargs)
    b = record_demonstrations("FetchPush-v4", 2, seed=5, **kwargs)
    c = record_demonstrations("FetchPush-v4", 2, seed=6, **kwargs)
    for key in ("observation", "desired_goal", "actions"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert not np.array_equal(a.desired_goal, c.desired_goal)
    # The noise level does not change the initial states drawn for a seed.
    clean = record_demonstrations("FetchPush-v4", 2, seed=5, max_episode_steps=20)
    np.testing.assert_array_equal(clean.observation[clean.obs_starts], a.observation[a.obs_starts])
    assert not np.array_equal(clean.actions, a.actions)


def test_success_comes_from_the_last_step():
    # Two steps reach only the nearest goals, 50 reach all; either way success is the final state's.
    short = record_demonstrations("FetchReach-v4", 10, max_episode_steps=2)
    last = short.obs_starts + short.episode_lengths
    final_dist = np.linalg.norm(short.achieved_goal[last] - short.desired_goal[last], axis=1)
    np.testing.assert_array_equal(short.success, final_dist < 0.05)
    assert not short.success.all()
    assert record_demonstrations("FetchReach-v4", 3).success.all()


def test_only_successful_and_state_only():
    # With 2 steps only the nearest goals are reached, so some episodes are dropped.
    outcomes = []
    demos = record_demonstrations(
        "FetchReach-v4", 3, only_successful=True, max_episode_steps=2, callback=lambda _, s: outcomes.append(s)
    )
    assert demos.success.all() and demos.n_episodes == 3
    assert sum(outcomes) == 3 and len(outcomes) > 3
    with pytest.raises(RuntimeError, match="only 0 of 3 episodes succeeded"):
        # PointMaze starts a cell away from the goal (>= 0.5 m even with the goal noise), out of
        # the 0.45 m success radius: one step cannot succeed.
        record_demonstrations("PointMaze_UMaze-v3", 1, only_successful=True, max_attempts=3, max_episode_steps=1)
    state_only = record_demonstrations("FetchReach-v4", 2, state_only=True, max_episode_steps=5)
    assert state_only.actions is None and state_only.observation.shape == (12, 10)


def test_callback_and_errors(make_env):
    seen = []
    record_demonstrations("PointMaze_UMaze-v3", 2, max_episode_steps=30, callback=lambda i, s: seen.append((i, s)))
    assert [i for i, _ in seen] == [0, 1] and all(isinstance(s, bool) for _, s in seen)
    with pytest.raises(ValueError, match="n_episodes"):
        record_demonstrations("FetchReach-v4", 0)
    with pytest.raises(ValueError, match="env kwargs"):
        record_demonstrations(make_env("FetchReach-v4"), 1, max_episode_steps=3)


def test_cli(tmp_path, capsys):
    out = tmp_path / "demos.npz"
    args = ["--env", "FetchReach-v4", "-n", "3", "--out", str(out), "--seed", "1", "--max-episode-steps", "20"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "expert success rate 1.000 (3/3 episodes)" in printed
    demos = Demonstrations.load(out)
    assert demos.n_episodes == 3 and demos.has_actions
    direct = record_demonstrations("FetchReach-v4", 3, seed=1, max_episode_steps=20)
    np.testing.assert_array_equal(demos.observation, direct.observation)

    state_only = tmp_path / "s.npz"
    assert main([*args[:5], str(state_only), "--state-only", "--noise-std", "0.1", "--epsilon", "0.2"]) == 0
    assert not Demonstrations.load(state_only).has_actions
    assert main(["--env", "FetchSlide-v4", "-n", "1", "--out", str(tmp_path / "x.npz")]) == 1
    assert "no scripted expert" in capsys.readouterr().err
