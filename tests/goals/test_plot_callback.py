"""The goal-space pictures are a callback of their own: GoalSpacePlotCallback draws through GoalGANCallback's
iteration listeners, and the curriculum alone neither draws nor imports the plotting module."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.env_util import make_vec_env

import sb3_goalgan
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback
from sb3_goalgan.goalgan.labels import GOID
from sb3_goalgan.plotting import GoalSpacePlotCallback, plot_goal_space

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"
PACKAGE = pathlib.Path(sb3_goalgan.__file__).parent
# 64-step rollouts, one outer iteration per rollout: 3 iterations in 192 steps, in a few seconds.
TINY = dict(n_goals=10, steps_per_iteration=64, labeler={"name": "rollouts", "n_rollouts": 1},
            method=dict(name="goalgan", gan_iterations=2, init_gan_iterations=2, init_episodes=1), preset="paper",
            seed=0)


def _model() -> TRPO:
    env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    return TRPO("MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[8]), seed=0)


def _old_picture(out_dir: pathlib.Path):
    """The listener drawing what GoalGANCallback(plot_dir=...) drew before pictures became a callback."""

    def listener(cb: GoalGANCallback, goid_fraction: float) -> None:
        out_dir.mkdir(exist_ok=True)
        plot_goal_space(
            cb.adapter,
            goals=cb.last_labelled_goals,
            labels=cb.last_labels,
            title=f"{cb.method}: iteration {cb.iteration}, {cb.total_env_steps} env steps, GOID {goid_fraction:.2f}",
            out=out_dir / f"goals_{cb.iteration:04d}.png",
        )

    return listener


def test_plot_callback_writes_the_same_picture_every_iteration(tmp_path) -> None:
    cb = GoalGANCallback(**TINY)
    cb.add_iteration_listener(_old_picture(tmp_path / "old"))
    plot_cb = GoalSpacePlotCallback(tmp_path / "goals")
    _model().learn(192, callback=[plot_cb, cb])  # before the curriculum in the list: found at training start
    assert cb.iteration == 3
    names = [f"goals_{i:04d}.png" for i in range(1, cb.iteration + 1)]  # named after the iteration just finished
    assert sorted(p.name for p in (tmp_path / "goals").iterdir()) == names
    assert plot_cb.paths == [str(tmp_path / "goals" / name) for name in names]
    for name in names:  # byte for byte the picture of the former plot_dir
        assert (tmp_path / "goals" / name).read_bytes() == (tmp_path / "old" / name).read_bytes()
    assert plot_cb.curriculum is cb and plot_cb.plot_iteration not in cb.iteration_listeners


def test_curriculum_alone_draws_nothing(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    cb = GoalGANCallback(**TINY)
    seen = []
    assert cb.add_iteration_listener(lambda c, g: seen.append((c.iteration, g))) is not None
    _model().learn(192, callback=cb)
    assert not hasattr(cb, "plot_dir") and not hasattr(cb, "_plot_iteration")
    assert [it for it, _ in seen] == [1, 2, 3] and all(0.0 <= g <= 1.0 for _, g in seen)
    assert not list(tmp_path.rglob("*.png"))
    state = cb.state_dict()  # listeners are not saved
    assert not any("listener" in key for key in state)
    fresh = GoalGANCallback(**TINY)
    path = tmp_path / "curriculum.pt"
    cb.save(str(path))
    fresh.load(str(path))
    assert fresh.iteration_listeners == ()


def test_plot_callback_explicit_curriculum_and_errors(tmp_path) -> None:
    cb = GoalGANCallback(**TINY)
    plot_cb = GoalSpacePlotCallback(tmp_path / "goals", curriculum=cb)
    # nested lists (as learn(..., progress_bar=True) builds) and an explicit curriculum
    _model().learn(128, callback=[CallbackList([cb]), plot_cb])
    assert sorted(p.name for p in (tmp_path / "goals").iterdir()) == ["goals_0001.png", "goals_0002.png"]
    with pytest.raises(ValueError, match="no GoalGANCallback"):
        _model().learn(64, callback=GoalSpacePlotCallback(tmp_path / "none"))
    with pytest.raises(ValueError, match="2 GoalGANCallbacks"):
        _model().learn(64, callback=[GoalGANCallback(**TINY), GoalGANCallback(**TINY),
                                     GoalSpacePlotCallback(tmp_path / "two")])
    with pytest.raises(TypeError, match="GoalGANCallback"):
        GoalSpacePlotCallback(tmp_path, curriculum=object())  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="not callable"):
        cb.add_iteration_listener(None)  # type: ignore[arg-type]


def test_zoo_curriculum_draws_through_the_listener(tmp_path) -> None:
    from stable_baselines3.common.logger import Image, configure

    from sb3_goalgan.zoo.callbacks import GoalGANCallback as ZooGoalGANCallback

    cb = ZooGoalGANCallback(plot_dir=str(tmp_path / "pictures"), **TINY)
    assert len(cb.iteration_listeners) == 1
    model = _model()
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    images = []
    record = model.logger.record

    def recording(key, value, exclude=None):
        if isinstance(value, Image):
            images.append((key, value.image.shape))
        record(key, value, exclude)

    model.logger.record = recording  # type: ignore[method-assign]
    model.learn(128, callback=cb)
    assert sorted(p.name for p in (tmp_path / "pictures").iterdir()) == ["goals_0001.png", "goals_0002.png"]
    assert [key for key, _ in images] == ["curriculum/goal_space"] * 2
    assert all(len(shape) == 3 and shape[2] == 3 for _, shape in images)
    off = ZooGoalGANCallback(plot_dir=False, **TINY)
    assert off.plot_dir is None


def _plotting_imports(path: pathlib.Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.startswith("sb3_goalgan.plotting")]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if module.startswith("sb3_goalgan.plotting") or (
                module == "sb3_goalgan" and any(a.name == "plotting" for a in node.names)
            ):
                found.append(module)
    return found


@pytest.mark.parametrize("layer", ["goalgan", "goalgail", "goals", "envs"])
def test_algorithm_layers_do_not_import_plotting(layer: str) -> None:
    files = sorted((PACKAGE / layer).rglob("*.py"))
    assert files
    assert {str(f.relative_to(PACKAGE)): _plotting_imports(f) for f in files if _plotting_imports(f)} == {}


def test_importing_the_curriculum_loads_no_plotting() -> None:
    code = ("import sys, sb3_goalgan, sb3_goalgan.goalgan.callback; "
            "assert 'sb3_goalgan.plotting' not in sys.modules, 'plotting imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_listener_sees_the_labelled_goals(tmp_path) -> None:
    cb = GoalGANCallback(**TINY)
    calls = []

    @cb.add_iteration_listener
    def check(c: GoalGANCallback, goid_fraction: float) -> None:
        assert c is cb and c.last_labels is not None and c.last_labelled_goals is not None
        calls.append(goid_fraction)
        assert goid_fraction == pytest.approx(float(np.mean(c.last_labels == GOID)) if len(c.last_labels) else 0.0)

    cb.add_iteration_listener(check)  # registered once
    _model().learn(128, callback=cb)
    assert len(calls) == 2
    cb.remove_iteration_listener(check)
    cb.remove_iteration_listener(check)  # no error
    assert cb.iteration_listeners == ()
