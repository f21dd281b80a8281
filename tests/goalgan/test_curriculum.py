import os

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.experiments.curriculum import run_curriculum
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback
from sb3_goalgan.plotting import GoalSpacePlotCallback

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"


def test_wrapper_resets_to_pushed_goals_and_records_outcomes():
    env = GoalCurriculumWrapper(gym.make(PM2))
    obs, _ = env.reset(seed=0)  # no goals pushed: the env's own goal passes through
    goals = np.array([[0.5, 1.0], [-0.5, -2.0], [0.9, 4.0]], dtype=np.float32)
    env.set_goals(goals)
    seen = set()
    for _ in range(30):
        obs, _ = env.reset()
        match = np.flatnonzero(np.all(np.isclose(goals, obs["desired_goal"]), axis=1))
        assert len(match) == 1
        seen.add(int(match[0]))
        done = False
        while not done:  # a straight-line controller reaches every goal
            action = np.clip((obs["desired_goal"] - obs["achieved_goal"]) / 0.2, -1, 1)
            obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        assert terminated and info["is_success"] == 1.0
    assert seen == {0, 1, 2}
    records = env.pop_episode_records()
    assert records["success"].all() and len(records["goal_id"]) == 30
    np.testing.assert_allclose(records["goal"], goals[records["goal_id"]])
    assert len(env.pop_episode_records()["goal_id"]) == 0


def test_wrapper_records_failures_and_l2_reward():
    env = GoalCurriculumWrapper(gym.make(PM2), reward_type="l2")
    env.set_goals(np.array([[0.0, 4.0]], dtype=np.float32))
    obs, _ = env.reset(seed=1)
    _, reward, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert reward == pytest.approx(-4.0, abs=1e-5)
    rewards = env.compute_reward(np.zeros((3, 2)), np.array([[3.0, 4.0]] * 3), {})
    np.testing.assert_allclose(rewards, -5.0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        done = terminated or truncated
    assert truncated and info["is_success"] == 0.0
    assert not env.pop_episode_records()["success"].any()


def test_negative_sparse_reward_is_minus_one_until_the_goal_and_survives_the_callback():
    from stable_baselines3 import SAC, HerReplayBuffer

    from sb3_goalgan.experiments.curriculum import make_curriculum_env

    env = GoalCurriculumWrapper(gym.make(PM2), reward_type="negative_sparse")
    env.set_goals(np.array([[0.0, 4.0]], dtype=np.float32))
    env.reset(seed=1)
    _, reward, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert reward == -1.0
    eps = env.adapter.distance_threshold
    rewards = env.compute_reward(np.zeros((3, 2)), np.array([[0.0, 0.9 * eps], [0.0, 1.1 * eps], [3.0, 4.0]]), {})
    np.testing.assert_array_equal(rewards, [0.0, -1.0, -1.0])
    # The callback leaves the wrappers' reward alone (it only imposes uniform_l2's), so HER relabels with -1 / 0.
    venv = make_curriculum_env(PM2, n_envs=2, seed=0, reward_type="negative_sparse")
    model = SAC("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer, learning_starts=300, batch_size=64,
                policy_kwargs=dict(net_arch=[32, 32]), seed=0)
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=20, steps_per_iteration=200, seed=0,
                         preset="paper")
    model.learn(700, callback=cb)
    assert venv.get_attr("reward_type") == ["negative_sparse"] * 2
    rewards = model.replay_buffer.sample(256).rewards
    assert set(np.unique(rewards.numpy())) <= {-1.0, 0.0} and (rewards == 0).any()


def test_wrapper_passes_env_checkers_and_rejects_bad_input():
    env = GoalCurriculumWrapper(gym.make(PM2))
    env.set_goals(np.array([[0.5, 0.5]], dtype=np.float32))
    sb3_check_env(env, warn=False)
    with pytest.raises(ValueError, match="shape"):
        env.set_goals(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="reward_type"):
        GoalCurriculumWrapper(gym.make(PM2), reward_type="dense")


