"""Figures for Goal GAN experiments (Florensa et al., ICML 2018): goal-space maps (Fig. 2-style) and learning curves.

Figures are built on :class:`matplotlib.figure.Figure` with an Agg canvas rather than through ``pyplot``, so the
module never changes the global backend and works headless (training jobs, CI). The plotting functions return the
:class:`~matplotlib.figure.Figure` (save it with ``fig.savefig``; no ``plt.close`` needed, pyplot never holds it).

:class:`GoalSpacePlotCallback` draws the curriculum's goal space during training, one picture per outer iteration
of a :class:`~sb3_goalgan.goalgan.callback.GoalGANCallback`, through that callback's iteration listeners: the
curriculum does not import this module.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EventCallback

from sb3_goalgan.common.results import read_rows
from sb3_goalgan.common.stats import bootstrap_ci
from sb3_goalgan.goalgan.callback import GoalGANCallback
from sb3_goalgan.goalgan.labels import GOID, TOO_EASY, TOO_HARD
from sb3_goalgan.goals.base import GoalAdapter
from sb3_goalgan.goals.coverage import CoverageResult

#: Goal labels of Goal GAN's GOID criterion (Sec. 4.1), same integers as :mod:`sb3_goalgan.goalgan.labels`:
#: 0 too hard (success < R_min), 1 GOID, 2 too easy (success > R_max).
LABEL_NAMES = {TOO_HARD: "too hard", GOID: "GOID", TOO_EASY: "too easy"}
LABEL_COLORS = {TOO_HARD: "tab:red", GOID: "tab:orange", TOO_EASY: "tab:blue"}
_LABEL_ALIASES = {
    "too hard": TOO_HARD,
    "too_hard": TOO_HARD,
    "hard": TOO_HARD,
    "goid": GOID,
    "good": GOID,
    "intermediate": GOID,
    "too easy": TOO_EASY,
    "too_easy": TOO_EASY,
    "easy": TOO_EASY,
}

METRIC_LABELS = {"coverage": "coverage (fraction of feasible grid goals reached)"}


def new_axes(figsize: tuple[float, float] = (6.0, 5.0)) -> Axes:
    """A fresh axis on an Agg-backed figure (``ax.figure.savefig`` works without pyplot)."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def _label_indices(labels: Sequence[Any] | np.ndarray) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.dtype.kind in "iub":
        idx = labels.astype(int)
    else:
        try:
            idx = np.array([_LABEL_ALIASES[str(label).strip().lower()] for label in labels], dtype=int)
        except KeyError as err:
            raise ValueError(
                f"unknown goal label {err.args[0]!r}; use 0/1/2 or one of {sorted(_LABEL_ALIASES)}"
            ) from err
    if idx.size and (idx.min() < 0 or idx.max() > 2):
        raise ValueError("integer labels must be 0 (too hard), 1 (GOID) or 2 (too easy)")
    return idx


def _project(points: np.ndarray, dims: tuple[int, int] = (0, 1)) -> np.ndarray:
    """The coordinates ``dims`` of ``points`` (a zero second coordinate for 1-D goals)."""
    points = np.asarray(points, dtype=np.float64)
    points = points.reshape(len(points), -1)
    if points.shape[1] == 1:
        return np.concatenate([points, np.zeros_like(points)], axis=1)
    return points[:, list(dims)]


def _grid_step(values: np.ndarray) -> float:
    unique = np.unique(np.round(values, 6))
    diffs = np.diff(unique)
    return float(diffs.min()) if len(diffs) else 1.0


def _axis_name(adapter: GoalAdapter, dim: int) -> str:
    if adapter.axis_names is not None:
        return adapter.axis_names[dim]
    return ("x", "y")[dim] if adapter.goal_dim == 2 else f"goal dim {dim}"


