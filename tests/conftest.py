"""Fixtures shared across the test folders."""

from __future__ import annotations

import json
import os
from collections.abc import Callable

import pytest


@pytest.fixture
def relist() -> Callable[[str, str], None]:
    """``relist(snapshot, name)``: edit a checkpoint's manifest so that it vouches for the part ``name`` as it is now
    (what a forger would do), to show that the part's own loader still refuses it."""
    from sb3_goalgan.checkpoint import _digest
    from sb3_goalgan.common.io import atomic_write_text

    def _relist(snapshot: str, name: str) -> None:
        manifest_path = os.path.join(snapshot, "manifest.json")
        with open(manifest_path) as f:
            manifest = json.load(f)
        size, sha = _digest(os.path.join(snapshot, name))
        manifest["files"][name] = {"size": size, "sha256": sha}
        atomic_write_text(manifest_path, json.dumps(manifest))

    return _relist


@pytest.fixture
def random_steps() -> Callable[..., tuple[list, list]]:
    """``random_steps(env, n, seed)``: reset ``env`` with ``seed`` and take ``n`` random actions; returns the
    ``n + 1`` observations and the ``n`` actions (an episode to write as a dataset)."""
    def _steps(env, n: int, seed: int) -> tuple[list, list]:
        obs, _ = env.reset(seed=seed)
        observations, actions = [obs], []
        for _ in range(n):
            action = env.action_space.sample()
            obs, *_ = env.step(action)
            observations.append(obs)
            actions.append(action)
        return observations, actions

    return _steps
