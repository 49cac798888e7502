"""Saving and loading a trained policy with its observation normalization.

A run directory holds ``model.zip`` (SB3), ``vecnormalize.pkl`` (the VecNormalize statistics,
when training normalized observations) and ``train_info.json``. Both files are written
atomically, so an interrupted save never leaves a truncated model behind.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from pivot_gym.io import atomic_write

__all__ = ["TrainedAgent", "load_trained", "save_artifacts"]

MODEL_FILE = "model.zip"
NORM_FILE = "vecnormalize.pkl"
INFO_FILE = "train_info.json"


def save_artifacts(model: Any, out_dir: Path, vec_normalize: Any | None = None, prefix: str = "") -> None:
    """Atomically write ``<prefix>model.zip`` (+ ``<prefix>vecnormalize.pkl``) into ``out_dir``."""
    out_dir = Path(out_dir)
    # SB3 appends ".zip" to a path without a suffix; the temporary name ends in ".tmp".
    atomic_write(out_dir / f"{prefix}{MODEL_FILE}", lambda tmp: model.save(tmp))
    if vec_normalize is not None:
        atomic_write(out_dir / f"{prefix}{NORM_FILE}", lambda tmp: vec_normalize.save(tmp))


class TrainedAgent:
    """A trained SB3 model behind the same ``predict`` protocol as the scripted baselines.

    Observations are normalized with the statistics saved at training time (frozen), so the
    policy sees what it saw in training.
    """

    def __init__(
        self,
        model: Any,
        obs_rms: Any | None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str = "",
        info: dict | None = None,
    ) -> None:
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.name = name
        self.info = info or {}

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        norm = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(norm, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        return self.model.predict(
            self.normalize_obs(np.asarray(observation)), state, episode_start, deterministic=deterministic
        )


def load_trained(run_dir: str | Path, *, model_file: str = MODEL_FILE, device: str = "cpu") -> TrainedAgent:
    """Load ``model.zip`` and, if present, ``vecnormalize.pkl`` from ``run_dir``."""
    from pivot_gym.agents.config import ALGOS, algo_class

    run_dir = Path(run_dir)
    info_path = run_dir / INFO_FILE
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    algo = info.get("algo")
    path = run_dir / model_file
    if not path.exists():
        raise FileNotFoundError(f"no {model_file} in {run_dir}")
    if algo not in ALGOS:
        raise ValueError(f"{info_path}: unknown or missing 'algo' ({algo!r}); expected one of {sorted(ALGOS)}")
    model = algo_class(algo).load(path, device=device)
    norm_path = run_dir / NORM_FILE
    obs_rms, clip_obs, eps = None, 10.0, 1e-8
    if norm_path.exists():
        with open(norm_path, "rb") as fh:
            vn = pickle.load(fh)  # VecNormalize pickles without its venv
        if vn.norm_obs:
            obs_rms, clip_obs, eps = vn.obs_rms, vn.clip_obs, vn.epsilon
    return TrainedAgent(model, obs_rms, clip_obs, eps, name=algo, info=info)
