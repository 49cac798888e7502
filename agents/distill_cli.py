"""``pivot-gym distill``: a history policy distilled from the privileged teacher (:mod:`pivot_gym.agents.distill`).

    pivot-gym distill --seed 0                  # configs/distill.yml's PivotEnvHard-v0 section -> runs/distill_seed0

The config (``--config``, default the packaged ``configs/distill.yml``) has one section per env id (``--env``,
default PivotEnvHard-v0) with :class:`~pivot_gym.agents.distill.DistillSettings`' keys, read strictly: an unknown
key or a value out of its range exits 2 naming the file, the key, the value and the limit, before anything is
written. The run folder is the training runs' (never clobbered; ``--overwrite`` replaces a run's files; locked
while it trains) and holds the safe form (``policy.pt``, ``normalization.json``, ``manifest.json`` with the frame
stack and the action history) and ``train_info.json`` (the command, settings, every iteration, the kept one).
``pivot-gym benchmark --policy NAME=<out>`` evaluates it as any policy.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from pivot_gym.agents.config_schema import ConfigError
from pivot_gym.agents.config_yaml import load_section
from pivot_gym.agents.distill import CLIP_OBS, EPSILON, DistillSettings, distill, mix_kwargs, settings_json
from pivot_gym.agents.policy_files import INFO_FILE
from pivot_gym.agents.run_folder import RunFolderError, opened_folders
from pivot_gym.agents.run_start import command_line, lock_command
from pivot_gym.configs import CONFIG_DIR
from pivot_gym.io import write_json
from pivot_gym.strict_yaml import brief

__all__ = ["DEFAULT_CONFIG", "load_distill_config", "main"]

DEFAULT_CONFIG = CONFIG_DIR / "distill.yml"
# key -> (low, high), inclusive
_INTS = {
    "n_envs": (1, 100_000),
    "iterations": (1, 1000),
    "frame_stack": (1, 1000),
    "grad_steps": (0, 10_000_000),
    "batch_size": (1, 2**24),
    "eval_episodes": (1, 100_000),
}
_FLOATS = {"learning_rate": (0.0, 1.0), "beta_decay": (0.0, 1.0)}
_MARGIN = (0.0, 5.0)  # teacher_margin_deg: a number, or a list of them (one per env of env_mix)
_BOOLS = ("lr_decay",)
KEYS = (
    frozenset(_INTS)
    | frozenset(_FLOATS)
    | frozenset(_BOOLS)
    | {"teacher_margin_deg", "net_arch", "env_kwargs", "env_mix"}
)


def _number(where: str, value: Any, low: float, high: float, whole: bool) -> Any:
    kind = "a whole number" if whole else "a number"
    ok = isinstance(value, int) if whole else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok or not (low <= value <= high) or not math.isfinite(value):
        raise ConfigError(f"{where} must be {kind} in [{low:g}, {high:g}], got {brief(value)}")
    return value


def load_distill_config(path: str | Path | None = None, env_id: str = "PivotEnvHard-v0") -> DistillSettings:
    """Read ``configs/distill.yml`` (or ``path``) strictly: the settings of section ``env_id``."""
    import gymnasium as gym

    from pivot_gym.envs.registration import register_envs

    file = Path(path) if path is not None else DEFAULT_CONFIG
    section = load_section(file, env_id)
    register_envs()
    spec = gym.registry.get(env_id)
    if spec is None or not str(spec.entry_point).startswith("pivot_gym.envs.pivot_env:"):
        raise ConfigError(f"{file}: {env_id!r} is not a PivotEnv id (the teacher reads PivotVectorEnv's state)")
    where = f"{file}: {env_id}"
    unknown = sorted(set(section) - KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; the keys are {sorted(KEYS)}")
    kwargs: dict[str, Any] = {"env_id": env_id}  # numbers of both kinds, the net and the env's arguments
    for key, (low, high) in _INTS.items():
        if key in section:
            kwargs[key] = _number(f"{where}.{key}", section[key], low, high, whole=True)
    for key, (lo, hi) in _FLOATS.items():
        if key in section:
            kwargs[key] = float(_number(f"{where}.{key}", section[key], lo, hi, whole=False))
    for key in _BOOLS:
        if key in section:
            if not isinstance(section[key], bool):
                raise ConfigError(f"{where}.{key} must be true or false, got {brief(section[key])}")
            kwargs[key] = section[key]
    if "net_arch" in section:
        arch = section["net_arch"]
        if (
            not isinstance(arch, list)
            or not arch
            or not all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= 4096 for w in arch)
        ):
            raise ConfigError(f"{where}.net_arch must be a list of layer widths in [1, 4096], got {brief(arch)}")
        kwargs["net_arch"] = tuple(arch)
    env_kwargs = section.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{where}.env_kwargs must be a mapping, got {brief(env_kwargs)}")
    kwargs["env_kwargs"] = dict(env_kwargs)
    mix = section.get("env_mix") or []
    if not isinstance(mix, list) or not all(isinstance(part, dict) for part in mix):
        raise ConfigError(f"{where}.env_mix must be a list of mappings (keyword arguments), got {brief(mix)}")
    for key in ("n_envs", "eval_episodes"):
        value = kwargs.get(key, getattr(DistillSettings, key))
        if mix and value % len(mix):
            raise ConfigError(f"{where}.{key} = {value} must be a multiple of the {len(mix)} envs of env_mix")
    kwargs["env_mix"] = tuple(dict(part) for part in mix)
    if "teacher_margin_deg" in section:
        kwargs["teacher_margin_deg"] = _margin(f"{where}.teacher_margin_deg", section["teacher_margin_deg"], len(mix))
    _check_envs(where, spec, env_kwargs, mix)
    return DistillSettings(**kwargs)


def _margin(where: str, value: Any, n_mix: int) -> float | tuple[float, ...]:
    """teacher_margin_deg: one number in its range, or a list of one per env of env_mix."""
    if not isinstance(value, list):
        return float(_number(where, value, *_MARGIN, whole=False))
    if not n_mix or len(value) != n_mix:
        raise ConfigError(
            f"{where} must be a number, or a list of one number per env of env_mix ({n_mix} envs), got {brief(value)}"
        )
    return tuple(float(_number(f"{where}[{j}]", v, *_MARGIN, whole=False)) for j, v in enumerate(value))


def _check_envs(where: str, spec: Any, env_kwargs: dict[str, Any], mix: list[dict[str, Any]]) -> None:
    """Every env of the run is a valid PivotEnv (its own error, naming the value, as a ConfigError)."""
    from pivot_gym.envs.pivot_env import make_config

    for j, part in enumerate(mix or [{}]):
        kwargs, _ = mix_kwargs(spec, env_kwargs, part)
        try:
            make_config("PivotVectorEnv", kwargs)
        except (TypeError, ValueError) as exc:
            at = f"{where}.env_mix[{j}]" if mix else f"{where}.env_kwargs"
            raise ConfigError(f"{at}: {exc}") from None


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pivot-gym distill",
        description="Distill the privileged teacher (the true state, object and gripper) into a history policy "
        "by DAgger; the run folder holds its safe form for pivot-gym benchmark --policy.",
    )
    parser.add_argument("--config", type=Path, default=None, help="YAML (default: the packaged configs/distill.yml)")
    parser.add_argument("--env", default="PivotEnvHard-v0", help="env id (the YAML section to read)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes, the network and the sampling")
    parser.add_argument("--out", type=Path, default=None, help="run directory (default runs/distill_seed<seed>)")
    parser.add_argument("--overwrite", action="store_true", help="replace the run files --out holds")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: fastest on a shared 2-core box)")
    parser.add_argument("--no-progress", action="store_true", help="no line per iteration on stderr")
    return parser


def _save(student: Any, s: DistillSettings, out: Path, seed: int, record: dict[str, Any]) -> None:
    import stable_baselines3 as sb3
    import torch

    from pivot_gym.agents.saving import save_policy

    rms = SimpleNamespace(mean=student.mean, var=student.var, count=float(record["env_steps"]))
    norm = SimpleNamespace(norm_obs=True, obs_rms=rms, clip_obs=CLIP_OBS, epsilon=EPSILON)
    env = {"env_id": s.env_id, "env_kwargs": dict(s.env_kwargs), "frame_stack": s.frame_stack, "action_history": True}
    info = {
        "algo": "ppo",
        "method": "dagger",
        "teacher": "the privileged law on the true state, through the inverted gripper (pivot_gym.agents.teacher)",
        "env_id": s.env_id,
        "seed": seed,
        "settings": settings_json(s),
        "command": command_line("distill"),
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(),
        },
        "machine": platform.machine(),
        "status": "completed",
        "timesteps_done": record["env_steps"],
        **record,
    }
    write_json(out / INFO_FILE, info)
    save_policy(student.model, out, norm, env=env)


def main(argv: list[str] | None = None) -> int:
    import torch

    parser = _parser()
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads must be >= 1, got {args.threads}")
    out = args.out or Path("runs") / f"distill_seed{args.seed}"
    try:
        s = load_distill_config(args.config, args.env)
        torch.set_num_threads(args.threads)
        with opened_folders([out], args.overwrite, lock_command("distill")):

            def progress(row: dict[str, Any]) -> None:
                if not args.no_progress:
                    print(json.dumps(row), file=sys.stderr, flush=True)

            student, record = distill(s, args.seed, progress)
            _save(student, s, out, args.seed, record)
    except (ConfigError, RunFolderError) as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        print("pivot-gym distill: interrupted; nothing saved", file=sys.stderr)
        return 130
    print(json.dumps({"out": str(out), "seed": args.seed, "kept_iteration": record["kept_iteration"],
                      "evaluation": record["evaluation"], "wall_time_s": record["wall_time_s"]}))  # fmt: skip
    return 0
