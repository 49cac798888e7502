"""The thesis's open-loop scenarios of section 3.2: a constant grasp force, optionally with an
external force and torque applied at the contact point (Fig. 3.9).

The external profiles are only drawn in the thesis (Figs. 3.10, 3.13, 3.14). We reconstruct
them as piecewise-constant signals from the text of section 3.2.2; every breakpoint and level
below is our reconstruction and says which sentence it implements. Breakpoints are multiples
of 5 ms so that every step size we test (5 ms ... 0.05 ms) samples the same signal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pivot_gym.params import THESIS_TABLE_3_1, PlantParams
from pivot_gym.plant import MODELS, advance, as_param_matrix

__all__ = ["SCENARIOS", "Piecewise", "Scenario", "Trajectory", "simulate"]


@dataclass(frozen=True)
class Piecewise:
    """Piecewise-constant signal: ``values[k]`` on ``[breaks[k], breaks[k+1])``, 0 before."""

    breaks: tuple[float, ...] = (0.0,)
    values: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        if len(self.breaks) != len(self.values):
            raise ValueError("breaks and values must have the same length")
        if any(b1 <= b0 for b0, b1 in zip(self.breaks[:-1], self.breaks[1:], strict=True)):
            raise ValueError(f"breaks must be strictly increasing, got {self.breaks}")

    def __call__(self, t: float) -> float:
        k = int(np.searchsorted(self.breaks, t + 1e-12, side="right")) - 1
        return 0.0 if k < 0 else self.values[k]


ZERO = Piecewise()


@dataclass(frozen=True)
class Scenario:
    """An open-loop run: constant grasp force from theta_0 (rad) at rest, for ``duration`` s."""

    name: str
    title: str
    normal_force: float
    theta_0: float
    duration: float
    external_force: Piecewise = ZERO
    external_torque: Piecewise = ZERO
    params: PlantParams = THESIS_TABLE_3_1
    figures: str = ""


@dataclass
class Trajectory:
    """Sampled run: arrays of length n+1 (t = 0 included); friction/loads of the step ending at t."""

    scenario: Scenario
    model: str
    dt: float
    t: np.ndarray
    state: np.ndarray  # (n+1, 4): theta, y, omega, v_y
    friction: np.ndarray  # (n+1, 2): total friction force (N) and torque (N*m), both fingers
    external: np.ndarray  # (n+1, 2): f_ext (N), tau_ext (N*m) applied during the step
    extra: dict = field(default_factory=dict)

    @property
    def theta(self) -> np.ndarray:
        return self.state[:, 0]

    @property
    def y(self) -> np.ndarray:
        return self.state[:, 1]

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        """(f_sum, tau_sum) = gravity + external, evaluated at the start of each step."""
        o = self.scenario.params.obj
        theta_prev = np.concatenate([self.state[:1, 0], self.state[:-1, 0]])
        f_sum = -o.mass * o.gravity + self.external[:, 0]
        tau_sum = -o.mass * o.gravity * o.l_center * np.cos(theta_prev) + self.external[:, 1]
        return f_sum, tau_sum

    def time_to_rest(self) -> float:
        """First time after which the object never moves again (0 if it never moved)."""
        moving = np.flatnonzero(np.any(self.state[:, 2:] != 0.0, axis=1))
        if moving.size == 0:
            return 0.0
        last = moving[-1]
        return math.inf if last == len(self.t) - 1 else float(self.t[last + 1])

    def summary(self) -> dict[str, float | str]:
        return {
            "scenario": self.scenario.name,
            "plant": self.model,
            "dt_s": self.dt,
            "final_angle_deg": math.degrees(self.theta[-1]),
            "y_total_mm": 1e3 * (self.y[-1] - self.y[0]),
            "time_to_rest_s": self.time_to_rest(),
        }


def simulate(scenario: Scenario, model: str = "combined", dt: float = 1e-4) -> Trajectory:
    """Run ``scenario`` on ``model`` with plant step ``dt`` (external inputs sampled per step)."""
    if model not in MODELS:
        raise ValueError(f"unknown plant model {model!r}; choose one of {MODELS}")
    n = round(scenario.duration / dt)
    if n < 1 or not math.isclose(n * dt, scenario.duration, rel_tol=1e-9):
        raise ValueError(f"duration {scenario.duration} s is not a whole number of dt = {dt} s steps")
    code = MODELS.index(model)
    pmat = as_param_matrix(scenario.params, 1)
    fn = np.array([scenario.normal_force])
    states = np.zeros((n + 1, 4))
    states[0, 0] = scenario.theta_0
    friction = np.zeros((n + 1, 2))
    external = np.zeros((n + 1, 2))
    ext = np.zeros((1, 2))
    cur = states[0:1].copy()
    out = np.empty((1, 4))
    fric = np.empty((1, 2))
    for k in range(n):
        t = k * dt
        ext[0, 0] = scenario.external_force(t)
        ext[0, 1] = scenario.external_torque(t)
        advance(code, pmat, cur, fn, dt, 1, ext, out, fric)
        cur[:] = out
        states[k + 1] = out[0]
        friction[k + 1] = fric[0]
        external[k + 1] = ext[0]
    return Trajectory(scenario, model, dt, np.arange(n + 1) * dt, states, friction, external)


DEG = math.pi / 180
_MG = THESIS_TABLE_3_1.obj.weight  # 0.4758 N

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "const_20N",
            "Constant 20 N from 27 deg (sec. 3.2.1, Fig. 3.6)",
            20.0,
            27 * DEG,
            2.0,
            figures="3.6",
        ),
        Scenario(
            "const_15N",
            "Constant 15 N from 27 deg (sec. 3.2.1, Figs. 3.7-3.8)",
            15.0,
            27 * DEG,
            2.0,
            figures="3.7, 3.8",
        ),
        # Fig. 3.10-3.12. "The first 0.5 seconds the external torque is zero [...] After 0.5 s
        # a positive external torque [...] between the minimal and maximal torque" -> the
        # object brakes and holds until 2 s. "At this point tau_sum is smaller than the
        # minimal frictional torque [...] at around 2.2 s tau_sum gets bigger" -> a negative
        # step at 2 s that the falling object outgrows as |tau_g| shrinks towards -90 deg.
        # "The same procedure happens at 3 and 4 seconds" -> two more negative steps. Levels
        # chosen so each phase happens as described with f_n = 15 N (2 tau_max = 0.0434 N m).
        Scenario(
            "ext_torque",
            "15 N from 27 deg with an external torque (sec. 3.2.2, Figs. 3.10-3.12)",
            15.0,
            27 * DEG,
            5.0,
            external_torque=Piecewise((0.0, 0.5, 2.0, 3.0, 4.0), (0.0, 0.035, -0.025, -0.035, -0.04)),
            figures="3.10, 3.11, 3.12",
        ),
        # Fig. 3.13-3.15. At 90 deg tau_g = 0 and the weight lies inside the surface: no
        # motion for 0.25 s. "Between 0.25 and 0.5 seconds an external force is applied such
        # that f_sum is smaller than the minimal frictional force" (2 f_t,max = 4.70 N at 5 N)
        # -> f_sum = -4.702 N, just past the capacity (Fig. 3.13's zoom shows f_sum barely
        # crossing the bound): the object slides down and brakes after 0.5 s. "At 1 second a
        # negative external pulse is given" (caption of Fig. 3.14; the body text says 2 s, but
        # the object must already swing when the force compensating gravity starts at 2 s and
        # stops its translation) -> a 100 ms, -0.04 N m pulse tips the object over; it swings
        # about -90 deg until its energy is dissipated. "At 2 seconds an external force is
        # applied, which compensates the gravitational force" -> f_ext = +m g from 2 s on.
        Scenario(
            "ext_force_torque",
            "5 N from 90 deg with an external force and torque (sec. 3.2.2, Figs. 3.13-3.15)",
            5.0,
            90 * DEG,
            4.0,
            external_force=Piecewise((0.0, 0.25, 0.5, 2.0), (0.0, -4.702 + _MG, 0.0, _MG)),
            external_torque=Piecewise((0.0, 1.0, 1.1), (0.0, -0.04, 0.0)),
            figures="3.13, 3.14, 3.15",
        ),
    )
}
