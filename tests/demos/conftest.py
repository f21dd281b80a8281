import gymnasium as gym
import gymnasium_robotics
import pytest

# Importing registers the envs; registering explicitly documents the dependency for linters.
gym.register_envs(gymnasium_robotics)


@pytest.fixture
def make_env():
    """``make_env(env_id, **kwargs)``; every env made is closed at teardown."""
    envs = []

    def _make(env_id: str, **kwargs) -> gym.Env:
        env = gym.make(env_id, **kwargs)
        envs.append(env)
        return env

    yield _make
    for env in envs:
        env.close()
