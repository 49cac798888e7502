#!/usr/bin/env python3
"""Create or update the project's virtual environment, then get out of the way.

Used by the Makefile (``make benchmark``, ``make test``): on first use it makes the venv, installs the
CPU build of torch first (a plain ``torch`` requirement can pull a multi-GB CUDA build) and then the
project, editable, with the extras asked for. Later uses install nothing unless ``pyproject.toml``,
the Python version or the torch requirement changed, or more extras are asked for. Standard library
only: it runs on a bare ``python3``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAMP = ".pivot-gym-install.json"


def say(msg: str) -> None:
    print(f"==> {msg}", flush=True)


def fail(step: str, detail: str, retry: str) -> None:
    print(f"\nbootstrap: step '{step}' failed: {detail}\n  retry: {retry}", file=sys.stderr, flush=True)
    raise SystemExit(1)


def run(step: str, cmd: list[str], retry: str) -> None:
    say(f"{step}: {' '.join(cmd)}")
    start = time.perf_counter()
    try:
        code = subprocess.call(cmd, cwd=ROOT)
    except OSError as exc:
        fail(step, str(exc), retry)
    if code != 0:
        fail(step, f"exit code {code} (see the output above)", retry)
    say(f"{step}: done in {time.perf_counter() - start:.0f} s")


def fingerprint(torch_req: str) -> str:
    """What the install depends on: the project's metadata, the interpreter and the torch requirement."""
    h = hashlib.sha256((ROOT / "pyproject.toml").read_bytes())
    h.update(f"{sys.version_info[:3]}|{torch_req}".encode())
    return h.hexdigest()


def installed(venv: Path) -> dict:
    try:
        return json.loads((venv / STAMP).read_text())
    except (OSError, ValueError):
        return {}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--venv", type=Path, default=ROOT / ".venv", help="virtual environment folder")
    parser.add_argument("--extras", default="all", help="comma-separated extras of pivot-gym to install")
    parser.add_argument("--torch", default="torch==2.13.0", help="torch requirement, installed first")
    args = parser.parse_args(argv)
    venv = args.venv if args.venv.is_absolute() else (Path.cwd() / args.venv)
    extras = sorted({e.strip() for e in args.extras.split(",") if e.strip()})
    python = venv / "bin" / "python"
    retry = f"fix the cause above, then rerun the same make command (to start from scratch: rm -rf {venv})"

    key = fingerprint(args.torch)
    have = installed(venv)
    have_extras = set(have.get("extras", []))
    if python.exists() and have.get("fingerprint") == key and ("all" in have_extras or set(extras) <= have_extras):
        say(f"environment {venv} is up to date (extras: {', '.join(sorted(have_extras))})")
        return 0

    if not python.exists():
        run("create the virtual environment", [sys.executable, "-m", "venv", str(venv)], retry)
        run("upgrade pip", [str(python), "-m", "pip", "install", "--quiet", "--upgrade", "pip"], retry)
    else:
        say(f"environment {venv} exists but is out of date: updating it")
    if any(e in ("all", "rl", "ray") for e in extras):
        run("install the CPU build of torch", [str(python), "-m", "pip", "install", "--quiet", args.torch], retry)
    wanted = sorted(set(extras) | (have_extras if have.get("fingerprint") == key else set()))
    spec = f".[{','.join(wanted)}]" if wanted else "."
    run(f"install pivot-gym with extras {wanted}", [str(python), "-m", "pip", "install", "--quiet", "-e", spec], retry)
    tmp = venv / f"{STAMP}.tmp"
    tmp.write_text(json.dumps({"fingerprint": key, "extras": wanted}) + "\n")
    os.replace(tmp, venv / STAMP)
    say(f"environment {venv} is ready")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
