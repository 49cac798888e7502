"""What a chapter-5 run says: the closed-loop metrics of :mod:`pivot_gym.metrics` plus each
controller's own diagnostics (the adaptive estimates, the model-free normalized error).

The controller's memory is the agent state the runner recorded: at t_k it is the state after the
update at t_(k-1) (row 0, before the first update, is NaN), the columns of the controller's
``state_fields``. The force held over [t_k, t_k+1) is paired with t_k; the last instant repeats
the last force.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pivot_gym.baselines.adaptive import AdaptiveController, model_parameters
from pivot_gym.baselines.known import KnownPlant
from pivot_gym.baselines.model_free import ModelFreeController
from pivot_gym.experiments.closed_loop import Run
from pivot_gym.experiments.sections import HB_OF_PLANT
from pivot_gym.metrics import episode_metrics

__all__ = [
    "GENERAL_METRICS",
    "mu_hat",
    "mu_hat_simpl",
    "s_hat",
    "section_metrics",
    "settle_time",
    "true_hb",
]

# The closed-loop metrics every section reports (definitions in pivot_gym.metrics).
GENERAL_METRICS = (
    "max_overshoot_deg",
    "final_offset_deg",
    "max_error_deg",
    "final_y_mm",
    "peak_force_N",
    "max_force_jump_N",
)


def _memory(run: Run) -> np.ndarray:
    """(T+1, k) controller state along the run."""
    if run.traj.memory is None:
        raise ValueError("the run recorded no controller memory")
    return run.traj.memory[:, 0, :]


def _adaptive(run: Run) -> AdaptiveController:
    """The run's controller, which must be the adaptive law (its estimates are what is read)."""
    if not isinstance(run.controller, AdaptiveController):
        raise TypeError(f"section {run.section.key} runs {type(run.controller).__name__}, not the adaptive law")
    return run.controller


def _model_free(run: Run) -> ModelFreeController:
    """The run's controller, which must be the model-free law (its normalized error is what is read)."""
    if not isinstance(run.controller, ModelFreeController):
        raise TypeError(f"section {run.section.key} runs {type(run.controller).__name__}, not the model-free law")
    return run.controller


def _force_at_instants(run: Run) -> np.ndarray:
    """(T+1,) force held from each instant on (the last instant repeats the last force)."""
    f = run.traj.force[:, 0]
    return np.append(f, f[-1])


def mu_hat(run: Run) -> np.ndarray:
    """mu_tors_hat by inverting (4.7) for the controller's model (adaptive only), m N^-gamma."""
    return _adaptive(run).mu_tors_estimate(_memory(run), run.traj.theta[:, 0], _force_at_instants(run))


def mu_hat_simpl(run: Run) -> np.ndarray:
    """-1/(2 b_hat): the simplified-model inversion, defined whenever b_hat < 0."""
    b = _memory(run)[:, 1]
    neg = b < 0
    return np.where(neg, -0.5 / np.where(neg, b, -1.0), np.nan)


def s_hat(run: Run) -> np.ndarray:
    """The model-free controller's normalized error s/rho (or e/rho without a reference) as the
    controller computed it: from its observations (angle, rate, reference and time)."""
    tr = run.traj
    seen = {name: tr.observed(name)[:, 0] for name in ("time", "theta", "omega", "theta_ref", "omega_ref")}
    return _model_free(run).normalized_error(
        seen["time"], seen["theta"], seen["omega"], seen["theta_ref"], seen["omega_ref"]
    )


def true_hb(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """h_*, b_* of the plant (true mu_tors) along the run (Figs. 5.7, 5.13)."""
    tr = run.traj
    plant = run.section.plant
    return model_parameters(
        HB_OF_PLANT[run.plant_model],
        KnownPlant.from_plant(plant),
        plant.contact.mu_tors,
        tr.theta[:, 0],
        tr.omega[:, 0],
        tr.v_y[:, 0],
        _force_at_instants(run),
    )


def settle_time(t: np.ndarray, rel_err: np.ndarray, tol: float) -> float:
    """First time after which rel_err stays <= tol (inf if it never settles; NaN counts as out)."""
    bad = np.flatnonzero(~(rel_err <= tol))
    if bad.size == 0:
        return 0.0
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < t.size else math.inf


def section_metrics(run: Run) -> dict[str, Any]:
    """The run's metrics: GENERAL_METRICS, the force-limit count, and the controller's diagnostics."""
    sec, ctrl = run.section, run.controller
    memory = _memory(run)
    out: dict[str, Any] = {**episode_metrics(run.traj, GENERAL_METRICS), "limit_hits": int(memory[-1, -1])}
    if isinstance(ctrl, AdaptiveController):
        mu = mu_hat(run)
        out["mu_hat_final"] = float(mu[-1])
        out["mu_hat_simpl_final"] = float(mu_hat_simpl(run)[-1])
        if np.any(np.asarray(ctrl.params.alpha_b) > 0):
            rel = np.abs(mu / sec.plant.contact.mu_tors - 1.0)
            out["t_mu_2pct_s"] = settle_time(run.traj.t, rel, 0.02)
            out["t_mu_0.5pct_s"] = settle_time(run.traj.t, rel, 0.005)
    else:
        s = s_hat(run)
        p = ctrl.params
        out["s_hat_0"] = float(s[0])
        if not sec.tracking:
            out["e_0"] = float(s[0] * ctrl.rho(0.0))
        out["s_hat_min"] = float(np.min(s))
        out["s_hat_max"] = float(np.max(s))
        out["bounds"] = f"({0.0 - p.M:g}, 1]"
        out["below_bound"] = int(memory[-1, 0])
        out["above_bound"] = int(memory[-1, 1])
    return out
