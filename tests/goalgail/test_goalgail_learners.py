"""goalGAIL's parts on every learner (DDPG, TD3, SAC, TQC): modes, SB3 equivalence, hooks, save / load, no copied
``train``."""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
import pytest
import torch as th
from goalgail_helpers import (
    EP_LEN,
    TINY,
    CountingGoalEnv,
    counting_demos,
    fetch_reach_success_rate,
    record_fetch_reach,
)
from sb3_contrib import TQC
from stable_baselines3 import DDPG, SAC, TD3, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_goalgan.goalgail import DemoHerReplayBuffer, GoalGAIL, GoalGAILMixin, GoalGAILSAC, GoalGAILTD3, GoalGAILTQC
from sb3_goalgan.goalgail.mixin import MODES

th.set_num_threads(1)
LEARNERS: dict[type[GoalGAILMixin], type[OffPolicyAlgorithm]] = {
    GoalGAIL: DDPG,
    GoalGAILTD3: TD3,
    GoalGAILSAC: SAC,
    GoalGAILTQC: TQC,
}
CLASSES = list(LEARNERS)


def _venv() -> DummyVecEnv:
    return DummyVecEnv([lambda: CountingGoalEnv(EP_LEN)])


def _model(cls: type[GoalGAILMixin], mode: str = "goalgail", venv: DummyVecEnv | None = None, **kwargs: Any):
    demos = None if mode == "her" else counting_demos()
    return cls("MultiInputPolicy", venv or _venv(), demonstrations=demos, mode=mode, **{**TINY, **kwargs})


# --------------------------------------------------------------------------------- 1. every learner, every mode
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_learn_every_learner_every_mode(cls: type[GoalGAILMixin], mode: str) -> None:
    model = _model(cls, mode).learn(40)
    logged = model.logger.name_to_value
    assert model.num_timesteps == 40 and np.isfinite(logged["train/critic_loss"])
    assert isinstance(model.replay_buffer, DemoHerReplayBuffer)
    disc_keys = ("disc_loss", "disc_acc_expert", "disc_acc_gen", "disc_entropy", "gail_reward_mean", "gail_weight")
    if mode in ("goalgail", "gail"):
        assert model.discriminator is not None
        for key in disc_keys:
            assert np.isfinite(logged[f"train/{key}"]), key
    else:
        assert model.discriminator is None and not any(f"train/{key}" in logged for key in disc_keys)
    assert ("train/bc_loss" in logged) == (mode == "her_bc")
    assert model.replay_buffer.her_ratio == (0.0 if mode == "gail" else 0.8)
    assert model.replay_buffer.n_demo_samples == (0 if mode == "her" else 4)
    # the learner's own train is asked for (and gets) agent + demo rows: TQC reshapes with that batch size
    assert len(model.replay_buffer.sample(model.batch_size + model.n_demo_rows).actions) == 8 + model.n_demo_rows
    assert (model.replay_buffer.sample_hook is None) == (mode == "her")


@pytest.mark.parametrize("cls", [GoalGAILTD3, GoalGAILSAC, GoalGAILTQC], ids=lambda c: c.__name__)
def test_her_mode_equals_the_sb3_learner_with_her(cls: type[GoalGAILMixin]) -> None:
    # (DDPG: test_goalgail_algorithm.py::test_her_mode_equals_sb3_ddpg_her on FetchReach)
    kwargs = dict(learning_starts=10, batch_size=8, policy_kwargs=dict(net_arch=[8], optimizer_kwargs={}), seed=3)
    kwargs.update(device="cpu", train_freq=(1, "episode"), gradient_steps=3)
    sb3 = LEARNERS[cls]("MultiInputPolicy", _venv(), replay_buffer_class=HerReplayBuffer, **kwargs).learn(40)
    ours = cls("MultiInputPolicy", _venv(), mode="her", **kwargs).learn(40)
    for (name, a), (_, b) in zip(sb3.policy.state_dict().items(), ours.policy.state_dict().items()):
        assert th.equal(a, b), name


