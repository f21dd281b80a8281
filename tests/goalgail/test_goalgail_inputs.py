"""goalGAIL inputs checked where they enter: constructor arguments, demo batch size, goal env, loading, buffer reset."""

from __future__ import annotations

import json
import math
import zipfile
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from goalgail_helpers import EP_LEN, TINY, CountingGoalEnv, assert_same_discriminator, counting_demos
from gymnasium import spaces
from stable_baselines3 import DDPG, SAC, HerReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_goalgan.goalgail import DemoHerReplayBuffer, GoalGAIL
from sb3_goalgan.goalgail.goalgail import DISCRIMINATOR_MEMBER

th.set_num_threads(1)


def _venv(n_envs: int = 1) -> DummyVecEnv:
    return DummyVecEnv([lambda: CountingGoalEnv(EP_LEN) for _ in range(n_envs)])


def _goalgail(venv: DummyVecEnv | None = None, **kwargs: Any) -> GoalGAIL:
    return GoalGAIL("MultiInputPolicy", venv or _venv(), demonstrations=counting_demos(), **{**TINY, **kwargs})


class NoComputeRewardEnv(gym.Env):
    """Dict observations with the goal keys, but no ``compute_reward``: not a goal env for HER."""

    def __init__(self) -> None:
        box = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.t = 0

    def _obs(self) -> dict[str, np.ndarray]:
        return {key: np.zeros(2) for key in ("observation", "achieved_goal", "desired_goal")}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # type: ignore[override]
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray):  # type: ignore[override]
        self.t += 1
        return self._obs(), -1.0, False, self.t >= EP_LEN, {}


# ---------------------------------------------------------------------------------------------- 1. numeric arguments
@pytest.mark.parametrize(
    "name, value, message",
    [
        ("gail_weight", math.nan, "gail_weight must be finite and >= 0, got nan"),
        ("gail_weight", -0.5, "gail_weight must be finite and >= 0, got -0.5"),
        ("gail_weight", 1.5, "gail_weight must be finite and in [0, 1], got 1.5"),  # with "mix" below
        ("gail_weight_decay", 1.5, "gail_weight_decay must be finite and in (0, 1], got 1.5"),
        ("gail_weight_decay", 0.0, "gail_weight_decay must be finite and in (0, 1], got 0.0"),
        ("gail_reward_scale", -0.1, "gail_reward_scale must be finite and >= 0, got -0.1"),
        ("gail_reward_scale", math.inf, "gail_reward_scale must be finite and >= 0, got inf"),
        ("gail_reward_clip", math.nan, "gail_reward_clip must be finite and > 0, got nan"),
        ("bc_weight", -1.0, "bc_weight must be finite and >= 0, got -1.0"),
        ("disc_grad_penalty", -10.0, "disc_grad_penalty must be finite and >= 0, got -10.0"),
        ("disc_learning_rate", 0.0, "disc_learning_rate must be finite and > 0, got 0.0"),
        ("gail_weight_anneal_epochs", 0, "gail_weight_anneal_epochs must be an int >= 1, got 0"),
        ("demo_batch_size", 2.5, "demo_batch_size must be an int >= 0, got 2.5"),
        ("n_disc_updates", 1.5, "n_disc_updates must be an int >= 0, got 1.5"),
        ("discriminator_kwargs", dict(net_arch=(8, 0)),
         "discriminator_kwargs['net_arch'][1] must be an int >= 1, got 0"),
        ("discriminator_kwargs", dict(net_arch=8),
         "discriminator_kwargs['net_arch'] must be a list of layer sizes, got 8"),
        ("discriminator_kwargs", dict(net_arch=(8,), hidden=3),
         "unknown discriminator_kwargs ['hidden']: expected some of ('net_arch', 'activation_fn', 'use_achieved_goal', "
         "'normalize_input', 'clip_input')"),
    ],
)
def test_bad_goalgail_argument_raises_at_construction(name: str, value: Any, message: str) -> None:
    extra = dict(gail_reward_combine="mix") if message.endswith("in [0, 1], got 1.5") else {}
    with pytest.raises(ValueError) as info:
        _goalgail(**{name: value, **extra})
    assert str(info.value) == message


def test_callable_schedule_returning_nan_raises() -> None:
    model = _goalgail(gail_weight_schedule=lambda epoch: math.nan)
    with pytest.raises(ValueError, match="gail_weight_schedule returned nan for epoch 0"):
        model.current_gail_weight()


