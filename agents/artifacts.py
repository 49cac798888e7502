"""Saving and loading a trained policy with its observation normalization.

Two forms of a policy live in a run folder:

- the *safe form*, loaded by default: ``policy.pt`` (the policy network's tensors only, read with
  ``torch.load(weights_only=True)``), ``normalization.json`` (the VecNormalize observation
  statistics) and ``manifest.json`` (algorithm, env, policy class and keyword arguments, the
  spaces, and the SHA-256 of both files, binding the weights to their statistics). Loading it
  executes no code from the files.
- SB3's own ``model.zip`` + ``vecnormalize.pkl`` (with the optimizer state: what ``--resume``
  continues from). Both are pickles: loading them runs code from the file, so
  :func:`load_trained` reads them only with ``trust=True``.

Every file is written atomically; the manifest is written last, so a folder with a manifest
whose hashes match is a complete policy.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pivot_gym.io import atomic_write, write_json

__all__ = [
    "MANIFEST_FILE",
    "PolicyFileError",
    "TrainedAgent",
    "UntrustedPolicyError",
    "check_manifest",
    "load_trained",
    "policy_form",
    "save_artifacts",
    "save_policy",
]

MODEL_FILE = "model.zip"
NORM_FILE = "vecnormalize.pkl"
INFO_FILE = "train_info.json"
POLICY_FILE = "policy.pt"
NORM_JSON = "normalization.json"
MANIFEST_FILE = "manifest.json"
FORMAT = "pivot-gym-policy/1"
# Config keys that change what the policy observes, recorded in the manifest. TrainedAgent stacks frames itself
# (as VecFrameStack over VecNormalize, or under it: frame_stack_raw); a policy trained with an env_wrapper is
# refused (its wrapper is code).
OBSERVATION_WRAPPERS = ("env_wrapper", "frame_stack", "frame_stack_raw", "residual")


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


def _space(space: Any) -> dict[str, Any]:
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


def _box(spec: Mapping[str, Any]) -> Any:
    from gymnasium import spaces

    dtype = np.dtype(spec["dtype"])
    return spaces.Box(np.array(spec["low"], dtype), np.array(spec["high"], dtype), tuple(spec["shape"]), dtype)


def _policy_kwargs_json(kwargs: Mapping[str, Any]) -> dict[str, Any]:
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


def _policy_kwargs_from_json(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    import torch

    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if isinstance(value, dict) and set(value) == {"torch.nn"}:
            cls = getattr(torch.nn, str(value["torch.nn"]), None)
            if not (isinstance(cls, type) and issubclass(cls, torch.nn.Module)):
                raise PolicyFileError(f"policy_kwargs[{key!r}]: {value['torch.nn']!r} is not a torch.nn module")
            out[key] = cls
        else:
            out[key] = value
    return out


def save_policy(
    model: Any,
    out_dir: Path,
    vec_normalize: Any | None = None,
    prefix: str = "",
    env: Mapping[str, Any] | None = None,
    also: tuple[Path, ...] = (),
) -> Path:
    """Write the safe form (``<prefix>policy.pt``, ``<prefix>normalization.json``) and the manifest
    last; ``env`` records the env id and kwargs, ``also`` lists more files of this save to hash."""
    import torch

    out_dir = Path(out_dir)
    # Serialized in memory first: torch.save(obj, path) names the archive's root folder after the (temporary,
    # random) file name, so the same weights would give a different file, and SHA-256, at every save.
    weights = io.BytesIO()
    torch.save(model.policy.state_dict(), weights)
    data = weights.getvalue()

    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data)

    policy_path = atomic_write(out_dir / f"{prefix}{POLICY_FILE}", write)
    norm: dict[str, Any] = {"norm_obs": False}
    if vec_normalize is not None and vec_normalize.norm_obs:
        rms = vec_normalize.obs_rms
        norm = {
            "norm_obs": True,
            "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
            "var": np.asarray(rms.var, dtype=np.float64).tolist(),
            "count": float(rms.count),
            "clip_obs": float(vec_normalize.clip_obs),
            "epsilon": float(vec_normalize.epsilon),
        }
    norm_path = write_json(out_dir / f"{prefix}{NORM_JSON}", norm)
    from pivot_gym.agents.config import algo_name

    manifest = {
        "format": FORMAT,
        "algo": algo_name(model),
        "env_id": (env or {}).get("env_id"),
        "env_kwargs": (env or {}).get("env_kwargs", {}),
        # rl-zoo3 observation changes, where training used them (the loader refuses such a policy)
        **{key: value for key, value in (env or {}).items() if key in OBSERVATION_WRAPPERS},
        "policy_class": type(model.policy).__name__,
        "policy_kwargs": _policy_kwargs_json(model.policy_kwargs),
        "observation_space": _space(model.observation_space),
        "action_space": _space(model.action_space),
        "num_timesteps": int(model.num_timesteps),
        "files": {path.name: sha256(path) for path in (policy_path, norm_path, *also)},
        "versions": _versions(),
    }
    return write_json(out_dir / f"{prefix}{MANIFEST_FILE}", manifest)


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    from pivot_gym import __version__

    return {"pivot_gym": __version__, "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}


def save_artifacts(
    model: Any,
    out_dir: Path,
    vec_normalize: Any | None = None,
    prefix: str = "",
    env: Mapping[str, Any] | None = None,
) -> Path:
    """Atomically write both forms, SB3's ``model.zip`` (+ ``vecnormalize.pkl``) and the safe form,
    with one manifest (written last) that hashes all of them; returns the manifest's path."""
    out_dir = Path(out_dir)
    # SB3 appends ".zip" to a path without a suffix; the temporary name ends in ".tmp".
    written = [atomic_write(out_dir / f"{prefix}{MODEL_FILE}", lambda tmp: model.save(tmp))]
    if vec_normalize is not None:
        written.append(atomic_write(out_dir / f"{prefix}{NORM_FILE}", lambda tmp: vec_normalize.save(tmp)))
    return save_policy(model, out_dir, vec_normalize, prefix, env, also=tuple(written))


