"""The robustness suite of ``pivot-gym benchmark``: every test condition defined once.

A condition (:class:`~pivot_gym.agents.evaluate.Condition`) is a name, a description written from
its values, PivotEnv-v0's keyword arguments, the mu_tors of its episodes and the engine. Families:

- **mu_tors** (``nominal``, ``mismatch``, ``randomized``, ``low``, ``high``): the ideal env, mu_tors
  fixed or drawn; the benchmark's conditions since its first version (same names, same episodes).
- **one factor of the sim-to-real layer** at the severe end of PivotEnvRealistic-v0's range (sensor
  noise, latency, actuator lag, rate limit, quantization, object, mu and gamma, disturbances), every
  other factor ideal;
- **realistic**: all of :data:`pivot_gym.presets.REALISTIC_KWARGS` (PivotEnvRealistic-v0);
- **engine**: the second contact engine (PivotMujoco-v0's plant), outside the default set for its cost.

Values are read from :data:`~pivot_gym.presets.REALISTIC_KWARGS`, never retyped; the conditions
outside the mu_tors family draw mu_tors per episode over the training range.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pivot_gym.agents.evaluate import CONDITIONS, Condition
from pivot_gym.presets import REALISTIC_KWARGS
from pivot_gym.units import DEG
from pivot_gym.vector import PivotVectorEnv

__all__ = ["DEFAULT_CONDITIONS", "OPT_IN", "SUITE", "MujocoVectorEnv", "env_groups", "resolve_conditions"]

_TRAINING = CONDITIONS["randomized"].mu_tors
_SOURCE = "training range"


def _section(name: str) -> Mapping[str, Any]:
    section = REALISTIC_KWARGS[name]
    assert isinstance(section, Mapping)
    return section


def _high(value: Any) -> Any:
    """The upper end of a preset range (a number is its own end)."""
    return value[1] if isinstance(value, tuple) else value


def _low(value: Any) -> Any:
    return value[0] if isinstance(value, tuple) else value


_SENSORS = _section("sensors")
_ACTUATOR = _section("actuator")
_RANDOMIZE = _section("randomize")


def _channel(name: str, *fields: str) -> dict[str, Any]:
    """The upper ends of a sensor channel's preset ranges."""
    return {f: _high(_SENSORS[name][f]) for f in fields}


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:g} ms"


def _one_factor() -> list[Condition]:
    noise = {"angle": _channel("angle", "sigma"), "rate": _channel("rate", "sigma")}
    latency = {
        "angle": _channel("angle", "latency"),
        "rate": _channel("rate", "latency"),
        "slip": _channel("slip", "latency"),
        "slip_rate": _channel("slip_rate", "latency"),
    }
    quant = {"slip": _channel("slip", "quantization"), "force": _channel("force", "quantization")}
    tau, rate, q = _high(_ACTUATOR["tau"]), _low(_ACTUATOR["rate_limit"]), _ACTUATOR["quantization"]
    obj = {k: _RANDOMIZE[k] for k in ("mass", "l_center", "inertia")}
    contact = {k: _RANDOMIZE[k] for k in ("mu", "gamma")}
    dist = dict(_section("disturbances"))
    return [
        Condition(
            "sensor-noise",
            _TRAINING,
            _SOURCE,
            f"angle noise sigma {noise['angle']['sigma'] / DEG:g} deg, rate noise sigma "
            f"{noise['rate']['sigma'] / DEG:g} deg/s (upper ends of the preset)",
            {"sensors": noise},
            family="sensors",
        ),
        Condition(
            "latency",
            _TRAINING,
            _SOURCE,
            f"angle and rate latency {_ms(latency['angle']['latency'])}, slip and slip-rate latency "
            f"{_ms(latency['slip']['latency'])} (upper ends of the preset)",
            {"sensors": latency},
            family="sensors",
        ),
        Condition(
            "actuator-lag",
            _TRAINING,
            _SOURCE,
            f"first-order force lag tau {_ms(tau)} (upper end of the preset)",
            {"actuator": {"tau": tau}},
            family="actuator",
        ),
        Condition(
            "rate-limit",
            _TRAINING,
            _SOURCE,
            f"force rate limit {rate:g} N/s (lower end of the preset)",
            {"actuator": {"rate_limit": rate}},
            family="actuator",
        ),
        Condition(
            "quantization",
            _TRAINING,
            _SOURCE,
            f"command {q:g} N, force sensor {quant['force']['quantization']:g} N, slip sensor "
            f"{1e3 * quant['slip']['quantization']:g} mm steps (the preset's)",
            {"actuator": {"quantization": q}, "sensors": quant},
            family="actuator",
        ),
        Condition(
            "object",
            _TRAINING,
            _SOURCE,
            "mass, l_center, inertia each ~ U[0.9, 1.1] x Table 3.1 (the preset's ranges)",
            {"randomize": obj},
            family="object",
        ),
        Condition(
            "mu-gamma",
            _TRAINING,
            _SOURCE,
            f"mu ~ U[{contact['mu'][0]:g}, {contact['mu'][1]:g}], gamma ~ U[{contact['gamma'][0]:g}, "
            f"{contact['gamma'][1]:.4g}] (the preset's ranges)",
            {"randomize": contact},
            family="contact",
        ),
        Condition(
            "disturbances",
            _TRAINING,
            _SOURCE,
            "the preset's band-limited force/torque noise and one torque impulse per episode",
            {"disturbances": dist},
            family="disturbances",
        ),
    ]


