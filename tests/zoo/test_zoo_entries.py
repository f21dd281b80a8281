"""Every entry of every ``zoo_configs/*.yml`` trains through ``python -m sb3_goalgan.zoo train`` in a subprocess, as
an rl-zoo3 user runs it, at a tiny budget; ``-i`` continues each algorithm family while saving checkpoints and best
models, and ``enjoy`` / ``plots`` read the result.

The budgets are shrunk with ``-params`` only (the learner's batch sizes, the curriculum's iteration sizes, a short
episode horizon so that episodes end and the Monitor logs ``is_success``); everything else is the entry's own.
"""

from __future__ import annotations

import copy
import glob
import os
import subprocess
import sys

import pytest
import yaml

pytest.importorskip("rl_zoo3")
pytestmark = pytest.mark.slow  # a few seconds each (a fresh interpreter per command)

from sb3_goalgan.zoo import launcher  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIGS = os.path.join(ROOT, "zoo_configs")
#: Episode horizon of every tiny run: episodes end (the Monitor's is_success row) within the budget.
HORIZON = 16
#: The learner's and the curriculum's sizes, applied where the entry has them (and the class takes them).
LEARNER_SIZES = {"n_steps": 32, "batch_size": 16, "learning_starts": 32, "buffer_size": 2000, "demo_batch_size": 8,
                 "gradient_steps": 2, "train_freq": 1}
CURRICULUM_SIZES = {"n_goals": 2, "steps_per_iteration": 64, "gan_iterations": 2, "init_gan_iterations": 2,
                    "init_episodes": 1, "n_rollouts": 1}
COVERAGE_SIZES = {"eval_freq": 10**9, "eval_at_start": False}  # one evaluation, at the end
N_TIMESTEPS = 160
TIMEOUT = 300


def _algo(conf: str) -> str:
    # goalgail.yml / goalgail_<learner>.yml: the algo itself; goalgan_<algo>.yml: the curriculum on <algo>.
    name = os.path.basename(conf)[: -len(".yml")]
    return name if name.startswith("goalgail") else name.split("_", 1)[1]


def entries() -> list:
    params = []
    for conf in sorted(glob.glob(os.path.join(CONFIGS, "*.yml"))):
        with open(conf) as f:
            for env in yaml.safe_load(f):
                params.append(pytest.param(conf, _algo(conf), env, id=f"{os.path.basename(conf)}:{env}"))
    return params


def _shrink(value, sizes):
    """``value`` with every key of ``sizes`` it has (at any depth) set to the tiny size."""
    if isinstance(value, dict):
        return {key: sizes[key] if key in sizes else _shrink(item, sizes) for key, item in value.items()}
    if isinstance(value, list):
        return [_shrink(item, sizes) for item in value]
    return value


def _tiny_method(spec):
    """The curriculum's method spec (a name or ``{"name": ..., **settings}``) with the sampler's sizes shrunk, for
    the settings its class takes (they merge with the preset's)."""
    from sb3_goalgan.goalgan.samplers import sampler_class
    from sb3_goalgan.zoo.checks import accepted_keywords

    spec = {"name": spec} if isinstance(spec, str) else dict(spec)
    known = accepted_keywords(sampler_class(spec["name"])) or set()
    spec.update({key: size for key, size in CURRICULUM_SIZES.items() if key in known})
    return spec


def _tiny_callbacks(callbacks) -> list:
    from sb3_goalgan.zoo.checks import accepted_keywords

    tiny = []
    for item in callbacks if isinstance(callbacks, list) else [callbacks]:
        (name, kwargs), = item.items()
        cls_name = name.rsplit(".", 1)[-1]
        sizes = COVERAGE_SIZES if cls_name == "CoverageEvalCallback" else CURRICULUM_SIZES
        kwargs = _shrink(dict(kwargs or {}), sizes)
        module = __import__(name.rsplit(".", 1)[0], fromlist=[cls_name])
        known = accepted_keywords(getattr(module, cls_name)) or set()
        kwargs.update({key: value for key, value in sizes.items() if key in known and key not in kwargs})
        if cls_name == "GoalGANCallback":
            kwargs["method"] = _tiny_method(kwargs.get("method", "goalgan"))
        tiny.append({name: kwargs})
    return tiny


def tiny_params(conf: str, env: str, **extra) -> list[str]:
    """``-params`` items that run the entry at a tiny budget (its own settings otherwise)."""
    entry = launcher.load_config_entry(conf, env)
    params = {key: size for key, size in LEARNER_SIZES.items() if key in entry}
    if "n_envs" in entry:
        params["n_envs"] = 2
    if "replay_buffer_class" in entry:
        params.setdefault("buffer_size", LEARNER_SIZES["buffer_size"])
        params.setdefault("learning_starts", LEARNER_SIZES["learning_starts"])
        params.setdefault("batch_size", LEARNER_SIZES["batch_size"])
    params["env_kwargs"] = {**(entry.get("env_kwargs") or {}), "max_episode_steps": HORIZON}
    if entry.get("callback"):
        params["callback"] = _tiny_callbacks(copy.deepcopy(entry["callback"]))
    params.update(extra)
    return ["-params", *(f"{key}:{value!r}" for key, value in params.items())]