def test_callback_bad_input_and_unwrapped_env():
    with pytest.raises(ValueError, match="unknown method"):
        GoalGANCallback(method="nope", preset="paper")
    with pytest.raises(ValueError, match="R_min"):
        GoalGANCallback(goid_range=(0.9, 0.1), preset="paper")
    with pytest.raises(ValueError, match="unknown labeler 'magic'"):
        GoalGANCallback(labeler="magic", preset="paper")
    with pytest.raises(ValueError, match="goal_noise_scale"):
        GoalGANCallback(method=dict(name="goalgan", goal_noise_scale="huge"), preset="paper")
    env = make_vec_env(PM2, n_envs=1)
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=64)
    with pytest.raises(ValueError, match="GoalCurriculumWrapper"):
        model.learn(64, callback=GoalGANCallback(preset="paper"))


@pytest.mark.parametrize("scale", ["bounds", "spread"])
def test_goal_noise_follows_its_scale(scale):
    env = make_vec_env(PM2, n_envs=1, wrapper_class=GoalCurriculumWrapper)
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=64)
    callback = GoalGANCallback(method=dict(name="goalgan", buffer_fraction=0.0, goal_noise_std=0.1,
                                           goal_noise_scale=scale),
                               n_goals=300, seed=0, preset="paper")
    callback.init_callback(model)
    rng = np.random.default_rng(0)
    fake = np.stack([rng.normal(0.5, 0.2, 300), np.full(300, 2.0)], axis=1).astype(np.float32)
    callback.gan.sample = lambda n: fake[:n]
    # While the buffer is empty, "spread" follows the generated goals (std 0.2 and 0 here).
    expected_std = 0.1 * (np.array([0.2, 0.0]) if scale == "spread" else np.array([5.0, 5.0]))
    np.testing.assert_allclose((callback._next_goals() - fake).std(axis=0), expected_std, rtol=0.15, atol=1e-6)
    # GOID goals so far spread along dim 0 (std 1) and barely along dim 1 (std 0.01).
    callback.buffer.goals = np.stack([rng.normal(0, 1, 500), rng.normal(0, 0.01, 500)], axis=1).astype(np.float32)
    expected_std = 0.1 * (np.array([1.0, 0.01]) if scale == "spread" else np.array([5.0, 5.0]))
    np.testing.assert_allclose((callback._next_goals() - fake).std(axis=0), expected_std, rtol=0.15)


@pytest.mark.parametrize("method", ["goalgan", "fit_all", "uniform", "uniform_l2", "oracle"])
def test_every_method_runs_with_two_envs(method):
    env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=128, seed=0)
    spec = {"name": method, **(dict(gan_iterations=10, init_gan_iterations=10, init_episodes=2)
                               if method in ("goalgan", "fit_all") else dict(n_rollouts=1) if method == "oracle"
                               else {})}
    cb = GoalGANCallback(method=spec, labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=20,
                         steps_per_iteration=256, seed=0, preset="paper")
    model.learn(1024, callback=cb)
    assert cb.iteration >= 2
    goals = np.concatenate([g for g in env.get_attr("goals")])
    assert goals.shape[1] == 2
    np.testing.assert_array_equal(env.get_attr("goals")[0], env.get_attr("goals")[1])
    # Labelling rollouts are Goal GAN's alone: the uniform baselines spend no env steps on the curriculum.
    assert (cb.curriculum_env_steps == 0) == (method in ("uniform", "uniform_l2"))
    assert env.get_attr("reward_type")[0] == ("l2" if method == "uniform_l2" else "env")
    if method in ("uniform", "uniform_l2"):  # goals cover the whole box, feasible or not
        assert np.abs(goals[:, 0]).max() > 1.0