# ---------------------------------------------------------------------------------- 2. demo batch larger than demos
def test_demo_batch_size_larger_than_the_demonstrations_warns() -> None:
    demos = counting_demos()  # 3 episodes x 4 transitions
    with pytest.warns(UserWarning, match="demo_batch_size=50 is larger than the 12 demonstration transitions"):
        model = _goalgail(demo_batch_size=50)
    assert model.replay_buffer.n_demo_samples == 50 and demos.n_transitions == 12
    with pytest.warns(UserWarning, match=r"expert batch \(30 transitions.*larger than the 12 demonstration"):
        _goalgail(demo_batch_size=4, disc_batch_size=30)


# ------------------------------------------------------------------------------------- 3. env without compute_reward
@pytest.mark.parametrize("where", ["constructor", "set_env", "load"])
def test_env_without_compute_reward_raises(where: str, tmp_path) -> None:
    bad = DummyVecEnv([NoComputeRewardEnv])
    with pytest.raises(ValueError, match=r"needs a goal env with compute_reward\(achieved_goal, desired_goal, info\)"):
        if where == "constructor":
            _goalgail(bad)
        else:
            model = _goalgail()
            if where == "set_env":
                model.set_env(bad)
            else:
                model.save(tmp_path / "goalgail.zip")
                GoalGAIL.load(tmp_path / "goalgail.zip", env=bad, device="cpu")


# --------------------------------------------------------------------------------------------------------- 4. loading
@pytest.mark.parametrize("algo", [DDPG, SAC])
def test_load_of_another_algorithms_zip_names_the_file_and_the_algorithm(algo: type, tmp_path) -> None:
    venv = _venv()
    path = tmp_path / f"{algo.__name__.lower()}.zip"
    algo("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer, policy_kwargs=dict(net_arch=[8])).save(path)
    with pytest.raises(ValueError) as info:
        GoalGAIL.load(path, env=venv, device="cpu")
    assert f"{path} was saved by {algo.__name__} (policy from stable_baselines3." in str(info.value)
    assert "not GoalGAIL" in str(info.value)


def _edit_saved_data(path, out_path, edit) -> None:
    """Copy the zip at ``path`` to ``out_path`` with its ``data`` member passed through ``edit`` (a dict -> None):
    a zip as an earlier version, or a hand-edited one, would have it."""
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out_path, "w") as dst:
        for member in src.namelist():
            raw = src.read(member)
            if member == "data":
                data = json.loads(raw)
                edit(data)
                raw = json.dumps(data).encode()
            dst.writestr(member, raw)


def _old_layout(path, old_path) -> None:
    """Rewrite a GoalGAIL zip in the earlier layout: the discriminator as ``discriminator(.optimizer).pth``."""
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(old_path, "w") as dst:
        for name in src.namelist():
            if name != DISCRIMINATOR_MEMBER:
                dst.writestr(name, src.read(name))
        with src.open(DISCRIMINATOR_MEMBER) as member:
            state = th.load(member, weights_only=True)
        for key, value in state.items():
            with dst.open(f"{key}.pth", "w") as out:
                th.save(value, out)


