"""Every benchmark suite of the project: what runs, on which config, with which overrides. Run by ``run.py``.

A suite names a ``zoo_configs/`` file (the single source of hyperparameters), the envs of its entries, the methods
and seeds, the budget and the evaluation interval, plus the few overrides it makes to the YAML; each job's JSON
records the zoo command that trains the same model (overrides as ``-params``). One job = suite x env x method x
seed, written as ``results/<area>/<suite>__<env>__<method>__s<seed>.csv`` (``method,env,seed,env_steps,<metric>``)
and ``.json``.

Kinds of job:

- ``curriculum``: a Goal GAN curriculum (or one of its baselines) around a learner, coverage of the feasible goal
  grid (:func:`sb3_goalgan.experiments.curriculum.run_curriculum`); env steps count the curriculum's labelling;
- ``goalgail``: goalGAIL or one of its baselines, deterministic success rate (:mod:`sb3_goalgan.experiments.goalgail`);
- ``throughput``: env steps per second and peak memory of goalGAIL vs SB3's DDPG + HER, interleaved repeats in
  one job (``throughput.py``);
- ``zoo``: the job *is* a zoo run (``python -m sb3_goalgan.zoo train ...``) in rl-zoo3's folder layout, its rows read
  from the run's ``coverage.csv`` / ``evaluations.npz`` / ``monitor.csv``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from sb3_goalgan.goalgan import METHODS as CURRICULUM_METHODS


@dataclasses.dataclass(frozen=True)
class Suite:
    """A benchmark suite.

    :param name: the suite's name, the first part of its job names (``--tag`` variants append ``-<tag>``)
    :param kind: ``curriculum``, ``goalgail``, ``throughput`` or ``zoo``
    :param area: results folder under ``benchmarks/results/``
    :param conf: the zoo config file (``zoo_configs/``)
    :param algo: the zoo ``--algo`` of the config
    :param envs: the envs (entries of ``conf``)
    :param methods: curriculum methods, goalGAIL methods, or (``zoo``) method -> extra launcher arguments
    :param seeds: the default seeds
    :param steps: env-step budget per job (``None``: the entry's ``n_timesteps``)
    :param eval_every: env steps between evaluations
    :param overrides: ``learner`` / ``curriculum`` / ``wrapper`` / ``coverage`` kwargs replacing the entry's
    :param method_overrides: per method, more overrides (e.g. the oracle's rollouts)
    :param options: kind-specific settings (``goalgail``: demos kind and count, eval episodes, train envs;
        ``curriculum``: ``pictures``, the methods whose jobs draw the goal space after every evaluation into
        ``results/<area>/goal_space/<job>/``; ``success_episodes``, episodes of the env's own success rate measured
        beside coverage at every evaluation; ``demos`` / ``n_demos`` for a learner that trains on demonstrations)
    :param description: one line for ``--list``
    """

    name: str
    kind: str
    area: str
    conf: str
    algo: str
    envs: tuple[str, ...]
    methods: tuple[str, ...] | dict[str, tuple[str, ...]]
    seeds: tuple[int, ...] = (0, 1, 2)
    steps: int | None = None
    eval_every: int = 10_000
    overrides: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    method_overrides: dict[str, dict[str, dict[str, Any]]] = dataclasses.field(default_factory=dict)
    options: dict[str, Any] = dataclasses.field(default_factory=dict)
    description: str = ""

    @property
    def metric(self) -> str:
        return {"curriculum": "coverage", "goalgail": "success_rate"}.get(self.kind, self.options.get("metric", ""))


POINT_MASS = tuple(f"sb3_goalgan/PointMass{n}D-v0" for n in range(2, 7))
# The paper's methods (mega and env_goals, registered later, are named by the suites that run them).
_GOALGAN = tuple(m for m in CURRICULUM_METHODS if m not in ("mega", "env_goals"))
# The oracle estimates the success of its candidate goals with rollouts (counted as env steps) even where the
# other methods label from training episodes alone: 2 per goal, at most 2 batches on the mazes, 1 per goal (5 batches)
# on the point mass.
_ORACLE = {"oracle": {"curriculum": dict(method={"name": "oracle", "n_rollouts": 2, "max_batches": 2})}}
_ORACLE_POINT_MASS = {"oracle": {"curriculum": dict(method={"name": "oracle", "n_rollouts": 1})}}
# The SAC + HER Goal GAN of the off-policy preset (sb3_goalgan/goalgan/presets.py), spelled out: labels from the
# success model (free and graded where 20 goals per 10k steps get 0-2 attempts each), a stalled goal set pushed
# outward, old goals replayed against forgetting. The rows measured before it became the default ran it as
# `--tag predictor --overrides '<this JSON>'`; the suites' own Goal GAN rows have run it since.
PREDICTOR = {"curriculum": dict(labeler="predictor", guards=[{"name": "stall", "patience": 2, "threshold": 0.1},
                                                              {"name": "replay", "fraction": 0.2}])}
# PREDICTOR with the labels from the learner's critic, calibrated on the episodes (labeler "critic"), instead of
# the kernel success model: a critic trained with HER on every achieved goal knows goals no episode was sent to.
CRITIC = {"curriculum": dict(PREDICTOR["curriculum"], labeler="critic")}
# The SAC Goal GAN before the off-policy preset: labels from the training episodes topped up with one rollout per goal,
# no guards (`--tag rollout-labels --overrides '<this JSON>'` measures it again).
ROLLOUT_LABELS = {"curriculum": dict(labeler={"name": "both", "n_rollouts": 1}, guards=[])}
# The multi-path maze's Goal GAN, its suite's own: the off-policy preset with 200 goals per iteration (20 gave each
# goal too few attempts for the success model), the frontier push when the goal buffer stops spreading and noisy goals
# reflected back into the goal box rather than clipped onto its walls. Chosen on seed 2; seeds 0 and 1 were run after
# it with no change; those rows, measured before it became the suite's own, are `--tag ngoals200-frontier --overrides
# '<this JSON>'`. Its earlier setting, the preset alone: `--tag ngoals20 --overrides '<MEDIUM_PRESET JSON>'`.
FRONTIER = {"curriculum": dict(n_goals=200, guards=[*PREDICTOR["curriculum"]["guards"],
                                                    {"name": "frontier", "patience": 2}],
                               method={"name": "goalgan", "out_of_bounds": "reflect"})}
MEDIUM_PRESET = {"curriculum": dict(n_goals=20, guards=PREDICTOR["curriculum"]["guards"], method="goalgan")}
_SAC_METHODS = ("goalgan", "uniform", "uniform_feasible", "mega")
_PICTURES = {"pictures": ("goalgan",)}
# FetchPickAndPlace with goals in the air: coverage of the Fetch adapter's 125-goal grid over the 3-D goal box (the
# CSV's metric) and, at every evaluation after training starts, the env's own success rate (100 deterministic
# episodes towards the env's own goals: each row's "success_rate" in the job's JSON, its "success_curve"), beside
# the Goal GAN jobs' goal-space pictures (x-y and x-z).
_FETCH_CURRICULUM = {"success_episodes": 100, **_PICTURES}
_PNP_METHODS = ("goalgan", "uniform", "mega", "env_goals")

SUITES: dict[str, Suite] = {s.name: s for s in (
    # -- Goal GAN (Florensa et al. 2018): coverage ------------------------------------------------------------------
    Suite("pointmass", "curriculum", "goalgan", "goalgan_trpo.yml", "trpo", POINT_MASS, _GOALGAN,
          steps=500_000, eval_every=50_000, method_overrides=_ORACLE_POINT_MASS,
          description="N-dim point mass (N = 2..6), TRPO: coverage of the feasible goals, Goal GAN vs baselines"),
    # The on-policy learner most SB3 users run: PPO with 8 env copies (zoo_configs/goalgan_ppo.yml), the on-policy
    # preset as for TRPO.
    Suite("pointmass_ppo", "curriculum", "goalgan", "goalgan_ppo.yml", "ppo", POINT_MASS,
          ("goalgan", "uniform", "uniform_l2", "fit_all", "oracle"), steps=500_000, eval_every=50_000,
          method_overrides=_ORACLE_POINT_MASS,
          description="N-dim point mass (N = 2..6), PPO with 8 envs: coverage, Goal GAN vs baselines"),
    Suite("umaze_ppo", "curriculum", "goalgan", "goalgan_ppo.yml", "ppo", ("PointMaze_UMaze-v3",),
          ("goalgan", "uniform_feasible", "uniform"), steps=1_000_000, eval_every=100_000,
          description="U-maze, fixed start, PPO with 8 envs"),
    Suite("umaze_trpo", "curriculum", "goalgan", "goalgan_trpo.yml", "trpo", ("PointMaze_UMaze-v3",), _GOALGAN,
          steps=1_000_000, eval_every=100_000, method_overrides=_ORACLE,
          description="U-maze, fixed start, TRPO (the paper's learner)"),
    # A record of the 0 / 1 reward, with the Goal GAN it was measured with: labels from the training episodes topped
    # up with one rollout per goal (20 goals per 10k steps get 1-3 episodes each), no guards.
    Suite("umaze_sac", "curriculum", "goalgan", "goalgan_sac.yml", "sac", ("PointMaze_UMaze-v3",),
          ("goalgan", "uniform_feasible"), steps=150_000, eval_every=10_000,
          overrides={"curriculum": ROLLOUT_LABELS["curriculum"], "wrapper": dict(reward_type="env")},
          description="U-maze, fixed start, SAC + HER with the maze's 0 / 1 reward"),
    Suite("umaze_sac_neg", "curriculum", "goalgan", "goalgan_sac.yml", "sac", ("PointMaze_UMaze-v3",),
          ("goalgan", "uniform_feasible", "uniform", "mega"), steps=150_000, eval_every=10_000,
          description="U-maze, fixed start, SAC + HER with the -1 / 0 reward"),
    # The paper's multi-path maze, its Ant and a longer maze; "uniform" samples the whole goal box (the paper's
    # baseline), "uniform_feasible" only the free cells (privileged).
    Suite("medium_trpo", "curriculum", "goalgan", "goalgan_trpo.yml", "trpo", ("PointMaze_Medium-v3",), _GOALGAN,
          seeds=(0,), steps=2_000_000, eval_every=200_000, method_overrides=_ORACLE, options=_PICTURES,
          description="multi-path maze (PointMaze_Medium), fixed start, TRPO (the paper's learner)"),
    Suite("medium_sac", "curriculum", "goalgan", "goalgan_sac.yml", "sac", ("PointMaze_Medium-v3",), _SAC_METHODS,
          steps=300_000, eval_every=20_000, method_overrides={"goalgan": FRONTIER}, options=_PICTURES,
          description="multi-path maze, fixed start, SAC + HER (-1 / 0), Goal GAN with 200 goals, frontier push"),
    Suite("large_sac", "curriculum", "goalgan", "goalgan_sac.yml", "sac", ("PointMaze_Large-v3",), _SAC_METHODS,
          seeds=(0,), steps=500_000, eval_every=50_000, options=_PICTURES,
          description="large maze, fixed start, SAC + HER (-1 / 0)"),
    Suite("antumaze_sac", "curriculum", "goalgan", "goalgan_sac.yml", "sac", ("AntMaze_UMaze-v5",), _SAC_METHODS,
          seeds=(0,), steps=500_000, eval_every=50_000, options=_PICTURES,
          description="Ant in the U-maze, fixed start, SAC + HER (-1 / 0)"),
    Suite("antopen_sac", "curriculum", "goalgan", "goalgan_sac.yml", "sac", ("AntMaze_Open-v5",),
          ("goalgan", "uniform"), seeds=(0,), steps=500_000, eval_every=50_000,
          options=_PICTURES,
          description="Ant in free space (AntMaze_Open), SAC + HER (-1 / 0)"),
    # A record of how far HER alone gets on a small goal space (no target).
    Suite("pointmass_sac", "curriculum", "goalgan", "goalgan_sac.yml", "sac",
          ("sb3_goalgan/PointMass4D-v0", "sb3_goalgan/PointMass6D-v0"), ("goalgan", "uniform"), seeds=(0,),
          steps=100_000, eval_every=10_000,
          description="N-dim point mass (N = 4, 6), SAC + HER (-1 / 0): Goal GAN vs uniform"),
    # Manipulation: the curriculum around TQC + HER (zoo_configs/goalgan_tqc.yml); env_goals is the learner without a
    # curriculum, on the env's own goal distribution.
    Suite("pnp_curriculum", "curriculum", "goalgan", "goalgan_tqc.yml", "tqc", ("FetchPickAndPlace-v4",),
          _PNP_METHODS, steps=300_000, eval_every=20_000, options=_FETCH_CURRICULUM,
          description="FetchPickAndPlace (goals in the air), TQC + HER: coverage and the env's success rate, "
                      "Goal GAN vs uniform, MEGA, the env's own goals"),
    # Both methods together: goalGAIL on TQC with 20 scripted-expert demos (zoo_configs/goalgan_goalgail_tqc.yml), with
    # the Goal GAN curriculum vs alone (env_goals). The curriculum seeded with the demos' final achieved goals:
    # --tag seed-demos --overrides '{"curriculum": {"method": {"name": "goalgan", "seed_goals": "demos"}}}'.
    Suite("pnp_goalgail_curriculum", "curriculum", "goalgan", "goalgan_goalgail_tqc.yml", "goalgail_tqc",
          ("FetchPickAndPlace-v4",), ("goalgan", "env_goals"), steps=300_000, eval_every=20_000,
          options=dict(_FETCH_CURRICULUM, demos="expert", n_demos=20),
          description="goalGAIL on TQC, 20 scripted-expert demos, FetchPickAndPlace: with Goal GAN vs alone"),
    # -- goalGAIL (Ding et al. 2019): success rate ------------------------------------------------------------------
    Suite("expert", "goalgail", "goalgail", "goalgail.yml", "goalgail", ("FetchPickAndPlace-v4", "FetchPush-v4"),
          ("goalgail", "her", "gail", "her_bc", "goalgail_sag", "goalgail_const", "goalgail_nodisc",
           "goalgail_norelabel", "gail_const"), steps=200_000, eval_every=10_000,
          options=dict(demos="expert", n_demos=20, n_eval=100, n_envs=1),
          description="goalGAIL vs baselines, 20 scripted-expert demos (experiments 1 and 3 of the paper)"),
    # The learner rl-zoo3 users run on Fetch (TQC + HER), with goalGAIL's parts on it (zoo_configs/goalgail_tqc.yml).
    Suite("expert_tqc", "goalgail", "goalgail", "goalgail_tqc.yml", "goalgail_tqc", ("FetchPickAndPlace-v4",),
          ("goalgail_tqc", "tqc_her"), seeds=(0, 1), steps=200_000, eval_every=10_000,
          options=dict(demos="expert", n_demos=20, n_eval=100, n_envs=1),
          description="goalGAIL on TQC vs TQC + HER, 20 scripted-expert demos"),
    Suite("noisy", "goalgail", "goalgail", "goalgail.yml", "goalgail", ("FetchPickAndPlace-v4",),
          ("goalgail", "her_bc"), steps=200_000, eval_every=10_000,
          options=dict(demos="noisy", n_demos=20, n_eval=100, n_envs=1),
          description="goalGAIL vs BC with 20 demos of a half-success expert (experiment 2)"),
    # -- zoo runs: the job is the zoo command itself (rl-zoo3's folders, plots and enjoy read it) --------------------
    Suite("tiny", "zoo", "zoo", "goalgan_trpo.yml", "trpo", ("sb3_goalgan/PointMass2D-v0",),
          # The method goes into the callback override: the launcher refuses --goal-method beside a callback one.
          {m: ("-params", "callback:" + repr([
              {"sb3_goalgan.zoo.callbacks.GoalGANCallback": {"method": m}},
              {"sb3_goalgan.zoo.callbacks.CoverageEvalCallback": {"eval_freq": 300, "n_rollouts": 1}}]))
           for m in ("uniform", "uniform_feasible")}, seeds=(0,), steps=600, eval_every=300,
          options=dict(metric="coverage", args=("--eval-episodes", "2", "-params", "n_steps:300", "batch_size:100")),
          description="two zoo jobs of a few hundred steps (tests, smoke runs)"),
    Suite("zoo_throughput", "zoo", "zoo", "goalgail.yml", "goalgail", ("FetchReach-v4",),
          {"goalgail": ("-params", "mode:'goalgail'"), "her": ("-params", "mode:'her'")}, seeds=(0,),
          steps=20_000, eval_every=-1, options=dict(metric="steps_per_second"),
          description="learner env steps per second of zoo training runs, same budget per configuration"),
    # -- speed and peak memory: GoalGAIL vs SB3's DDPG + HerReplayBuffer, one interleaved comparison per job ----------
    Suite("throughput", "throughput", "goalgail", "goalgail.yml", "goalgail", ("FetchPickAndPlace-v4",),
          ("goalgail_vs_ddpg",), seeds=(0,), steps=2000, options=dict(metric="steps_per_second", repeats=2, warmup=500),
          description="env steps/s and peak RSS, GoalGAIL vs SB3 DDPG + HER, interleaved runs (throughput.py)"),
    Suite("throughput_tqc", "throughput", "goalgail", "goalgail_tqc.yml", "goalgail_tqc", ("FetchPickAndPlace-v4",),
          ("goalgail_tqc_vs_tqc",), seeds=(0,), steps=2000,
          options=dict(metric="steps_per_second", repeats=2, warmup=500),
          description="env steps/s and peak RSS, goalGAIL on TQC vs sb3-contrib TQC + HER, interleaved runs"),
)}