def plot_goal_space(
    adapter: GoalAdapter,
    coverage_result: CoverageResult | None = None,
    goals: np.ndarray | None = None,
    labels: Sequence[Any] | np.ndarray | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    out: str | os.PathLike[str] | None = None,
) -> Figure:
    """The Goal GAN goal-space figure: walls / feasible region, coverage map, and current goals by label.

    One panel per projection of the adapter (:attr:`~sb3_goalgan.goals.base.GoalAdapter.plot_projections`): the
    first two axes for the N-dim point mass and the mazes, x-y (from above) and x-z (from the side) for Fetch's goals
    in the air. Coverage cells that collapse onto the same projected point show their mean success.

    :param adapter: draws the env's walls or feasible region and gives the axis limits
    :param coverage_result: per-goal success on the coverage grid, drawn as a heat map (white 0 -> green 1)
    :param goals: current training goals, shape ``(n, goal_dim)``, drawn as dots
    :param labels: one per goal: ``0`` too hard / ``1`` GOID / ``2`` too easy (as
        :func:`sb3_goalgan.goalgan.labels.difficulty_labels`), or the strings ``"too hard"``/``"GOID"``/``"too easy"``
        (GOID criterion, Sec. 4.1); ``None`` draws all goals in one colour
    :param ax: axis to draw the first projection on; ``None`` for a new figure with every projection
    :param title: the title (of the figure, if it has several panels); ``None`` for a default naming the projection
    :param out: save the figure there (format from the extension)
    :return: the figure (``fig.axes[k]`` is the map of projection ``k``, the colour bars follow them)
    """
    projections = adapter.plot_projections if ax is None else adapter.plot_projections[:1]
    if ax is None:
        fig = Figure(figsize=(6.0 * len(projections), 5.0), layout="constrained")
        FigureCanvasAgg(fig)
        axes = [fig.add_subplot(1, len(projections), k + 1) for k in range(len(projections))]
    else:
        axes = [ax]
    idx = None
    if goals is not None and len(goals) and labels is not None:
        idx = _label_indices(labels)
        if len(idx) != len(goals):
            raise ValueError(f"got {len(idx)} labels for {len(goals)} goals")
    for k, (panel, dims) in enumerate(zip(axes, projections)):
        _goal_space_panel(adapter, panel, dims, coverage_result, goals, idx, legend=k == 0)
        if len(axes) > 1:
            panel.set_title(f"{_axis_name(adapter, dims[0])}-{_axis_name(adapter, dims[1])}")
    if title is None:
        title = "Goal space"
        if adapter.goal_dim > 2 and len(axes) == 1:
            title += f" (projection on dims {projections[0][0]}, {projections[0][1]} of {adapter.goal_dim})"
    if len(axes) > 1:
        axes[0].figure.suptitle(title)
    else:
        axes[0].set_title(title)
    if out is not None:
        axes[0].figure.savefig(out, dpi=120)
    return axes[0].figure


