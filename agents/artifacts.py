"""Loading a trained policy with its observation normalization, from a run folder, a checkpoint or an rl-zoo3
log folder.

Two forms of a policy live in a run folder (written by :mod:`pivot_gym.agents.saving`):

- the *safe form*, loaded by default: ``policy.pt`` (the policy network's tensors only, read with
  ``torch.load(weights_only=True)``), ``normalization.json`` (the VecNormalize observation
  statistics) and ``manifest.json`` (algorithm, env, policy class and keyword arguments, the
  spaces, and the SHA-256 of both files, binding the weights to their statistics). Loading it
  executes no code from the files.
- SB3's own ``model.zip`` + ``vecnormalize.pkl`` (with the optimizer state: what ``--resume``
  continues from). Both are pickles: loading them runs code from the file, so
  :func:`load_trained` reads them only with ``trust=True``.

Either way the result is a :class:`pivot_gym.agents.trained_agent.TrainedAgent`.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from pivot_gym.agents.algos import ALGOS, algo_class, stacks_raw
from pivot_gym.agents.policy_checks import (
    check_env_fit,
    check_normalization,
    check_policy_kwargs,
    check_space,
    check_weights,
    weights_at_least,
)
from pivot_gym.agents.policy_files import (
    FORMAT,
    INFO_FILE,
    MANIFEST_FILE,
    MODEL_FILE,
    NORM_FILE,
    NORM_JSON,
    POLICY_FILE,
    PolicyFileError,
    UntrustedPolicyError,
    check_manifest,
    plain_file,
    read_json,
)
from pivot_gym.agents.trained_agent import TrainedAgent
from pivot_gym.agents.zoo import load_zoo_policy, zoo_folder

# The errors load_trained raises and the agent it returns belong to its interface.
__all__ = ["PolicyFileError", "TrainedAgent", "UntrustedPolicyError", "load_trained", "policy_form"]


def _load_safe(run_dir: Path, prefix: str, device: str) -> TrainedAgent:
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
    action_history = manifest.get("action_history", False)
    if not isinstance(action_history, bool) or (action_history and frame_stack is None):
        raise PolicyFileError(
            f"{manifest_path}: action_history must be true or false, with a frame_stack; got {action_history!r} "
            f"(frame_stack {frame_stack!r})"
        )
    residual = _residual(manifest.get("residual"), manifest_path)
    policy = _policy(run_dir, prefix, manifest, device)
    # the statistics' shape: one frame's, or the whole stack's where the frames were normalized together
    frame = _frame_shape(tuple(policy.observation_space.shape or ()), frame_stack, manifest_path)
    if frame_stack_raw:
        frame = tuple(policy.observation_space.shape or ())
    norm_path = run_dir / f"{prefix}{NORM_JSON}"
    mean, var, clip, eps = check_normalization(read_json(norm_path), norm_path, frame)
    info_path = run_dir / INFO_FILE
    info = read_json(info_path) if os.path.lexists(info_path) else {}
    try:
        return TrainedAgent(
            policy,
            mean,
            var,
            clip,
            eps,
            manifest["algo"],
            info,
            frame_stack,
            residual,
            frame_stack_raw=frame_stack_raw,
            action_history=action_history,
        )
    except ValueError as exc:
        raise PolicyFileError(f"{manifest_path}: {exc}") from None


def _policy(run_dir: Path, prefix: str, manifest: dict[str, Any], device: str) -> Any:
    """The policy network the manifest describes with policy.pt's weights, every value checked before it is built
    (:mod:`pivot_gym.agents.policy_checks`)."""
    import torch

    manifest_path = run_dir / f"{prefix}{MANIFEST_FILE}"
    algo = manifest.get("algo")
    if algo not in ALGOS:
        raise PolicyFileError(f"{manifest_path}: unknown algorithm {algo!r}; expected one of {list(ALGOS)}")
    policy_cls = algo_class(algo).policy_aliases.get("MlpPolicy")
    if policy_cls is None or policy_cls.__name__ != manifest.get("policy_class"):
        raise PolicyFileError(f"{manifest_path}: policy class {manifest.get('policy_class')!r} is not {algo}'s")
    observation = check_space(manifest.get("observation_space"), manifest_path, "observation_space")
    action = check_space(manifest.get("action_space"), manifest_path, "action_space")
    check_env_fit(manifest, observation, action, manifest_path)
    kwargs = check_policy_kwargs(manifest.get("policy_kwargs"), policy_cls, algo, manifest_path)
    weights_path = plain_file(run_dir, f"{prefix}{POLICY_FILE}")
    try:
        state = torch.load(weights_path, map_location=device, weights_only=True)
    except Exception as exc:  # torch's weights-only unpickler refuses anything but tensors and plain containers
        raise PolicyFileError(f"{weights_path}: cannot read the weights ({type(exc).__name__}: {exc})") from None
    least = weights_at_least(kwargs, algo, int(np.prod(observation.shape)), int(np.prod(action.shape)))
    check_weights(state, weights_path, least, manifest_path, kwargs.get("net_arch"))
    try:
        policy = policy_cls(observation, action, lambda _progress: 0.0, **kwargs)  # no optimizer step is ever taken
        policy.load_state_dict(state, strict=True)
    except (TypeError, ValueError, RuntimeError) as exc:  # SB3's own checks, or weights of another network
        detail = " ".join(str(exc).split())[:300]
        raise PolicyFileError(
            f"{manifest_path}: policy_kwargs {manifest.get('policy_kwargs')!r} and {weights_path.name} do not make "
            f"a {policy_cls.__name__} ({type(exc).__name__}: {detail})"
        ) from None
    policy.set_training_mode(False)
    return policy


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
    info_path = run_dir / INFO_FILE
    info = read_json(info_path) if os.path.lexists(info_path) else {}
    algo = info.get("algo")
    if algo not in ALGOS:
        raise PolicyFileError(f"{info_path}: unknown or missing 'algo' ({algo!r}); expected one of {list(ALGOS)}")
    model = algo_class(algo).load(plain_file(run_dir, f"{prefix}{MODEL_FILE}"), device=device)
    norm_path = run_dir / f"{prefix}{NORM_FILE}"
    mean = var = None
    clip, eps = 10.0, 1e-8
    if os.path.lexists(norm_path):
        with open(plain_file(run_dir, norm_path.name), "rb") as fh:
            vn = pickle.load(fh)  # VecNormalize pickles without its venv; trusted by the caller
        if vn.norm_obs:
            mean, var, clip, eps = vn.obs_rms.mean, vn.obs_rms.var, vn.clip_obs, vn.epsilon
    run_config = info.get("run_config") or {}
    run_config = run_config if isinstance(run_config, dict) else {}
    frame_stack = run_config.get("frame_stack") or None
    residual = _residual(run_config.get("residual"), info_path)
    raw = stacks_raw(algo, frame_stack, norm_path.exists())  # as pivot-gym train stacked it
    return TrainedAgent(model, mean, var, clip, eps, algo, info, frame_stack, residual, frame_stack_raw=raw)


def _zoo_folder(run_dir: Path, prefix: str) -> Any:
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
        model, norm = load_zoo_policy(zoo, device)
        info = {"algo": zoo.algo, "env_id": zoo.env_id, "source": "rl-zoo3", "model_file": str(zoo.model)}
        return TrainedAgent(model, norm["mean"], norm["var"], norm["clip_obs"], norm["epsilon"], zoo.algo, info)
    raise FileNotFoundError(f"no policy in {run_dir} (neither {prefix}{MANIFEST_FILE} nor {prefix}{MODEL_FILE})")
