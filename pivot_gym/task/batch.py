"""The state of N PivotEnv-v0 envs and the batched operations on it: reset, step, observe.

Both envs hold a :class:`TaskBatch`: the scalar :class:`~pivot_gym.envs.pivot_env.PivotEnv` with N = 1,
:class:`~pivot_gym.envs.vector.PivotVectorEnv` with N = num_envs, so the task logic is written once.
One step is three kernel calls over the whole batch (:mod:`pivot_gym.task.kernels` and
:func:`pivot_gym.physics.plant.advance`, the only copy of the dynamics); a reset draws new episodes with
:class:`~pivot_gym.task.randomization.EpisodeSampler`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from pivot_gym.physics.bounds import EXTERNAL_FORCE, EXTERNAL_TORQUE, Bound
from pivot_gym.physics.params import P_GRAVITY, P_L_CENTER, P_MASS, PARAM_INDEX, PARAM_VECTOR_FIELDS
from pivot_gym.physics.plant import N_STATE, N_WRENCH, S_THETA, S_Y, W_FORCE, W_TORQUE, advance, as_param_matrix
from pivot_gym.physics.threads import check_threads, numba_threads, runs_parallel
from pivot_gym.sim2real.actuator import ACT_FIELDS, ACT_INDEX, actuate, advance_applied
from pivot_gym.sim2real.disturbances import DIST_FIELDS, disturb
from pivot_gym.sim2real.realism import RealismSampler
from pivot_gym.sim2real.sensors import _COLS, SENSOR_FIELDS, sense
from pivot_gym.spaces import N_OBS, N_OBS_CONTACT, OBS_THETA_REF, observation_bounds
from pivot_gym.task.config import TaskConfig
from pivot_gym.task.kernels import (
    E_GOAL,
    E_MAX_OVER,
    E_STEPS,
    E_THETA0,
    EPISODE_FIELDS,
    OUT_FIELDS,
    finish,
    kernel_constants,
    map_actions,
    observe,
    reference_table,
    static_contact,
)
from pivot_gym.task.randomization import RANDOM_INDEX, EpisodeSampler
from pivot_gym.task.step_kernels import (
    step_ideal,
    step_ideal_contact,
    step_ideal_contact_parallel,
    step_ideal_parallel,
    step_realistic,
    step_realistic_parallel,
    step_setup,
)

__all__ = ["KNOWN_PARAM_FIELDS", "MAX_NUM_ENVS", "TaskBatch", "realism_sampler"]

# What a model-based controller may know (thesis ch. 4, assumptions 1 and 5): all but mu_tors.
KNOWN_PARAM_FIELDS = tuple(f for f in PARAM_VECTOR_FIELDS if f != "mu_tors")
# Draw-matrix columns of the plant parameters, in PARAM_VECTOR_FIELDS order.
_PARAM_DRAW_COLUMNS = np.array([RANDOM_INDEX[name] for name in PARAM_VECTOR_FIELDS])
# Envs in one batch. Every env holds its own numpy Generator and its state rows: about 2 kB each
# (4 kB with the sim-to-real layer), so 1e6 envs take 2 to 4 GB and tens of seconds for the first
# reset (which seeds every generator). A larger batch fails late, inside numpy, with a bare MemoryError.
MAX_NUM_ENVS = 1_000_000


def _load_column(name: str, value: object, n: int, bound: Bound) -> np.ndarray:
    """One column of the external load as float64 (n,): a real scalar (every env) or shape (n,), in bound."""
    given = np.asarray(value)
    if isinstance(value, (bool, np.bool_, str, bytes)) or given.dtype.kind not in "fiu":
        what = "a real number" if given.ndim == 0 else "a real number or an array of them"
        raise TypeError(f"external {name} must be {what}, got {value!r}")
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ValueError(f"external {name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        where = "" if n == 1 else f" (env {bad[0]})"
        raise ValueError(f"external {name} must be finite, got {float(arr[bad[0]])!r}{where}")
    bad = np.flatnonzero(np.abs(arr) > bound.high)
    if bad.size:
        bound.check(f"external {name}" + ("" if n == 1 else f" (env {bad[0]})"), float(arr[bad[0]]))
    return arr


def realism_sampler(config: TaskConfig) -> RealismSampler:
    """The sampler of a config's sim-to-real draws (names, ranges, buffer sizes), as every backend builds it."""
    return RealismSampler(
        config.sensor_config,
        config.actuator_config,
        config.disturbance_config,
        config.drift_config,
        config.control_period,
        config.plant_dt,
        config.force_limit,
        config.contact_sensing,
    )


