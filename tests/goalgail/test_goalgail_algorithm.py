"""GoalGAIL on FetchReach-v4: every mode learns without error, save/load, determinism, n_envs, callbacks, errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from goalgail_helpers import (
    assert_same_discriminator,
    fetch_reach_action,
    fetch_reach_success_rate,
    record_fetch_reach,
)
from stable_baselines3 import DDPG, HerReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecNormalize

from sb3_goalgan.demos.dataset import DemonstrationError
from sb3_goalgan.goalgail import DemoHerReplayBuffer, GoalGAIL

th.set_num_threads(1)
ENV_ID = "FetchReach-v4"
# Small and fast: the tests check the plumbing, not the final performance.
FAST = dict(
    learning_starts=100,
    batch_size=32,
    demo_batch_size=16,
    buffer_size=2_000,
    train_freq=(1, "episode"),
    gradient_steps=10,
    policy_kwargs=dict(net_arch=[32, 32]),
    discriminator_kwargs=dict(net_arch=(32, 32)),
    device="cpu",
)


@pytest.fixture(scope="module")
def demos():
    return record_fetch_reach(5, seed=1000)


@pytest.mark.parametrize("mode", ["goalgail", "gail", "her", "her_bc"])
def test_learn_every_mode(mode: str, demos) -> None:
    given = None if mode == "her" else demos
    model = GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=given, mode=mode, seed=0, **FAST)
    model.learn(250)
    logged = model.logger.name_to_value
    assert model.num_timesteps == 250 and "train/critic_loss" in logged
    # the last train call's statistics outlive the logger's dump (the benchmarks read them at each evaluation)
    assert model.last_train_stats == {k[len("train/"):]: float(v) for k, v in logged.items() if k.startswith("train/")}
    if mode in ("goalgail", "gail"):
        for key in ("disc_loss", "disc_acc_expert", "disc_acc_gen", "disc_entropy", "gail_reward_mean", "gail_weight"):
            assert np.isfinite(logged[f"train/{key}"]), key
        assert model.discriminator is not None
    else:
        assert model.discriminator is None
    if mode == "gail":
        assert model.replay_buffer.her_ratio == 0.0
    if mode == "her_bc":
        assert "train/bc_loss" in logged
    assert isinstance(model.replay_buffer, DemoHerReplayBuffer)
    assert model.replay_buffer.n_demo_samples == (0 if mode == "her" else 16)


def test_her_mode_equals_sb3_ddpg_her() -> None:
    # optimizer_kwargs={}: SB3's Adam (GoalGAIL's default is the fused one, the same update up to rounding).
    policy_kwargs = dict(net_arch=[32, 32], optimizer_kwargs={})
    kwargs = dict(learning_starts=100, batch_size=32, policy_kwargs=policy_kwargs, seed=3, device="cpu")
    kwargs.update(train_freq=(1, "episode"), gradient_steps=5)
    sb3 = DDPG("MultiInputPolicy", ENV_ID, replay_buffer_class=HerReplayBuffer, **kwargs).learn(200)
    ours = GoalGAIL("MultiInputPolicy", ENV_ID, mode="her", **kwargs).learn(200)
    for (name, a), (_, b) in zip(sb3.policy.state_dict().items(), ours.policy.state_dict().items()):
        assert th.equal(a, b), name


def test_default_optimizers_are_fused(demos) -> None:
    model = GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, **FAST)
    optimizers = (model.actor.optimizer, model.critic.optimizer, model.discriminator.optimizer)
    assert all(opt.defaults["fused"] for opt in optimizers)
    sb3_adam = GoalGAIL("MultiInputPolicy", ENV_ID, mode="her", policy_kwargs=dict(optimizer_kwargs={}), device="cpu")
    assert not sb3_adam.actor.optimizer.defaults["fused"]


def _params(model: GoalGAIL) -> list[th.Tensor]:
    tensors = list(model.policy.state_dict().values())
    if model.discriminator is not None:
        tensors += list(model.discriminator.state_dict().values())
    return tensors


def test_seeded_runs_are_identical(demos) -> None:
    runs = [GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, seed=5, **FAST).learn(200) for _ in range(2)]
    for a, b in zip(_params(runs[0]), _params(runs[1])):
        assert th.equal(a, b)


def test_save_load_round_trip(tmp_path, demos) -> None:
    model = GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, disc_input="s_a_g", seed=1, **FAST).learn(200)
    path = tmp_path / "goalgail.zip"
    model.save(path)
    loaded = GoalGAIL.load(path, env=make_vec_env(ENV_ID, n_envs=1), device="cpu")
    assert loaded.mode == "goalgail" and loaded.disc_input == "s_a_g" and loaded.discriminator is not None
    assert loaded.last_train_stats == {} and "disc_acc_gen" in model.last_train_stats  # a diagnostic, not saved
    env = make_vec_env(ENV_ID, n_envs=1, seed=9)
    obs = env.reset()
    for _ in range(5):
        a1, _ = model.predict(obs, deterministic=True)
        a2, _ = loaded.predict(obs, deterministic=True)
        np.testing.assert_array_equal(a1, a2)
        obs, *_ = env.step(a1)
    assert_same_discriminator(model, loaded, model.replay_buffer.sample_discriminator(16, 16))
    # the loaded model has its demonstrations back and keeps training
    assert loaded.replay_buffer.n_demo_samples == 16
    loaded.learn(150)


# The eval env's dense reward (-distance to the goal each step), so that a return depends on the policy and the
# goals: with the sparse reward an untrained policy's returns are all -50 whatever it does.
DENSE = dict(reward_type="dense")


class _ReplayEvaluation(BaseCallback):
    """After each evaluation of its EvalCallback: ``evaluate_policy`` of the model as it is at that moment, on a
    fresh dense-reward eval env seeded with ``seed``."""

    def __init__(self, seed: int) -> None:
        super().__init__()
        self.seed = seed
        self.replays: list[tuple[int, list[float], list[int]]] = []

    def _on_step(self) -> bool:
        eval_env = make_vec_env(ENV_ID, n_envs=1, seed=self.seed, env_kwargs=DENSE)
        rewards, lengths = evaluate_policy(self.model, eval_env, n_eval_episodes=2, deterministic=True,
                                           return_episode_rewards=True)
        self.replays.append((self.num_timesteps, list(rewards), list(lengths)))
        return True


def test_n_envs_eval_callback_progress_bar(tmp_path, demos) -> None:
    env = make_vec_env(ENV_ID, n_envs=2, seed=0)
    kwargs = {**FAST, "train_freq": 10}
    model = GoalGAIL("MultiInputPolicy", env, demonstrations=demos, seed=0, **kwargs)
    same_seed, other_seed = _ReplayEvaluation(seed=7), _ReplayEvaluation(seed=8)
    eval_cb = EvalCallback(make_vec_env(ENV_ID, n_envs=1, seed=7, env_kwargs=DENSE), eval_freq=100,
                           n_eval_episodes=2, log_path=str(tmp_path),
                           callback_after_eval=CallbackList([same_seed, other_seed]))
    model.learn(300, callback=eval_cb, progress_bar=True)
    assert model.num_timesteps == 300
    # eval_freq counts callback calls: with 2 envs one evaluation, after 100 calls = 200 env steps
    assert eval_cb.evaluations_timesteps == [200]
    results, lengths = np.asarray(eval_cb.evaluations_results), np.asarray(eval_cb.evaluations_length)
    assert results.shape == lengths.shape == (1, 2)  # n_eval_episodes episodes were run
    np.testing.assert_array_equal(lengths, 50)  # FetchReach's time limit (it never terminates)
    assert np.all((results > -50) & (results < 0))  # 50 steps of -distance, a distance below 1 m
    assert np.asarray(eval_cb.evaluations_successes).shape == (1, 2)
    assert eval_cb.last_mean_reward == pytest.approx(results[-1].mean())
    # exactly what evaluate_policy gives for that model on an env seeded alike, and not on another seed's goals
    assert [step for step, _, _ in same_seed.replays] == [200]
    np.testing.assert_array_equal(results[0], same_seed.replays[0][1])
    np.testing.assert_array_equal(lengths[0], same_seed.replays[0][2])
    assert not np.array_equal(results[0], other_seed.replays[0][1])
    saved = np.load(tmp_path / "evaluations.npz")
    np.testing.assert_array_equal(saved["timesteps"], [200])
    np.testing.assert_array_equal(saved["results"], results)


def test_demonstrations_from_path_and_buffer_kwargs(tmp_path, demos) -> None:
    path = tmp_path / "demos.npz"
    demos.save(path)
    model = GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=str(path), seed=0, **FAST)
    assert model.demonstrations.n_episodes == 5
    model = GoalGAIL(
        "MultiInputPolicy", ENV_ID, replay_buffer_kwargs=dict(demonstrations=demos, n_sampled_goal=2), seed=0, **FAST
    )
    assert model.replay_buffer.demonstrations is demos and "demonstrations" not in model.replay_buffer_kwargs
    assert model.replay_buffer.her_ratio == pytest.approx(2 / 3)


def test_gail_weight_schedules(demos) -> None:
    model = GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, anneal_every=100, seed=0, **FAST)
    model.num_timesteps = 250
    assert model.current_gail_weight() == pytest.approx(0.9**2)
    model.gail_weight_schedule, model.gail_weight_anneal_epochs = "linear", 4
    assert model.current_gail_weight() == pytest.approx(0.5)
    model.gail_weight_schedule = "constant"
    assert model.current_gail_weight() == 1.0
    model.gail_weight_schedule = lambda epoch: 0.1 * epoch
    assert model.current_gail_weight() == pytest.approx(0.2)
    env_r, disc_r = th.full((3, 1), -1.0), th.full((3, 1), -0.5)
    assert model.gail_reward_combine == "add"  # the default (measured on FetchReach, see GoalGAIL's docstring)
    assert th.allclose(model._combine_rewards(env_r, disc_r, 0.25), th.full((3, 1), -1.125))
    model.gail_reward_combine = "mix"
    assert th.allclose(model._combine_rewards(env_r, disc_r, 0.25), th.full((3, 1), -0.875))


def test_bad_inputs(demos) -> None:
    with pytest.raises(ValueError, match="unknown mode"):
        GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, mode="bc")
    for mode in ("goalgail", "gail", "her_bc"):
        with pytest.raises(ValueError, match="needs demonstrations"):
            GoalGAIL("MultiInputPolicy", ENV_ID, mode=mode, **FAST)
    state_only = record_fetch_reach(1, with_actions=False)
    with pytest.raises(ValueError, match="state-only"):
        GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=state_only, mode="her_bc", **FAST)
    with pytest.raises(ValueError, match="s_a_g"):
        GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=state_only, disc_input="s_a_g", **FAST)
    with pytest.raises(ValueError, match="unknown gail_reward_kind"):
        GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, gail_reward_kind="exp")
    with pytest.raises(ValueError, match="twice"):
        GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, replay_buffer_kwargs=dict(demonstrations=demos))
    with pytest.raises(ValueError, match="n_sampled_goal"):
        GoalGAIL(
            "MultiInputPolicy", ENV_ID, demonstrations=demos, mode="gail", replay_buffer_kwargs=dict(n_sampled_goal=4)
        )
    with pytest.raises(DemonstrationError, match="do not match"):
        GoalGAIL("MultiInputPolicy", "FetchPush-v4", demonstrations=demos, **FAST)
    with pytest.raises(TypeError, match="demonstrations must be"):
        GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=42)
    with pytest.raises(ValueError, match="goal env"):
        GoalGAIL("MlpPolicy", "Pendulum-v1", mode="her")
    with pytest.warns(UserWarning, match="ignored"):
        GoalGAIL("MultiInputPolicy", ENV_ID, demonstrations=demos, mode="her", **FAST)


def test_expert_helper_solves_fetch_reach(demos) -> None:
    assert demos.success.all()
    assert fetch_reach_action({"desired_goal": np.ones(3), "observation": np.zeros(10)}).shape == (4,)


@pytest.mark.slow
def test_goalgail_learns_fetch_reach_from_five_demos(demos) -> None:
    """1500 env steps (~20 s on one core): success from ~0 to >= 0.5 (observed: 1.0).

    The observations go through VecNormalize (as HER's normaliser in the original): the buffer stores raw
    observations and normalises them at sample time, demos included (the ``_normalize_obs`` path).
    """
    venv = VecNormalize(make_vec_env(ENV_ID, n_envs=1, seed=0), norm_reward=False, clip_obs=5.0)
    model = GoalGAIL(
        "MultiInputPolicy",
        venv,
        demonstrations=demos,
        gail_reward_combine="add",
        learning_starts=100,
        batch_size=128,
        demo_batch_size=32,
        tau=0.05,
        gamma=0.98,
        policy_kwargs=dict(net_arch=[64, 64]),
        discriminator_kwargs=dict(net_arch=(64, 64)),
        action_noise=NormalActionNoise(np.zeros(4), 0.2 * np.ones(4)),
        seed=0,
        device="cpu",
    )
    before = fetch_reach_success_rate(model, venv)
    model.learn(1500)
    after = fetch_reach_success_rate(model, venv)
    assert before <= 0.1 and after >= 0.5, (before, after)
    assert model.logger.name_to_value["train/disc_acc_expert"] > 0.5
