"""The controllers as agents with stable-baselines3's ``predict`` interface.

``agent.predict(observation, state=None, episode_start=None, deterministic=True)`` takes one
observation (10,) or a batch (N, 10) in the :data:`pivot_gym.spaces.OBS_FIELDS` layout and
returns ``(action, state)``: actions in PivotEnv-v0's action space and the per-row controller
memory (an (N, k) array: adaptive estimates, bound counters). Rows where ``episode_start`` is
true -- and every row when ``state`` is None -- are re-initialized from that observation (the
episode's first: theta = theta_0). So ``stable_baselines3.common.evaluation.evaluate_policy``
runs a scripted agent exactly as it runs a trained model.

Agents are built from the env's reset info (or explicit arguments), never from the env object.
They read from an observation only what a real controller measures (theta, omega), the
reference the env publishes (theta_ref, omega_ref, alpha_ref, theta_goal) and the time; from
the reset info only ``known_params``, ``control_period``, ``force_limit`` and
``normalized_action``. The one exception is :func:`oracle_agent`, which is *given* the true
mu_tors by its caller and is labelled privileged.

Limitation: ``known_params`` are fixed at construction (one value, or one per vector-env row).
PivotEnv-v0 by default randomizes only mu_tors and the angles, so they stay valid across
episodes; if an env randomizes mass/length/inertia too, rebuild the agent per episode (or call
:meth:`ControllerAgent.set_known`), since ``predict`` never sees the info dict.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from pivot_gym.baselines.adaptive import AdaptiveController, AdaptiveParams
from pivot_gym.baselines.config import load_config
from pivot_gym.baselines.constant import ConstantForceController, ConstantForceParams
from pivot_gym.baselines.known import KnownPlant
from pivot_gym.baselines.model_free import ModelFreeController, ModelFreeParams
from pivot_gym.spaces import (
    DEFAULT_CONTROL_PERIOD,
    DEFAULT_FORCE_LIMIT,
    OBS_FIELDS,
    OBS_INDEX,
)

__all__ = [
    "AGENT_NAMES",
    "ControllerAgent",
    "adaptive_agent",
    "adaptive_tuned_agent",
    "constant_agent",
    "make_agent",
    "model_free_agent",
    "model_free_noref_agent",
    "oracle_agent",
]

_N_OBS = len(OBS_FIELDS)
_TH, _OM = OBS_INDEX["theta"], OBS_INDEX["omega"]
_TR, _OR, _AR = OBS_INDEX["theta_ref"], OBS_INDEX["omega_ref"], OBS_INDEX["alpha_ref"]
_GOAL, _TIME = OBS_INDEX["theta_goal"], OBS_INDEX["time"]


class ControllerAgent:
    """SB3-style policy around a controller with ``initial_state``/``update``.

    reference: "tracking" feeds the observed reference (theta_ref, omega_ref, alpha_ref);
    "goal" feeds theta_goal with zero velocity/acceleration (eq. 4.18 mode). The controller is
    updated once per ``predict`` with ``dt = control_period`` and ``t = observation["time"]``.
    """

    def __init__(
        self,
        controller: Any,
        *,
        control_period: float = DEFAULT_CONTROL_PERIOD,
        force_limit: float = DEFAULT_FORCE_LIMIT,
        normalized_action: bool = True,
        reference: str = "tracking",
        name: str = "controller",
        privileged: bool = False,
    ) -> None:
        if reference not in ("tracking", "goal"):
            raise ValueError(f"reference must be 'tracking' or 'goal', got {reference!r}")
        if not control_period > 0:
            raise ValueError(f"control_period must be > 0 s, got {control_period!r}")
        self.controller = controller
        self.control_period = float(control_period)
        self.force_limit = float(force_limit)
        self.normalized_action = bool(normalized_action)
        self.reference = reference
        self.name = name
        self.privileged = privileged

    @property
    def state_fields(self) -> tuple[str, ...]:
        return tuple(self.controller.state_fields)

    def set_known(self, known: KnownPlant) -> None:
        """Replace the known plant parameters (model-based controllers only)."""
        if not hasattr(self.controller, "known"):
            raise TypeError(f"{self.name} uses no plant knowledge")
        self.controller.known = known

    def __repr__(self) -> str:
        tag = ", privileged" if self.privileged else ""
        return (
            f"ControllerAgent({self.name}{tag}, control_period={self.control_period}, force_limit={self.force_limit})"
        )

    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(action (N, 1) or (1,), state (N, k)); see the module docstring."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if obs.shape[-1:] != (_N_OBS,) or obs.ndim not in (1, 2):
            raise ValueError(f"observation must have shape ({_N_OBS},) or (N, {_N_OBS}), got {obs.shape}")
        if single:
            obs = obs.reshape(1, _N_OBS)
        n = obs.shape[0]
        theta = obs[:, _TH]
        controller = self.controller
        if state is None:
            cur = controller.initial_state(theta)
        else:
            cur = np.asarray(state, dtype=np.float64)  # read only: update returns a new state
            k = len(controller.state_fields)
            if cur.shape != (n, k):
                raise ValueError(f"state must have shape ({n}, {k}) {self.state_fields}, got {cur.shape}")
            if episode_start is not None:
                reset = np.asarray(episode_start, dtype=bool)
                if reset.shape != (n,):
                    reset = reset.reshape(-1)
                    if reset.shape != (n,):
                        raise ValueError(f"episode_start must have shape ({n},), got {np.shape(episode_start)}")
                if reset.any():  # initialize every row (known params may be per row), keep the reset ones
                    cur = np.where(reset[:, None], controller.initial_state(theta), cur)
        if self.reference == "tracking":
            ref = (obs[:, _TR], obs[:, _OR], obs[:, _AR])
        else:
            zero = np.zeros(n)
            ref = (obs[:, _GOAL], zero, zero)
        force, new_state = controller.update(cur, obs[:, _TIME], theta, obs[:, _OM], *ref, self.control_period)
        # spaces.force_to_action, written out: the same arithmetic with two cheap ufuncs for np.clip
        # (predict runs at every solver step in the thesis reproduction).
        f = np.minimum(np.maximum(force, 0.0), self.force_limit)
        action = (2.0 * f / self.force_limit - 1.0) if self.normalized_action else f
        action = action.astype(np.float32).reshape(n, 1)
        return (action[0] if single else action), new_state


# ---- factories --------------------------------------------------------------------------------


def _scalar(info: Mapping, key: str, default: Any) -> Any:
    """A setting from (vector-)env reset info: all envs must agree."""
    if key not in info:
        return default
    arr = np.asarray(info[key])
    if arr.ndim == 0:
        return arr.item()
    if not np.all(arr == arr.flat[0]):
        raise ValueError(f"reset info {key!r} differs across envs: {arr}")
    return arr.flat[0].item() if hasattr(arr.flat[0], "item") else arr.flat[0]


def _env_settings(info: Mapping | None, **overrides: Any) -> dict[str, Any]:
    info = info or {}
    settings = {
        "control_period": float(_scalar(info, "control_period", DEFAULT_CONTROL_PERIOD)),
        "force_limit": float(_scalar(info, "force_limit", DEFAULT_FORCE_LIMIT)),
        "normalized_action": bool(_scalar(info, "normalized_action", True)),
    }
    settings.update({k: v for k, v in overrides.items() if v is not None})
    return settings


def _known(info: Mapping | None, known: KnownPlant | None) -> KnownPlant:
    if known is not None:
        return known
    if info is None:
        raise ValueError("give the env's reset info or an explicit KnownPlant")
    return KnownPlant.from_reset_info(info)


def _with_limit(params: Any, force_limit: float) -> Any:
    return dataclasses.replace(params, force_limit=min(params.force_limit, force_limit))


def _adaptive_law(
    config: str,
    name: str,
    info: Mapping | None,
    params: AdaptiveParams | None,
    known: KnownPlant | None,
    env_settings: Mapping[str, Any],
) -> ControllerAgent:
    """The adaptive law (section 4.1) with ``params``, else configs/baselines/<config>.yaml's, as agent ``name``."""
    settings = _env_settings(info, **env_settings)
    p = params if params is not None else load_config(config).controller_as(AdaptiveParams)
    ctrl = AdaptiveController(_with_limit(p, settings["force_limit"]), _known(info, known))
    return ControllerAgent(ctrl, name=name, **settings)