def test_ddpg_loads_a_goalgail_zip_and_goalgail_round_trips(tmp_path) -> None:
    venv = _venv()
    model = _goalgail(venv).learn(30)
    path = tmp_path / "goalgail.zip"
    model.save(path)
    obs = venv.reset()
    ddpg = DDPG.load(path, env=venv, device="cpu")  # raised KeyError: 'policy.optimizer'
    np.testing.assert_array_equal(ddpg.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    old_path = tmp_path / "goalgail_old_layout.zip"
    _old_layout(path, old_path)
    agent, expert = model.replay_buffer.sample_discriminator(8, 8)
    for source in (path, old_path):
        loaded = GoalGAIL.load(source, env=venv, device="cpu")
        assert_same_discriminator(model, loaded, (agent, expert))
        for key, value in model.critic.optimizer.state_dict()["state"].items():
            assert th.equal(value["exp_avg"], loaded.critic.optimizer.state_dict()["state"][key]["exp_avg"])
        assert loaded.replay_buffer.n_demo_samples == 4


def test_load_replay_buffer_of_a_plain_her_buffer_raises(tmp_path) -> None:
    venv = _venv()
    ddpg = DDPG("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer, learning_starts=10, batch_size=8,
                buffer_size=200, policy_kwargs=dict(net_arch=[8]), device="cpu").learn(12)
    path = tmp_path / "her_buffer.pkl"
    ddpg.save_replay_buffer(path)
    model = _goalgail(venv)
    own_buffer = model.replay_buffer
    with pytest.raises(ValueError) as info:
        model.load_replay_buffer(path)
    assert f"{path} holds a HerReplayBuffer" in str(info.value) and "DemoHerReplayBuffer" in str(info.value)
    assert model.replay_buffer is own_buffer


# --------------------------------------------------------------------------------------------- 5. buffer reset + add
def _transitions(n_episodes: int, n_envs: int, first_id: int) -> list[tuple]:
    """``n_episodes`` episodes per env of CountingGoalEnv as ``add`` arguments (env i uses ids first_id + 100 i)."""
    venv = _venv(n_envs)
    for i, env in enumerate(venv.envs):
        env.unwrapped.episode_id = first_id + 100 * i - 1  # type: ignore[attr-defined]
    obs, rows = venv.reset(), []
    for _ in range(n_episodes * EP_LEN):
        actions = np.random.uniform(-1, 1, size=(n_envs, 2)).astype(np.float32)
        new_obs, rewards, dones, infos = venv.step(actions)
        next_obs = {key: value.copy() for key, value in new_obs.items()}
        for i, done in enumerate(dones):
            if done:
                for key in next_obs:
                    next_obs[key][i] = infos[i]["terminal_observation"][key]
        rows.append((obs, next_obs, actions, rewards, dones, infos))
        obs = new_obs
    return rows


def _buffer(buffer_class: type, strategy: str) -> HerReplayBuffer:
    venv = _venv(2)
    # 40 transitions: 20 rows per env
    return buffer_class(
        40, venv.observation_space, venv.action_space, env=venv, n_envs=2, device="cpu",
        goal_selection_strategy=strategy,
    )


@pytest.mark.parametrize("strategy", ["future", "final", "episode"])
def test_reset_then_add_samples_like_a_fresh_buffer(strategy: str) -> None:
    np.random.seed(0)
    # Before the reset the buffer wraps around (35 steps in 20 rows); after it, 10 steps leave old rows behind.
    old, new = _transitions(7, 2, first_id=0), _transitions(2, 2, first_id=50)
    reused = _buffer(DemoHerReplayBuffer, strategy)
    for row in old:
        reused.add(*row)
    reused.sample(16)  # fills the cache of sampleable rows
    reused.reset()
    fresh, sb3 = _buffer(DemoHerReplayBuffer, strategy), _buffer(HerReplayBuffer, strategy)
    for buffer in (reused, fresh, sb3):
        for row in new:
            buffer.add(*row)
    for seed in range(3):
        batches = []
        for buffer in (reused, fresh, sb3):
            np.random.seed(seed)
            batches.append(buffer.sample(32))
        for other in batches[1:]:
            for key in other.observations:
                assert th.equal(batches[0].observations[key], other.observations[key]), (seed, key)
                assert th.equal(batches[0].next_observations[key], other.next_observations[key]), (seed, key)
            for name in ("actions", "rewards", "dones"):
                assert th.equal(getattr(batches[0], name), getattr(other, name)), (seed, name)


def test_load_by_another_goalgail_learner_names_both(tmp_path) -> None:
    from sb3_goalgan.goalgail import GoalGAILTD3

    venv = _venv()
    kwargs = dict(demonstrations=counting_demos(2), learning_starts=10, batch_size=8, demo_batch_size=4,
                  buffer_size=200, policy_kwargs=dict(net_arch=[8]), discriminator_kwargs=dict(net_arch=[8]),
                  device="cpu")
    td3_path, ddpg_path = tmp_path / "t.zip", tmp_path / "d.zip"
    GoalGAILTD3("MultiInputPolicy", venv, **kwargs).save(td3_path)
    GoalGAIL("MultiInputPolicy", venv, **kwargs).save(ddpg_path)
    with pytest.raises(ValueError, match=f"{td3_path} was saved by GoalGAILTD3, not by GoalGAIL"):
        GoalGAIL.load(td3_path, env=venv, device="cpu")
    with pytest.raises(ValueError, match=f"{ddpg_path} was saved by GoalGAIL, not by GoalGAILTD3"):
        GoalGAILTD3.load(ddpg_path, env=venv, device="cpu")
    assert GoalGAILTD3.load(td3_path, env=venv, device="cpu").policy_delay == 2
    assert GoalGAIL.load(ddpg_path, env=venv, device="cpu").policy_delay == 1
    DDPG.load(ddpg_path, env=venv, device="cpu")  # DDPG still reads a GoalGAIL zip (its policy)

    # A zip saved before the learner class was recorded: told apart by its settings.
    old = tmp_path / "t_old.zip"
    _edit_saved_data(td3_path, old, lambda data: data.pop("goalgail_learner"))
    with pytest.raises(ValueError, match="was saved by GoalGAILTD3, not by GoalGAIL"):
        GoalGAIL.load(old, env=venv, device="cpu")


class EveryFifthRewardNaN(gym.Wrapper):
    """Every fifth reward of the env below is NaN (a broken reward function)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.steps = 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        return obs, (float("nan") if self.steps % 5 == 0 else reward), terminated, truncated, info


def test_nan_rewards_stop_learn_with_the_key_env_and_step() -> None:
    from sb3_goalgan.common.finite import NonFiniteError

    venv = DummyVecEnv([lambda: CountingGoalEnv(EP_LEN), lambda: EveryFifthRewardNaN(CountingGoalEnv(EP_LEN))])
    model = GoalGAIL("MultiInputPolicy", venv, demonstrations=counting_demos(), **TINY)
    # The fifth step of env 1 is the fifth add (step 4, counting from 0): the error comes before any gradient step
    # that could spread the NaN into the weights.
    with pytest.raises(NonFiniteError, match=r"DemoHerReplayBuffer.add: reward is not finite \(nan\) for env index 1 "
                                             r"at step 4 \(buffer row 4\)"):
        model.learn(400)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


def test_nan_observations_stop_add_naming_the_key() -> None:
    from sb3_goalgan.common.finite import NonFiniteError

    venv = _venv(n_envs=2)
    buffer = DemoHerReplayBuffer(100, venv.observation_space, venv.action_space, venv, n_envs=2, device="cpu")
    obs = {key: np.zeros((2, 2)) for key in ("observation", "achieved_goal", "desired_goal")}
    bad = {**obs, "desired_goal": np.array([[0.0, 0.0], [np.inf, 0.0]])}
    args = (np.zeros((2, 2), np.float32), np.zeros(2, np.float32), np.zeros(2, bool), [{}, {}])
    buffer.add(obs, obs, *args)
    with pytest.raises(NonFiniteError, match=r"next_obs\['desired_goal'\] is not finite .* for env index 1 at step 1"):
        buffer.add(obs, bad, *args)
    assert buffer.pos == 1  # nothing of the bad step was stored


def test_discriminator_kwargs_build_the_discriminator_and_are_saved(tmp_path) -> None:
    venv = _venv()
    disc_kwargs = dict(net_arch=(6, 5), activation_fn=th.nn.ReLU, use_achieved_goal=False, normalize_input=False)
    model = _goalgail(venv, discriminator_kwargs=disc_kwargs).learn(30)
    path = tmp_path / "goalgail.zip"
    model.save(path)
    loaded = GoalGAIL.load(path, env=venv, device="cpu")
    assert loaded.discriminator_kwargs == disc_kwargs
    obs_dim = venv.observation_space["observation"].shape[0]
    goal_dim = venv.observation_space["desired_goal"].shape[0]
    for disc in (model.discriminator, loaded.discriminator):
        assert disc.input_dim == 2 * obs_dim + goal_dim  # s = observation only, for s and s'
        assert not disc.normalize_input and int(disc.input_count) == 0
        widths = [layer.out_features for layer in disc.net if isinstance(layer, th.nn.Linear)]
        assert widths == [6, 5, 1] and sum(isinstance(layer, th.nn.ReLU) for layer in disc.net) == 2
    assert_same_discriminator(model, loaded, model.replay_buffer.sample_discriminator(8, 8))


def test_zip_saved_with_the_flat_discriminator_settings_loads(tmp_path) -> None:
    venv = _venv()
    model = _goalgail(venv, discriminator_kwargs=dict(net_arch=[6], use_achieved_goal=False)).learn(30)
    path, old = tmp_path / "goalgail.zip", tmp_path / "goalgail_flat.zip"
    model.save(path)

    def flatten(data: dict) -> None:
        del data["discriminator_kwargs"]
        data.update(disc_net_arch=[6], disc_use_achieved_goal=False)

    _edit_saved_data(path, old, flatten)
    loaded = GoalGAIL.load(old, env=venv, device="cpu")
    assert loaded.discriminator_kwargs == dict(net_arch=[6], use_achieved_goal=False)
    assert not hasattr(loaded, "disc_net_arch")
    assert_same_discriminator(model, loaded, model.replay_buffer.sample_discriminator(8, 8))
