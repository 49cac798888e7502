"""``pivot-gym train``: PPO or SAC (stable-baselines3) on PivotEnv-v0.

Vectorized training envs, VecNormalize statistics saved with the model, periodic evaluation with
success rate, tensorboard logs, a progress bar and atomic checkpoints. The run folder is never
clobbered (``--resume --trust`` continues it from its newest complete save, ``--overwrite`` replaces a run's
files) and holds one training at a time; SIGINT (Ctrl-C) and SIGTERM (``timeout``, schedulers, preemption) save
the current model before exiting with 130 / 143. ``--backend jax`` trains PPO with the JAX env inside the jitted
loop instead, several seeds in one call (:mod:`pivot_gym.agents.jax_cli`).

From Python: ``train(load_train_config("ppo"), TrainSettings(out=Path("runs/ppo")))``; :class:`TrainSettings`
holds the command line's options. The run is checked and its folder opened by :mod:`pivot_gym.agents.run_start`,
the VecEnv stack built by :mod:`pivot_gym.agents.stack`, the callbacks by :mod:`pivot_gym.agents.callbacks`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pivot_gym.agents.algos import ALGOS, algo_class
from pivot_gym.agents.config import ConfigError, load_train_config
from pivot_gym.agents.init_from import start_from
from pivot_gym.agents.policy_files import INFO_FILE, MODEL_FILE, NORM_FILE, REPLAY_BUFFER_FILE
from pivot_gym.agents.recipes import DEFAULT_RECIPE, RECIPES, Recipe, recipe_config
from pivot_gym.agents.run_folder import RunFolderError, newest_save
from pivot_gym.agents.run_start import SEEDS, RunPlan, command_line, opened_run
from pivot_gym.agents.saving import save_artifacts
from pivot_gym.agents.stack import VEC_ENVS, VecStack, build_vec_stack, env_record
from pivot_gym.agents.stopping import TrainingStopped, signals_deferred, stop_on_sigterm, stopped_at_success
from pivot_gym.agents.train_config import DEFAULT_EVAL_FREQ, TrainConfig, TrainSettings
from pivot_gym.argparsing import HelpFormatter
from pivot_gym.io import atomic_write, write_json
from pivot_gym.openmp import sleep_idle_openmp_threads

# TrainConfig and TrainSettings are what train takes.
__all__ = ["TrainConfig", "TrainSettings", "main", "train"]


def _relative(path: str) -> str:
    """``path`` relative to the working directory when it lies below it (portable run records)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return path


def _set_threads(threads: int) -> dict[str, int]:
    """One thread budget for the whole loop: SB3 alternates env steps and updates, never both at once, so torch
    (its intra-op pool, which also drives its BLAS) and numba each get ``threads``. The env's steps run serially
    unless the env is built with ``num_threads`` > 1; numba's pool is capped so that no kernel can oversubscribe."""
    import numba
    import torch

    torch.set_num_threads(threads)
    numba_threads = min(threads, int(vars(numba.config)["NUMBA_NUM_THREADS"]))  # the pool size numba started with
    numba.set_num_threads(numba_threads)
    return {"torch_threads": threads, "numba_threads": numba_threads}


def _build_model(cfg: TrainConfig, settings: TrainSettings, run: RunPlan) -> tuple[Any, VecStack]:
    """The model on its training envs: new (from ``run.init``'s policy where given), or the latest save's."""
    algo_cls = algo_class(cfg.algo)
    tb = str(settings.out / "tb")
    if run.save is None:
        stack = build_vec_stack(cfg, run.vec_env, cfg.n_envs, settings.seed, normalize=cfg.normalize)
        model = algo_cls(
            cfg.policy,
            stack.env,
            seed=settings.seed,
            device="cpu",
            verbose=settings.verbose,
            tensorboard_log=tb,
            **cfg.build_algo_kwargs(),
        )
        if run.init is not None:
            start_from(model, stack.vec_normalize, run.init)
        return model, stack
    # Only the files the save's manifest lists (and so checked): --trust was given for those.
    statistics = run.save.folder / NORM_FILE if NORM_FILE in run.save.files else None
    stack = build_vec_stack(cfg, run.vec_env, cfg.n_envs, settings.seed, statistics=statistics)
    # SB3's loader restores the weights, the optimizer state and num_timesteps; the schedules
    # continue from the restored step because learn() keeps the step counter.
    model = algo_cls.load(
        run.save.folder / MODEL_FILE, env=stack.env, device="cpu", tensorboard_log=tb, verbose=settings.verbose
    )
    model.set_random_seed((settings.seed + model.num_timesteps) % SEEDS)
    if hasattr(model, "load_replay_buffer") and REPLAY_BUFFER_FILE in run.save.files:
        model.load_replay_buffer(run.save.folder / REPLAY_BUFFER_FILE)
    return model, stack


