"""Gymnasium registration of PivotEnv-v0 (run on ``import pivot_gym``).

Entry points are strings, so registering imports neither numba nor the env modules.
``gymnasium.make("pivot_gym:PivotEnv-v0")`` imports ``pivot_gym`` first and so works without an
explicit import.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["DEFAULT_MAX_EPISODE_STEPS", "ENV_ID", "register_envs"]

ENV_ID = "PivotEnv-v0"
# 6 s at the default 10 ms control period: the default reference (move_time 2 s, lambda0 2.5)
# settles within about 3.5 s, which leaves time to show that the object stays at the goal.
DEFAULT_MAX_EPISODE_STEPS = 600


def register_envs() -> None:
    """Register PivotEnv-v0 (idempotent)."""
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="pivot_gym.env:PivotEnv",
        vector_entry_point="pivot_gym.vector:PivotVectorEnv",
        max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
    )
