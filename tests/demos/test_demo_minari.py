"""Loading a local Minari dataset (made here, in a tmp dir: no network)."""

import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

from sb3_goalgan.demos import DemonstrationError, load_minari, make_expert

minari = pytest.importorskip("minari")
EpisodeBuffer = pytest.importorskip("minari.data_collector").EpisodeBuffer

OBS_KEYS = ("observation", "achieved_goal", "desired_goal")


def rollout_buffers(env: gym.Env, n_episodes: int, seed: int = 0) -> tuple[list, list[dict]]:
    """Expert episodes as Minari buffers (as ``DataCollector`` would store them) and as plain arrays."""
    expert = make_expert(env)
    buffers, episodes = [], []
    for i in range(n_episodes):
        obs, info = env.reset(seed=seed + i)
        observations = [obs]
        actions, rewards, terminations, truncations, successes = [], [], [], [], [float(info.get("is_success", 0.0))]
        done = False
        while not done:
            action = expert(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(reward)
            terminations.append(terminated)
            truncations.append(truncated)
            successes.append(float(info["is_success"]))
            done = terminated or truncated
        stacked = {key: np.stack([o[key] for o in observations]) for key in OBS_KEYS}
        buffers.append(
            EpisodeBuffer(
                id=i,
                seed=seed + i,
                observations=stacked,
                actions=np.stack(actions),
                rewards=rewards,
                terminations=terminations,
                truncations=truncations,
                infos={"is_success": np.array(successes)},
            )
        )
        episodes.append({**stacked, "actions": np.stack(actions), "success": bool(successes[-1])})
    return buffers, episodes


@pytest.fixture
def datasets_path(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    return tmp_path


def create(dataset_id: str, buffers: list, env: gym.Env):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # metadata reminders (code_permalink, author...)
        return minari.create_dataset_from_buffers(dataset_id, buffers, env=env, algorithm_name="scripted")


@pytest.fixture
def reach_dataset(datasets_path, make_env):
    env = make_env("FetchReach-v4", max_episode_steps=6)
    buffers, episodes = rollout_buffers(env, 3)
    create("test/reach/expert-v0", buffers, env)
    return env, episodes


def test_load_by_id_and_by_path(reach_dataset, datasets_path):
    env, episodes = reach_dataset
    demos = load_minari("test/reach/expert-v0")
    assert demos.n_episodes == 3
    np.testing.assert_array_equal(demos.episode_lengths, [6, 6, 6])
    for i, episode in enumerate(episodes):
        loaded = demos.episode(i)
        for key in (*OBS_KEYS, "actions"):
            np.testing.assert_allclose(loaded[key], episode[key], rtol=1e-6)
    np.testing.assert_array_equal(demos.success, [ep["success"] for ep in episodes])
    demos.validate(env.observation_space, env.action_space)

    by_path = load_minari(datasets_path / "test" / "reach" / "expert-v0")
    np.testing.assert_array_equal(by_path.observation, demos.observation)
    by_data_path = load_minari(datasets_path / "test" / "reach" / "expert-v0" / "data")
    np.testing.assert_array_equal(by_data_path.actions, demos.actions)


def test_max_episodes_and_state_only(reach_dataset):
    demos = load_minari("test/reach/expert-v0", max_episodes=2, state_only=True)
    assert demos.n_episodes == 2 and demos.actions is None


def test_without_infos_success_is_left_out(datasets_path, make_env):
    env = make_env("FetchReach-v4", max_episode_steps=4)
    buffers, _ = rollout_buffers(env, 2)
    stripped = [
        EpisodeBuffer(
            id=b.id,
            observations=b.observations,
            actions=b.actions,
            rewards=b.rewards,
            terminations=b.terminations,
            truncations=b.truncations,
        )
        for b in buffers
    ]
    create("test/reach/noinfo-v0", stripped, env)
    demos = load_minari("test/reach/noinfo-v0")
    assert demos.success is None and demos.n_episodes == 2


def test_missing_dataset_is_not_downloaded(datasets_path):
    with pytest.raises(FileNotFoundError, match="no local Minari dataset 'test/nothing-v0'"):
        load_minari("test/nothing-v0")


def test_non_goal_dataset_is_rejected(datasets_path, make_env, random_steps):
    env = make_env("Pendulum-v1", max_episode_steps=3)
    observations, actions = random_steps(env, 3, seed=0)
    buffer = EpisodeBuffer(
        id=0,
        observations=np.stack(observations),
        actions=np.stack(actions),
        rewards=[0.0] * 3,
        terminations=[False] * 3,
        truncations=[False, False, True],
    )
    create("test/pendulum-v0", [buffer], env)
    with pytest.raises(DemonstrationError, match="observation"):
        load_minari("test/pendulum-v0")


def test_clear_error_without_minari(monkeypatch):
    monkeypatch.setitem(sys.modules, "minari", None)  # makes `import minari` raise ImportError
    with pytest.raises(ImportError, match="pip install"):
        load_minari("anything-v0")


def test_record_cli_writes_a_minari_dataset(datasets_path, tmp_path):
    """``record --minari-id``: a dataset Minari itself reads, with its metadata, equal to the ``.npz``."""
    from sb3_goalgan.demos import Demonstrations
    from sb3_goalgan.demos.record import main

    out = str(tmp_path / "reach.npz")
    args = ["--env", "FetchReach-v4", "-n", "2", "--max-episode-steps", "5", "--out", out,
            "--minari-id", "test/reach/scripted-v0", "--minari-author", "tester"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari's reminders (author e-mail, code permalink)
        assert main(args) == 0
    dataset = minari.load_dataset("test/reach/scripted-v0")
    assert dataset.total_episodes == 2 and dataset.total_steps == 10
    metadata = dataset.storage.metadata
    assert "scripted expert" in metadata["algorithm_name"] and "FetchReach-v4" in metadata["env_spec"]
    assert dataset.recover_environment().spec.max_episode_steps == 5
    npz = Demonstrations.load(out)
    for i, episode in enumerate(dataset.iterate_episodes()):
        expected = npz.episode(i)
        for key in OBS_KEYS:
            np.testing.assert_array_equal(episode.observations[key], expected[key])
        np.testing.assert_array_equal(episode.actions, expected["actions"])
        assert episode.truncations[-1] and not episode.terminations.any()
    loaded = load_minari("test/reach/scripted-v0")
    np.testing.assert_array_equal(loaded.observation, npz.observation)
    np.testing.assert_array_equal(loaded.success, npz.success)
    assert main(args) == 1  # same id again: refused, naming it
