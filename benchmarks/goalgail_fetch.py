"""goalGAIL benchmarks (Ding et al., NeurIPS 2019) on FetchPickAndPlace-v4: one runner, three experiments.

1. **Sample efficiency** (``--demos expert``, the default): 20 scripted-expert demos; methods goalgail / her /
   gail / her_bc with the same DDPG learner.
2. **Beating the demonstrator** (``--demos noisy``): 20 demos of the noisy expert (``HALF_SUCCESS_PERTURBATION``,
   success about 0.5; its success over the demos and over 100 extra episodes is recorded in the JSON).
3. **State-only vs state-action discriminator**: methods ``goalgail`` (D(s, s', g)) and ``goalgail_sag``
   (D(s, a, g)), with either kind of demos.

Learner (every method; the original goalGAIL / HER Fetch settings): DDPG, actor and critic 3 x 256 ReLU, batch 256
agent transitions (+ 96 demo transitions for the methods that use demos), gamma 0.98, tau 0.05, lr 1e-3, Gaussian
action noise 0.2, buffer 1e6, HER future k = 4 (p = 0.8). **0.4 gradient steps per env step**, as the original
(per epoch of 10 cycles: 2 episodes x 50 steps then 40 gradient steps, per worker): ``train_freq=(100 // n_envs,
"step"), gradient_steps=40`` -- with ``--n-envs 2`` a "step" of SB3's train_freq is one step of each env, so
both give 40 gradient steps per 100 env steps. Deterministic success rate over 100 eval episodes every 10k env
steps (and at 0), 200k env steps. Observations go through ``VecNormalize(norm_obs=True, norm_reward=False,
clip_obs=5)`` for every method (the counterpart of the original's normaliser; on FetchReach goalGAIL learned
nothing without it, see ``goalgail_tuning.py``); ``--no-normalize`` gives the raw-observation setting of the
SB3 DDPG + HER reference below (which was measured at one gradient step per env step). GoalGAIL's own
settings are its defaults (reward ``add``, delta_0 = 1 decayed by 0.9 every 1000 env steps, 96 demo rows,
one discriminator update every 2 gradient steps); each JSON lists them.

One job = (demos, method, seed). Rows ``method,env,seed,env_steps,success_rate`` go to the job's own CSV in
``benchmarks/results/goalgail/``, then a JSON summary with the exact command; a job whose JSON exists is skipped.
After every evaluation the job saves a checkpoint (model, replay buffer, VecNormalize, RNG states; about 0.3 GB,
under ``RESULTS/checkpoints/``, git-ignored); rerunning the same command resumes an interrupted job from its last
evaluation, so 200k-step jobs can span sessions.

Examples::

    python benchmarks/goalgail_fetch.py --modes goalgail her gail her_bc --seeds 0 1 2        # experiment 1
    python benchmarks/goalgail_fetch.py --demos noisy --modes goalgail --seeds 0 1 2          # experiment 2
    python benchmarks/goalgail_fetch.py --modes goalgail goalgail_sag --seeds 0 1 2           # experiment 3
    python benchmarks/goalgail_fetch.py --plot                                                # plots only
    # smoke run (about 5 minutes on a busy core):
    python benchmarks/goalgail_fetch.py --steps 4000 --eval-every 2000 --n-eval 10 --results /tmp/goalgail_smoke
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import shlex
import sys
import time
from typing import Any

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import torch as th
from stable_baselines3 import DDPG, HerReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_goalgan.checkpoint import TrainingCheckpoint
from sb3_goalgan.common.io import atomic_write_json, atomic_write_text
from sb3_goalgan.demos.dataset import Demonstrations
from sb3_goalgan.demos.experts import HALF_SUCCESS_PERTURBATION
from sb3_goalgan.demos.record import record_demonstrations
from sb3_goalgan.goalgail import GoalGAIL

gym.register_envs(gymnasium_robotics)

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "goalgail")
ENV_ID = "FetchPickAndPlace-v4"

#: method -> GoalGAIL arguments. ``her`` is GoalGAIL(mode="her"), which samples exactly like SB3's DDPG + HER.
METHODS: dict[str, dict[str, Any]] = {
    "goalgail": dict(mode="goalgail", disc_input="s_s_g"),
    "goalgail_sag": dict(mode="goalgail", disc_input="s_a_g"),
    "her": dict(mode="her"),
    "gail": dict(mode="gail", disc_input="s_s_g"),
    "her_bc": dict(mode="her_bc"),
}
DEMO_KINDS = ("expert", "noisy")

#: The DDPG + HER learner shared by every method (and by SB3's DDPG in goalgail_throughput.py).
DDPG_KWARGS: dict[str, Any] = dict(
    learning_rate=1e-3,
    buffer_size=1_000_000,
    learning_starts=100,
    batch_size=256,
    tau=0.05,
    gamma=0.98,
    policy_kwargs=dict(net_arch=[256, 256, 256]),
)
ACTION_NOISE_STD = 0.2
HER_KWARGS: dict[str, Any] = dict(n_sampled_goal=4, goal_selection_strategy="future")
#: Gradient steps per env step (the original: 40 per 100 env steps).
GRADIENT_STEPS, ENV_STEPS_PER_TRAIN = 40, 100

#: Measured on this machine (2 cores, shared): plain SB3 DDPG + HerReplayBuffer, the settings above at one gradient
#: step per env step, deterministic success 0.03 at every evaluation from 10k to 200k env steps (~47 env steps/s).
HER_REFERENCE = 0.03
#: GoalGAIL settings (all left at their defaults) copied into each job's JSON.
GOALGAIL_LOGGED = ("demo_batch_size", "demo_relabel_prob", "n_disc_updates", "disc_train_freq", "gail_reward_kind",
                   "gail_reward_scale", "gail_reward_combine", "gail_weight", "gail_weight_schedule",
                   "gail_weight_decay", "anneal_every", "bc_weight", "bc_q_filter", "disc_grad_penalty")
GOALGAIL_TARGET = 0.6


def job_name(demos: str, method: str, seed: int) -> str:
    return f"{demos}__{ENV_ID}__{method}__s{seed}"


def make_demos(kind: str, n_episodes: int, seed: int, env_id: str = ENV_ID,
               n_check: int = 100) -> tuple[Demonstrations, dict[str, Any]]:
    """``n_episodes`` demos of the scripted expert (``"expert"``) or of the half-success one (``"noisy"``).

    The recording seed is ``10_000 + seed`` (never a training or eval seed). Returns the demos and a record of
    how they were made, with the expert's success over the demos and over ``n_check`` further episodes.
    """
    noise = dict(HALF_SUCCESS_PERTURBATION["FetchPickAndPlace"]) if kind == "noisy" else {}
    record_seed = 10_000 + seed
    demos = record_demonstrations(env_id, n_episodes, seed=record_seed, **noise)
    check = record_demonstrations(env_id, n_check, seed=20_000 + seed, **noise) if n_check else None
    info = dict(
        kind=kind,
        n_episodes=n_episodes,
        record_seed=record_seed,
        perturbation=noise,
        expert_success_demos=float(np.mean(demos.success)) if demos.success is not None else None,
        expert_success_check=float(np.mean(check.success)) if check is not None and check.success is not None else None,
        n_check_episodes=n_check,
        demo_transitions=int(demos.n_transitions),
        demo_bytes=int(sum(a.nbytes for a in (demos.observation, demos.achieved_goal, demos.desired_goal))
                       + (demos.actions.nbytes if demos.actions is not None else 0)),
    )
    return demos, info


def make_env(env_id: str, n_envs: int, seed: int, normalize: bool) -> VecEnv:
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    if normalize:
        # Observation normalisation like HER's normaliser (clip 5); rewards stay the sparse env rewards.
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=5.0, gamma=DDPG_KWARGS["gamma"])
    return venv


def learner_kwargs(n_envs: int, seed: int, gradient_steps: int = GRADIENT_STEPS) -> dict[str, Any]:
    if ENV_STEPS_PER_TRAIN % n_envs:
        raise ValueError(f"n_envs must divide {ENV_STEPS_PER_TRAIN}")
    return dict(
        DDPG_KWARGS,
        train_freq=(ENV_STEPS_PER_TRAIN // n_envs, "step"),
        gradient_steps=gradient_steps,
        action_noise=NormalActionNoise(np.zeros(4), ACTION_NOISE_STD * np.ones(4)),
        seed=seed,
        device="cpu",
    )


def make_model(method: str, venv: VecEnv, demos: Demonstrations | None, seed: int, n_envs: int = 1,
               algo_kwargs: dict[str, Any] | None = None, sb3: bool = False) -> DDPG:
    """The learner of ``method``; ``sb3=True`` builds SB3's own DDPG + HerReplayBuffer with the same settings."""
    kwargs = learner_kwargs(n_envs, seed)
    kwargs.update(algo_kwargs or {})
    if sb3:
        return DDPG("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=HER_KWARGS,
                    **kwargs)
    method_kwargs = dict(METHODS[method])
    her_kwargs = {} if method_kwargs["mode"] == "gail" else dict(HER_KWARGS)
    return GoalGAIL("MultiInputPolicy", venv, demonstrations=None if method == "her" else demos,
                    replay_buffer_kwargs=her_kwargs, **method_kwargs, **kwargs)


