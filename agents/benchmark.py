"""``pivot-gym benchmark``: every agent on the same seeded episodes under several mu_tors
conditions; a Markdown table (printed and saved), CSV and JSON beside it, and PNG plots.

Agents: the shipped PPO and SAC policies (``agents/pretrained/<algo>/``, or ``--policy
NAME=RUN_DIR`` for your own), and the scripted baselines: adaptive (section 4.1), model-free
(4.2), model-free without reference (4.18), constant force, and the privileged known-mu oracle.
All run through :func:`pivot_gym.agents.evaluate.evaluate` (the one closed-loop runner) and are
scored with the names of :mod:`pivot_gym.metrics`.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from pivot_gym.agents.config import ALGOS
from pivot_gym.agents.evaluate import CONDITIONS, EPISODE_METRICS, Episode, evaluate, summarize
from pivot_gym.argparsing import HelpFormatter
from pivot_gym.baselines.agents import AGENT_NAMES
from pivot_gym.io import atomic_write, markdown_table, replaced_folder, write_csv, write_json, write_text
from pivot_gym.metrics import METRICS
from pivot_gym.runner import AgentFactory
from pivot_gym.units import DEG

__all__ = ["DEFAULT_AGENTS", "PRETRAINED_DIR", "TABLE_METRICS", "agent_factories", "main", "run_benchmark"]

# Package data of pivot_gym.agents; pip installs it as plain files.
PRETRAINED_DIR = Path(str(resources.files("pivot_gym.agents"))) / "pretrained"
# The learned agents (one shipped policy per algorithm) first, then the scripted baselines.
DEFAULT_AGENTS = (*ALGOS, *AGENT_NAMES)
DEFAULT_EPISODES = 50  # per condition
# Everything the benchmark writes into its folder (and so may replace).
RESULT_FILES = frozenset(
    {
        "benchmark.md",
        "benchmark.csv",
        "benchmark.json",
        "episodes.csv",
        "trajectories_nominal.png",
        "trajectories_hard.png",
        "metrics_vs_mu_tors.png",
    }
)
# Table columns, in order (labels and definitions in pivot_gym.metrics): the episode metrics
# less the bookkeeping ones.
TABLE_METRICS = tuple(m for m in EPISODE_METRICS if m not in ("terminated", "steps"))


def shipped_policies() -> dict[str, Path]:
    """The learned policies that ship in agents/pretrained/ (those present), in the safe form."""
    from pivot_gym.agents.artifacts import MANIFEST_FILE

    return {a: PRETRAINED_DIR / a for a in ALGOS if (PRETRAINED_DIR / a / MANIFEST_FILE).exists()}


def _baseline_factory(name: str) -> AgentFactory:
    from pivot_gym.baselines.agents import make_agent

    def factory(info: Mapping[str, Any]) -> Any:
        if name == "adaptive-oracle":
            # Privileged: the oracle is handed each episode's true mu_tors.
            return make_agent(name, info, mu_tors=np.asarray(info["privileged"]["mu_tors"], dtype=float))
        return make_agent(name, info)

    return factory


def _trained_factory(run_dir: Path, trust: bool) -> AgentFactory:
    from pivot_gym.agents.artifacts import load_trained

    agent = load_trained(run_dir, trust=trust)
    return lambda info: agent


def agent_factories(names: Sequence[str], policies: Mapping[str, Path], trust: bool = False) -> dict[str, AgentFactory]:
    """name -> factory(reset_info) -> agent. Learned agents come from ``policies[name]`` (a run
    folder or one of its checkpoints), loaded when this is called, so a bad policy fails early."""
    clash = sorted(set(policies) & set(AGENT_NAMES))
    if clash:
        raise ValueError(f"policy name(s) {clash} are built-in agents; give your policy another name")
    out = {}
    for name in names:
        if name in AGENT_NAMES:
            out[name] = _baseline_factory(name)
        elif name in policies:
            out[name] = _trained_factory(Path(policies[name]), trust)
        else:
            raise ValueError(f"unknown agent {name!r}: not a baseline {AGENT_NAMES} and no policy given for it")
    return out


def _cell(summary: Mapping[str, float], key: str) -> str:
    mean, std = summary[f"{key}_mean"], summary[f"{key}_std"]
    if key == "success":
        return f"{100 * mean:.0f}"
    digits = 1 if key in ("return", "mean_force_N", "peak_force_N") else 3
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def run_benchmark(
    agents: Sequence[str] = DEFAULT_AGENTS,
    conditions: Sequence[str] = tuple(CONDITIONS),
    n_episodes: int = DEFAULT_EPISODES,
    seed: int = 0,
    out_dir: Path = Path("results/benchmark"),
    policies: Mapping[str, Path] | None = None,
    plots: bool = True,
    env_kwargs: Mapping[str, Any] | None = None,
    trust: bool = False,
) -> dict[str, Any]:
    """Evaluate ``agents`` x ``conditions``; write benchmark.{md,csv,json}, episodes.csv, PNGs.

    The files are written into a fresh folder beside ``out_dir`` that then replaces it, so
    ``out_dir`` always holds one complete result set (never tables of one run and plots of another).
    """
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown:
        raise ValueError(f"unknown condition(s) {unknown}; choose from {list(CONDITIONS)}")
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    if policies is None:
        policies = shipped_policies()
    foreign = (
        sorted(p.name for p in Path(out_dir).glob("*") if p.name not in RESULT_FILES) if Path(out_dir).is_dir() else []
    )
    if foreign:
        raise FileExistsError(
            f"{out_dir} holds files the benchmark did not write ({', '.join(foreign)}); it replaces the folder "
            "whole, so choose another --out"
        )
    factories = agent_factories(agents, policies, trust)
    start = time.perf_counter()
    episodes: dict[tuple[str, str], list[Episode]] = {}
    rows, episode_rows = [], []
    summaries: list[tuple[str, str, dict[str, float]]] = []  # (condition, agent, summary), as rows
    for cond in conditions:
        for name, factory in factories.items():
            eps = evaluate(factory, CONDITIONS[cond], n_episodes, seed=seed, env_kwargs=env_kwargs)
            episodes[(name, cond)] = eps
            summary = summarize(eps)
            rows.append({"agent": name, "condition": cond, **summary})
            summaries.append((cond, name, summary))
            for e in eps:
                episode_rows.append(
                    {
                        "agent": name,
                        "condition": cond,
                        "episode": e.index,
                        "seed": e.seed,
                        "mu_tors": e.mu_tors,
                        "theta_0_deg": e.theta_0 / DEG,
                        "theta_goal_deg": e.theta_goal / DEG,
                        **e.metrics,
                    }
                )
    elapsed = time.perf_counter() - start
    table_rows = [
        {
            "condition": cond,
            "agent": name,
            **{METRICS[key].label: _cell(summary, key) for key in TABLE_METRICS},
        }
        for cond, name, summary in summaries
    ]
    header = (
        f"Benchmark: {n_episodes} episodes per condition, seed {seed}, PivotEnv-v0 at its control period; "
        "mean ± std over episodes.\n\n"
        + "\n".join(f"- `{c}`: {CONDITIONS[c].description}" for c in conditions)
        + "\n\n"
    )
    markdown = (
        header
        + markdown_table(table_rows, ["condition", "agent", *[METRICS[key].label for key in TABLE_METRICS]])
        + "\n"
    )
    with replaced_folder(Path(out_dir)) as fresh:
        _write_results(fresh, markdown, rows, episode_rows, n_episodes, seed, conditions, factories, policies)
        if plots:
            _plot(episodes, list(factories), list(conditions), fresh)
    return {"rows": rows, "markdown": markdown, "episodes": episodes, "elapsed_s": elapsed}


def _write_results(
    out_dir: Path,
    markdown: str,
    rows: list[dict[str, Any]],
    episode_rows: list[dict[str, Any]],
    n_episodes: int,
    seed: int,
    conditions: Sequence[str],
    factories: Mapping[str, AgentFactory],
    policies: Mapping[str, Path],
) -> None:
    write_text(out_dir / "benchmark.md", markdown)
    write_csv(out_dir / "benchmark.csv", rows)
    write_csv(out_dir / "episodes.csv", episode_rows)
    write_json(
        out_dir / "benchmark.json",
        {
            "n_episodes": n_episodes,
            "seed": seed,
            "conditions": {c: CONDITIONS[c].description for c in conditions},
            "agents": list(factories),
            # Only the policies that were benchmarked, each under the name its rows carry.
            "policies": {k: str(v) for k, v in policies.items() if k in factories},
            "summary": rows,
        },
    )


def _plot(episodes: dict, agents: list[str], conditions: list[str], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def save(fig, name: str) -> None:
        atomic_write(out / name, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
        plt.close(fig)

    for cond, label in (("nominal", "nominal"), ("low", "hard")):
        if cond not in conditions:
            continue
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
        ref_drawn = False
        for name in agents:
            e = episodes[(name, cond)][0]
            s = e.series
            if not ref_drawn:
                a1.plot(s["t"], s["theta_ref"] / DEG, "k--", lw=1, label="reference")
                a1.axhline(e.theta_goal / DEG, color="k", lw=0.6, ls=":")
                ref_drawn = True
            a1.plot(s["t"], s["theta"] / DEG, lw=1.2, label=name)
            a2.plot(s["t"][1:], s["force"], lw=1.0, label=name)
        a1.set_ylabel("theta [deg]")
        a2.set_ylabel("normal force [N]")
        a2.set_xlabel("t [s]")
        for a in (a1, a2):
            a.grid(True, alpha=0.3)
        a1.legend(fontsize=7, ncol=3)
        e0 = episodes[(agents[0], cond)][0]
        a1.set_title(
            f"{label} episode ({cond}): mu_tors = {e0.mu_tors:.3e}, "
            f"{e0.theta_0 / DEG:.1f} -> {e0.theta_goal / DEG:.1f} deg",
            fontsize=9,
        )
        fig.tight_layout()
        save(fig, f"trajectories_{label}.png")

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    keys = ("success", "rms_error_deg", "slip_mm")
    for name in agents:
        # One point per fixed-mu_tors condition; randomized episodes binned in 5 equal bins.
        groups: dict[float, list] = {}
        for cond in conditions:
            eps = episodes[(name, cond)]
            mu_tors = CONDITIONS[cond].mu_tors
            if isinstance(mu_tors, tuple):
                lo, hi = mu_tors
                edges = np.linspace(lo, hi, 6)
                for e in eps:
                    b = min(int(np.searchsorted(edges, e.mu_tors, side="right")) - 1, 4)
                    groups.setdefault(0.5 * (edges[b] + edges[b + 1]), []).append(e)
            else:
                groups.setdefault(float(mu_tors), []).extend(eps)
        mus = sorted(groups)
        for ax, key in zip(axes, keys, strict=True):
            means = [np.mean([e.metrics[key] for e in groups[m]]) for m in mus]
            ax.plot(np.array(mus) * 1e3, means, "o-", ms=3, lw=1, label=name)
    for ax, title in zip(axes, ("success rate", "RMS tracking error [deg]", "slip [mm]"), strict=True):
        ax.set_xlabel("mu_tors [1e-3 m N^-0.3]")
        ax.set_title(title, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.axvspan(*(1e3 * np.asarray(CONDITIONS["randomized"].mu_tors)), color="0.9", zorder=0)  # training range
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save(fig, "metrics_vs_mu_tors.png")


DESCRIPTION = """\
Every agent on the same seeded episodes under several mu_tors conditions: a Markdown table (printed
and saved as benchmark.md), benchmark.csv, benchmark.json, episodes.csv and PNG plots in --out.