def _train_info(cfg: TrainConfig, settings: TrainSettings, run: RunPlan, threads: dict[str, int]) -> dict[str, Any]:
    """The run's train_info before training: what it trains, how, with which software (``threads``: the
    thread counts set), and the segments of the runs it continues."""
    import stable_baselines3 as sb3
    import torch

    return {
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "seed": settings.seed,
        "timesteps_requested": run.total,
        "config_file": _relative(cfg.source),
        "n_envs": cfg.n_envs,
        "vec_env": run.vec_env,
        "env_kwargs": cfg.env_kwargs,
        "algo_kwargs": dict(cfg.algo_kwargs),
        "normalize": cfg.normalize,
        **({"vec_env_wrapper": [[n, kw] for n, kw in cfg.vec_env_wrapper]} if cfg.vec_env_wrapper else {}),
        "run_config": run.record,
        **({"init_from": run.init.record} if run.init is not None else {}),
        "command": command_line(),
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            **threads,
        },
        "machine": platform.machine(),
        "segments": [*(run.previous or {}).get("segments", [])],
    }


def _finish(model: Any, stack: VecStack, cfg: TrainConfig, out: Path, info: dict[str, Any], segment: dict) -> None:
    """Record the segment just run (``segment``: from_step, to_step, status, wall_s) in ``info``, write it, save
    the model (and for a stopped off-policy run its replay buffer, listed in the manifest), close the envs."""
    info["segments"].append(segment)
    info.update(status=segment["status"], timesteps_done=segment["to_step"], wall_time_s=segment["wall_s"])
    write_json(out / INFO_FILE, info)
    buffer: tuple[Path, ...] = ()
    if segment["status"] in ("interrupted", "terminated") and hasattr(model, "save_replay_buffer"):
        buffer = (atomic_write(out / REPLAY_BUFFER_FILE, model.save_replay_buffer),)
    save_artifacts(model, out, stack.vec_normalize, env=env_record(cfg), also=buffer)
    if not buffer:  # a buffer an earlier stop saved belongs to an older save
        (out / REPLAY_BUFFER_FILE).unlink(missing_ok=True)
    stack.env.close()


def train(cfg: TrainConfig, settings: TrainSettings, *, extra_callbacks: Sequence[Any] = ()) -> dict[str, Any]:
    """Train ``cfg`` into ``settings.out`` and return the run's train_info (also written as JSON).

    The folder must be empty or absent unless ``settings.resume`` (continue from its newest complete save: model
    with optimizer state, VecNormalize statistics, step counter, the same tensorboard run, SAC's replay buffer when
    the stop saved one; SB3's pickles, so only with ``settings.trust``) or ``settings.overwrite`` (replace a run's
    files; a folder holding anything else is refused). One training at a time holds the folder
    (:mod:`pivot_gym.agents.run_lock`). Raises RunFolderError when the folder cannot be used, ConfigError when the
    settings do not fit the config (both before anything is written), and TrainingStopped / KeyboardInterrupt
    never: a stop is a status. ``settings.init_from`` (a run or policy folder in the safe form, e.g.
    ``agents/pretrained/ppo``) starts a new run from that policy's weights and observation statistics instead of a
    random network (:mod:`pivot_gym.agents.init_from`). ``extra_callbacks`` run after the run's own and the
    config's.
    """
    with opened_run(cfg, settings) as run:
        return _train(cfg, settings, run, extra_callbacks)