def evaluate_success(model: DDPG, eval_env: VecEnv, n_episodes: int) -> float:
    """Deterministic success rate over ``n_episodes`` (``info["is_success"]`` at each episode's end).

    The eval env runs its envs in lockstep; Fetch episodes all last 50 steps, so each round of resets yields
    ``eval_env.num_envs`` episodes.
    """
    successes: list[float] = []
    obs = eval_env.reset()
    while len(successes) < n_episodes:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = eval_env.step(action)
        for done, info in zip(dones, infos):
            if done:
                successes.append(float(info["is_success"]))
    return float(np.mean(successes[:n_episodes]))


def evaluate_with_train_stats(model: DDPG, eval_env: VecEnv, n_episodes: int) -> float:
    """:func:`evaluate_success` after copying the training env's observation statistics to the eval env."""
    train_env = model.get_vec_normalize_env()
    if train_env is not None:
        assert isinstance(eval_env, VecNormalize)
        eval_env.obs_rms = train_env.obs_rms.copy()
    return evaluate_success(model, eval_env, n_episodes)


def write_curve(csv_path: str, method: str, seed: int, history: list[tuple[int, float]], env_id: str = ENV_ID) -> None:
    """The job's CSV, rewritten whole from its history (so a resumed job never repeats or loses a row), atomically
    (a kill mid-write leaves the previous file)."""
    rows = "".join(f"{method},{env_id},{seed},{steps},{rate:.4f}\n" for steps, rate in history)
    atomic_write_text(csv_path, "method,env,seed,env_steps,success_rate\n" + rows)


