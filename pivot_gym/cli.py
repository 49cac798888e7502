"""``pivot-gym`` console script: a thin dispatcher over subcommand modules.

Each subcommand's module is imported only when it runs, so a light install (no torch/SB3)
still runs ``reproduce``; a missing extra gives a one-line hint instead of a traceback.
"""

from __future__ import annotations

import importlib
import sys

# name -> (module with main(argv) -> int, extras that provide its dependencies, summary)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "reproduce": (
        "pivot_gym.experiments.reproduce",
        "plots, baselines",
        "reproduce the thesis's figures and numbers (ch. 3 and 5)",
    ),
    "train": ("pivot_gym.agents.train", "rl", "train PPO or SAC on PivotEnv-v0"),
    "benchmark": (
        "pivot_gym.agents.benchmark",
        "rl, baselines, plots",
        "evaluate every agent and write the benchmark table",
    ),
    "sweep": ("pivot_gym.agents.sweep", "ray", "run a training/benchmark grid on Ray"),
}

# Import names that belong to an optional extra, for the hint.
_EXTRA_OF_MODULE = {
    "matplotlib": "plots",
    "yaml": "baselines",
    "stable_baselines3": "rl",
    "torch": "rl",
    "tqdm": "rl",
    "rich": "rl",
    "tensorboard": "rl",
    "ray": "ray",
}


def _usage() -> str:
    lines = ["usage: pivot-gym <command> [options]", "", "commands:"]
    lines += [f"  {name:<10} {summary} (extra: {extra})" for name, (_, extra, summary) in COMMANDS.items()]
    lines += ["", "Run 'pivot-gym <command> --help' for a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if args[0] in ("-V", "--version"):
        from pivot_gym import __version__

        print(f"pivot-gym {__version__}")
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f"pivot-gym: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name = COMMANDS[name][0]
    try:
        # Import and run inside the guard: a subcommand may import an extra's package lazily.
        return int(importlib.import_module(module_name).main(rest) or 0)
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").split(".")[0]
        if missing not in _EXTRA_OF_MODULE:
            raise
        hint = _EXTRA_OF_MODULE[missing]
        hint_cmd = "pip install torch==2.13.0 && " if hint == "rl" else ""
        print(
            f"pivot-gym {name}: needs the '{hint}' extra ({missing} is not installed): "
            f"{hint_cmd}pip install 'pivot-gym[{hint}]'",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
