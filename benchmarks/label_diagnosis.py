"""How well does a Goal GAN job's success model label the goals it was asked about? Read from its checkpoint.

For a point-mass job (``sb3_goalgan/PointMass<N>D-v0``) the truth is known: a goal can be reached iff it lies within
the success radius of the feasible slab. This script loads the newest checkpoint of a job of
``benchmarks/run.py`` (``<results>/goalgan/checkpoints/<job>/ckpt-*/callback.pt``), then reports

- the attempted goals (the success model's records): the share within reach and the observed success of each side;
- for the last goal set and each ``--bandwidths`` x ``--prior-weights`` setting of
  :class:`~sb3_goalgan.goalgan.success_model.KernelSuccessModel` refitted on the same records: the share of
  unreachable goals labelled too hard, of reachable ones labelled too easy, and the GOID share.

Written as ``<results>/goalgan/label_diagnosis/<job>.json`` and ``.md``, with the command. Example::

    python benchmarks/label_diagnosis.py pointmass-predictor__sb3_goalgan_PointMass4D-v0__goalgan__s0
"""

from __future__ import annotations

import argparse
import glob
import os
import shlex
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

import sb3_goalgan.envs  # noqa: F401  (registers the point masses)
from sb3_goalgan.common.io import atomic_write_json, atomic_write_text
from sb3_goalgan.goalgan.labels import GOID, TOO_EASY, TOO_HARD, difficulty_labels
from sb3_goalgan.goalgan.success_model import KernelSuccessModel

HERE = os.path.dirname(os.path.abspath(__file__))


def reachable(goals: np.ndarray, env: Any) -> np.ndarray:
    """Whether each goal lies within the success radius of the point mass's feasible slab."""
    distance = np.linalg.norm(goals - np.clip(goals, env.feasible_low, env.feasible_high), axis=1)
    return distance <= env.distance_threshold


def diagnose(state: dict[str, Any], env: Any, bandwidths: list[str], prior_weights: list[float],
             r_min: float = 0.1, r_max: float = 0.9) -> dict[str, Any]:
    """The numbers above, from a curriculum's saved state (``GoalGANCallback`` state dict) and the point mass
    (:class:`~sb3_goalgan.envs.PointMassEnv`) its job ran on."""
    records, goals = state["success_model"], np.asarray(state["goals"], dtype=np.float64)
    low, high = env.goal_low, env.goal_high
    probe = KernelSuccessModel(low, high)
    probe.load_state_dict(records)
    attempted, y, _ = probe.records()
    within, ok = reachable(attempted, env), reachable(goals, env)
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

    lines = [f"# Success-model labels of `{job}`", "", f"`{command}`", "",
             f"Attempted goals (the model's {result['records']} records): {pct(result['attempted_reachable_share'])} "
             f"within reach; observed success {result['success_reachable']:.2f} within reach, "
             f"{result['success_unreachable']:.2f} beyond. Last goal set: {result['goal_set']} goals, "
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
        env = job.split("__")[1]
        if "PointMass" not in env:
            raise SystemExit(f"{job}: only point-mass jobs have a known reachable set (env {env})")
        ckpts = sorted(glob.glob(os.path.join(args.results, "goalgan", "checkpoints", job, "ckpt-*", "callback.pt")))
        if not ckpts:
            raise SystemExit(f"{job}: no checkpoint under {args.results}/goalgan/checkpoints/{job}")
        state = th.load(ckpts[-1], weights_only=False)
        if state.get("success_model") is None:
            raise SystemExit(f"{ckpts[-1]}: the curriculum has no success model")
        point_mass = gym.make(env.replace("sb3_goalgan_", "sb3_goalgan/", 1)).unwrapped  # job names use "_"
        result = dict(job=job, checkpoint=os.path.relpath(ckpts[-1], args.results), command=command,
                      **diagnose(state, point_mass, args.bandwidths, args.prior_weights))
        atomic_write_json(os.path.join(out_dir, f"{job}.json"), result, indent=1)
        atomic_write_text(os.path.join(out_dir, f"{job}.md"), _markdown(job, result, command))
        print(_markdown(job, result, command))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
