"""The rl-zoo3 launcher: YAML runs of goalGAIL and Goal GAN in rl-zoo3's log layout, enjoy, all_plots, every entry."""

from __future__ import annotations

import argparse
import glob
import os
import sys

import numpy as np
import pytest
import yaml

pytest.importorskip("rl_zoo3")

from sb3_goalgan.zoo import launcher  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIGS = os.path.join(ROOT, "zoo_configs")
PM2 = "sb3_goalgan/PointMass2D-v0"
TINY_CURRICULUM = (
    "callback:[{'sb3_goalgan.zoo.callbacks.GoalGANCallback': dict(n_goals=10, steps_per_iteration=200,"
    " labeler=dict(name='both', n_rollouts=1),"
    " method=dict(name='goalgan', gan_iterations=5, init_gan_iterations=5, init_episodes=2))},"
    " {'sb3_goalgan.zoo.callbacks.CoverageEvalCallback': dict(eval_freq=200)}]"
)




def _run_dir(log_folder: str, algo: str, env: str) -> str:
    dirs = glob.glob(os.path.join(log_folder, algo, env.replace("/", "-") + "_*"))
    assert len(dirs) == 1, dirs
    return dirs[0]


def test_import_keeps_rl_zoo3_out():
    # rl_zoo3 patches gymnasium's TimeLimit on import: neither sb3_goalgan nor sb3_goalgan.zoo may import it.
    import subprocess

    code = "import sb3_goalgan, sb3_goalgan.zoo, sys; print('rl_zoo3' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_register_adds_goalgail():
    launcher.register()
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from rl_zoo3.utils import ALGOS

    from sb3_goalgan.goalgail import GoalGAIL

    assert ALGOS["goalgail"] is GoalGAIL
    assert "goalgail" in HYPERPARAMS_SAMPLER and "goalgail" in HYPERPARAMS_CONVERTER
    import gymnasium as gym

    assert PM2 in gym.registry and "FetchReach-v4" in gym.registry