class MujocoVectorEnv(PivotVectorEnv):
    """PivotVectorEnv on the MuJoCo plant (:class:`pivot_gym.mujoco_env.MujocoTaskBatch`): N
    PivotMujoco-v0 episodes, stepped one MuJoCo model after the other. ``import mujoco`` happens here."""

    def __init__(self, num_envs: int = 1, mujoco_settings: Any = None, **kwargs: Any) -> None:
        from pivot_gym.mujoco_env import MujocoTaskBatch
        from pivot_gym.mujoco_plant import STICK_SETTINGS

        if "model" in kwargs:
            raise TypeError(f"MujocoVectorEnv: the plant is MuJoCo; model={kwargs['model']!r} does not apply")
        super().__init__(num_envs=num_envs, **kwargs)
        self._batch = MujocoTaskBatch(self.config, self.num_envs, mujoco_settings or STICK_SETTINGS)


SUITE: dict[str, Condition] = {
    c.name: c
    for c in (
        *CONDITIONS.values(),
        *_one_factor(),
        Condition(
            "realistic",
            _TRAINING,
            _SOURCE,
            "PivotEnvRealistic-v0: every range of presets.REALISTIC_KWARGS (sensors, actuator, object, contact, "
            "disturbances, drift)",
            dict(REALISTIC_KWARGS),
            family="realistic",
        ),
        Condition(
            "mujoco",
            _TRAINING,
            _SOURCE,
            "the second contact engine: PivotMujoco-v0's plant (MuJoCo soft-finger contacts), ideal sensors and "
            "actuator; opt-in, ~100x slower per episode than the native plant",
            engine="mujoco",
            family="engine",
        ),
    )
}
# Outside the default set (named with --conditions, or "all"): the MuJoCo engine, for its cost.
OPT_IN = ("mujoco",)
DEFAULT_CONDITIONS = tuple(c for c in SUITE if c not in OPT_IN)


def resolve_conditions(names: Sequence[str]) -> list[str]:
    """Condition names in suite order, duplicates dropped; "default" (the default set) and "all" (the
    whole suite) expand. An unknown name raises ValueError listing the choices."""
    wanted: set[str] = set()
    for name in names:
        if name == "all":
            wanted.update(SUITE)
        elif name == "default":
            wanted.update(DEFAULT_CONDITIONS)
        elif name in SUITE:
            wanted.add(name)
        else:
            raise ValueError(f"unknown condition {name!r}; choose from {', '.join(SUITE)}, default, all")
    return [c for c in SUITE if c in wanted]


def env_groups(conditions: Sequence[str]) -> list[list[Condition]]:
    """The conditions grouped by the env they need (env kwargs and engine), in suite order: the
    mu_tors family shares one env and runs as one batch."""
    groups: list[list[Condition]] = []
    for name in conditions:
        c = SUITE[name]
        for g in groups:
            if g[0].engine == c.engine and dict(g[0].env_kwargs) == dict(c.env_kwargs):
                g.append(c)
                break
        else:
            groups.append([c])
    return groups
