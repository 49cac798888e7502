"""Strict loading of rl-zoo3-format hyperparameter files.

One YAML file per algorithm, keyed by env id, as rl-zoo3 reads them, so
``python -m rl_zoo3.train --algo ppo --env PivotEnv-v0 --gym-packages pivot_gym
--conf-file configs/ppo.yml`` trains the same thing as ``pivot-gym train --algo ppo``.
Every key must be a zoo key we support or a keyword argument of the algorithm's constructor that
a YAML file can set; values are checked against the constructor's type annotations and ranges,
and the whole configuration is tried on one env before anything trains. An error names the file,
the key and the value (:class:`ConfigError`).

The keys and the checks of the algorithm's arguments are in :mod:`pivot_gym.agents.config_schema`, the YAML
reader in :mod:`pivot_gym.agents.config_yaml`, the loaded result (:class:`TrainConfig`) in
:mod:`pivot_gym.agents.train_config`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym

from pivot_gym.agents.algos import algo_class
from pivot_gym.agents.config_schema import (
    MAX_BUFFER_ROWS,
    MAX_ENVS,
    MAX_FRAME_STACK,
    MAX_TIMESTEPS,
    NORMALIZE_KEYS,
    PIVOT_KEYS,
    VEC_ENV_WRAPPERS,
    ZOO_KEYS,
    ConfigError,
    check_algo_kwargs,
)
from pivot_gym.agents.config_yaml import load_section
from pivot_gym.agents.stack import build_vec_stack
from pivot_gym.agents.train_config import TrainConfig
from pivot_gym.agents.zoo import import_class, parse_class_specs
from pivot_gym.configs import CONFIG_DIR
from pivot_gym.strict_yaml import brief

# ConfigError and TrainConfig are what load_train_config raises and returns.
__all__ = ["ConfigError", "TrainConfig", "load_train_config", "residual_spec", "try_config"]


def _whole_number(where: str, value: object, low: int, high: int | None = None) -> int:
    ok = isinstance(value, int) or (isinstance(value, float) and math.isfinite(value) and value.is_integer())
    if isinstance(value, bool) or not ok:
        raise ConfigError(f"{where}: expected a whole number, got {brief(value)}")
    number = int(value)  # type: ignore[call-overload]
    if number < low or (high is not None and number > high):
        span = f"between {low} and {high}" if high is not None else f">= {low}"
        raise ConfigError(f"{where}: must be {span}, got {brief(value)}")
    return number


def _timesteps(where: str, value: object) -> int:
    number = _whole_number(where, value, 1)
    if number > MAX_TIMESTEPS:
        raise ConfigError(f"{where}: must be at most {MAX_TIMESTEPS} (MAX_TIMESTEPS), got {brief(value)}")
    return number


def _normalize_kwargs(where: str, normalize: object, gamma: object) -> dict[str, Any] | None:
    if normalize is True:
        kwargs: dict[str, Any] = {}
    elif normalize is False or normalize is None:
        return None
    elif isinstance(normalize, dict):
        bad = set(normalize) - NORMALIZE_KEYS
        if bad:
            raise ConfigError(f"{where}: unknown key(s) {sorted(bad)} (allowed: {sorted(NORMALIZE_KEYS)})")
        for key, value in normalize.items():
            want_bool = key in ("norm_obs", "norm_reward")
            if want_bool != isinstance(value, bool) or not (want_bool or isinstance(value, (int, float))):
                raise ConfigError(
                    f"{where}.{key}: expected {'true/false' if want_bool else 'a number'}, got {brief(value)}"
                )
            if not want_bool and (not math.isfinite(value) or value <= 0):
                raise ConfigError(f"{where}.{key}: must be a finite number > 0, got {brief(value)}")
        kwargs = dict(normalize)
    else:
        raise ConfigError(f"{where}: must be true/false or a mapping, got {brief(normalize)}")
    if gamma is not None:
        kwargs["gamma"] = gamma  # as rl-zoo3 does
    return kwargs


def load_train_config(algo: str, path: str | Path | None = None, env_id: str = "PivotEnv-v0") -> TrainConfig:
    """Read ``configs/<algo>.yml`` (or ``path``) strictly and check it completely (see module doc)."""
    cls = algo_class(algo)
    file = Path(path) if path is not None else CONFIG_DIR / f"{algo}.yml"
    section = dict(load_section(file, env_id))
    for key in ("n_timesteps", "policy"):
        if key not in section:
            raise ConfigError(f"{file}: missing required key {key!r} under {env_id!r}")
    zoo = {key: section.pop(key) for key in list(section) if key in ZOO_KEYS | PIVOT_KEYS}
    check_algo_kwargs(algo, section, f"{file}: {env_id}")
    section.update(zoo)
    policy = section.pop("policy")
    if not isinstance(policy, str) or policy not in cls.policy_aliases:
        raise ConfigError(f"{file}: {env_id}.policy = {brief(policy)}: choose one of {sorted(cls.policy_aliases)}")
    env_kwargs = section.pop("env_kwargs", None) or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{file}: {env_id}.env_kwargs must be a mapping, got {brief(env_kwargs)}")
    normalize = _normalize_kwargs(f"{file}: {env_id}.normalize", section.pop("normalize", False), section.get("gamma"))
    zoo_classes = {}
    for key in ("env_wrapper", "vec_env_wrapper", "callback"):
        try:
            zoo_classes[key] = parse_class_specs(f"{file}: {env_id}.{key}", section.pop(key, None) or [])
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    for name, _ in zoo_classes["vec_env_wrapper"]:
        if name not in VEC_ENV_WRAPPERS:
            raise ConfigError(
                f"{file}: {env_id}.vec_env_wrapper {name!r}: pivot-gym train's VecEnv stack is fixed (VecNormalize, "
                f"then frame_stack); the vec_env_wrappers it applies are {list(VEC_ENV_WRAPPERS)} "
                "(use env_wrapper, or rl_zoo3.train for others)"
            )
    frame_stack = section.pop("frame_stack", None)
    if frame_stack is not None and frame_stack is not False:
        frame_stack = _whole_number(f"{file}: {env_id}.frame_stack", frame_stack, 1, MAX_FRAME_STACK)
    else:
        frame_stack = None
    residual = residual_spec(f"{file}: {env_id}.residual", section.pop("residual", None), env_id, env_kwargs)
    if residual is not None and zoo_classes["env_wrapper"]:
        raise ConfigError(f"{file}: {env_id}.residual does not combine with env_wrapper")
    cfg = TrainConfig(
        algo=algo,
        env_id=env_id,
        n_envs=_whole_number(f"{file}: {env_id}.n_envs", section.pop("n_envs", 1), 1, MAX_ENVS),
        n_timesteps=_timesteps(f"{file}: {env_id}.n_timesteps", section.pop("n_timesteps")),
        policy=policy,
        normalize=normalize,
        env_kwargs=dict(env_kwargs),
        algo_kwargs=section,
        source=str(file),
        env_wrapper=zoo_classes["env_wrapper"],
        vec_env_wrapper=zoo_classes["vec_env_wrapper"],
        callback=zoo_classes["callback"],
        frame_stack=frame_stack,
        residual=residual,
    )
    try_config(cfg)
    return cfg


def residual_spec(where: str, value: Any, env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """The residual spec of a config (None without the key), with the env's control period and force limit:
    derived from ``env_kwargs``, so it must be derived again wherever they change (a sweep's trial)."""
    if value is None or value is False:
        return None
    from pivot_gym.agents.residual import CONFIG_KEYS, ResidualSpec

    if not isinstance(value, dict) or set(value) - set(CONFIG_KEYS):
        raise ConfigError(f"{where}: expected a mapping with keys {', '.join(CONFIG_KEYS)}; got {brief(value)}")
    try:
        config = getattr(gym.make(env_id, **env_kwargs).unwrapped, "config", None)
    except (TypeError, ValueError, gym.error.Error) as exc:
        raise ConfigError(f"{where}: env_kwargs: {exc}") from None
    if config is None:
        raise ConfigError(f"{where}: {env_id!r} is not a pivot-gym env (the controller needs its settings)")
    if not config.normalized_action:
        raise ConfigError(f"{where}: needs the normalized action (normalized_action=True)")
    try:
        return ResidualSpec.from_mapping(
            where, {**value, "control_period": config.control_period, "force_limit": config.force_limit}
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def try_config(cfg: TrainConfig) -> None:
    """Build the env once and the algorithm on it (no training): every key must work. The VecEnv stack is the
    training one (:func:`pivot_gym.agents.stack.build_vec_stack`) over ``n_envs`` SB3 DummyVecEnv envs, without
    VecNormalize (it changes no shape or setting the algorithm checks)."""
    try:
        env = gym.make(cfg.env_id, **cfg.env_kwargs)
    except (TypeError, ValueError, gym.error.Error) as exc:
        raise ConfigError(f"{cfg.source}: {cfg.env_id}.env_kwargs: {exc}") from None
    try:
        try:
            wrap = cfg.make_env_wrapper()
            for name, _ in cfg.callback:  # importable and callable now; built per run by make_callbacks
                import_class(f"{cfg.source}: {cfg.env_id}.callback", name)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        try:
            cfg.make_callbacks()  # a callback's own check of its kwargs (built again per run)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{cfg.source}: {cfg.env_id}.callback: {type(exc).__name__}: {exc}") from None
        try:
            env = wrap(env) if wrap is not None else env
        except Exception as exc:  # a wrapper's own check of its kwargs
            raise ConfigError(f"{cfg.source}: {cfg.env_id}.env_wrapper: {type(exc).__name__}: {exc}") from None
    finally:
        env.close()
    rows = int(cfg.algo_kwargs.get("n_steps", 2048 if cfg.algo == "ppo" else 1)) * cfg.n_envs
    if cfg.algo == "ppo" and rows > MAX_BUFFER_ROWS:
        raise ConfigError(
            f"{cfg.source}: {cfg.env_id}: n_steps x n_envs = {rows:,} transitions per rollout, over the limit of "
            f"{MAX_BUFFER_ROWS:,} (MAX_BUFFER_ROWS)"
        )
    # n_envs envs, as training will have: SB3 sizes its buffers (and checks batch sizes) by them.
    venv = build_vec_stack(cfg, "dummy", cfg.n_envs, None).env
    try:
        algo_class(cfg.algo)(cfg.policy, venv, device="cpu", **cfg.build_algo_kwargs())
    except ConfigError:
        raise
    except (TypeError, ValueError, AssertionError, RuntimeError, MemoryError) as exc:  # RuntimeError: torch's
        detail = f"{type(exc).__name__}: {exc}" if isinstance(exc, (RuntimeError, MemoryError)) else str(exc)
        raise ConfigError(f"{cfg.source}: {cfg.env_id}: stable-baselines3 rejects the settings: {detail}") from None
    finally:
        venv.close()
