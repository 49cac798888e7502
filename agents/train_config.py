"""What a training run is given: :class:`TrainConfig`, what trains (read from an rl-zoo3 YAML section by
:func:`pivot_gym.agents.config.load_train_config`, with the objects it builds from it), and
:class:`TrainSettings`, how one run of it goes (``pivot-gym train``'s options)."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pivot_gym.agents.algos import stacks_raw
from pivot_gym.agents.config_schema import SCHEDULE_KEYS, ConfigError, linear_schedule, parse_schedule
from pivot_gym.agents.stopping import STOP_CALLBACK, SuccessRule
from pivot_gym.agents.zoo import import_class

__all__ = ["DEFAULT_EVAL_FREQ", "EVAL_SEED_OFFSET", "MAX_EVAL_ENVS", "TrainConfig", "TrainSettings"]

# A run's evaluation env i is seeded seed + EVAL_SEED_OFFSET + i (apart from the training envs' seed + i); its
# evaluation episodes run side by side in one native vector env, at most MAX_EVAL_ENVS at a time.
EVAL_SEED_OFFSET = 10_000
MAX_EVAL_ENVS = 50
# Env steps between periodic evaluations of a run without an early stop (a run with one evaluates at the stop's
# steps only: a periodic evaluation beside the stop's adds about a sixth to the default command's time).
DEFAULT_EVAL_FREQ = 20_000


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
    # vec_env_wrapper: VecEnv wrappers under VecNormalize (one of config_schema.VEC_ENV_WRAPPERS), in order
    vec_env_wrapper: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    callback: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    frame_stack: int | None = None
    # residual: the controller the policy corrects (agents/residual.py), with the env's period and force limit
    residual: Any = None

    @property
    def stack_raw(self) -> bool:
        """Whether the frames are stacked under VecNormalize (see :func:`pivot_gym.agents.algos.stacks_raw`)."""
        return stacks_raw(self.algo, self.frame_stack, self.normalize is not None)

    def make_env_wrapper(self) -> Callable[[Any], Any] | None:
        """One callable applying every env_wrapper in order (SB3's make_vec_env wrapper_class), or None."""
        if not self.env_wrapper:
            return None
        wrappers = [(import_class(f"{self.source}: env_wrapper", n), kw) for n, kw in self.env_wrapper]

        def wrap(env: Any) -> Any:
            for cls, kwargs in wrappers:
                env = cls(env, **kwargs)
            return env

        return wrap

    def wrap_vec_env(self, venv: Any, evaluation: bool = False) -> Any:
        """``venv`` under every vec_env_wrapper in order (rl-zoo3 applies them after make_vec_env, before
        VecNormalize; so does `pivot-gym train`). ``evaluation``: the same stack, each wrapper built with
        ``active=False`` (training-only wrappers; SB3 syncs VecNormalize only through identical stacks).
        A wrapper that cannot be imported or built raises ConfigError naming it."""
        for name, kwargs in self.vec_env_wrapper:
            try:
                cls = import_class(f"{self.source}: vec_env_wrapper", name)
                venv = cls(venv, **{**kwargs, "active": False}) if evaluation else cls(venv, **kwargs)
            except Exception as exc:  # an import failure or the wrapper's own check of its kwargs
                raise ConfigError(
                    f"{self.source}: {self.env_id}.vec_env_wrapper: {type(exc).__name__}: {exc}"
                ) from None
        return venv

    def make_callbacks(self) -> list[Any]:
        """The zoo ``callback`` instances (each class built with its kwargs), but the early stop's
        (:data:`pivot_gym.agents.stopping.STOP_CALLBACK`): that one the run's own callbacks build, with the run's
        evaluation env (:func:`pivot_gym.agents.callbacks.make_callbacks`); here its settings are checked (a
        ValueError names the value and its limit)."""
        stops = [kw for n, kw in self.callback if n == STOP_CALLBACK]
        if len(stops) > 1:
            raise ValueError(f"{STOP_CALLBACK} is named {len(stops)} times: at most once")
        for kwargs in stops:
            SuccessRule.from_kwargs(kwargs)
        return [import_class(f"{self.source}: callback", n)(**kw) for n, kw in self.callback if n != STOP_CALLBACK]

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


@dataclass(frozen=True)
class TrainSettings:
    """How one training run goes, given its config: ``pivot-gym train``'s options (its defaults are these).

    ``out``: the run folder, empty or absent unless ``resume`` (continue it from its newest complete save) or
    ``overwrite`` (replace the run it holds). ``trust``: let ``resume`` load SB3's pickled files (loading a pickle
    runs code from it). ``timesteps``: env steps in all (None: the config's n_timesteps). ``eval_freq``
    and ``checkpoint_freq``: env steps between evaluations of ``eval_episodes`` episodes and between checkpoints
    (0: none); ``eval_freq`` None: :data:`DEFAULT_EVAL_FREQ`, or none where the config's early stop runs (its
    evaluations then write the ``best_*`` files). ``threads``: the torch and numba thread budget. ``verbose``:
    SB3's verbosity. ``vec_env``: one of :data:`pivot_gym.agents.stack.VEC_ENVS`. ``init_from``: a run or policy
    folder in the safe form whose weights and observation statistics a new run starts from.
    """

    out: Path
    seed: int = 0
    timesteps: int | None = None
    eval_freq: int | None = None
    eval_episodes: int = 10
    checkpoint_freq: int = 50_000
    progress_bar: bool = True
    threads: int = 1
    verbose: int = 0
    resume: bool = False
    overwrite: bool = False
    trust: bool = False
    vec_env: str = "auto"
    init_from: Path | None = None

    def __post_init__(self) -> None:  # paths given as strings are kept as Paths
        object.__setattr__(self, "out", Path(self.out))
        if self.init_from is not None:
            object.__setattr__(self, "init_from", Path(self.init_from))
