"""Reinforcement learning for DIISMC: the gain-tuning environment, the DDPG/TD3 agent and its training loop."""

from __future__ import annotations

import gymnasium as gym

from auvctl.rl.env import TrackingEnv

ENV_ID = "auvctl/IISMCTuning-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="auvctl.rl.env:TrackingEnv")

__all__ = ["ENV_ID", "TrackingEnv"]
