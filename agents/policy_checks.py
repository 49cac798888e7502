"""The checks of a safe-form policy's contents, run by the loader before it builds anything: a folder whose files
match their manifest can still hold values no training writes (a negative variance, an unknown keyword argument, a
network wider than its weights file, a space the env does not have). Each check raises
:class:`~pivot_gym.agents.policy_files.PolicyFileError` naming the file, the key and the value, so that a bad policy
is refused where it is loaded, never in the middle of a benchmark."""

from __future__ import annotations

import inspect
import itertools
import math
import reprlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pivot_gym.agents.policy_files import PolicyFileError

__all__ = [
    "check_env_fit",
    "check_normalization",
    "check_policy_kwargs",
    "check_space",
    "check_weights",
    "weights_at_least",
]

# Keyword arguments a policy file may give (the others of SB3's policies take classes or schedules, which a JSON
# manifest does not hold); each must also be one of the policy class's own.
_BOOL_KWARGS = ("ortho_init", "use_sde", "full_std", "use_expln", "squash_output", "share_features_extractor")
_NUMBER_KWARGS = ("log_std_init", "clip_mean")
_DICT_KWARGS = ("optimizer_kwargs",)
_FIXED = ("observation_space", "action_space", "lr_schedule")
# SB3's net_arch where a policy file gives none.
_DEFAULT_NET_ARCH = {"ppo": [64, 64], "sac": [256, 256]}
_SPACE_DTYPES = ("float32", "float64")


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlist = _REPR.maxdict = 8


def _short(value: Any) -> str:
    """``value``'s repr, shortened (a crafted file can hold anything)."""
    return _REPR.repr(value)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_normalization(norm: Mapping[str, Any], path: Path, frame: tuple[int, ...]) -> tuple[Any, Any, float, float]:
    """(mean, var, clip_obs, epsilon) of a normalization.json (mean and var None where it does not normalize);
    ``frame`` is the shape of what the statistics normalize."""
    if "norm_obs" not in norm:
        raise PolicyFileError(f"{path}: norm_obs is missing")
    norm_obs = norm["norm_obs"]
    if not isinstance(norm_obs, bool):
        raise PolicyFileError(f"{path}: norm_obs is {_short(norm_obs)}; expected true or false")
    if not norm_obs:
        return None, None, 10.0, 1e-8
    size = int(np.prod(frame))
    arrays = []
    for key in ("mean", "var"):
        values = norm.get(key)
        if not isinstance(values, list) or len(values) != size:
            count = f"{len(values)} values" if isinstance(values, list) else _short(values)
            raise PolicyFileError(f"{path}: {key} is {count}; the observation {frame} has {size}")
        for i, x in enumerate(values):
            if not _number(x) or (key == "var" and x < 0):
                need = "a finite number >= 0 (a variance)" if key == "var" else "a finite number"
                raise PolicyFileError(f"{path}: {key}[{i}] is {_short(x)}; expected {need}")
        arrays.append(np.asarray(values, np.float64).reshape(frame))
    scalars = []
    for key in ("clip_obs", "epsilon"):
        if key not in norm:
            raise PolicyFileError(f"{path}: {key} is missing")
        x = norm[key]
        if not _number(x) or x <= 0:
            raise PolicyFileError(f"{path}: {key} is {_short(x)}; expected a finite number > 0")
        scalars.append(float(x))
    return arrays[0], arrays[1], scalars[0], scalars[1]


def check_space(spec: Any, path: Path, key: str) -> Any:
    """The gymnasium Box a manifest's ``key`` (observation_space or action_space) describes: a float dtype, a shape
    of whole numbers and finite bounds, one per element, low <= high."""
    from gymnasium import spaces

    where = f"{path}: {key} {_short(spec)}"
    if not isinstance(spec, dict) or not {"low", "high", "shape", "dtype"} <= set(spec):
        raise PolicyFileError(f"{where}: expected an object with low, high, shape and dtype")
    shape, dtype = spec["shape"], spec["dtype"]
    if not isinstance(shape, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in shape):
        raise PolicyFileError(f"{where}: shape must be a list of whole numbers >= 1")
    if dtype not in _SPACE_DTYPES:
        raise PolicyFileError(f"{where}: dtype must be one of {_SPACE_DTYPES}")
    size = math.prod(shape)
    bounds = []
    for end in ("low", "high"):
        values = spec[end]
        if not isinstance(values, list) or len(values) != size or not all(_number(x) for x in values):
            raise PolicyFileError(f"{where}: {end} must be {size} finite numbers, one per element of shape {shape}")
        bounds.append(np.array(values, dtype).reshape(shape))
    if np.any(bounds[0] > bounds[1]):
        raise PolicyFileError(f"{where}: low exceeds high")
    return spaces.Box(bounds[0], bounds[1], tuple(shape), np.dtype(dtype))


def _net_arch(value: Any, algo: str, where: str) -> dict[str, list[int]]:
    """net_arch as the widths of each network ("pi" and "vf" or "qf")."""
    critic = "vf" if algo == "ppo" else "qf"
    arch = _DEFAULT_NET_ARCH[algo] if value is None else value
    nets = {"pi": arch, critic: arch} if isinstance(arch, list) else arch
    if not isinstance(nets, dict) or set(nets) - {"pi", critic}:
        raise PolicyFileError(f"{where} {_short(value)}: expected a list of widths or {{pi: [...], {critic}: [...]}}")
    for widths in nets.values():
        if not isinstance(widths, list) or not all(isinstance(w, int) and not isinstance(w, bool) for w in widths):
            raise PolicyFileError(f"{where} {_short(value)}: widths must be whole numbers >= 1")
        if any(w < 1 for w in widths):
            raise PolicyFileError(f"{where} {_short(value)}: widths must be whole numbers >= 1")
    return {"pi": list(nets.get("pi", [])), critic: list(nets.get(critic, []))}