class SuccessEvalCallback(BaseCallback):
    """Every ``eval_every`` env steps (and at 0): deterministic success on ``n_eval`` episodes, one CSV row."""

    def __init__(self, eval_env: VecEnv, csv_path: str, method: str, seed: int, eval_every: int, n_eval: int,
                 env_id: str = ENV_ID) -> None:
        super().__init__()
        self.eval_env, self.csv_path, self.method, self.seed = eval_env, csv_path, method, seed
        self.eval_every, self.n_eval, self.env_id = eval_every, n_eval, env_id
        self.next_eval = 0
        self.history: list[tuple[int, float]] = []
        self.eval_seconds = 0.0

    def evaluate(self) -> None:
        start = time.time()
        rate = evaluate_with_train_stats(self.model, self.eval_env, self.n_eval)
        self.history.append((self.num_timesteps, rate))
        write_curve(self.csv_path, self.method, self.seed, self.history, self.env_id)
        self.eval_seconds += time.time() - start
        if self.verbose:
            print(f"  {self.method} s{self.seed} {self.num_timesteps:>7d} steps: success {rate:.3f}", flush=True)

    def _on_training_start(self) -> None:
        self.next_eval = self.num_timesteps
        self._maybe_eval()

    def _maybe_eval(self) -> None:
        while self.num_timesteps >= self.next_eval:
            self.evaluate()
            self.next_eval += self.eval_every

    def _on_step(self) -> bool:
        self._maybe_eval()
        return True


