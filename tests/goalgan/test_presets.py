"""Presets (the settings the package's results back, per learner family) and the curriculum file: what a callback
resolves to when attached, what overrides what, and what a saved curriculum must match to load."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback
from sb3_goalgan.goalgan.presets import PRESETS, describe_presets, format_settings, preset_settings
from sb3_goalgan.goalgan.samplers import switch_method

PM2 = "sb3_goalgan/PointMass2D-v0"
PM3 = "sb3_goalgan/PointMass3D-v0"
TINY_GAN = dict(name="goalgan", gan_iterations=2, init_gan_iterations=2, init_episodes=1)


def _ppo(env_id: str = PM2) -> PPO:
    env = make_vec_env(env_id, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    return PPO("MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[8]), seed=0)


def _sac() -> SAC:
    env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    return SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=100, buffer_size=2_000,
               policy_kwargs=dict(net_arch=[8]), seed=0)


def _attached(cb: GoalGANCallback, model) -> GoalGANCallback:
    model.set_logger(configure(None, ["stdout"]))
    cb.init_callback(model)
    return cb


def test_the_learners_family_picks_the_preset_and_logs_it_in_one_line(capsys):
    on = _attached(GoalGANCallback(method="goalgan", seed=0), _ppo())
    assert on.preset_name == "on_policy" and on.n_goals == 200 and on.steps_per_iteration == 20_000
    assert on.labeler.config() == {"name": "both", "n_rollouts": 1, "deterministic": False, "success_model_kwargs": {}}
    assert on.guards == [] and on.gan_kwargs == {"c": 1.0} and on.gan.c == 1.0
    assert on.sampler.init_episodes == 20 and on.sampler.goal_noise_std == 0.1
    lines = [line for line in capsys.readouterr().out.splitlines() if "preset" in line]
    assert lines == [f"[GoalGAN] goalgan, preset on_policy: {format_settings(on.settings)}"]

    off = _attached(GoalGANCallback(method="goalgan", seed=0), _sac())
    assert off.preset_name == "off_policy_her" and off.n_goals == 20 and off.steps_per_iteration == 10_000
    assert off.labeler.name == "predictor" and off.sampler.gan_iterations == 100
    assert [g.config() for g in off.guards] == [
        {"name": "replay", "fraction": 0.2, "coll_eps": 0.3},
        {"name": "stall", "patience": 2, "threshold": 0.1, "noise_std": 0.3, "candidates": 10}]
    # The baselines keep their classes' defaults: no guard (a replaying baseline would not be the baseline).
    uniform = _attached(GoalGANCallback(method="uniform", seed=0), _sac())
    assert uniform.guards == [] and uniform.labeler.name == "episodes" and uniform.n_goals == 20


def test_every_explicit_argument_overrides_the_preset():
    # Another labeler replaces the preset's; no guards; GAN keys merge; n_goals replaces.
    cb = _attached(GoalGANCallback(labeler={"name": "both", "n_rollouts": 3}, guards=[], gan_kwargs={"lr": 5e-4},
                                   n_goals=7, seed=0), _sac())
    assert cb.labeler.name == "both" and cb.labeler.n_rollouts == 3 and cb.guards == []
    assert cb.gan_kwargs == {"c": 1.0, "lr": 5e-4} and cb.n_goals == 7 and cb.steps_per_iteration == 10_000
    # A spec of the preset's own part merges its keyword arguments into the preset's.
    cb = _attached(GoalGANCallback(labeler={"name": "both", "deterministic": True},
                                   method={"name": "goalgan", "goal_noise_std": 0.2}, seed=0), _ppo())
    assert (cb.labeler.n_rollouts, cb.labeler.deterministic) == (1, True)
    assert (cb.sampler.goal_noise_std, cb.sampler.gan_iterations, cb.sampler.init_episodes) == (0.2, 200, 20)


def test_the_paper_preset_is_the_papers_settings_whatever_the_learner():
    cb = GoalGANCallback(preset="paper", seed=0)
    assert cb.preset_name == "paper" and cb.n_goals == 300  # resolved at once: it does not depend on the learner
    _attached(cb, _sac())
    assert cb.preset_name == "paper" and cb.gan_kwargs == {"a": -1.0, "b": 1.0, "c": 0.0}
    assert cb.labeler.name == "rollouts" and cb.labeler.n_rollouts == 3 and cb.guards == []


def test_describe_presets_lists_each_preset_with_its_evidence():
    rows = describe_presets()
    assert {(r["preset"], r["method"]) for r in rows} == {
        ("auto" if name != "paper" else name, method) for name, data in PRESETS.items() for method in data["methods"]}
    for row in rows:
        assert set(row) == {"learner_family", "goal_space", "method", "preset", "settings", "evidence"}
        assert row["evidence"] and row["settings"].startswith("n_goals=")
    goalgan_off = next(r for r in rows if r["method"] == "goalgan" and "HER" in r["learner_family"])
    assert goalgan_off["settings"] == format_settings(preset_settings("off_policy_her", "goalgan"))
    assert "umaze_sac_neg" in goalgan_off["evidence"]


def test_switch_method_keeps_the_settings_the_other_method_takes():
    spec = {"name": "goalgan", "init_episodes": 5, "gan_iterations": 3}
    assert switch_method(spec, "goalgan") is spec
    assert switch_method(spec, "fit_all") == {"name": "fit_all", "init_episodes": 5, "gan_iterations": 3}
    assert switch_method(spec, "mega") == {"name": "mega", "init_episodes": 5}
    assert switch_method(spec, "uniform") == "uniform" and switch_method(None, "oracle") == "oracle"
    with pytest.raises(ValueError, match="unknown method 'unifrom'.*'uniform'"):
        switch_method(spec, "unifrom")


def _saved(tmp_path, env_id: str = PM2, **kwargs):
    model = _ppo(env_id)
    cb = GoalGANCallback(method=TINY_GAN, n_goals=6, steps_per_iteration=64, seed=0, **kwargs)
    model.learn(128, callback=cb)
    path = tmp_path / "curriculum.pt"
    cb.save(path)
    return cb, path


class _Payload:
    """A pickle that writes a file when it is unpickled."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_the_curriculum_file_loads_with_weights_only_and_a_pickle_payload_is_refused(tmp_path):
    cb, path = _saved(tmp_path)
    state = th.load(path, weights_only=True)  # tensors and plain containers only
    assert isinstance(state["goals"], th.Tensor) and state["settings"]["preset"] == "on_policy"
    assert state["method"] == "goalgan" and state["goal_dim"] == 2
    resumed = GoalGANCallback(method=TINY_GAN, n_goals=6, seed=1)
    resumed.load(path)
    _attached(resumed, _ppo())
    np.testing.assert_array_equal(resumed.goals, cb.goals)
    assert isinstance(resumed.goals, np.ndarray) and isinstance(resumed.buffer.goals, np.ndarray)
    assert resumed.label_history == cb.label_history and resumed.iteration == cb.iteration

    marker, bad = tmp_path / "ran", tmp_path / "bad.pt"
    th.save({"method": _Payload(marker)}, bad)
    with pytest.raises(ValueError, match=f"{bad}: not a curriculum file loadable with torch.load"):
        GoalGANCallback().load(bad)
    assert not marker.exists()
    (tmp_path / "other.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="other.pt"):
        GoalGANCallback().load(tmp_path / "other.pt")
    th.save({"method": "goalgan"}, tmp_path / "partial.pt")
    with pytest.raises(ValueError, match="partial.pt: not a GoalGANCallback curriculum .missing"):
        GoalGANCallback().load(tmp_path / "partial.pt")


def test_a_loaded_curriculum_reports_the_settings_it_was_saved_with_before_it_is_attached(tmp_path):
    """A job resumed at its budget trains no more, so its callback is never attached: its settings must still be
    the resolved ones it was saved with (the preset's), not the classes' defaults."""
    cb, path = _saved(tmp_path)
    loaded = GoalGANCallback(method=TINY_GAN, n_goals=6, steps_per_iteration=64, seed=1)  # the same arguments
    assert loaded.settings["preset"] is None and loaded.settings["labeler"]["name"] == "episodes"
    loaded.load(path)
    assert loaded.settings == cb.settings and loaded.settings["preset"] == "on_policy"
    # Attaching still chooses the preset from the learner and refuses another family.
    with pytest.raises(ValueError, match="preset 'on_policy' .this callback: 'off_policy_her'"):
        _attached(loaded, _sac())


def test_a_saved_curriculum_that_does_not_fit_is_refused_naming_what_differs(tmp_path):
    _, path = _saved(tmp_path)
    with pytest.raises(ValueError, match=f"{path}.*method 'goalgan' .this callback: 'uniform'"):
        GoalGANCallback(method="uniform").load(path)
    with pytest.raises(ValueError, match="preset 'on_policy' .this callback: 'paper'"):
        GoalGANCallback(preset="paper").load(path)
    with pytest.raises(ValueError, match="GAN noise_dim 4 .this callback's gan_kwargs: 3"):
        GoalGANCallback(gan_kwargs={"noise_dim": 3}).load(path)
    with pytest.raises(ValueError, match="GAN generator_hidden"):
        GoalGANCallback(gan_kwargs={"generator_hidden": [8]}).load(path)
    # Known only once attached: the learner's family (preset "auto") and the env's goal dimension.
    pending = GoalGANCallback(method=TINY_GAN, n_goals=6)
    pending.load(path)
    with pytest.raises(ValueError, match="preset 'on_policy' .this callback: 'off_policy_her'"):
        _attached(pending, _sac())
    pending = GoalGANCallback(method=TINY_GAN, n_goals=6)
    pending.load(path)
    with pytest.raises(ValueError, match="goal dimension 2 .this env: 3"):
        _attached(pending, _ppo(PM3))


def test_the_share_of_goals_outside_the_feasible_set_is_logged(tmp_path):
    model = _ppo()
    cb = _attached(GoalGANCallback(method="uniform", n_goals=400, seed=0), model)
    cb.goals = cb._next_goals()
    cb._push_goals()
    expected = 1.0 - cb.adapter.is_feasible(cb.goals).mean()
    assert expected > 0.5  # uniform over the [-5, 5]^2 box; feasible |x| <= 1
    assert model.logger.name_to_value["curriculum/infeasible_fraction"] == pytest.approx(expected)


def _numpy(value):
    if isinstance(value, dict):
        return {k: _numpy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_numpy(v) for v in value]
    return value.numpy() if isinstance(value, th.Tensor) else value


def test_a_curriculum_file_of_the_earlier_layout_still_loads(tmp_path):
    """Files written before the parts (numpy arrays, the parts' state at the top level) load through torch's safe
    globals for plain numpy arrays, into the parts."""
    cb, path = _saved(tmp_path, labeler="predictor", guards=["stall", "replay"])
    state = th.load(path, weights_only=True)
    legacy = {k: v if k == "gan" else _numpy(v) for k, v in state.items()
              if k not in ("labeler", "guards", "settings", "preset", "goal_dim")}
    legacy.update(success_model=_numpy(state["labeler"]["success_model"]),
                  old_goals=_numpy(state["guards"]["replay"]["old_goals"]), stall_count=1)
    assert isinstance(legacy["goals"], np.ndarray)
    th.save(legacy, tmp_path / "legacy.pt")
    resumed = GoalGANCallback(method=TINY_GAN, n_goals=6, labeler="predictor", guards=["stall", "replay"], seed=1)
    resumed.load(tmp_path / "legacy.pt")
    _attached(resumed, _ppo())
    assert len(resumed.success_model) == len(cb.success_model) > 0 and resumed.guard("stall").count == 1
    np.testing.assert_array_equal(resumed.guard("replay").old_goals.goals, cb.guard("replay").old_goals.goals)
    np.testing.assert_array_equal(resumed.goals, cb.goals)
