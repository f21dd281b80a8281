"""Throughput and peak memory: GoalGAIL (goalgail mode) vs SB3's DDPG + HerReplayBuffer on FetchPickAndPlace-v4.

Both sides use the learner of ``goalgail_fetch.py`` (3 x 256, batch 256, gamma 0.98, tau 0.05, lr 1e-3, noise 0.2,
HER future k = 4, buffer ``--buffer-size``, 40 gradient steps per 100 env steps), raw observations (no
VecNormalize), one torch thread. Each run is its own subprocess, so its peak RSS (``VmHWM`` of
``/proc/self/status``, read by the run itself at its end) is its own; the 20 expert demos are recorded once by
the parent and loaded from their ``.npz`` by the GoalGAIL runs (140 KiB of arrays). Runs:

* ``sb3``: ``stable_baselines3.DDPG`` + ``HerReplayBuffer``
* ``sb3_352``: the same with batch 352: as many rows per gradient step as ``goalgail`` (the identical-batch
  reference for it; the table's "vs sb3, same rows" column divides by the ``sb3*`` run with equal rows)
* ``sb3_352_fused``: ``sb3_352`` with PyTorch's fused Adam (GoalGAIL's default optimiser): what the same
  optimiser gives SB3 itself
* ``her``: ``GoalGAIL(mode="her")`` (same algorithm as ``sb3``: measures the subclass and buffer overhead)
* ``goalgail``: ``GoalGAIL(mode="goalgail")``, 20 expert demos, 256 agent + 96 demo rows per gradient step, one
  discriminator update every 2 gradient steps (the benchmark's configuration)
* ``goalgail_sb3adam``: ``goalgail`` with SB3's default (unfused) Adam, ``policy_kwargs`` ``optimizer_kwargs={}``
* ``goalgail_256``: the same with 160 agent + 96 demo rows: as many rows per gradient step as ``sb3``
* ``goalgail_256_dtf4``: ``goalgail_256`` with ``disc_train_freq=4`` (one discriminator update every 4 gradient
  steps instead of 2: half the discriminator's training compute; an algorithmic change, not the default)

Timing: ``--warmup`` env steps first (buffer filling, learning starts), then ``--steps`` timed env steps; the
runs are interleaved ``--repeats`` times (sb3, her, goalgail, ... sb3, her, ...) so that a change in the machine's
load hits every side alike, and the median is reported. The JSON and a markdown table go to
``benchmarks/results/goalgail/throughput.{json,md}``. ``--profile NAME`` writes a cProfile of run NAME instead;
``--components`` times the pieces of a gradient step (``components.json``).

    python benchmarks/goalgail_throughput.py --steps 2000 --repeats 2
    python benchmarks/goalgail_throughput.py --profile goalgail --steps 1000 --warmup 300
    python benchmarks/goalgail_throughput.py --components
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import shlex
import subprocess
import sys
import tempfile
import time

DEMO_ARRAYS = ("observation", "achieved_goal", "desired_goal", "actions")
RUNS = ("sb3", "sb3_352", "sb3_352_fused", "her", "goalgail", "goalgail_sb3adam", "goalgail_256", "goalgail_256_dtf4")
HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results", "goalgail")


def _vm_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


def child(name: str, steps: int, warmup: int, buffer_size: int, demos_path: str, profile_out: str | None) -> dict:
    import torch as th

    th.set_num_threads(1)
    from goalgail_fetch import DDPG_KWARGS, ENV_ID, make_env, make_model

    from sb3_goalgan.demos.dataset import Demonstrations

    rss_imports = _vm_kib("VmRSS")
    # Loaded from the .npz the parent recorded, so that the recording's own memory is not counted.
    method = "goalgail" if name.startswith("goalgail") else "her"
    demos = Demonstrations.load(demos_path) if method == "goalgail" else None
    venv = make_env(ENV_ID, 1, 0, normalize=False)
    algo_kwargs: dict = dict(buffer_size=buffer_size)
    if name.startswith("sb3_352"):
        algo_kwargs.update(batch_size=352)
    policy_kwargs = dict(DDPG_KWARGS["policy_kwargs"])
    if name == "sb3_352_fused":
        algo_kwargs.update(policy_kwargs=dict(policy_kwargs, optimizer_kwargs=dict(fused=True)))
    if name == "goalgail_sb3adam":
        algo_kwargs.update(policy_kwargs=dict(policy_kwargs, optimizer_kwargs={}))
    if name.startswith("goalgail_256"):
        algo_kwargs.update(batch_size=256 - 96, demo_batch_size=96)
    if name.endswith("_dtf4"):
        algo_kwargs.update(disc_train_freq=4)
    model = make_model(method, venv, demos, 0, algo_kwargs=algo_kwargs, sb3=name.startswith("sb3"))
    rss_model = _vm_kib("VmRSS")
    model.learn(warmup)
    updates_before = model._n_updates
    profiler = cProfile.Profile() if profile_out else None
    start = time.perf_counter()
    if profiler:
        profiler.enable()
    model.learn(steps, reset_num_timesteps=False)
    if profiler:
        profiler.disable()
    seconds = time.perf_counter() - start
    if profiler and profile_out:
        text = io.StringIO()
        stats = pstats.Stats(profiler, stream=text)
        stats.sort_stats("cumulative").print_stats(40)
        stats.sort_stats("tottime").print_stats(25)
        with open(profile_out, "w") as f:
            f.write(f"# cProfile of {name}: {steps} env steps after {warmup} warm-up steps, {seconds:.1f} s\n")
            f.write(text.getvalue())
    return dict(
        name=name,
        env_steps=steps,
        gradient_steps=model._n_updates - updates_before,
        seconds=seconds,
        env_steps_per_second=steps / seconds,
        peak_rss_mib=_vm_kib("VmHWM") / 1024,
        rss_after_imports_mib=rss_imports / 1024,
        rss_after_model_mib=rss_model / 1024,
        buffer_size=buffer_size,
        demo_bytes=0 if demos is None else int(sum(getattr(demos, k).nbytes for k in DEMO_ARRAYS)),
        rows_per_gradient_step=model.batch_size + getattr(model.replay_buffer, "n_demo_samples", 0),
    )


def components(repeats: int = 60) -> dict[str, float]:
    """Milliseconds per call of the pieces of a gradient step (one thread, 600 env steps into training)."""
    import torch as th

    th.set_num_threads(1)
    from goalgail_fetch import ENV_ID, make_demos, make_env, make_model

    demos, _ = make_demos("expert", 20, 0, n_check=0)
    venv = make_env(ENV_ID, 1, 0, normalize=False)

    def timed(fn) -> float:
        fn()
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        return (time.perf_counter() - start) / repeats * 1000

    out: dict[str, float] = {}
    for name, method, kwargs in (("sb3", "her", {}), ("her", "her", {}), ("goalgail", "goalgail", {}),
                                 ("goalgail_256", "goalgail", dict(batch_size=160))):
        model = make_model(method, venv, demos, 0, algo_kwargs=kwargs, sb3=name == "sb3")
        model.learn(600)
        # train(1) alternates steps with and without a discriminator update (disc_train_freq=2).
        out[f"{name}: train(1) [ms]"] = timed(lambda m=model: m.train(1, m.batch_size))
        # What the learner's train samples per gradient step: agent plus demo rows (through the buffer's sample hook,
        # which adds the discriminator reward).
        rows = model.batch_size + getattr(model, "n_demo_rows", 0)
        out[f"{name}: buffer.sample [ms]"] = timed(lambda m=model, n=rows: m.replay_buffer.sample(n))
        if method == "goalgail":
            hook, model.replay_buffer.sample_hook = model.replay_buffer.sample_hook, None
            batch = model.replay_buffer.sample(rows)  # without the hook: the reward is timed on its own below
            model.replay_buffer.sample_hook = hook
            out[f"{name}: discriminator_reward [ms]"] = timed(lambda m=model, b=batch: m.discriminator_reward(b))
            out[f"{name}: one discriminator update [ms]"] = timed(lambda m=model: m._train_discriminator(1))
            out[f"{name}: sample_discriminator [ms]"] = timed(
                lambda m=model: m.replay_buffer.sample_discriminator(96, 96))
    return out


def run_child(name: str, args: argparse.Namespace, profile_out: str | None = None) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--child", name, "--steps", str(args.steps),
           "--warmup", str(args.warmup), "--buffer-size", str(args.buffer_size), "--demos-path", args.demos_path]
    if profile_out:
        cmd += ["--profile-out", profile_out]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=HERE + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    print(json.dumps(result), flush=True)
    return result


def median(values: list[float]) -> float:
    values = sorted(values)
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else 0.5 * (values[mid - 1] + values[mid])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps per run")
    parser.add_argument("--warmup", type=int, default=500, help="env steps before the timing starts")
    parser.add_argument("--buffer-size", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--runs", nargs="+", default=list(RUNS), choices=RUNS)
    parser.add_argument("--profile", choices=RUNS, default=None, help="only profile this run")
    parser.add_argument("--components", action="store_true", help="only time the pieces of a gradient step")
    parser.add_argument("--results", default=RESULTS)
    parser.add_argument("--child", choices=RUNS, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--profile-out", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--demos-path", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.steps, args.warmup, args.buffer_size, args.demos_path,
                               args.profile_out)))
        return
    os.makedirs(args.results, exist_ok=True)
    sys.path.insert(0, HERE)
    if args.components:
        result = components()
        with open(os.path.join(args.results, "components.json"), "w") as f:
            json.dump(dict(result, command="python " + " ".join(shlex.quote(a) for a in sys.argv)), f, indent=2)
        for key, value in result.items():
            print(f"{key:45s} {value:7.2f}")
        return
    from goalgail_fetch import make_demos

    demos, _ = make_demos("expert", 20, 0, n_check=0)
    tmp = tempfile.TemporaryDirectory()
    args.demos_path = os.path.join(tmp.name, "demos.npz")
    demos.save(args.demos_path)
    if args.profile:
        out = os.path.join(args.results, f"profile_{args.profile}.txt")
        run_child(args.profile, args, profile_out=out)
        print(f"wrote {out}")
        return

    runs: dict[str, list[dict]] = {name: [] for name in args.runs}
    for _ in range(args.repeats):
        for name in args.runs:
            runs[name].append(run_child(name, args))
    base = runs.get("sb3")
    summary: dict = dict(
        env="FetchPickAndPlace-v4", steps=args.steps, warmup=args.warmup, repeats=args.repeats,
        buffer_size=args.buffer_size, threads=1, host=platform.node(),
        command="python " + " ".join(shlex.quote(a) for a in sys.argv), runs=runs, table={},
    )
    lines = [
        f"Throughput and peak RSS on FetchPickAndPlace-v4, {args.steps} timed env steps after {args.warmup} warm-up "
        f"steps, median of {args.repeats} interleaved runs, 1 torch thread, buffer {args.buffer_size:g} "
        f"(`{summary['command']}`).",
        "",
        "| run | rows / gradient step | env steps/s | speed vs sb3 | speed vs sb3, same rows | peak RSS (MiB) "
        "| memory vs sb3 |",
        "|---|---|---|---|---|---|---|",
    ]
    # SB3 speed per batch composition (SB3's defaults, unfused Adam): the identical-network, identical-batch
    # reference of each run.
    sb3_by_rows = {
        results[0]["rows_per_gradient_step"]: median([r["env_steps_per_second"] for r in results])
        for name, results in runs.items()
        if name in ("sb3", "sb3_352")
    }
    for name, results in runs.items():
        sps = median([r["env_steps_per_second"] for r in results])
        rss = median([r["peak_rss_mib"] for r in results])
        rows = results[0]["rows_per_gradient_step"]
        row = dict(env_steps_per_second=sps, peak_rss_mib=rss, rows_per_gradient_step=rows)
        if base:
            row["speed_ratio"] = sps / median([r["env_steps_per_second"] for r in base])
            row["memory_ratio"] = rss / median([r["peak_rss_mib"] for r in base])
        if rows in sb3_by_rows:
            row["same_rows_speed_ratio"] = sps / sb3_by_rows[rows]
        summary["table"][name] = row
        ratios = (f"{row['speed_ratio']:.2f}x", f"{row['memory_ratio']:.2f}x") if base else ("-", "-")
        same = f"{row['same_rows_speed_ratio']:.2f}x" if "same_rows_speed_ratio" in row else "-"
        lines.append(f"| {name} | {rows} | {sps:.1f} | {ratios[0]} | {same} | {rss:.0f} | {ratios[1]} |")
    with open(os.path.join(args.results, "throughput.json"), "w") as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(args.results, "throughput.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
