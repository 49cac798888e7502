"""The dependency flow is one way: physics/env -> controllers -> runner -> {learning, experiments} -> CLI.

Every module of the installed namespace is assigned to a layer; a module may import its own layer
and the layers below it, never one above, and the two top siblings (learning, experiments) do not
import each other. Imports are read from the source (including imports inside functions and
``importlib.import_module("...")`` literals), so a lazy back-import is caught as well.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Source folder -> the package it installs as (pyproject.toml [tool.setuptools.package-dir]).
PACKAGE_DIRS = {
    "pivot_gym": ROOT / "pivot_gym",
    "pivot_gym.baselines": ROOT / "baselines",
    "pivot_gym.agents": ROOT / "agents",
    "pivot_gym.experiments": ROOT / "experiments",
    "pivot_gym.configs": ROOT / "configs",
}

# Layer of each module, by its full name; a package's entry covers all its modules.
# Lower numbers are lower layers. Learning and experiments share a rank but are siblings.
ENV_LIBRARY = 0
CONTROLLERS = 1
RUNNER = 2
LEARNING = 3
EXPERIMENTS = 3
CLI = 4

LAYER_OF_PACKAGE = {
    "pivot_gym.configs": ENV_LIBRARY,  # data only
    "pivot_gym.baselines": CONTROLLERS,
    "pivot_gym.agents": LEARNING,
    "pivot_gym.experiments": EXPERIMENTS,
}
# Modules directly in pivot_gym/ that are not the env library.
LAYER_OF_MODULE = {
    "pivot_gym.runner": RUNNER,
    "pivot_gym.metrics": RUNNER,
    "pivot_gym.cli": CLI,
    "pivot_gym.__main__": CLI,
}
SIBLINGS = {"pivot_gym.agents": "pivot_gym.experiments", "pivot_gym.experiments": "pivot_gym.agents"}


def _module_files(dirs: dict[str, Path] = PACKAGE_DIRS) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for package, folder in dirs.items():
        for path in folder.glob("*.py"):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            out[name] = path
    return out


def _group(name: str) -> str:
    """The package that gives ``name`` its layer (its top subpackage, or the module itself)."""
    for package in LAYER_OF_PACKAGE:
        if name == package or name.startswith(package + "."):
            return package
    return name


def layer(name: str) -> int:
    group = _group(name)
    if group in LAYER_OF_PACKAGE:
        return LAYER_OF_PACKAGE[group]
    return LAYER_OF_MODULE.get(name, ENV_LIBRARY)


def imported_names(path: Path, module: str) -> set[str]:
    """Every pivot_gym module that ``path`` imports, anywhere in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.stem == "__init__"
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            names.add(target)
            names.update(f"{target}.{alias.name}" for alias in node.names)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and (node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names.add(node.args[0].value)
    return {n for n in names if n == "pivot_gym" or n.startswith("pivot_gym.")}


def _known(name: str, modules: dict[str, Path]) -> str | None:
    """The module (or package) an imported name refers to ("pivot_gym.plant.advance" -> "pivot_gym.plant")."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def back_imports(dirs: dict[str, Path] = PACKAGE_DIRS) -> list[str]:
    """One line per import of a higher layer or of the sibling at the top."""
    modules = _module_files(dirs)
    problems = []
    for module, path in sorted(modules.items()):
        for name in sorted(imported_names(path, module)):
            target = _known(name, modules)
            if target is None or target == "pivot_gym" or _group(target) == _group(module):
                continue
            if layer(target) > layer(module) or SIBLINGS.get(_group(module)) == _group(target):
                problems.append(f"{path} ({module}, layer {layer(module)}) imports {name} (layer {layer(target)})")
    return problems


def test_every_source_folder_is_a_mapped_package():
    # A new top-level folder of Python code must be mapped in pyproject.toml and given a layer here.
    pyproject = (ROOT / "pyproject.toml").read_text()
    for package, folder in PACKAGE_DIRS.items():
        assert folder.is_dir(), folder
        assert f'"{package}" = "{folder.name}"' in pyproject, f"{package} is not mapped in pyproject.toml"


def test_no_module_imports_a_layer_above_it():
    assert back_imports() == []


def test_nothing_imports_the_source_folders_as_top_level_packages():
    # `import agents` / `import baselines` would work only inside the source tree.
    offenders = []
    for module, path in sorted(_module_files().items()):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module or ""]
            offenders += [
                f"{module}: {n}" for n in names if n.split(".")[0] in ("agents", "baselines", "experiments", "configs")
            ]
    assert offenders == []


def test_the_check_catches_a_back_import(tmp_path):
    # The guard itself, on a small fake tree: a core module that imports the controllers lazily and
    # one that reaches the learning code through importlib are both reported; a controller that
    # imports the core is not.
    files = {
        "pivot_gym/__init__.py": "",
        "pivot_gym/plant.py": "import numpy\n\n\ndef f():\n    import pivot_gym.baselines.agents\n",
        "pivot_gym/env.py": "import importlib\n\nimportlib.import_module('pivot_gym.agents.train')\n",
        "baselines/__init__.py": "",
        "baselines/agents.py": "from pivot_gym.plant import f\n",
        "agents/__init__.py": "",
        "agents/train.py": "",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(exist_ok=True)
        (tmp_path / rel).write_text(text)
    dirs = {
        "pivot_gym": tmp_path / "pivot_gym",
        "pivot_gym.baselines": tmp_path / "baselines",
        "pivot_gym.agents": tmp_path / "agents",
    }
    problems = back_imports(dirs)
    assert len(problems) == 2, problems
    assert any("(pivot_gym.plant," in p and "imports pivot_gym.baselines.agents" in p for p in problems)
    assert any("(pivot_gym.env," in p and "imports pivot_gym.agents.train" in p for p in problems)
