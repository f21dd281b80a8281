"""Default-tuning check of goalGAIL's reward combination on FetchReach-v4 (small budget).

Question: does the paper's ``gail_reward_combine="mix"`` (r = (1 - delta) r_env + delta f(D), delta_0 = 1) learn
FetchReach in a small budget, or only the released code's ``"add"`` (r = r_env + delta f(D)), and does
observation normalisation (VecNormalize, as HER's normaliser) matter?

Grid: combine in {mix, add} (and ``her``: the same learner without demos, a control) x VecNormalize in
{on, off} x seeds; 10 scripted-expert demos; the small learner of the FetchReach test in ``tests/goalgail``
(actor / critic / discriminator 64 x 64, batch 128 + 32 demo rows, **one gradient step per env step**) with the
rest of ``goalgail_fetch.py``'s settings (gamma 0.98, tau 0.05, lr 1e-3, noise 0.2, HER k = 4); deterministic
success over 20 episodes every 500 steps. Every run is written to ``tuning_fetchreach.json`` as soon as it ends
(runs already there are skipped), and a markdown table to ``tuning_fetchreach.md``.

    python benchmarks/goalgail_tuning.py --steps 2500 --seeds 0 1
    python benchmarks/goalgail_tuning.py --steps 2500 --seeds 0 1 --combines her --normalize on   # control
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time

import numpy as np
import torch as th
from goalgail_fetch import RESULTS, SuccessEvalCallback, make_env, make_eval_env, make_model

from sb3_goalgan.demos.record import record_demonstrations

ENV = "FetchReach-v4"
SMALL_LEARNER = dict(train_freq=1, gradient_steps=1, batch_size=128, demo_batch_size=32,
                     policy_kwargs=dict(net_arch=[64, 64]), disc_net_arch=(64, 64))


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
    args = parser.parse_args()
    th.set_num_threads(1)
    os.makedirs(args.results, exist_ok=True)
    out_json = os.path.join(args.results, "tuning_fetchreach.json")
    runs = json.load(open(out_json)) if os.path.exists(out_json) else []
    done = {(r["combine"], r["normalize"], r["gail_weight"], r["seed"], r["steps"]) for r in runs}
    command = "python " + " ".join(shlex.quote(a) for a in sys.argv)
    for seed in args.seeds:
        demos = record_demonstrations(ENV, 10, seed=10_000 + seed)
        for norm in args.normalize:
            for combine in args.combines:
                key = (combine, norm, args.gail_weight, seed, args.steps)
                if key in done:
                    continue
                start = time.time()
                venv = make_env(ENV, 1, seed, norm == "on")
                eval_env = make_eval_env(ENV, 1_000_000 + seed, norm == "on")
                if combine == "her":  # control: the same learner without demos and discriminator
                    model = make_model("her", venv, None, seed, algo_kwargs=SMALL_LEARNER)
                else:
                    model = make_model("goalgail", venv, demos, seed, algo_kwargs=dict(
                        SMALL_LEARNER, gail_reward_combine=combine, gail_weight=args.gail_weight))
                csv = os.path.join("/tmp", f"tuning_{combine}_{norm}_{seed}.csv")
                if os.path.exists(csv):
                    os.remove(csv)
                cb = SuccessEvalCallback(eval_env, csv, f"{combine}/{norm}", seed, args.eval_every, args.n_eval,
                                         env_id=ENV)
                model.learn(args.steps, callback=cb)
                if cb.history[-1][0] < model.num_timesteps:
                    cb.evaluate()
                run = dict(combine=combine, normalize=norm, gail_weight=args.gail_weight, seed=seed,
                           steps=args.steps, curve=cb.history, final_success_rate=cb.history[-1][1],
                           disc_acc_expert=model.logger.name_to_value.get("train/disc_acc_expert"),
                           disc_acc_gen=model.logger.name_to_value.get("train/disc_acc_gen"),
                           seconds=time.time() - start, command=command)
                print(json.dumps(run), flush=True)
                runs.append(run)
                with open(out_json, "w") as f:
                    json.dump(runs, f, indent=2)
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