# ---------------------------------------------------------------------------------- 2. no copy of SB3's train
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_no_learner_copies_a_train_loop(cls: type[GoalGAILMixin]) -> None:
    assert "train" not in cls.__dict__ and cls.train is GoalGAILMixin.train
    source = inspect.getsource(GoalGAILMixin.train)
    for body in ("critic_loss", "actor_loss", "target_q", "polyak_update", "replay_buffer.sample(", "backward"):
        assert body not in source, body
    assert "super().train(" in source
    # the step after the mixin's train in the MRO is the SB3 learner's own loop
    mro = cls.__mro__
    assert next(k for k in mro[mro.index(GoalGAILMixin) + 1 :] if "train" in k.__dict__) in (TD3, SAC, TQC)


# --------------------------------------------------------------------------------- 3. constructor conventions
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_constructor_in_sb3_order_and_only_the_policy_that_works(cls: type[GoalGAILMixin]) -> None:
    params = list(inspect.signature(cls.__init__).parameters.values())
    assert [p.name for p in params[:3]] == ["self", "policy", "env"] and params[3].kind is params[3].VAR_POSITIONAL
    assert all(p.kind is p.KEYWORD_ONLY for p in params[4:-1]) and params[-1].kind is params[-1].VAR_KEYWORD
    # SB3's own arguments, positionally in the learner's order: learning_rate, buffer_size
    tiny = {key: value for key, value in TINY.items() if key != "buffer_size"}
    model = cls("MultiInputPolicy", _venv(), 3e-4, 150, demonstrations=counting_demos(), **tiny)
    assert model.learning_rate == 3e-4 and model.replay_buffer.buffer_size == 150
    assert list(cls.policy_aliases) == ["MultiInputPolicy"]
    assert cls.policy_aliases["MultiInputPolicy"] is LEARNERS[cls].policy_aliases["MultiInputPolicy"]
    with pytest.raises(ValueError, match="needs a goal env"):
        cls("MlpPolicy", _venv(), demonstrations=counting_demos(), **TINY)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_mode_does_not_override_what_the_user_passed(cls: type[GoalGAILMixin]) -> None:
    policy_kwargs = dict(net_arch=[8], optimizer_kwargs={"eps": 1e-5})
    model = _model(cls, "her", replay_buffer_class=HerReplayBuffer, policy_kwargs=policy_kwargs)
    assert type(model.replay_buffer) is HerReplayBuffer
    assert model.actor.optimizer.defaults["eps"] == 1e-5 and not model.actor.optimizer.defaults["fused"]
    assert _model(cls, "gail", replay_buffer_kwargs=dict(n_sampled_goal=0)).replay_buffer.her_ratio == 0.0
    with pytest.raises(ValueError, match="n_sampled_goal"):
        _model(cls, "gail", replay_buffer_kwargs=dict(n_sampled_goal=2))
    model = _model(cls, "goalgail", replay_buffer_kwargs=dict(n_sampled_goal=2), batch_size=16, gamma=0.9)
    assert model.replay_buffer.her_ratio == pytest.approx(2 / 3) and model.batch_size == 16 and model.gamma == 0.9


# ----------------------------------------------------------------------------------------- 4. the sample hook
@pytest.mark.parametrize("combine", ["add", "mix"])
@pytest.mark.parametrize("cls", [GoalGAIL, GoalGAILSAC], ids=lambda c: c.__name__)
def test_reward_hook_changes_only_the_rewards(cls: type[GoalGAILMixin], combine: str) -> None:
    venv = _venv()
    model = _model(cls, "goalgail", venv, gail_reward_combine=combine, anneal_every=10).learn(30)
    model.num_timesteps = 25  # epoch 2: delta = 0.9 ** 2
    delta = 0.9**2
    assert model.current_gail_weight() == pytest.approx(delta)
    buffer = model.replay_buffer
    n = model.batch_size + model.n_demo_rows
    np.random.seed(0)
    buffer.sample_hook = None
    plain = buffer.sample(n)
    model._connect_buffer()
    np.random.seed(0)
    hooked = buffer.sample(n)
    for key in plain.observations:
        assert th.equal(plain.observations[key], hooked.observations[key])
        assert th.equal(plain.next_observations[key], hooked.next_observations[key])
    assert th.equal(plain.actions, hooked.actions) and th.equal(plain.dones, hooked.dones)
    # the env rewards are those of the (relabelled) goals, in agent and demo rows alike
    env_reward = venv.envs[0].unwrapped.compute_reward(
        plain.next_observations["achieved_goal"].numpy(), plain.observations["desired_goal"].numpy(), {}
    )
    np.testing.assert_array_equal(plain.rewards.numpy().ravel(), env_reward)
    ids = plain.observations["observation"][:, 0].numpy()
    assert (ids[-4:] >= 1000).all() and (ids[:-4] < 1000).all()  # 4 demo rows, last
    relabelled = plain.observations["desired_goal"][:, 0].numpy() != -1
    assert relabelled[:-4].any() and relabelled[-4:].any()
    disc = model.discriminator_reward(plain)
    assert disc.shape == plain.rewards.shape and not th.allclose(disc, th.zeros_like(disc))
    expected = plain.rewards + delta * disc if combine == "add" else (1 - delta) * plain.rewards + delta * disc
    assert th.allclose(hooked.rewards, expected)


