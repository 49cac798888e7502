"""A training run's folder: never clobbered, every save in it loadable, resumable from its newest complete save.

Layout: ``<run>/`` holds the last save (SB3's ``model.zip`` + ``vecnormalize.pkl``, the safe form
``policy.pt`` + ``normalization.json``, ``manifest.json`` hashing them, written last) and
``train_info.json``; ``<run>/checkpoints/step_<n>/`` holds each periodic save in the same layout, so
a checkpoint is a run folder of its own (the benchmark takes either); ``best_*`` files are the best
evaluated policy with the statistics saved with it. What else a run writes there, and how it is told apart
from a user's files: :mod:`pivot_gym.agents.run_contents`.

Resuming: the newest save whose files all match its manifest is continued, whichever process wrote it and however
that process ended (a first run killed by SIGKILL has no top-level ``train_info.json`` yet; its checkpoints each
have their own). A run killed before its first save is started anew. Before a resumed run replaces its top-level
save, :func:`keep_as_checkpoint` keeps that save as a checkpoint, so that a kill during the final save leaves it.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pivot_gym.agents.policy_files import (
    INFO_FILE,
    MANIFEST_FILE,
    MODEL_FILE,
    PolicyFileError,
    check_manifest,
    read_json,
)
from pivot_gym.agents.run_contents import (
    CHECKPOINTS,
    blocked_entries,
    checkpoint_folder,
    foreign_entries,
    remove_orphans,
    remove_run_files,
)
from pivot_gym.agents.run_lock import LOCK_FILE, RunLockedError, check_unlocked, run_lock
from pivot_gym.agents.stopping import STOP_CALLBACK
from pivot_gym.io import atomic_write, write_json

__all__ = [
    "CHECKPOINTS",
    "UNSAVED",
    "RunFolderError",
    "Save",
    "check_run_folder",
    "check_same_run",
    "config_record",
    "keep_as_checkpoint",
    "latest_save",
    "make_run_folder",
    "newest_save",
    "opened_folders",
    "prepare_run_folder",
    "remove_orphans",
    "resume_point",
    "save_info",
    "start_anew",
]


# The status of a segment whose process ended without its final save (its progress is kept up to its checkpoint).
UNSAVED = "ended without a final save"


class RunFolderError(Exception):
    """The run folder cannot be used as asked (exit status 2 on the command line)."""


@dataclass(frozen=True)
class Save:
    """One consistent save in a run folder: where it is, how many env steps it had seen, the files it lists."""

    folder: Path
    num_timesteps: int
    files: tuple[str, ...] = ()


def _names(out: Path) -> list[str]:
    """The entries of ``out`` but its lock file (a folder holding only that is empty)."""
    return sorted(n for n in os.listdir(out) if n != LOCK_FILE) if out.is_dir() else []


def _listing(names: list[str], limit: int = 6) -> str:
    more = f", ... ({len(names)} entries)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def check_run_folder(out: Path, *, resume: bool, overwrite: bool, locked: bool = False) -> None:
    """Refuse, writing nothing, a run folder that cannot be used as asked: a path that is not a folder; a folder
    that holds anything, unless ``resume`` (continue it) or ``overwrite`` (replace it: only where everything in it is
    a run's); an empty or absent one to ``resume``; one whose lock another training holds (not looked at where
    ``locked``: this process holds it)."""
    out = Path(out)
    if resume and overwrite:
        raise RunFolderError("--resume and --overwrite exclude each other")
    if os.path.lexists(out) and not out.is_dir():
        raise RunFolderError(f"{out} is not a folder: --out names the run's folder")
    try:
        if not locked:
            check_unlocked(out)
    except RunLockedError as exc:
        raise RunFolderError(str(exc)) from None
    names = _names(out)
    if not names:
        if resume:
            raise RunFolderError(f"nothing to resume in {out}: it is empty or does not exist")
        return
    if overwrite:
        foreign = foreign_entries(out)
        if foreign:
            raise RunFolderError(
                f"{out} is not a training run: it holds {_listing(foreign)}, which no run writes. --overwrite "
                "replaces only a run's files; move those away or choose another --out"
            )
    elif resume:
        blocked = blocked_entries(out)
        if blocked:
            raise RunFolderError(
                f"{out} holds {_listing(blocked)} where a run writes its own files (a plain file, or a folder for "
                "checkpoints, eval and tb): move those away to resume it"
            )
    else:
        raise RunFolderError(
            f"{out} is not empty ({_listing([n + ('/' if (out / n).is_dir() else '') for n in names])}): pass "
            "--resume to continue that run, --overwrite to replace it, or choose another --out"
        )


def make_run_folder(out: Path) -> bool:
    """Create ``out`` (and its parents) where it does not exist; whether it was created."""
    out = Path(out)
    if out.is_dir():
        return False
    try:
        out.mkdir(parents=True)
    except OSError as exc:
        raise RunFolderError(f"cannot create the run folder {out}: {exc.strerror or exc}") from None
    return True


def prepare_run_folder(out: Path, *, resume: bool, overwrite: bool) -> None:
    """Check ``out`` again (under the run's lock) and make it ready: a run's files deleted for ``overwrite``, the
    temporary files a killed save left deleted."""
    check_run_folder(out, resume=resume, overwrite=overwrite, locked=True)
    try:
        if overwrite:
            remove_run_files(out)
        remove_orphans(out)
    except OSError as exc:
        raise RunFolderError(f"cannot clear {exc.filename or out}: {exc.strerror or exc}") from None


def latest_save(out: Path) -> Save:
    """The save with the most env steps whose files all match their manifest (the run folder itself
    or one of its checkpoints); an inconsistent save (killed mid-write, files mixed) is skipped."""
    save, problems = _saves(Path(out))
    if save is None:
        detail = f" ({'; '.join(problems)})" if problems else ""
        raise RunFolderError(f"{out} has no consistent save to resume from{detail}")
    return save


def _saves(out: Path) -> tuple[Save | None, list[str]]:
    """The newest consistent save (None: none) and what is wrong with the inconsistent ones."""
    candidates = [out, *sorted((out / CHECKPOINTS).glob("step_*"))]
    saves: list[Save] = []
    problems: list[str] = []
    for folder in candidates:
        if folder.is_symlink() or not os.path.lexists(folder / MANIFEST_FILE):
            continue  # a link is not a run's checkpoint
        try:
            manifest = check_manifest(folder)
        except PolicyFileError as exc:
            problems.append(str(exc))
            continue
        files = tuple(manifest.get("files") or {})
        steps = manifest.get("num_timesteps", 0)
        if MODEL_FILE not in files:
            continue  # a safe-form export only: no optimizer state to continue from
        if not isinstance(steps, int) or isinstance(steps, bool) or steps < 0:
            problems.append(f"{folder / MANIFEST_FILE}: num_timesteps {steps!r} is not a step count")
            continue
        saves.append(Save(folder, steps, files))
    return (max(saves, key=lambda s: (s.num_timesteps, s.folder == out)) if saves else None), problems


def newest_save(out: Path) -> Save | None:
    """The save ``--resume`` would continue (None: none), for a message."""
    return _saves(Path(out))[0] if Path(out).is_dir() else None


def resume_point(out: Path) -> Save | None:
    """The save ``--resume`` continues (:func:`latest_save`), or None where the run stopped before its first save
    (:func:`start_anew` then clears what it wrote). A folder with inconsistent saves only, or with files no run
    writes and no save, is refused. Writes nothing."""
    out = Path(out)
    save, problems = _saves(out)
    if save is not None:
        return save
    if problems:
        raise RunFolderError(
            f"{out} has no consistent save to resume from ({'; '.join(problems)}): --overwrite starts it anew"
        )
    foreign = foreign_entries(out)
    if foreign:
        raise RunFolderError(
            f"{out} holds no complete save to resume from, and {_listing(foreign)}, which no run writes: it is not a "
            "training run's folder"
        )
    return None


def start_anew(out: Path) -> None:
    """Delete what a run that stopped before its first save wrote, so that ``--resume`` trains from step 0."""
    print(f"no complete save in {out} (the run stopped before its first one): training from step 0", file=sys.stderr)
    try:
        remove_run_files(out)
    except OSError as exc:
        raise RunFolderError(f"cannot clear {exc.filename or out}: {exc.strerror or exc}") from None


def save_info(out: Path, save: Save) -> dict[str, Any]:
    """The train_info of ``save``, its segments those that led to it: the progress up to the save of a run that
    ended without its final save (SIGKILL, a power cut, a full disk) recorded as a segment with status
    "ended without a final save"; a segment whose final save did not complete dropped."""
    path = save.folder / INFO_FILE
    try:
        info = read_json(path)
    except PolicyFileError as exc:
        raise RunFolderError(f"{path}: cannot read the run's record ({exc})") from None
    segments = [s for s in info.get("segments", []) if isinstance(s, dict) and isinstance(s.get("to_step"), int)]
    if save.folder == Path(out) and segments and segments[-1]["to_step"] != save.num_timesteps:
        segments.pop()  # its train_info was written, its save was not
    last = segments[-1]["to_step"] if segments else 0
    if save.num_timesteps > last:
        segments.append({"from_step": last, "to_step": save.num_timesteps, "status": UNSAVED, "wall_s": None})
    return {**info, "segments": segments}


def check_same_run(info: dict[str, Any], record: dict[str, Any], out: Path) -> dict[str, Any]:
    """``info`` (a save's train_info), after checking that it was trained with ``record``'s settings."""
    before = info.get("run_config")
    if not isinstance(before, dict):
        raise RunFolderError(f"{out}: its train_info.json has no run_config to compare this run's settings with")
    differ = sorted(k for k in set(before) | set(record) if before.get(k) != record.get(k))
    if differ:
        detail = "; ".join(f"{k}: was {before.get(k)!r}, now {record.get(k)!r}" for k in differ)
        raise RunFolderError(f"{out} was trained with other settings ({detail}): resume it with the same ones")
    return info


def _link_or_copy(source: Path) -> Any:
    def write(tmp: str) -> None:
        os.unlink(tmp)
        try:
            os.link(source, tmp)  # the same bytes at no cost; a later save replaces the name, not the file
        except OSError:
            shutil.copyfile(source, tmp)

    return write


def keep_as_checkpoint(out: Path, save: Save, info: dict[str, Any]) -> None:
    """Keep the top-level ``save`` (with ``info``, its train_info) as the checkpoint of its step count, unless one
    is there: a resumed run replaces the top-level files at its end, and a kill then must leave a save to resume."""
    out = Path(out)
    if save.folder != out:
        return
    folder = checkpoint_folder(out, save.num_timesteps)
    if os.path.lexists(folder / MANIFEST_FILE):
        try:
            check_manifest(folder)
            return
        except PolicyFileError:
            pass  # an inconsistent checkpoint of that step: replaced below, manifest last
    try:
        write_json(folder / INFO_FILE, {**info, "status": "checkpoint", "timesteps_done": save.num_timesteps})
        for name in (*save.files, MANIFEST_FILE):
            atomic_write(folder / name, _link_or_copy(out / name))
    except OSError as exc:
        raise RunFolderError(f"cannot keep {out}'s save as {folder}: {exc.strerror or exc}") from None


def _trained_by(cfg: Any, key: str) -> Any:
    """The config's ``key`` as it shapes training: the callbacks without the early stop."""
    value = getattr(cfg, key, None)
    if key == "callback" and value:
        value = [spec for spec in value if spec[0] != STOP_CALLBACK]
    return value


def config_record(cfg: Any, seed: int) -> dict[str, Any]:
    """What fixes a run's training (compared on --resume, so two runs never mix in one folder)."""
    return {
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "seed": seed,
        "n_envs": cfg.n_envs,
        "policy": cfg.policy,
        "normalize": cfg.normalize,
        "env_kwargs": json.loads(json.dumps(cfg.env_kwargs, default=str)),
        "algo_kwargs": json.loads(json.dumps(cfg.algo_kwargs, default=str)),
        # rl-zoo3 keys, only where a config sets them (so records of runs without them stay as they were); the
        # early stop changes where a run ends, not its training, so it is recorded beside (train_info's
        # stop_at_success) and a run may be resumed under another stop rule
        **{
            key: json.loads(json.dumps(value))
            for key in ("env_wrapper", "callback", "frame_stack")
            if (value := _trained_by(cfg, key))
        },
        **({"residual": cfg.residual.to_json()} if getattr(cfg, "residual", None) is not None else {}),
    }


@contextlib.contextmanager
def opened_folders(folders: Sequence[Path], overwrite: bool, command: str) -> Iterator[None]:
    """New runs' folders (no resume): every one checked before any is written, then created, locked for
    ``command`` while the caller trains, and cleared for ``overwrite``. Raises RunFolderError before anything is
    written where a folder cannot be used."""
    for folder in folders:
        check_run_folder(folder, resume=False, overwrite=overwrite)
    with contextlib.ExitStack() as stack:
        for folder in folders:
            make_run_folder(folder)
            try:
                stack.enter_context(run_lock(folder, command))
            except RunLockedError as exc:
                raise RunFolderError(str(exc)) from None
            prepare_run_folder(folder, resume=False, overwrite=overwrite)
        yield
