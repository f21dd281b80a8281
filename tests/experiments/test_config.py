"""Hyperparameters in one place: every benchmark job takes its settings from a zoo YAML entry plus visible
overrides, and the zoo command recorded in its JSON builds the same learner, wrapper and curriculum."""

from __future__ import annotations

import argparse
import ast
import os
import shlex
import sys

import pytest

from sb3_goalgan.experiments.config import ZooEntry, zoo_command
from sb3_goalgan.experiments.curriculum import run_kwargs_from_entry
from sb3_goalgan.goalgan import GoalGANCallback
from sb3_goalgan.goalgan.samplers import switch_method

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
import run as runner  # noqa: E402  (benchmarks/run.py)
from suites import SUITES  # noqa: E402

# One job per curriculum suite (the oracle: a method override) and one goalGAIL job.
JOBS = [("pointmass", "sb3_goalgan/PointMass4D-v0", "goalgan"), ("umaze_trpo", "PointMaze_UMaze-v3", "oracle"),
        ("umaze_sac_neg", "PointMaze_UMaze-v3", "goalgan"), ("umaze_sac", "PointMaze_UMaze-v3", "uniform_feasible"),
        ("medium_trpo", "PointMaze_Medium-v3", "uniform"), ("medium_sac", "PointMaze_Medium-v3", "goalgan"),
        ("antumaze_sac", "AntMaze_UMaze-v5", "mega")]


