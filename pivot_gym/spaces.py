"""Observation layout and action mapping shared by the envs and every agent.

Kept apart from the env so scripted agents can read observations without importing the env.
All observation entries are SI (rad, rad/s, rad/s^2, m, m/s, N, s).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "DEFAULT_CONTROL_PERIOD",
    "DEFAULT_FORCE_LIMIT",
    "DEFAULT_SUBSTEPS",
    "OBS_FIELDS",
    "OBS_INDEX",
    "action_to_force",
    "force_to_action",
]

# Index -> name of the observation vector (one row per env when batched).
OBS_FIELDS = (
    "theta",  # object angle from the horizontal, rad
    "omega",  # angular velocity, rad/s
    "theta_ref",  # reference angle theta_m (eq. 4.1), rad
    "omega_ref",  # reference velocity, rad/s
    "alpha_ref",  # reference acceleration, rad/s^2
    "theta_goal",  # goal angle theta_d, rad
    "slip_y",  # translational slip since reset, m (negative = slid down)
    "slip_vy",  # slip velocity, m/s
    "last_force",  # normal force applied during the previous control period, N
    "time",  # time since reset, s
)
OBS_INDEX = {name: i for i, name in enumerate(OBS_FIELDS)}

# Gripper force limit (one finger's normal force), N. The thesis's controllers command up to
# ~25 N on its objects (Figs. 5.2-5.20); 50 N leaves room to brake a fast rotation and for the
# low end of the mu_tors randomization, and is within what common parallel grippers apply.
DEFAULT_FORCE_LIMIT = 50.0
DEFAULT_CONTROL_PERIOD = 0.01  # s per action (100 Hz)
DEFAULT_SUBSTEPS = 5  # plant steps per action -> 2 ms plant step (see README convergence table)


def action_to_force(action: np.ndarray, force_limit: float, normalized: bool) -> np.ndarray:
    """Map an action to a normal force in N, clipped to [0, force_limit].

    normalized=True: action in [-1, 1], f_n = force_limit * (a + 1) / 2.
    normalized=False: action is the force in N.
    """
    a = np.asarray(action, dtype=np.float64)
    force = force_limit * (a + 1.0) * 0.5 if normalized else a
    return np.clip(force, 0.0, force_limit)


def force_to_action(force: np.ndarray, force_limit: float, normalized: bool) -> np.ndarray:
    """Inverse of :func:`action_to_force` (the force is clipped to [0, force_limit] first)."""
    f = np.clip(np.asarray(force, dtype=np.float64), 0.0, force_limit)
    return 2.0 * f / force_limit - 1.0 if normalized else f
