"""pivot-gym: in-hand pivoting with an ellipsoidal limit-surface contact (Gymnasium env).

``import pivot_gym`` registers ``PivotEnv-v0``, ``PivotEnvRealistic-v0`` and ``PivotMujoco-v0``; the env
classes are exported here too (``pivot_gym.PivotEnv``, ``pivot_gym.PivotVectorEnv``), imported on first
use so that registering the envs does not load the physics kernels.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pivot_gym.envs.registration import register_envs
from pivot_gym.physics.params import (
    MU_TORS_THESIS_MISMATCH,
    THESIS_TABLE_3_1,
    THESIS_TABLE_5_3,
    ContactParams,
    ObjectParams,
    PlantParams,
)

if TYPE_CHECKING:
    from pivot_gym.envs.pivot_env import PivotEnv
    from pivot_gym.envs.vector import PivotVectorEnv

register_envs()

__version__ = "0.6.0"

# Exported names loaded on first access (PEP 562): name -> defining module.
_LAZY = {"PivotEnv": "pivot_gym.envs.pivot_env", "PivotVectorEnv": "pivot_gym.envs.vector"}

__all__ = [
    "MU_TORS_THESIS_MISMATCH",
    "THESIS_TABLE_3_1",
    "THESIS_TABLE_5_3",
    "ContactParams",
    "ObjectParams",
    "PivotEnv",
    "PivotVectorEnv",
    "PlantParams",
    "__version__",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pivot_gym' has no attribute {name!r}")
