"""Goal-sampling methods as registered classes, each run through the callback with TRPO and SAC + HER."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import METHODS, SAMPLERS, GoalCurriculumWrapper, GoalGANCallback, GoalSampler
from sb3_goalgan.goalgan.samplers import register_sampler

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"


def test_registry_holds_the_papers_methods_in_order():
    assert METHODS[:6] == ("goalgan", "fit_all", "uniform", "uniform_feasible", "uniform_l2", "oracle")
    assert all(issubclass(SAMPLERS[m], GoalSampler) and SAMPLERS[m].name == m for m in METHODS)
    assert [m for m in METHODS if SAMPLERS[m].uses_labels] == ["goalgan"]
    assert GoalGANCallback(method="fit_all", preset="paper").sampler.__class__ is SAMPLERS["fit_all"]
    with pytest.raises(ValueError, match="oracle.*n_rollouts"):
        GoalGANCallback(method={"name": "oracle", "n_rollouts": 0})


def _learner(name: str, env):
    if name == "trpo":
        return TRPO("MultiInputPolicy", env, n_steps=128, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=0)
    return SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=200, batch_size=32,
               gradient_steps=1, train_freq=4, policy_kwargs=dict(net_arch=[16]), seed=0)


@pytest.mark.parametrize("learner", ["trpo", "sac_her"])
@pytest.mark.parametrize("method", ["goalgan", "fit_all", "uniform", "uniform_feasible", "uniform_l2", "oracle"])
def test_each_sampler_through_the_callback(method, learner):
    env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = _learner(learner, env)
    spec = {"name": method, **(dict(gan_iterations=5, init_gan_iterations=5, init_episodes=1)
                               if method in ("goalgan", "fit_all") else dict(n_rollouts=1, max_batches=2)
                               if method == "oracle" else {})}
    cb = GoalGANCallback(method=spec, labeler={"name": "rollouts", "n_rollouts": 1}, n_goals=8, steps_per_iteration=128,
                         seed=0, preset="paper")
    model.learn(512, callback=cb)
    assert type(cb.sampler) is SAMPLERS[method] and cb.iteration >= 2
    goals = env.get_attr("goals")[0]
    assert goals.ndim == 2 and goals.shape[1] == 2 and 1 <= len(goals) <= 8
    low, high = cb.adapter.goal_low, cb.adapter.goal_high
    assert np.isfinite(goals).all() and (goals >= low).all() and (goals <= high).all()
    if method == "uniform_feasible":  # feasible goals of the 2-D point mass: |x| <= 1
        assert np.abs(goals[:, 0]).max() <= 1.0 + 1e-6
    assert (cb.gan is not None) == (method in ("goalgan", "fit_all"))
    assert env.get_attr("reward_type")[0] == ("l2" if method == "uniform_l2" else "env")


def test_a_new_method_is_one_small_class():
    @register_sampler
    class Corner(GoalSampler):
        """Every goal at the goal box's upper corner."""

        name = "test_corner"

        def sample(self, n):
            return np.repeat(self.context.adapter.goal_high[None], n, axis=0).astype(np.float32)

    try:
        env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
        model = TRPO("MultiInputPolicy", env, n_steps=128, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=0)
        cb = GoalGANCallback(method="test_corner", n_goals=4, steps_per_iteration=128, seed=0, preset="paper")
        model.learn(256, callback=cb)
        np.testing.assert_array_equal(env.get_attr("goals")[0], np.repeat(cb.adapter.goal_high[None], 4, axis=0))
        assert cb.curriculum_env_steps == 0 and cb.iteration >= 1
    finally:
        SAMPLERS.pop("test_corner")


def test_no_part_imports_the_callback():
    """The samplers, labelers and guards see the context only: none of their modules imports the callback."""
    import ast
    import pathlib

    import sb3_goalgan.goalgan as package

    root = pathlib.Path(package.__file__).parent
    for path in [*root.glob("samplers/*.py"), root / "labelers.py", root / "guards.py", root / "context.py",
                 root / "parts.py", root / "presets.py"]:
        tree = ast.parse(path.read_text())
        imported = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        imported += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert not any(m and m.endswith("goalgan.callback") for m in imported), path


def test_the_callback_has_at_most_twelve_parameters_and_names_bad_ones():
    import inspect

    assert len(inspect.signature(GoalGANCallback).parameters) <= 12
    with pytest.raises(ValueError, match="unknown method 'goalgam'.*'goalgan'"):
        GoalGANCallback(method="goalgam")
    with pytest.raises(ValueError, match="unknown argument 'n_candidate'.*'n_candidates'"):
        GoalGANCallback(method={"name": "mega", "n_candidate": 10})
    with pytest.raises(ValueError, match="unknown labeler 'predicter'.*'predictor'"):
        GoalGANCallback(labeler="predicter")
    with pytest.raises(ValueError, match="success_model_kwargs: unknown argument 'bandwith'.*'bandwidth'"):
        GoalGANCallback(labeler={"name": "predictor", "success_model_kwargs": {"bandwith": 0.1}})
    with pytest.raises(ValueError, match="gan_kwargs: unknown argument 'cc'.*'c'"):
        GoalGANCallback(gan_kwargs={"cc": 1.0})
    with pytest.raises(ValueError, match="init_episodes must be >= 1"):
        GoalGANCallback(method={"name": "goalgan", "init_episodes": 0})
    with pytest.raises(ValueError, match="n_goals"):
        GoalGANCallback(n_goals=0)
    with pytest.raises(ValueError, match="unknown preset 'papr'.*'paper'"):
        GoalGANCallback(preset="papr")
    with pytest.raises(ValueError, match="guard 'stall' is given 2 times"):
        GoalGANCallback(guards=["stall", "stall"])
    with pytest.raises(TypeError, match="guards must be a list"):
        GoalGANCallback(guards="stall")
    with pytest.raises(ValueError, match="seed must be an integer"):
        GoalGANCallback(seed=-1)
    with pytest.raises(ValueError, match="goid_range"):
        GoalGANCallback(goid_range=0.5)
