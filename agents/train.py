"""``pivot-gym train``: PPO or SAC (stable-baselines3) on PivotEnv-v0.

Vectorized training envs, VecNormalize statistics saved with the model, periodic evaluation with
success rate, tensorboard logs, a progress bar and atomic checkpoints. The run folder is never
clobbered (``--resume`` continues it from its latest consistent save, ``--overwrite`` replaces it);
SIGINT (Ctrl-C) and SIGTERM (``timeout``, schedulers, preemption) save the current model before
exiting with 130 / 143.
"""

from __future__ import annotations

import argparse
import json
import platform
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pivot_gym.agents.artifacts import INFO_FILE, MODEL_FILE, NORM_FILE, save_artifacts
from pivot_gym.agents.config import ALGOS, ConfigError, TrainConfig, algo_class, load_train_config
from pivot_gym.agents.run_folder import (
    CHECKPOINTS,
    RunFolderError,
    check_same_run,
    config_record,
    latest_save,
    prepare_run_folder,
)
from pivot_gym.argparsing import HelpFormatter
from pivot_gym.io import write_json
from pivot_gym.openmp import sleep_idle_openmp_threads

__all__ = ["VEC_ENVS", "TrainingStopped", "main", "make_train_env", "resolve_vec_env", "train"]

REPLAY_BUFFER_FILE = "replay_buffer.pkl"
# How the training envs run: "native" is PivotVectorEnv through agents.vec_env (one batched kernel call per step,
# ~4x DummyVecEnv's steps/s, see docs/training.md); "dummy"/"subproc" are SB3's per-env paths, for env ids without a
# native vector env and for per-env gymnasium wrappers; "auto" picks native where it can.
VEC_ENVS = ("auto", "native", "dummy", "subproc")
# Evaluation episodes run side by side in one native vector env, at most this many at a time.
MAX_EVAL_ENVS = 50
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}


class TrainingStopped(BaseException):
    """Raised inside training by SIGTERM (SIGINT raises KeyboardInterrupt), so that the run saves."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def _stop_on_sigterm() -> Iterator[None]:
    """SIGTERM raises TrainingStopped in the main thread while training (a no-op off it)."""

    def handler(signum: int, _frame: Any) -> None:
        raise TrainingStopped(signum)

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (e.g. inside a Ray worker's thread): nothing to install
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def _signals_deferred() -> Iterator[list[int]]:
    """While the final save runs, SIGINT/SIGTERM are noted, not raised: a second Ctrl-C cannot
    break the save it asked for."""
    seen: list[int] = []
    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda signum, _frame: seen.append(signum))
    except ValueError:
        pass
    try:
        yield seen
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextmanager
def _saving() -> Iterator[None]:
    """A save during training: a signal that arrives meanwhile stops the run right after the save,
    not inside it (an exception inside torch.save leaves a broken file and hides the signal)."""
    with _signals_deferred() as seen:
        yield
    if seen:
        raise KeyboardInterrupt if seen[0] == signal.SIGINT else TrainingStopped(seen[0])


def _relative(path: str) -> str:
    """``path`` relative to the working directory when it lies below it (portable run records)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return path


def resolve_vec_env(kind: str, env_id: str, env_wrapper: bool = False) -> str:
    """``kind`` ("auto" resolved) for ``env_id``; "native" where it cannot run (no PivotVectorEnv for the env id,
    or per-env gymnasium wrappers, which the one batched env has no place for) raises ConfigError."""
    from pivot_gym.agents.vec_env import native_vector_env

    if kind not in VEC_ENVS:
        raise ConfigError(f"vec_env must be one of {VEC_ENVS}, got {kind!r}")
    native = native_vector_env(env_id) and not env_wrapper
    if kind == "auto":
        return "native" if native else "dummy"
    if kind == "native" and not native:
        why = (
            "the config's env_wrapper wraps each env" if env_wrapper else "it has no PivotVectorEnv vector entry point"
        )
        raise ConfigError(f"vec_env 'native' cannot run {env_id!r}: {why} (use dummy or subproc)")
    return kind