def check_policy_kwargs(kwargs: Any, policy_cls: type, algo: str, path: Path) -> dict[str, Any]:
    """A manifest's policy_kwargs with its torch.nn classes resolved, after checking every key and value: a keyword
    of ``policy_cls`` that a JSON file can hold, of the right type (net_arch: widths, whole numbers >= 1)."""
    import torch

    if kwargs is None:
        return {}
    if not isinstance(kwargs, dict):
        raise PolicyFileError(f"{path}: policy_kwargs is {_short(kwargs)}; expected an object")
    accepted = set(inspect.signature(policy_cls).parameters) - set(_FIXED)
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        where = f"{path}: policy_kwargs[{key!r}]"
        if key not in accepted:
            raise PolicyFileError(f"{where}: not a keyword argument of {policy_cls.__name__}")
        if key == "net_arch":
            _net_arch(value, algo, where)
        elif key == "activation_fn":
            name = value.get("torch.nn") if isinstance(value, dict) and set(value) == {"torch.nn"} else None
            cls = getattr(torch.nn, name, None) if isinstance(name, str) else None
            if not (isinstance(cls, type) and cls.__module__ == "torch.nn.modules.activation"):
                raise PolicyFileError(f"{where}: {_short(name or value)} is not a torch.nn activation")
            value = cls
        elif key == "n_critics":
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise PolicyFileError(f"{where}: {_short(value)} is not a whole number >= 1")
        elif key in _BOOL_KWARGS:
            if not isinstance(value, bool):
                raise PolicyFileError(f"{where}: {_short(value)} is not true or false")
        elif key in _NUMBER_KWARGS:
            if not _number(value):
                raise PolicyFileError(f"{where}: {_short(value)} is not a finite number")
        elif key in _DICT_KWARGS:
            if not isinstance(value, dict):
                raise PolicyFileError(f"{where}: {_short(value)} is not an object")
        else:
            raise PolicyFileError(f"{where}: a policy file cannot give {key} (it takes a class or a function)")
        out[key] = value
    return out


def weights_at_least(kwargs: Mapping[str, Any], algo: str, obs_size: int, act_size: int) -> int:
    """A lower bound on the number of weights of the policy ``kwargs`` describe (its layers' matrices; SAC's target
    critics not counted), so that a network larger than its weights file is refused before it is allocated."""

    def chain(sizes: list[int]) -> int:
        return sum(a * b for a, b in itertools.pairwise(sizes))

    nets = _net_arch(kwargs.get("net_arch"), algo, "net_arch")
    if algo == "ppo":
        return chain([obs_size, *nets["pi"], act_size]) + chain([obs_size, *nets["vf"], 1])
    critics = int(kwargs.get("n_critics", 2))
    return chain([obs_size, *nets["pi"], act_size]) + critics * chain([obs_size + act_size, *nets["qf"], 1])


def check_weights(state: Any, path: Path, at_least: int, manifest_path: Path, net_arch: Any) -> None:
    """``state`` (what policy.pt holds) is a dict of finite tensors with at least ``at_least`` numbers in all, as
    the ``net_arch`` of the manifest at ``manifest_path`` needs."""
    import torch

    if not isinstance(state, dict) or not all(isinstance(t, torch.Tensor) for t in state.values()):
        raise PolicyFileError(f"{path}: expected a dict of tensors (a policy's state_dict)")
    total = 0
    for name, tensor in state.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise PolicyFileError(f"{path}: {name} holds a value that is not finite")
        total += tensor.numel()
    if total < at_least:
        raise PolicyFileError(
            f"{manifest_path}: policy_kwargs['net_arch'] {_short(net_arch)} makes a network of at "
            f"least {at_least} weights; {path.name} holds {total}"
        )


def check_env_fit(manifest: Mapping[str, Any], observation: Any, action: Any, path: Path) -> None:
    """The policy's spaces fit its env (the manifest's env_id made with its env_kwargs): the observation is the
    env's, with the residual's controller action (or the previous action) appended and frame_stack of them side
    by side; the action is the env's shape. A manifest without an env_id is not checked; an env whose extra is
    missing neither."""
    import gymnasium as gym

    env_id = manifest.get("env_id")
    if env_id is None:
        return
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise PolicyFileError(f"{path}: env_id {_short(env_id)} is not a registered env")
    env_kwargs = manifest.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise PolicyFileError(f"{path}: env_kwargs is {_short(env_kwargs)}; expected an object")
    try:
        env = gym.make(env_id, disable_env_checker=True, **env_kwargs)
    except (ImportError, gym.error.DependencyNotInstalled):
        return
    except Exception as exc:  # the env's own check of its settings
        raise PolicyFileError(f"{path}: env_kwargs {_short(env_kwargs)}: {type(exc).__name__}: {exc}") from None
    env_obs, env_act = tuple(env.observation_space.shape or ()), tuple(env.action_space.shape or ())
    env.close()
    appended = manifest.get("residual") or manifest.get("action_history")  # an action beside each observation
    size = int(np.prod(env_obs)) + (int(np.prod(env_act)) if appended else 0)
    expected = (size * int(manifest.get("frame_stack") or 1),)
    if tuple(observation.shape) != expected:
        raise PolicyFileError(
            f"{path}: observation_space has shape {tuple(observation.shape)}; {env_id} gives this policy {expected}"
        )
    if tuple(action.shape) != env_act:
        raise PolicyFileError(f"{path}: action_space has shape {tuple(action.shape)}; {env_id} takes {env_act}")