def _grad(p: th.Tensor) -> th.Tensor:
    return th.zeros_like(p) if p.grad is None else p.grad.clone()  # (SAC / TQC: log_std gets none from BC)


@pytest.mark.parametrize("cls", [GoalGAIL, GoalGAILTQC], ids=lambda c: c.__name__)
def test_bc_hook_adds_the_gradient_of_the_summed_loss(cls: type[GoalGAILMixin]) -> None:
    # (without the Q-filter, which may reject every demo row of a tiny run; it is checked at the end)
    model = _model(cls, "her_bc", bc_weight=0.7, bc_q_filter=False).learn(30)
    buffer = model.replay_buffer
    np.random.seed(1)
    batch = buffer.sample(model.batch_size + model.n_demo_rows)
    assert th.equal(model._pending_demo[1], batch.actions[-4:])  # the demo rows of this batch
    # the rewards are the env's: no discriminator in her_bc
    np.random.seed(1)
    buffer.sample_hook = None
    assert th.equal(buffer.sample(model.batch_size + model.n_demo_rows).rewards, batch.rewards)
    model._connect_buffer()

    def actor_loss() -> th.Tensor:  # any actor loss of the learner: the hook must add BC to its gradient
        return -model._bc_q_values(batch.observations, model._bc_actions(batch.observations)).mean()

    params = list(model.actor.parameters())
    captured: list[th.Tensor] = []
    params = [p for p in params if p.requires_grad]
    handle = model.actor.optimizer.register_step_pre_hook(lambda *_: captured.extend(_grad(p) for p in params))
    state = [p.detach().clone() for p in params]
    model.actor.optimizer.zero_grad()
    actor_loss().backward()
    model.actor.optimizer.step()  # runs the BC pre-hook, then the capturing one
    handle.remove()
    with th.no_grad():
        for p, saved in zip(params, state):
            p.copy_(saved)
    model.actor.optimizer.zero_grad()
    demo_obs = {key: value[-4:] for key, value in batch.observations.items()}
    bc, accepted = model.bc_loss(demo_obs, batch.actions[-4:])
    (actor_loss() + 0.7 * bc).backward()
    assert 0.0 <= accepted <= 1.0 and bc.item() > 0
    assert len(captured) == len(params) and any(g.abs().sum() > 0 for g in captured)
    for got, p in zip(captured, params):
        assert th.allclose(got, _grad(p), atol=1e-6)
    assert model._pending_demo is None
    # the Q-filter keeps the rows with Q(s, a_demo) > Q(s, pi(s)) (Nair et al. 2018)
    model.bc_q_filter = True
    with th.no_grad():
        pi = model._bc_actions(demo_obs)
        keep = model._bc_q_values(demo_obs, batch.actions[-4:]) > model._bc_q_values(demo_obs, pi)
        filtered, share = model.bc_loss(demo_obs, batch.actions[-4:])
    assert share == keep.float().mean().item()
    assert th.allclose(filtered, (((pi - batch.actions[-4:]) ** 2).sum(-1, keepdim=True) * keep).sum() / 4)


def test_discriminator_updates_run_before_the_learners_steps_at_their_frequency() -> None:
    model = _model(GoalGAILSAC, "goalgail", disc_train_freq=2, n_disc_updates=3).learn(12)
    calls: list[tuple[str, int]] = []
    train_disc, sample = model._train_discriminator, model.replay_buffer.sample

    def counting_disc(n_updates: int) -> dict[str, float]:
        calls.append(("disc", n_updates))
        return train_disc(n_updates)

    def counting_sample(*args: Any, **kwargs: Any) -> Any:
        calls.append(("sample", 0))
        return sample(*args, **kwargs)

    model._train_discriminator = counting_disc  # type: ignore[method-assign]
    model.replay_buffer.sample = counting_sample  # type: ignore[method-assign]
    start = model._n_updates
    model.train(5, 8)
    n_triggers = (start + 5) // 2 - start // 2
    assert calls == [("disc", 3)] * n_triggers + [("sample", 0)] * 5 and model._n_updates == start + 5


