"""Throughput and peak memory: GoalGAIL (goalgail mode) vs SB3's DDPG + HerReplayBuffer on FetchPickAndPlace-v4,
and the same for goalGAIL on sb3-contrib's TQC vs TQC + HerReplayBuffer (``--algo goalgail_tqc``).

Both sides are built from the ``zoo_configs/goalgail.yml`` FetchPickAndPlace-v4 entry
(:class:`~sb3_goalgan.experiments.config.ZooEntry`, :mod:`sb3_goalgan.experiments.goalgail`): 3 x 256, batch 256,
gamma 0.98, tau 0.05, lr 1e-3, Gaussian action noise 0.2, HER future k = 4, buffer ``--buffer-size`` (default: the
entry's 1e6), 40 gradient steps per 100 env steps; raw observations (no VecNormalize), one torch thread. The SB3
side is ``DDPG("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=<the entry's
n_sampled_goal / goal_selection_strategy>, **learner_kwargs(entry), action_noise=<the entry's>)``. Each run is its
own subprocess, so its peak RSS (``VmHWM`` of ``/proc/self/status``, read by the run itself at its end) is its own;
the 20 expert demos are recorded once by the parent and loaded from their ``.npz`` by the GoalGAIL runs (140 KiB
of arrays). With ``--algo goalgail_tqc`` the entry is ``zoo_configs/goalgail_tqc.yml``'s, the ``sb3*`` runs are
sb3-contrib's TQC + ``HerReplayBuffer`` and the GoalGAIL runs ``GoalGAILTQC``. Runs (each a set of overrides of
the entry, :func:`side_overrides`):

* ``sb3``: ``stable_baselines3.DDPG`` (or ``sb3_contrib.TQC``) + ``HerReplayBuffer``
* ``sb3_352``: the same with batch 352 (the entry's 256 + 96): as many rows per gradient step as ``goalgail`` (the
  identical-batch reference for it; the table's "vs sb3, same rows" column divides by the ``sb3*`` run with equal
  rows)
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
load hits every side alike, and the median is reported. The JSON (per-repeat numbers, a ``table`` row per run and
a speed / memory ``ratios`` entry per pair of runs) and a markdown table go to
``benchmarks/results/goalgail/throughput.{json,md}``. ``--profile NAME`` writes a cProfile of run NAME instead;
``--components`` times the pieces of a gradient step (``components.json``).

    python benchmarks/throughput.py --steps 2000 --repeats 2
    python benchmarks/throughput.py --profile goalgail --steps 1000 --warmup 300
    python benchmarks/throughput.py --components

The same comparison is the ``throughput`` suite of the benchmark runner (one job = one whole interleaved
comparison, :data:`COMPARISONS`; its CSV has one ``steps_per_second`` row per run, the mean over the repeats)::

    python benchmarks/run.py --suite throughput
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
from typing import Any

DEMO_ARRAYS = ("observation", "achieved_goal", "desired_goal", "actions")
RUNS = ("sb3", "sb3_352", "sb3_352_fused", "her", "goalgail", "goalgail_sb3adam", "goalgail_256", "goalgail_256_dtf4")
#: A runner job's method: the runs it interleaves (the comparison of ``benchmarks/results/goalgail/README.md``).
COMPARISONS: dict[str, tuple[str, ...]] = {
    "goalgail_vs_ddpg": ("sb3", "sb3_352", "sb3_352_fused", "goalgail", "goalgail_sb3adam"),
    "goalgail_tqc_vs_tqc": ("sb3", "sb3_352", "goalgail"),
}
#: Per zoo algo of the config: its config file, the SB3 learner of the ``sb3*`` runs, the GoalGAIL methods of the
#: ``goalgail*`` and ``her`` runs (:data:`sb3_goalgan.experiments.goalgail.METHODS`).
SIDES: dict[str, dict[str, str]] = {
    "goalgail": dict(conf="goalgail.yml", sb3="stable_baselines3.DDPG", goalgail="goalgail", her="her"),
    "goalgail_tqc": dict(conf="goalgail_tqc.yml", sb3="sb3_contrib.TQC", goalgail="goalgail_tqc", her="tqc_her"),
}
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results", "goalgail")
CONF, ENV_ID = "goalgail.yml", "FetchPickAndPlace-v4"
N_DEMOS = 20
#: The CLI's defaults (and the suite's).
STEPS, WARMUP, REPEATS = 2000, 500, 2


def _vm_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


# -- the two sides, from the zoo entry -------------------------------------------------------------------------------
def load_entry(conf: str = CONF, env_id: str = ENV_ID, learner: dict[str, Any] | None = None) -> Any:
    from sb3_goalgan.experiments.config import ZooEntry

    entry = ZooEntry.load(conf, env_id)
    return entry.override(learner=learner) if learner else entry


def side_overrides(entry: Any, name: str, buffer_size: int | None = None) -> dict[str, Any]:
    """The learner overrides of the entry that make run ``name`` (batch sizes from the entry: 256 agent rows,
    96 demo rows)."""
    hp = entry.learner_kwargs()
    batch, demo = int(hp["batch_size"]), int(hp.get("demo_batch_size", 96))
    policy_kwargs = dict(hp.get("policy_kwargs") or {})
    out: dict[str, Any] = {} if buffer_size is None else dict(buffer_size=int(buffer_size))
    if name.startswith("sb3_352"):
        out.update(batch_size=batch + demo)
    if name == "sb3_352_fused":
        out.update(policy_kwargs=dict(policy_kwargs, optimizer_kwargs=dict(fused=True)))
    if name == "goalgail_sb3adam":
        out.update(policy_kwargs=dict(policy_kwargs, optimizer_kwargs={}))
    if name.startswith("goalgail_256"):
        out.update(batch_size=batch - demo, demo_batch_size=demo)
    if name.endswith("_dtf4"):
        out.update(disc_train_freq=4)
    return out


def make_side(entry: Any, name: str, venv: Any, demos: Any, seed: int, algo: str = "goalgail") -> Any:
    """Run ``name``'s learner on ``venv``: the SB3 learner of ``algo`` (DDPG, or sb3-contrib TQC) + HerReplayBuffer
    for ``sb3*``, else GoalGAIL on it (``her`` or ``goalgail`` mode) through
    :func:`sb3_goalgan.experiments.goalgail.make_model`; ``entry`` already holds the run's overrides
    (:func:`side_overrides`)."""
    import importlib

    import numpy as np
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.noise import NormalActionNoise

    from sb3_goalgan.experiments import goalgail as gg

    sides = SIDES[algo]
    if not name.startswith("sb3"):
        kind = "goalgail" if name.startswith("goalgail") else "her"
        return gg.make_model(entry, sides[kind], venv, demos if kind == "goalgail" else None, seed, algo=algo)
    module, cls = sides["sb3"].rsplit(".", 1)
    learner = getattr(importlib.import_module(module), cls)
    kwargs = gg.learner_kwargs(entry, venv.num_envs, seed)
    std = entry.action_noise_std()
    if std is not None:
        n_actions = int(np.prod(venv.action_space.shape))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n_actions), std * np.ones(n_actions))
    her = {k: v for k, v in dict(entry.learner_kwargs().get("replay_buffer_kwargs") or {}).items()
           if k in ("n_sampled_goal", "goal_selection_strategy")}
    return learner("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=her, **kwargs)


# -- one run, in its own process -------------------------------------------------------------------------------------
def child(spec: dict[str, Any]) -> dict[str, Any]:
    """One run (``spec``: name, steps, warmup, buffer_size, demos_path, conf, env, learner, seed, profile_out)."""
    import torch as th

    th.set_num_threads(1)
    from sb3_goalgan.demos.dataset import Demonstrations
    from sb3_goalgan.experiments import goalgail as gg

    name, steps, warmup, seed = spec["name"], int(spec["steps"]), int(spec["warmup"]), int(spec["seed"])
    profile_out = spec.get("profile_out")
    base = load_entry(spec["conf"], spec["env"], spec.get("learner"))
    entry = base.override(learner=side_overrides(base, name, spec.get("buffer_size")))
    rss_imports = _vm_kib("VmRSS")
    # Loaded from the .npz the parent recorded, so that the recording's own memory is not counted.
    demos = Demonstrations.load(spec["demos_path"]) if name.startswith("goalgail") else None
    venv = gg.make_env(entry, 1, seed, normalize=False)
    model = make_side(entry, name, venv, demos, seed, spec.get("algo", "goalgail"))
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
        learner=type(model).__name__,
        env_steps=steps,
        gradient_steps=model._n_updates - updates_before,
        seconds=seconds,
        env_steps_per_second=steps / seconds,
        peak_rss_mib=_vm_kib("VmHWM") / 1024,
        rss_after_imports_mib=rss_imports / 1024,
        rss_after_model_mib=rss_model / 1024,
        buffer_size=int(model.buffer_size),
        demo_bytes=0 if demos is None else int(sum(getattr(demos, k).nbytes for k in DEMO_ARRAYS)),
        rows_per_gradient_step=model.batch_size + getattr(model.replay_buffer, "n_demo_samples", 0),
    )


def run_child(spec: dict[str, Any], verbose: int = 1) -> dict[str, Any]:
    cmd = [sys.executable, os.path.abspath(__file__), "--child", json.dumps(spec)]
    path = os.pathsep.join(p for p in (ROOT, HERE, os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=path)
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    if verbose:
        print(json.dumps(result), flush=True)
    return result


def components(entry: Any, seed: int = 0, repeats: int = 60, algo: str = "goalgail") -> dict[str, float]:
    """Milliseconds per call of the pieces of a gradient step (one thread, 600 env steps into training)."""
    import torch as th

    th.set_num_threads(1)
    from sb3_goalgan.experiments import goalgail as gg

    demos, _ = gg.make_demos("expert", N_DEMOS, seed, entry.env_id, n_check=0)
    venv = gg.make_env(entry, 1, seed, normalize=False)

    def timed(fn) -> float:
        fn()
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        return (time.perf_counter() - start) / repeats * 1000

    out: dict[str, float] = {}
    for name in ("sb3", "her", "goalgail", "goalgail_256"):
        model = make_side(entry.override(learner=side_overrides(entry, name)), name, venv, demos, seed, algo)
        model.learn(600)
        # train(1) alternates steps with and without a discriminator update (disc_train_freq=2).
        out[f"{name}: train(1) [ms]"] = timed(lambda m=model: m.train(1, m.batch_size))
        # What the learner's train samples per gradient step: agent plus demo rows (through the buffer's sample hook,
        # which adds the discriminator reward).
        rows = model.batch_size + getattr(model, "n_demo_rows", 0)
        out[f"{name}: buffer.sample [ms]"] = timed(lambda m=model, n=rows: m.replay_buffer.sample(n))
        if name.startswith("goalgail"):
            hook, model.replay_buffer.sample_hook = model.replay_buffer.sample_hook, None
            batch = model.replay_buffer.sample(rows)  # without the hook: the reward is timed on its own below
            model.replay_buffer.sample_hook = hook
            out[f"{name}: discriminator_reward [ms]"] = timed(lambda m=model, b=batch: m.discriminator_reward(b))
            out[f"{name}: one discriminator update [ms]"] = timed(lambda m=model: m._train_discriminator(1))
            out[f"{name}: sample_discriminator [ms]"] = timed(
                lambda m=model: m.replay_buffer.sample_discriminator(96, 96))
    return out


# -- the interleaved comparison --------------------------------------------------------------------------------------
def median(values: list[float]) -> float:
    values = sorted(values)
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else 0.5 * (values[mid - 1] + values[mid])


def record_demos(folder: str, env_id: str = ENV_ID, seed: int = 0) -> str:
    """The expert demos of the GoalGAIL runs, recorded once (``folder/demos.npz``); returns the path."""
    from sb3_goalgan.experiments import goalgail as gg

    demos, _ = gg.make_demos("expert", N_DEMOS, seed, env_id, n_check=0)
    path = os.path.join(folder, "demos.npz")
    demos.save(path)
    return path


def compare(runs: list[str] | tuple[str, ...], steps: int, warmup: int, repeats: int, buffer_size: int | None,
            command: str, conf: str = CONF, env_id: str = ENV_ID, learner: dict[str, Any] | None = None,
            seed: int = 0, verbose: int = 1, algo: str = "goalgail") -> tuple[dict[str, Any], list[str]]:
    """Every run of ``runs``, ``repeats`` times interleaved, each in its own process; returns the summary (per-repeat
    numbers, medians, ratios, settings) and the markdown table's lines."""
    from sb3_goalgan.experiments import goalgail as gg

    entry = load_entry(conf, env_id, learner)
    with tempfile.TemporaryDirectory() as tmp:
        spec = dict(steps=steps, warmup=warmup, buffer_size=buffer_size, demos_path=record_demos(tmp, env_id, seed),
                    conf=conf, env=env_id, learner=learner or {}, seed=seed, algo=algo)
        results: dict[str, list[dict]] = {name: [] for name in runs}
        for _ in range(repeats):
            for name in runs:
                results[name].append(run_child(dict(spec, name=name), verbose))
    buffer = int(next(iter(results.values()))[0]["buffer_size"]) if runs else buffer_size
    base = results.get("sb3")
    learner_settings = {k: v for k, v in gg.learner_kwargs(entry, 1, seed).items() if k not in ("seed", "device")}
    summary: dict[str, Any] = dict(
        env=env_id, steps=steps, warmup=warmup, repeats=repeats, buffer_size=buffer, threads=1, seed=seed,
        host=platform.node(), command=command, conf=os.path.basename(entry.conf), algo=algo,
        sb3_learner=SIDES[algo]["sb3"],
        learner=dict(learner_settings, action_noise_std=entry.action_noise_std(),
                     her={k: v for k, v in dict(entry.learner_kwargs().get("replay_buffer_kwargs") or {}).items()
                          if k in ("n_sampled_goal", "goal_selection_strategy")}),
        sides={name: side_overrides(entry, name, buffer_size) for name in runs},
        runs=results, table={}, ratios={},
    )
    lines = [
        f"Throughput and peak RSS on {env_id}, {SIDES[algo]['sb3']} (sb3*) vs goalGAIL on it, {steps} timed env "
        f"steps after {warmup} warm-up "
        f"steps, median of {repeats} interleaved runs, 1 torch thread, buffer {buffer:g} "
        f"(`{command}`).",
        "",
        "| run | rows / gradient step | env steps/s | speed vs sb3 | speed vs sb3, same rows | peak RSS (MiB) "
        "| memory vs sb3 |",
        "|---|---|---|---|---|---|---|",
    ]
    # SB3 speed per batch composition (SB3's defaults, unfused Adam): the identical-network, identical-batch
    # reference of each run.
    sb3_by_rows = {
        rs[0]["rows_per_gradient_step"]: name for name, rs in results.items() if name in ("sb3", "sb3_352")
    }
    sps_of = {name: median([r["env_steps_per_second"] for r in rs]) for name, rs in results.items()}
    rss_of = {name: median([r["peak_rss_mib"] for r in rs]) for name, rs in results.items()}
    for name, rs in results.items():
        sps, rss = sps_of[name], rss_of[name]
        rows = rs[0]["rows_per_gradient_step"]
        row = dict(env_steps_per_second=sps, peak_rss_mib=rss, rows_per_gradient_step=rows)
        if base:
            row["speed_ratio"] = sps / sps_of["sb3"]
            row["memory_ratio"] = rss / rss_of["sb3"]
        if rows in sb3_by_rows:
            row["same_rows_speed_ratio"] = sps / sps_of[sb3_by_rows[rows]]
        summary["table"][name] = row
        # One entry per pair (run, reference): vs sb3, and vs the sb3 run with as many rows per gradient step.
        for ref in dict.fromkeys(r for r in ("sb3", sb3_by_rows.get(rows)) if r in sps_of and r != name):
            summary["ratios"][f"{name}/{ref}"] = dict(run=name, reference=ref, ratio=sps / sps_of[ref],
                                                      memory_ratio=rss / rss_of[ref],
                                                      same_rows=results[ref][0]["rows_per_gradient_step"] == rows)
        ratios = (f"{row['speed_ratio']:.2f}x", f"{row['memory_ratio']:.2f}x") if base else ("-", "-")
        same = f"{row['same_rows_speed_ratio']:.2f}x" if "same_rows_speed_ratio" in row else "-"
        lines.append(f"| {name} | {rows} | {sps:.1f} | {ratios[0]} | {same} | {rss:.0f} | {ratios[1]} |")
    return summary, lines


