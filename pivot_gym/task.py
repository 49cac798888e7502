"""Task logic of PivotEnv-v0, written once over a batch of N envs.

Both envs hold a :class:`TaskBatch`: the scalar :class:`~pivot_gym.env.PivotEnv` with N = 1,
:class:`~pivot_gym.vector.PivotVectorEnv` with N = num_envs. One step is three calls over the
whole batch: :func:`_map_actions` (action -> grasp force, clipped), :func:`pivot_gym.plant.advance`
(the physics, the only copy of the dynamics) and :func:`_finish` (reference, reward, termination,
success, observation). The two hot kernels are numba-compiled so that N = 1 costs microseconds;
sampling and option checks run once per reset and are plain numpy.

Angles are rad, lengths m, forces N, times s. The reward weights are stated per degree and per
millimetre because those are the scales of the task (tolerances of 1 deg and 0.5 mm); they are
converted once, in :meth:`TaskConfig.kernel_constants`. docs/env.md gives the reasons for every
default.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np
from numba import njit

from pivot_gym.params import PARAM_VECTOR_FIELDS, THESIS_TABLE_3_1, PlantParams
from pivot_gym.plant import MODELS, advance, as_param_matrix
from pivot_gym.reference import Reference
from pivot_gym.spaces import DEFAULT_CONTROL_PERIOD, DEFAULT_FORCE_LIMIT, DEFAULT_SUBSTEPS, OBS_FIELDS

__all__ = [
    "ANGLE_FIELDS",
    "DEFAULT_RANDOMIZATION",
    "KNOWN_PARAM_FIELDS",
    "OPTION_KEYS",
    "RANDOMIZABLE",
    "RewardWeights",
    "TaskBatch",
    "TaskConfig",
    "observation_bounds",
]

DEG = math.pi / 180.0
MM = 1e-3

ANGLE_FIELDS = ("theta_0", "theta_goal")
# Everything that is drawn per episode, in the column order of the uniform draws.
RANDOMIZABLE = (*PARAM_VECTOR_FIELDS, *ANGLE_FIELDS)
# reset(options=...) may pin any of these, nothing else.
OPTION_KEYS = RANDOMIZABLE
# What a model-based controller may know (thesis ch. 4, assumptions 1 and 5): all but mu_tors.
KNOWN_PARAM_FIELDS = tuple(f for f in PARAM_VECTOR_FIELDS if f != "mu_tors")

# Thesis scenario (Tables 5.1/5.2): theta_0 = 27 deg -> theta_d = 0 deg. Used for an angle whose
# randomization is switched off with ``randomize={"theta_0": None}``.
THESIS_THETA_0 = 27.0 * DEG
THESIS_THETA_GOAL = 0.0

# Per-episode ranges (low, high), rad for angles. mu_tors covers the thesis's 0.643e-3 and
# 0.85e-3 with margin on both sides; the angles straddle 27 deg -> 0 deg and keep the goal below
# the start, as gravity turns the object downwards for theta in (-90, 90) deg (assumption 4).
DEFAULT_RANDOMIZATION: dict[str, tuple[float, float]] = {
    "mu_tors": (0.5e-3, 1.0e-3),
    "theta_0": (15.0 * DEG, 45.0 * DEG),
    "theta_goal": (-30.0 * DEG, 15.0 * DEG),
}
DEFAULT_MIN_MOVE = 15.0 * DEG  # drawn goals lie at least this far below the drawn start

_HALF_PI = 0.5 * math.pi


def observation_bounds(force_limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Finite (low, high) of the observation Box, in OBS_FIELDS order (SI units).

    Generous on purpose: with the default settings an episode ends long before any bound is
    reached; observations are clipped to them so they always lie in the space.
    """
    two_pi = 2.0 * math.pi
    high = {
        "theta": two_pi,
        "omega": 1e3,
        "theta_ref": two_pi,
        "omega_ref": 1e3,
        "alpha_ref": 1e5,
        "theta_goal": two_pi,
        "slip_y": 1.0,
        "slip_vy": 1e3,
        "last_force": force_limit,
        "time": 1e5,
    }
    low = {name: -value for name, value in high.items()}
    low["last_force"] = 0.0
    low["time"] = 0.0
    return (
        np.array([low[n] for n in OBS_FIELDS], dtype=np.float64),
        np.array([high[n] for n in OBS_FIELDS], dtype=np.float64),
    )


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the five reward terms (docs/env.md, "Rewards").

    r = track * exp(-|theta - theta_ref| / track_scale)      tracking, in [0, track]
        - effort * f_n / force_limit                         grip no harder than needed
        - overshoot * (new overshoot past the goal, deg)     charged once, when it happens
        - slip * |y_t - y_(t-1)| in mm                       slip during the step
        - termination * [object lost or overshoot limit]     once, on the terminal step
    """

    track: float = 1.0
    track_scale: float = 2.0 * DEG  # rad; 1 deg of error keeps 61 % of the tracking reward
    effort: float = 0.5  # per step at force_limit (linear in the force)
    overshoot: float = 20.0  # per degree
    slip: float = 20.0  # per mm
    termination: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"reward_weights[{f.name!r}] must be a finite number, got {value!r}")
            if value < 0:
                raise ValueError(f"reward_weights[{f.name!r}] must be >= 0, got {value!r}")
        if self.track_scale <= 0:
            raise ValueError(f"reward_weights['track_scale'] must be > 0 rad, got {self.track_scale!r}")


def _real(name: str, value: object) -> float:
    if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _check_param_value(base: PlantParams, name: str, value: float, where: str) -> None:
    """Validate a physical parameter with the rules of params.py, naming where it came from."""
    try:
        base.replace(**{name: value})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def _check_angle(name: str, value: float, where: str) -> None:
    """theta_0 in [-pi/2, pi/2], theta_goal in (-pi/2, pi/2).

    Inside the open interval gravity turns the object towards smaller angles (thesis assumption 4);
    at +-pi/2 its torque vanishes, a valid start (section 3.2.2 starts at 90 deg) but never a goal,
    which must also lie strictly below the start (checked where both are known).
    """
    if name == "theta_0":
        if not -_HALF_PI <= value <= _HALF_PI:
            raise ValueError(
                f"{where}: theta_0 must lie in [-pi/2, pi/2] rad: inside, gravity turns the object towards "
                f"smaller angles (thesis assumption 4), at +-pi/2 its torque is zero (section 3.2.2); got {value!r}"
            )
    elif not -_HALF_PI < value < _HALF_PI:
        raise ValueError(
            f"{where}: {name} must lie in (-pi/2, pi/2) rad, where gravity turns the object "
            f"towards smaller angles (thesis assumption 4); got {value!r}"
        )


def _load_column(name: str, value: object, n: int) -> np.ndarray:
    """One column of the external load as float64 (n,): a real scalar (every env) or shape (n,)."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"external {name} must be a real number, got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"external {name} must be a real number or an array of them, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ValueError(f"external {name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        where = "" if n == 1 else f" (env {bad[0]})"
        raise ValueError(f"external {name} must be finite, got {float(arr[bad[0]])!r}{where}")
    return arr


@dataclass(frozen=True)
class TaskConfig:
    """Every setting of the task; the keyword arguments of PivotEnv and PivotVectorEnv.

    Angles in rad, lengths in m, forces in N, times in s. ``randomize`` maps any name of
    ``RANDOMIZABLE`` to ``(low, high)``, a single value (pinned), or ``None`` (use ``params`` /
    the thesis angle); it is merged over ``DEFAULT_RANDOMIZATION``. ``reward_weights`` is a
    :class:`RewardWeights` or a dict of its fields (merged over the defaults).
    """

    params: PlantParams = THESIS_TABLE_3_1
    model: str = "combined"
    control_period: float = DEFAULT_CONTROL_PERIOD
    substeps: int = DEFAULT_SUBSTEPS
    force_limit: float = DEFAULT_FORCE_LIMIT
    normalized_action: bool = True
    lambda0: float = 2.5
    move_time: float = 2.0
    accel_fraction: float = 0.25
    tracking: bool = True
    randomize: Mapping[str, object] | None = None
    min_move: float = DEFAULT_MIN_MOVE
    reward_weights: RewardWeights | Mapping[str, float] | None = None
    lost_slip: float = 5.0 * MM
    overshoot_limit: float = 5.0 * DEG
    success_angle_tol: float = 1.0 * DEG
    success_overshoot_tol: float = 1.0 * DEG
    success_slip_tol: float = 0.5 * MM
    # Filled in __post_init__: validated (low, high) per RANDOMIZABLE name.
    ranges: dict[str, tuple[float, float]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.params, PlantParams):
            raise TypeError(f"params must be a PlantParams, got {type(self.params).__name__}")
        if self.model not in MODELS:
            raise ValueError(f"unknown plant model {self.model!r}; choose one of {MODELS}")
        for name in (
            "control_period",
            "force_limit",
            "lost_slip",
            "overshoot_limit",
            "success_angle_tol",
            "success_overshoot_tol",
            "success_slip_tol",
            "min_move",
        ):
            value = _real(name, getattr(self, name))
            if value < 0 or (value == 0 and name in ("control_period", "force_limit", "lost_slip")):
                raise ValueError(f"{name} must be > 0, got {value!r}")
            object.__setattr__(self, name, value)
        if not isinstance(self.substeps, (int, np.integer)) or isinstance(self.substeps, bool) or self.substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {self.substeps!r}")
        object.__setattr__(self, "substeps", int(self.substeps))
        for name in ("normalized_action", "tracking"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
            object.__setattr__(self, name, bool(getattr(self, name)))
        # Reference settings are validated by Reference itself.
        self.reference(0.0, -1.0)
        weights = self.reward_weights
        if weights is None:
            weights = RewardWeights()
        elif isinstance(weights, Mapping):
            unknown = set(weights) - {f.name for f in fields(RewardWeights)}
            if unknown:
                raise ValueError(
                    f"unknown reward_weights key(s) {sorted(unknown)}; known: {[f.name for f in fields(RewardWeights)]}"
                )
            weights = RewardWeights(**weights)
        elif not isinstance(weights, RewardWeights):
            raise TypeError(f"reward_weights must be a RewardWeights or a dict, got {type(weights).__name__}")
        object.__setattr__(self, "reward_weights", weights)
        object.__setattr__(self, "ranges", self._validated_ranges())

    def _validated_ranges(self) -> dict[str, tuple[float, float]]:
        spec: dict[str, object] = dict(DEFAULT_RANDOMIZATION)
        if self.randomize is not None:
            if not isinstance(self.randomize, Mapping):
                raise TypeError(f"randomize must be a dict, got {type(self.randomize).__name__}")
            unknown = set(self.randomize) - set(RANDOMIZABLE)
            if unknown:
                raise ValueError(f"unknown randomize key(s) {sorted(unknown)}; known: {RANDOMIZABLE}")
            spec.update(self.randomize)
        base = {
            **dict(zip(PARAM_VECTOR_FIELDS, self.params.as_vector().tolist(), strict=True)),
            "theta_0": THESIS_THETA_0,
            "theta_goal": THESIS_THETA_GOAL,
        }
        ranges: dict[str, tuple[float, float]] = {}
        for name in RANDOMIZABLE:
            value = spec.get(name)
            where = f"randomize[{name!r}] = {value!r}"
            if value is None:
                lo = hi = base[name]
            elif isinstance(value, (tuple, list, np.ndarray)) and np.shape(value) == (2,):
                lo, hi = _real(f"{where}: low", value[0]), _real(f"{where}: high", value[1])
            elif isinstance(value, (tuple, list, np.ndarray)):
                raise ValueError(f"{where}: expected (low, high), a single value or None")
            else:
                lo = hi = _real(where, value)
            if lo > hi:
                raise ValueError(f"{where}: low > high")
            for v in (lo, hi):
                if name in ANGLE_FIELDS:
                    _check_angle(name, v, where)
                else:
                    _check_param_value(self.params, name, v, where)
            ranges[name] = (lo, hi)
        (t0_lo, _), (g_lo, _) = ranges["theta_0"], ranges["theta_goal"]
        if g_lo > t0_lo - self.min_move:
            raise ValueError(
                f"randomize: theta_goal low ({g_lo!r} rad) must lie at least min_move ({self.min_move!r} "
                f"rad) below theta_0 low ({t0_lo!r} rad), or some drawn starts have no goal"
            )
        return ranges

    @property
    def model_code(self) -> int:
        return MODELS.index(self.model)

    @property
    def plant_dt(self) -> float:
        """Plant step in s (control_period / substeps)."""
        return self.control_period / self.substeps

    @property
    def reference_settings(self) -> dict[str, object]:
        """Keyword arguments of :class:`~pivot_gym.reference.Reference` besides the angles."""
        return {
            "lambda0": self.lambda0,
            "move_time": self.move_time,
            "accel_fraction": self.accel_fraction,
            "tracking": self.tracking,
        }

    def reference(self, theta_0: float, theta_goal: float) -> Reference:
        return Reference(theta_0, theta_goal, **self.reference_settings)

    def kernel_constants(self) -> np.ndarray:
        """The float64 vector that :func:`_finish` reads (fixed layout, see _C_* indices)."""
        w = self.reward_weights
        low, high = observation_bounds(self.force_limit)
        head = [
            w.track,
            w.track_scale,
            w.overshoot / DEG,
            w.slip / MM,
            w.termination,
            self.lost_slip,
            self.overshoot_limit,
            self.success_angle_tol,
            self.success_overshoot_tol,
            self.success_slip_tol,
            self.control_period,
            w.effort / self.force_limit,
        ]
        assert len(head) == _C_LOW
        return np.ascontiguousarray(np.concatenate([head, low, high]), dtype=np.float64)


# Layout of the kernel constants and of the per-env arrays.
_C_LOW = 12  # [0:12] as in kernel_constants, obs low at [12:22], obs high at [22:32]
_N_OBS = len(OBS_FIELDS)
# episode columns
E_THETA0, E_GOAL, E_MAX_OVER, E_STEPS = 0, 1, 2, 3
# out columns
O_REWARD, O_TERMINATED, O_SUCCESS, O_TRACK_ERR, O_SLIP, O_FORCE, O_OVERSHOOT = range(7)


@njit(cache=True)
def _map_actions(actions, force_limit, normalized, out):
    """Write the clipped grasp force of every action into out; return the index of the first
    non-finite action (nothing written) or -1. Same arithmetic as spaces.action_to_force."""
    n = actions.shape[0]
    for i in range(n):
        if not math.isfinite(actions[i]):
            return i
    for i in range(n):
        a = actions[i]
        f = force_limit * (a + 1.0) * 0.5 if normalized else a
        out[i] = min(max(f, 0.0), force_limit)
    return -1


@njit(cache=True)
def _write_obs(i, theta, omega, theta0, goal, u, y, vy, force, t, consts, obs):
    delta = goal - theta0
    vals = (theta, omega, theta0 + delta * u[0], delta * u[1], delta * u[2], goal, y, vy, force, t)
    for j in range(_N_OBS):
        v = min(max(vals[j], consts[_C_LOW + j]), consts[_C_LOW + _N_OBS + j])
        obs[i, j] = v


@njit(cache=True)
def _observe(idx, state, force, episode, consts, table, obs):
    """Observation rows of the envs in idx (used right after a reset)."""
    last = table.shape[0] - 1
    for i in idx:
        k = episode[i, E_STEPS]
        ki = min(int(k), last)
        _write_obs(
            i,
            state[i, 0],
            state[i, 2],
            episode[i, E_THETA0],
            episode[i, E_GOAL],
            table[ki],
            state[i, 1],
            state[i, 3],
            force[i],
            k * consts[10],
            consts,
            obs,
        )


@njit(cache=True)
def _finish(state_old, state_new, force, episode, consts, table, obs, out):
    """After the plant step: advance the step count, evaluate the reference, reward,
    termination and success, and write observations and the per-step results."""
    w_track, track_scale, w_over, w_slip, w_term = consts[0], consts[1], consts[2], consts[3], consts[4]
    lost_slip, over_limit = consts[5], consts[6]
    tol_angle, tol_over, tol_slip, period = consts[7], consts[8], consts[9], consts[10]
    w_effort = consts[11]
    last = table.shape[0] - 1
    for i in range(state_new.shape[0]):
        k = episode[i, E_STEPS] + 1.0
        episode[i, E_STEPS] = k
        u = table[min(int(k), last)]
        theta0 = episode[i, E_THETA0]
        goal = episode[i, E_GOAL]
        theta, y, omega, vy = state_new[i, 0], state_new[i, 1], state_new[i, 2], state_new[i, 3]
        err = theta - (theta0 + (goal - theta0) * u[0])
        over_old = episode[i, E_MAX_OVER]
        over = max(over_old, goal - theta)
        episode[i, E_MAX_OVER] = over
        lost = not abs(y) <= lost_slip  # NaN counts as lost
        terminated = lost or over > over_limit
        reward = (
            w_track * math.exp(-abs(err) / track_scale)
            - w_over * (over - over_old)
            - w_slip * abs(y - state_old[i, 1])
            - w_effort * force[i]
        )
        if terminated:
            reward -= w_term
        success = (abs(theta - goal) <= tol_angle) and over <= tol_over and abs(y) <= tol_slip and not lost
        out[i, O_REWARD] = reward
        out[i, O_TERMINATED] = 1.0 if terminated else 0.0
        out[i, O_SUCCESS] = 1.0 if success else 0.0
        out[i, O_TRACK_ERR] = err
        out[i, O_SLIP] = y
        out[i, O_FORCE] = force[i]
        out[i, O_OVERSHOOT] = over
        _write_obs(i, theta, omega, theta0, goal, u, y, vy, force[i], k * period, consts, obs)


def _reference_table(config: TaskConfig) -> np.ndarray:
    """(theta, omega, alpha) of the reference of a unit move 0 -> 1 at t = k * control_period.

    The reference is affine in the move (theta_m = theta_0 + (theta_d - theta_0) u(t)), so one
    table serves every episode and env. Past ``move_time + 40 / lambda0`` the filter transient is
    below 1e-16 and the table ends in its exact limit (1, 0, 0), used for every later step.
    """
    if not config.tracking:
        return np.array([[1.0, 0.0, 0.0]])
    n = math.ceil((config.move_time + 40.0 / config.lambda0) / config.control_period) + 1
    sample = config.reference(0.0, 1.0)(np.arange(n) * config.control_period)
    table = np.stack([sample.theta, sample.omega, sample.alpha], axis=1)
    return np.ascontiguousarray(np.vstack([table, [[1.0, 0.0, 0.0]]]))


class TaskBatch:
    """State of N envs and the batched operations on it: reset (sample), step, observe.

    Arrays (all float64 unless said): ``params`` (N, 7) in PARAM_VECTOR_FIELDS order, ``state``
    (N, 4) plant state [theta, y, omega, v_y], ``force`` (N,) last applied force, ``friction``
    (N, 2) total friction [force N, torque N*m] of the last plant substep (0 after reset),
    ``external`` (N, 2) external load [force N, torque N*m] at the contact (see
    :meth:`set_external_load`), ``episode`` (N, 4) [theta_0, theta_goal, max overshoot, step
    count], ``obs`` (N, 10) float32, ``out`` (N, 7) [reward, terminated, success, tracking error,
    slip y, force, overshoot] of the last step.
    """

    def __init__(self, config: TaskConfig, num_envs: int) -> None:
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        n = int(num_envs)
        self.config = config
        self.n = n
        self.params = as_param_matrix(config.params, n).copy()
        self.state = np.zeros((n, 4))
        self._next_state = np.zeros((n, 4))
        self.friction = np.zeros((n, 2))
        self.external = np.zeros((n, 2))
        self.force = np.zeros(n)
        self._actions = np.zeros(n)
        self.episode = np.zeros((n, 4))
        self.obs = np.zeros((n, _N_OBS), dtype=np.float32)
        self.out = np.zeros((n, 7))
        self.table = _reference_table(config)
        self.consts = config.kernel_constants()
        self._lo = np.array([config.ranges[k][0] for k in RANDOMIZABLE])
        self._hi = np.array([config.ranges[k][1] for k in RANDOMIZABLE])
        self._model = config.model_code
        self._dt = config.plant_dt
        self._substeps = config.substeps
        self._force_limit = config.force_limit
        self._normalized = config.normalized_action

    # ---- reset ------------------------------------------------------------------------------
    def check_options(self, options: Mapping[str, object] | None, n_reset: int) -> dict[str, np.ndarray]:
        """Validate reset options; return each pinned quantity as a float64 array of n_reset."""
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise TypeError(f"options must be a dict, got {type(options).__name__}")
        unknown = [k for k in options if k not in OPTION_KEYS]
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: {OPTION_KEYS}")
        pinned: dict[str, np.ndarray] = {}
        for name, value in options.items():
            where = f"reset option {name!r}"
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise TypeError(f"{where} must be a number or an array of numbers, got {value!r}") from None
            if isinstance(value, (bool, np.bool_)) or arr.dtype == object:
                raise TypeError(f"{where} must be a number, got {value!r}")
            if arr.ndim == 0:
                arr = np.full(n_reset, float(arr))
            elif arr.shape != (n_reset,):
                raise ValueError(f"{where} must be a scalar or have shape ({n_reset},), got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{where} must be finite, got {value!r}")
            for v in np.unique(arr).tolist():
                if name in ANGLE_FIELDS:
                    _check_angle(name, v, where)
                else:
                    _check_param_value(self.config.params, name, v, where)
            pinned[name] = arr
        return pinned

    def sample(self, rng: np.random.Generator, n: int, pinned: Mapping[str, np.ndarray]) -> np.ndarray:
        """Draw n episodes: an (n, 9) matrix in RANDOMIZABLE order.

        Always one uniform draw per quantity and episode, pinned or not, so pinning one quantity
        never changes the draws of the others.
        """
        draws = rng.random((n, len(RANDOMIZABLE)))
        values = self._lo + (self._hi - self._lo) * draws
        for j, name in enumerate(PARAM_VECTOR_FIELDS):
            if name in pinned:
                values[:, j] = pinned[name]
        j0, jg = len(PARAM_VECTOR_FIELDS), len(PARAM_VECTOR_FIELDS) + 1
        (t0_lo, t0_hi), (g_lo, g_hi) = self.config.ranges["theta_0"], self.config.ranges["theta_goal"]
        min_move = self.config.min_move
        theta0 = pinned.get("theta_0")
        goal = pinned.get("theta_goal")
        if theta0 is None and goal is not None:
            lo = np.maximum(t0_lo, goal + min_move)
            if np.any(lo > t0_hi):
                raise ValueError(
                    f"reset option 'theta_goal' = {goal[lo > t0_hi][0]!r} rad leaves no theta_0 in the "
                    f"range {(t0_lo, t0_hi)} at least min_move = {min_move!r} rad above it; pin theta_0 too"
                )
            theta0 = lo + (t0_hi - lo) * draws[:, j0]
        elif theta0 is None:
            theta0 = values[:, j0]
        if goal is None:
            hi = np.minimum(g_hi, theta0 - min_move)
            if np.any(hi < g_lo):
                raise ValueError(
                    f"reset option 'theta_0' = {theta0[hi < g_lo][0]!r} rad leaves no theta_goal in the "
                    f"range {(g_lo, g_hi)} at least min_move = {min_move!r} rad below it; pin theta_goal too"
                )
            goal = g_lo + (hi - g_lo) * draws[:, jg]
        if np.any(goal >= theta0):  # a pinned goal, or a drawn one with min_move = 0 at the range's edge
            bad = int(np.argmax(goal >= theta0))
            raise ValueError(
                f"theta_goal ({goal[bad]!r} rad) must be below theta_0 ({theta0[bad]!r} rad): passive "
                "pivoting only turns the object downwards (thesis assumption 4)"
            )
        values[:, j0] = theta0
        values[:, jg] = goal
        return values

    def reset(self, rng: np.random.Generator, idx: np.ndarray, options: Mapping[str, object] | None) -> None:
        """Start new episodes for the envs in idx (int64 index array), drawn from rng."""
        pinned = self.check_options(options, len(idx))
        values = self.sample(rng, len(idx), pinned)
        n_p = len(PARAM_VECTOR_FIELDS)
        self.params[idx] = values[:, :n_p]
        self.state[idx] = 0.0
        self.state[idx, 0] = values[:, n_p]
        self.force[idx] = 0.0
        self.friction[idx] = 0.0
        self.external[idx] = 0.0
        self.episode[idx, E_THETA0] = values[:, n_p]
        self.episode[idx, E_GOAL] = values[:, n_p + 1]
        self.episode[idx, E_MAX_OVER] = 0.0
        self.episode[idx, E_STEPS] = 0.0
        self.out[idx] = 0.0
        _observe(idx, self.state, self.force, self.episode, self.consts, self.table, self.obs)

    def episode_info(self, idx: np.ndarray) -> dict[str, object]:
        """Per-episode information for a controller (arrays of len(idx)); see docs/env.md."""
        cfg = self.config
        n = len(idx)
        cols = {name: self.params[idx, j] for j, name in enumerate(PARAM_VECTOR_FIELDS)}
        return {
            "known_params": {name: cols[name].copy() for name in KNOWN_PARAM_FIELDS},
            "privileged": {"mu_tors": cols["mu_tors"].copy()},
            "theta_0": self.episode[idx, E_THETA0].copy(),
            "theta_goal": self.episode[idx, E_GOAL].copy(),
            "reference": {k: np.full(n, v) for k, v in cfg.reference_settings.items()},
            "control_period": np.full(n, cfg.control_period),
            "substeps": np.full(n, cfg.substeps),
            "force_limit": np.full(n, cfg.force_limit),
            "normalized_action": np.full(n, cfg.normalized_action),
            "model": np.full(n, cfg.model, dtype=object),
        }

    def snapshot(self, i: int) -> dict[str, float]:
        """What the renderer draws for env i: pose, reference, goal and force (SI)."""
        ep = self.episode[i]
        return {
            "theta": float(self.state[i, 0]),
            "y": float(self.state[i, 1]),
            "theta_ref": float(self.obs[i, 2]),
            "theta_goal": float(ep[E_GOAL]),
            "force": float(self.force[i]),
            "force_limit": self.config.force_limit,
            "l_center": float(self.params[i, 1]),
            "time": float(ep[E_STEPS]) * self.config.control_period,
        }

    def set_external_load(self, force: object, torque: object) -> None:
        """Set the external load on the object, applied over every plant substep from the next
        :meth:`step` on until changed; :meth:`reset` zeroes it for the envs it resets.

        ``force`` (N, along the grasp axis y) and ``torque`` (N*m, about it) act at the contact,
        added to gravity's load as in :func:`pivot_gym.plant.step` (thesis Figs. 3.10/3.15 scenarios).
        Each is a real scalar (every env) or an array of shape (N,). Both are validated before
        anything changes; a non-finite value or a wrong shape raises naming it.
        """
        f = _load_column("force", force, self.n)
        tau = _load_column("torque", torque, self.n)
        self.external[:, 0] = f
        self.external[:, 1] = tau

    # ---- step -------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> None:
        """One control period for all envs; actions (N,) float64.

        Results are in ``obs`` and ``out``; a non-finite action raises before anything changes.
        """
        bad = _map_actions(actions, self._force_limit, self._normalized, self.force)
        if bad >= 0:
            where = "" if self.n == 1 else f" (env {bad})"
            raise ValueError(f"action {actions[bad]!r}{where} is not finite; actions must be real numbers")
        advance(
            self._model,
            self.params,
            self.state,
            self.force,
            self._dt,
            self._substeps,
            self.external,
            self._next_state,
            self.friction,
        )
        old = self.state
        self.state = self._next_state
        self._next_state = old
        _finish(old, self.state, self.force, self.episode, self.consts, self.table, self.obs, self.out)