# ---------------------------------------------------------------------------------------------- 5. save / load
def _state_dicts(model: GoalGAILMixin) -> dict[str, Any]:
    names, variables = model._get_torch_save_params()
    states = {}
    for name in names:
        obj = model
        for part in name.split("."):
            obj = getattr(obj, part)
        states[name] = obj.state_dict()
    for name in variables:
        states[name] = getattr(model, name).detach().clone()
    if model.discriminator is not None:
        states["discriminator"] = model.discriminator.state_dict()
        states["discriminator.optimizer"] = model.discriminator.optimizer.state_dict()
    return states


def _assert_same(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, th.Tensor):
        assert th.equal(a, b), where
    else:
        assert a == b, where


@pytest.mark.parametrize("mode", ["goalgail", "her_bc"])
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_save_load_keeps_discriminator_demos_and_learner_parts(cls: type[GoalGAILMixin], mode: str, tmp_path) -> None:
    venv = _venv()
    model = _model(cls, mode, venv, disc_input="s_a_g").learn(30)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = cls.load(path, env=venv, device="cpu")
    assert type(loaded) is cls and loaded.mode == mode and loaded.disc_input == "s_a_g"
    saved, restored = _state_dicts(model), _state_dicts(loaded)
    assert ("discriminator" in saved) == (mode == "goalgail")
    if cls in (GoalGAILSAC, GoalGAILTQC):
        assert "log_ent_coef" in saved and "ent_coef_optimizer" in saved
    _assert_same(saved, restored)
    for key in ("observation", "achieved_goal", "desired_goal", "actions"):
        np.testing.assert_array_equal(getattr(model.demonstrations, key), getattr(loaded.demonstrations, key))
    assert loaded.replay_buffer.n_demo_samples == 4 and loaded.replay_buffer.sample_hook is not None
    obs = venv.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    loaded.learn(20)  # (a fresh buffer: from step 0, as SB3's load)
    assert ("train/bc_loss" in loaded.logger.name_to_value) == (mode == "her_bc")
    # the replay buffer round trip reconnects the hook (it is not pickled)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    assert loaded.replay_buffer.sample_hook == loaded._on_sample and loaded.replay_buffer.batch_size_includes_demos
    others = [c for c in CLASSES if c.policy_aliases["MultiInputPolicy"] is not cls.policy_aliases["MultiInputPolicy"]]
    with pytest.raises(ValueError, match=f"not by {others[0].__name__}"):
        others[0].load(path, env=venv, device="cpu")


def _shift_target_critic(model: GoalGAILMixin, by: float) -> Any:
    """Add ``by`` to every value the target critic returns, before any other forward hook (so before the clip)."""

    def shift(module: Any, inputs: Any, output: Any) -> Any:
        return tuple(q + by for q in output) if isinstance(output, tuple) else output + by

    return model.critic_target.register_forward_hook(shift, prepend=True)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_target_q_clip_bounds_the_learners_own_target(cls: type[GoalGAILMixin], tmp_path) -> None:
    venv = _venv()
    model = _model(cls, "goalgail", venv, target_q_clip=(-1.0, 0.0)).learn(30)
    assert 0.0 <= model.logger.name_to_value["train/target_q_clipped"] <= 1.0
    obs = {key: th.as_tensor(value, dtype=th.float32) for key, value in venv.reset().items()}
    actions = th.zeros((1, *venv.action_space.shape))
    for by, bound in ((100.0, 0.0), (-100.0, -1.0)):
        handle = _shift_target_critic(model, by)
        with th.no_grad():
            values = model.critic_target(obs, actions)
        assert all(th.all(q == bound) for q in (values if isinstance(values, tuple) else (values,)))
        # the learner's own train goes through the hook: every target value it bootstrapped from was clamped
        model.train(gradient_steps=2, batch_size=model.batch_size)
        assert model.logger.name_to_value["train/target_q_clipped"] == 1.0
        handle.remove()
    model.save(tmp_path / "model.zip")
    loaded = cls.load(tmp_path / "model.zip", env=venv, device="cpu")
    assert loaded.target_q_clip == (-1.0, 0.0)
    handle = _shift_target_critic(loaded, 100.0)
    with th.no_grad():
        values = loaded.critic_target(obs, actions)
    assert all(th.all(q == 0.0) for q in (values if isinstance(values, tuple) else (values,)))
    # without the option no hook is set: the same shift passes through
    plain = _model(cls, "goalgail", venv)
    _shift_target_critic(plain, 100.0)
    with th.no_grad():
        values = plain.critic_target(obs, actions)
    assert all(th.all(q > 50.0) for q in (values if isinstance(values, tuple) else (values,)))
    for bad, match in (((0.0, -1.0), "low < high"), ((0.0,), r"\(low, high\)"), ((None, float("nan")), "finite")):
        with pytest.raises(ValueError, match=match):
            _model(cls, "goalgail", venv, target_q_clip=bad)


