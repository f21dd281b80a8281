"""Goal-space maps and learning curves render headless and reject bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sb3_goalgan.common.results import append_row
from sb3_goalgan.goals import make_adapter
from sb3_goalgan.goals.coverage import CoverageResult
from sb3_goalgan.plotting import plot_curves, plot_goal_space


def _fake_result(adapter) -> CoverageResult:
    goals = adapter.feasible_goals()
    per_goal = (np.arange(len(goals)) % 3 == 0).astype(float)
    return CoverageResult(coverage=float(per_goal.mean()), per_goal=per_goal, goals=goals, env_steps=0)


@pytest.mark.parametrize(
    "env_id", ["PointMaze_UMaze-v3", "AntMaze_UMaze-v5", "FetchPickAndPlace-v4", "sb3_goalgan/PointMass4D-v0"]
)
def test_plot_goal_space(env_id: str, tmp_path) -> None:
    adapter = make_adapter(gym.make(env_id))
    rng = np.random.default_rng(0)
    goals = adapter.sample_uniform(rng, 30)
    out = tmp_path / "goals.png"
    fig = plot_goal_space(adapter, _fake_result(adapter), goals, labels=rng.integers(0, 3, 30), out=out)
    ax = fig.axes[0]
    assert out.stat().st_size > 0
    assert len(ax.get_legend().get_texts()) == 3
    ax = plot_goal_space(adapter, goals=goals, labels=["too easy"] * 5 + ["GOID"] * 10 + ["too_hard"] * 15).axes[0]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts == ["too easy (5)", "GOID (10)", "too hard (15)"]
    # Integer labels follow sb3_goalgan.goalgan.labels: 0 too hard, 1 GOID, 2 too easy.
    ax = plot_goal_space(adapter, goals=goals[:3], labels=np.array([0, 0, 2])).axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["too easy (1)", "GOID (0)", "too hard (2)"]


def test_plot_goal_space_bad_labels() -> None:
    adapter = make_adapter(gym.make("sb3_goalgan/PointMass2D-v0"))
    goals = np.zeros((3, 2))
    with pytest.raises(ValueError, match="unknown goal label"):
        plot_goal_space(adapter, goals=goals, labels=["easy", "meh", "hard"])
    with pytest.raises(ValueError, match="labels for"):
        plot_goal_space(adapter, goals=goals, labels=[0, 1])


def test_plot_curves_from_csv(tmp_path) -> None:
    paths = []
    for method in ("goalgan", "uniform"):
        path = tmp_path / f"{method}.csv"
        for seed in range(3):
            for steps in range(0, 5001, 1000):
                row = {"method": method, "env": "PointMaze_UMaze-v3", "seed": seed, "env_steps": steps + seed,
                       "coverage": steps / 5000 * (seed + 1) / 4}
                append_row(path, row, "coverage")
        paths.append(path)
    out = tmp_path / "curves.png"
    ax = plot_curves(paths, out=out, reference={"paper": 0.7}).axes[0]
    assert out.stat().st_size > 0
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "goalgan (n=3)" in labels and "uniform (n=3)" in labels
    assert "PointMaze_UMaze-v3" in ax.get_title()
    assert ax.get_xlabel() == "environment steps"
    mean_line = ax.get_lines()[0]
    assert np.all(np.diff(mean_line.get_xdata()) > 0)


def test_plot_curves_rows_and_errors() -> None:
    rows = [{"method": "m", "env": "e", "seed": "0", "env_steps": s, "coverage": s / 10} for s in range(5)]
    ax = plot_curves(rows, band="sem").axes[0]
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), [0.0, 0.1, 0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match="no rows"):
        plot_curves(rows, env="other")
    with pytest.raises(ValueError, match="missing"):
        plot_curves(rows, metric="success_rate")


def test_fetch_goal_space_has_an_x_y_and_an_x_z_panel(tmp_path) -> None:
    """PickAndPlace's goals in the air: seen from above (x-y) and from the side (x-z), too easy / GOID / too hard
    in both; Push's flat goal space keeps its one x-y panel."""
    adapter = make_adapter(gym.make("FetchPickAndPlace-v4"))
    assert adapter.plot_projections == ((0, 1), (0, 2))
    rng = np.random.default_rng(0)
    goals = adapter.sample_uniform(rng, 30)
    labels = np.array([0] * 10 + [1] * 12 + [2] * 8)
    fig = plot_goal_space(adapter, _fake_result(adapter), goals, labels=labels, title="pnp", out=tmp_path / "g.png")
    xy, xz = fig.axes[:2]
    assert (xy.get_xlabel(), xy.get_ylabel(), xz.get_xlabel(), xz.get_ylabel()) == ("x", "y", "x", "z")
    assert (xy.get_title(), xz.get_title(), fig.get_suptitle()) == ("x-y", "x-z", "pnp")
    low, high = adapter.goal_low, adapter.goal_high
    assert xz.get_ylim()[0] < low[2] < high[2] < xz.get_ylim()[1]  # the box's height, table to 0.45 m above it
    assert xy.get_ylim()[0] < low[1] < high[1] < xy.get_ylim()[1]
    for panel, dim in ((xy, 1), (xz, 2)):
        scatters = [c for c in panel.collections if c.get_offsets().shape[0] and c.get_label().split(" (")[0]
                    in ("too easy", "GOID", "too hard")]
        by_label = {c.get_label(): c.get_offsets() for c in scatters}
        np.testing.assert_allclose(by_label["GOID (12)"], goals[labels == 1][:, [0, dim]])
        np.testing.assert_allclose(by_label["too hard (10)"], goals[labels == 0][:, [0, dim]])
        np.testing.assert_allclose(by_label["too easy (8)"], goals[labels == 2][:, [0, dim]])
    assert xy.get_legend() is not None and xz.get_legend() is None  # one legend for both
    assert (tmp_path / "g.png").stat().st_size > 0

    push = make_adapter(gym.make("FetchPush-v4"))
    fig = plot_goal_space(push, goals=push.sample_uniform(rng, 5))
    assert push.plot_projections == ((0, 1),) and len(fig.axes) == 1
    assert (fig.axes[0].get_xlabel(), fig.axes[0].get_ylabel()) == ("x", "y")
