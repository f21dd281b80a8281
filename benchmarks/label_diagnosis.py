"""How well does a Goal GAN job's success model label the goals it was asked about? Read from its checkpoint.

For a point-mass job (``sb3_goalgan/PointMass<N>D-v0``) the truth is known: a goal can be reached iff it lies within
the success radius of the feasible slab. For a maze job (PointMaze, AntMaze) a goal counts as within reach iff it
lies within the success radius of a place the agent's centre can be: a free cell, less the agent's radius next to
walls (PointMaze: its ball, 0.1; AntMaze: taken as 0, which overstates what the Ant reaches).

This script loads the newest checkpoint of a job of ``benchmarks/run.py``
(``<results>/goalgan/checkpoints/<job>/ckpt-*/callback.pt``), then reports

- the attempted goals (the success model's records): the share within reach and the observed success of each side;
- for the last goal set and each ``--bandwidths`` x ``--prior-weights`` setting of
  :class:`~sb3_goalgan.goalgan.success_model.KernelSuccessModel` refitted on the same records: the share of
  unreachable goals labelled too hard, of reachable ones labelled too easy, and the GOID share.

Written as ``<results>/goalgan/label_diagnosis/<job>.json`` and ``.md``, with the command. Example::

    python benchmarks/label_diagnosis.py pointmass-predictor__sb3_goalgan_PointMass4D-v0__goalgan__s0
    python benchmarks/label_diagnosis.py medium_sac__PointMaze_Medium-v3__goalgan__s0
"""

from __future__ import annotations

import argparse
import functools
import glob
import os
import shlex
import sys
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_goalgan.envs  # noqa: F401  (registers the point masses)
from sb3_goalgan.common.io import atomic_write_json, atomic_write_text
from sb3_goalgan.goalgan.callback import read_curriculum_file
from sb3_goalgan.goalgan.labels import GOID, TOO_EASY, TOO_HARD, difficulty_labels
from sb3_goalgan.goalgan.success_model import KernelSuccessModel
from sb3_goalgan.goals import make_adapter

HERE = os.path.dirname(os.path.abspath(__file__))


def reachable(goals: np.ndarray, env: Any) -> np.ndarray:
    """Whether each goal lies within the success radius of the point mass's feasible slab."""
    distance = np.linalg.norm(goals - np.clip(goals, env.feasible_low, env.feasible_high), axis=1)
    return distance <= env.distance_threshold


def maze_reachable(goals: np.ndarray, adapter: Any, agent_radius: float = 0.0) -> np.ndarray:
    """Whether each goal lies within the success radius of a free cell of the maze
    (:class:`~sb3_goalgan.goals.MazeAdapter`) shrunk by ``agent_radius``: where the agent's centre can be.

    Shrinking every free cell on all four sides also shrinks it along borders with free neighbours; a point in that
    gap is within ``agent_radius`` of both cells, far below the success radius, so no reachable goal is lost."""
    half = adapter.scaling / 2 - agent_radius
    low, high = adapter.free_centers - half, adapter.free_centers + half  # (n_cells, 2)
    points = np.asarray(goals, dtype=np.float64)[:, None, :]
    distance = np.linalg.norm(points - np.clip(points, low[None], high[None]), axis=2).min(axis=1)
    return distance <= adapter.distance_threshold


def ground_truth(env_id: str) -> tuple[Callable[[np.ndarray], np.ndarray], np.ndarray, np.ndarray]:
    """For a job's env: the reachability test of goals and the goal box the job's success model normalised with.

    :raises SystemExit: an env without a known reachable set (Fetch)
    """
    if "PointMass" in env_id:
        point_mass = gym.make(env_id).unwrapped
        return functools.partial(reachable, env=point_mass), point_mass.goal_low, point_mass.goal_high
    from sb3_goalgan.experiments.curriculum import default_env_kwargs, is_maze

    if is_maze(env_id):
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        env = gym.make(env_id, **default_env_kwargs(env_id))
        adapter = make_adapter(env)
        point_env = getattr(env.unwrapped, "point_env", None)  # PointMaze: the ball's geom
        radius = float(point_env.model.geom("particle_geom").size[0]) if point_env is not None else 0.0
        return (functools.partial(maze_reachable, adapter=adapter, agent_radius=radius), adapter.goal_low,
                adapter.goal_high)
    raise SystemExit(f"only point-mass and maze jobs have a known reachable set (env {env_id})")


