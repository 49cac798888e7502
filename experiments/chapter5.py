"""The thesis's chapter 5 (closed-loop pivoting) with the scripted baselines: the runs, the table
against the thesis's statements, CSVs and figures.

Every section (:mod:`pivot_gym.experiments.sections`) runs at the design rate and at the env rate
(section 5.4.1 also at the fine rate) on its plants, through the closed-loop runner
(:mod:`pivot_gym.experiments.closed_loop`); :mod:`pivot_gym.experiments.diagnostics` says what each
run shows and :mod:`pivot_gym.experiments.figures5` draws it. ``pivot-gym reproduce`` runs this
after chapter 3.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pivot_gym.experiments.closed_loop import Run, run_many
from pivot_gym.experiments.diagnostics import GENERAL_METRICS, section_metrics
from pivot_gym.experiments.pipeline import Report, publish
from pivot_gym.experiments.sections import FAST_DESIGN, RATES, SECTIONS, Rate
from pivot_gym.io import markdown_table
from pivot_gym.metrics import METRICS
from pivot_gym.spaces import DEFAULT_FORCE_LIMIT

__all__ = ["chapter5_report", "chapter5_runs", "run_chapter5"]

_COMMON_COLS = ("section", "plant", "rate", *GENERAL_METRICS, "limit_hits")
_ADAPTIVE_COLS = (*_COMMON_COLS, "mu_hat_final", "mu_hat_simpl_final", "t_mu_2pct_s", "t_mu_0.5pct_s")
_MODEL_FREE_COLS = (
    *_COMMON_COLS,
    "s_hat_0",
    "e_0",
    "s_hat_min",
    "s_hat_max",
    "bounds",
    "below_bound",
    "above_bound",
)
_HEADERS = {
    **{name: METRICS[name].label for name in GENERAL_METRICS},
    "limit_hits": "limit hits",
    "mu_hat_final": "mu_hat end (4.7 inv.)",
    "mu_hat_simpl_final": "-1/(2 b_hat) end",
    "t_mu_2pct_s": "t mu_hat 2% [s]",
    "t_mu_0.5pct_s": "t mu_hat 0.5% [s]",
    "s_hat_0": "s_hat(0)",
    "e_0": "e(0) [rad/s]",
    "s_hat_min": "s_hat min",
    "s_hat_max": "s_hat max",
    "below_bound": "n(s_hat<=-M)",
    "above_bound": "n(s_hat>1)",
}


def chapter5_runs(fast: bool = False) -> tuple[list[Run], Rate]:
    """Every section at the design rate (or FAST_DESIGN) and the env rate (plus its extra rates
    unless ``fast``), on each of its plants; and the design rate used."""
    design = FAST_DESIGN if fast else RATES["design"]
    requests = []
    for sec in SECTIONS:
        rates = [design, RATES["env"]] + ([] if fast else [RATES[r] for r in sec.extra_rates])
        for rate in rates:
            for model in sec.plants:
                requests.append((sec, model, rate))
    return run_many(requests), design


def chapter5_report(fast: bool = False) -> Report:
    """Run chapter 5; the Report holds the Markdown, the long-form rows (section, plant, rate,
    metric, ours, thesis), one summary row per run, and the figures."""
    runs, design = chapter5_runs(fast)
    rows: list[dict[str, Any]] = []
    summary: list[dict[str, Any]] = []
    for run in runs:
        m = section_metrics(run)
        key = {"section": run.section.key, "plant": run.plant_model, "rate": run.rate.label}
        summary.append({**key, **m})
        rows += [{**key, "metric": k, "ours": v, "thesis": run.section.thesis.get(k, "")} for k, v in m.items()]

    def figures(out_dir: Path) -> None:
        from pivot_gym.experiments.figures5 import plot_chapter5

        plot_chapter5(runs, out_dir)

    return Report(
        name="chapter5",
        markdown=_markdown(summary, design, fast),
        tables={"chapter5_rows": rows, "chapter5_summary": summary},
        figures=figures,
    )


def run_chapter5(out_dir: Path, *, fast: bool = False, plots: bool = True) -> dict[str, Any]:
    """Run every chapter-5 section at the design and env rates; write table, CSVs and PNGs.

    Returns ``{"rows": [...], "summary": [...], "markdown": str}``: ``rows`` in long form
    (section, plant, rate, metric, ours, thesis), ``summary`` one dict per run.
    """
    report = chapter5_report(fast)
    publish(report, out_dir, plots=plots)
    return {
        "rows": report.tables["chapter5_rows"],
        "summary": report.tables["chapter5_summary"],
        "markdown": report.markdown,
    }


def _comparison(summary: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (section, plant, thesis claim): our value per rate beside the thesis's."""
    by_key: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for row in summary:
        by_key.setdefault((row["section"], row["plant"]), {})[row["rate"].split(" ")[0]] = row
    out = []
    for sec in SECTIONS:
        for plant in sec.plants:
            rates = by_key.get((sec.key, plant), {})
            for metric, claim in sec.thesis.items():
                row = {"section": sec.key, "plant": plant, "metric": metric}
                for rate in ("design", "fast", "env", "fine"):
                    if rate in rates:
                        row[rate] = rates[rate].get(metric, "")
                row["thesis"] = claim
                out.append(row)
    return out


def _rate_names(fast: bool) -> list[str]:
    return ["fast", "env"] if fast else ["design", "env", "fine"]


def _markdown(summary: list[dict[str, Any]], design: Rate, fast: bool) -> str:
    lines = ["## Chapter 5: closed-loop pivoting with the thesis's controllers", ""]
    if fast:
        lines += [
            f"**--fast: the 'design' rows use a {design.control_dt:g} s step, not the thesis's 1e-4 s.**",
            "",
        ]
    rates = [design.label, RATES["env"].label] + ([] if fast else [RATES["fine"].label])
    lines += [
        "Rates: " + "; ".join(rates) + f". Force limit {DEFAULT_FORCE_LIMIT:g} N at every rate (counted in "
        "'limit hits'). Every run goes through PivotVectorEnv (float32 observations, the controller "
        "updated once per control period).",
        "",
        "### Thesis statements vs ours",
        "",
        markdown_table(_comparison(summary), ["section", "plant", "metric", *_rate_names(fast), "thesis"]),
        "",
        "### Sections",
        "",
    ]
    lines += [f"- **{sec.key}** {sec.title} ({sec.figures})" for sec in SECTIONS]
    adaptive = [r for r in summary if "mu_hat_final" in r]
    model_free = [r for r in summary if "s_hat_min" in r]
    lines += [
        "",
        "### Adaptive controller (4.9-4.11)",
        "",
        markdown_table(adaptive, list(_ADAPTIVE_COLS), _HEADERS),
        "",
        "### Model-free controller (4.16; 5.4.2: 4.18)",
        "",
        markdown_table(model_free, list(_MODEL_FREE_COLS), _HEADERS),
        "",
    ]
    return "\n".join(lines)