def test_curriculum_state_round_trips(tmp_path):
    env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=128, seed=0)
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=20, steps_per_iteration=128, seed=0,
                         preset="paper")
    model.learn(512, callback=cb)
    cb.save(tmp_path / "curriculum.pt")
    resumed = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5),
                              labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=20, steps_per_iteration=128,
                              seed=123, preset="paper")
    resumed.load(tmp_path / "curriculum.pt")
    model2 = PPO("MultiInputPolicy", make_vec_env(PM2, n_envs=1, wrapper_class=GoalCurriculumWrapper), n_steps=128)
    resumed.init_callback(model2)
    assert resumed.iteration == cb.iteration and len(resumed.buffer) == len(cb.buffer)
    np.testing.assert_array_equal(resumed.goals, cb.goals)
    np.testing.assert_array_equal(resumed.gan.sample(5), cb.gan.sample(5))
    for a, b in zip(resumed.gan.discriminator.parameters(), cb.gan.discriminator.parameters()):
        assert th.equal(a, b)
    assert resumed.gan.generator_optimizer.state_dict()["state"].keys() == cb.gan.generator_optimizer.state_dict()[
        "state"].keys()
    with pytest.raises(ValueError, match="saved curriculum"):
        other = GoalGANCallback(method="uniform", preset="paper")
        other.load(tmp_path / "curriculum.pt")
        other.init_callback(model2)


def test_saving_the_curriculum_leaves_the_envs_episode_records_alone():
    """state_dict() reads the episodes not yet labelled; it must not take them from the envs (a save in the middle
    of an iteration would otherwise change what that iteration labels)."""
    env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=64, seed=0)
    cb = GoalGANCallback(method="uniform", n_goals=10, steps_per_iteration=10_000, seed=0, preset="paper")
    model.learn(640, callback=cb)  # no outer iteration yet: every finished episode is still unlabelled
    pending = sum(len(r["goal_id"]) for r in env.env_method("episode_records"))
    assert pending > 0
    first, second = cb.state_dict(), cb.state_dict()
    assert sum(len(r["goal_id"]) for r in first["episode_records"]) == pending
    assert sum(len(r["goal_id"]) for r in second["episode_records"]) == pending
    assert sum(len(r["goal_id"]) for r in env.env_method("episode_records")) == pending


def test_tiny_curriculum_raises_coverage():
    """Goal GAN with PPO on the 2-D point mass: coverage of the feasible grid rises from near zero."""
    run = run_curriculum(
        PM2, method="goalgan", learner="ppo", seed=0, total_env_steps=40_000, eval_every=40_000,
        callback_kwargs=dict(method=dict(name="goalgan", gan_iterations=100, init_gan_iterations=200, init_episodes=5),
                             labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=50, steps_per_iteration=4096,
                             preset="paper"),
        learner_kwargs=dict(n_steps=1024, batch_size=256),
    )
    before, after = run.rows[0]["coverage"], run.rows[-1]["coverage"]
    assert before < 0.2
    assert after > before + 0.3
    assert run.curriculum_env_steps > 0 and run.rows[-1]["env_steps"] >= 40_000
    summary = run.summary()
    history = summary["label_history"]
    assert len(history) == run.callback.iteration > 0
    assert all(abs(h["goid"] + h["too_easy"] + h["too_hard"] - 1.0) < 1e-6 for h in history)
    cmap = summary["final_coverage_map"]
    assert len(cmap["goals"]) == len(cmap["success"]) and np.isclose(np.mean(cmap["success"]), after)


ROBOTICS_ENVS = [
    ("PointMaze_UMaze-v3", dict(continuing_task=False), dict(start_cell="first_free")),
    ("PointMaze_Medium-v3", dict(continuing_task=False), {}),
    ("AntMaze_UMaze-v5", dict(continuing_task=False), dict(start_cell="first_free")),
    ("FetchReach-v4", {}, {}),
    ("FetchPickAndPlace-v4", {}, {}),
]


@pytest.mark.parametrize("env_id,env_kwargs,adapter_kwargs", ROBOTICS_ENVS)
def test_wrapper_resets_to_pushed_goal_on_robotics_envs(env_id, env_kwargs, adapter_kwargs):
    import gymnasium_robotics
    from gymnasium.utils.env_checker import check_env as gym_check_env

    gym.register_envs(gymnasium_robotics)
    env = GoalCurriculumWrapper(gym.make(env_id, **env_kwargs), adapter_kwargs=adapter_kwargs)
    rng = np.random.default_rng(0)
    goals = env.adapter.sample_feasible(rng, 5)
    env.set_goals(goals)
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        assert any(np.allclose(obs["desired_goal"], g, atol=1e-6) for g in goals)
        obs, *_ = env.step(env.action_space.sample())
        assert any(np.allclose(obs["desired_goal"], g, atol=1e-6) for g in goals)  # the goal stays put
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False, skip_render_check=True)


