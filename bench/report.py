"""The benchmark's Markdown page (benchmark.md): the header explaining the columns, the table by tier of
each suite, the summary, the per-condition tables under suite and tier headings, and the provenance line.

The page's prose is the template ``bench/templates/benchmark.md`` (package data), rendered with the
standard library's :class:`string.Template`: its ``$name`` placeholders are filled by
:func:`benchmark_page`, and :func:`render` (:func:`pivot_gym.io.fill_template`) refuses a template whose
placeholders are not exactly the fields given (a missing or misspelt one fails instead of leaving
``$name`` in the page).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

from pivot_gym.baselines.agents import REFERENCE_AGENT_NAMES
from pivot_gym.bench.conditions import SUITE
from pivot_gym.bench.episodes import EPISODE_METRICS
from pivot_gym.bench.roster import EPISODE_TIME, RATE_LABEL, AgentSpec
from pivot_gym.bench.scoring import BASELINE, TARGETS, passes, pct
from pivot_gym.io import fill_template, markdown_table
from pivot_gym.metrics import METRICS

__all__ = ["TABLE_METRICS", "PageData", "benchmark_page", "provenance_line", "render", "template_text", "usual_count"]

# Table columns after success and RMS error (labels and definitions in pivot_gym.metrics): the
# episode metrics less the bookkeeping ones.
TABLE_METRICS = tuple(m for m in EPISODE_METRICS if m not in ("terminated", "steps"))


def template_text(name: str) -> str:
    """The text of ``bench/templates/<name>`` (installed with the package)."""
    return (resources.files("pivot_gym.bench") / "templates" / name).read_text(encoding="utf-8")


def render(name: str, fields: Mapping[str, object]) -> str:
    """Template ``name`` with every placeholder filled from ``fields``; the fields must be exactly its
    placeholders (ValueError naming the missing and the unused ones otherwise)."""
    return fill_template(template_text(name), fields, name=f"template {name}")


@dataclass(frozen=True)
class PageData:
    """What benchmark.md shows: the run's episodes per condition and seed (``counts``), its seed, its ``conditions``
    and the design-rate rows' ``design`` conditions, the agents (``specs``), the ``summary`` rows
    (scoring.summary_rows), the per-condition ``rows`` (scoring.condition_rows), the provenance ``record``,
    the conditions by suite and tier (``groups``: scoring.suite_tiers) and the ``tiers`` rows
    (scoring.tier_rows)."""

    counts: Mapping[str, int]
    seed: int
    conditions: Sequence[str]
    design: Sequence[str]
    specs: Sequence[AgentSpec]
    summary: Sequence[Mapping[str, Any]]
    rows: Sequence[Mapping[str, Any]]
    record: Mapping[str, Any]
    groups: Mapping[str, Mapping[str, Sequence[str]]]
    tiers: Sequence[Mapping[str, Any]]


def benchmark_page(page: PageData) -> str:
    """benchmark.md: the header (episodes, seed, the design-rate rows and their conditions, what the columns
    mean, each condition described with its tier), the table by tier of each suite, the summary table, the
    per-condition tables under suite and tier headings, and the provenance line."""
    design_names = [s.name for s in page.specs if s.kind == "design-rate"]
    design_rate = (
        f"; {', '.join(f'`{n}`' for n in design_names)} every {RATE_LABEL} s plant step over the same "
        f"{EPISODE_TIME:g} s, **on {', '.join(page.design) or 'no condition'} only** (their cost: docs/benchmark.md)"
        if design_names
        else ""
    )
    suites = ", ".join(f"{name} ({sum(map(len, tiers.values()))} conditions)" for name, tiers in page.groups.items())
    suites = f"suite{'s' if len(page.groups) > 1 else ''} {suites}"
    usual = usual_count(page.counts)
    others = {n: [c for c, k in page.counts.items() if k == n] for n in page.counts.values() if n != usual}
    own = "; ".join(f"{n} on {', '.join(names)}" for n, names in others.items())
    return render(
        "benchmark.md",
        {
            "n_episodes": usual,
            "other_counts": f" ({own}: their own count)" if own else "",
            "seed": page.seed,
            "suites": suites,
            "design_rate": design_rate,
            "success_target": pct(TARGETS["success"]),
            "success_low_target": pct(TARGETS["success_low"]),
            "rms_fraction_target": pct(TARGETS["rms_fraction"]),
            "baseline": BASELINE,
            # One line each, the last one ending the list (the template puts a blank line after it).
            "conditions": "".join(f"- `{c}` ({SUITE[c].tier}): {SUITE[c].description}\n" for c in page.conditions),
            "tier_tables": _tier_tables(page.groups, page.tiers),
            "summary_table": _summary_table(page.summary),
            "condition_table": _condition_tables(page.groups, page.rows),
            "provenance": provenance_line(page.record),
        },
    )


def usual_count(counts: Mapping[str, int]) -> int:
    """The number of episodes most conditions run (ties: the first condition's; 0 for none)."""
    values = list(counts.values())
    return max(values, key=values.count) if values else 0


def _tier_tables(groups: Mapping[str, Mapping[str, Sequence[str]]], tiers: Sequence[Mapping[str, Any]]) -> str:
    """Per suite, one row per agent and one column per tier: success over the tier's episodes with its
    Wilson interval, and the tier's conditions passed."""
    out = []
    for suite, by_tier in groups.items():
        cells: dict[str, dict[str, Any]] = {}
        for t in tiers:
            if t["suite"] != suite:
                continue
            row = cells.setdefault(t["agent"], {"agent": t["agent"], "seeds": t["seeds"]})
            row[_tier_header(t["tier"], by_tier[t["tier"]])] = (
                f"{_pct1(t['success_mean'])} [{_pct1(t['success_low'])}, {_pct1(t['success_high'])}], "
                f"{t['passed']}/{len(t['conditions'])}"
            )
        columns = ["agent", "seeds", *(_tier_header(tier, names) for tier, names in by_tier.items())]
        leaders = [_leader(tier, names, [t for t in tiers if t["suite"] == suite]) for tier, names in by_tier.items()]
        table = markdown_table(list(cells.values()), columns)
        out.append(f"### Suite {suite}\n\n{table}" + "".join(f"\n\n{line}" for line in leaders if line))
    return "\n\n".join(out)


def _leader(tier: str, names: Sequence[str], tiers: Sequence[Mapping[str, Any]]) -> str:
    """Which agent wins the tier and by how much: the highest success over the tier's episodes among the agents
    that ran all of its conditions (the privileged reference aside, which sees what the tier hides), the next
    one, both with their intervals, and whether the intervals overlap."""
    rivals = [t for t in tiers if t["tier"] == tier and len(t["conditions"]) == len(names)]
    rivals = sorted(
        (t for t in rivals if t["agent"] not in REFERENCE_AGENT_NAMES),
        key=lambda t: (-t["success_mean"], -t["success_low"]),
    )
    if len(rivals) < 2:
        return ""
    first, second = rivals[:2]
    gap = 100 * (first["success_mean"] - second["success_mean"])
    apart = first["success_low"] > second["success_high"]
    lead = f"{gap:.1f} points above" if round(gap, 1) > 0 else "level with"
    return (
        f"Best on the {tier} tier: `{first['agent']}`, {_rate(first)}, {lead} `{second['agent']}`"
        f" ({_rate(second)}); {'the intervals do not overlap' if apart else 'the intervals overlap'}."
    )


def _rate(t: Mapping[str, Any]) -> str:
    return f"{_pct1(t['success_mean'])} % [{_pct1(t['success_low'])}, {_pct1(t['success_high'])}]"


def _pct1(x: float) -> str:
    """A rate in per cent to a tenth: a tier pools hundreds of episodes, so whole per cent would show an interval
    such as [99.7, 100] as [100, 100]."""
    return f"{100 * x:.1f}"


def _tier_header(tier: str, names: Sequence[str]) -> str:
    return f"{tier} ({len(names)} condition{'s' if len(names) != 1 else ''}): success [%] [95 % CI], passed"


def _condition_tables(groups: Mapping[str, Mapping[str, Sequence[str]]], rows: Sequence[Mapping[str, Any]]) -> str:
    """The per-condition table of each suite and tier, under a heading naming both (rows in ``rows``' order)."""
    out = []
    for suite, by_tier in groups.items():
        for tier, names in by_tier.items():
            mine = [r for r in rows if r["condition"] in names]
            if mine:
                out.append(f"### Suite {suite}, {tier} tier\n\n{_full_table(mine)}")
    return "\n\n".join(out)


def _ci(point: float, low: float, high: float, digits: int = 3, scale: float = 1.0) -> str:
    return f"{scale * point:.{digits}f} [{scale * low:.{digits}f}, {scale * high:.{digits}f}]"


def _summary_table(summary: Sequence[Mapping[str, Any]]) -> str:
    def poi(e: Mapping[str, float] | None, seeds: int) -> str:
        if e is None:
            return ""
        return _ci(e["point"], e["low"], e["high"], 2) if seeds > 1 else f"{e['point']:.2f} (1 seed)"

    table = [
        {
            "agent": s["agent"],
            "seeds": s["seeds"],
            "passed": f"{s['passed']}/{s['conditions']}",
            "worst condition: success [%]": f"{s['worst_condition']}: {pct(s['worst_success'])} "
            f"[{pct(s['worst_success_low'])}, {pct(s['worst_success_high'])}]",
            f"RMS < {BASELINE}": "" if s["rms_compared"] is None else f"{s['rms_below_baseline']}/{s['rms_compared']}",
            "nominal success [%]": ""
            if s["nominal_success"] is None
            else f"{pct(s['nominal_success'])} [{pct(s['nominal_success_low'])}, {pct(s['nominal_success_high'])}]",
            "nominal RMS [deg]": "" if s["nominal_rms_error_deg"] is None else s["nominal_rms_error_deg"],
            "P(RMS better)": poi(s["poi_rms"], s["seeds"]),
            "P(success better)": poi(s["poi_success"], s["seeds"]),
            "target gap": s["gap"],
        }
        for s in summary
    ]
    return markdown_table(table)


def _cell(row: Mapping[str, Any], key: str) -> str:
    mean, std = row[f"{key}_mean"], row[f"{key}_std"]
    digits = 1 if key in ("return", "mean_force_N", "peak_force_N") else 3
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _rms_cell(row: Mapping[str, Any]) -> str:
    if "rms_error_deg_seed_mean_low" in row:
        return _ci(row["rms_error_deg_mean"], row["rms_error_deg_seed_mean_low"], row["rms_error_deg_seed_mean_high"])
    if "rms_error_deg_episode_mean_low" in row:
        return _ci(
            row["rms_error_deg_mean"], row["rms_error_deg_episode_mean_low"], row["rms_error_deg_episode_mean_high"]
        )
    return f"{row['rms_error_deg_mean']:.3f}"


def _full_table(rows: Sequence[Mapping[str, Any]]) -> str:
    others = [m for m in TABLE_METRICS if m not in ("success", "rms_error_deg")]
    table = []
    for r in rows:
        iqm = (
            _ci(r["rms_error_deg_seed_iqm"], r["rms_error_deg_seed_iqm_low"], r["rms_error_deg_seed_iqm_high"])
            if "rms_error_deg_seed_iqm" in r
            else ""
        )
        table.append(
            {
                "condition": r["condition"],
                "agent": r["agent"],
                "seeds": r["seeds"],
                "success [%] [95 % CI]": f"{pct(r['success_mean'])} [{pct(r['success_low'])}, "
                f"{pct(r['success_high'])}]" + ("" if passes(r) else " ✗"),
                "RMS error [deg] mean [95 % CI]": _rms_cell(r),
                "RMS IQM over seeds [95 % CI]": iqm,
                **{METRICS[m].label: _cell(r, m) for m in others},
            }
        )
    return markdown_table(table)


def provenance_line(record: Mapping[str, Any]) -> str:
    """One line naming what made the results: pivot-gym's version and commit, Python, the libraries, the CPU
    and each policy's path with a SHA-256 prefix (``record``: :func:`pivot_gym.agents.provenance.provenance`)."""
    policies = ", ".join(
        f"{name}: {entry['path']} ({entry['sha256'][:12]})" for name, entry in record["policies"].items()
    )
    libs = ", ".join(f"{k} {v}" for k, v in record["libraries"].items() if v)
    commit = record["git_commit"] or "none"
    dirty = " (uncommitted changes)" if record["git_dirty"] else ""
    return (
        f"Provenance: pivot-gym {record['pivot_gym']}, commit {commit}{dirty}; Python {record['python']}, {libs}; "
        f"CPU {record['cpu']} ({record['cpu_count']} cores); policies: {policies or 'none'} "
        "(SHA-256 prefixes; full hashes in benchmark.json)."
    )
