"""``pivot-gym train --backend jax --algo ppo``: PPO on the JAX env, several seeds in one call.

Every seed trains in the same jitted program (:mod:`pivot_gym.agents.jax_ppo`, ``vmap`` over the seeds' keys) and
is saved to its own run folder in the safe form (:mod:`pivot_gym.agents.jax_export`): ``--out`` itself for one
seed, ``<out>/seed<k>/`` for several (the layout ``pivot-gym benchmark --policy NAME=<out>`` reads as one agent of
several training seeds). Each folder also gets ``train_info.json``: the command, the config, the seed, the wall
time (jit compilation included), the periodic evaluations and the final one.

Evaluation runs the deterministic policy on the numba env (the benchmark's env) through
:func:`pivot_gym.runner.run`: ``eval_episodes`` episodes seeded ``EVAL_SEED + i`` with the env's own draw of
mu_tors over the training range, the same episodes for every seed and every evaluation. The periodic ones (every
``eval_freq`` env steps) use the network in memory; their time is not counted in the training's wall time. The
final one loads the saved folder with :func:`pivot_gym.agents.artifacts.load_trained`, as the benchmark does, so
the success it reports is the exported policy's.

A run folder is never clobbered (``--overwrite`` replaces a run's files) and is locked while training; Ctrl-C and
SIGTERM end the run after the current chunk of updates with its policy saved (exit 130 / 143).
"""

from __future__ import annotations

import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pivot_gym.agents.jax_config import JaxConfig
from pivot_gym.agents.policy_files import INFO_FILE
from pivot_gym.agents.run_folder import opened_folders
from pivot_gym.agents.run_start import command_line, lock_command
from pivot_gym.agents.stopping import TrainingStopped, signals_deferred, stop_on_sigterm
from pivot_gym.io import write_json

__all__ = ["EVAL_SEED", "MAX_SEED", "JaxRunSettings", "run_folders", "train_jax"]

EVAL_SEED = 1_000_000  # evaluation episode i is seeded EVAL_SEED + i: episodes of their own, not the benchmark's
MAX_SEED = 2**31 - 1  # jax.random.PRNGKey's and numpy's common range
MAX_SEEDS = 1024  # seeds in one call (each one a copy of the whole training state)


@dataclass(frozen=True)
class JaxRunSettings:
    """One call's options: the run folder (``out``), the training seeds, ``overwrite`` (replace a run's files),
    the env steps between evaluations (0: only the final one) and the evaluation's episodes, and whether to print
    progress."""

    out: Path
    seeds: tuple[int, ...] = (0,)
    overwrite: bool = False
    eval_freq: int = 0
    eval_episodes: int = 500
    progress: bool = True


def run_folders(out: Path, seeds: Sequence[int]) -> list[Path]:
    """Each seed's run folder: ``out`` for one seed, ``out/seed<k>`` for several."""
    return [Path(out)] if len(seeds) == 1 else [Path(out) / f"seed{s}" for s in seeds]


def _evaluate(agent: Any, cfg: JaxConfig, episodes: int) -> float:
    """Success rate of ``agent`` (predict protocol) on the evaluation episodes of the numba env."""
    from pivot_gym.metrics import episode_metrics
    from pivot_gym.runner import run

    seeds = [EVAL_SEED + i for i in range(episodes)]
    tr = run(lambda _info: agent, seeds, env_kwargs=_numba_env_kwargs(cfg))
    return float(np.mean([episode_metrics(tr.episode(i), ("success",))["success"] for i in range(episodes)]))


def _evaluate_seeds(
    states: Any, infos: list[dict[str, Any]], cfg: JaxConfig, settings: JaxRunSettings, at: tuple
) -> None:
    """Evaluate every seed's current policy (in memory) and append the result to its ``evaluations``."""
    from pivot_gym.agents.jax_export import NumpyPolicy

    low, high = _action_bounds(cfg)
    for i, info in enumerate(infos):
        st = _seed_state(states, i)
        success = _evaluate(NumpyPolicy(st.params, st.obs_stats, cfg.ppo, low, high), cfg, settings.eval_episodes)
        info["evaluations"].append({"steps": at[0], "train_wall_s": round(at[1], 2), "success": success})


def _action_bounds(cfg: JaxConfig) -> tuple[np.ndarray, np.ndarray]:
    from pivot_gym.envs.pivot_env import action_space, make_config

    kwargs = {k: v for k, v in _numba_env_kwargs(cfg).items() if k != "max_episode_steps"}
    space = action_space(make_config(cfg.env_id, kwargs))
    return np.asarray(space.low), np.asarray(space.high)


def _numba_env_kwargs(cfg: JaxConfig) -> dict[str, Any]:
    """PivotVectorEnv's keyword arguments for the config's env id: the registered ones, the config's over them."""
    import gymnasium as gym

    spec = gym.spec(cfg.env_id)
    return {**dict(spec.kwargs), **cfg.env_kwargs, "max_episode_steps": spec.max_episode_steps}


def _seed_state(states: Any, i: int) -> Any:
    import jax

    return jax.tree_util.tree_map(lambda x: np.asarray(x[i]), states)


def _chunks(cfg: JaxConfig, eval_freq: int) -> list[int]:
    """Updates per chunk: about ``eval_freq`` env steps each (the last one what is left), all of them covering the
    config's step budget in whole rollouts, however the run is cut for its evaluations."""
    total = cfg.ppo.n_updates
    per_chunk = max(1, round(eval_freq / cfg.ppo.rollout)) if eval_freq else total
    return [min(per_chunk, total - start) for start in range(0, total, per_chunk)]


def _versions() -> dict[str, Any]:
    import jax
    import optax  # type: ignore[import-untyped]

    return {"python": platform.python_version(), "jax": jax.__version__, "optax": optax.__version__}