def adaptive_agent(
    info: Mapping | None = None,
    *,
    params: AdaptiveParams | None = None,
    known: KnownPlant | None = None,
    **env_settings: Any,
) -> ControllerAgent:
    """Adaptive controller (section 4.1), configs/baselines/adaptive.yaml unless ``params``."""
    return _adaptive_law("adaptive", "adaptive", info, params, known, env_settings)


def adaptive_tuned_agent(
    info: Mapping | None = None,
    *,
    params: AdaptiveParams | None = None,
    known: KnownPlant | None = None,
    **env_settings: Any,
) -> ControllerAgent:
    """The adaptive law with configs/baselines/adaptive_tuned.yaml's gains for noisy, late sensors (rate error at
    half weight, k_s doubled) unless ``params``; not the thesis's controller, which is :func:`adaptive_agent`."""
    return _adaptive_law("adaptive_tuned", "adaptive-tuned", info, params, known, env_settings)


def oracle_agent(
    mu_tors: float | np.ndarray,
    info: Mapping | None = None,
    *,
    params: AdaptiveParams | None = None,
    known: KnownPlant | None = None,
    **env_settings: Any,
) -> ControllerAgent:
    """PRIVILEGED reference row: the adaptive law with adaptation off (alpha = 0) and the *true*
    mu_tors, which the caller passes explicitly (e.g. from ``info["privileged"]``)."""
    settings = _env_settings(info, **env_settings)
    p = params if params is not None else load_config("adaptive").controller_as(AdaptiveParams)
    mu = np.asarray(mu_tors, dtype=float)  # a scalar, or one true coefficient per vector-env row
    p = dataclasses.replace(p, alpha_h=0.0, alpha_b=0.0, mu_tors=float(mu) if mu.ndim == 0 else mu)
    ctrl = AdaptiveController(_with_limit(p, settings["force_limit"]), _known(info, known))
    return ControllerAgent(ctrl, name="adaptive-oracle", privileged=True, **settings)