def test_goalgail_fetchreach_train_enjoy(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the config's demonstrations path (logs/demos/...) is relative
    logs = str(tmp_path / "logs")
    launcher.main(["train", "--algo", "goalgail", "--env", "FetchReach-v4", "-conf", f"{CONFIGS}/goalgail.yml",
                   "-n", "300", "--seed", "1", "-f", logs, "--eval-freq", "150", "--eval-episodes", "2",
                   "--demo-episodes", "2", "--verbose", "0",
                   "-params", "learning_starts:100", "buffer_size:2000", "batch_size:32", "demo_batch_size:16"])
    assert os.path.exists(tmp_path / "logs/demos/FetchReach-v4.npz")  # recorded on demand
    run = _run_dir(logs, "goalgail", "FetchReach-v4")
    for name in ("FetchReach-v4.zip", "evaluations.npz", "0.monitor.csv", "FetchReach-v4/config.yml",
                 "FetchReach-v4/args.yml"):
        assert os.path.exists(os.path.join(run, name)), name
    evals = np.load(os.path.join(run, "evaluations.npz"))
    assert list(evals["timesteps"]) == [150, 300] and evals["successes"].shape == (2, 2)
    with open(os.path.join(run, "0.monitor.csv")) as f:
        assert "is_success" in f.readlines()[1]
    from sb3_goalgan.goalgail import GoalGAIL

    model = GoalGAIL.load(os.path.join(run, "FetchReach-v4.zip"), buffer_size=1)
    assert model.mode == "goalgail" and model.seed == 1 and model.demonstrations.n_episodes == 2

    capsys.readouterr()
    launcher.main(["enjoy", "--algo", "goalgail", "--env", "FetchReach-v4", "-f", logs, "--no-render", "-n", "100"])
    assert "Success rate" in capsys.readouterr().out


def test_goalgan_pointmass_train_enjoy_all_plots(tmp_path, capsys):
    logs = str(tmp_path / "logs")
    launcher.main(["train", "--algo", "trpo", "--env", PM2, "-conf", f"{CONFIGS}/goalgan_trpo.yml", "-n", "600",
                   "--seed", "2", "-f", logs, "--eval-freq", "300", "--eval-episodes", "2", "--verbose", "0",
                   "-params", "n_steps:200", "batch_size:100", TINY_CURRICULUM])
    run = _run_dir(logs, "trpo", PM2)
    from sb3_goalgan.common.results import read_rows as read_results

    rows = read_results(os.path.join(run, "coverage.csv"))
    assert [r["method"] for r in rows] == ["goalgan"] * len(rows) and len(rows) >= 3
    assert {r["env"] for r in rows} == {PM2} and {r["seed"] for r in rows} == {"2"}
    steps = [r["env_steps"] for r in rows]
    assert steps == sorted(steps) and steps[-1] > 600  # learner steps + labelling rollouts
    with open(os.path.join(run, PM2.replace("/", "-"), "config.yml")) as f:
        config = yaml.load(f, Loader=yaml.UnsafeLoader)
    assert "GoalCurriculumWrapper" in str(config)

    capsys.readouterr()
    launcher.main(["enjoy", "--algo", "trpo", "--env", PM2, "-f", logs, "--no-render", "-n", "150"])
    assert "Episode Length" in capsys.readouterr().out

    pytest.importorskip("seaborn")
    import matplotlib

    matplotlib.use("Agg")
    out = str(tmp_path / "post")
    launcher.main(["plots", "-a", "trpo", "-e", PM2.replace("/", "-"), "-f", logs, "--no-display", "-o", out])
    import pickle

    with open(out + ".pkl", "rb") as f:
        post = pickle.load(f)
    curve = post[PM2.replace("/", "-")][f"TRPO-{logs}"]
    assert list(curve["timesteps"]) == [300, 600]


def test_goal_method_override(tmp_path):
    item = launcher.goal_method_override(f"{CONFIGS}/goalgan_trpo.yml", "PointMaze_UMaze-v3", "oracle")
    key, value = item.split(":", 1)
    callbacks = eval(value)  # what rl-zoo3's StoreDict does
    assert key == "callback"
    (name, kwargs), = callbacks[0].items()
    assert name.endswith("GoalGANCallback") and kwargs["method"] == "oracle"
    assert kwargs["adapter_kwargs"] == {"start_cell": "first_free"} and kwargs["n_goals"] == 50
    args = ["--env", "X", "-params", "n_steps:10", "--seed", "0"]
    launcher._add_hyperparam(args, item)
    assert args[:5] == ["--env", "X", "-params", "n_steps:10", item]
    with pytest.raises(SystemExit):
        launcher.goal_method_override(f"{CONFIGS}/goalgail.yml", "FetchReach-v4", "uniform")


def _entries():
    for conf in sorted(glob.glob(os.path.join(CONFIGS, "*.yml"))):
        with open(conf) as f:
            config = yaml.safe_load(f)
        # goalgail.yml / goalgail_<learner>.yml: the algo; goalgan_<algo>.yml (e.g. goalgan_goalgail_tqc.yml): <algo>
        name = os.path.basename(conf)[:-4]
        algo = name if name.startswith("goalgail") else name.split("_", 1)[1]
        for env in config:
            yield pytest.param(conf, algo, env, id=f"{os.path.basename(conf)}:{env}")


def test_configs_cover_the_benchmark_envs():
    envs = {(os.path.basename(c), e) for c, _, e in (p.values for p in _entries())}
    for conf in ("goalgan_trpo.yml", "goalgan_sac.yml"):
        for env in ("PointMaze_UMaze-v3", "PointMaze_Medium-v3", "AntMaze_UMaze-v5",
                    *(f"sb3_goalgan/PointMass{n}D-v0" for n in range(2, 7))):
            assert (conf, env) in envs
    for env in ("FetchPickAndPlace-v4", "FetchPush-v4", "FetchReach-v4"):
        assert ("goalgail.yml", env) in envs


@pytest.mark.parametrize(("conf", "algo", "env"), list(_entries()))
def test_every_entry_builds_its_model(conf, algo, env, tmp_path, monkeypatch):
    """rl-zoo3 reads the entry, builds wrappers, callbacks, envs and the model (no training)."""
    launcher.register()
    monkeypatch.chdir(tmp_path)
    from sb3_goalgan.zoo.manager import GoalExperimentManager

    overrides = {"buffer_size": 1000} if algo in ("goalgail", "goalgail_tqc", "sac") else {}
    manager = GoalExperimentManager(argparse.Namespace(), algo, env, str(tmp_path / "logs"), eval_freq=-1,
                                    hyperparams=overrides, config=conf, seed=0, verbose=0, demo_episodes=1)
    model, _ = manager.setup_experiment()
    try:
        assert type(model).__name__.lower() == algo.replace("_", "")
        with open(conf) as f:
            entry = yaml.safe_load(f)[env]
        # Mazes: the episode ends on success; the U-maze's calibrated 300 steps, the env's own horizon elsewhere.
        horizon = {"PointMaze_UMaze-v3": 300, "PointMaze_Medium-v3": 600, "PointMaze_Large-v3": 800}.get(env, 700)
        if "Maze" in env:
            assert entry["env_kwargs"] == {"continuing_task": False, "max_episode_steps": horizon}
            assert model.env.get_attr("spec")[0].max_episode_steps == horizon
            assert model.env.get_attr("unwrapped")[0].continuing_task is False
        if not algo.startswith("goalgail"):
            from sb3_goalgan.goalgan import GoalCurriculumWrapper

            assert model.env.env_is_wrapped(GoalCurriculumWrapper)[0]
            names = [type(c).__name__ for c in manager.callbacks]
            assert "GoalGANCallback" in names and "CoverageEvalCallback" in names
            coverage = next(c for c in manager.callbacks if type(c).__name__ == "CoverageEvalCallback")
            if "Maze" in env:
                assert coverage.adapter.start_cell is not None
                assert coverage.eval_env.spec.max_episode_steps == horizon  # the YAML's env_kwargs reach it
        assert "info_keywords" in str(entry["monitor_kwargs"])
    finally:
        model.env.close()
