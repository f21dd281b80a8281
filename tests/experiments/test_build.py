"""The one builder (sb3_goalgan.experiments.build): what an entry builds, for rl-zoo3's launcher and the harness."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

from sb3_goalgan.experiments import build
from sb3_goalgan.experiments import goalgail as gg
from sb3_goalgan.experiments.config import ZooEntry
from sb3_goalgan.goalgail import DemoHerReplayBuffer

CURRICULUM = {
    "n_timesteps": 1000, "policy": "MultiInputPolicy", "n_envs": 2, "gamma": 0.9,
    "monitor_kwargs": "dict(info_keywords=('is_success',))",
    "env_kwargs": {"continuing_task": False},
    "normalize": "{'norm_obs': True}",
    "replay_buffer_class": "HerReplayBuffer",
    "replay_buffer_kwargs": "dict(n_sampled_goal=4, goal_selection_strategy='future')",
    "policy_kwargs": "dict(net_arch=[8])", "train_freq": [4, "step"], "learning_rate": "lin_1e-3",
    "noise_type": "normal", "noise_std": 0.3,
    "env_wrapper": [{"sb3_goalgan.goalgan.GoalCurriculumWrapper": {"reward_type": "negative_sparse"}}],
    "callback": ["x.Plain", {"sb3_goalgan.zoo.callbacks.GoalGANCallback": {"n_goals": 3}}],
}


def _entry(**hp) -> ZooEntry:
    return ZooEntry("conf.yml", "Env-v0", {**CURRICULUM, **hp})


def test_parts_of_an_entry():
    parts = build.job_parts(_entry(), "sac")
    assert parts.n_envs == 2 and parts.env_kwargs == {"continuing_task": False}
    assert parts.monitor_kwargs == {"info_keywords": ("is_success",)}
    assert parts.normalize_kwargs == {"norm_obs": True, "gamma": 0.9}
    assert parts.noise == ("normal", 0.3)
    learner = parts.learner_kwargs
    assert learner["policy"] == "MultiInputPolicy" and learner["policy_kwargs"] == {"net_arch": [8]}
    assert learner["replay_buffer_kwargs"] == {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
    assert learner["train_freq"] == (4, "step") and learner["learning_rate"] == "lin_1e-3"  # rl-zoo3's schedule
    assert not {"n_timesteps", "n_envs", "normalize", "noise_type", "env_kwargs", "callback"} & set(learner)
    assert parts.constructor_kwargs()["replay_buffer_class"] is HerReplayBuffer
    assert parts.wrapper_kwargs() == {"reward_type": "negative_sparse"}
    assert parts.callback_kwargs(build.CURRICULUM_CALLBACK) == {"n_goals": 3}
    assert parts.callback_kwargs(build.COVERAGE_CALLBACK) is None
    assert parts.callbacks[0] == ("x.Plain", {})


def test_what_rl_zoo3_gets_is_the_parts():
    """The launcher hands rl-zoo3 the builder's values: dicts instead of strings, the buffer class resolved, rl-zoo3's
    own keys (schedules, noise keys) left for it, the normalisation without gamma (rl-zoo3 adds the learner's)."""
    raw = _entry(replay_buffer_class="DemoHerReplayBuffer").hyperparams
    parts = build.job_parts(ZooEntry("conf.yml", "Env-v0", raw), "goalgail")
    hp = parts.zoo_hyperparams(raw)
    assert hp["replay_buffer_class"] is DemoHerReplayBuffer and hp["policy_kwargs"] == {"net_arch": [8]}
    assert hp["replay_buffer_kwargs"] == parts.learner_kwargs["replay_buffer_kwargs"]
    assert hp["monitor_kwargs"] == {"info_keywords": ("is_success",)} and hp["normalize"] == {"norm_obs": True}
    assert hp["train_freq"] == (4, "step") and hp["learning_rate"] == "lin_1e-3" and hp["n_envs"] == 2
    assert (hp["noise_type"], hp["noise_std"]) == ("normal", 0.3) and hp["n_timesteps"] == 1000
    assert hp["callback"] == [{"x.Plain": {}}, {"sb3_goalgan.zoo.callbacks.GoalGANCallback": {"n_goals": 3}}]
    assert raw["policy_kwargs"] == "dict(net_arch=[8])"  # the input is left as read (rl-zoo3 saves it)


def test_expressions_are_left_to_rl_zoo3_and_refused_by_the_harness():
    raw = _entry(policy_kwargs="dict(activation_fn=nn.Tanh)", normalize="dict(norm_obs=bool(1))").hyperparams
    parts = build.job_parts(ZooEntry("conf.yml", "Env-v0", raw), "sac")
    hp = parts.zoo_hyperparams(raw)
    assert hp["policy_kwargs"] == "dict(activation_fn=nn.Tanh)" and hp["normalize"] == raw["normalize"]
    with pytest.raises(ValueError, match=r"conf.yml, entry 'Env-v0': normalize .*not a literal"):
        parts.constructor_kwargs()
    parts = build.job_parts(_entry(policy_kwargs="dict(activation_fn=nn.Tanh)"), "sac")
    with pytest.raises(ValueError, match="policy_kwargs 'dict.activation_fn=nn.Tanh.' is not a literal"):
        parts.constructor_kwargs()


def test_train_freq_per_step_of_the_jobs_env_copies():
    """A job with other env copies than the entry keeps the entry's gradient steps per env step."""
    assert build.job_parts(_entry(), "sac", n_envs=2).learner_kwargs["train_freq"] == (4, "step")
    assert build.job_parts(_entry(), "sac", n_envs=4).learner_kwargs["train_freq"] == (2, "step")
    assert build.job_parts(_entry(train_freq=8, n_envs=1), "sac", n_envs=4).learner_kwargs["train_freq"] == (2, "step")
    assert build.job_parts(_entry(train_freq=8, n_envs=1), "sac").learner_kwargs["train_freq"] == 8  # as given
    assert build.job_parts(_entry(train_freq=[1, "episode"]), "sac", 4).learner_kwargs["train_freq"] == (1, "episode")
    with pytest.raises(ValueError, match="conf.yml, entry 'Env-v0': n_envs=3 must divide"):
        build.job_parts(_entry(), "sac", n_envs=3)


def test_action_noise():
    space = gym.spaces.Box(-1, 1, (3,))
    noise = build.job_parts(_entry(), "sac").action_noise(space)
    assert isinstance(noise, NormalActionNoise) and np.allclose(noise._sigma, 0.3) and noise._mu.shape == (3,)
    ou = build.job_parts(_entry(noise_type="ornstein-uhlenbeck"), "sac").action_noise(space)
    assert isinstance(ou, OrnsteinUhlenbeckActionNoise)
    assert build.job_parts(_entry(noise_type=None), "sac").action_noise(space) is None  # an Optuna trial's "none"
    with pytest.raises(ValueError, match="noise_type 'pink' is not one of"):
        build.job_parts(_entry(noise_type="pink"), "sac")


def test_goalgail_modes_decide_demonstrations_and_agent_relabelling():
    """Whether a method gets demonstrations is its mode's business (``tqc_her`` is mode ``her``, as ``her``), and
    mode ``gail``'s buffer gets none of the config's shared agent-HER keys; both sides see the same."""
    entry = ZooEntry.load("goalgail_tqc.yml", "FetchPickAndPlace-v4")
    for method, settings in gg.METHODS.items():
        algo = gg.METHOD_ALGOS.get(method, "goalgail")
        conf = "goalgail_tqc.yml" if algo == "goalgail_tqc" else "goalgail.yml"
        parts = gg.method_parts(ZooEntry.load(conf, "FetchPickAndPlace-v4"), method, algo=algo)
        assert parts.mode == settings["mode"], method
        assert parts.uses_demonstrations is (settings["mode"] != "her"), method
        buffer = parts.learner_kwargs["replay_buffer_kwargs"]
        assert ("demonstrations" in buffer) is parts.uses_demonstrations, method
        assert ("n_sampled_goal" in buffer) is (settings["mode"] != "gail"), method
    raw = entry.override(learner={"mode": "her"}).hyperparams
    hp = build.job_parts(ZooEntry("c.yml", "E", raw), "goalgail_tqc").zoo_hyperparams(raw)
    assert "demonstrations" not in hp["replay_buffer_kwargs"]  # the launcher neither loads nor records them


@pytest.mark.filterwarnings("error:mode='her' uses no demonstrations")
def test_tqc_her_job_gets_no_demonstrations():
    from sb3_goalgan.demos.record import record_demonstrations

    entry = ZooEntry.load("goalgail_tqc.yml", "FetchPickAndPlace-v4").override(learner={"buffer_size": 1000})
    demos = record_demonstrations(entry.env_id, 1, seed=0)
    venv = gg.make_env(entry, 1, seed=0, algo="goalgail_tqc")
    try:
        model = gg.make_model(entry, "tqc_her", venv, demos, seed=0, algo="goalgail_tqc")
        assert model.mode == "her" and model.demonstrations is None
        assert type(model.replay_buffer) is DemoHerReplayBuffer and model.replay_buffer.n_sampled_goal == 4
    finally:
        venv.close()