def make_eval_env(env_id: str, seed: int, normalize: bool, n_envs: int = 10) -> VecEnv:
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    if normalize:
        venv = VecNormalize(venv, training=False, norm_obs=True, norm_reward=False, clip_obs=5.0)
    return venv


def run_job(demos_kind: str, method: str, seed: int, args: argparse.Namespace) -> dict[str, Any] | None:
    """Train one job in chunks of ``eval_every`` env steps, evaluating (and checkpointing) after each chunk."""
    name = job_name(demos_kind, method, seed)
    csv_path, json_path = os.path.join(args.results, name + ".csv"), os.path.join(args.results, name + ".json")
    if os.path.exists(json_path):
        print(f"skip {name} (done)")
        return None
    demos, demo_info = make_demos(demos_kind, args.n_demos, seed)
    venv = make_env(ENV_ID, args.n_envs, seed, args.normalize)
    eval_env = make_eval_env(ENV_ID, 1_000_000 + seed, args.normalize)
    # Saved at chunk ends: every 10k env steps, a multiple of the 50-step episode, so no episode is cut.
    checkpoint = TrainingCheckpoint(os.path.join(args.checkpoints, name)) if args.checkpoints else None
    if checkpoint is not None and checkpoint.exists():
        model, venv, meta = checkpoint.load(GoalGAIL, venv)
        print(f"resume {name} at {model.num_timesteps} env steps", flush=True)
    else:
        model = make_model(method, venv, demos, seed, n_envs=args.n_envs)
        meta = dict(history=[], learn_seconds=0.0, eval_seconds=0.0, elapsed_seconds=0.0, resumed=0)
        print(f"run {name}", flush=True)
    print(f"  demos: {json.dumps(demo_info)}", flush=True)
    history: list[tuple[int, float]] = [tuple(row) for row in meta["history"]]  # type: ignore[misc]
    if history:
        write_curve(csv_path, method, seed, history)  # the checkpoint's rows: drops any measured after it

    def evaluate() -> None:
        eval_start = time.time()
        rate = evaluate_with_train_stats(model, eval_env, args.n_eval)
        history.append((int(model.num_timesteps), rate))
        write_curve(csv_path, method, seed, history)
        meta["eval_seconds"] += time.time() - eval_start
        if args.verbose:
            print(f"  {method} s{seed} {model.num_timesteps:>7d} steps: success {rate:.3f}", flush=True)

    if not history:
        evaluate()
    session_start = time.time()
    while model.num_timesteps < args.steps:
        chunk = min(args.eval_every - model.num_timesteps % args.eval_every, args.steps - model.num_timesteps)
        learn_start = time.time()
        model.learn(chunk, reset_num_timesteps=False)
        meta["learn_seconds"] += time.time() - learn_start
        evaluate()
        if checkpoint is not None and model.num_timesteps < args.steps:
            meta["history"] = history
            meta["elapsed_seconds"] += time.time() - session_start
            session_start = time.time()
            checkpoint.save(model, meta, venv=venv)
    meta["elapsed_seconds"] += time.time() - session_start
    final = history[-1][1]
    summary = dict(
        experiment=demos_kind, env=ENV_ID, method=method, seed=seed, **METHODS[method],
        env_steps=int(model.num_timesteps), final_success_rate=final,
        best_success_rate=max(r for _, r in history),
        curve=history, demos=demo_info,
        beats_demonstrator=(final > demo_info["expert_success_check"]) if demos_kind == "noisy" else None,
        n_envs=args.n_envs, normalize_obs=args.normalize, n_eval_episodes=args.n_eval, eval_every=args.eval_every,
        learner=dict({k: v for k, v in learner_kwargs(args.n_envs, seed).items() if k != "action_noise"},
                     action_noise_std=ACTION_NOISE_STD, her=HER_KWARGS),
        goalgail=None if method == "her" else {key: getattr(model, key) for key in GOALGAIL_LOGGED},
        # Training + evaluation time summed over every session of the job (demo recording excluded).
        elapsed_seconds=meta["elapsed_seconds"],
        learn_seconds=meta["learn_seconds"], eval_seconds=meta["eval_seconds"],
        train_env_steps_per_second=model.num_timesteps / max(meta["learn_seconds"], 1e-9),
        resumed_from_checkpoint=meta["resumed"],
        threads=th.get_num_threads(), host=platform.node(), python=platform.python_version(),
        command="python " + " ".join(shlex.quote(a) for a in sys.argv),
    )
    atomic_write_json(json_path, summary, indent=2)
    if checkpoint is not None:
        checkpoint.remove()
    print(json.dumps({k: v for k, v in summary.items() if k not in ("curve", "learner")}), flush=True)
    venv.close()
    eval_env.close()
    return summary


