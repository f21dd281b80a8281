"""The curriculum's presets: the settings the package's results back, per learner family, as data.

``GoalGANCallback(method="goalgan")`` with nothing else takes, when it is attached to a learner, the preset of that
learner's family (:func:`learner_family`): ``"on_policy"`` (TRPO, PPO: no replay buffer) or ``"off_policy_her"``
(an SB3 ``OffPolicyAlgorithm``, measured with ``HerReplayBuffer``); ``preset="paper"`` gives the paper's settings
(Florensa et al., ICML 2018). Every argument given to the callback overrides its preset (a part of the same name
merges its keyword arguments, another name replaces it; ``guards=[]`` turns the preset's guards off).

A preset holds the size of the goal sets and of the outer iterations, and per method its sampler's keyword
arguments (``method``), its ``labeler``, its ``guards`` and the GAN's ``gan_kwargs``; a method without an entry
takes its classes' defaults with episode labels and no guards (the baselines: their settings are the suites', and
nothing about them was measured to differ). Each entry names the result rows that back it (``evidence``, in
``README.md``'s results table and ``benchmarks/results/goalgan/README.md``); :func:`describe_presets` lists them for
the README's "which to use" table.
"""

from __future__ import annotations

import copy
from typing import Any

from sb3_goalgan.goalgan.parts import closest

#: The learner families with a preset of their own.
FAMILIES = ("on_policy", "off_policy_her")
#: What ``preset="auto"`` (the default) means: the learner family's preset, chosen when the callback is attached.
AUTO = "auto"

# LSGAN targets: the paper's a = -1, b = 1, c = 0; the original code's c = 1, measured far better on every suite
# ("Why these settings" in benchmarks/results/goalgan/README.md).
_GAN_C1 = {"c": 1.0}

PRESETS: dict[str, dict[str, Any]] = {
    # On-policy learners (TRPO, PPO). Labels from the training episodes topped up with one rollout per goal, the
    # GAN's c = 1 and goal noise of 0.1 goal-box half-widths, no guards: the `pointmass` suite (TRPO, 3 seeds), where
    # the success model's free labels and the guards measured worse (benchmarks/results/goalgan/README.md), so they
    # are not in this preset.
    "on_policy": {
        "description": "on-policy learners (TRPO, PPO)",
        "n_goals": 200,
        "steps_per_iteration": 20_000,
        "methods": {
            "goalgan": {
                "method": {"gan_iterations": 200, "init_gan_iterations": 500, "init_episodes": 20,
                           "goal_noise_std": 0.1},
                "labeler": {"name": "both", "n_rollouts": 1},
                "guards": [],
                "gan_kwargs": _GAN_C1,
                "evidence": "README.md results: Point mass 2-D ... 6-D, TRPO at 500k (suite pointmass, goalgan); "
                            "Point mass 2-D ... 6-D, PPO (8 envs) at 500k (suite pointmass_ppo, goalgan)",
            },
            "fit_all": {
                "method": {"gan_iterations": 200, "init_gan_iterations": 500, "init_episodes": 20,
                           "goal_noise_std": 0.1},
                "gan_kwargs": _GAN_C1,
                "evidence": "README.md results: Point mass 2-D ... 6-D, TRPO at 500k (suite pointmass, fit_all)",
            },
        },
    },
    # Off-policy learners with HER (SAC + HerReplayBuffer, the -1 / 0 reward). The success model's free, graded
    # labels, the stall guard (patience 2, threshold 0.1) and old-goal replay (0.2), the GAN's c = 1: chosen on the
    # `umaze_sac_neg` suite against episode + rollout labels with no guards (env steps to coverage 0.9, 3 seeds; the
    # figures are in benchmarks/results/goalgan/README.md). The frontier push and reflected goals are NOT in this
    # preset: they were chosen on the multi-path maze only, together with 200 goals per set, and were never measured
    # on the U-maze or the point mass; that suite's Goal GAN adds them itself (benchmarks/suites.py, medium_sac).
    "off_policy_her": {
        "description": "off-policy learners with HER (SAC, TD3, TQC + HerReplayBuffer)",
        "n_goals": 20,
        "steps_per_iteration": 10_000,
        "methods": {
            "goalgan": {
                "method": {"gan_iterations": 100, "init_gan_iterations": 300, "init_episodes": 5,
                           "goal_noise_std": 0.1},
                "labeler": "predictor",
                "guards": [{"name": "stall", "patience": 2, "threshold": 0.1}, {"name": "replay", "fraction": 0.2}],
                "gan_kwargs": _GAN_C1,
                "evidence": "README.md results: U-maze, fixed start, SAC + HER, -1 / 0: the off-policy preset vs "
                            "the settings it replaces (suite umaze_sac_neg, goalgan)",
            },
            "fit_all": {
                "method": {"gan_iterations": 100, "init_gan_iterations": 300, "init_episodes": 5},
                "gan_kwargs": _GAN_C1,
                "evidence": "no fit_all result with SAC + HER: the Goal GAN entry's GAN settings",
            },
            "mega": {
                "method": {"init_episodes": 5},
                "evidence": "README.md results: U-maze, fixed start, SAC + HER, -1 / 0 (suite umaze_sac_neg, mega)",
            },
        },
    },
    # The paper's settings (Florensa et al. 2018, Sec. 4-5 and its appendix): LSGAN a = -1, b = 1, c = 0, labels
    # from rollouts of the current policy, 1/3 of every set from the goal buffer, no guards.
    "paper": {
        "description": "the paper's settings (Florensa et al., ICML 2018)",
        "n_goals": 300,
        "steps_per_iteration": 10_000,
        "methods": {
            "goalgan": {
                "method": {"gan_iterations": 200, "init_gan_iterations": 500, "init_episodes": 10,
                           "goal_noise_std": 0.1, "out_of_bounds": "clip"},
                "labeler": {"name": "rollouts", "n_rollouts": 3},
                "guards": [],
                "gan_kwargs": {"a": -1.0, "b": 1.0, "c": 0.0},
                "evidence": "the paper; measured worse than c = 1 (benchmarks/results/goalgan/README.md, "
                            "'Why these settings')",
            },
            "fit_all": {
                "method": {"gan_iterations": 200, "init_gan_iterations": 500, "init_episodes": 10},
                "gan_kwargs": {"a": -1.0, "b": 1.0, "c": 0.0},
                "evidence": "the paper",
            },
        },
    },
}