def test_curriculum_logs_its_keys_with_progress_bar(tmp_path):
    from stable_baselines3.common.logger import configure

    env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=128, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=20, steps_per_iteration=128, seed=0,
                         preset="paper")
    plot_cb = GoalSpacePlotCallback(tmp_path / "goals")
    model.learn(512, callback=[cb, plot_cb], progress_bar=True)  # found through the progress bar's nested list
    assert len(list((tmp_path / "goals").glob("goals_*.png"))) == cb.iteration >= 2
    assert cb.iteration_listeners == ()  # removed at the end of training
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("goid_fraction", "buffer_size", "gan_d_loss", "gan_g_loss", "n_goals", "total_env_steps",
                "too_easy_fraction", "too_hard_fraction"):
        assert f"curriculum/{key}" in header
    rows = [dict(zip(header, line.split(","))) for line in (tmp_path / "progress.csv").read_text().splitlines()[1:]]
    shares = [sum(float(r[f"curriculum/{k}_fraction"]) for k in ("goid", "too_easy", "too_hard"))
              for r in rows if r.get("curriculum/goid_fraction")]
    assert shares and np.allclose(shares, 1.0)  # the three difficulty classes partition the labelled goals


def test_seeded_curricula_are_identical():
    def goals_after_training(seed):
        env = make_vec_env(PM2, n_envs=1, seed=seed, wrapper_class=GoalCurriculumWrapper)
        model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=128, seed=seed)
        cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                             labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=20, steps_per_iteration=128,
                             seed=seed, preset="paper")
        model.learn(384, callback=cb)
        return cb.goals

    np.testing.assert_array_equal(goals_after_training(3), goals_after_training(3))


@pytest.mark.parametrize("learner", ["sac_her", "td3_her", "trpo"])
def test_curriculum_with_off_policy_her_and_trpo(learner):
    from sb3_contrib import TRPO
    from stable_baselines3 import SAC, TD3, HerReplayBuffer

    env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    if learner == "trpo":
        model = TRPO("MultiInputPolicy", env, n_steps=128, batch_size=128, seed=0)
    else:
        cls = SAC if learner == "sac_her" else TD3
        # learning_starts must exceed n_envs x episode length so HER has finished episodes to relabel.
        model = cls("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=300,
                    batch_size=64, policy_kwargs=dict(net_arch=[32, 32]), seed=0)
    cb = GoalGANCallback(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                         labeler={"name": "both", "n_rollouts": 1}, n_goals=20, steps_per_iteration=200, seed=0,
                         preset="paper")
    model.learn(800, callback=cb)
    assert cb.iteration >= 2
    pushed = env.get_attr("goals")[0]
    assert pushed.shape == (20, 2)
    if learner != "trpo":  # HER relabels through the wrapper's compute_reward
        batch = model.replay_buffer.sample(32)
        assert batch.rewards.shape == (32, 1)


def test_outer_iterations_keep_their_clock_across_learn_calls():
    env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = PPO("MultiInputPolicy", env, n_steps=100, batch_size=100, seed=0)
    cb = GoalGANCallback(method="uniform", n_goals=10, steps_per_iteration=200, seed=0, preset="paper")
    for _ in range(3):  # 3 x 300 steps: iterations at 200, 400, 600 and 800
        model.learn(300, callback=cb, reset_num_timesteps=False)
    assert cb.iteration == 4


class _Interrupt(Exception):
    pass