def _goal_space_panel(adapter: GoalAdapter, ax: Axes, dims: tuple[int, int], coverage_result: CoverageResult | None,
                      goals: np.ndarray | None, idx: np.ndarray | None, legend: bool) -> None:
    """One projection of :func:`plot_goal_space` (``idx``: the goals' label indices, or None)."""
    adapter.draw(ax, dims=dims)
    if coverage_result is not None and len(coverage_result.goals):
        xy = _project(coverage_result.goals, dims)
        # Average goals that share a projected position (extra dims of the point mass, the third axis of Fetch).
        keys, inverse = np.unique(np.round(xy, 6), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        success = np.bincount(inverse, weights=coverage_result.per_goal) / np.bincount(inverse)
        wx, wy = _grid_step(keys[:, 0]), _grid_step(keys[:, 1])
        if adapter.goal_dim == 1:
            wy = wx
        cells = [Rectangle((x - wx / 2, y - wy / 2), wx, wy) for x, y in keys]
        collection = PatchCollection(cells, cmap="Greens", edgecolor="none", alpha=0.85, zorder=1)
        collection.set_array(success)
        collection.set_clim(0.0, 1.0)
        ax.add_collection(collection)
        cbar = ax.figure.colorbar(collection, ax=ax, shrink=0.8)
        cbar.set_label(f"success rate (coverage {coverage_result.coverage:.2f})")

    if goals is not None and len(goals):
        xy = _project(goals, dims)
        if idx is None:
            ax.scatter(xy[:, 0], xy[:, 1], s=8, color="tab:purple", label="goals", zorder=3)
        else:
            for k in (TOO_EASY, GOID, TOO_HARD):
                name, color = LABEL_NAMES[k], LABEL_COLORS[k]
                mask = idx == k
                ax.scatter(xy[mask, 0], xy[mask, 1], s=8, color=color, label=f"{name} ({mask.sum()})", zorder=3)
        if legend:
            ax.legend(loc="upper right", fontsize="small", framealpha=0.8)
    ax.set_xlabel(_axis_name(adapter, dims[0]))
    ax.set_ylabel(_axis_name(adapter, dims[1]) if adapter.goal_dim > 1 else "goal dim 1")


def plot_curriculum_iteration(
    curriculum: GoalGANCallback,
    goid_fraction: float,
    out: str | os.PathLike[str] | None = None,
) -> Figure:
    """The goal-space picture of a curriculum's last outer iteration: walls / feasible region and the goals just
    labelled, coloured too easy / GOID / too hard (the paper's Fig. 2 without the coverage map).

    Meant to be called from an iteration listener (:meth:`GoalGANCallback.add_iteration_listener`), whose
    arguments it takes.

    :param curriculum: the curriculum after an outer iteration (its adapter, last labelled goals and labels)
    :param goid_fraction: the iteration's GOID share, shown in the title
    :param out: save the figure there
    :return: the figure
    """
    return plot_goal_space(
        curriculum.adapter,
        goals=curriculum.last_labelled_goals,
        labels=curriculum.last_labels,
        title=f"{curriculum.method}: iteration {curriculum.iteration}, {curriculum.total_env_steps} env steps, "
        f"GOID {goid_fraction:.2f}",
        out=out,
    )


def _find_curricula(callback: BaseCallback | None, found: list[GoalGANCallback]) -> list[GoalGANCallback]:
    """Every :class:`GoalGANCallback` in a callback tree (lists and event callbacks' children), each once."""
    if isinstance(callback, GoalGANCallback):
        if all(callback is not c for c in found):
            found.append(callback)
    elif isinstance(callback, CallbackList):
        for child in callback.callbacks:
            _find_curricula(child, found)
    if isinstance(callback, EventCallback):
        _find_curricula(callback.callback, found)
        # EvalCallback keeps a second child of its own
        _find_curricula(getattr(callback, "callback_on_new_best", None), found)
    return found


class GoalSpacePlotCallback(BaseCallback):
    """One goal-space picture per outer iteration of a Goal GAN curriculum, ``<plot_dir>/goals_<iteration>.png``
    (``goals_0001.png`` after the first iteration; :func:`plot_curriculum_iteration`).

    Give it to ``learn`` beside the curriculum, ``model.learn(..., callback=[curriculum, GoalSpacePlotCallback(
    "pictures")])``: at the start of training it finds the :class:`GoalGANCallback` among the callbacks of the
    same ``learn`` call (in any order, also inside nested lists) unless one is given, and registers an iteration
    listener with it (:meth:`GoalGANCallback.add_iteration_listener`), removed again at the end of training, so
    that pictures are drawn only while this callback takes part in training.

    :param plot_dir: folder of the pictures (created when the first one is written)
    :param curriculum: the curriculum to draw; None: the one given to the same ``learn`` call (there must be
        exactly one)
    :param dpi: resolution of the saved pictures
    :param verbose: 1 prints the path of each picture
    """

    def __init__(
        self,
        plot_dir: str | os.PathLike[str],
        curriculum: GoalGANCallback | None = None,
        dpi: int = 120,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if curriculum is not None and not isinstance(curriculum, GoalGANCallback):
            raise TypeError(f"GoalSpacePlotCallback: curriculum must be a GoalGANCallback, got {curriculum!r}")
        self.plot_dir = os.fspath(plot_dir)
        self.dpi = dpi
        self._given_curriculum = curriculum
        self.curriculum: GoalGANCallback | None = curriculum
        #: The pictures written so far, in order.
        self.paths: list[str] = []

    def _find_curriculum(self) -> GoalGANCallback:
        if self._given_curriculum is not None:
            return self._given_curriculum
        # SB3's learn() hands its locals to on_training_start; "callback" is the root of this learn call's callbacks.
        root = self.locals.get("callback") if isinstance(self.locals, dict) else None
        found = _find_curricula(root if isinstance(root, BaseCallback) else None, [])
        if len(found) != 1:
            what = "no GoalGANCallback" if not found else f"{len(found)} GoalGANCallbacks"
            raise ValueError(
                f"GoalSpacePlotCallback found {what} among the callbacks of this learn() call: pass it in the same "
                "callback list (model.learn(..., callback=[curriculum, plot_callback])) or give it as "
                "GoalSpacePlotCallback(plot_dir, curriculum=...)"
            )
        return found[0]

    def _on_training_start(self) -> None:
        curriculum = self._find_curriculum()
        if self.curriculum is not None and self.curriculum is not curriculum:
            self.curriculum.remove_iteration_listener(self.plot_iteration)
        self.curriculum = curriculum
        curriculum.add_iteration_listener(self.plot_iteration)

    def _on_training_end(self) -> None:
        if self.curriculum is not None:
            self.curriculum.remove_iteration_listener(self.plot_iteration)

    def _on_step(self) -> bool:
        return True

    def plot_iteration(self, curriculum: GoalGANCallback, goid_fraction: float) -> None:
        """The iteration listener: write the picture of ``curriculum``'s last outer iteration."""
        os.makedirs(self.plot_dir, exist_ok=True)
        path = os.path.join(self.plot_dir, f"goals_{curriculum.iteration:04d}.png")
        figure = plot_curriculum_iteration(curriculum, goid_fraction)
        figure.savefig(path, dpi=self.dpi)
        self.paths.append(path)
        if self.verbose >= 1:
            print(f"[GoalSpacePlotCallback] {path}")


def _load_rows(sources: Any) -> list[dict[str, Any]]:
    if isinstance(sources, (str, os.PathLike)):
        return read_rows(sources)
    sources = list(sources)
    if sources and isinstance(sources[0], Mapping):
        return [dict(row) for row in sources]
    return read_rows(sources)


def _mean_band(curves: list[tuple[np.ndarray, np.ndarray]], band: str) -> tuple[np.ndarray, ...]:
    """Mean and band of per-seed curves, interpolated onto the union of their steps within the common range."""
    if len(curves) == 1:
        x, y = curves[0]
        return x, y, y, y
    lo = max(x.min() for x, _ in curves)
    hi = min(x.max() for x, _ in curves)
    grid = np.unique(np.concatenate([x for x, _ in curves]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    if len(grid) == 0:  # seeds' step ranges do not overlap: fall back to the union
        grid = np.unique(np.concatenate([x for x, _ in curves]))
    ys = np.stack([np.interp(grid, x, y) for x, y in curves])
    mean = ys.mean(axis=0)
    if band == "minmax":
        return grid, mean, ys.min(axis=0), ys.max(axis=0)
    if band == "ci95":
        low, high = bootstrap_ci(ys)
        return grid, mean, low, high
    spread = ys.std(axis=0, ddof=1)
    if band == "sem":
        spread = spread / np.sqrt(len(curves))
    elif band != "std":
        raise ValueError(f"band must be 'std', 'sem', 'ci95' or 'minmax', got {band!r}")
    return grid, mean, mean - spread, mean + spread


def plot_curves(
    sources: str | os.PathLike[str] | Iterable[str | os.PathLike[str]] | Iterable[Mapping[str, Any]],
    metric: str = "coverage",
    out: str | os.PathLike[str] | None = None,
    ax: Axes | None = None,
    env: str | None = None,
    reference: Mapping[str, float] | None = None,
    band: str = "std",
    title: str | None = None,
) -> Figure:
    """``metric`` against environment steps, one line per method: mean over seeds with a shaded band.

    :param sources: results CSV path(s) (``method,env,seed,env_steps,<metric>`` columns) or rows as dicts
    :param metric: column to plot
    :param out: save the figure there
    :param ax: axis to draw on; ``None`` for a new figure
    :param env: keep only this env's rows; ``None`` keeps all (lines are then named ``method (env)`` if several)
    :param reference: horizontal reference levels, ``{name: value}`` (e.g. the paper's final coverage)
    :param band: ``"std"`` (default), ``"sem"`` (standard error), ``"ci95"`` (95% percentile bootstrap interval of
        the mean, :func:`sb3_goalgan.common.stats.bootstrap_ci`) or ``"minmax"`` over seeds
    :param title: axis title; ``None`` for a default
    :return: the figure (``fig.axes[0]`` is the plot)
    """
    rows = [r for r in _load_rows(sources) if env is None or r.get("env") == env]
    if not rows:
        raise ValueError(f"plot_curves: no rows{'' if env is None else f' for env {env!r}'}")
    missing = [r for r in rows if metric not in r]
    if missing:
        raise ValueError(f"plot_curves: column {metric!r} missing (columns: {sorted(missing[0])})")
    envs = sorted({str(r.get("env", "")) for r in rows})
    per_run: dict[tuple[str, str], dict[str, list[tuple[int, float]]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        per_run[(str(r["method"]), str(r.get("env", "")))][str(r.get("seed", ""))].append(
            (int(r["env_steps"]), float(r[metric]))
        )

    ax = ax if ax is not None else new_axes((7.0, 4.5))
    for method, env_id in sorted(per_run):
        curves = []
        for points in per_run[(method, env_id)].values():
            points.sort()
            steps = np.array([p[0] for p in points], dtype=np.float64)
            values = np.array([p[1] for p in points], dtype=np.float64)
            curves.append((steps, values))
        x, mean, low, high = _mean_band(curves, band)
        name = method if len(envs) == 1 else f"{method} ({env_id})"
        name += f" (n={len(curves)})"
        (line,) = ax.plot(x, mean, label=name, marker="." if len(x) < 30 else None)
        if len(curves) > 1:
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2, linewidth=0)

    handles: list[Any] = []
    for name, value in (reference or {}).items():
        ax.axhline(float(value), linestyle="--", linewidth=1.0, color="0.4")
        ax.annotate(
            f"{name}: {value:g}",
            xy=(1.0, float(value)),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 3),
            textcoords="offset points",
            ha="right",
            fontsize="small",
            color="0.3",
        )
    if reference:
        handles.append(Line2D([], [], linestyle="--", color="0.4", label="reference"))

    ax.set_xlabel("environment steps")
    ax.set_ylabel(METRIC_LABELS.get(metric, metric))
    if metric == "coverage":
        ax.set_ylim(-0.02, 1.02)
    if title is None:
        title = f"{metric} vs environment steps"
        if len(envs) == 1 and envs[0]:
            title += f" on {envs[0]}"
    ax.set_title(title)
    band_name = {"std": "mean ± 1 std", "sem": "mean ± 1 s.e.m.", "ci95": "mean, 95% bootstrap CI",
                 "minmax": "mean, min-max"}[band]
    ax.legend(
        handles=ax.get_legend_handles_labels()[0] + handles,
        title=f"{band_name} over seeds",
        fontsize="small",
        title_fontsize="small",
        loc="best",
    )
    ax.grid(True, alpha=0.3)
    if out is not None:
        ax.figure.savefig(out, dpi=120)
    return ax.figure


__all__ = [
    "GoalSpacePlotCallback",
    "plot_goal_space",
    "plot_curriculum_iteration",
    "plot_curves",
    "new_axes",
    "LABEL_NAMES",
    "LABEL_COLORS",
]