class TaskBatch:
    """State of N envs and the batched operations on it: reset (sample), step, observe.

    Arrays (all float64 unless said), each in its named layout: ``params`` (N, N_PARAMS)
    PARAM_VECTOR_FIELDS, ``state`` (N, N_STATE) plant.STATE_FIELDS, ``force`` (N,) last applied
    force, ``friction`` (N, N_WRENCH) plant.WRENCH_FIELDS: total friction of the last plant
    substep (0 after reset), ``external`` (N, N_WRENCH): the external load at the contact (see
    :meth:`set_external_load`), ``episode`` (N, len(EPISODE_FIELDS)), ``obs`` (N, N_OBS) float32
    spaces.OBS_FIELDS (N_OBS_CONTACT, spaces.OBS_CONTACT_FIELDS, with contact sensing), ``out``
    (N, len(OUT_FIELDS)): the results of the last step; with contact sensing ``contact`` (N, 2): one
    finger's friction torque and force, the mean over the last control period (after reset: the static
    load of the object at rest).
    """

    def __init__(self, config: TaskConfig, num_envs: int, *, threads: int = 1) -> None:
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, (bool, np.bool_)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        n = int(num_envs)
        if n > MAX_NUM_ENVS:
            raise ValueError(
                f"num_envs = {n:,} is over the limit of MAX_NUM_ENVS = {MAX_NUM_ENVS:,}: every env holds its own "
                f"random generator and state, about 2 kB (4 kB with the sim-to-real layer), so {n:,} envs would "
                f"need about {2 * n / 1e6:,.0f} to {4 * n / 1e6:,.0f} GB; run several processes instead"
            )
        self.config = config
        self.n = n
        self.params = as_param_matrix(config.params, n).copy()
        self.state = np.zeros((n, N_STATE))
        self._next_state = np.zeros((n, N_STATE))
        self.friction = np.zeros((n, N_WRENCH))
        self.external = np.zeros((n, N_WRENCH))
        self.force = np.zeros(n)
        self._actions = np.zeros(n)
        self.episode = np.zeros((n, len(EPISODE_FIELDS)))
        self.contact_sensing = config.contact_sensing
        self.obs = np.zeros((n, N_OBS_CONTACT if self.contact_sensing else N_OBS), dtype=np.float32)
        self.contact = np.zeros((n, 2 if self.contact_sensing else 0))
        self._obs_low, self._obs_high = observation_bounds(config.force_limit, self.contact_sensing)
        self.out = np.zeros((n, len(OUT_FIELDS)))
        self.table = reference_table(config)
        self.consts = kernel_constants(config)
        self.sampler = EpisodeSampler(config)
        self._model = config.model_code
        self._dt = config.plant_dt
        self._substeps = config.substeps
        self._force_limit = config.force_limit
        self._normalized = config.normalized_action
        # Per-substep normal force (N, substeps) when an actuator model is on, else None (see _advance).
        self.applied: np.ndarray | None = None
        # The sim-to-real layer: off (and nothing of it allocated or drawn) for an ideal config.
        self.realistic = not config.is_ideal
        if self.realistic:
            self._init_realism(config, n)
        self.threads = threads
        self._init_lean_step(config)

    def _init_realism(self, config: TaskConfig, n: int) -> None:
        """Allocate the sim-to-real state: per-episode values, history rings, filter states."""
        real = realism_sampler(config)
        self.real_sampler = real
        self._sensors_on = not config.sensor_config.is_ideal
        self._actuator_on = not config.actuator_config.is_ideal
        self._load_on = real.disturbances_on
        self._drift_on = real.drift_on
        self.real_values = np.zeros((n, len(real.names)))  # drawn values, real_sampler.names order
        n_channels = len(real.channels)
        self.sens = np.zeros((n, n_channels, len(SENSOR_FIELDS)))
        self.act = np.zeros((n, len(ACT_FIELDS)))
        self.dist = np.zeros((n, len(DIST_FIELDS)))
        self.keys = np.zeros(n, dtype=np.uint64)  # per-episode counter-noise key of each env
        self._sens_hist = np.zeros((n, real.max_sensor_steps + 1, n_channels))
        self._sens_held = np.zeros((n, n_channels))
        self._cmd_ring = np.zeros((n, real.max_dead_substeps // config.substeps + 2))
        self._f_state = np.zeros(n)
        self._command = np.zeros(n)
        self.load = np.zeros((n, N_WRENCH))  # the user's load (set_external_load), before disturbances
        self._noise = np.zeros((n, N_WRENCH))
        self._walk = np.zeros(n)
        self._mu0 = np.zeros(n)
        self._all = np.arange(n, dtype=np.int64)
        if self._actuator_on:
            self.applied = np.zeros((n, config.substeps))

    # ---- reset ------------------------------------------------------------------------------
    def reset(self, rngs: Sequence[np.random.Generator], idx: np.ndarray, options: Mapping[str, object] | None) -> None:
        """Start new episodes for the envs in idx (int64 index array); env i draws from rngs[i].

        Each env has its own generator, so an env's episodes do not depend on how many envs run
        beside it or which of them reset together (scalar env == vector env for the same seed).
        """
        pinned = self.sampler.check_options(options, len(idx))
        values = self.sampler.draw(rngs, idx, pinned)
        theta0 = values[:, RANDOM_INDEX["theta_0"]]
        self.params[idx] = values[:, _PARAM_DRAW_COLUMNS]
        self.state[idx] = 0.0
        self.state[idx, S_THETA] = theta0
        self.force[idx] = 0.0
        self.friction[idx] = 0.0
        self.external[idx] = 0.0
        self.episode[idx, E_THETA0] = theta0
        self.episode[idx, E_GOAL] = values[:, RANDOM_INDEX["theta_goal"]]
        self.episode[idx, E_MAX_OVER] = 0.0
        self.episode[idx, E_STEPS] = 0.0
        self.out[idx] = 0.0
        if self.realistic:
            self._reset_realism(rngs, idx)
        observe(idx, self.state, self.force, self.episode, self.consts, self.table, self.obs)
        if self.contact_sensing:
            self._reset_contact(idx, theta0)
        if self.realistic and self._sensors_on:
            self._sense(idx)

    def _reset_contact(self, idx: np.ndarray, theta0: np.ndarray) -> None:
        """The contact fields at reset: the object is at rest, so each finger carries half the static
        load, torque ``m g l cos(theta_0) / 2`` and force ``m g / 2`` (task.kernels.static_contact)."""
        p = self.params[idx]
        torque, force = static_contact(p[:, P_MASS], p[:, P_GRAVITY], p[:, P_L_CENTER], theta0)
        self.contact[idx, 0] = torque
        self.contact[idx, 1] = force
        low, high = self._obs_low[N_OBS:], self._obs_high[N_OBS:]
        self.obs[idx, N_OBS:] = np.minimum(np.maximum(self.contact[idx], low), high)

    def _reset_realism(self, rngs: Sequence[np.random.Generator], idx: np.ndarray) -> None:
        """Draw the sim-to-real values of new episodes (after the physical draws, same generators)."""
        values, keys = self.real_sampler.draw(list(rngs), idx)
        sens, act, dist = self.real_sampler.matrices(values)
        self.real_values[idx] = values
        self.keys[idx] = keys
        self.sens[idx] = sens
        self.act[idx] = act
        self.dist[idx] = dist
        self._mu0[idx] = self.params[idx, PARAM_INDEX["mu_tors"]]
        self.load[idx] = 0.0
        self._noise[idx] = 0.0
        self._walk[idx] = 0.0
        self._sens_held[idx] = 0.0
        self._cmd_ring[idx] = 0.0
        if self._actuator_on:
            # The gripper holds the object at rest with its reset force (the true last_force).
            self._f_state[idx] = act[:, ACT_INDEX["initial_force"]]
            self.force[idx] = self._f_state[idx]

    def _sense(self, idx: np.ndarray) -> None:
        sense(
            idx,
            self.episode[:, E_STEPS],
            self.state,
            self.force,
            self.contact,
            self.sens,
            self.keys,
            self._sens_hist,
            self._sens_held,
            self._obs_low,
            self._obs_high,
            self.obs,
        )

    @property
    def gripper_force(self) -> np.ndarray:
        """The gripper's force at the end of the last plant substep, N (its lag state; ``force`` is the mean over
        the control period). With an ideal actuator, the applied force."""
        return self._f_state if self._actuator_on else self.force

    def episode_info(self, idx: np.ndarray) -> dict[str, object]:
        """Per-episode information for a controller (arrays of len(idx)); see docs/env.md."""
        cfg = self.config
        n = len(idx)
        return {
            "known_params": self._known_params(idx),
            "privileged": self._privileged(idx),
            "theta_0": self.episode[idx, E_THETA0].copy(),
            "theta_goal": self.episode[idx, E_GOAL].copy(),
            "reference": {k: np.full(n, v) for k, v in cfg.reference_settings.items()},
            "control_period": np.full(n, cfg.control_period),
            "substeps": np.full(n, cfg.substeps),
            "force_limit": np.full(n, cfg.force_limit),
            "normalized_action": np.full(n, cfg.normalized_action),
            "model": np.full(n, cfg.model, dtype=object),
        }

    def _known_params(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        """The drawn known parameters, or ``params``' nominal ones (``known_params="nominal"``)."""
        if self.config.known_params == "nominal":
            nominal = self.config.params.as_dict()
            return {name: np.full(len(idx), float(nominal[name])) for name in KNOWN_PARAM_FIELDS}
        return {name: self.params[idx, PARAM_INDEX[name]] for name in KNOWN_PARAM_FIELDS}

    def _privileged(self, idx: np.ndarray) -> dict[str, object]:
        """mu_tors (the value drawn at reset) and, with the sim-to-real layer on (or nominal known_params:
        ``physical`` only), every drawn value:
        ``physical`` (each plant parameter), ``sensors.<channel>.<field>``, ``actuator.<field>``,
        ``disturbances.<field>``, ``drift.<field>`` (SI, as configured, before rounding)."""
        if not self.realistic:
            mu = {"mu_tors": self.params[idx, PARAM_INDEX["mu_tors"]]}
            if self.config.known_params == "drawn":
                return mu
            # With nominal known_params the drawn object is published here only.
            return {**mu, "physical": {name: self.params[idx, PARAM_INDEX[name]] for name in PARAM_VECTOR_FIELDS}}
        physical = {name: self.params[idx, PARAM_INDEX[name]] for name in PARAM_VECTOR_FIELDS}
        physical["mu_tors"] = self._mu0[idx].copy()
        return {
            "mu_tors": self._mu0[idx].copy(),
            "physical": physical,
            **self.real_sampler.privileged(self.real_values[idx]),
        }

    def snapshot(self, i: int) -> dict[str, float]:
        """What the renderer draws for env i: pose, reference, goal and force (SI)."""
        ep = self.episode[i]
        return {
            "theta": float(self.state[i, S_THETA]),
            "y": float(self.state[i, S_Y]),
            "theta_ref": float(self.obs[i, OBS_THETA_REF]),
            "theta_goal": float(ep[E_GOAL]),
            "force": float(self.force[i]),
            "force_limit": self.config.force_limit,
            "l_center": float(self.params[i, P_L_CENTER]),
            "time": float(ep[E_STEPS]) * self.config.control_period,
        }

    def set_external_load(self, force: object, torque: object) -> None:
        """Set the external load on the object, applied over every plant substep from the next
        :meth:`step` on until changed; :meth:`reset` zeroes it for the envs it resets.

        ``force`` (N, along the grasp axis y) and ``torque`` (N*m, about it) act at the contact,
        added to gravity's load as in :func:`pivot_gym.physics.plant.step` (thesis Figs. 3.10/3.15 scenarios).
        Each is a real scalar (every env) or an array of shape (N,), at most ``EXTERNAL_FORCE`` /
        ``EXTERNAL_TORQUE`` in magnitude (physics.bounds). Both are validated before anything changes; a
        non-number (bool, str, complex), a non-finite or out-of-bound value or a wrong shape raises naming it.
        """
        f = _load_column("force", force, self.n, EXTERNAL_FORCE)
        tau = _load_column("torque", torque, self.n, EXTERNAL_TORQUE)
        self.external[:, W_FORCE] = f
        self.external[:, W_TORQUE] = tau
        if self.realistic:  # disturbances add to it before each step
            self.load[:, W_FORCE] = f
            self.load[:, W_TORQUE] = tau

    # ---- step -------------------------------------------------------------------------------
    @property
    def threads(self) -> int:
        """Threads a step may run on: 1 (the default) is serial; k > 1 splits batches of at least
        ``plant.PARALLEL_MIN_ENVS`` envs across k of numba's threads (the same results bit for bit)."""
        return self._threads

    @threads.setter
    def threads(self, value: int) -> None:
        self._threads = check_threads("threads", value)
        self._parallel = runs_parallel(self.n, self._threads)

    def _init_lean_step(self, config: TaskConfig) -> None:
        """The fused step's kernels and arguments (:mod:`pivot_gym.task.step_kernels`).

        A subclass that overrides :meth:`_advance` (another engine) steps through the separate
        kernels around that seam instead. The fused kernels copy the new state into ``state``
        (rather than swapping the two arrays), so the arrays collected here stay the batch's:
        :meth:`reset` and the hooks write into them."""
        self._lean = type(self)._advance is TaskBatch._advance
        if self.contact_sensing and not self._lean:
            raise ValueError(
                f"contact_sensing=True needs TaskBatch's own plant: {type(self).__name__} overrides _advance, "
                f"whose friction is that of its last substep only"
            )
        task: tuple[np.ndarray, ...] = (self.params, self.state, self._next_state, self.force, self.external)
        task += (self.friction, self.episode, self.consts, self.table, self.obs, self.out)
        self._kernels: tuple[Callable[..., int], Callable[..., int]]
        if not self.realistic and self.contact_sensing:
            self._setup = step_setup(config, False, False, False, False)
            self._kernels = (step_ideal_contact, step_ideal_contact_parallel)
            self._args = (*task, self.contact, self._obs_low, self._obs_high)
            return
        if not self.realistic:
            self._setup = step_setup(config, False, False, False, False)
            self._kernels = (step_ideal, step_ideal_parallel)
            self._args = task
            return
        self._setup = step_setup(config, self._load_on, self._drift_on, self._actuator_on, self._sensors_on)
        self._kernels = (step_realistic, step_realistic_parallel)
        applied = self.applied if self.applied is not None else np.zeros((self.n, 0))
        real: tuple[np.ndarray, ...] = (self._command, self.dist, self.keys, self.load, self._noise, self._walk)
        real += (self._mu0, self.act, self._cmd_ring, self._f_state, applied, self.contact)
        sensing = (self._all, self.sens, self._sens_hist, self._sens_held, self._obs_low, self._obs_high, _COLS)
        self._args = task + real + sensing

    def step(self, actions: np.ndarray) -> None:
        """One control period for all envs; actions (N,) float64.

        Results are in ``obs`` and ``out``; a non-finite action raises before anything changes.
        """
        if self._lean:
            if self._parallel:
                with numba_threads(self._threads):
                    bad = self._kernels[1](self._setup, actions, *self._args)
            else:
                bad = self._kernels[0](self._setup, actions, *self._args)
            if bad >= 0:
                self._bad_action(actions, bad)
            return
        if self.realistic:
            self._step_realistic(actions)
            return
        bad = map_actions(actions, self._force_limit, self._normalized, self.force)
        if bad >= 0:
            self._bad_action(actions, bad)
        self._advance()
        old = self.state
        self.state = self._next_state
        self._next_state = old
        finish(old, self.state, self.force, self.episode, self.consts, self.table, self.obs, self.out)

    def _bad_action(self, actions: np.ndarray, bad: int) -> None:
        where = "" if self.n == 1 else f" (env {bad})"
        raise ValueError(f"action {actions[bad]!r}{where} is not finite; actions must be real numbers")

    def _step_realistic(self, actions: np.ndarray) -> None:
        """step() through the separate kernels with the sim-to-real layer: disturbances and drift,
        actuator, plant, sensors."""
        command = self._command if self._actuator_on else self.force
        bad = map_actions(actions, self._force_limit, self._normalized, command)
        if bad >= 0:
            self._bad_action(actions, bad)
        steps = self.episode[:, E_STEPS]  # index of this action in each episode (before finish)
        if self._load_on or self._drift_on:
            disturb(
                steps,
                self.config.control_period,
                self.dist,
                self.keys,
                self.load,
                self._noise,
                self._walk,
                self._mu0,
                self.params,
                self.external,
                self._load_on,
                self._drift_on,
            )
        if self.applied is not None:
            actuate(
                steps, command, self.act, self._cmd_ring, self._f_state, self._force_limit, self.applied, self.force
            )
        self._advance()
        old = self.state
        self.state = self._next_state
        self._next_state = old
        finish(old, self.state, self.force, self.episode, self.consts, self.table, self.obs, self.out)
        if self._sensors_on:
            self._sense(self._all)

    def _advance(self) -> None:
        """The plant over one control period: the one seam between task logic and plant.

        A subclass that steps another engine overrides this method only. It reads
        ``params`` (N, N_PARAMS), ``state`` (N, N_STATE) and ``external`` (N, N_WRENCH: force N
        along y, torque N*m; constant over the period, disturbances included) and the normal force:

        * ``applied is None`` (ideal actuator): ``force`` (N,) N, constant over all ``substeps``;
        * else ``applied`` (N, substeps) float64: the normal force of plant substep j in column j
          (the actuator model's output, already in [0, force_limit]); ``force`` then holds its
          mean over the period (what the reward and info report) and must not be used instead.

        It writes ``_next_state`` (N, N_STATE), the state after ``substeps`` plant steps of
        ``plant_dt``, and ``friction`` (N, N_WRENCH), the total friction of the last substep.
        Nothing else; it must not change its inputs (``step`` swaps ``state`` and ``_next_state``).
        """
        if self.applied is not None:
            advance_applied(
                self._model,
                self.params,
                self.state,
                self.applied,
                self._dt,
                self.external,
                self._next_state,
                self.friction,
                self._threads,
            )
            return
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
            self._threads,
        )