#: What a method without an entry in its preset gets.
_BASELINE: dict[str, Any] = {"labeler": "episodes", "guards": []}

#: Goal spaces the presets were measured on, per family (the "which to use" table's column).
_GOAL_SPACES = {
    "on_policy": "N-dim point mass (goal box) with TRPO and PPO; U-maze with TRPO: labeler 'episodes' "
                 "(zoo_configs/goalgan_trpo.yml)",
    "off_policy_her": "U-maze and point mass (fixed start, -1 / 0 reward); multi-path maze: + 200 goals, frontier "
                      "guard, reflected goals (suite medium_sac)",
    "paper": "any (the paper's point mass and mazes)",
}


def preset_names() -> tuple[str, ...]:
    """The presets a callback can name (besides ``"auto"``)."""
    return tuple(PRESETS)


def check_preset(name: str) -> str:
    """``name`` if it is ``"auto"`` or a preset, else a ``ValueError`` naming the closest one."""
    if name != AUTO and name not in PRESETS:
        valid = (AUTO, *PRESETS)
        raise ValueError(f"unknown preset {name!r}{closest(name, valid)}; choose one of {valid}")
    return name


def learner_family(model: Any) -> str:
    """``"off_policy_her"`` for an SB3 ``OffPolicyAlgorithm`` (a replay buffer: SAC, TD3, TQC, DDPG; the presets
    were measured with HER), ``"on_policy"`` for every other learner (TRPO, PPO, A2C)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    return "off_policy_her" if isinstance(model, OffPolicyAlgorithm) else "on_policy"


def preset_settings(preset: str, method: str) -> dict[str, Any]:
    """The settings of ``method`` in ``preset``: ``n_goals``, ``steps_per_iteration``, ``method`` (the sampler's
    spec), ``labeler``, ``guards`` and ``gan_kwargs`` (a copy: changing it changes no preset).

    :raises ValueError: unknown preset
    """
    check_preset(preset)
    if preset == AUTO:
        raise ValueError("preset 'auto' is the learner family's preset: pass one of " + str(tuple(PRESETS)))
    data = PRESETS[preset]
    entry = {**_BASELINE, **data["methods"].get(method, {})}
    return copy.deepcopy({
        "n_goals": data["n_goals"],
        "steps_per_iteration": data["steps_per_iteration"],
        "method": {"name": method, **entry.get("method", {})},
        "labeler": entry["labeler"],
        "guards": list(entry["guards"]),
        "gan_kwargs": dict(entry.get("gan_kwargs", {})),
    })


def describe_presets() -> list[dict[str, str]]:
    """One row per preset and method with an entry, for the README's "which to use" table: ``learner_family``,
    ``goal_space``, ``method``, ``preset`` (what to pass: ``"auto"`` for the families' own), ``settings`` (one
    line) and ``evidence`` (the result row that backs it)."""
    rows = []
    for name, data in PRESETS.items():
        for method, entry in data["methods"].items():
            settings = preset_settings(name, method)
            rows.append({
                "learner_family": data["description"],
                "goal_space": _GOAL_SPACES[name],
                "method": method,
                "preset": AUTO if name in FAMILIES else name,
                "settings": format_settings(settings),
                "evidence": entry["evidence"],
            })
    return rows


def format_settings(settings: dict[str, Any]) -> str:
    """One line of resolved settings (what the callback logs when it picks a preset)."""
    def spec(value: Any) -> str:
        if isinstance(value, dict):
            kwargs = ", ".join(f"{k}={v!r}" for k, v in value.items() if k != "name")
            return f"{value['name']}({kwargs})"
        return f"{value}"

    guards = "[" + ", ".join(spec(g) for g in settings["guards"]) + "]"
    return (f"n_goals={settings['n_goals']}, steps_per_iteration={settings['steps_per_iteration']}, "
            f"method={spec(settings['method'])}, labeler={spec(settings['labeler'])}, guards={guards}, "
            f"gan_kwargs={settings['gan_kwargs']}")