def _train_loop(cfg: JaxConfig, settings: JaxRunSettings, infos: list[dict[str, Any]]) -> tuple[list[Any], str]:
    """Train every seed; (each seed's final state as (state, env steps), status). Appends the evaluations to
    ``infos``. With ``stop_at_success``, a seed's state is taken at its first evaluation at or above it, and the
    run ends once every seed has one."""
    import jax

    from pivot_gym.agents.jax_ppo import make_trainer
    from pivot_gym.jax import PivotJaxEnv

    s = cfg.ppo
    env = PivotJaxEnv.from_id(cfg.env_id, **cfg.env_kwargs)
    trainer = make_trainer(env, env.default_params, s, env.max_steps_in_episode)
    chunks = _chunks(cfg, settings.eval_freq)
    start, paused, done_steps, status = time.perf_counter(), 0.0, 0, "completed"
    kept: list[Any] = [None] * len(settings.seeds)
    states = None
    try:
        with stop_on_sigterm():
            states = trainer.init(settings.seeds)
            for chunk, count in enumerate(chunks):
                states, stats = trainer.run(states, count)
                jax.block_until_ready(states)
                done_steps += count * s.rollout
                wall = time.perf_counter() - start - paused
                if settings.eval_freq and chunk < len(chunks) - 1:
                    t0 = time.perf_counter()
                    _evaluate_seeds(states, infos, cfg, settings, (done_steps, wall))
                    paused += time.perf_counter() - t0
                    _keep_successes(states, infos, kept, cfg.stop_at_success, done_steps)
                if settings.progress:
                    _progress(done_steps, wall, stats, infos)
                if cfg.stop_at_success and all(k is not None for k in kept):
                    status = f"stopped at success >= {cfg.stop_at_success:g}"
                    break
    except (KeyboardInterrupt, TrainingStopped) as exc:
        status = "terminated" if isinstance(exc, TrainingStopped) else "interrupted"
        print(f"\n{status} at {done_steps} steps: saving the current policies", file=sys.stderr)
    for i, info in enumerate(infos):
        info["wall_time_s"] = round(time.perf_counter() - start - paused, 2)
        if kept[i] is None and states is not None and done_steps:
            kept[i] = (_seed_state(states, i), done_steps)
    return kept, status


def _keep_successes(states: Any, infos: list[dict[str, Any]], kept: list[Any], target: float, steps: int) -> None:
    """Take each seed's state at its first evaluation at or above ``target`` (0: none)."""
    for i, info in enumerate(infos):
        if target and kept[i] is None and info["evaluations"][-1]["success"] >= target:
            kept[i] = (_seed_state(states, i), steps)
            info["stopped_at"] = info["evaluations"][-1]


def _progress(steps: int, wall: float, stats: dict[str, Any], infos: list[dict[str, Any]]) -> None:
    episodes = np.asarray(stats["episodes"])
    rate = np.asarray(stats["successes"]) / np.maximum(episodes, 1)
    evals = [info["evaluations"][-1]["success"] for info in infos] if infos[0]["evaluations"] else []
    print(
        f"{steps:>10d} steps {wall:7.1f} s  training success "
        + " ".join(f"{r:.2f}" for r in rate)
        + (f"  evaluation {' '.join(f'{e:.2f}' for e in evals)}" if evals else ""),
        file=sys.stderr,
        flush=True,
    )


def train_jax(cfg: JaxConfig, settings: JaxRunSettings) -> list[dict[str, Any]]:
    """Train ``cfg`` for every seed of ``settings`` in one call and save each seed's run folder; returns their
    train_info (also written as JSON). Raises RunFolderError before anything is written where a folder cannot be
    used."""
    folders = run_folders(settings.out, settings.seeds)
    with opened_folders(folders, settings.overwrite, lock_command()):
        infos = [_info(cfg, settings, seed) for seed in settings.seeds]
        kept, status = _train_loop(cfg, settings, infos)
        with signals_deferred():
            _save(cfg, settings, folders, infos, kept, status)
    return infos


def _info(cfg: JaxConfig, settings: JaxRunSettings, seed: int) -> dict[str, Any]:
    return {
        "algo": "ppo",
        "backend": "jax",
        "env_id": cfg.env_id,
        "seed": seed,
        "seeds_in_call": list(settings.seeds),
        "timesteps_requested": cfg.ppo.total_timesteps,
        "config_file": cfg.source,
        "config": cfg.section,
        "env_kwargs": cfg.env_kwargs,
        "command": command_line(),
        "versions": _versions(),
        "machine": platform.machine(),
        "evaluations": [],
    }


def _save(
    cfg: JaxConfig,
    settings: JaxRunSettings,
    folders: list[Path],
    infos: list[dict[str, Any]],
    kept: list[Any],
    status: str,
) -> None:
    """Each seed's safe form, its final evaluation (of the saved files) and its train_info."""
    from pivot_gym.agents.artifacts import load_trained
    from pivot_gym.agents.jax_export import save_jax_policy

    env = {"env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs}
    for folder, info, seed_kept in zip(folders, infos, kept, strict=True):
        info.update(status=status, timesteps_done=seed_kept[1] if seed_kept is not None else 0)
        if seed_kept is not None:
            st, steps = seed_kept
            save_jax_policy(folder, st.params, st.obs_stats, cfg.ppo, env, steps)
            t0 = time.perf_counter()
            success = _evaluate(load_trained(folder), cfg, settings.eval_episodes)
            info["final_evaluation"] = {
                "episodes": settings.eval_episodes,
                "first_seed": EVAL_SEED,
                "success": success,
                "wall_s": round(time.perf_counter() - t0, 2),
            }
        write_json(folder / INFO_FILE, info)
