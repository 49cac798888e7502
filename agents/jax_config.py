"""The JAX trainer's config file (``configs/ppo_jax.yml``): one section per env id, read strictly.

A section holds :class:`pivot_gym.agents.jax_ppo.PPOSettings`' keys (``n_envs``, ``n_steps``, ``batch_size``,
``n_epochs``, ``gamma``, ``gae_lambda``, ``learning_rate`` as a number or ``lin_<number>`` for a linear decay to 0,
``clip_range``, ``ent_coef``, ``vf_coef``, ``max_grad_norm``, ``stagger``), ``n_timesteps``, ``policy_kwargs``
(``net_arch``: a list of widths, ``log_std_init``), ``normalize`` (true, false, or a mapping of ``norm_obs``,
``norm_reward``, ``clip_obs``, ``clip_reward``), ``env_kwargs`` (PivotEnv's keyword arguments) and the run's
evaluation, ``eval_freq`` (env steps between evaluations, 0: only the final one), ``eval_episodes`` and
``stop_at_success`` (0: train the whole budget; else each seed keeps its policy of the first evaluation at or
above it, and the run ends once every seed has one; needs ``eval_freq``). An unknown
key, a value of the wrong type or out of its range raises :class:`~pivot_gym.agents.config_schema.ConfigError`
naming the file, the key and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pivot_gym.agents.config_schema import MAX_TIMESTEPS, ConfigError
from pivot_gym.agents.config_yaml import load_section
from pivot_gym.agents.jax_ppo import PPOSettings
from pivot_gym.configs import CONFIG_DIR
from pivot_gym.strict_yaml import brief

__all__ = ["DEFAULT_CONFIG", "MAX_EVAL_EPISODES", "MAX_JAX_ENVS", "JaxConfig", "load_jax_config"]

DEFAULT_CONFIG = CONFIG_DIR / "ppo_jax.yml"
MAX_JAX_ENVS = 2**20  # envs of one seed: a rollout of 2^20 envs already needs GBs
MAX_EVAL_EPISODES = 100_000
# key -> (type, low, high): numbers in [low, high]
_INTS = {"n_envs": (1, MAX_JAX_ENVS), "n_steps": (1, 100_000), "batch_size": (1, 2**31 - 1), "n_epochs": (1, 1000)}
_FLOATS = {
    "gamma": (0.0, 1.0),
    "gae_lambda": (0.0, 1.0),
    "clip_range": (0.0, math.inf),
    "ent_coef": (-math.inf, math.inf),
    "vf_coef": (0.0, math.inf),
    "max_grad_norm": (0.0, math.inf),
}
_NORMALIZE = {"norm_obs": bool, "norm_reward": bool, "clip_obs": float, "clip_reward": float}
_RUN_KEYS = {
    "n_timesteps", "policy_kwargs", "normalize", "env_kwargs", "eval_freq", "eval_episodes", "learning_rate",
    "stop_at_success",
}  # fmt: skip
KEYS = frozenset(_INTS) | frozenset(_FLOATS) | _RUN_KEYS | {"stagger"}


@dataclass(frozen=True)
class JaxConfig:
    """A loaded config: the env it trains on, the trainer's settings, the run's evaluation and the file."""

    env_id: str
    env_kwargs: dict[str, Any]
    ppo: PPOSettings
    eval_freq: int
    eval_episodes: int
    source: str
    stop_at_success: float = 0.0
    section: dict[str, Any] = field(default_factory=dict)  # as written, for the run's record


def _number(where: str, value: Any, low: float, high: float, whole: bool = False) -> Any:
    integral = isinstance(value, int) or (isinstance(value, float) and value.is_integer())  # 6e5 reads as a float
    ok = integral if whole else isinstance(value, (int, float))
    if not ok or isinstance(value, bool) or not (low <= value <= high) or not math.isfinite(value):
        kind = "a whole number" if whole else "a finite number"
        raise ConfigError(f"{where} = {brief(value)}: expected {kind} in [{low:g}, {high:g}]")
    return int(value) if whole else float(value)


def _learning_rate(where: str, value: Any) -> tuple[float, bool]:
    linear = isinstance(value, str) and value.startswith("lin_")
    text = value[4:] if linear else value
    try:
        rate = float(text) if isinstance(text, str) else text
    except ValueError:
        rate = None
    if rate is None or isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate < math.inf:
        raise ConfigError(f"{where} = {brief(value)}: expected a number > 0 or lin_<number> (a linear decay to 0)")
    return float(rate), linear


def _policy_kwargs(where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict) or set(value) - {"net_arch", "log_std_init"}:
        raise ConfigError(f"{where} = {brief(value)}: expected a mapping of net_arch (widths) and log_std_init")
    out: dict[str, Any] = {}
    arch = value.get("net_arch", [64, 64])
    if not isinstance(arch, list) or not arch or not all(isinstance(w, int) and not isinstance(w, bool) for w in arch):
        raise ConfigError(f"{where}.net_arch = {brief(arch)}: expected a list of whole numbers in [1, 4096]")
    out["net_arch"] = tuple(_number(f"{where}.net_arch", w, 1, 4096, whole=True) for w in arch)
    out["log_std_init"] = _number(f"{where}.log_std_init", value.get("log_std_init", -1.0), -20.0, 5.0)
    return out


def _normalize(where: str, value: Any) -> dict[str, Any]:
    if isinstance(value, bool):
        return {"norm_obs": value, "norm_reward": value}
    if not isinstance(value, dict) or set(value) - set(_NORMALIZE):
        raise ConfigError(f"{where} = {brief(value)}: expected true, false or a mapping of {sorted(_NORMALIZE)}")
    out: dict[str, Any] = {}
    for key, kind in _NORMALIZE.items():
        if key not in value:
            continue
        if kind is bool:
            if not isinstance(value[key], bool):
                raise ConfigError(f"{where}.{key} = {brief(value[key])}: expected true or false")
            out[key] = value[key]
        else:
            out[key] = _number(f"{where}.{key}", value[key], 1e-6, 1e6)
    return out


def _settings(where: str, section: dict[str, Any]) -> tuple[dict[str, Any], int, int]:
    """PPOSettings' keyword arguments, eval_freq and eval_episodes of a section."""
    kwargs: dict[str, Any] = {}
    for key, (low, high) in _INTS.items():
        if key in section:
            kwargs[key] = _number(f"{where}.{key}", section[key], low, high, whole=True)
    for key, (lo, hi) in _FLOATS.items():
        if key in section:
            kwargs[key] = _number(f"{where}.{key}", section[key], lo, hi)
    if "learning_rate" in section:
        rate = _learning_rate(f"{where}.learning_rate", section["learning_rate"])
        kwargs["learning_rate"], kwargs["lr_linear"] = rate
    if "stagger" in section:
        if not isinstance(section["stagger"], bool):
            raise ConfigError(f"{where}.stagger = {brief(section['stagger'])}: expected true or false")
        kwargs["stagger"] = section["stagger"]
    kwargs.update(_policy_kwargs(f"{where}.policy_kwargs", section.get("policy_kwargs", {})))
    kwargs.update(_normalize(f"{where}.normalize", section.get("normalize", True)))
    kwargs["total_timesteps"] = _number(f"{where}.n_timesteps", section["n_timesteps"], 1, MAX_TIMESTEPS, whole=True)
    eval_freq = _number(f"{where}.eval_freq", section.get("eval_freq", 0), 0, MAX_TIMESTEPS, whole=True)
    episodes = _number(f"{where}.eval_episodes", section.get("eval_episodes", 500), 1, MAX_EVAL_EPISODES, whole=True)
    return kwargs, eval_freq, episodes