# ---------------------------------------------------------------------------------------------- 6. FetchReach
ENV_ID = "FetchReach-v4"


@pytest.fixture(scope="module")
def fetch_demos():
    return record_fetch_reach(5, seed=1000)


# (learner, mode, env steps, whether the run must reach success >= 0.5). Measured on one shared CPU core, seed 0,
# success over 20 episodes: GoalGAIL her_bc 1500 steps 0.95 (7 s), GoalGAILTD3 1500 steps 0.65 (9 s), GoalGAILSAC
# 1500 steps 0.0 (SAC + HER alone 0.0 too), 3000 steps 1.0 (32 s); GoalGAILTQC (2 critics) 1500 steps 0.0, 3000
# steps 1.0 (57 s): too long for the suite, so its run checks the discriminator part only.
FETCH_RUNS = [
    (GoalGAIL, "her_bc", 1500, True),
    (GoalGAILTD3, "goalgail", 1500, True),
    (GoalGAILSAC, "goalgail", 3000, True),
    (GoalGAILTQC, "goalgail", 800, False),
]


@pytest.mark.slow
@pytest.mark.parametrize("cls, mode, steps, learns", FETCH_RUNS, ids=lambda v: getattr(v, "__name__", str(v)))
def test_learner_learns_fetch_reach_from_five_demos(
    cls: type[GoalGAILMixin], mode: str, steps: int, learns: bool, fetch_demos
) -> None:
    """As test_goalgail_algorithm.py's DDPG goalgail test (VecNormalize, 64 x 64 nets, batch 128 + 32 demos)."""
    venv = VecNormalize(make_vec_env(ENV_ID, n_envs=1, seed=0), norm_reward=False, clip_obs=5.0)
    extra: dict[str, Any] = {}
    if cls in (GoalGAIL, GoalGAILTD3):
        extra["action_noise"] = NormalActionNoise(np.zeros(4), 0.2 * np.ones(4))
    policy_kwargs: dict[str, Any] = dict(net_arch=[64, 64], **(dict(n_critics=2) if cls is GoalGAILTQC else {}))
    model = cls(
        "MultiInputPolicy",
        venv,
        learning_rate=1e-3,
        learning_starts=100,
        batch_size=128,
        tau=0.05,
        gamma=0.98,
        policy_kwargs=policy_kwargs,
        seed=0,
        device="cpu",
        demonstrations=fetch_demos,
        mode=mode,
        demo_batch_size=32,
        discriminator_kwargs=dict(net_arch=(64, 64)),
        **extra,
    )
    before = fetch_reach_success_rate(model, venv)
    model.learn(steps)
    logged = model.logger.name_to_value
    if mode == "goalgail":
        assert logged["train/disc_acc_expert"] > 0.5 and logged["train/disc_acc_gen"] > 0.5
        # the discriminator rates demonstrations above the agent's transitions, so f(D) rewards the expert's
        agent, expert = model.replay_buffer.sample_discriminator(256, 256, env=venv)
        with th.no_grad():
            d_agent = model.discriminator.logits(agent.observations, agent.next_observations, agent.actions)
            d_expert = model.discriminator.logits(expert.observations, expert.next_observations, expert.actions)
        assert d_expert.mean() > d_agent.mean()
    else:
        assert logged["train/bc_loss"] >= 0.0 and 0.0 <= logged["train/bc_q_filter_accept"] <= 1.0
    if learns:
        after = fetch_reach_success_rate(model, venv)
        assert before <= 0.1 and after >= 0.5, (before, after)