Agents: the shipped PPO and SAC policies (or --policy NAME=RUN_DIR for your own) and the scripted
baselines: adaptive (thesis section 4.1), model-free (4.2), model-free without reference (4.18),
constant force, and the privileged adaptive-oracle (handed the true mu_tors)."""


class _Formatter(HelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in the option help, the description as written."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="pivot-gym benchmark", description=DESCRIPTION, formatter_class=_Formatter)
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="episodes per condition")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes (the same for every agent)")
    parser.add_argument("--out", type=Path, default=Path("results/benchmark"), help="output folder")
    parser.add_argument(
        "--agents",
        nargs="+",
        default=list(DEFAULT_AGENTS),
        metavar="NAME",
        help=f"agents, in table order; choices: {', '.join(DEFAULT_AGENTS)}, or a NAME given with --policy",
    )
    parser.add_argument(
        "--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS), help="mu_tors conditions"
    )
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="NAME=RUN_DIR",
        help="a trained run to include (repeatable); e.g. --policy myppo=runs/ppo_seed0",
    )
    parser.add_argument(
        "--trust",
        action="store_true",
        help="also load SB3's pickled model.zip/vecnormalize.pkl (e.g. an rl-zoo3 run): unpickling runs code from "
        "the files, so only for files whose source you trust; the safe form (policy.pt + manifest.json) never needs it",
    )
    parser.add_argument("--no-plots", action="store_true", help="tables only (no matplotlib needed)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    policies = shipped_policies()
    given: dict[str, Path] = {}
    for spec in args.policy:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            parser.error(f"--policy expects NAME=RUN_DIR, got {spec!r}")
        if name in AGENT_NAMES:
            parser.error(f"--policy {spec!r}: {name!r} is a built-in agent; give your policy another name")
        if name in given:
            parser.error(f"--policy: the name {name!r} is given twice")
        given[name] = Path(path)
    # Every name must be known before anything runs or is written.
    known = [*DEFAULT_AGENTS, *(n for n in given if n not in DEFAULT_AGENTS)]
    unknown = [a for a in args.agents if a not in known]
    if unknown:
        parser.error(
            f"argument --agents: unknown agent(s) {', '.join(map(repr, unknown))} (choose from {', '.join(known)})"
        )
    policies.update(given)
    agents = list(args.agents) + [n for n in given if n not in args.agents]
    missing = [a for a in agents if a not in AGENT_NAMES and a not in policies]
    if missing:
        print(f"note: no policy found for {missing} (looked in {PRETRAINED_DIR}); skipping them")
        agents = [a for a in agents if a not in missing]
    from pivot_gym.agents.artifacts import PolicyFileError

    try:
        res = run_benchmark(
            agents, args.conditions, args.episodes, args.seed, args.out, policies, not args.no_plots, trust=args.trust
        )
    except (PolicyFileError, FileNotFoundError) as exc:
        parser.error(f"--policy: {exc}")  # policies load before any episode runs or any file is written
    except FileExistsError as exc:
        parser.error(f"--out: {exc}")
    print(res["markdown"])
    print(
        f"wrote {args.out}/ (benchmark.md, .csv, .json, episodes.csv{', plots' if not args.no_plots else ''}) "
        f"in {res['elapsed_s']:.1f} s"
    )
    return 0