def test_interrupted_run_resumes_from_its_checkpoint(tmp_path):
    """A run stopped after an evaluation resumes from the checkpoint saved at the one before: learner, replay
    buffer, curriculum and rows carry on (nothing retrained from scratch, no row repeated), and the checkpoint is
    removed once the run ends."""
    csv_path, ckpt = tmp_path / "job.csv", tmp_path / "ckpt"
    kwargs = dict(
        method="goalgan", learner="sac_her", seed=0, total_env_steps=3_000, eval_every=1_000,
        # The first outer iteration (at 1,500 learner steps) comes after the first checkpoint: the checkpoint must
        # carry the episode outcomes not yet labelled.
        callback_kwargs=dict(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                             labeler={"name": "both", "n_rollouts": 1}, n_goals=20, steps_per_iteration=1_500,
                             preset="paper"),
        learner_kwargs=dict(learning_starts=300, batch_size=64, policy_kwargs=dict(net_arch=[32, 32])),
        csv_path=str(csv_path), checkpoint_dir=str(ckpt),
    )
    seen = []

    def stop_at_second_evaluation(run, model, callback):
        seen.append((model.num_timesteps, callback.iteration))
        if len(seen) == 2:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        run_curriculum(PM2, on_eval=stop_at_second_evaluation, **kwargs)
    saved_steps, saved_iteration = seen[0]
    saved = th.load(os.path.join(TrainingCheckpoint(str(ckpt)).latest(), "callback.pt"), weights_only=True)
    assert saved["iteration"] == saved_iteration == 0 and saved["last_iteration_step"] == 0
    assert sum(len(r["goal_id"]) for r in saved["episode_records"]) > 0  # finished, not yet labelled episodes
    assert len(csv_path.read_text().splitlines()) == 1 + 3  # header, 0, first and (unsaved) second evaluation

    run = run_curriculum(PM2, **kwargs)
    assert run.resumed == 1 and not ckpt.exists()
    steps = [r["env_steps"] for r in run.rows]
    assert steps[0] == 0 and steps == sorted(set(steps)) and steps[-1] >= 3_000
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 1 + len(run.rows) and lines[2].split(",")[3] == str(steps[1])
    # The replay buffer holds every learner step of both sessions: the resumed run did not start from scratch.
    assert run.model.num_timesteps > saved_steps and run.model.replay_buffer.pos == run.model.num_timesteps
    assert run.callback.iteration >= 1 and run.callback._carried_records == []
    assert run.summary()["resumed_from_checkpoint"] == 1


def test_finished_run_with_kept_checkpoint_extends(tmp_path):
    """``keep_checkpoint=True``: a finished run keeps its last state; the same budget trains no further, a larger
    one carries on from where it ended (same replay buffer, rows continued)."""
    csv_path, ckpt = tmp_path / "job.csv", tmp_path / "ckpt"
    kwargs = dict(
        method="goalgan", learner="sac_her", seed=0, eval_every=1_000,
        callback_kwargs=dict(method=dict(name="goalgan", gan_iterations=5, init_gan_iterations=5, init_episodes=1),
                             labeler="episodes", n_goals=10, steps_per_iteration=1_000, preset="paper"),
        learner_kwargs=dict(learning_starts=300, batch_size=32, policy_kwargs=dict(net_arch=[16, 16])),
        csv_path=str(csv_path), checkpoint_dir=str(ckpt), keep_checkpoint=True,
    )
    first = run_curriculum(PM2, total_env_steps=1_500, **kwargs)
    assert TrainingCheckpoint(str(ckpt)).exists()
    ended_at = first.model.num_timesteps

    again = run_curriculum(PM2, total_env_steps=1_500, **kwargs)
    assert again.rows == first.rows and again.model.num_timesteps == ended_at

    longer = run_curriculum(PM2, total_env_steps=3_000, **kwargs)
    steps = [r["env_steps"] for r in longer.rows]
    assert steps[: len(first.rows)] == [r["env_steps"] for r in first.rows]
    assert steps == sorted(set(steps)) and steps[-1] >= 3_000 and len(steps) > len(first.rows)
    assert longer.model.num_timesteps > ended_at and longer.model.replay_buffer.pos == longer.model.num_timesteps
    # The call that trained no further saved nothing, so the counter on disk counts the extension alone.
    assert longer.resumed == 1 and len(csv_path.read_text().splitlines()) == 1 + len(steps)