def check_shape(where: str, s: PPOSettings) -> None:
    """ConfigError unless ``batch_size`` divides a rollout (``n_envs * n_steps``)."""
    if s.rollout % s.batch_size:
        raise ConfigError(
            f"{where}: batch_size {s.batch_size} must divide n_envs * n_steps = {s.n_envs} * {s.n_steps} = "
            f"{s.rollout} (whole minibatches per epoch)"
        )


def load_jax_config(
    path: str | Path | None = None, env_id: str = "PivotEnv-v0", timesteps: int | None = None
) -> JaxConfig:
    """Read ``configs/ppo_jax.yml`` (or ``path``) strictly; ``timesteps`` replaces its ``n_timesteps``."""
    file = Path(path) if path is not None else DEFAULT_CONFIG
    section = load_section(file, env_id)
    where = f"{file}: {env_id}"
    unknown = sorted(set(section) - KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; the JAX trainer's keys are {sorted(KEYS)}")
    if "n_timesteps" not in section:
        raise ConfigError(f"{where}: missing required key 'n_timesteps'")
    env_kwargs = section.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{where}.env_kwargs must be a mapping, got {brief(env_kwargs)}")
    kwargs, eval_freq, episodes = _settings(where, section)
    stop = _number(f"{where}.stop_at_success", section.get("stop_at_success", 0.0), 0.0, 1.0)
    if stop and not eval_freq:
        raise ConfigError(f"{where}.stop_at_success = {stop:g} needs eval_freq > 0 (the evaluations it stops at)")
    ppo = PPOSettings(**kwargs)
    if timesteps is not None:
        ppo = replace(ppo, total_timesteps=_number("timesteps", timesteps, 1, MAX_TIMESTEPS, whole=True))
    check_shape(where, ppo)
    return JaxConfig(env_id, dict(env_kwargs), ppo, eval_freq, episodes, str(file), stop, dict(section))