def _train(cfg: TrainConfig, settings: TrainSettings, run: RunPlan, extra_callbacks: Sequence[Any]) -> dict[str, Any]:
    """Build the model and its envs for ``run``, train, and save at the end however training ends."""
    from pivot_gym.agents.callbacks import make_callbacks  # loads SB3 and torch: only once a run starts

    thread_counts = _set_threads(settings.threads)
    model, stack = _build_model(cfg, settings, run)
    info = _train_info(cfg, settings, run, thread_counts)
    start_steps = int(model.num_timesteps)
    callbacks = make_callbacks(cfg, settings, run.vec_env, stack.vec_normalize, info)
    callbacks += cfg.make_callbacks() + list(extra_callbacks)
    start = time.perf_counter()
    status = "completed"
    try:
        with stop_on_sigterm():
            if run.total > model.num_timesteps and not stopped_at_success(run.previous, settings.timesteps, info):
                model.learn(
                    total_timesteps=run.total - model.num_timesteps if run.save is not None else run.total,
                    callback=callbacks,
                    progress_bar=settings.progress_bar,
                    tb_log_name=f"{cfg.algo}_seed{settings.seed}",
                    reset_num_timesteps=run.save is None,
                )
    except (KeyboardInterrupt, TrainingStopped) as exc:
        status = "terminated" if isinstance(exc, TrainingStopped) else "interrupted"
        print(f"\n{status} at {model.num_timesteps} steps: saving the current model to {settings.out}", file=sys.stderr)
    except BaseException as exc:
        status = f"failed: {type(exc).__name__}: {exc}"
        raise
    finally:
        with signals_deferred():
            wall = round(time.perf_counter() - start, 1)
            segment = {"from_step": start_steps, "to_step": int(model.num_timesteps), "status": status, "wall_s": wall}
            _finish(model, stack, cfg, settings.out, info, segment)
    return info


def _int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


_positive_int, _nonnegative_int = _int_at_least(1), _int_at_least(0)


# The command line's defaults are TrainSettings'.
_DEFAULT = {f.name: f.default for f in dataclasses.fields(TrainSettings)}
BACKENDS = ("sb3", "jax")
_UNSET = object()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pivot-gym train",
        description="Train PPO or SAC (stable-baselines3) on PivotEnv-v0: VecNormalize statistics saved with the "
        "model, periodic evaluation with success rate, tensorboard logs, atomic checkpoints. The run folder is "
        "never clobbered and holds one training at a time; Ctrl-C and SIGTERM save the current model before exiting "
        "(130 / 143).",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--algo", required=True, choices=ALGOS, help="algorithm")
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="sb3",
        help="sb3: stable-baselines3 on the numba env; jax: PPO with the JAX env inside the jitted loop, several "
        "seeds in one call (configs/ppo_jax.yml; docs/training.md, Training in JAX)",
    )
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument(
        "--seeds", type=_nonnegative_int, nargs="+", default=None, metavar="S", help="--backend jax: these seeds"
    )
    seeds.add_argument(
        "--num-seeds", type=_positive_int, default=None, metavar="K", help="--backend jax: seeds --seed ... --seed+K-1"
    )
    parser.add_argument(
        "--recipe",
        choices=sorted(RECIPES),
        default=None,
        help="a named env and config: "
        + "; ".join(_recipe_help(r) for r in RECIPES.values())
        + f" (default {DEFAULT_RECIPE}; not with --env or --config)",
    )
    parser.add_argument(
        "--config", type=Path, default=None, help="rl-zoo3-format YAML (default: the packaged configs/<algo>.yml)"
    )
    parser.add_argument("--env", default="PivotEnv-v0", help="env id (the YAML section to read)")
    parser.add_argument(
        "--seed", type=int, default=_DEFAULT["seed"], help="seed of the envs, the policy and the evaluation"
    )
    parser.add_argument(
        "--timesteps",
        type=_positive_int,
        default=_DEFAULT["timesteps"],
        help="env steps (default: n_timesteps of the config)",
    )
    parser.add_argument("--out", type=Path, default=None, help="run directory (default runs/<algo>_seed<seed>)")
    what = parser.add_mutually_exclusive_group()
    what.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its newest complete save (SB3's pickles: needs --trust); a run killed "
        "before its first save starts anew",
    )
    what.add_argument(
        "--overwrite", action="store_true", help="delete the run files --out holds and train anew (only a run's folder)"
    )
    parser.add_argument(
        "--trust",
        action="store_true",
        help="let --resume load SB3's pickled model.zip, vecnormalize.pkl and replay_buffer.pkl from --out "
        "(unpickling runs code from the files): only for a run folder you trust, e.g. one you trained",
    )
    parser.add_argument(
        "--eval-freq",
        type=_nonnegative_int,
        default=_DEFAULT["eval_freq"],
        help=f"env steps between evaluations (0: none; default {DEFAULT_EVAL_FREQ}, or where the config stops at "
        "success only the stop's evaluations, which then write the best_* files)",
    )
    parser.add_argument(
        "--eval-episodes", type=_positive_int, default=_DEFAULT["eval_episodes"], help="episodes per evaluation"
    )
    parser.add_argument(
        "--checkpoint-freq",
        type=_nonnegative_int,
        default=_DEFAULT["checkpoint_freq"],
        help="env steps between checkpoints (0: none)",
    )
    parser.add_argument(
        "--threads",
        type=_positive_int,
        default=_DEFAULT["threads"],
        help="torch and numba threads (1: fastest on a shared 2-core box)",
    )
    parser.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default=_DEFAULT["vec_env"],
        help="training envs: native PivotVectorEnv (auto: where the env id has one) or SB3's DummyVecEnv/SubprocVecEnv "
        "over gym.make (per-env wrappers)",
    )
    parser.add_argument(
        "--init-from",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="start from this trained policy (safe form, e.g. agents/pretrained/ppo) instead of random weights",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "-v", "--verbose", type=int, default=_DEFAULT["verbose"], choices=(0, 1, 2), help="SB3 verbosity"
    )
    return parser


