"""Env wrappers for rl-zoo3 YAML files (``env_wrapper:`` entries)."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym


class SuccessInfoWrapper(gym.Wrapper):
    """Copies Gymnasium-Robotics mazes' ``info["success"]`` to ``info["is_success"]``.

    SB3's ``Monitor(info_keywords=("is_success",))`` (the YAML's ``monitor_kwargs``), rl-zoo3's ``EvalCallback``
    success rate and ``enjoy`` all read ``is_success``; Fetch envs and the point mass report it, mazes report
    ``success``. (:class:`~sb3_goalgan.goalgan.GoalCurriculumWrapper` sets ``is_success`` itself.)
    """

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "is_success" not in info and "success" in info:
            info["is_success"] = float(info["success"])
        return obs, reward, terminated, truncated, info
