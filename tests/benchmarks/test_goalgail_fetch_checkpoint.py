"""TrainingCheckpoint on a goalgail_fetch.py job: restores model, replay buffer, VecNormalize and RNG states."""

from __future__ import annotations

import importlib.util
import os
import sys

import numpy as np
import torch as th

from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.demos.record import record_demonstrations
from sb3_goalgan.goalgail import GoalGAIL

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _load_script():
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    try:
        path = os.path.join(ROOT, "benchmarks", "goalgail_fetch.py")
        spec = importlib.util.spec_from_file_location("goalgail_fetch", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.pop(0)
    return module


def test_checkpoint_round_trip(tmp_path):
    bench = _load_script()
    env_id = "FetchReach-v4"
    demos = record_demonstrations(env_id, 2, seed=1)
    venv = bench.make_env(env_id, 1, seed=0, normalize=True)
    model = bench.make_model("goalgail", venv, demos, seed=0, algo_kwargs=dict(buffer_size=1_000, learning_starts=50))
    model.learn(200, reset_num_timesteps=False)
    ckpt = TrainingCheckpoint(str(tmp_path / "job"))
    assert not ckpt.exists()
    ckpt.save(model, dict(history=[[0, 0.0], [200, 0.5]], resumed=0), venv=venv)
    assert ckpt.exists()
    expected_noise = th.rand(3), np.random.rand(3)

    fresh = bench.make_env(env_id, 1, seed=0, normalize=True)
    loaded, loaded_env, meta = ckpt.load(GoalGAIL, fresh)
    # RNG states are the saved ones, not the job seed that SB3's load re-applies.
    assert th.equal(th.rand(3), expected_noise[0]) and np.array_equal(np.random.rand(3), expected_noise[1])
    assert meta["history"] == [[0, 0.0], [200, 0.5]]
    assert loaded.num_timesteps == 200 and loaded._n_updates == model._n_updates > 0
    assert loaded.replay_buffer.pos == model.replay_buffer.pos == 200
    for key in ("observation", "achieved_goal", "desired_goal"):
        assert np.array_equal(loaded.replay_buffer.observations[key], model.replay_buffer.observations[key])
    assert loaded.replay_buffer.demonstrations.n_transitions == model.replay_buffer.demonstrations.n_transitions > 0
    np.testing.assert_allclose(loaded_env.obs_rms["observation"].mean, venv.obs_rms["observation"].mean)
    for a, b in zip(loaded.discriminator.state_dict().values(), model.discriminator.state_dict().values()):
        assert th.equal(a, b)
    obs = venv.reset()
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    loaded.learn(100, reset_num_timesteps=False)  # resumes: a fresh episode on the new env
    assert loaded.num_timesteps == 300 and loaded.replay_buffer.pos == 300
    ckpt.remove()
    assert not ckpt.exists()
