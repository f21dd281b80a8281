"""Env wrappers for rl-zoo3 runs."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym


class SuccessInfoWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Copies Gymnasium-Robotics mazes' ``info["success"]`` to ``info["is_success"]``.

    SB3's ``Monitor(info_keywords=("is_success",))`` (the YAML's ``monitor_kwargs``), rl-zoo3's ``EvalCallback``
    success rate and ``enjoy`` all read ``is_success``; Fetch envs and the point mass report it, mazes report
    ``success``. (:class:`~sb3_goalgan.goalgan.GoalCurriculumWrapper` sets ``is_success`` itself.)

    It has to sit under the Monitor: the launcher adds it to the registered maze specs
    (:func:`sb3_goalgan.zoo.patches.add_success_info_to_mazes`), which rl-zoo3's ``env_wrapper`` key cannot do.
    """

    #: Observations and goals unchanged: coverage evaluates such an env on copies of the registered env.
    evaluation_transparent = True

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "is_success" not in info and "success" in info:
            info["is_success"] = float(info["success"])
        return obs, reward, terminated, truncated, info
