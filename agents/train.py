"""``pivot-gym train``: PPO or SAC (stable-baselines3) on PivotEnv-v0.

Vectorized training envs, VecNormalize statistics saved with the model, periodic evaluation
with success rate, tensorboard logs, a progress bar, atomic checkpoints, and Ctrl-C saves the
current model before exiting.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

from pivot_gym.agents.artifacts import INFO_FILE, save_artifacts
from pivot_gym.agents.config import ALGOS, TrainConfig, algo_class, load_train_config
from pivot_gym.argparsing import HelpFormatter
from pivot_gym.io import write_json

__all__ = ["main", "train"]


def _relative(path: str) -> str:
    """``path`` relative to the working directory when it lies below it (portable run records)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return path


def _make_callbacks(
    cfg: TrainConfig,
    out: Path,
    eval_freq: int,
    eval_episodes: int,
    checkpoint_freq: int,
    seed: int,
    vec_norm: Any,
) -> list:
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    class AtomicCheckpoint(BaseCallback):
        """Every ``freq`` env steps (summed over envs) write checkpoints/model.zip atomically."""

        def __init__(self, freq: int) -> None:
            super().__init__()
            self.freq = freq
            self.last = 0

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= self.freq:
                self.last = self.num_timesteps
                save_artifacts(self.model, out / "checkpoints", vec_norm)
            return True

    class SaveNormOnBest(BaseCallback):
        """EvalCallback saves best_model.zip; keep the matching statistics beside it."""

        def _on_step(self) -> bool:
            save_artifacts(self.model, out, vec_norm, prefix="best_")
            return True

    callbacks: list = []
    if checkpoint_freq > 0:
        callbacks.append(AtomicCheckpoint(checkpoint_freq))
    if eval_freq > 0:
        eval_env = make_vec_env(cfg.env_id, n_envs=1, seed=seed + 10_000, env_kwargs=cfg.env_kwargs)
        if vec_norm is not None and cfg.normalize is not None:
            # Frozen statistics, synchronized from the training env at every evaluation.
            eval_env = VecNormalize(
                eval_env,
                training=False,
                norm_reward=False,
                **{k: v for k, v in cfg.normalize.items() if k not in ("norm_reward", "gamma")},
            )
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
    extra_callbacks: list | None = None,
) -> dict[str, Any]:
    """Train and save into ``out``; returns the run's train_info (also written as JSON)."""
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import pivot_gym  # noqa: F401  (registers PivotEnv-v0)

    torch.set_num_threads(threads)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = int(timesteps if timesteps is not None else cfg.n_timesteps)
    env = make_vec_env(cfg.env_id, n_envs=cfg.n_envs, seed=seed, env_kwargs=cfg.env_kwargs)
    vec_norm = None
    if cfg.normalize is not None:
        env = vec_norm = VecNormalize(env, **cfg.normalize)
    algo_cls = algo_class(cfg.algo)
    model = algo_cls(
        cfg.policy,
        env,
        seed=seed,
        device="cpu",
        verbose=verbose,
        tensorboard_log=str(out / "tb"),
        **cfg.build_algo_kwargs(),
    )
    callbacks = _make_callbacks(cfg, out, eval_freq, eval_episodes, checkpoint_freq, seed, vec_norm)
    callbacks += list(extra_callbacks or [])
    info: dict[str, Any] = {
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "seed": seed,
        "timesteps_requested": total,
        "config_file": _relative(cfg.source),
        "n_envs": cfg.n_envs,
        "env_kwargs": cfg.env_kwargs,
        "algo_kwargs": {k: v for k, v in cfg.algo_kwargs.items()},
        "normalize": cfg.normalize,
        "command": " ".join(["pivot-gym", "train", *sys.argv[2:]]) if sys.argv[1:2] == ["train"] else None,
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            "torch_threads": threads,
        },
        "machine": platform.machine(),
    }
    start = time.perf_counter()
    status = "completed"
    try:
        model.learn(
            total_timesteps=total,
            callback=callbacks,
            progress_bar=progress_bar,
            tb_log_name=f"{cfg.algo}_seed{seed}",
        )
    except KeyboardInterrupt:
        status = "interrupted"
        print(
            f"\ninterrupted at {model.num_timesteps} steps: saving the current model to {out}",
            file=sys.stderr,
        )
    except BaseException as exc:
        status = f"failed: {type(exc).__name__}: {exc}"
        raise
    finally:
        wall = time.perf_counter() - start
        save_artifacts(model, out, vec_norm)
        info.update(status=status, timesteps_done=int(model.num_timesteps), wall_time_s=round(wall, 1))
        write_json(out / INFO_FILE, info)
        env.close()
    return info


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="pivot-gym train",
        description="Train PPO or SAC (stable-baselines3) on PivotEnv-v0: VecNormalize statistics saved with the "
        "model, periodic evaluation with success rate, tensorboard logs, atomic checkpoints; Ctrl-C saves the "
        "current model before exiting.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--algo", required=True, choices=ALGOS, help="algorithm")
    parser.add_argument(
        "--config", type=Path, default=None, help="rl-zoo3-format YAML (default: the packaged configs/<algo>.yml)"
    )
    parser.add_argument("--env", default="PivotEnv-v0", help="env id (the YAML section to read)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs, the policy and the evaluation")
    parser.add_argument("--timesteps", type=int, default=None, help="env steps (default: n_timesteps of the config)")
    parser.add_argument("--out", type=Path, default=None, help="run directory (default runs/<algo>_seed<seed>)")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="env steps between evaluations (0: none)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    parser.add_argument("--checkpoint-freq", type=int, default=50_000, help="env steps between checkpoints (0: none)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("-v", "--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    args = parser.parse_args(argv)
    cfg = load_train_config(args.algo, args.config, args.env)
    out = args.out or Path("runs") / f"{args.algo}_seed{args.seed}"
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
    )
    print(json.dumps({k: info[k] for k in ("algo", "seed", "status", "timesteps_done", "wall_time_s")}))
    return 130 if info["status"] == "interrupted" else 0