def test_literal_strings_are_values_and_nothing_runs():
    entry = ZooEntry("x.yml", "E", {"policy_kwargs": "dict(net_arch=[64, 64])", "n_steps": 10,
                                    "replay_buffer_kwargs": "dict(n_sampled_goal=4, goal_selection_strategy='future')",
                                    "other": "__import__('os').getcwd()"})
    kwargs = entry.learner_kwargs()
    assert kwargs["policy_kwargs"] == {"net_arch": [64, 64]} and kwargs["n_steps"] == 10
    assert kwargs["replay_buffer_kwargs"] == {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
    assert kwargs["other"] == "__import__('os').getcwd()"  # left a string, never evaluated


def test_missing_entry_and_file_are_named():
    with pytest.raises(FileNotFoundError, match="nope.yml"):
        ZooEntry.load("nope.yml", "FetchReach-v4")
    with pytest.raises(KeyError, match="NoSuchEnv-v0"):
        ZooEntry.load("goalgail.yml", "NoSuchEnv-v0")
    entry = ZooEntry.load("goalgail.yml", "FetchReach-v4")
    with pytest.raises(KeyError, match="GoalGANCallback"):
        entry.override(curriculum={"n_goals": 3})


def test_yaml_holds_the_benchmark_settings():
    """The settings the results were measured with are the YAML's own, not the suite's."""
    point = ZooEntry.load("goalgan_trpo.yml", "sb3_goalgan/PointMass2D-v0").curriculum_kwargs()
    maze = ZooEntry.load("goalgan_trpo.yml", "PointMaze_UMaze-v3").curriculum_kwargs()
    from sb3_goalgan.goalgan.presets import PRESETS

    # The point mass takes the on-policy preset's goal noise (0.1), the maze entry sets its own (0.15).
    assert point["method"] == "goalgan"
    assert PRESETS["on_policy"]["methods"]["goalgan"]["method"]["goal_noise_std"] == 0.1
    assert maze["method"]["name"] == "goalgan" and maze["method"]["goal_noise_std"] == 0.15
    pnp = ZooEntry.load("goalgail.yml", "FetchPickAndPlace-v4")
    assert pnp.normalize_kwargs() == {"norm_obs": True, "norm_reward": False, "clip_obs": 5.0, "gamma": 0.98}
    kwargs = pnp.learner_kwargs()
    assert (kwargs["train_freq"], kwargs["gradient_steps"]) == ([100, "step"], 40)  # 0.4 gradient steps per step
    for name, suite in SUITES.items():  # suites override only what they say, never the learner's core settings
        assert set(suite.overrides) <= {"curriculum", "wrapper", "coverage", "learner"}, name
        assert not suite.overrides.get("learner"), name


def test_larger_suites_keep_the_envs_horizon_and_give_goalgan_alone_the_new_labels():
    """The Goal GAN issue's suites: the mazes' registered horizons, and the success-model labels, stall push and
    goal replay for Goal GAN only (a baseline that replayed old goals would no longer be the baseline)."""
    for suite, env, horizon in [("medium_trpo", "PointMaze_Medium-v3", 600), ("medium_sac", "PointMaze_Medium-v3", 600),
                                ("large_sac", "PointMaze_Large-v3", 800), ("antumaze_sac", "AntMaze_UMaze-v5", 700),
                                ("antopen_sac", "AntMaze_Open-v5", 700)]:
        for method in SUITES[suite].methods:
            entry = runner._entry(runner.Job(suite, env, method, 0))
            kwargs = run_kwargs_from_entry(entry, SUITES[suite].algo)
            assert kwargs["env_kwargs"] == {"continuing_task": False, "max_episode_steps": horizon}, (suite, method)
            callback = kwargs["callback_kwargs"]
            new_labels = suite.endswith("_sac") and method == "goalgan"
            if suite in ("large_sac", "antumaze_sac", "antopen_sac"):  # sized to finish inside one session
                assert kwargs["learner_kwargs"]["train_freq"] == 4, (suite, method)
                assert SUITES[suite].steps == entry.n_timesteps == 500_000, (suite, method)
            # What the callback resolves to on the suite's learner (its family's preset under the entry's settings).
            spec = switch_method(callback.pop("method", None), kwargs["method"])
            family = "off_policy_her" if SUITES[suite].algo == "sac" else "on_policy"
            settings = GoalGANCallback(method=spec, preset=family, **callback).settings
            assert (settings["labeler"]["name"] == "predictor") == new_labels, (suite, method)
            assert ("replay" in {g["name"] for g in settings["guards"]}) == new_labels, (suite, method)


def _params(command: str) -> tuple[list[str], dict]:
    """The zoo command's arguments and its ``-params`` as rl-zoo3 parses them (``key:value``, value evaluated)."""
    args = shlex.split(command)
    assert args[:4] == ["python", "-m", "sb3_goalgan.zoo", "train"]
    params = {}
    if "-params" in args:
        i = args.index("-params")
        for item in args[i + 1:]:
            key, value = item.split(":", 1)
            params[key] = ast.literal_eval(value)
        args = args[:i]
    return args, params


@pytest.mark.parametrize(("suite", "env", "method"), JOBS)
def test_zoo_command_builds_the_jobs_learner_and_curriculum(suite, env, method, tmp_path, monkeypatch):
    from sb3_goalgan.zoo import launcher

    job = runner.Job(suite, env, method, 0)
    entry = runner._entry(job)
    kwargs = run_kwargs_from_entry(entry, SUITES[suite].algo)
    command = zoo_command(SUITES[suite].algo, entry, 0, job.budget)
    args, params = _params(command)
    assert args[args.index("--algo") + 1] == SUITES[suite].algo and args[args.index("-n") + 1] == str(job.budget)
    conf = os.path.join(ROOT, args[args.index("-conf") + 1])

    launcher.register()
    monkeypatch.chdir(tmp_path)
    if "buffer_size" not in params and SUITES[suite].algo == "sac":
        params["buffer_size"] = 1000  # memory only: not a setting the comparison below looks at
    from sb3_goalgan.zoo.manager import GoalExperimentManager

    manager = GoalExperimentManager(argparse.Namespace(), SUITES[suite].algo, env, str(tmp_path / "logs"),
                                    eval_freq=-1, hyperparams=params, config=conf, seed=0, verbose=0)
    model, _ = manager.setup_experiment()
    try:
        learner = kwargs["learner_kwargs"]
        for key, value in learner.items():
            if key in ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"):
                continue
            actual = getattr(model, key)
            if key == "train_freq":  # SB3 turns 4 or (4, "step") into TrainFreq(4, STEP)
                value = tuple(value) if isinstance(value, (list, tuple)) else (value, "step")
                actual = (actual.frequency, actual.unit.value)
            assert actual == value, key
        assert model.policy_kwargs["net_arch"] == learner["policy_kwargs"]["net_arch"]
        if "replay_buffer_kwargs" in learner:
            assert type(model.replay_buffer).__name__ == "HerReplayBuffer"
            assert model.replay_buffer.n_sampled_goal == learner["replay_buffer_kwargs"]["n_sampled_goal"]
        wrapper = model.env.envs[0]
        while type(wrapper).__name__ != "GoalCurriculumWrapper":
            wrapper = wrapper.env
        assert wrapper.reward_type == kwargs["reward_type"]
        curriculum = next(c for c in manager.callbacks if type(c).__name__ == "GoalGANCallback")
        assert curriculum.method == method == kwargs["method"]
        settings = curriculum.settings  # the parts' resolved settings (each spec's keys as given)
        for key, value in kwargs["callback_kwargs"].items():
            if key in ("method", "labeler"):
                spec = {"name": value} if isinstance(value, str) else value
                assert {k: settings[key][k] for k in spec} == spec, key
            elif key == "guards":
                resolved = {g["name"]: g for g in settings["guards"]}
                specs = [{"name": g} if isinstance(g, str) else g for g in value]
                assert len(resolved) == len(specs), key
                assert all({k: resolved[g["name"]][k] for k in g} == g for g in specs), key
            else:
                assert getattr(curriculum, key) == value, key
        coverage = next(c for c in manager.callbacks if type(c).__name__ == "CoverageEvalCallback")
        assert coverage.eval_freq == SUITES[suite].eval_every and coverage.n_rollouts == kwargs["n_eval_rollouts"]
    finally:
        model.env.close()


@pytest.fixture
def builder_calls(monkeypatch):
    """Every call of the one builder (:func:`sb3_goalgan.experiments.build.job_parts`): ``(algo, parts)``."""
    from sb3_goalgan.experiments import build

    calls = []
    job_parts = build.job_parts

    def spy(entry, algo, n_envs=None):
        parts = job_parts(entry, algo, n_envs)
        calls.append((algo, parts))
        return parts

    monkeypatch.setattr(build, "job_parts", spy)
    return calls


def _same_parts(zoo, ours) -> None:
    """The launcher's parts (from the recorded zoo command) and the harness's: the same kwargs of everything."""
    for key in ("algo", "n_envs", "learner_kwargs", "env_kwargs", "monitor_kwargs", "normalize_kwargs", "noise",
                "env_wrappers", "callbacks"):
        assert getattr(zoo, key) == getattr(ours, key), key


@pytest.mark.filterwarnings("error:mode='her' uses no demonstrations")  # the harness gives tqc_her none either
@pytest.mark.parametrize(("suite", "method"), [("expert", "goalgail"), ("expert", "goalgail_nodisc"),
                                               ("expert", "gail"), ("expert_tqc", "goalgail_tqc"),
                                               ("expert_tqc", "tqc_her")])
def test_zoo_command_builds_the_goalgail_jobs_learner(suite, method, tmp_path, monkeypatch, builder_calls):
    """Both sides build through the one builder, with the same parts (``gail``: the entry's agent-HER buffer keys
    left out on both sides; ``tqc_her``: no demonstrations), the same settings and the same first actions."""
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_goalgan.demos.record import record_demonstrations
    from sb3_goalgan.experiments import goalgail as gg
    from sb3_goalgan.zoo import launcher

    job = runner.Job(suite, "FetchPickAndPlace-v4", method, 0)
    algo = SUITES[suite].algo
    entry = runner._entry(job).override(learner={"buffer_size": 1000})
    args, params = _params(zoo_command(algo, entry, 0, job.budget,
                                       params=tuple(f"{k}:{v!r}" for k, v in gg.METHODS[method].items())))
    launcher.register()
    monkeypatch.chdir(tmp_path)
    from sb3_goalgan.zoo.manager import GoalExperimentManager

    manager = GoalExperimentManager(argparse.Namespace(), algo, job.env, str(tmp_path / "logs"), eval_freq=-1,
                                    hyperparams=params, config=os.path.join(ROOT, args[args.index("-conf") + 1]),
                                    seed=0, verbose=0, demo_episodes=1)
    zoo_model, _ = manager.setup_experiment()
    assert [algo for algo, _ in builder_calls] == [algo] and manager.parts is builder_calls[0][1]
    venv = gg.make_env(entry, 1, seed=0)
    ours = gg.make_model(entry, method, venv, record_demonstrations(job.env, 1, seed=0), seed=0, algo=algo)
    try:
        _same_parts(manager.parts, builder_calls[-1][1])  # make_model's call (make_env's has no method)
        assert (zoo_model.demonstrations is None) is (ours.demonstrations is None) is (gg.METHODS[method]["mode"]
                                                                                        == "her")
        assert type(zoo_model) is type(ours) is gg.ALGOS[algo]
        for model in (zoo_model, ours):
            assert isinstance(model.get_env(), VecNormalize) and model.get_env().clip_obs == 5.0
            assert not model.get_env().norm_reward
        assert zoo_model.lr_schedule(1.0) == ours.lr_schedule(1.0) == 1e-3  # rl-zoo3 wraps it in its own schedule
        for key in ("buffer_size", "batch_size", "learning_starts", "gamma", "tau", "gradient_steps",
                    "mode", "demo_batch_size", "gail_weight", "gail_weight_schedule", "gail_weight_decay",
                    "anneal_every", "demo_relabel_prob", "disc_input"):
            assert getattr(zoo_model, key) == getattr(ours, key), key
        assert (zoo_model.train_freq.frequency, zoo_model.train_freq.unit.value) == (100, "step")
        assert ours.train_freq == zoo_model.train_freq
        assert zoo_model.policy_kwargs["net_arch"] == ours.policy_kwargs["net_arch"] == [256, 256, 256]
        if algo == "goalgail":
            assert float(zoo_model.action_noise._sigma[0]) == float(ours.action_noise._sigma[0]) == 0.2
        else:  # TQC: a stochastic policy, rl-zoo3's gamma and critics
            assert zoo_model.action_noise is ours.action_noise is None
            assert zoo_model.gamma == 0.95
            assert zoo_model.policy_kwargs["n_critics"] == ours.policy_kwargs["n_critics"] == 2
        her = 0 if gg.METHODS[method]["mode"] == "gail" else 4
        assert zoo_model.replay_buffer.n_sampled_goal == ours.replay_buffer.n_sampled_goal == her
        _assert_same_parameters_and_first_actions(zoo_model, ours)
    finally:
        zoo_model.env.close()
        venv.close()


def _assert_same_parameters_and_first_actions(zoo_model, ours) -> None:
    """The zoo command's model and the benchmark harness's: the same weights and, from the first observations of
    their own (equally seeded) envs, the same deterministic actions."""
    import numpy as np

    zoo_weights, our_weights = zoo_model.policy.state_dict(), ours.policy.state_dict()
    assert zoo_weights.keys() == our_weights.keys()
    for key, tensor in zoo_weights.items():
        assert (tensor == our_weights[key]).all(), key
    zoo_obs, our_obs = zoo_model.get_env().reset(), ours.get_env().reset()
    for key, value in zoo_obs.items():
        np.testing.assert_array_equal(value, our_obs[key], err_msg=key)
    np.testing.assert_array_equal(zoo_model.predict(zoo_obs, deterministic=True)[0],
                                  ours.predict(our_obs, deterministic=True)[0])


@pytest.mark.parametrize(("suite", "env", "method"), [("pointmass", "sb3_goalgan/PointMass4D-v0", "goalgan"),
                                                      ("umaze_sac_neg", "PointMaze_UMaze-v3", "goalgan")])
def test_zoo_command_and_harness_build_the_same_curriculum_learner(suite, env, method, tmp_path, monkeypatch,
                                                                   builder_calls):
    """One entry, one seed: the model ``python -m sb3_goalgan.zoo train`` builds from a job's recorded command and
    the one the benchmark harness trains come from the same builder's parts, and have the same parameters and the
    same first actions."""
    from stable_baselines3.common.utils import set_random_seed

    from sb3_goalgan.experiments.curriculum import make_curriculum_env, make_learner
    from sb3_goalgan.zoo import launcher
    from sb3_goalgan.zoo.manager import GoalExperimentManager

    job = runner.Job(suite, env, method, 0)
    algo = SUITES[suite].algo
    entry = runner._entry(job)
    if algo == "sac":
        entry = entry.override(learner={"buffer_size": 1000})  # memory only
    kwargs = run_kwargs_from_entry(entry, algo)
    assert len(builder_calls) == 1 and not kwargs["learner_defaults"]  # the parts are complete: no defaults added
    args, params = _params(zoo_command(algo, entry, 0, job.budget))
    launcher.register()
    monkeypatch.chdir(tmp_path)
    set_random_seed(0)  # what rl-zoo3's train() does before building the manager
    manager = GoalExperimentManager(argparse.Namespace(), algo, env, str(tmp_path / "logs"), eval_freq=-1,
                                    hyperparams=params, config=os.path.join(ROOT, args[args.index("-conf") + 1]),
                                    seed=0, verbose=0)
    zoo_model, _ = manager.setup_experiment()
    assert len(builder_calls) == 2 and manager.parts is builder_calls[1][1]
    _same_parts(manager.parts, builder_calls[0][1])
    venv = make_curriculum_env(env, kwargs["n_envs"], 0, kwargs["env_kwargs"], kwargs["adapter_kwargs"],
                               reward_type=kwargs["reward_type"], wrapper_kwargs=kwargs["wrapper_kwargs"],
                               env_defaults=False)
    ours = make_learner(kwargs["learner"], venv, 0, defaults=False, **kwargs["learner_kwargs"])
    try:
        assert type(zoo_model) is type(ours)
        _assert_same_parameters_and_first_actions(zoo_model, ours)
    finally:
        zoo_model.env.close()
        venv.close()


def test_launcher_reports_what_the_builder_refuses(tmp_path, monkeypatch):
    """A value the builder refuses (an unknown noise type from -params) stops the launcher with the file, the entry
    and the keys the command line set, before anything is built."""
    from sb3_goalgan.zoo import launcher
    from sb3_goalgan.zoo.checks import YamlKeyError
    from sb3_goalgan.zoo.manager import GoalExperimentManager

    launcher.register()
    monkeypatch.chdir(tmp_path)
    manager = GoalExperimentManager(argparse.Namespace(), "goalgail", "FetchReach-v4", str(tmp_path / "logs"),
                                    eval_freq=-1, hyperparams={"noise_type": "pink"},
                                    config=os.path.join(ROOT, "zoo_configs", "goalgail.yml"), seed=0, verbose=0)
    with pytest.raises(YamlKeyError, match=r"goalgail.yml, entry 'FetchReach-v4': noise_type 'pink' is not one of "
                                           r"\['normal', 'ornstein-uhlenbeck'\] \(-params set noise_type\)"):
        manager.setup_experiment()
    assert not os.path.exists(tmp_path / "logs")