def check_manifest(run_dir: Path, prefix: str = "", names: tuple[str, ...] = ()) -> dict[str, Any]:
    """The manifest of a save, after checking that each file in ``names`` (default: all it lists)
    exists and has the recorded SHA-256; the error names the file that does not match."""
    manifest_path = Path(run_dir) / f"{prefix}{MANIFEST_FILE}"
    manifest = _read_json(manifest_path)
    files = manifest.get("files") or {}
    for name in names or tuple(files):
        path = Path(run_dir) / name
        if not path.exists():
            raise PolicyFileError(f"{path}: missing (listed in {manifest_path.name})")
        if files.get(name) != sha256(path):
            raise PolicyFileError(
                f"{path}: its SHA-256 does not match {manifest_path.name}: the file was changed or comes from "
                "another save (model and statistics must come from the same save)"
            )
    return manifest


class TrainedAgent:
    """A trained SB3 policy behind the same ``predict`` protocol as the scripted baselines.

    Observations are normalized with the statistics saved at training time (frozen), so the
    policy sees what it saw in training. ``model`` is an SB3 model or policy (both ``predict``).
    ``frame_stack`` k (rl-zoo3's key): the policy sees the last k normalized observations side by side,
    oldest first, zeros before the episode's first, as SB3's VecFrameStack over VecNormalize builds them;
    with ``frame_stack_raw`` (an off-policy training run, agents/config.py ``TrainConfig.stack_raw``) the last
    k raw observations, normalized together, as VecNormalize over VecFrameStack builds them. The stack is
    ``predict``'s state, reset where ``episode_start`` is true (or when no state is given). ``residual`` (a
    :class:`pivot_gym.agents.residual.ResidualSpec`): the policy corrects that controller's action and sees it
    appended to each observation; the state is then the controller's memory, or (memory, stack) with a
    frame stack too.
    """

    def __init__(
        self,
        model: Any,
        obs_mean: np.ndarray | None,
        obs_var: np.ndarray | None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str = "",
        info: dict | None = None,
        frame_stack: int | None = None,
        residual: Any = None,
        frame_stack_raw: bool = False,
    ) -> None:
        if frame_stack_raw and frame_stack is None:
            raise ValueError("frame_stack_raw needs a frame_stack")
        self.model = model
        self.obs_mean = obs_mean
        self.obs_var = obs_var
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.name = name
        self.info = info or {}
        self.frame_stack = frame_stack
        self.frame_stack_raw = frame_stack_raw
        self.residual = residual
        self._base = residual.base_agent() if residual is not None else None

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_mean is None or self.obs_var is None:
            return obs
        norm = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(norm, -self.clip_obs, self.clip_obs).astype(np.float32)

    def policy_input(
        self, observation: np.ndarray, state: Any, episode_start: Any
    ) -> tuple[np.ndarray, Any, np.ndarray | None]:
        """(what the network sees, the new state, the residual's controller action or None): the normalized
        observation; with ``residual`` the observation with the controller's action appended; with
        ``frame_stack`` the stack of the last k of them (see the class doc for the state)."""
        base = None
        memory, stack = self._split_state(state)
        frame = np.asarray(observation)
        if self._base is not None:
            from pivot_gym.agents.residual import augment

            base, memory = self._base.predict(frame, memory, episode_start)
            frame = augment(frame, base)
        if self.frame_stack is None:
            return self.normalize_obs(frame), memory, base
        stack = self._push(stack, frame if self.frame_stack_raw else self.normalize_obs(frame), episode_start)
        inputs = self.normalize_obs(stack) if self.frame_stack_raw else stack
        inputs = inputs if frame.ndim == 2 else inputs[0]
        return inputs, ((memory, stack) if self.residual is not None else stack), base

    def _split_state(self, state: Any) -> tuple[Any, Any]:
        """(the controller's memory, the frame stack) from ``predict``'s state, whose form the policy fixes: the
        memory alone (a residual), the stack alone (a frame stack), or both as a pair (anything else is taken as
        the memory); None parts start anew."""
        if self.residual is None:
            return None, state
        if self.frame_stack is None:
            return state, None
        return state if isinstance(state, tuple) else (state, None)

    def _push(self, stack: Any, frame: np.ndarray, episode_start: Any) -> np.ndarray:
        """The last k frames, one row per env: ``frame`` appended, the oldest dropped, zeros before an episode's
        first (a new stack where ``stack`` is not one of this shape)."""
        assert self.frame_stack is not None
        rows = np.asarray(frame, np.float32).reshape(-1, frame.shape[-1])
        n, d = rows.shape
        if not isinstance(stack, np.ndarray) or stack.shape != (n, self.frame_stack * d):
            stack = np.zeros((n, self.frame_stack * d), dtype=np.float32)
        else:
            stack = np.roll(stack, -d, axis=1)
            if episode_start is not None:
                stack[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        stack[:, -d:] = rows
        return stack

    def finish(self, actions: np.ndarray, base: np.ndarray | None, observation: np.ndarray) -> np.ndarray:
        """The action applied: the network's, or for a residual policy the controller's plus the correction
        (gated by ``observation``, the raw one the policy acted on, if the spec has a gate)."""
        if base is None:
            return actions
        from pivot_gym.agents.residual import combine

        weight = self.residual.weight(observation)
        return combine(np.asarray(base).reshape(np.shape(actions)), actions, self.residual.scale, weight)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if self.frame_stack is None and self.residual is None:
            return self.model.predict(
                self.normalize_obs(np.asarray(observation)), state, episode_start, deterministic=deterministic
            )
        inputs, new_state, base = self.policy_input(observation, state, episode_start)
        actions, _ = self.model.predict(inputs, None, episode_start, deterministic=deterministic)
        return self.finish(actions, base, observation), new_state


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise PolicyFileError(f"{path}: cannot read it ({exc})") from None
    if not isinstance(data, dict):
        raise PolicyFileError(f"{path}: expected a JSON object")
    return data


def _load_safe(run_dir: Path, prefix: str, device: str) -> TrainedAgent:
    import torch

    from pivot_gym.agents.config import ALGOS, algo_class

    manifest_path = run_dir / f"{prefix}{MANIFEST_FILE}"
    manifest = check_manifest(run_dir, prefix, (f"{prefix}{POLICY_FILE}", f"{prefix}{NORM_JSON}"))
    if manifest.get("format") != FORMAT:
        raise PolicyFileError(f"{manifest_path}: format {manifest.get('format')!r}, expected {FORMAT!r}")
    if manifest.get("env_wrapper"):
        raise PolicyFileError(
            f"{manifest_path}: trained with env_wrapper={manifest['env_wrapper']!r}; its observations are not "
            "PivotEnv's (a wrapper is code, which the safe form does not load)"
        )
    frame_stack = manifest.get("frame_stack") or None
    whole = isinstance(frame_stack, int) and not isinstance(frame_stack, bool)
    if frame_stack is not None and (not whole or frame_stack < 1):
        raise PolicyFileError(f"{manifest_path}: frame_stack {frame_stack!r} is not a whole number >= 1")
    frame_stack_raw = manifest.get("frame_stack_raw", False)
    if not isinstance(frame_stack_raw, bool) or (frame_stack_raw and frame_stack is None):
        raise PolicyFileError(
            f"{manifest_path}: frame_stack_raw must be true or false, with a frame_stack; got "
            f"{frame_stack_raw!r} (frame_stack {frame_stack!r})"
        )
    residual = _residual(manifest.get("residual"), manifest_path)
    algo = manifest.get("algo")
    if algo not in ALGOS:
        raise PolicyFileError(f"{manifest_path}: unknown algorithm {algo!r}; expected one of {list(ALGOS)}")
    cls = algo_class(algo)
    policy_cls = cls.policy_aliases.get("MlpPolicy")
    if policy_cls is None or policy_cls.__name__ != manifest.get("policy_class"):
        raise PolicyFileError(f"{manifest_path}: policy class {manifest.get('policy_class')!r} is not {algo}'s")
    policy = policy_cls(
        _box(manifest["observation_space"]),
        _box(manifest["action_space"]),
        lambda _progress: 0.0,  # no optimizer step is ever taken on a loaded policy
        **_policy_kwargs_from_json(manifest.get("policy_kwargs") or {}),
    )
    state = torch.load(run_dir / f"{prefix}{POLICY_FILE}", map_location=device, weights_only=True)
    policy.load_state_dict(state, strict=True)
    policy.set_training_mode(False)
    norm = _read_json(run_dir / f"{prefix}{NORM_JSON}")
    mean = var = None
    clip, eps = 10.0, 1e-8
    if norm.get("norm_obs"):
        mean, var = np.asarray(norm["mean"], np.float64), np.asarray(norm["var"], np.float64)
        clip, eps = float(norm["clip_obs"]), float(norm["epsilon"])
    # the statistics' shape: one frame's, or the whole stack's where the frames were normalized together
    frame = _frame_shape(tuple(policy.observation_space.shape or ()), frame_stack, manifest_path)
    if frame_stack_raw:
        frame = tuple(policy.observation_space.shape or ())
    if (
        mean is not None
        and var is not None
        and (mean.shape != frame or var.shape != frame or not np.all(np.isfinite(var)) or not math.isfinite(clip))
    ):
        raise PolicyFileError(f"{run_dir / f'{prefix}{NORM_JSON}'}: statistics do not fit the observation space")
    info_path = run_dir / INFO_FILE
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    try:
        return TrainedAgent(
            policy, mean, var, clip, eps, algo, info, frame_stack, residual, frame_stack_raw=frame_stack_raw
        )
    except ValueError as exc:
        raise PolicyFileError(f"{manifest_path}: {exc}") from None


def _residual(value: Any, where: Path) -> Any:
    """The residual spec a policy was trained with (None: a plain policy)."""
    if not value:
        return None
    from pivot_gym.agents.residual import ResidualSpec

    try:
        return ResidualSpec.from_mapping(f"{where}: residual", value)
    except ValueError as exc:
        raise PolicyFileError(str(exc)) from None


def _frame_shape(shape: tuple[int, ...], frame_stack: int | None, where: Path) -> tuple[int, ...]:
    """The shape of one observation of a policy whose input is ``frame_stack`` of them side by side."""
    if frame_stack is None:
        return shape
    if len(shape) != 1 or shape[0] % frame_stack:
        raise PolicyFileError(f"{where}: observation space {shape} is not {frame_stack} stacked frames")
    return (shape[0] // frame_stack,)


def _load_pickled(run_dir: Path, prefix: str, device: str) -> TrainedAgent:
    from pivot_gym.agents.config import ALGOS, algo_class, stacks_raw

    info_path = run_dir / INFO_FILE
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    algo = info.get("algo")
    if algo not in ALGOS:
        raise PolicyFileError(f"{info_path}: unknown or missing 'algo' ({algo!r}); expected one of {list(ALGOS)}")
    model = algo_class(algo).load(run_dir / f"{prefix}{MODEL_FILE}", device=device)
    norm_path = run_dir / f"{prefix}{NORM_FILE}"
    mean = var = None
    clip, eps = 10.0, 1e-8
    if norm_path.exists():
        with open(norm_path, "rb") as fh:
            vn = pickle.load(fh)  # VecNormalize pickles without its venv; trusted by the caller
        if vn.norm_obs:
            mean, var, clip, eps = vn.obs_rms.mean, vn.obs_rms.var, vn.clip_obs, vn.epsilon
    run_config = info.get("run_config") or {}
    frame_stack = run_config.get("frame_stack") or None
    residual = _residual(run_config.get("residual"), info_path)
    raw = stacks_raw(algo, frame_stack, norm_path.exists())  # as pivot-gym train stacked it
    return TrainedAgent(model, mean, var, clip, eps, algo, info, frame_stack, residual, frame_stack_raw=raw)


def _zoo_folder(run_dir: Path, prefix: str) -> Any:
    from pivot_gym.agents.zoo import zoo_folder

    try:
        return zoo_folder(run_dir, prefix)
    except ValueError as exc:
        raise PolicyFileError(str(exc)) from None


def policy_form(run_dir: Path, prefix: str = "") -> str | None:
    """How ``run_dir`` holds a policy, in the order :func:`load_trained` tries them: "safe" (manifest.json),
    "pickled" (SB3's model.zip), "zoo" (an rl-zoo3 log folder), or None. A zoo folder of an algorithm
    pivot-gym does not load counts as "zoo" (loading then says why)."""
    if (run_dir / f"{prefix}{MANIFEST_FILE}").exists():
        return "safe"
    if (run_dir / f"{prefix}{MODEL_FILE}").exists():
        return "pickled"
    try:
        return "zoo" if _zoo_folder(run_dir, prefix) is not None else None
    except PolicyFileError:
        return "zoo"


def load_trained(run_dir: str | Path, *, prefix: str = "", trust: bool = False, device: str = "cpu") -> TrainedAgent:
    """Load the policy saved in ``run_dir`` (a run folder or one of its checkpoints).

    ``prefix="best_"`` loads the best evaluated policy, with the statistics saved with it. The safe
    form is used when present; SB3's pickled ``model.zip`` only with ``trust=True``, and so an rl-zoo3 log folder
    (``logs/<algo>/<env id>_<n>/``: ``<env id>.zip`` or ``best_model.zip`` with ``<env id>/vecnormalize.pkl``).
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"no run folder {run_dir}")
    form = policy_form(run_dir, prefix)
    if form == "safe":
        return _load_safe(run_dir, prefix, device)
    if form == "pickled":
        if not trust:
            raise UntrustedPolicyError(
                f"{run_dir} holds only SB3's pickled {prefix}{MODEL_FILE}: loading it runs code from the file. "
                "Load it only if you trust where it came from (--trust)."
            )
        return _load_pickled(run_dir, prefix, device)
    zoo = _zoo_folder(run_dir, prefix) if form == "zoo" else None
    if zoo is not None:
        if not trust:
            raise UntrustedPolicyError(
                f"{run_dir} is an rl-zoo3 log folder: its {zoo.model.name} and vecnormalize.pkl are SB3 pickles and "
                "loading them runs code from the files. Load it only if you trust where it came from (--trust)."
            )
        from pivot_gym.agents.zoo import load_zoo_policy

        model, norm = load_zoo_policy(zoo, device)
        info = {"algo": zoo.algo, "env_id": zoo.env_id, "source": "rl-zoo3", "model_file": str(zoo.model)}
        return TrainedAgent(model, norm["mean"], norm["var"], norm["clip_obs"], norm["epsilon"], zoo.algo, info)
    raise FileNotFoundError(f"no policy in {run_dir} (neither {prefix}{MANIFEST_FILE} nor {prefix}{MODEL_FILE})")
