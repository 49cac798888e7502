"""Constant grasping force: the open-loop reference row (thesis section 3.2.1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pivot_gym.spaces import DEFAULT_FORCE_LIMIT

__all__ = ["STATE_FIELDS", "ConstantForceController", "ConstantForceParams"]

STATE_FIELDS = ("limit_hits",)


@dataclass(frozen=True)
class ConstantForceParams:
    """force [N], held whatever the state (a float, or an (N,) array: one per batch row, for the
    open-loop scenarios side by side); force_limit [N] (the gripper's)."""

    force: float | np.ndarray
    force_limit: float = DEFAULT_FORCE_LIMIT

    def __post_init__(self) -> None:
        force = np.asarray(self.force, dtype=float)
        if not np.all(np.isfinite(force) & (force >= 0)):
            raise ValueError(f"force must be finite and >= 0 N, got {self.force!r}")
        if not self.force_limit > 0:
            raise ValueError(f"force_limit must be > 0 N, got {self.force_limit!r}")


class ConstantForceController:
    """f_n = force (clipped to the force limit), same interface as the feedback controllers."""

    state_fields = STATE_FIELDS

    def __init__(self, params: ConstantForceParams) -> None:
        self.params = params
        # Per-row (or scalar) commanded force and whether the limit clips it, computed once.
        self._force = np.minimum(params.force, params.force_limit)
        self._clipped = (np.asarray(params.force) > params.force_limit).reshape(-1, 1).astype(float)

    def initial_state(self, theta_0: np.ndarray) -> np.ndarray:
        return np.zeros((np.atleast_1d(theta_0).shape[0], 1))

    def update(
        self,
        state: np.ndarray,
        t: np.ndarray | float,
        theta: np.ndarray,
        omega: np.ndarray,
        theta_ref: np.ndarray,
        omega_ref: np.ndarray,
        alpha_ref: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        force = np.zeros(np.shape(theta)) + self._force
        return force, state + self._clipped
