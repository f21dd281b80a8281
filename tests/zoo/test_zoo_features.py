"""The launcher as an rl-zoo3 user runs it: tensorboard, -i continuing both algorithms, the curriculum in the run
folder, coverage in enjoy / -optimize, plots as PNG files, maze success, launcher flags and errors."""

from __future__ import annotations

import glob
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rl_zoo3")
pytest.importorskip("tensorboard")

from sb3_goalgan.zoo import launcher  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIGS = os.path.join(ROOT, "zoo_configs")
PM2 = "sb3_goalgan/PointMass2D-v0"
PM2_DIR = PM2.replace("/", "-")
TINY_CURRICULUM = (
    "callback:[{'sb3_goalgan.zoo.callbacks.GoalGANCallback': dict(n_goals=10, steps_per_iteration=200,"
    " labeler=dict(name='both', n_rollouts=1),"
    " method=dict(name='goalgan', gan_iterations=5, init_gan_iterations=5, init_episodes=2))},"
    " {'sb3_goalgan.zoo.callbacks.CoverageEvalCallback': dict(eval_freq=200)}]"
)
TRPO = ["--algo", "trpo", "--env", PM2, "-conf", f"{CONFIGS}/goalgan_trpo.yml", "--verbose", "0"]
TINY_TRPO = ["-params", "n_steps:200", "batch_size:100", "policy_kwargs:dict(net_arch=[8])", TINY_CURRICULUM]




