"""The files of a saved policy: their names, the manifest that binds them, and the JSON forms of what it records.

A save writes ``policy.pt`` (the network's tensors), ``normalization.json`` (the observation statistics), SB3's
``model.zip`` (+ ``vecnormalize.pkl``) where training wrote them, and ``manifest.json`` last, with the SHA-256
of each: :func:`check_manifest` tells a complete save from a killed or mixed one. A prefix (``best_``) names a
second save in the same folder.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "FORMAT",
    "INFO_FILE",
    "MANIFEST_FILE",
    "MODEL_FILE",
    "NORM_FILE",
    "NORM_JSON",
    "OBSERVATION_WRAPPERS",
    "POLICY_FILE",
    "REPLAY_BUFFER_FILE",
    "PolicyFileError",
    "UntrustedPolicyError",
    "check_manifest",
    "plain_file",
    "policy_kwargs_json",
    "read_json",
    "sha256",
    "space_json",
]

MODEL_FILE = "model.zip"
NORM_FILE = "vecnormalize.pkl"
INFO_FILE = "train_info.json"
POLICY_FILE = "policy.pt"
NORM_JSON = "normalization.json"
MANIFEST_FILE = "manifest.json"
# SAC's replay buffer, saved (and listed in the manifest) when a run is stopped, so that a resumed run continues it.
REPLAY_BUFFER_FILE = "replay_buffer.pkl"
# The largest JSON file a policy folder may hold (a manifest or statistics file is a few kB).
MAX_JSON_BYTES = 16 * 2**20
FORMAT = "pivot-gym-policy/1"
# Config keys that change what the policy observes, recorded in the manifest. TrainedAgent stacks frames itself
# (as VecFrameStack over VecNormalize, or under it: frame_stack_raw); a policy trained with an env_wrapper is
# refused (its wrapper is code).
OBSERVATION_WRAPPERS = ("env_wrapper", "frame_stack", "frame_stack_raw", "residual", "action_history")


class PolicyFileError(ValueError):
    """A policy folder that is incomplete or whose files do not belong together."""


class UntrustedPolicyError(PolicyFileError):
    """Only a pickled SB3 model is there, and loading it would run code from the file."""


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def space_json(space: Any) -> dict[str, Any]:
    """A gymnasium Box as JSON (the only space the policies here use)."""
    from gymnasium import spaces

    if not isinstance(space, spaces.Box):
        raise TypeError(f"only Box spaces can be saved in the safe form, got {space}")
    return {
        "low": space.low.tolist(),
        "high": space.high.tolist(),
        "shape": list(space.shape),
        "dtype": str(space.dtype),
    }


def policy_kwargs_json(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Policy keyword arguments as JSON; torch.nn classes by name (e.g. activation_fn: "Tanh")."""
    import torch

    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if isinstance(value, type) and issubclass(value, torch.nn.Module):
            out[key] = {"torch.nn": value.__name__}
        else:
            json.dumps(value)  # raises TypeError for anything that does not round-trip
            out[key] = value
    return out


def plain_file(folder: Path, name: str) -> Path:
    """``folder / name``, after checking that it is a regular file inside ``folder`` (a symbolic link is followed
    only where it stays inside): nothing else, a device, a FIFO, a folder or a file elsewhere, is read through a
    policy folder. Raises FileNotFoundError where nothing is there, PolicyFileError where it is not such a file."""
    path = Path(folder) / name
    if not os.path.lexists(path):
        raise FileNotFoundError(f"{path}: missing")
    try:
        real = path.resolve(strict=True)
        inside = real.is_relative_to(Path(folder).resolve(strict=True))
        regular = stat.S_ISREG(real.stat().st_mode)
    except (OSError, RuntimeError):  # a dangling link, a loop of links
        inside = regular = False
    if not (inside and regular):
        raise PolicyFileError(f"{path}: not a plain file in {folder} (a policy folder's files are its own)")
    return path


def _file_names(manifest: Mapping[str, Any], manifest_path: Path) -> dict[str, str]:
    """The manifest's ``files``: file name -> SHA-256, each a plain name in the manifest's folder."""
    files = manifest.get("files") or {}
    if not isinstance(files, dict) or not all(isinstance(h, str) for h in files.values()):
        raise PolicyFileError(f"{manifest_path}: files must be an object of file name -> SHA-256, got {files!r:.200}")
    for name in files:
        if not name or name in (".", "..") or os.sep in name or (os.altsep and os.altsep in name) or "\0" in name:
            raise PolicyFileError(
                f"{manifest_path}: {name!r} is not a file name (a manifest lists files of its own folder)"
            )
    return files


def check_manifest(run_dir: Path, prefix: str = "", names: tuple[str, ...] = ()) -> dict[str, Any]:
    """The manifest of a save, after checking that each file in ``names`` (default: all it lists)
    exists and has the recorded SHA-256; the error names the file that does not match."""
    manifest_path = Path(run_dir) / f"{prefix}{MANIFEST_FILE}"
    manifest = read_json(manifest_path)
    files = _file_names(manifest, manifest_path)
    for name in names or tuple(files):
        try:
            path = plain_file(Path(run_dir), name)
        except FileNotFoundError:
            raise PolicyFileError(f"{Path(run_dir) / name}: missing (listed in {manifest_path.name})") from None
        if files.get(name) != sha256(path):
            raise PolicyFileError(
                f"{path}: its SHA-256 does not match {manifest_path.name}: the file was changed or comes from "
                "another save (model and statistics must come from the same save)"
            )
    return manifest


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from a plain file of at most MAX_JSON_BYTES in its folder (see :func:`plain_file`)."""
    path = Path(path)
    try:
        plain = plain_file(path.parent, path.name)
    except FileNotFoundError:
        raise PolicyFileError(f"{path}: cannot read it (no such file)") from None
    try:
        with open(plain, "rb") as fh:
            text = fh.read(MAX_JSON_BYTES + 1)
        if len(text) > MAX_JSON_BYTES:
            raise ValueError(f"larger than {MAX_JSON_BYTES} bytes")
        data = json.loads(text)
    except (OSError, ValueError, RecursionError) as exc:
        raise PolicyFileError(f"{path}: cannot read it ({exc})") from None
    if not isinstance(data, dict):
        raise PolicyFileError(f"{path}: expected a JSON object")
    return data