def _settings(args: argparse.Namespace) -> TrainSettings:
    """The run's settings from the parsed command line."""
    return TrainSettings(
        out=args.out or Path("runs") / f"{args.algo}_seed{args.seed}",
        seed=args.seed,
        timesteps=args.timesteps,
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        progress_bar=not args.no_progress,
        threads=args.threads,
        verbose=args.verbose,
        resume=args.resume,
        overwrite=args.overwrite,
        trust=args.trust,
        vec_env=args.vec_env,
        init_from=args.init_from,
    )


def _given(argv: list[str] | None) -> set[str]:
    """The options (argparse dests) the command line gives, whatever their values."""
    probe = _parser()
    probe.set_defaults(**{a.dest: _UNSET for a in probe._actions if a.dest != "help"})
    return {k for k, v in vars(probe.parse_args(argv)).items() if v is not _UNSET}


def _recipe_help(r: Recipe) -> str:
    return f"{r.name}: {r.env_id}, configs/{'|'.join(r.configs.values())} ({r.summary})"


def _apply_recipe(parser: argparse.ArgumentParser, args: argparse.Namespace, given: set[str]) -> None:
    """Set ``--env``, ``--config`` and the default ``--out`` from ``--recipe`` (exits 2 where it cannot)."""
    clash = [flag for dest, flag in (("env", "--env"), ("config", "--config")) if dest in given]
    if clash:
        parser.error(f"--recipe {args.recipe} names the env and the config: not with {' or '.join(clash)}")
    try:
        args.env, args.config = recipe_config(args.recipe, args.algo)
    except ValueError as exc:
        parser.error(str(exc))
    if args.out is None:
        args.out = Path("runs") / f"{args.algo}{RECIPES[args.recipe].run_prefix}_seed{args.seed}"


def main(argv: list[str] | None = None) -> int:
    sleep_idle_openmp_threads()  # effective in a fresh process, before torch or numba's parallel layer loads
    parser = _parser()
    args = parser.parse_args(argv)
    if args.backend == "jax" and args.recipe not in (None, DEFAULT_RECIPE):
        parser.error(f"--recipe {args.recipe}: --backend jax trains the {DEFAULT_RECIPE} recipe only (ppo_jax.yml)")
    if args.backend == "jax":
        from pivot_gym.agents.jax_cli import main_jax

        return main_jax(parser, args, _given(argv))
    if args.seeds is not None or args.num_seeds is not None:
        parser.error("--seeds and --num-seeds train several seeds in one call: only with --backend jax")
    if args.recipe is not None:
        _apply_recipe(parser, args, _given(argv))
    settings = _settings(args)
    try:
        cfg = load_train_config(args.algo, args.config, args.env)
        info = train(cfg, settings)
    except (ConfigError, RunFolderError) as exc:
        parser.error(str(exc))  # exits 2, before any env is built
    except KeyboardInterrupt:  # during training a stop is a status; this is before it
        print("pivot-gym train: interrupted before training started", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a folder removed while training
        save = newest_save(settings.out)
        kept = (
            f"the newest complete save is {save.folder} ({save.num_timesteps} steps): --resume --trust continues it"
            if save is not None
            else f"{settings.out} holds no complete save"
        )
        print(f"pivot-gym train: error: {exc}; {kept}", file=sys.stderr)
        return 1
    print(json.dumps({k: info[k] for k in ("algo", "seed", "status", "timesteps_done", "wall_time_s")}))
    return {"interrupted": 130, "terminated": 143}.get(info["status"], 0)