def diagnose(state: dict[str, Any], within_reach: Callable[[np.ndarray], np.ndarray], low: np.ndarray,
             high: np.ndarray, bandwidths: list[str], prior_weights: list[float], r_min: float = 0.1,
             r_max: float = 0.9) -> dict[str, Any]:
    """The numbers above, from a curriculum's saved state (``GoalGANCallback`` state dict), the reachability test
    of its env and the goal box ``low`` / ``high`` of its success model (:func:`ground_truth`)."""
    records, goals = state["labeler"]["success_model"], np.asarray(state["goals"], dtype=np.float64)
    probe = KernelSuccessModel(low, high)
    probe.load_state_dict(records)
    attempted, y, _ = probe.records()
    within, ok = within_reach(attempted), within_reach(goals)
    out: dict[str, Any] = {
        "records": int(len(y)), "attempted_reachable_share": float(within.mean()),
        "success_reachable": float(y[within].mean()) if within.any() else None,
        "success_unreachable": float(y[~within].mean()) if (~within).any() else None,
        "goal_set": int(len(goals)), "goal_set_reachable_share": float(ok.mean()),
        "settings": [],
    }
    for bandwidth in bandwidths:
        for prior_weight in prior_weights:
            model = KernelSuccessModel(low, high, bandwidth="cv" if bandwidth == "cv" else float(bandwidth),
                                       prior_weight=prior_weight)
            model.load_state_dict(records)
            p = model.estimate(goals)
            labels = np.where(np.isnan(p), -1, difficulty_labels(np.nan_to_num(p), r_min, r_max))
            out["settings"].append({
                "bandwidth": bandwidth, "chosen_bandwidth": model.current_bandwidth, "prior_weight": prior_weight,
                "unreachable_too_hard": float(np.mean(labels[~ok] == TOO_HARD)) if (~ok).any() else None,
                "reachable_too_easy": float(np.mean(labels[ok] == TOO_EASY)) if ok.any() else None,
                "goid_share": float(np.mean(labels == GOID)), "unlabelled_share": float(np.mean(labels == -1)),
            })
    return out


def _markdown(job: str, result: dict[str, Any], command: str) -> str:
    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.0f}%"

    def num(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f}"

    lines = [f"# Success-model labels of `{job}`", "", f"`{command}`", "",
             f"Attempted goals (the model's {result['records']} records): {pct(result['attempted_reachable_share'])} "
             f"within reach; observed success {num(result['success_reachable'])} within reach, "
             f"{num(result['success_unreachable'])} beyond. Last goal set: {result['goal_set']} goals, "
             f"{pct(result['goal_set_reachable_share'])} within reach.", "",
             "| bandwidth | chosen | prior weight | unreachable rated too hard | reachable rated too easy | GOID share "
             "| unlabelled |", "|---|---|---|---|---|---|---|"]
    for s in result["settings"]:
        lines.append(f"| {s['bandwidth']} | {s['chosen_bandwidth']:g} | {s['prior_weight']:g} | "
                     f"{pct(s['unreachable_too_hard'])} | {pct(s['reachable_too_easy'])} | {pct(s['goid_share'])} | "
                     f"{pct(s['unlabelled_share'])} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("jobs", nargs="+", help="job names, e.g. pointmass__sb3_goalgan_PointMass4D-v0__goalgan__s0")
    parser.add_argument("--results", default=os.path.join(HERE, "results"))
    parser.add_argument("--bandwidths", nargs="+", default=["0.03", "0.05", "0.1", "cv"])
    parser.add_argument("--prior-weights", nargs="+", type=float, default=[1.0, 0.0])
    args = parser.parse_args(argv)
    command = "python benchmarks/label_diagnosis.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    out_dir = os.path.join(args.results, "goalgan", "label_diagnosis")
    for job in args.jobs:
        env_id = job.split("__")[1].replace("sb3_goalgan_", "sb3_goalgan/", 1)  # job names use "_" for "/"
        within_reach, low, high = ground_truth(env_id)
        ckpts = sorted(glob.glob(os.path.join(args.results, "goalgan", "checkpoints", job, "ckpt-*", "callback.pt")))
        if not ckpts:
            raise SystemExit(f"{job}: no checkpoint under {args.results}/goalgan/checkpoints/{job}")
        state = read_curriculum_file(ckpts[-1])  # weights_only: a checkpoint runs no code
        if state["labeler"].get("success_model") is None:
            raise SystemExit(f"{ckpts[-1]}: the curriculum has no success model")
        result = dict(job=job, checkpoint=os.path.relpath(ckpts[-1], args.results), command=command,
                      **diagnose(state, within_reach, low, high, args.bandwidths, args.prior_weights))
        atomic_write_json(os.path.join(out_dir, f"{job}.json"), result, indent=1)
        atomic_write_text(os.path.join(out_dir, f"{job}.md"), _markdown(job, result, command))
        print(_markdown(job, result, command))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
