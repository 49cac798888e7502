"""Closed-loop simulation of a controller on the plant, at any controller update period.

``control_dt = plant_dt`` (``substeps=1``) with ``plant_dt = 1e-4`` s is the thesis's setting:
its Simulink controllers are evaluated at every ode3 solver step (the *design rate*).
``control_dt = 0.01`` s with 5 substeps replicates PivotEnv-v0: the force is held (zero-order
hold) over the control period while the plant takes 5 steps of 2 ms.

The plant is driven directly through :func:`pivot_gym.plant.advance`, so this module does not
depend on the env.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pivot_gym.params import PlantParams
from pivot_gym.plant import MODELS, advance, as_param_matrix
from pivot_gym.reference import Reference

__all__ = ["Controller", "Trajectory", "simulate"]


class Controller(Protocol):
    state_fields: tuple[str, ...]

    def initial_state(self, theta_0: np.ndarray) -> np.ndarray: ...

    def update(
        self,
        state: np.ndarray,
        t: float,
        theta: np.ndarray,
        omega: np.ndarray,
        theta_ref: np.ndarray,
        omega_ref: np.ndarray,
        alpha_ref: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class Trajectory:
    """Samples at the control instants t_k = k control_dt, k = 0..n (arrays (n+1, N)).

    ``force[k]`` is the force held over [t_k, t_k+1) (the last entry repeats the one before);
    ``ctrl[k]`` is the controller state at t_k, shape (n+1, N, len(state_fields)).
    """

    t: np.ndarray
    theta: np.ndarray
    y: np.ndarray
    omega: np.ndarray
    v_y: np.ndarray
    force: np.ndarray
    theta_ref: np.ndarray
    omega_ref: np.ndarray
    alpha_ref: np.ndarray
    ctrl: np.ndarray
    control_dt: float
    plant_dt: float


def simulate(
    controller: Controller,
    plant: PlantParams | np.ndarray,
    reference: Reference,
    t_final: float,
    *,
    model: str = "combined",
    control_dt: float = 1e-4,
    substeps: int = 1,
    n: int = 1,
) -> Trajectory:
    """Run ``n`` identical-start rows from rest at ``reference.theta_0`` for ``t_final`` s."""
    if model not in MODELS:
        raise ValueError(f"unknown plant model {model!r}; choose one of {MODELS}")
    steps = round(t_final / control_dt)
    if steps < 1 or abs(steps * control_dt - t_final) > 1e-9 * max(1.0, t_final):
        raise ValueError(f"t_final={t_final} is not a positive multiple of control_dt={control_dt}")
    pmat = as_param_matrix(plant, n)
    plant_dt = control_dt / substeps
    code = MODELS.index(model)
    t = np.arange(steps + 1) * control_dt
    ref = reference(t)
    theta_ref, omega_ref, alpha_ref = (np.asarray(a, dtype=float) for a in (ref.theta, ref.omega, ref.alpha))
    if not reference.tracking:  # eq. (4.18): the controller sees theta_d and no reference motion
        theta_ref = np.full_like(t, reference.theta_d)
    x = np.zeros((n, 4))
    x[:, 0] = reference.theta_0
    out = np.empty_like(x)
    fric = np.empty((n, 2))
    ext = np.zeros((n, 2))
    cstate = controller.initial_state(x[:, 0].copy())
    rec_x = np.empty((steps + 1, n, 4))
    rec_f = np.empty((steps + 1, n))
    rec_c = np.empty((steps + 1, n, cstate.shape[1]))
    for k in range(steps):
        rec_x[k] = x
        rec_c[k] = cstate
        force, cstate = controller.update(
            cstate, t[k], x[:, 0], x[:, 2], theta_ref[k], omega_ref[k], alpha_ref[k], control_dt
        )
        force = np.ascontiguousarray(np.broadcast_to(force, (n,)), dtype=np.float64)
        rec_f[k] = force
        advance(code, pmat, x, force, plant_dt, substeps, ext, out, fric)
        x, out = out, x
    rec_x[steps] = x
    rec_c[steps] = cstate
    rec_f[steps] = rec_f[steps - 1]
    broadcast = np.ones((1, n))
    return Trajectory(
        t=t,
        theta=rec_x[:, :, 0],
        y=rec_x[:, :, 1],
        omega=rec_x[:, :, 2],
        v_y=rec_x[:, :, 3],
        force=rec_f,
        theta_ref=theta_ref[:, None] * broadcast,
        omega_ref=omega_ref[:, None] * broadcast,
        alpha_ref=alpha_ref[:, None] * broadcast,
        ctrl=rec_c,
        control_dt=control_dt,
        plant_dt=plant_dt,
    )
