"""Starting a training run: its settings checked against the config, its folder checked, created and locked, and
for ``--resume`` the save it continues (:func:`opened_run`). Every refusal comes before anything is written: the
checks run once before the lock file is created and once more while it is held (another process may have changed
the folder meanwhile)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pivot_gym.agents.config_schema import MAX_TIMESTEPS, ConfigError
from pivot_gym.agents.init_from import InitPolicy, load_init
from pivot_gym.agents.policy_files import MODEL_FILE, NORM_FILE, REPLAY_BUFFER_FILE
from pivot_gym.agents.run_folder import (
    RunFolderError,
    Save,
    check_run_folder,
    check_same_run,
    config_record,
    keep_as_checkpoint,
    make_run_folder,
    prepare_run_folder,
    resume_point,
    save_info,
    start_anew,
)
from pivot_gym.agents.run_lock import LOCK_FILE, RunLockedError, run_lock
from pivot_gym.agents.stack import resolve_vec_env
from pivot_gym.agents.train_config import EVAL_SEED_OFFSET, MAX_EVAL_ENVS, TrainConfig, TrainSettings

__all__ = ["SEEDS", "RunPlan", "check_settings", "command_line", "lock_command", "opened_run"]

# numpy's seeds (SB3 seeds its global generator with the run's seed) lie in [0, 2**32).
SEEDS = 2**32


@dataclass(frozen=True)
class RunPlan:
    """A run about to start: its step budget, the envs' resolved kind, what fixes its training (the record
    compared on --resume), the policy it starts from, and for a resumed run its train_info and latest save."""

    total: int
    vec_env: str
    record: dict[str, Any]
    init: InitPolicy | None
    previous: dict[str, Any] | None = None
    save: Save | None = None


def check_settings(cfg: TrainConfig, settings: TrainSettings) -> int:
    """The run's step budget, after checking the settings' ranges against ``cfg`` (before anything is written)."""
    total = int(settings.timesteps if settings.timesteps is not None else cfg.n_timesteps)
    if not 1 <= total <= MAX_TIMESTEPS:
        raise ConfigError(
            f"timesteps must be in [1, {MAX_TIMESTEPS:.0e}] (days of training at the measured speeds), got {total}"
        )
    cpus = os.cpu_count() or 1
    if not 1 <= settings.threads <= cpus:
        raise ConfigError(
            f"threads {settings.threads}: must be at least 1 and at most {cpus} (the CPUs of this machine; more "
            "threads than CPUs only wait for each other)"
        )
    highest = SEEDS - 1 - max(cfg.n_envs - 1, EVAL_SEED_OFFSET + MAX_EVAL_ENVS - 1)
    if not 0 <= settings.seed <= highest:
        raise ConfigError(
            f"seed {settings.seed}: must be in [0, {highest}] (env i is seeded seed + i, the evaluation envs seed + "
            f"{EVAL_SEED_OFFSET} + i, each below numpy's limit 2**32)"
        )
    return total


def _plan(cfg: TrainConfig, settings: TrainSettings) -> RunPlan:
    """Check the settings against ``cfg`` and load the policy a new run starts from (nothing is written yet)."""
    total = check_settings(cfg, settings)
    vec_env = resolve_vec_env(settings.vec_env, cfg.env_id, bool(cfg.env_wrapper))
    record = config_record(cfg, settings.seed)
    init = None
    if settings.init_from is not None:
        if settings.resume:
            raise ConfigError("init_from starts a new run; a resumed run continues from its own save")
        init = load_init(settings.init_from, cfg)
        record["init_from"] = init.record
    return RunPlan(total, vec_env, record, init)


def _resume(settings: TrainSettings, run: RunPlan) -> RunPlan:
    """``run`` with the save --resume continues and that save's train_info (as it is: none where the run stopped
    before its first save), after checking that the save is of this run and that --trust allows its pickles.
    Writes nothing."""
    out = settings.out
    save = resume_point(out)
    if save is None:
        return run
    info = check_same_run(save_info(out, save), run.record, out)  # JSON: read before any pickle is trusted
    pickles = [name for name in (MODEL_FILE, NORM_FILE, REPLAY_BUFFER_FILE) if name in save.files]
    if not settings.trust:
        raise RunFolderError(
            f"--resume loads {', '.join(str(save.folder / n) for n in pickles)}: SB3's pickles, and loading a pickle "
            "runs code from the file. Pass --trust to resume a run folder you trust (one you trained), or start a "
            f"new run from its weights with --init-from {save.folder} (no pickles; the optimizer and the step "
            "count start anew)"
        )
    return dataclasses.replace(run, previous=info, save=save)


@contextlib.contextmanager
def opened_run(cfg: TrainConfig, settings: TrainSettings) -> Iterator[RunPlan]:
    """The run ``settings`` ask for, its folder ready and locked while the caller trains: cleared for --overwrite;
    for --resume, the save to continue (kept as a checkpoint), or where the run stopped before its first save,
    cleared to start anew. Raises ConfigError or RunFolderError before anything is written; where nothing but the
    lock file came into the folder, that is removed again (and the folder, where this call created it)."""
    out = settings.out
    run = _plan(cfg, settings)
    check_run_folder(out, resume=settings.resume, overwrite=settings.overwrite)
    if settings.resume:
        _resume(settings, run)  # its refusals before the lock file is written
    created = make_run_folder(out)
    with _locked(out):
        try:
            prepare_run_folder(out, resume=settings.resume, overwrite=settings.overwrite)
            if settings.resume:
                run = _resume(settings, run)
                if run.save is None:
                    start_anew(out)
                else:
                    keep_as_checkpoint(out, run.save, run.previous or {})
            yield run
        finally:
            _remove_if_unused(out, created)  # while the lock is held: no other run is in the folder


def command_line(command: str = "train") -> str | None:
    """The command line of ``pivot-gym <command>`` (None when it runs from Python)."""
    return " ".join(["pivot-gym", command, *sys.argv[2:]]) if sys.argv[1:2] == [command] else None


def lock_command(command: str = "train") -> str:
    """What a run's lock names as its owner: :func:`command_line`, or the Python process's own command line."""
    return command_line(command) or " ".join([Path(sys.executable).name, *sys.argv])


def _remove_if_unused(out: Path, created: bool) -> None:
    """Where ``out`` holds nothing but the lock file (the run was refused before it wrote anything), remove that,
    and the folder too where this run ``created`` it: no trace left."""
    with contextlib.suppress(OSError):
        if os.listdir(out) == [LOCK_FILE]:
            (out / LOCK_FILE).unlink()
            if created:
                out.rmdir()


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold the run folder's lock; a RunFolderError names the training that holds it."""
    try:
        with run_lock(out, lock_command()):
            yield
    except RunLockedError as exc:
        raise RunFolderError(str(exc)) from None
