"""Strict loading of rl-zoo3-format hyperparameter files.

One YAML file per algorithm, keyed by env id, as rl-zoo3 reads them, so
``python -m rl_zoo3.train --algo ppo --env PivotEnv-v0 --gym-packages pivot_gym
--conf-file configs/ppo.yml`` trains the same thing as ``pivot-gym train --algo ppo``.
Every key must be a zoo key we support or a keyword argument of the algorithm's constructor that
a YAML file can set; values are checked against the constructor's type annotations and ranges,
and the whole configuration is tried on one env before anything trains. An error names the file,
the key and the value (:class:`ConfigError`).
"""

from __future__ import annotations

import copy
import inspect
import math
import re
import sys
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from pivot_gym.agents.zoo import import_class, parse_class_specs
from pivot_gym.configs import CONFIG_DIR

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = [
    "ALGOS",
    "ConfigError",
    "TrainConfig",
    "algo_class",
    "algo_name",
    "linear_schedule",
    "load_train_config",
    "load_yaml",
    "residual_spec",
]

ALGOS = ("ppo", "sac")
# The algorithms with a replay buffer (see TrainConfig.stack_raw).
OFF_POLICY = ("sac",)
# Zoo keys that are not algorithm arguments and that `pivot-gym train` implements.
ZOO_KEYS = {
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "env_kwargs",
    "env_wrapper",
    "vec_env_wrapper",
    "callback",
    "frame_stack",
}
# The VecEnv wrappers `pivot-gym train` applies from vec_env_wrapper (below VecNormalize, as rl-zoo3 does); the
# rest of its VecEnv stack is fixed (VecNormalize, then frame_stack). Training-only: each takes active=False, how
# the evaluation env carries it.
VEC_ENV_WRAPPERS = ("pivot_gym.agents.stagger.StaggeredStart",)
# pivot-gym's own keys (rl_zoo3.train does not know them): residual = a policy correcting a scripted controller.
PIVOT_KEYS = {"residual"}
# Zoo keys that `pivot-gym train` does not implement (they would silently do nothing), with the reason.
UNSUPPORTED_ZOO_KEYS = {
    "noise_type": "action noise is for TD3/DDPG; SAC explores through its entropy term",
    "noise_std": "action noise is for TD3/DDPG; SAC explores through its entropy term",
    "monitor_kwargs": "no Monitor files are written (episode statistics go to tensorboard)",
}
MAX_FRAME_STACK = 64
# Constructor arguments that `pivot-gym train` sets itself, with where to set them instead.
SET_BY_TRAIN = {
    "env": "the env id is the YAML section / --env",
    "policy": "use the zoo key 'policy'",
    "seed": "use --seed",
    "device": "training runs on the CPU",
    "tensorboard_log": "logs go to <run>/tb",
    "verbose": "use --verbose",
    "_init_setup_model": "internal to stable-baselines3",
}
# Arguments that take a Python object no YAML file can spell.
NOT_FROM_YAML = {"replay_buffer_class", "replay_buffer_kwargs", "rollout_buffer_class", "rollout_buffer_kwargs"}
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
MAX_ENVS = 256  # more training envs than this on a workstation is a typo, not a plan
NORMALIZE_KEYS = {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon"}


class ConfigError(ValueError):
    """A training configuration that cannot work; the message names the file, key and value."""


class _Yaml12Loader(yaml.SafeLoader):
    """SafeLoader that reads floats as YAML 1.2 does: ``1e-3`` is a number, not the string "1e-3"."""


_Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+][0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def load_yaml(path: Path) -> Any:
    """A YAML file with YAML 1.2 number spellings; a syntax error names the file."""
    try:
        with open(path, encoding="utf-8") as fh:
            return yaml.load(fh, Loader=_Yaml12Loader)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The stable-baselines3 class for ``algo`` ("ppo" or "sac")."""
    import stable_baselines3 as sb3

    classes: dict[str, type[BaseAlgorithm]] = {"ppo": sb3.PPO, "sac": sb3.SAC}
    try:
        return classes[algo]
    except KeyError:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {ALGOS}") from None


def algo_name(model: Any) -> str:
    """The name in ALGOS of an SB3 model's algorithm."""
    for algo in ALGOS:
        if isinstance(model, algo_class(algo)):
            return algo
    raise ValueError(f"{type(model).__name__} is not one of {ALGOS}")


def linear_schedule(initial: float) -> Callable[[float], float]:
    """rl-zoo3's ``lin_<value>``: decays linearly from ``initial`` to 0 over training."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def parse_schedule(where: str, value: object) -> float | str:
    """A number, or ``lin_<positive number>`` exactly (``lin_1e-3_5`` and ``exp_1e-3`` are errors)."""
    if isinstance(value, bool):
        raise ConfigError(f"{where}: expected a number or 'lin_<number>', got {value!r}")
    if isinstance(value, (int, float)):
        if not math.isfinite(value) or value < 0:
            raise ConfigError(f"{where}: must be a finite number >= 0, got {value!r}")
        return float(value)
    if isinstance(value, str):
        match = re.fullmatch(r"lin_([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)", value)
        if match and math.isfinite(float(match.group(1))) and float(match.group(1)) > 0:
            return value
    raise ConfigError(f"{where}: expected a number or 'lin_<positive number>', got {value!r}")


def _conforms(value: object, hint: Any) -> bool:
    """Whether a YAML value fits a constructor annotation (the subset SB3 uses)."""
    if hint is Any or hint is inspect.Parameter.empty:
        return True
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_conforms(value, arg) for arg in typing.get_args(hint))
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is dict or hint is dict:
        return isinstance(value, dict)
    if origin in (tuple, list) or hint in (tuple, list):
        args = [a for a in typing.get_args(hint) if a is not Ellipsis]
        if not isinstance(value, (list, tuple)):
            return False
        if origin is tuple and args and len(args) == len(value) and Ellipsis not in typing.get_args(hint):
            return all(_conforms(v, a) for v, a in zip(value, args, strict=True))
        return not args or all(_conforms(v, args[0]) for v in value)
    if typing.get_origin(hint) is typing.Literal:
        return value in typing.get_args(hint)
    return False  # a callable, a class, a module...: nothing a YAML value can be


_POSITIVE_INT = {"n_steps", "batch_size", "n_epochs", "buffer_size", "gradient_steps", "learning_starts"}
_UNIT_INTERVAL = {"gamma", "gae_lambda", "tau"}
_NONNEGATIVE = {"ent_coef", "vf_coef", "max_grad_norm", "target_kl"}


def _check_range(where: str, key: str, value: object) -> None:
    if key in _POSITIVE_INT and isinstance(value, int) and value < (0 if key == "learning_starts" else 1):
        raise ConfigError(f"{where}: must be >= {0 if key == 'learning_starts' else 1}, got {value!r}")
    if key in _UNIT_INTERVAL and isinstance(value, (int, float)) and not 0 <= value <= 1:
        raise ConfigError(f"{where}: must lie in [0, 1], got {value!r}")
    number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None
    if key in _NONNEGATIVE and number is not None and (not math.isfinite(number) or number < 0):
        raise ConfigError(f"{where}: must be a finite number >= 0, got {value!r}")


def stacks_raw(algo: str, frame_stack: int | None, normalized: bool) -> bool:
    """Whether ``pivot-gym train`` stacks the frames under VecNormalize (raw frames, normalized together) rather
    than over it (rl-zoo3's order). Off-policy algorithms need the first: their replay buffer stores
    VecNormalize's original observations, which over an unstacked env hold one frame where the buffer expects
    k (SB3 issue #693)."""
    return frame_stack is not None and normalized and algo in OFF_POLICY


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
    # rl-zoo3 keys: gymnasium wrappers of each env and extra callbacks as (dotted class name, kwargs), in order;
    # frame_stack: VecFrameStack's n_stack (None: no stacking)
    env_wrapper: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    # vec_env_wrapper: VecEnv wrappers under VecNormalize (one of VEC_ENV_WRAPPERS), in order
    vec_env_wrapper: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    callback: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    frame_stack: int | None = None
    # residual: the controller the policy corrects (agents/residual.py), with the env's period and force limit
    residual: Any = None

    @property
    def stack_raw(self) -> bool:
        """Whether the frames are stacked under VecNormalize (see :func:`stacks_raw`)."""
        return stacks_raw(self.algo, self.frame_stack, self.normalize is not None)

    def make_env_wrapper(self) -> Callable[[Any], Any] | None:
        """One callable applying every env_wrapper in order (SB3's make_vec_env wrapper_class), or None."""
        if not self.env_wrapper:
            return None
        from pivot_gym.agents.zoo import import_class

        wrappers = [(import_class(f"{self.source}: env_wrapper", n), kw) for n, kw in self.env_wrapper]

        def wrap(env: Any) -> Any:
            for cls, kwargs in wrappers:
                env = cls(env, **kwargs)
            return env

        return wrap

    def wrap_vec_env(self, venv: Any, evaluation: bool = False) -> Any:
        """``venv`` under every vec_env_wrapper in order (rl-zoo3 applies them after make_vec_env, before
        VecNormalize; so does `pivot-gym train`). ``evaluation``: the same stack, each wrapper built with
        ``active=False`` (training-only wrappers; SB3 syncs VecNormalize only through identical stacks)."""
        from pivot_gym.agents.zoo import import_class

        for name, kwargs in self.vec_env_wrapper:
            cls = import_class(f"{self.source}: vec_env_wrapper", name)
            venv = cls(venv, **{**kwargs, "active": False}) if evaluation else cls(venv, **kwargs)
        return venv

    def make_callbacks(self) -> list[Any]:
        """The zoo ``callback`` instances (each class built with its kwargs)."""
        from pivot_gym.agents.zoo import import_class

        return [import_class(f"{self.source}: callback", n)(**kw) for n, kw in self.callback]

    def build_algo_kwargs(self) -> dict[str, Any]:
        """Constructor kwargs with zoo conventions resolved (``lin_3e-4`` schedules, lists->tuples)."""
        out: dict[str, Any] = {}
        for key, value in self.algo_kwargs.items():
            if key in SCHEDULE_KEYS:
                value = parse_schedule(f"{self.source}: {key}", value)
                if isinstance(value, str):
                    value = linear_schedule(float(value[len("lin_") :]))
            if key == "train_freq" and isinstance(value, list):
                value = tuple(value)
            # SB3 mutates some of these (e.g. adds use_sde to policy_kwargs): hand it a copy.
            out[key] = copy.deepcopy(value)
        return out


def _whole_number(where: str, value: object, low: int, high: int | None = None) -> int:
    ok = isinstance(value, int) or (isinstance(value, float) and math.isfinite(value) and value.is_integer())
    if isinstance(value, bool) or not ok:
        raise ConfigError(f"{where}: expected a whole number, got {value!r}")
    number = int(value)  # type: ignore[call-overload]
    if number < low or (high is not None and number > high):
        span = f"between {low} and {high}" if high is not None else f">= {low}"
        raise ConfigError(f"{where}: must be {span}, got {value!r}")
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
                raise ConfigError(f"{where}.{key}: expected {'true/false' if want_bool else 'a number'}, got {value!r}")
            if not want_bool and (not math.isfinite(value) or value <= 0):
                raise ConfigError(f"{where}.{key}: must be a finite number > 0, got {value!r}")
        kwargs = dict(normalize)
    else:
        raise ConfigError(f"{where}: must be true/false or a mapping, got {normalize!r}")
    if gamma is not None:
        kwargs["gamma"] = gamma  # as rl-zoo3 does
    return kwargs


def _annotations(cls: type) -> dict[str, Any]:
    """Constructor annotations; a forward reference that does not resolve (a type-checking-only
    import in SB3) stays Any, which the trial construction in :func:`try_config` then covers."""
    init = vars(cls).get("__init__") or next(vars(c)["__init__"] for c in cls.__mro__ if "__init__" in vars(c))
    module = sys.modules[init.__module__]
    out: dict[str, Any] = {}
    for name, param in inspect.signature(init).parameters.items():
        ann = param.annotation
        if isinstance(ann, str):
            try:
                ann = eval(ann, vars(module))
            except Exception:
                ann = Any
        out[name] = ann
    return out


def check_algo_kwargs(algo: str, kwargs: Mapping[str, Any], where: str) -> None:
    """Every key a constructor argument that a file may set, every value of the annotated type and
    in range; raises ConfigError naming ``where``, the key and the value."""
    cls = algo_class(algo)
    hints = _annotations(cls)
    allowed = set(inspect.signature(cls).parameters) - set(SET_BY_TRAIN) - NOT_FROM_YAML
    for key, value in kwargs.items():
        at = f"{where}.{key}"
        if key in UNSUPPORTED_ZOO_KEYS:
            raise ConfigError(
                f"{at}: an rl-zoo3 key that pivot-gym train does not implement ({UNSUPPORTED_ZOO_KEYS[key]})"
            )
        if key in SET_BY_TRAIN:
            raise ConfigError(f"{at}: set by pivot-gym train, not by the config ({SET_BY_TRAIN[key]})")
        if key in NOT_FROM_YAML:
            raise ConfigError(f"{at}: takes a Python object that a YAML file cannot give")
        if key not in allowed:
            raise ConfigError(f"{at}: unknown key for {algo.upper()} (allowed: {sorted(ZOO_KEYS | allowed)})")
        at = f"{at} = {value!r}"
        if key in SCHEDULE_KEYS:
            parse_schedule(at, value)
        elif not _conforms(value, hints.get(key, Any)):
            raise ConfigError(f"{at}: expected {hints.get(key)}")
        _check_range(at, key, value)


def load_train_config(algo: str, path: str | Path | None = None, env_id: str = "PivotEnv-v0") -> TrainConfig:
    """Read ``configs/<algo>.yml`` (or ``path``) strictly and check it completely (see module doc)."""
    cls = algo_class(algo)
    file = Path(path) if path is not None else CONFIG_DIR / f"{algo}.yml"
    if not file.is_file():
        raise ConfigError(f"no config file {file}")
    data = load_yaml(file)
    if not isinstance(data, dict) or env_id not in data:
        found = list(data) if isinstance(data, dict) else data
        raise ConfigError(f"{file}: no section for env id {env_id!r} (found {found!r})")
    if not isinstance(data[env_id], dict):
        raise ConfigError(f"{file}: section {env_id!r} must be a mapping of keys, got {data[env_id]!r}")
    section = dict(data[env_id])
    for key in ("n_timesteps", "policy"):
        if key not in section:
            raise ConfigError(f"{file}: missing required key {key!r} under {env_id!r}")
    zoo = {key: section.pop(key) for key in list(section) if key in ZOO_KEYS | PIVOT_KEYS}
    check_algo_kwargs(algo, section, f"{file}: {env_id}")
    section.update(zoo)
    policy = section.pop("policy")
    if not isinstance(policy, str) or policy not in cls.policy_aliases:
        raise ConfigError(f"{file}: {env_id}.policy = {policy!r}: choose one of {sorted(cls.policy_aliases)}")
    env_kwargs = section.pop("env_kwargs", None) or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{file}: {env_id}.env_kwargs must be a mapping, got {env_kwargs!r}")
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
        n_timesteps=_whole_number(f"{file}: {env_id}.n_timesteps", section.pop("n_timesteps"), 1),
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
    import gymnasium as gym

    import pivot_gym  # noqa: F401  (registers the env ids)
    from pivot_gym.agents.residual import CONFIG_KEYS, ResidualSpec

    if not isinstance(value, dict) or set(value) - set(CONFIG_KEYS):
        raise ConfigError(f"{where}: expected a mapping with keys {', '.join(CONFIG_KEYS)}; got {value!r}")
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
    """Build the env once and the algorithm on it (no training): every key must work."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    import pivot_gym  # noqa: F401  (registers PivotEnv-v0)

    try:
        env = gym.make(cfg.env_id, **cfg.env_kwargs)
    except (TypeError, ValueError, gym.error.Error) as exc:
        raise ConfigError(f"{cfg.source}: {cfg.env_id}.env_kwargs: {exc}") from None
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

    def make() -> Any:
        one = gym.make(cfg.env_id, **cfg.env_kwargs)
        return wrap(one) if wrap is not None else one

    try:
        first = wrap(env) if wrap is not None else env
    except Exception as exc:  # a wrapper's own check of its kwargs
        raise ConfigError(f"{cfg.source}: {cfg.env_id}.env_wrapper: {type(exc).__name__}: {exc}") from None
    # n_envs envs, as training will have: SB3 sizes its buffers (and checks batch sizes) by them.
    venv: Any = DummyVecEnv([lambda: first] + [make] * (cfg.n_envs - 1))
    try:
        venv = cfg.wrap_vec_env(venv)
    except Exception as exc:  # an import failure or the wrapper's own check of its kwargs
        venv.close()
        raise ConfigError(f"{cfg.source}: {cfg.env_id}.vec_env_wrapper: {type(exc).__name__}: {exc}") from None
    if cfg.residual is not None:
        from pivot_gym.agents.residual import ResidualVecEnv

        venv = ResidualVecEnv(venv, cfg.residual)
    if cfg.frame_stack is not None:  # the model's input shape is the same in either stacking order
        from stable_baselines3.common.vec_env import VecFrameStack

        venv = VecFrameStack(venv, cfg.frame_stack)
    try:
        algo_class(cfg.algo)(cfg.policy, venv, device="cpu", **cfg.build_algo_kwargs())
    except ConfigError:
        raise
    except (TypeError, ValueError, AssertionError) as exc:
        raise ConfigError(f"{cfg.source}: {cfg.env_id}: stable-baselines3 rejects the settings: {exc}") from None
    finally:
        venv.close()
