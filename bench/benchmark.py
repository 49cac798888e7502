"""``pivot-gym benchmark``: every agent on the same seeded episodes of a suite of conditions (``--suite``,
default the robustness suite: :mod:`pivot_gym.bench.conditions`), with interval estimates
(:mod:`pivot_gym.bench.scoring`) and provenance (:mod:`pivot_gym.agents.provenance`) in every result file.
This module is the command line; :func:`pivot_gym.bench.run.run_benchmark` does the run.

Agents (:mod:`pivot_gym.bench.roster`): the shipped learned policies (``agents/pretrained/ppo``,
``sac``: one training seed each; ``robust-ppo``, ``robust-sac``: a folder of seed folders, when
shipped) or ``--policy NAME=DIR`` (a run folder, or a folder of seed run folders); the scripted
baselines (adaptive, section 4.1; adaptive-tuned, the same law with gains for noisy, late sensors;
model-free, 4.2; model-free without reference, 4.18; constant force; the privileged known-mu
oracle) at the env's 10 ms period; and the adaptive and model-free controllers at the thesis's
1e-4 s period (``adaptive@1e-4s``, ``model-free@1e-4s``) on a subset of the suite
(:data:`~pivot_gym.bench.run.DESIGN_RATE_CONDITIONS`, for their cost). Every seed of every agent
faces the same episodes.

``--conditions`` picks among the chosen suites' conditions. Progress goes to stderr (a bar on a
terminal, a line per finished batch otherwise; ``--no-progress``: none), the tables to stdout.

Results (``--out``, replaced whole, so only a new folder or one the benchmark wrote; one run at a
time writes there: :mod:`pivot_gym.bench.output`): benchmark.md (each suite's table by tier, the summary
table, then the per-condition tables by suite and tier), benchmark.csv (per agent and condition),
episodes.csv (per episode and seed), benchmark.json (everything, with the provenance record) and PNG
plots. The same seed gives
byte-identical files. docs/benchmark.md says how to read them and how the 3-minute budget is met.
Every refusal (a bad name or number, an --out that is not the benchmark's, a policy trained on another
task) comes before any episode runs and exits 2; Ctrl-C and SIGTERM stop the run with 130 / 143 and
leave nothing partial.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from pivot_gym.agents.algos import ALGOS
from pivot_gym.argparsing import HelpFormatter
from pivot_gym.baselines.agents import AGENT_NAMES, PUBLISHED_AGENT_NAMES, REFERENCE_AGENT_NAMES
from pivot_gym.bench.aggregates import load_rliable
from pivot_gym.bench.conditions import OPT_IN, SUITE, SUITES, TIERS
from pivot_gym.bench.jobs import TooLargeError
from pivot_gym.bench.output import OutputError
from pivot_gym.bench.roster import (
    DEFAULT_AGENTS,
    DESIGN_RATE_AGENTS,
    HARD_AGENTS,
    PRETRAINED_DIR,
    RATE_LABEL,
    ROBUST_AGENTS,
    shipped_policies,
)
from pivot_gym.bench.run import (
    DEFAULT_EPISODES,
    DEFAULT_SUITE,
    DESIGN_RATE_CONDITIONS,
    MAX_EPISODES,
    MAX_SEED,
    BenchmarkSettings,
    check_range,
    run_benchmark,
    suite_conditions,
)
from pivot_gym.openmp import sleep_idle_openmp_threads
from pivot_gym.signals import STOP_SIGNALS, raising

__all__ = ["main"]

# Every agent --agents takes by name (besides the names given with --policy), in table order.
ALL_AGENTS = (*DEFAULT_AGENTS, *ROBUST_AGENTS, *DESIGN_RATE_AGENTS)
# Named with --agents, or run by default where a hard-tier condition runs.
HARD_TIER_AGENTS = (*HARD_AGENTS, *REFERENCE_AGENT_NAMES)
# A --policy name is a table cell and a value in the result files: letters, digits and . _ @ + - only.
POLICY_NAME = re.compile(r"[A-Za-z0-9._@+-]{1,64}")


def _description() -> str:
    lines = [
        "Every agent on the same seeded episodes of a suite of conditions, with interval estimates: a Markdown",
        "page (each suite's table by tier, the summary and the per-condition tables; printed and saved as",
        "benchmark.md), benchmark.csv, benchmark.json (with the provenance record), episodes.csv and PNG plots in",
        "--out. Progress goes to stderr (a bar on a terminal, one line per finished batch in a log).",
        "",
        "Agents: the shipped learned policies (ppo, sac; robust-ppo, robust-sac with several training seeds,",
        "when shipped) or --policy NAME=DIR; the scripted baselines: adaptive (thesis section 4.1),",
        "adaptive-tuned (the same law, gains for noisy, late sensors; not the thesis's), model-free (4.2),",
        "model-free without reference (4.18), constant force, the privileged",
        "adaptive-oracle (handed the true mu_tors); and "
        + ", ".join(DESIGN_RATE_AGENTS)
        + f" (every {RATE_LABEL} s plant step, on",
        f"{', '.join(DESIGN_RATE_CONDITIONS)} by default: --design-rate-conditions); on a run with hard-tier",
        f"conditions also the privileged reference ({', '.join(REFERENCE_AGENT_NAMES)}: the true parameters, exact "
        f"readings, an ideal gripper) and the hard-tier learned agents ({', '.join(HARD_AGENTS)}: distilled from",
        "the privileged teacher, when shipped). Every agent runs on every suite.",
        "",
        f"Suites (--suite NAME...; default {DEFAULT_SUITE}; 'all' = every suite), each with its conditions by tier.",
        "--conditions NAME... picks among the chosen suites' conditions: 'default' = every one but those",
        "marked [opt-in] (a suite of opt-in conditions only runs whole once named), 'all' = every one; a condition",
        "of another suite is refused, naming that suite.",
    ]
    for suite, names in SUITES.items():
        lines.append(f"  {suite}:")
        for tier in TIERS:
            members = [SUITE[c] for c in names if SUITE[c].tier == tier]
            if members:
                lines.append(f"    {tier}:")
            for c in members:
                tag = " [opt-in]" if c.name in OPT_IN else ""
                lines.append(f"      {c.name}{tag}: {c.description}")
    return "\n".join(lines)


class _Formatter(HelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in the option help, the description as written."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pivot-gym benchmark", description=_description(), formatter_class=_Formatter)
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help=f"episodes per condition and seed (default: {DEFAULT_EPISODES}); a condition with a count of its own "
        "(a protocol's repeats) runs that many unless --episodes is given",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes and the bootstrap")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/benchmark"),
        help="output folder, replaced whole: a new one, or one an earlier benchmark wrote",
    )
    parser.add_argument(
        "--agents",
        nargs="+",
        default=None,
        metavar="NAME",
        help=f"agents, in table order; default: {', '.join(ALL_AGENTS)}, and on a run with hard-tier conditions "
        f"the privileged reference {', '.join(REFERENCE_AGENT_NAMES)}; also the published controllers "
        f"{', '.join(PUBLISHED_AGENT_NAMES)}, the reference by name, or a NAME given with --policy (learned "
        "agents without a policy are skipped)",
    )
    parser.add_argument(
        "--suite",
        nargs="+",
        default=[DEFAULT_SUITE],
        choices=[*SUITES, "all"],
        metavar="NAME",
        help=f"suites to run ({', '.join(SUITES)}, all); the page has a table by tier for each",
    )
    parser.add_argument(
        "--conditions",
        nargs="+",
        default=["default"],
        metavar="NAME",
        help="conditions among the suites' (see above): names, 'default' (all but the opt-in ones) or 'all'",
    )
    choices = [*SUITE, "default", "all"]
    parser.add_argument(
        "--design-rate-conditions",
        nargs="*",
        default=list(DESIGN_RATE_CONDITIONS),
        choices=choices,
        metavar="NAME",
        help=f"where {', '.join(DESIGN_RATE_AGENTS)} run (those also in --conditions); none: skip them",
    )
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="NAME=DIR",
        help="a learned agent to include (repeatable): a run folder, or a folder of seed run folders; "
        "e.g. --policy myppo=runs/ppo (runs/ppo/seed0, seed1, ...). NAME: letters, digits, . _ @ + -, "
        "not a shipped or built-in agent's; the policy must be trained with the benchmark's task settings",
    )
    parser.add_argument(
        "--trust",
        action="store_true",
        help="also load SB3's pickled model.zip/vecnormalize.pkl (e.g. an rl-zoo3 run): unpickling runs code from "
        "the files, so only for files whose source you trust; the safe form (policy.pt + manifest.json) never needs it",
    )
    parser.add_argument("--no-plots", action="store_true", help="tables only (no matplotlib needed)")
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress on stderr (otherwise a bar on a terminal, one line per finished batch in a log)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes for the episodes: 2 pays on an idle 2-core machine, not beside other load "
        "(docs/benchmark.md); the files are the same for any number",
    )
    return parser


def _given_policies(parser: argparse.ArgumentParser, specs: list[str]) -> dict[str, Path]:
    """The --policy NAME=DIR options as name -> folder; a malformed, built-in or repeated name is a usage error."""
    given: dict[str, Path] = {}
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            parser.error(f"--policy expects NAME=DIR, got {spec!r}")
        if not POLICY_NAME.fullmatch(name):
            parser.error(
                f"--policy {spec!r}: the name {name!r} may use only A-Z a-z 0-9 and . _ @ + - (1 to 64 of them): "
                "it is a cell of the Markdown tables and a value in the CSV files"
            )
        if name in (*AGENT_NAMES, *PUBLISHED_AGENT_NAMES, *REFERENCE_AGENT_NAMES, *DESIGN_RATE_AGENTS):
            parser.error(f"--policy {spec!r}: {name!r} is a built-in agent; give your policy another name")
        if name in ALGOS or name in ROBUST_AGENTS:
            parser.error(
                f"--policy {spec!r}: {name!r} is a shipped agent ({PRETRAINED_DIR.name}/{name}); give your policy "
                f"another name (e.g. my-{name}) to run it beside the shipped one"
            )
        if name in given:
            parser.error(f"--policy: the name {name!r} is given twice")
        given[name] = Path(path)
    return given


def _agents(
    parser: argparse.ArgumentParser, names: list[str], given: dict[str, Path]
) -> tuple[list[str], dict[str, Path]]:
    """The agents to run (``names``, then the --policy names not among them) and the policies to load
    them from (the shipped ones, then ``given``). Every name must be known before anything runs or is
    written; a learned agent without a policy is skipped with a note."""
    policies = shipped_policies()
    named = (*ALL_AGENTS, *HARD_AGENTS)
    known = [*named, *PUBLISHED_AGENT_NAMES, *REFERENCE_AGENT_NAMES, *(n for n in given if n not in named)]
    unknown = [a for a in names if a not in known]
    if unknown:
        parser.error(
            f"argument --agents: unknown agent(s) {', '.join(map(repr, unknown))} (choose from {', '.join(known)})"
        )
    policies.update(given)
    agents = list(names) + [n for n in given if n not in names]
    builtin = (*AGENT_NAMES, *PUBLISHED_AGENT_NAMES, *REFERENCE_AGENT_NAMES, *DESIGN_RATE_AGENTS)
    missing = [a for a in agents if a not in builtin and a not in policies]
    if missing:
        print(f"note: no policy found for {missing} (looked in {PRETRAINED_DIR.name}/); skipping them")
        agents = [a for a in agents if a not in missing]
    return agents, policies


def _default_agents(conditions: list[str]) -> list[str]:
    """Every agent of the roster, and the privileged reference where a hard-tier condition runs (it says how
    much of such a condition is reachable)."""
    hard = any(SUITE[c].tier == "hard" for c in conditions)
    return [*ALL_AGENTS, *(HARD_TIER_AGENTS if hard else ())]


def _intervals_available() -> bool:
    """Whether rliable loads (the bootstrap intervals); a note says what the tables lack without it."""
    try:
        load_rliable()
    except ImportError as exc:
        print(f"note: {exc}; the tables get Wilson intervals only (no bootstrap, no probability of improvement)")
        return False
    return True


def _check_numbers(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """--episodes, --seed and --workers within what the run can take (a usage error naming value and limit)."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        if args.episodes is not None:
            check_range("--episodes", args.episodes, 1, MAX_EPISODES)
        check_range("--seed", args.seed, 0, MAX_SEED)
        check_range("--workers", args.workers, 1, cpus)
    except ValueError as exc:
        limit = f" (the CPUs this process may use: {cpus})" if "--workers" in str(exc) else ""
        parser.error(f"{exc}{limit}")


