"""Model-free prescribed-performance controller of thesis section 4.2 (eqs. 4.12-4.18).

The tracking error s (4.8) -- or, without a reference, ``e = lam (theta - theta_d) + omega``
(4.18) -- is normalized by the performance function (2.45)::

    rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf,     s_hat = s / rho

mapped by the one-sided transformation (4.15) ``T(s_hat) = (s_hat - 1)/(M + s_hat)`` on
``-M < s_hat <= 1`` and fed back as (4.16)/(4.17)::

    f_n = -K_mf J T(s_hat),   J = T'(s_hat)/rho = (M + 1)/(rho (M + s_hat)^2)
        = K_mf (M + 1)(1 - s_hat) / (rho (M + s_hat)^3)

f_n grows without bound as s_hat -> -M (the object has fallen below the reference: squeeze)
and vanishes at s_hat = 1 (it lags above the reference: let go). Outside the domain the law is
undefined; we apply the limits it tends to -- the gripper's force limit for s_hat <= -M, zero
for s_hat > 1 -- and count each such update in the state (columns :data:`STATE_FIELDS`) so it
is reported, never hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pivot_gym.spaces import DEFAULT_FORCE_LIMIT

__all__ = ["STATE_FIELDS", "ModelFreeController", "ModelFreeParams"]

STATE_FIELDS = ("below_bound", "above_bound", "limit_hits")


@dataclass(frozen=True)
class ModelFreeParams:
    """Tables 5.4 / 5.5. rho_0, rho_inf [rad/s, the unit of s], decay = l [1/s], M in [0, 1],
    K_mf [N rad/s], lam [1/s], reference: True tracks theta_m with s (4.8), False regulates to
    theta_d with e (4.18); force_limit [N] (the gripper's; ``inf`` for none). The numeric gains may
    be (N,) arrays, one value per batch row (several scenarios side by side)."""

    rho_0: float | np.ndarray
    rho_inf: float | np.ndarray
    decay: float | np.ndarray
    M: float | np.ndarray
    K_mf: float | np.ndarray
    lam: float | np.ndarray
    reference: bool = True
    force_limit: float = DEFAULT_FORCE_LIMIT

    def __post_init__(self) -> None:
        for name in ("rho_0", "rho_inf", "decay", "K_mf", "lam"):
            value = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(value) & (value > 0)):
                raise ValueError(f"{name} must be finite and > 0, got {getattr(self, name)!r}")
        m = np.asarray(self.M, dtype=float)
        if not np.all((m >= 0.0) & (m <= 1.0)):
            raise ValueError(f"M must lie in [0, 1] (eq. 4.15), got {self.M!r}")
        if np.any(np.asarray(self.rho_inf) > np.asarray(self.rho_0)):
            raise ValueError(f"rho_inf ({self.rho_inf}) must not exceed rho_0 ({self.rho_0})")
        if not isinstance(self.reference, bool):
            raise TypeError(f"reference must be a bool, got {self.reference!r}")
        if not self.force_limit > 0:
            raise ValueError(f"force_limit must be > 0 N, got {self.force_limit!r}")


class ModelFreeController:
    """Prescribed-performance controller (4.16). Pure logic: state in, (force, state) out.

    With ``params.reference = False`` pass theta_d as ``theta_ref``; omega_ref and alpha_ref are
    then ignored (e of 4.18 penalizes the absolute velocity).
    """

    state_fields = STATE_FIELDS

    def __init__(self, params: ModelFreeParams) -> None:
        self.params = params

    def rho(self, t: np.ndarray | float) -> np.ndarray:
        """Performance function (2.45)."""
        p = self.params
        return (p.rho_0 - p.rho_inf) * np.exp(-p.decay * np.asarray(t, dtype=float)) + p.rho_inf

    def error(self, theta: np.ndarray, omega: np.ndarray, theta_ref: np.ndarray, omega_ref: np.ndarray) -> np.ndarray:
        """s of (4.8) or e of (4.18), rad/s."""
        p = self.params
        if p.reference:
            return (omega - omega_ref) + p.lam * (theta - theta_ref)
        return p.lam * (theta - theta_ref) + omega

    def normalized_error(
        self,
        t: np.ndarray | float,
        theta: np.ndarray,
        omega: np.ndarray,
        theta_ref: np.ndarray,
        omega_ref: np.ndarray,
    ) -> np.ndarray:
        """s_hat = s / rho(t); the bounds are -M < s_hat <= 1."""
        return self.error(theta, omega, theta_ref, omega_ref) / self.rho(t)

    def force_law(self, s_hat: np.ndarray, rho: np.ndarray) -> np.ndarray:
        """Unclipped f_n of (4.16) in N; +inf at or below -M, 0 at or above 1."""
        return self._law(np.asarray(s_hat, dtype=float), rho)[0]

    def _law(self, s_hat: np.ndarray, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(force_law, s_hat <= -M): the mask is also one of update's counters."""
        p = self.params
        below = s_hat <= -p.M
        inside = (s_hat > -p.M) & (s_hat < 1.0)
        x = np.where(inside, s_hat, 0.5)  # placeholder keeps the arithmetic finite
        law = p.K_mf * (p.M + 1.0) * (1.0 - x) / (rho * (p.M + x) ** 3)
        return np.where(inside, law, np.where(below, np.inf, 0.0)), below

    def initial_state(self, theta_0: np.ndarray) -> np.ndarray:
        """(N, 3) zero counters; the law itself is memoryless (it needs only t)."""
        return np.zeros((np.atleast_1d(theta_0).shape[0], len(STATE_FIELDS)))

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
        """Normal force (N,) in N for the next ``dt`` s, and the updated counters."""
        p = self.params
        rho = self.rho(t)
        s_hat = self.error(theta, omega, theta_ref, omega_ref) / rho
        raw, below = self._law(s_hat, rho)
        force = np.minimum(raw, p.force_limit)
        counts = np.empty_like(state)  # this update's counts, added at once (cheaper than three +=)
        counts[:, 0] = below
        counts[:, 1] = s_hat > 1.0
        counts[:, 2] = raw > p.force_limit
        return force, state + counts