def make_train_env(
    kind: str,
    env_id: str,
    n_envs: int,
    seed: int,
    env_kwargs: dict[str, Any],
    wrapper_class: Callable[[Any], Any] | None = None,
) -> Any:
    """``n_envs`` envs of ``env_id`` as an SB3 VecEnv (Monitor statistics in every form); env i seeded seed + i."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from pivot_gym.agents.vec_env import make_pivot_vec_env

    if kind == "native":
        if wrapper_class is not None:
            raise ConfigError("env_wrapper needs the dummy or subproc path")
        return make_pivot_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    vec_env_cls = SubprocVecEnv if kind == "subproc" else None
    return make_vec_env(
        env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, vec_env_cls=vec_env_cls, wrapper_class=wrapper_class
    )


def _stack(env: Any, cfg: TrainConfig, *, raw: bool) -> Any:
    """VecFrameStack when the config asks for frame_stack, at the place asked for: ``raw`` under VecNormalize,
    else over it (rl-zoo3's order); ``cfg.stack_raw`` says which applies (off-policy algorithms stack raw)."""
    if cfg.frame_stack is None or cfg.stack_raw != raw:
        return env
    from stable_baselines3.common.vec_env import VecFrameStack

    return VecFrameStack(env, cfg.frame_stack)


def _residual(env: Any, cfg: TrainConfig) -> Any:
    """The env under a residual policy's correction (agents/residual.py), below VecNormalize."""
    if cfg.residual is None:
        return env
    from pivot_gym.agents.residual import ResidualVecEnv

    return ResidualVecEnv(env, cfg.residual)


def _env_record(cfg: TrainConfig) -> dict[str, Any]:
    """The env a saved policy expects (the manifest's "env"); zoo wrappers and stacking recorded where used."""
    record: dict[str, Any] = {"env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs}
    if cfg.env_wrapper:
        record["env_wrapper"] = [[name, kwargs] for name, kwargs in cfg.env_wrapper]
    if cfg.frame_stack is not None:
        record["frame_stack"] = cfg.frame_stack
        if cfg.stack_raw:  # the normalization statistics are then of the k frames side by side
            record["frame_stack_raw"] = True
    if cfg.residual is not None:
        record["residual"] = cfg.residual.to_json()
    return record


def _set_threads(threads: int) -> dict[str, int]:
    """One thread budget for the whole loop: SB3 alternates env steps and updates, never both at once, so torch
    (its intra-op pool, which also drives its BLAS) and numba each get ``threads``. The env kernels run serially
    below plant.PARALLEL_MIN_ENVS envs anyway; numba's pool is capped so that a large batch cannot oversubscribe."""
    import numba
    import torch

    torch.set_num_threads(threads)
    numba_threads = min(threads, int(vars(numba.config)["NUMBA_NUM_THREADS"]))  # the pool size numba started with
    numba.set_num_threads(numba_threads)
    return {"torch_threads": threads, "numba_threads": numba_threads}


def _make_callbacks(
    cfg: TrainConfig,
    out: Path,
    eval_freq: int,
    eval_episodes: int,
    checkpoint_freq: int,
    seed: int,
    vec_norm: Any,
    info: dict[str, Any],
    vec_env: str = "dummy",
) -> list:
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    env_record = _env_record(cfg)

    class AtomicCheckpoint(BaseCallback):
        """Every ``freq`` env steps (summed over envs) write a loadable run folder
        checkpoints/step_<n>/ (model, statistics, safe form, manifest, train_info)."""

        def __init__(self, freq: int) -> None:
            super().__init__()
            self.freq = freq
            self.last = 0

        def _on_training_start(self) -> None:
            self.last = self.num_timesteps  # a resumed run counts from where it was

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= self.freq:
                self.last = self.num_timesteps
                folder = out / CHECKPOINTS / f"step_{self.num_timesteps:010d}"
                # train_info first, the manifest last: a folder with a valid manifest is complete.
                with _saving():
                    write_json(
                        folder / INFO_FILE, {**info, "status": "checkpoint", "timesteps_done": self.num_timesteps}
                    )
                    save_artifacts(self.model, folder, vec_norm, env=env_record)
            return True

    class SaveNormOnBest(BaseCallback):
        """On a new best evaluation, save that policy with the statistics of the same moment."""

        def _on_step(self) -> bool:
            with _saving():
                save_artifacts(self.model, out, vec_norm, prefix="best_", env=env_record)
            return True

    callbacks: list = []
    if checkpoint_freq > 0:
        callbacks.append(AtomicCheckpoint(checkpoint_freq))
    if eval_freq > 0:
        # Native: the evaluation episodes side by side (evaluate_policy spreads them over the envs); else one env.
        n_eval = min(eval_episodes, MAX_EVAL_ENVS) if vec_env == "native" else 1
        eval_env = make_train_env(
            "native" if vec_env == "native" else "dummy",
            cfg.env_id,
            n_eval,
            seed + 10_000,
            cfg.env_kwargs,
            cfg.make_env_wrapper(),
        )
        eval_env = _stack(_residual(cfg.wrap_vec_env(eval_env, evaluation=True), cfg), cfg, raw=True)
        if vec_norm is not None and cfg.normalize is not None:
            # Frozen statistics, synchronized from the training env at every evaluation.
            eval_env = VecNormalize(
                eval_env,
                training=False,
                norm_reward=False,
                **{k: v for k, v in cfg.normalize.items() if k not in ("norm_reward", "gamma")},
            )
        eval_env = _stack(eval_env, cfg, raw=False)
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=eval_episodes,
                eval_freq=max(eval_freq // cfg.n_envs, 1),
                callback_on_new_best=SaveNormOnBest(),
                log_path=str(out / "eval"),
                deterministic=True,
                verbose=0,
            )
        )
    return callbacks


def _load_init(folder: Path, cfg: TrainConfig) -> dict[str, Any]:
    """The policy to start from, checked against ``cfg`` before anything is built: same algorithm and network."""
    from pivot_gym.agents.artifacts import MANIFEST_FILE, POLICY_FILE, PolicyFileError, load_trained, sha256
    from pivot_gym.agents.provenance import portable_path

    try:
        agent = load_trained(folder)  # the safe form only: no unpickling of a file we did not write
    except (PolicyFileError, FileNotFoundError) as exc:
        raise ConfigError(f"init_from {folder}: {exc}") from None
    manifest = json.loads((folder / MANIFEST_FILE).read_text())
    if manifest.get("algo") != cfg.algo:
        raise ConfigError(f"init_from {folder}: a {manifest.get('algo')} policy cannot start a {cfg.algo} run")
    mine = (cfg.algo_kwargs.get("policy_kwargs") or {}).get("net_arch")
    theirs = (manifest.get("policy_kwargs") or {}).get("net_arch")
    if mine != theirs:
        raise ConfigError(f"init_from {folder}: its net_arch {theirs!r} is not the config's {mine!r}")
    record = {"path": portable_path(folder / POLICY_FILE, Path.cwd()), "sha256": sha256(folder / POLICY_FILE)}
    return {"agent": agent, "record": record}


def _start_from(model: Any, vec_norm: Any, init: dict[str, Any]) -> None:
    """Copy the initial policy's weights into ``model`` and its observation statistics into ``vec_norm``."""
    agent = init["agent"]
    try:
        model.policy.load_state_dict(agent.model.state_dict(), strict=True)
    except RuntimeError as exc:  # a shape or key mismatch: name it rather than train a half-copied network
        raise ConfigError(f"init_from: the policy does not fit this run's network ({exc})") from None
    if agent.obs_mean is not None and vec_norm is not None and vec_norm.norm_obs:
        vec_norm.obs_rms.mean = agent.obs_mean.copy()
        vec_norm.obs_rms.var = agent.obs_var.copy()
        # Kept as they are (weighted like 1e12 samples, so updates do not move them): the weights are tuned to
        # these statistics, and letting them follow the new env's observations shifted the policy's inputs faster
        # than fine-tuning adapted it (success on PivotEnvRealistic-v0 fell from 0.46 to 0.14 in 50k PPO steps).
        vec_norm.obs_rms.count = 1e12


def train(
    cfg: TrainConfig,
    out: Path,
    *,
    seed: int = 0,
    timesteps: int | None = None,
    eval_freq: int = 20_000,
    eval_episodes: int = 10,
    checkpoint_freq: int = 50_000,
    progress_bar: bool = True,
    threads: int = 1,
    verbose: int = 0,
    resume: bool = False,
    overwrite: bool = False,
    extra_callbacks: list | None = None,
    vec_env: str = "auto",
    init_from: Path | None = None,
) -> dict[str, Any]:
    """Train into ``out`` and return the run's train_info (also written as JSON).

    ``out`` must be empty or absent unless ``resume`` (continue from its latest consistent save:
    model with optimizer state, VecNormalize statistics, step counter, the same tensorboard run,
    SAC's replay buffer when the stop saved one) or ``overwrite``. Raises RunFolderError when the
    folder cannot be used and TrainingStopped / KeyboardInterrupt never: a stop is a status. ``vec_env`` is one
    of VEC_ENVS (default: the native vector env where the env id has one); ``threads`` is the torch and numba
    thread budget (see _set_threads). ``init_from`` (a run or policy folder in the safe form, e.g.
    ``agents/pretrained/ppo``) starts a new run from that policy's weights and observation statistics instead
    of a random network: a curriculum step, e.g. the ideal-sim policy fine-tuned on PivotEnvRealistic-v0.
    """
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    import pivot_gym  # noqa: F401  (registers PivotEnv-v0)

    total = int(timesteps if timesteps is not None else cfg.n_timesteps)
    if total < 1:
        raise ConfigError(f"timesteps must be >= 1, got {total}")
    out = Path(out)
    vec_env = resolve_vec_env(vec_env, cfg.env_id, bool(cfg.env_wrapper))
    record = config_record(cfg, seed)
    init = None
    if init_from is not None:
        if resume:
            raise ConfigError("init_from starts a new run; a resumed run continues from its own save")
        init = _load_init(Path(init_from), cfg)
        record["init_from"] = init["record"]
    if resume:
        prepare_run_folder(out, resume=True, overwrite=False)
        previous = check_same_run(out, record)
        save = latest_save(out)
    else:
        prepare_run_folder(out, resume=False, overwrite=overwrite)
        previous, save = None, None

    thread_counts = _set_threads(threads)
    env = make_train_env(vec_env, cfg.env_id, cfg.n_envs, seed, cfg.env_kwargs, cfg.make_env_wrapper())
    env = _residual(cfg.wrap_vec_env(env), cfg)  # the evaluation env's are inactive (training only)
    env = _stack(env, cfg, raw=True)
    vec_norm = None
    algo_cls = algo_class(cfg.algo)
    if save is None:
        if cfg.normalize is not None:
            env = vec_norm = VecNormalize(env, **cfg.normalize)
        env = _stack(env, cfg, raw=False)
        model = algo_cls(
            cfg.policy,
            env,
            seed=seed,
            device="cpu",
            verbose=verbose,
            tensorboard_log=str(out / "tb"),
            **cfg.build_algo_kwargs(),
        )
        if init is not None:
            _start_from(model, vec_norm, init)
    else:
        if (save.folder / NORM_FILE).exists():
            env = vec_norm = VecNormalize.load(str(save.folder / NORM_FILE), env)
        env = _stack(env, cfg, raw=False)
        # SB3's loader restores the weights, the optimizer state and num_timesteps; the schedules
        # continue from the restored step because learn() below keeps the step counter.
        model = algo_cls.load(
            save.folder / MODEL_FILE, env=env, device="cpu", tensorboard_log=str(out / "tb"), verbose=verbose
        )
        model.set_random_seed(seed + model.num_timesteps)
        buffer = save.folder / REPLAY_BUFFER_FILE
        if hasattr(model, "load_replay_buffer") and buffer.exists():
            model.load_replay_buffer(buffer)
    info: dict[str, Any] = {
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "seed": seed,
        "timesteps_requested": total,
        "config_file": _relative(cfg.source),
        "n_envs": cfg.n_envs,
        "vec_env": vec_env,
        "env_kwargs": cfg.env_kwargs,
        "algo_kwargs": dict(cfg.algo_kwargs),
        "normalize": cfg.normalize,
        **({"vec_env_wrapper": [[n, kw] for n, kw in cfg.vec_env_wrapper]} if cfg.vec_env_wrapper else {}),
        "run_config": record,
        **({"init_from": init["record"]} if init is not None else {}),
        "command": " ".join(["pivot-gym", "train", *sys.argv[2:]]) if sys.argv[1:2] == ["train"] else None,
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            **thread_counts,
        },
        "machine": platform.machine(),
        "segments": [*(previous or {}).get("segments", [])],
    }
    start_steps = int(model.num_timesteps)
    callbacks = _make_callbacks(cfg, out, eval_freq, eval_episodes, checkpoint_freq, seed, vec_norm, info, vec_env)
    callbacks += cfg.make_callbacks() + list(extra_callbacks or [])
    start = time.perf_counter()
    status = "completed"
    try:
        with _stop_on_sigterm():
            if total > model.num_timesteps:
                model.learn(
                    total_timesteps=total - model.num_timesteps if save is not None else total,
                    callback=callbacks,
                    progress_bar=progress_bar,
                    tb_log_name=f"{cfg.algo}_seed{seed}",
                    reset_num_timesteps=save is None,
                )
    except (KeyboardInterrupt, TrainingStopped) as exc:
        status = "terminated" if isinstance(exc, TrainingStopped) else "interrupted"
        print(f"\n{status} at {model.num_timesteps} steps: saving the current model to {out}", file=sys.stderr)
    except BaseException as exc:
        status = f"failed: {type(exc).__name__}: {exc}"
        raise
    finally:
        with _signals_deferred():
            wall = time.perf_counter() - start
            info["segments"].append(
                {
                    "from_step": start_steps,
                    "to_step": int(model.num_timesteps),
                    "status": status,
                    "wall_s": round(wall, 1),
                }
            )
            info.update(status=status, timesteps_done=int(model.num_timesteps), wall_time_s=round(wall, 1))
            write_json(out / INFO_FILE, info)
            if status in ("interrupted", "terminated") and hasattr(model, "save_replay_buffer"):
                model.save_replay_buffer(out / REPLAY_BUFFER_FILE)
            save_artifacts(model, out, vec_norm, env=_env_record(cfg))
            env.close()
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


