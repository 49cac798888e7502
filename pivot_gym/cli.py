"""``pivot-gym`` console script (also ``python -m pivot_gym``): a thin dispatcher over subcommands.

Each subcommand's module is imported only when it runs, so a light install (no torch/SB3) still
runs what needs no extra, and a missing extra gives a one-line hint naming the extras the command
needs instead of a traceback. Each subcommand parses its own options (``pivot-gym COMMAND --help``).
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["COMMANDS", "Command", "main"]


@dataclass(frozen=True)
class Command:
    """A subcommand: the module whose ``main(argv) -> int`` runs it and the extras it needs."""

    module: str
    extras: tuple[str, ...]
    summary: str


COMMANDS: dict[str, Command] = {
    "benchmark": Command(
        "pivot_gym.bench.benchmark", ("rl", "plots"), "evaluate every agent on the same episodes, write the table"
    ),
    "reproduce": Command(
        "pivot_gym.experiments.reproduce", ("baselines", "plots"), "reproduce the thesis's figures and numbers"
    ),
    "train": Command("pivot_gym.agents.train", ("rl",), "train PPO or SAC on PivotEnv-v0"),
    "distill": Command(
        "pivot_gym.agents.distill_cli", ("rl",), "distill the privileged teacher into a history policy (DAgger)"
    ),
    "sweep": Command(
        "pivot_gym.sweeps.sweep", ("rl",), "run a training/evaluation grid (local processes, or Ray with --address)"
    ),
}

# The import names each extra provides (pyproject.toml [project.optional-dependencies]).
EXTRA_PROVIDES: dict[str, frozenset[str]] = {
    "plots": frozenset({"matplotlib"}),
    "baselines": frozenset({"yaml"}),
    "rl": frozenset({"stable_baselines3", "torch", "yaml", "tqdm", "rich", "tensorboard"}),
    "ray": frozenset({"ray", "stable_baselines3", "torch", "yaml", "tqdm", "rich", "tensorboard"}),
}


def _parser() -> argparse.ArgumentParser:
    from pivot_gym import __version__

    width = max(map(len, COMMANDS))
    listing = "\n".join(
        f"  {name:<{width}}  {cmd.summary} (extras: {', '.join(cmd.extras)})" for name, cmd in COMMANDS.items()
    )
    parser = argparse.ArgumentParser(
        prog="pivot-gym",
        description="In-hand pivoting: the PivotEnv-v0 benchmark, the thesis's reproduction, training and sweeps.",
        epilog=f"commands:\n{listing}\n\nRun 'pivot-gym COMMAND --help' for a command's options.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-V", "--version", action="version", version=f"pivot-gym {__version__}")
    parser.add_argument("command", metavar="COMMAND", help=f"one of: {', '.join(COMMANDS)}")
    parser.add_argument("args", nargs=argparse.REMAINDER, metavar="...", help="the command's options")
    return parser


def missing_extra_hint(command: str, missing: str) -> str | None:
    """The install hint for ``command`` when the import ``missing`` failed, or None if no extra has it."""
    cmd = COMMANDS[command]
    if not any(missing in EXTRA_PROVIDES[extra] for extra in cmd.extras):
        return None
    needs_torch = any(extra in ("rl", "ray") for extra in cmd.extras)
    torch_first = "pip install torch==2.13.0 && " if needs_torch else ""
    extras = ",".join(cmd.extras)
    return (
        f"pivot-gym {command}: needs the extra(s) {', '.join(repr(e) for e in cmd.extras)} ({missing} is not "
        f"installed): {torch_first}pip install 'pivot-gym[{extras}]'"
    )


def kernels_need_compiling() -> bool:
    """True when numba has no on-disk build of the physics kernels yet (the first run after an install,
    or after the cache was deleted): numba then compiles for several seconds before anything runs."""
    try:
        from numba.core.caching import FunctionCache
        from numba.core.registry import CPUDispatcher

        from pivot_gym.physics import plant
    except ImportError:
        return False
    kernels = [k for k in vars(plant).values() if isinstance(k, CPUDispatcher)]
    caches = [c for c in (getattr(k, "_cache", None) for k in kernels) if isinstance(c, FunctionCache)]
    try:  # numba internals, hence the guard: without them, say nothing
        return bool(caches) and not any(Path(c._cache_file._index_path).exists() for c in caches)
    except AttributeError:
        return False


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    parser = _parser()
    if not args:
        parser.print_help()
        return 0
    ns = parser.parse_args(args)  # --help / --version exit here
    name = ns.command
    if name not in COMMANDS:
        close = difflib.get_close_matches(name, COMMANDS, n=1)
        suggestion = f"; did you mean {close[0]!r}?" if close else ""
        parser.error(f"unknown command {name!r}{suggestion} (choose from {', '.join(COMMANDS)})")  # exits 2
    from pivot_gym.openmp import sleep_idle_openmp_threads

    sleep_idle_openmp_threads()  # before the command imports numba's parallel layer or torch
    if kernels_need_compiling():
        print("pivot-gym: compiling physics kernels, first run only (about 10-30 s)...", file=sys.stderr, flush=True)
    try:
        # Import and run inside the guard: a subcommand may import an extra's package lazily.
        return int(importlib.import_module(COMMANDS[name].module).main(ns.args) or 0)
    except ModuleNotFoundError as exc:
        hint = missing_extra_hint(name, (exc.name or "").split(".")[0])
        if hint is None:
            raise
        print(hint, file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C before the command installed its own handling (while it imports)
        print(f"pivot-gym {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