def _scalars(tb_dir: str) -> tuple[dict[str, list[tuple[int, float]]], set[str]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    scalars: dict[str, list[tuple[int, float]]] = {}
    images: set[str] = set()
    for run in sorted(glob.glob(os.path.join(tb_dir, "*", "*"))):
        for event_file in sorted(glob.glob(os.path.join(run, "events.out.tfevents.*"))):
            events = EventAccumulator(event_file, size_guidance={"images": 0, "scalars": 0})
            events.Reload()
            images |= set(events.Tags()["images"])
            for tag in events.Tags()["scalars"]:
                scalars.setdefault(tag, []).extend((s.step, s.value) for s in events.Scalars(tag))
    return scalars, images


def test_goalgan_tensorboard_checkpoint_resume_enjoy_plots(tmp_path, capsys):
    from sb3_goalgan.common.results import read_rows as read_results
    from sb3_goalgan.zoo.callbacks import curriculum_path

    logs, tb = str(tmp_path / "logs"), str(tmp_path / "tb")
    launcher.main(["train", *TRPO, "-n", "400", "--seed", "2", "-f", logs, "-tb", tb, "--save-freq", "200",
                   "--eval-freq", "200", "--eval-episodes", "2", *TINY_TRPO])
    run1 = os.path.join(logs, "trpo", f"{PM2_DIR}_1")
    # The curriculum beside the final model and every checkpoint; pictures in the run folder.
    for model in (f"{PM2_DIR}.zip", "rl_model_200_steps.zip", "rl_model_400_steps.zip"):
        assert os.path.exists(curriculum_path(os.path.join(run1, model))), model
    assert glob.glob(os.path.join(run1, "goal_space", "goals_*.png"))
    assert glob.glob(os.path.join(run1, "goal_space", "coverage_*.png"))
    scalars, images = _scalars(tb)
    assert {"curriculum/goal_space", "eval/coverage_map"} <= images
    coverage_rows = read_results(os.path.join(run1, "coverage.csv"))
    assert [step for step, _ in scalars["eval/coverage"]] == [0, 200, 400]
    np.testing.assert_allclose([v for _, v in scalars["eval/coverage"]], [r["coverage"] for r in coverage_rows],
                               atol=1e-6)

    # -i from the 200-step checkpoint: the curriculum (iteration, labelling steps) and the step counts go on.
    import torch as th

    saved = th.load(curriculum_path(os.path.join(run1, "rl_model_200_steps.zip")), weights_only=True)
    # A damaged curriculum beside the model stops -i naming the file (read by the curriculum's own load).
    import shutil

    os.makedirs(tmp_path / "damaged")
    damaged = str(tmp_path / "damaged" / "model.zip")
    shutil.copy(os.path.join(run1, "rl_model_200_steps.zip"), damaged)
    with open(curriculum_path(damaged), "wb") as f:
        f.write(b"not a torch file")
    with pytest.raises(SystemExit, match=f"{curriculum_path(damaged)}: cannot read the curriculum"):
        launcher.main(["train", *TRPO, "-n", "200", "--seed", "2", "-f", str(tmp_path / "damaged_logs"),
                       "-i", damaged, *TINY_TRPO])
    capsys.readouterr()
    launcher.main(["train", *TRPO, "-n", "200", "--seed", "2", "-f", logs, "-tb", tb,
                   "-i", os.path.join(run1, "rl_model_200_steps.zip"), *TINY_TRPO])
    assert "Continuing the curriculum" in capsys.readouterr().out
    run2 = os.path.join(logs, "trpo", f"{PM2_DIR}_2")
    from sb3_goalgan.zoo.context import experiment

    assert experiment.continue_training
    resumed = th.load(curriculum_path(os.path.join(run2, f"{PM2_DIR}.zip")), weights_only=True)
    assert resumed["iteration"] > saved["iteration"]
    assert resumed["curriculum_env_steps"] > saved["curriculum_env_steps"] > 0
    rows = read_results(os.path.join(run2, "coverage.csv"))
    assert rows and rows[0]["env_steps"] > 200 + saved["curriculum_env_steps"]
    from sb3_contrib import TRPO as TRPOClass

    assert TRPOClass.load(os.path.join(run2, f"{PM2_DIR}.zip")).num_timesteps == 400
    scalars, _ = _scalars(tb)
    assert max(step for step, _ in scalars["eval/coverage"]) == 400  # the resumed run's end, logged

    # enjoy reports coverage (automatic for a curriculum run) and the curriculum it loaded beside the model.
    capsys.readouterr()
    launcher.main(["enjoy", "--algo", "trpo", "--env", PM2, "-f", logs, "--no-render", "-n", "50", "--exp-id", "1",
                   "--load-checkpoint", "200"])
    out = capsys.readouterr().out
    checkpoint_state = curriculum_path(os.path.join(run1, "rl_model_200_steps.zip"))
    assert "Coverage: " in out and f"Curriculum ({checkpoint_state})" in out
    coverage = float(out.split("Coverage: ")[1].split()[0])
    assert 0.0 <= coverage <= 1.0

    # plots: PNG files for the three scripts, headless, with the env id as given.
    pytest.importorskip("seaborn")
    png_dir = str(tmp_path / "png")
    written = launcher.plots(["plot_train", "-a", "trpo", "-e", PM2, "-f", logs, "-w", "1", "-y", "success",
                              "--png-dir", png_dir])
    assert "No data available" not in capsys.readouterr().out  # monitor.csv has is_success
    written += launcher.plots(["all_plots", "-a", "trpo", "-e", PM2, "-f", logs, "--no-display",
                               "-o", str(tmp_path / "post"), "--png-dir", png_dir])
    written += launcher.plots(["plot_from_file", "-i", str(tmp_path / "post"), "--png-dir", png_dir])
    names = {os.path.basename(p) for p in written}
    assert any(n.startswith("plot_train_") for n in names) and f"all_plots_Results_{PM2_DIR}.png" in names
    assert any(n.startswith("plot_from_file_") for n in names)
    assert all(os.path.getsize(p) > 0 and p.endswith(".png") for p in written)


def test_goalgail_resume_and_hyperparam_words(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    common = ["train", "--algo", "goalgail", "--env", "FetchReach-v4", "-conf", f"{CONFIGS}/goalgail.yml", "-n",
              "150", "--seed", "1", "-f", "logs", "--demo-episodes", "2", "--verbose", "0"]
    params = ["-params", "learning_starts:100", "buffer_size:2000", "batch_size:32", "demo_batch_size:16",
              "policy_kwargs:dict(net_arch=[16])", "mode:goalgail"]  # a bare word: a string, as meant
    launcher.main([*common, *params])
    launcher.main([*common, "-i", "logs/goalgail/FetchReach-v4_1/FetchReach-v4.zip", *params[:5]])
    from sb3_goalgan.goalgail import GoalGAIL

    model = GoalGAIL.load("logs/goalgail/FetchReach-v4_2/FetchReach-v4.zip", buffer_size=1)
    assert model.num_timesteps == 300 and model.mode == "goalgail"
    # A typo inside replay_buffer_kwargs is named.
    with pytest.raises(SystemExit, match="'demonstration' \\(did you mean 'demonstrations'\\?\\)"):
        launcher.main([*common, "-params", "replay_buffer_kwargs:dict(demonstration='logs/demos/FetchReach-v4.npz')"])


def test_optimize_objective_is_coverage(tmp_path):
    import optuna

    storage = str(tmp_path / "study.log")
    launcher.main(["train", *TRPO, "-n", "400", "--seed", "3", "-f", str(tmp_path / "logs"), "-optimize",
                   "--n-trials", "2", "--n-evaluations", "2", "--storage", storage, "--study-name", "cov",
                   "--no-optim-plots", "--sampler", "random", "--pruner", "none", "-params", TINY_CURRICULUM])
    backend = optuna.storages.journal.JournalFileBackend(storage)
    study = optuna.load_study(study_name="cov", storage=optuna.storages.JournalStorage(backend))
    assert len(study.trials) == 2
    for trial in study.trials:
        coverage = trial.user_attrs["coverage"]
        assert len(coverage) >= 2 and trial.value == coverage[-1] and 0.0 <= trial.value <= 1.0
        assert list(trial.intermediate_values.values()) == coverage


def test_trial_noise_is_kept():
    launcher.register()
    from sb3_goalgan.zoo.hyperparams import convert_goalgail_params

    trial = {"one_minus_gamma": 0.02, "learning_rate": 1e-3, "batch_size_pow": 6, "train_freq": 2, "tau": 0.01,
             "net_arch": "small", "noise_type": "ornstein-uhlenbeck", "noise_std": 0.3, "gail_weight_decay": 0.9}
    params = convert_goalgail_params(trial)
    assert params["noise_type"] == "ornstein-uhlenbeck" and params["noise_std"] == 0.3 and params["batch_size"] == 64


def test_maze_monitor_logs_is_success(tmp_path):
    """As rl-zoo3 builds its envs (training, eval and enjoy's): a ``spec.make`` closure under SB3's Monitor."""
    launcher.register()
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    spec = gym.spec("PointMaze_UMaze-v3")

    def make_env(**kwargs):
        return spec.make(**kwargs)

    env = make_vec_env(make_env, n_envs=1, seed=0, monitor_dir=str(tmp_path), env_kwargs=dict(max_episode_steps=5),
                       monitor_kwargs=dict(info_keywords=("is_success",)))
    env.reset()
    for _ in range(5):
        env.step(np.zeros((1, 2), dtype=np.float32))
    env.close()
    with open(tmp_path / "0.monitor.csv") as f:
        lines = f.read().splitlines()
    assert lines[1].split(",")[-1] == "is_success" and len(lines) == 3


def test_launcher_flags_in_help_errors_and_quiet_import():
    with pytest.raises(SystemExit, match="unknown command 'trian' \\(did you mean 'train'\\?\\)"):
        launcher.main(["trian", "--algo", "trpo"])
    with pytest.raises(SystemExit, match="mode:her"):
        launcher._quote_bare_words(["-params", "mode:her-bc"])
    args = ["-params", "mode:her", "n_steps:10"]
    launcher.register()
    launcher._quote_bare_words(args)
    assert args == ["-params", "mode:'her'", "n_steps:10"]
    out = subprocess.run([sys.executable, "-m", "sb3_goalgan.zoo", "train", "-h"], capture_output=True, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "--goal-method" in out.stdout and "--demo-episodes" in out.stdout and "--trained-agent" in out.stdout
    assert "AdroitHand" not in out.stderr


@pytest.mark.parametrize("algo", ["goalgail_tqc", "goalgail_sac"])
def test_goalgail_on_other_learners_trains_through_the_launcher(tmp_path, monkeypatch, algo):
    """``--algo goalgail_tqc`` / ``goalgail_sac``: the goalGAIL parts on sb3-contrib's TQC / SAC, same YAML."""
    monkeypatch.chdir(tmp_path)
    launcher.main(["train", "--algo", algo, "--env", "FetchReach-v4", "-conf", f"{CONFIGS}/goalgail.yml", "-n",
                   "150", "--seed", "1", "-f", "logs", "--demo-episodes", "2", "--verbose", "0", "-params",
                   "learning_starts:100", "buffer_size:2000", "batch_size:32", "demo_batch_size:16",
                   "policy_kwargs:dict(net_arch=[16])"])
    from sb3_goalgan.goalgail import LEARNERS

    model = LEARNERS[algo.split("_")[1]].load(f"logs/{algo}/FetchReach-v4_1/FetchReach-v4.zip", buffer_size=1)
    assert model.num_timesteps == 150 and model.mode == "goalgail" and model.discriminator is not None


def test_experiment_manager_is_subclassed_not_patched():
    """rl-zoo3's ExperimentManager keeps every method; train() builds the subclass; every patch is listed."""
    import inspect

    import rl_zoo3.train
    from rl_zoo3.exp_manager import ExperimentManager

    from sb3_goalgan.zoo import patches
    from sb3_goalgan.zoo.manager import GoalExperimentManager

    before = dict(vars(ExperimentManager))
    launcher.register()
    launcher.register(demo_episodes=3)
    assert dict(vars(ExperimentManager)) == before
    assert rl_zoo3.train.ExperimentManager.func is GoalExperimentManager  # a partial: --demo-episodes
    assert rl_zoo3.train.ExperimentManager.keywords == {"demo_episodes": 3}
    overridden = {name for name in vars(GoalExperimentManager) if name in vars(ExperimentManager)}
    assert {"setup_experiment", "learn", "save_trained_model", "create_callbacks"} <= overridden
    functions = [name for name, f in vars(patches).items() if inspect.isfunction(f) and not name.startswith("_")]
    assert len(functions) == 5 and all(f":func:`{name}`" in patches.__doc__ for name in functions)
    from rl_zoo3 import __version__

    assert __version__ in patches.CHECKED_RL_ZOO3  # the versions the patches were checked on: what CI installs


def test_yaml_key_errors_name_file_entry_key_and_closest(tmp_path):
    """A misspelled key of a copied goalgan_sac.yml, through the CLI: a short message, no traceback."""
    with open(os.path.join(CONFIGS, "goalgan_sac.yml")) as f:
        text = f.read()
    assert "        n_goals: 20\n" in text
    bad = tmp_path / "my_sac.yml"
    bad.write_text(text.replace("        n_goals: 20\n", "        n_goalz: 20\n"))
    out = subprocess.run([sys.executable, "-m", "sb3_goalgan.zoo", "train", "--algo", "sac", "--env",
                          "PointMaze_UMaze-v3", "-conf", str(bad), "-f", str(tmp_path / "logs")],
                         capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) + len(out.stdout.strip().splitlines()) <= 30, out.stdout + out.stderr  # all the user reads
    assert "Default hyperparameters" not in out.stdout  # the entry's dump comes only once it passed the checks
    assert f"{bad}, entry 'PointMaze_UMaze-v3'" in lines[0] and "GoalGANCallback" in lines[0]
    assert "unknown key 'n_goalz' (did you mean 'n_goals'?)" in out.stderr


@pytest.mark.parametrize(("params", "message"), [
    # A callback's key (the coverage callback's own through **kwargs to its base class).
    (["callback:[{'sb3_goalgan.zoo.callbacks.CoverageEvalCallback': dict(eval_freqq=10)}]"],
     "CoverageEvalCallback:\n  unknown key 'eval_freqq' (did you mean 'eval_freq'?)"),
    # An env wrapper's key.
    (["env_wrapper:[{'sb3_goalgan.goalgan.GoalCurriculumWrapper': dict(reward_typ='negative_sparse')}]"],
     "env_wrapper sb3_goalgan.goalgan.GoalCurriculumWrapper:\n  unknown key 'reward_typ' (did you mean 'reward_type"),
    # A learner hyperparameter, from -params.
    (["learning_startz:10"], "-params, entry 'sb3_goalgan/PointMass2D-v0': hyperparameters of SAC:\n"
                              "  unknown key 'learning_startz' (did you mean 'learning_starts'?)"),
    # The replay buffer's kwargs.
    (["replay_buffer_kwargs:dict(n_sampled_goals=4)"],
     "replay_buffer_kwargs of HerReplayBuffer:\n  unknown key 'n_sampled_goals' (did you mean 'n_sampled_goal'?)"),
    # A curriculum part's setting: the part's own message, with the file and entry.
    (["callback:[{'sb3_goalgan.zoo.callbacks.GoalGANCallback': dict(method=dict(name='goalgan', gan_iteration=2))}]"],
     "-params, entry 'sb3_goalgan/PointMass2D-v0': ValueError: "),
])
def test_every_kwargs_dict_of_an_entry_is_checked(params, message, tmp_path):
    with pytest.raises(SystemExit) as error:
        launcher.main(["train", "--algo", "sac", "--env", PM2, "-conf", f"{CONFIGS}/goalgan_sac.yml", "-n", "10",
                       "-f", str(tmp_path / "logs"), "--verbose", "0", "-params", *params])
    assert message in str(error.value), str(error.value)
    assert len(str(error.value).splitlines()) <= 30


def test_launcher_value_errors_are_argparse_errors_and_help_comes_from_the_registries(capsys):
    from sb3_goalgan.goalgan.samplers import registered_methods

    for argv in (["train", "--demo-episodes", "0"], ["train", "--demo-episodes", "two"],
                 ["train", "--goal-method", "unifrom"], ["enjoy", "--coverage-rollouts", "0"],
                 ["enjoy", "--coverage", "--no-coverage"],
                 ["train", "--goal-method", "uniform", "--env", "FetchReach-v4", "-conf", f"{CONFIGS}/goalgail.yml"]):
        with pytest.raises(SystemExit) as error:
            launcher.main(argv)
        assert error.value.code == 2, argv  # argparse's usage error
    assert "argument --goal-method: invalid choice: 'unifrom'" in capsys.readouterr().err
    text = launcher.train_parser().format_help()
    assert "mega" in registered_methods() and all(method in text for method in registered_methods())
    with open(os.path.join(CONFIGS, "README.md")) as f:
        readme = f.read()
    assert all(f"`{method}`" in readme for method in registered_methods())