class _Stopped(BaseException):
    """Ctrl-C (SIGINT) or SIGTERM during the run: raised where the run is, so that every ``with`` block cleans
    up (the temporary folder, the lock, the worker processes) and nothing partial is left."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def _signals_stop() -> Iterator[None]:
    """SIGINT and SIGTERM raise _Stopped while the block runs. SIGINT too rather than KeyboardInterrupt:
    CPython exits by SIGINT after a KeyboardInterrupt raised inside some library calls even when it was caught,
    which would hide the exit status."""
    with raising(STOP_SIGNALS, _Stopped):
        yield


def main(argv: list[str] | None = None) -> int:
    # Idle OpenMP threads (numba's parallel plant kernel) sleep instead of spinning on the cores the
    # single-threaded run needs (3-7x faster on 2 busy cores; docs/benchmark.md). Read when the OpenMP
    # runtime loads: effective in a fresh process (`pivot-gym benchmark` has set it already).
    sleep_idle_openmp_threads()
    parser = _parser()
    args = parser.parse_args(argv)
    _check_numbers(parser, args)
    try:
        conditions = suite_conditions(args.suite, args.conditions)
    except ValueError as exc:
        parser.error(f"argument --conditions: {exc}")
    names = _default_agents(conditions) if args.agents is None else args.agents
    agents, policies = _agents(parser, names, _given_policies(parser, args.policy))
    from pivot_gym.agents.artifacts import PolicyFileError

    settings = BenchmarkSettings(
        agents=agents,
        conditions=args.conditions,
        n_episodes=args.episodes,
        seed=args.seed,
        out_dir=args.out,
        policies=policies,
        plots=not args.no_plots,
        trust=args.trust,
        design_conditions=args.design_rate_conditions,
        intervals=_intervals_available(),
        workers=args.workers,
        suites=args.suite,
        progress=not args.no_progress,
    )
    try:
        with _signals_stop():
            res = run_benchmark(settings)
    except (PolicyFileError, FileNotFoundError) as exc:
        parser.error(f"--policy: {exc}")  # policies load before any episode runs or any file is written
    except OutputError as exc:
        parser.error(f"--out: {exc}")
    except TooLargeError as exc:
        parser.error(f"--episodes: {exc}")
    except (KeyboardInterrupt, _Stopped) as exc:
        signum = exc.signum if isinstance(exc, _Stopped) else signal.SIGINT
        how = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
        print(f"pivot-gym benchmark: stopped ({how}); nothing partial is left beside {args.out}", file=sys.stderr)
        return 128 + signum
    print(res["markdown"])
    print(
        f"wrote {args.out}/ (benchmark.md, .csv, .json, episodes.csv{', plots' if not args.no_plots else ''}) "
        f"in {res['elapsed_s']:.1f} s"
    )
    return 0
