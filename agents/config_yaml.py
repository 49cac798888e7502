"""Reading YAML files as rl-zoo3's configs are written, strictly: YAML 1.2 number spellings, no anchors, aliases
or duplicate keys, and errors naming the file (:mod:`pivot_gym.strict_yaml`, the one YAML reader of every config)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pivot_gym.agents.config_schema import ConfigError
from pivot_gym.strict_yaml import StrictYamlError, brief, load

__all__ = ["load_section", "load_yaml"]


def load_yaml(path: Path) -> Any:
    """A YAML config read strictly (:func:`pivot_gym.strict_yaml.load`); anything but a plain config raises
    :class:`ConfigError` naming the file and the line."""
    try:
        return load(path)
    except StrictYamlError as exc:
        raise ConfigError(str(exc)) from None


def load_section(file: Path, env_id: str) -> dict[str, Any]:
    """The section ``env_id`` of the config ``file`` (one section per env id), read strictly; ConfigError naming
    the file where it is missing, holds no such section, or the section is not a mapping of keys."""
    if not file.is_file():
        raise ConfigError(f"no config file {file}")
    data = load_yaml(file)
    if not isinstance(data, dict) or env_id not in data:
        found = list(data) if isinstance(data, dict) else data
        raise ConfigError(f"{file}: no section for env id {env_id!r} (found {brief(found)})")
    if not isinstance(data[env_id], dict):
        raise ConfigError(f"{file}: section {env_id!r} must be a mapping of keys, got {brief(data[env_id])}")
    return data[env_id]
