"""Shared fixtures of the goal-layer tests."""

from __future__ import annotations

import gymnasium as gym
import gymnasium_robotics

import sb3_goalgan.envs  # noqa: F401 - registers the point-mass ids

gym.register_envs(gymnasium_robotics)