def model_free_agent(
    info: Mapping | None = None, *, params: ModelFreeParams | None = None, **env_settings: Any
) -> ControllerAgent:
    """Model-free prescribed-performance controller tracking the reference (4.12-4.17)."""
    settings = _env_settings(info, **env_settings)
    p = params if params is not None else load_config("model_free").controller_as(ModelFreeParams)
    ctrl = ModelFreeController(_with_limit(p, settings["force_limit"]))
    return ControllerAgent(ctrl, name="model-free", reference="tracking" if p.reference else "goal", **settings)


def model_free_noref_agent(
    info: Mapping | None = None, *, params: ModelFreeParams | None = None, **env_settings: Any
) -> ControllerAgent:
    """Model-free controller without a reference (4.18): regulates to theta_goal."""
    p = params if params is not None else load_config("model_free_noref").controller_as(ModelFreeParams)
    if p.reference:
        raise ValueError("model_free_noref_agent needs params with reference=False (eq. 4.18)")
    return model_free_agent(info, params=p, **env_settings)


def constant_agent(
    info: Mapping | None = None, *, params: ConstantForceParams | None = None, **env_settings: Any
) -> ControllerAgent:
    """Constant grasping force (configs/baselines/constant.yaml: 15 N)."""
    settings = _env_settings(info, **env_settings)
    p = params if params is not None else load_config("constant").controller_as(ConstantForceParams)
    ctrl = ConstantForceController(_with_limit(p, settings["force_limit"]))
    return ControllerAgent(ctrl, name="constant", **settings)


# Every scripted agent, in the benchmark's row order (the privileged oracle last: a reference row).
AGENT_NAMES = ("adaptive", "adaptive-tuned", "model-free", "model-free-noref", "constant", "adaptive-oracle")


def make_agent(name: str, info: Mapping | None = None, **kwargs: Any) -> ControllerAgent:
    """Build a baseline agent by name from reset info. ``adaptive-oracle`` needs ``mu_tors=``."""
    if name == "adaptive":
        return adaptive_agent(info, **kwargs)
    if name == "adaptive-tuned":
        return adaptive_tuned_agent(info, **kwargs)
    if name == "adaptive-oracle":
        if "mu_tors" not in kwargs:
            raise ValueError("adaptive-oracle is privileged: pass the true mu_tors explicitly (mu_tors=...)")
        return oracle_agent(kwargs.pop("mu_tors"), info, **kwargs)
    if name == "model-free":
        return model_free_agent(info, **kwargs)
    if name == "model-free-noref":
        return model_free_noref_agent(info, **kwargs)
    if name == "constant":
        return constant_agent(info, **kwargs)
    raise ValueError(f"unknown baseline {name!r}; choose one of {AGENT_NAMES}")
