"""Record demonstration episodes from a scripted (optionally perturbed) expert.

Command line::

    python -m sb3_goalgan.demos.record --env FetchPickAndPlace-v4 -n 20 --out demos.npz \\
        [--noise-std 0.1] [--epsilon 0.2] [--seed 0] [--only-successful] [--state-only] [--minari-id ID]

writes the episodes to a ``.npz`` file (:class:`~sb3_goalgan.demos.dataset.Demonstrations`) and/or, with
``--minari-id``, as a local Minari dataset (:func:`~sb3_goalgan.demos.minari.save_minari`, under
``MINARI_DATASETS_PATH``), and prints the expert's success rate over the episodes it ran.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_goalgan.demos.dataset import OBS_KEYS, Demonstrations
from sb3_goalgan.demos.experts import Expert, NoisyExpert, make_expert

# Gymnasium-Robotics reports success under "is_success" (Fetch, hand) or "success" (mazes).
SUCCESS_KEYS = ("is_success", "success")
# Upper bound on the steps of one episode when the env has no time limit of its own, so that an
# expert that never terminates a non-truncated env cannot hang the recording.
DEFAULT_STEP_LIMIT = 1000


def episode_success(info: dict[str, Any]) -> bool | None:
    """The success flag of a step's ``info`` (``None`` if the env reports none).

    :param info: the info dict returned by ``env.step``
    """
    for key in SUCCESS_KEYS:
        if key in info:
            return bool(np.asarray(info[key]).item())
    return None


def _make_env(env_id: str | gym.Env, env_kwargs: dict[str, Any]) -> tuple[gym.Env, bool]:
    if isinstance(env_id, gym.Env):
        if env_kwargs:
            raise ValueError(f"env kwargs {sorted(env_kwargs)} only apply when the env is given by id")
        return env_id, False
    # Importing gymnasium_robotics registers its envs; done here so that importing this module
    # stays cheap for code that only loads recorded demonstrations.
    import gymnasium_robotics  # noqa: F401

    return gym.make(env_id, **env_kwargs), True


def run_episode(
    env: gym.Env,
    expert: Callable[[dict[str, np.ndarray]], np.ndarray],
    seed: int,
    max_steps: int,
) -> dict[str, Any]:
    """Run one episode and return its arrays (``L + 1`` observations, ``L`` actions) and success.

    :param env: the env (reset with ``seed``)
    :param expert: the policy
    :param seed: the reset seed of this episode
    :param max_steps: stop after this many steps even if the env neither terminates nor truncates
    """
    obs, info = env.reset(seed=seed)
    if isinstance(expert, Expert):
        expert.reset()
    rows: dict[str, list[np.ndarray]] = {key: [np.asarray(obs[key]).copy()] for key in OBS_KEYS}
    actions: list[np.ndarray] = []
    success = episode_success(info)
    done = False
    while not done and len(actions) < max_steps:
        action = np.asarray(expert(obs))
        obs, _, terminated, truncated, info = env.step(action)
        actions.append(action.copy())
        for key in OBS_KEYS:
            rows[key].append(np.asarray(obs[key]).copy())
        success = episode_success(info)
        done = terminated or truncated
    episode: dict[str, Any] = {key: np.stack(value) for key, value in rows.items()}
    episode["actions"] = np.stack(actions)
    episode["success"] = success
    return episode


def record_demonstrations(
    env_id: str | gym.Env,
    n_episodes: int,
    expert: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None,
    seed: int = 0,
    noise_std: float = 0.0,
    epsilon: float = 0.0,
    only_successful: bool = False,
    state_only: bool = False,
    max_attempts: int | None = None,
    callback: Callable[[int, bool | None], None] | None = None,
    **env_kwargs: Any,
) -> Demonstrations:
    """Record ``n_episodes`` full episodes of an expert.

    Each episode has ``L`` actions and ``L + 1`` observations (the reset observation included); its
    ``success`` is the last step's ``info["is_success"]`` (or ``info["success"]`` for the mazes).
    The result depends only on the arguments: the episode reset seeds and the perturbation RNG
    are both derived from ``seed``.

    :param env_id: an env id (made with ``gym.make(env_id, **env_kwargs)`` and closed afterwards)
        or an env, used as is (and left open)
    :param n_episodes: the number of episodes to return
    :param expert: the policy; by default the scripted expert of :func:`make_expert`
    :param seed: seed for the episode resets and the action perturbations
    :param noise_std: Gaussian action noise std added to the expert (see :class:`NoisyExpert`)
    :param epsilon: probability of a uniform random action (see :class:`NoisyExpert`)
    :param only_successful: keep only successful episodes, running more until there are ``n_episodes``
    :param state_only: drop the actions (state-only demonstrations)
    :param max_attempts: with ``only_successful``, give up after this many episodes
        (default ``20 * n_episodes``)
    :param callback: called after every episode run as ``callback(attempt_index, success)``
    :param env_kwargs: forwarded to ``gym.make`` (e.g. ``max_episode_steps``)
    :raises RuntimeError: if ``only_successful`` and too few episodes succeeded in ``max_attempts``
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    env, owns_env = _make_env(env_id, env_kwargs)
    # Independent streams for the resets and for the noise: changing the noise level must not
    # change which initial states are drawn.
    reset_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
    reset_rng = np.random.default_rng(reset_seq)
    noise_rng = np.random.default_rng(noise_seq)
    try:
        if expert is None:
            policy: Callable[[dict[str, np.ndarray]], np.ndarray] = make_expert(
                env, noise_std=noise_std, epsilon=epsilon, rng=noise_rng
            )
        elif noise_std > 0 or epsilon > 0:
            policy = NoisyExpert(expert, env.action_space, noise_std=noise_std, epsilon=epsilon, rng=noise_rng)
        else:
            policy = expert
        spec_limit = env.spec.max_episode_steps if env.spec is not None else None
        max_steps = spec_limit if spec_limit is not None else DEFAULT_STEP_LIMIT
        if max_attempts is None:
            max_attempts = 20 * n_episodes if only_successful else n_episodes

        episodes: list[dict[str, Any]] = []
        attempt = 0
        while len(episodes) < n_episodes:
            if attempt >= max_attempts:
                raise RuntimeError(
                    f"only {len(episodes)} of {attempt} episodes succeeded, {n_episodes} needed; "
                    "raise max_attempts or lower the noise"
                )
            episode = run_episode(env, policy, seed=int(reset_rng.integers(2**31 - 1)), max_steps=max_steps)
            attempt += 1
            if callback is not None:
                callback(attempt - 1, episode["success"])
            if only_successful:
                if episode["success"] is None:
                    raise RuntimeError("only_successful needs an env that reports success in its info")
                if not episode["success"]:
                    continue
            episodes.append(episode)
    finally:
        if owns_env:
            env.close()

    if any(ep["success"] is None for ep in episodes):
        for ep in episodes:
            del ep["success"]
    demos = Demonstrations.from_episodes(episodes)
    return demos.without_actions() if state_only else demos


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    """
    parser = argparse.ArgumentParser(
        prog="python -m sb3_goalgan.demos.record",
        description="Record scripted-expert demonstrations to a .npz file.",
    )
    parser.add_argument("--env", required=True, help="env id, e.g. FetchPickAndPlace-v4 or PointMaze_UMaze-v3")
    parser.add_argument("-n", "--n-episodes", type=int, required=True, help="number of episodes to record")
    parser.add_argument("--out", default=None, help="output .npz path (needed unless --minari-id is given)")
    parser.add_argument(
        "--minari-id", default=None, help="also write a local Minari dataset with this id (e.g. fetch/reach/expert-v0)"
    )
    parser.add_argument("--minari-author", default=None, help="the Minari dataset's author")
    parser.add_argument("--minari-author-email", default=None, help="the Minari dataset's author e-mail")
    parser.add_argument("--minari-code-permalink", default=None, help="the Minari dataset's code permalink")
    parser.add_argument("--noise-std", type=float, default=0.0, help="Gaussian action noise std")
    parser.add_argument("--epsilon", type=float, default=0.0, help="probability of a uniform random action")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only-successful", action="store_true", help="keep successful episodes only")
    parser.add_argument("--state-only", action="store_true", help="drop the actions")
    parser.add_argument("--max-episode-steps", type=int, default=None, help="override the env's time limit")
    args = parser.parse_args(argv)
    if args.out is None and args.minari_id is None:
        parser.error("give --out PATH.npz and/or --minari-id ID")
    if args.minari_id is not None and args.state_only:
        parser.error("--minari-id: Minari datasets need actions, drop --state-only")

    outcomes: list[bool | None] = []
    env_kwargs = {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}
    try:
        demos = record_demonstrations(
            args.env,
            args.n_episodes,
            seed=args.seed,
            noise_std=args.noise_std,
            epsilon=args.epsilon,
            only_successful=args.only_successful,
            state_only=args.state_only,
            callback=lambda _, success: outcomes.append(success),
            **env_kwargs,
        )
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    targets = []
    if args.out is not None:
        demos.save(args.out)
        targets.append(args.out)
    if args.minari_id is not None:
        from sb3_goalgan.demos.minari import save_minari

        try:
            dataset = save_minari(
                demos,
                args.minari_id,
                args.env,
                env_kwargs=env_kwargs,
                algorithm_name=_algorithm_name(args),
                author=args.minari_author,
                author_email=args.minari_author_email,
                code_permalink=args.minari_code_permalink,
            )
        except (ValueError, ImportError) as exc:
            print(f"error: --minari-id {args.minari_id}: {exc}", file=sys.stderr)
            return 1
        targets.append(f"the Minari dataset {args.minari_id} ({dataset.spec.data_path})")
    known = [s for s in outcomes if s is not None]
    rate = f"{np.mean(known):.3f} ({sum(known)}/{len(known)} episodes)" if known else "not reported by the env"
    print(
        f"{args.env}: saved {demos.n_episodes} episodes ({demos.n_transitions} transitions"
        f"{', state only' if args.state_only else ''}) to {' and '.join(targets)}; expert success rate {rate}"
    )
    return 0


def _algorithm_name(args: argparse.Namespace) -> str:
    """The Minari ``algorithm_name`` of a recording: the scripted expert and its perturbation."""
    name = "sb3_goalgan scripted expert"
    perturbations = (("noise_std", args.noise_std), ("epsilon", args.epsilon))
    extras = [f"{label} {value}" for label, value in perturbations if value]
    if args.only_successful:
        extras.append("successful episodes only")
    return f"{name} ({', '.join(extras)})" if extras else name


if __name__ == "__main__":
    sys.exit(main())