def zoo(*args: str, cwd: str) -> subprocess.CompletedProcess:
    """``python -m sb3_goalgan.zoo ARGS`` in ``cwd`` (asserting success, with its output on failure)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg", "PYTHONPATH": ROOT}
    out = subprocess.run([sys.executable, "-m", "sb3_goalgan.zoo", *args], cwd=cwd, capture_output=True, text=True,
                         env=env, timeout=TIMEOUT)
    assert out.returncode == 0, f"{' '.join(args)}\n--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-5000:]}"
    return out


def _run_dir(logs: str, algo: str, env: str, n: int = 1) -> str:
    return os.path.join(logs, algo, f"{env.replace('/', '-')}_{n}")


@pytest.mark.parametrize(("conf", "algo", "env"), entries())
def test_every_entry_trains_through_the_cli(conf, algo, env, tmp_path):
    zoo("train", "--algo", algo, "--env", env, "-conf", conf, "-n", str(N_TIMESTEPS), "--seed", "0", "-f", "logs",
        "--eval-freq", str(N_TIMESTEPS // 2), "--eval-episodes", "1", "--demo-episodes", "1", "--verbose", "0",
        *tiny_params(conf, env), cwd=str(tmp_path))
    run = _run_dir(str(tmp_path / "logs"), algo, env)
    name = env.replace("/", "-")
    assert os.path.exists(os.path.join(run, f"{name}.zip"))
    with open(os.path.join(run, "0.monitor.csv")) as f:
        lines = f.read().splitlines()
    assert lines[1].split(",")[-1] == "is_success" and len(lines) >= 3  # episodes ended and were logged
    if "callback" in launcher.load_config_entry(conf, env):
        from sb3_goalgan.zoo.callbacks import curriculum_path

        assert os.path.exists(curriculum_path(os.path.join(run, f"{name}.zip")))
        assert os.path.exists(os.path.join(run, "coverage.csv"))


#: One entry per algorithm family: goalGAIL on each learner's YAML, an on-policy learner and SAC with the curriculum.
FAMILIES = [
    pytest.param("goalgail.yml", "goalgail", "FetchReach-v4", id="goalgail-FetchReach"),
    pytest.param("goalgail_tqc.yml", "goalgail_tqc", "FetchPush-v4", id="goalgail_tqc-FetchPush"),
    pytest.param("goalgan_trpo.yml", "trpo", "PointMaze_UMaze-v3", id="trpo-curriculum-PointMaze_UMaze"),
    pytest.param("goalgan_sac.yml", "sac", "sb3_goalgan/PointMass2D-v0", id="sac-curriculum-PointMass2D"),
]


@pytest.mark.parametrize(("conf", "algo", "env"), FAMILIES)
def test_continue_with_saves_then_enjoy_and_plots(conf, algo, env, tmp_path):
    """``-i`` from a checkpoint with ``-tb --save-freq --eval-freq``: the step counts (and the curriculum) go on, every
    save works, tensorboard gets a new folder; ``enjoy`` and ``plots`` read the runs."""
    conf = os.path.join(CONFIGS, conf)
    name = env.replace("/", "-")
    logs = str(tmp_path / "logs")
    flags = ["--algo", algo, "--env", env, "-conf", conf, "--seed", "0", "-f", "logs", "-tb", "tb", "--save-freq", "64",
             "--eval-freq", "64", "--eval-episodes", "1", "--demo-episodes", "1", "--verbose", "0",
             *tiny_params(conf, env)]
    zoo("train", "-n", "128", *flags, cwd=str(tmp_path))
    run1 = _run_dir(logs, algo, env, 1)
    checkpoint = os.path.join(run1, "rl_model_64_steps.zip")
    out = zoo("train", "-n", "128", "-i", checkpoint, *flags, cwd=str(tmp_path))
    run2 = _run_dir(logs, algo, env, 2)
    # The counts go on from the checkpoint's 64 steps: checkpoints at 128 and 192, the end at 192.
    for model in ("rl_model_128_steps.zip", "rl_model_192_steps.zip", "best_model.zip", f"{name}.zip"):
        assert os.path.exists(os.path.join(run2, model)), model
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(os.path.join(run2, f"{name}.zip"), load_data=True)
    assert data["num_timesteps"] == 192
    if "callback" in launcher.load_config_entry(conf, env):
        from sb3_goalgan.zoo.callbacks import curriculum_path

        assert "Continuing the curriculum" in out.stdout
        for model in ("rl_model_128_steps.zip", "best_model.zip", f"{name}.zip"):
            assert os.path.exists(curriculum_path(os.path.join(run2, model))), model
    runs = sorted(os.path.basename(p) for p in glob.glob(str(tmp_path / "tb" / name / "*")))
    assert len(runs) == 2, runs  # the continued run logs into a folder of its own

    out = zoo("enjoy", "--algo", algo, "--env", env, "-f", "logs", "--exp-id", "2", "--no-render", "-n", "20",
              cwd=str(tmp_path))
    if "callback" in launcher.load_config_entry(conf, env):
        assert "Coverage: " in out.stdout and "Curriculum (" in out.stdout
    pytest.importorskip("seaborn")
    zoo("plots", "all_plots", "-a", algo, "-e", env, "-f", "logs", "--no-display", "-o", "post", "--png-dir", "png",
        cwd=str(tmp_path))
    zoo("plots", "plot_train", "-a", algo, "-e", env, "-f", "logs", "-w", "1", "-y", "success", "--png-dir", "png",
        cwd=str(tmp_path))
    pngs = glob.glob(str(tmp_path / "png" / "*.png"))
    assert any("all_plots_" in p for p in pngs) and any("plot_train_" in p for p in pngs), pngs