def plot_all(results: str) -> None:
    from sb3_goalgan.plotting import plot_curves

    for kind in DEMO_KINDS:
        # Finished jobs only: a resumable job's CSV stops at its last checkpoint and would skew the seed mean.
        csvs = glob.glob(os.path.join(results, f"{kind}__*.csv"))
        paths = sorted(p for p in csvs if os.path.exists(p[: -len(".csv")] + ".json"))
        if not paths:
            continue
        reference: dict[str, float] = {"SB3 DDPG+HER (measured)": HER_REFERENCE, "goalGAIL target": GOALGAIL_TARGET}
        if kind == "noisy":
            expert = [json.load(open(p))["demos"]["expert_success_check"]
                      for p in glob.glob(os.path.join(results, f"{kind}__*.json"))]
            if expert:
                reference = {"noisy expert": float(np.mean(expert))}
        out = os.path.join(results, f"{kind}__{ENV_ID}.png")
        plot_curves(paths, metric="success_rate", out=out, reference=reference, band="ci95",
                    title=f"{ENV_ID}: 20 {kind} demos, deterministic success vs env steps")
        print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", choices=DEMO_KINDS, default="expert", help="expert (exp. 1, 3) or noisy (exp. 2)")
    parser.add_argument("--modes", nargs="+", default=["goalgail", "her", "gail", "her_bc"], choices=sorted(METHODS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--steps", type=int, default=200_000, help="env steps per job")
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--n-eval", type=int, default=100, help="deterministic eval episodes per evaluation")
    parser.add_argument("--n-demos", type=int, default=20)
    parser.add_argument("--n-envs", type=int, default=1, help="training envs (1, 2, 4 ...: must divide 100)")
    parser.add_argument("--no-normalize", dest="normalize", action="store_false",
                        help="train on raw observations (default: VecNormalize on observations, clip 5)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--plot", action="store_true", help="only draw the plots")
    parser.add_argument("--verbose", type=int, default=1)
    parser.add_argument("--results", default=RESULTS, help="folder for the CSV / JSON / PNG files")
    parser.add_argument("--checkpoints", default=None,
                        help="folder for resumable job checkpoints (default: RESULTS/checkpoints, git-ignored); "
                             "'' disables them")
    args = parser.parse_args()
    os.makedirs(args.results, exist_ok=True)
    if args.checkpoints is None:
        args.checkpoints = os.path.join(args.results, "checkpoints")
    if not args.plot:
        th.set_num_threads(args.threads)
        for seed in args.seeds:
            for method in args.modes:
                run_job(args.demos, method, seed, args)
    plot_all(args.results)


if __name__ == "__main__":
    main()
