"""The project's YAML files, shipped as package data (``pivot_gym.configs``).

``CONFIG_DIR`` is where they are installed; every loader also takes a user's own file by path.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["CONFIG_DIR"]

# pip installs packages as plain files (editable installs point at the source tree), so the
# package's resource root is a real directory that path-based loaders can read.
CONFIG_DIR = Path(str(resources.files(__name__)))
