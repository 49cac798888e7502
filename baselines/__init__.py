"""Scripted baselines: the thesis's adaptive (4.1) and model-free (4.2) pivoting controllers,
a constant force and a privileged known-mu row, with stable-baselines3's ``predict`` interface.

Controllers are pure logic over parameter dataclasses (``initial_state`` / ``update``, batched);
agents wrap them for PivotEnv-v0 observations. See docs/baselines.md.
"""

from pivot_gym.baselines.adaptive import AdaptiveController, AdaptiveParams
from pivot_gym.baselines.agents import AGENT_NAMES, ControllerAgent, make_agent
from pivot_gym.baselines.config import load_config
from pivot_gym.baselines.constant import ConstantForceController, ConstantForceParams
from pivot_gym.baselines.known import KnownPlant
from pivot_gym.baselines.model_free import ModelFreeController, ModelFreeParams

__all__ = [
    "AGENT_NAMES",
    "AdaptiveController",
    "AdaptiveParams",
    "ConstantForceController",
    "ConstantForceParams",
    "ControllerAgent",
    "KnownPlant",
    "ModelFreeController",
    "ModelFreeParams",
    "load_config",
    "make_agent",
]
