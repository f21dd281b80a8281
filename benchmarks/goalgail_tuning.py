"""Default-tuning check of goalGAIL's reward combination on FetchReach-v4 (small budget).

Question: does the paper's ``gail_reward_combine="mix"`` (r = (1 - delta) r_env + delta f(D), delta_0 = 1) learn
FetchReach in a small budget, or only the released code's ``"add"`` (r = r_env + delta f(D)), and does
observation normalisation (VecNormalize, as HER's normaliser) matter?

Grid: combine in {mix, add} (and ``her``: the same learner without demos, a control) x VecNormalize in
{on, off} x seeds; 10 scripted-expert demos; the ``zoo_configs/goalgail.yml`` FetchReach-v4 entry
(:class:`~sb3_goalgan.experiments.config.ZooEntry`; gamma 0.98, tau 0.05, lr 1e-3, noise 0.2, HER k = 4) with the
small learner of the FetchReach test in ``tests/goalgail`` as overrides (:data:`SMALL_LEARNER`: actor / critic /
discriminator 64 x 64, batch 128 + 32 demo rows, **one gradient step per env step**, learning from 100 steps) and
``normalize`` on (``VecNormalize`` of observations, clip 5, rewards left sparse) or off; built by
:mod:`sb3_goalgan.experiments.goalgail`; deterministic success over 20 episodes every 500 steps
(:class:`~sb3_goalgan.experiments.evaluation.SuccessEvaluator`). Every run is written to ``tuning_fetchreach.json``
as soon as it ends (runs already there are skipped), and a markdown table to ``tuning_fetchreach.md``; each run's
curve goes to a scratch CSV (``method,env,seed,env_steps,success_rate``) in the temp folder.

    python benchmarks/goalgail_tuning.py --steps 2500 --seeds 0 1
    python benchmarks/goalgail_tuning.py --steps 2500 --seeds 0 1 --combines her --normalize on   # control
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import tempfile
import time

import numpy as np
import torch as th

from sb3_goalgan.common.io import atomic_write_json, read_json
from sb3_goalgan.experiments import goalgail as gg
from sb3_goalgan.experiments.config import ZooEntry
from sb3_goalgan.experiments.evaluation import SuccessEvaluator
from sb3_goalgan.experiments.loop import run_resumable
from sb3_goalgan.goalgail import GoalGAIL

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "goalgail")
CONF, ENV = "goalgail.yml", "FetchReach-v4"
#: Overrides of the entry: the small learner of the FetchReach test (learning from 100 steps, as the runs of
#: ``tuning_fetchreach.md`` did).
SMALL_LEARNER = dict(train_freq=1, gradient_steps=1, batch_size=128, demo_batch_size=32, learning_starts=100,
                     policy_kwargs=dict(net_arch=[64, 64]), discriminator_kwargs=dict(net_arch=(64, 64)))
#: ``normalize`` of the entry for "on": observation normalisation like HER's normaliser (clip 5), sparse rewards.
NORMALIZE = dict(norm_obs=True, norm_reward=False, clip_obs=5.0)


def make_entry(combine: str, norm: str, gail_weight: float) -> ZooEntry:
    """The FetchReach-v4 entry with the run's overrides (``her``: the same learner, no GoalGAIL settings)."""
    learner: dict = dict(SMALL_LEARNER, normalize=NORMALIZE if norm == "on" else False)
    if combine != "her":
        learner.update(gail_reward_combine=combine, gail_weight=gail_weight)
    return ZooEntry.load(CONF, ENV).override(learner=learner)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2500)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--combines", nargs="+", default=["mix", "add"], choices=["mix", "add", "her"],
                        help="her: control run, HER without demos")
    parser.add_argument("--normalize", nargs="+", default=["on", "off"], choices=["on", "off"])
    parser.add_argument("--gail-weight", type=float, default=1.0)
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--n-eval", type=int, default=20)
    parser.add_argument("--results", default=RESULTS)
    parser.add_argument("--verbose", type=int, default=0, help="1: print each evaluation")
    args = parser.parse_args()
    th.set_num_threads(1)
    os.makedirs(args.results, exist_ok=True)
    out_json = os.path.join(args.results, "tuning_fetchreach.json")
    runs = read_json(out_json) if os.path.exists(out_json) else []
    done = {(r["combine"], r["normalize"], r["gail_weight"], r["seed"], r["steps"]) for r in runs}
    command = "python " + " ".join(shlex.quote(a) for a in sys.argv)
    for seed in args.seeds:
        demos, _ = gg.make_demos("expert", 10, seed, ENV, n_check=0)  # recording seed 10_000 + seed
        for norm in args.normalize:
            for combine in args.combines:
                key = (combine, norm, args.gail_weight, seed, args.steps)
                if key in done:
                    continue
                start = time.time()
                entry = make_entry(combine, norm, args.gail_weight)
                venv = gg.make_env(entry, 1, seed)
                eval_env = gg.make_env(entry, 10, 1_000_000 + seed, training=False)
                # her: the control, the same learner without demos and discriminator
                method = "her" if combine == "her" else "goalgail"
                csv = os.path.join(tempfile.gettempdir(), f"tuning_{combine}_{norm}_{seed}.csv")
                loop = run_resumable(
                    make_model=lambda env, e=entry, m=method, d=demos, s=seed: gg.make_model(e, m, env, d, s),
                    model_class=GoalGAIL, venv=venv, evaluator=SuccessEvaluator(eval_env, args.n_eval),
                    key={"method": f"{combine}/{norm}", "env": ENV, "seed": seed}, total_env_steps=args.steps,
                    eval_every=args.eval_every, csv_path=csv, verbose=args.verbose)
                model, curve = loop.model, [(r["env_steps"], r["success_rate"]) for r in loop.rows]
                run = dict(combine=combine, normalize=norm, gail_weight=args.gail_weight, seed=seed,
                           steps=args.steps, curve=curve, final_success_rate=curve[-1][1],
                           disc_acc_expert=model.logger.name_to_value.get("train/disc_acc_expert"),
                           disc_acc_gen=model.logger.name_to_value.get("train/disc_acc_gen"),
                           seconds=time.time() - start, command=command)
                venv.close()
                eval_env.close()
                print(json.dumps(run), flush=True)
                runs.append(run)
                atomic_write_json(out_json, runs, indent=2)
    write_table(runs, os.path.join(args.results, "tuning_fetchreach.md"))


def write_table(runs: list[dict], path: str) -> None:
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["combine"], r["normalize"], r["gail_weight"], r["steps"]), []).append(r)
    lines = ["| combine | VecNormalize | delta_0 | env steps | seeds | final success per seed | mean | "
             "success curve (mean over seeds) |", "|---|---|---|---|---|---|---|---|"]
    for (combine, norm, weight, steps), rs in sorted(groups.items()):
        finals = [r["final_success_rate"] for r in rs]
        curve = np.mean([[v for _, v in r["curve"]] for r in rs], axis=0)
        xs = [s for s, _ in rs[0]["curve"]]
        curve_txt = ", ".join(f"{x}: {v:.2f}" for x, v in zip(xs, curve))
        lines.append(f"| {combine} | {norm} | {weight:g} | {steps} | {len(rs)} | "
                     f"{', '.join(f'{v:.2f}' for v in finals)} | {np.mean(finals):.2f} | {curve_txt} |")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