def write_outputs(summary: dict[str, Any], lines: list[str], json_path: str, md_path: str) -> None:
    from sb3_goalgan.common.io import atomic_write_json, atomic_write_text

    atomic_write_json(json_path, summary, indent=2)
    atomic_write_text(md_path, "\n".join(lines) + "\n")


# -- the runner's kind "throughput" ----------------------------------------------------------------------------------
def run_throughput_job(job: Any, paths: dict[str, str], verbose: int) -> dict[str, Any]:
    """One job of a ``throughput`` suite (``benchmarks/run.py``): the whole interleaved comparison
    ``COMPARISONS[job.method]`` on ``job.env``, ``job.budget`` timed env steps per run, ``options`` ``warmup`` /
    ``repeats`` / ``buffer_size`` of the suite. Writes the job's CSV (one ``steps_per_second`` row per run: the
    mean over the repeats) and the table beside it (``<job>.md``); returns the summary (the runner writes it).
    ``--overrides '{"options": {"warmup": 100, "repeats": 1}}'`` changes the options, ``{"learner": ...}`` the entry
    of every run."""
    from sb3_goalgan.common.io import atomic_write_text
    from sb3_goalgan.common.results import write_rows
    from sb3_goalgan.experiments.config import zoo_command

    suite = job.spec
    options = getattr(job, "options", suite.options)  # the suite's, with the job's "options" overrides
    if job.method not in COMPARISONS:
        raise ValueError(f"unknown comparison {job.method!r}; choose one of {sorted(COMPARISONS)}")
    learner: dict[str, Any] = {}
    for layer in (suite.overrides, suite.method_overrides.get(job.method, {}),
                  json.loads(job.overrides) if job.overrides else {}):
        unknown = sorted(set(layer) - {"learner", "options"})
        if unknown:
            raise ValueError(f"{job.name}: a throughput job takes learner and options overrides only, not {unknown}")
        learner.update(layer.get("learner", {}))
    steps = job.budget or STEPS
    summary, lines = compare(
        COMPARISONS[job.method], steps, int(options.get("warmup", WARMUP)), int(options.get("repeats", REPEATS)),
        options.get("buffer_size"), job.command(), conf=suite.conf, env_id=job.env, learner=learner or None,
        seed=job.seed, verbose=verbose, algo=suite.algo)
    rows = [dict(method=name, env=job.env, seed=job.seed, env_steps=steps,
                 steps_per_second=sum(r["env_steps_per_second"] for r in rs) / len(rs))
            for name, rs in summary["runs"].items()]
    write_rows(paths["csv"], rows, "steps_per_second")
    atomic_write_text(paths["json"][: -len(".json")] + ".md", "\n".join(lines) + "\n")
    entry = load_entry(suite.conf, job.env, learner or None)
    return dict(summary, suite=job.suite, tag=job.tag, method=job.method, seed=job.seed, env_steps=steps,
                comparison=list(COMPARISONS[job.method]),
                zoo_command=zoo_command(suite.algo, entry, job.seed, int(options.get("warmup", WARMUP)) + steps,
                                        ("-params", "mode:'goalgail'")))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=STEPS, help="timed env steps per run")
    parser.add_argument("--warmup", type=int, default=WARMUP, help="env steps before the timing starts")
    parser.add_argument("--buffer-size", type=int, default=None, help="replay buffer size (default: the entry's)")
    parser.add_argument("--repeats", type=int, default=REPEATS)
    parser.add_argument("--runs", nargs="+", default=list(RUNS), choices=RUNS)
    parser.add_argument("--algo", choices=sorted(SIDES), default="goalgail",
                        help="goalgail: DDPG (zoo_configs/goalgail.yml); goalgail_tqc: TQC (goalgail_tqc.yml)")
    parser.add_argument("--profile", choices=RUNS, default=None, help="only profile this run")
    parser.add_argument("--components", action="store_true", help="only time the pieces of a gradient step")
    parser.add_argument("--results", default=RESULTS)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)  # internal: one run, in this process
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return
    os.makedirs(args.results, exist_ok=True)
    command = "python " + " ".join(shlex.quote(a) for a in sys.argv)
    if args.components:
        result = components(load_entry(SIDES[args.algo]["conf"]), algo=args.algo)
        from sb3_goalgan.common.io import atomic_write_json

        atomic_write_json(os.path.join(args.results, "components.json"), dict(result, command=command), indent=2)
        for key, value in result.items():
            print(f"{key:45s} {value:7.2f}")
        return
    if args.profile:
        out = os.path.join(args.results, f"profile_{args.profile}.txt")
        with tempfile.TemporaryDirectory() as tmp:
            run_child(dict(name=args.profile, steps=args.steps, warmup=args.warmup, buffer_size=args.buffer_size,
                           demos_path=record_demos(tmp), conf=SIDES[args.algo]["conf"], env=ENV_ID, learner={},
                           seed=0, algo=args.algo, profile_out=out))
        print(f"wrote {out}")
        return
    summary, lines = compare(args.runs, args.steps, args.warmup, args.repeats, args.buffer_size, command,
                             conf=SIDES[args.algo]["conf"], algo=args.algo)
    write_outputs(summary, lines, os.path.join(args.results, "throughput.json"),
                  os.path.join(args.results, "throughput.md"))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
