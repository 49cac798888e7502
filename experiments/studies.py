"""Parameter studies behind two choices in docs/baselines.md: the alpha_b sweep (which adaptation
gain gives the thesis's "about 5 s") and the controllers' step-size convergence.

Both are sets of chapter-5 runs through :func:`pivot_gym.experiments.closed_loop.run_many`: the
alpha_b values run side by side in one batch, each step size is one batch per controller.
``pivot-gym reproduce --studies`` writes them with the chapters.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from pivot_gym.experiments.closed_loop import run_many
from pivot_gym.experiments.diagnostics import GENERAL_METRICS, section_metrics
from pivot_gym.experiments.pipeline import Report
from pivot_gym.experiments.sections import RATES, SECTIONS, Rate
from pivot_gym.io import markdown_table

__all__ = ["alpha_b_sweep", "step_convergence", "studies_report"]

_SEC = {s.key: s for s in SECTIONS}
ALPHA_B_VALUES = (7.5e-3, 7.5e1, 7.5e2, 7.5e3, 2.5e4, 7.5e4)
STEP_SIZES = (5e-4, 2e-4, 1e-4, 5e-5, 2.5e-5)
CONVERGENCE_SECTIONS = ("5.3.1", "5.3.3", "5.4", "5.4.1", "5.4.2")


def alpha_b_sweep(values: tuple[float, ...] = ALPHA_B_VALUES) -> list[dict[str, Any]]:
    """Section 5.3.1 (combined, design rate) for several alpha_b: which gives 'about 5 s' (the YAML note)."""
    sec = _SEC["5.3.1"]
    variants = [dataclasses.replace(sec, overrides={**sec.overrides, "alpha_b": v}) for v in values]
    runs = run_many([(v, "combined", RATES["design"]) for v in variants])
    keys = ("final_offset_deg", "final_y_mm", "mu_hat_final", "t_mu_2pct_s", "t_mu_0.5pct_s")
    rows = []
    for value, run in zip(values, runs, strict=True):
        m = section_metrics(run)
        rows.append({"alpha_b": value, **{k: m[k] for k in keys}})
    return rows


def step_convergence(dts: tuple[float, ...] = STEP_SIZES) -> list[dict[str, Any]]:
    """Each controller on the combined plant at several update/plant steps (substeps = 1)."""
    requests = [(_SEC[key], "combined", Rate("step", dt, 1)) for key in CONVERGENCE_SECTIONS for dt in dts]
    rows = []
    for (sec, _, rate), run in zip(requests, run_many(requests), strict=True):
        m = section_metrics(run)
        rows.append(
            {"section": sec.key, "dt_s": rate.control_dt, **{k: m[k] for k in (*GENERAL_METRICS, "limit_hits")}}
        )
    return rows


def studies_report() -> Report:
    """Both studies as one Report (chapter5_studies.md and a CSV each)."""
    sweep, conv = alpha_b_sweep(), step_convergence()
    text = (
        "### alpha_b sweep (5.3.1, combined, 1e-4 s)\n\n"
        + markdown_table(sweep)
        + "\n\n### Step-size convergence (combined plant, controller updated every step)\n\n"
        + markdown_table(conv)
        + "\n"
    )
    return Report(
        name="chapter5_studies",
        markdown=text,
        tables={"chapter5_alpha_b_sweep": sweep, "chapter5_step_convergence": conv},
    )
