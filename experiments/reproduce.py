"""``pivot-gym reproduce``: the thesis's chapter 3 (open-loop plants) and chapter 5
(closed-loop controllers) in one command."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from pivot_gym.experiments.chapter3 import run_chapter3
from pivot_gym.experiments.chapter5 import run_chapter5

from pivot_gym.io import write_text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="pivot-gym reproduce", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("results/reproduce"), help="output folder")
    parser.add_argument("--chapters", type=int, nargs="+", default=[3, 5], choices=[3, 5])
    parser.add_argument("--no-plots", action="store_true", help="tables only (no matplotlib needed)")
    parser.add_argument("--fast", action="store_true", help="chapter 5 at a coarser plant step (quick look)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    parts = []
    if 3 in args.chapters:
        parts.append(run_chapter3(args.out, plots=not args.no_plots)["markdown"])
    if 5 in args.chapters:
        parts.append(run_chapter5(args.out, fast=args.fast, plots=not args.no_plots)["markdown"])
    report = "\n".join(parts)
    write_text(args.out / "REPORT.md", report)
    print(report)
    print(f"wrote {args.out}/ in {time.perf_counter() - start:.1f} s")
    return 0
