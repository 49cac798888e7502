"""Strict loading of rl-zoo3-format hyperparameter files.

One YAML file per algorithm, keyed by env id, as rl-zoo3 reads them, so
``python -m rl_zoo3.train --algo ppo --env PivotEnv-v0 --gym-packages pivot_gym
--conf-file configs/ppo.yml`` trains the same thing as ``pivot-gym train --algo ppo``.
Every key must be a zoo key we support or a keyword argument of the algorithm's constructor:
an unknown key raises, naming the key and the file (no ``**kwargs`` swallowing, no ``eval``).
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from pivot_gym.configs import CONFIG_DIR

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["ALGOS", "TrainConfig", "algo_class", "algo_name", "linear_schedule", "load_train_config"]

# Zoo keys that are not algorithm arguments and that `pivot-gym train` implements.
ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs"}
# Zoo keys that `pivot-gym train` does not implement (they would silently do nothing).
UNSUPPORTED_ZOO_KEYS = {
    "frame_stack",
    "env_wrapper",
    "vec_env_wrapper",
    "callback",
    "noise_type",
    "noise_std",
    "monitor_kwargs",
}


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The stable-baselines3 class for ``algo`` ("ppo" or "sac")."""
    import stable_baselines3 as sb3

    classes: dict[str, type[BaseAlgorithm]] = {"ppo": sb3.PPO, "sac": sb3.SAC}
    try:
        return classes[algo]
    except KeyError:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {ALGOS}") from None


ALGOS = ("ppo", "sac")


def algo_name(model: Any) -> str:
    """The name in ALGOS of an SB3 model's algorithm."""
    for algo in ALGOS:
        if isinstance(model, algo_class(algo)):
            return algo
    raise ValueError(f"{type(model).__name__} is not one of {ALGOS}")


def linear_schedule(initial: float):
    """rl-zoo3's ``lin_<value>``: decays linearly from ``initial`` to 0 over training."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


@dataclass
class TrainConfig:
    """One algorithm's settings for one env, split into zoo-level and algorithm arguments."""

    algo: str
    env_id: str
    n_envs: int
    n_timesteps: int
    policy: str
    normalize: dict[str, Any] | None  # VecNormalize kwargs, or None for no normalization
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def build_algo_kwargs(self) -> dict[str, Any]:
        """Constructor kwargs with zoo conventions resolved (``lin_3e-4`` schedules, lists->tuples)."""
        out: dict[str, Any] = {}
        for key, value in self.algo_kwargs.items():
            if key in ("learning_rate", "clip_range", "clip_range_vf") and isinstance(value, str):
                kind, _, number = value.partition("_")
                if kind != "lin":
                    raise ValueError(f"{self.source}: {key}={value!r}: only 'lin_<value>' schedules are supported")
                value = linear_schedule(float(number))
            if key == "train_freq" and isinstance(value, list):
                value = tuple(value)
            # SB3 mutates some of these (e.g. adds use_sde to policy_kwargs): hand it a copy.
            out[key] = copy.deepcopy(value)
        return out


def load_train_config(algo: str, path: str | Path | None = None, env_id: str = "PivotEnv-v0") -> TrainConfig:
    """Read ``configs/<algo>.yml`` (or ``path``) strictly; unknown keys raise ``ValueError``."""
    cls = algo_class(algo)
    file = Path(path) if path is not None else CONFIG_DIR / f"{algo}.yml"
    with open(file, encoding="utf-8") as fh:
        data = yaml.safe_load(fh) or {}
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(
            f"{file}: no section for env id {env_id!r} (found {list(data) if isinstance(data, dict) else data})"
        )
    section = dict(data[env_id])
    allowed = set(inspect.signature(cls).parameters) - {"env", "policy", "_init_setup_model"}
    for key in section:
        if key in UNSUPPORTED_ZOO_KEYS:
            raise ValueError(f"{file}: key {key!r} is an rl-zoo3 key that pivot-gym train does not implement")
        if key not in ZOO_KEYS and key not in allowed:
            raise ValueError(
                f"{file}: unknown key {key!r} for {algo.upper()} under {env_id!r} "
                f"(allowed: {sorted(ZOO_KEYS | allowed)})"
            )
    for key in ("n_timesteps", "policy"):
        if key not in section:
            raise ValueError(f"{file}: missing required key {key!r} under {env_id!r}")
    normalize = section.pop("normalize", False)
    if normalize is True:
        normalize_kwargs: dict[str, Any] | None = {}
    elif normalize is False or normalize is None:
        normalize_kwargs = None
    elif isinstance(normalize, dict):
        bad = set(normalize) - {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon"}
        if bad:
            raise ValueError(f"{file}: unknown normalize key(s) {sorted(bad)}")
        normalize_kwargs = dict(normalize)
    else:
        raise ValueError(f"{file}: normalize must be true/false or a mapping, got {normalize!r}")
    if normalize_kwargs is not None and "gamma" in section:
        normalize_kwargs["gamma"] = section["gamma"]  # as rl-zoo3 does
    return TrainConfig(
        algo=algo,
        env_id=env_id,
        n_envs=int(section.pop("n_envs", 1)),
        n_timesteps=int(float(section.pop("n_timesteps"))),
        policy=str(section.pop("policy")),
        normalize=normalize_kwargs,
        env_kwargs=dict(section.pop("env_kwargs", {}) or {}),
        algo_kwargs=section,
        source=str(file),
    )