def main(argv: list[str] | None = None) -> int:
    sleep_idle_openmp_threads()  # effective in a fresh process, before torch or numba's parallel layer loads
    parser = argparse.ArgumentParser(
        prog="pivot-gym train",
        description="Train PPO or SAC (stable-baselines3) on PivotEnv-v0: VecNormalize statistics saved with the "
        "model, periodic evaluation with success rate, tensorboard logs, atomic checkpoints. The run folder is "
        "never clobbered; Ctrl-C and SIGTERM save the current model before exiting (130 / 143).",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--algo", required=True, choices=ALGOS, help="algorithm")
    parser.add_argument(
        "--config", type=Path, default=None, help="rl-zoo3-format YAML (default: the packaged configs/<algo>.yml)"
    )
    parser.add_argument("--env", default="PivotEnv-v0", help="env id (the YAML section to read)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs, the policy and the evaluation")
    parser.add_argument(
        "--timesteps", type=_positive_int, default=None, help="env steps (default: n_timesteps of the config)"
    )
    parser.add_argument("--out", type=Path, default=None, help="run directory (default runs/<algo>_seed<seed>)")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--resume", action="store_true", help="continue the run in --out from its latest save")
    what.add_argument("--overwrite", action="store_true", help="delete what --out holds and train anew")
    parser.add_argument(
        "--eval-freq", type=_nonnegative_int, default=20_000, help="env steps between evaluations (0: none)"
    )
    parser.add_argument("--eval-episodes", type=_positive_int, default=10, help="episodes per evaluation")
    parser.add_argument(
        "--checkpoint-freq", type=_nonnegative_int, default=50_000, help="env steps between checkpoints (0: none)"
    )
    parser.add_argument(
        "--threads", type=_positive_int, default=1, help="torch and numba threads (1: fastest on a shared 2-core box)"
    )
    parser.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default="auto",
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
    parser.add_argument("-v", "--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    args = parser.parse_args(argv)
    out = args.out or Path("runs") / f"{args.algo}_seed{args.seed}"
    try:
        cfg = load_train_config(args.algo, args.config, args.env)
        info = train(
            cfg,
            out,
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
            vec_env=args.vec_env,
            init_from=args.init_from,
        )
    except (ConfigError, RunFolderError) as exc:
        parser.error(str(exc))  # exits 2, before any env is built
    print(json.dumps({k: info[k] for k in ("algo", "seed", "status", "timesteps_done", "wall_time_s")}))
    return {"interrupted": 130, "terminated": 143}.get(info["status"], 0)
