"""Reproduce the thesis's chapter 5 (closed-loop pivoting) with the scripted baselines.

Every section runs at two controller rates:

* ``design``: the controller is evaluated at every plant step of 1e-4 s, as the thesis's
  Simulink models evaluate it at every ode3 solver step (section 3.2);
* ``env``: PivotEnv-v0's setting, the force held for 0.01 s over 5 plant steps of 2 ms.

For section 5.4.1 a ``fine`` rate (2.5e-5 s) is added: the model-free law on the Table 5.3
object is at the edge of discrete-time stability at 1e-4 s (see docs/baselines.md). The table
puts our numbers beside what the thesis states; figures comparable to Figs. 5.1-5.21 are
written per section and rate. ``python -m pivot_gym.experiments.chapter5 --out DIR`` runs it standalone;
``pivot-gym reproduce`` runs it after chapter 3.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pivot_gym.baselines.adaptive import AdaptiveController, model_parameters
from pivot_gym.baselines.config import load_config
from pivot_gym.baselines.known import KnownPlant
from pivot_gym.baselines.model_free import ModelFreeController
from pivot_gym.experiments.simulate import Trajectory, simulate

from pivot_gym.io import markdown_table, write_csv, write_text
from pivot_gym.params import MU_TORS_THESIS_MISMATCH, THESIS_TABLE_3_1, THESIS_TABLE_5_3, PlantParams
from pivot_gym.reference import Reference
from pivot_gym.spaces import DEFAULT_CONTROL_PERIOD, DEFAULT_SUBSTEPS

__all__ = [
    "RATES",
    "SECTIONS",
    "Section",
    "alpha_b_sweep",
    "main",
    "run_chapter5",
    "run_section",
    "step_convergence",
]

DEG = math.pi / 180.0
MU_TORS_NOMINAL = THESIS_TABLE_3_1.contact.mu_tors  # 0.643e-3
HB_OF_PLANT = {"combined": "comb", "rotational": "rot"}  # h/b parameterization per plant (4.6/4.7)
# Move time of the "much slower" trajectory of section 5.3.2 (not printed; 3x our 2 s default).
SLOW_MOVE_TIME = 6.0


@dataclass(frozen=True)
class Rate:
    name: str
    control_dt: float
    substeps: int

    @property
    def label(self) -> str:
        plant_dt = self.control_dt / self.substeps
        if self.substeps == 1:
            return f"{self.name} ({self.control_dt:g} s)"
        return f"{self.name} ({self.control_dt:g} s ZOH, {self.substeps}x{plant_dt:g} s)"


RATES = {
    "design": Rate("design", 1e-4, 1),
    "env": Rate("env", DEFAULT_CONTROL_PERIOD, DEFAULT_SUBSTEPS),
    "fine": Rate("fine", 2.5e-5, 1),
}
FAST_DESIGN = Rate("fast", 5e-4, 1)  # --fast: a quick look, NOT the design rate


@dataclass(frozen=True)
class Section:
    """One thesis scenario. ``overrides`` change the YAML controller parameters as the text says."""

    key: str
    title: str
    figures: str
    config: str  # configs/baselines/<config>.yaml
    plant: PlantParams
    plants: tuple[str, ...]
    theta_0_deg: float
    theta_d_deg: float
    t_final: float
    move_time: float = 2.0
    overrides: dict[str, Any] = field(default_factory=dict)
    thesis: dict[str, str] = field(default_factory=dict)
    extra_rates: tuple[str, ...] = ()

    @property
    def tracking(self) -> bool:
        return self.config != "model_free_noref"

    def reference(self) -> Reference:
        ref = load_config(self.config).reference
        return Reference(
            self.theta_0_deg * DEG,
            self.theta_d_deg * DEG,
            lambda0=ref.lambda0,
            move_time=self.move_time,
            tracking=self.tracking,
        )

    def controller(self, plant_model: str) -> AdaptiveController | ModelFreeController:
        cfg = load_config(self.config)
        params = dataclasses.replace(cfg.controller, **self.overrides)
        if cfg.kind == "adaptive":
            params = dataclasses.replace(params, model=HB_OF_PLANT[plant_model])
            return AdaptiveController(params, KnownPlant.from_plant(self.plant))
        return ModelFreeController(params)


_NO_ADAPT = {"alpha_h": 0.0, "alpha_b": 0.0}  # Table 5.2's first values

_PAIR = ("combined", "rotational")

# A data table, one scenario per block (kept out of the formatter).
# fmt: off
SECTIONS: tuple[Section, ...] = (
    Section(
        key="5.2.1", title="known mu_tors, no adaptation", figures="Figs. 5.2-5.3", config="adaptive",
        plant=THESIS_TABLE_3_1, plants=_PAIR, theta_0_deg=27.0, theta_d_deg=0.0, t_final=8.0,
        overrides={**_NO_ADAPT, "mu_tors": MU_TORS_NOMINAL},
        thesis={"overshoot_deg": "0 (no overshoot)", "final_y_mm": "about -0.043"},
    ),
    Section(
        key="5.2.2", title="controller mu_tors 0.85e-3 vs plant 0.643e-3, no adaptation",
        figures="Figs. 5.4-5.5", config="adaptive",
        plant=THESIS_TABLE_3_1, plants=_PAIR, theta_0_deg=27.0, theta_d_deg=0.0, t_final=8.0,
        overrides={**_NO_ADAPT, "mu_tors": MU_TORS_THESIS_MISMATCH},
        thesis={"final_error_deg": "about -3 (ends 3 deg under the goal)", "final_y_mm": "about -0.047"},
    ),
    Section(
        key="5.3.1", title="adaptation on, controller mu_tors 0.85e-3", figures="Figs. 5.6-5.9",
        config="adaptive",
        plant=THESIS_TABLE_3_1, plants=_PAIR, theta_0_deg=27.0, theta_d_deg=0.0, t_final=8.0,
        overrides={"mu_tors": MU_TORS_THESIS_MISMATCH},
        thesis={
            "final_error_deg": "about 0 (reaches the goal)",
            "overshoot_deg": "0",
            "max_track_err_deg": "an error in the first 1.5 s (not quantified)",
            "t_mu_0.5pct_s": "about 5 (mu_tors_hat reaches 0.643e-3)",
            "final_y_mm": "about -0.043 (5.3.2 text)",
        },
    ),
    Section(
        key="5.3.2", title=f"slower trajectory (move_time {SLOW_MOVE_TIME:g} s)", figures="Figs. 5.10-5.11",
        config="adaptive",
        plant=THESIS_TABLE_3_1, plants=_PAIR, theta_0_deg=27.0, theta_d_deg=0.0, t_final=12.0,
        move_time=SLOW_MOVE_TIME,
        overrides={"mu_tors": MU_TORS_THESIS_MISMATCH},
        thesis={
            "final_error_deg": "about 0",
            "t_mu_0.5pct_s": "about 5",
            "final_y_mm": "about -0.043 (as 5.3.1)",
        },
    ),
    Section(
        key="5.3.3", title="Table 5.3 object (plant mu_tors 0.85e-3, controller 0.643e-3), goal -80 deg",
        figures="Figs. 5.12-5.15", config="adaptive",
        plant=THESIS_TABLE_5_3, plants=_PAIR, theta_0_deg=-25.0, theta_d_deg=-80.0, t_final=8.0,
        overrides={"mu_tors": MU_TORS_NOMINAL},
        thesis={
            "overshoot_deg": "about 1.5",
            "final_error_deg": "about -1.5",
            "mu_hat_simpl_final": "does not reach 0.85e-3",
            "final_y_mm": "combined > rotational; > 30x Fig. 5.9 (> 1.3 mm)",
        },
    ),
    Section(
        key="5.4", title="model-free, Table 5.4", figures="Figs. 5.16-5.17", config="model_free",
        plant=THESIS_TABLE_3_1, plants=("combined",), theta_0_deg=27.0, theta_d_deg=0.0, t_final=8.0,
        thesis={
            "overshoot_deg": "0 (tracks very well)",
            "s_hat_min": "about -0.3 (jumps to -0.3, then -> 0)",
            "final_y_mm": "like Fig. 5.9 (about -0.043)",
        },
    ),
    Section(
        key="5.4.1", title="model-free, Table 5.3 object, goal -80 deg, K_mf 0.04", figures="Figs. 5.18-5.19",
        config="model_free",
        plant=THESIS_TABLE_5_3, plants=("combined",), theta_0_deg=-25.0, theta_d_deg=-80.0, t_final=8.0,
        overrides={"K_mf": 0.04},
        thesis={"overshoot_deg": "0 (no overshoot)", "final_y_mm": "less than 5.3.3 (adaptive)"},
        extra_rates=("fine",),
    ),
    Section(
        key="5.4.2", title="model-free without reference (4.18), Table 5.5", figures="Figs. 5.20-5.21",
        config="model_free_noref",
        plant=THESIS_TABLE_3_1, plants=_PAIR, theta_0_deg=27.0, theta_d_deg=0.0, t_final=8.0,
        thesis={
            "overshoot_deg": "0",
            "final_error_deg": "> 0 (positive steady-state error)",
            "final_y_mm": "rotational -0.042; combined about 0.002 further (-0.044)",
            "e_0": "1.4 (the thesis calls it e_hat(0); e_hat(0) = e(0)/rho_0 = 0.236)",
        },
    ),
)
# fmt: on


# ------------------------------------------------------------------------------------ metrics


@dataclass
class Run:
    section: Section
    plant_model: str
    rate: Rate
    controller: Any
    traj: Trajectory
    wall_s: float

    @property
    def theta(self) -> np.ndarray:
        return self.traj.theta[:, 0]

    def mu_hat(self) -> np.ndarray:
        """mu_tors_hat by inverting (4.7) for the controller's model (adaptive only)."""
        tr = self.traj
        return self.controller.mu_tors_estimate(tr.ctrl[:, 0, :], tr.theta[:, 0], tr.force[:, 0])

    def mu_hat_simpl(self) -> np.ndarray:
        """-1/(2 b_hat): the simplified-model inversion, defined whenever b_hat < 0."""
        b = self.traj.ctrl[:, 0, 1]
        return np.where(b < 0, -0.5 / np.where(b < 0, b, -1.0), np.nan)

    def s_hat(self) -> np.ndarray:
        tr = self.traj
        return self.controller.normalized_error(
            tr.t, tr.theta[:, 0], tr.omega[:, 0], tr.theta_ref[:, 0], tr.omega_ref[:, 0]
        )

    def true_hb(self) -> tuple[np.ndarray, np.ndarray]:
        """h_*, b_* of the plant (true mu_tors) along the run (Figs. 5.7, 5.13)."""
        tr = self.traj
        known = KnownPlant.from_plant(self.section.plant)
        return model_parameters(
            HB_OF_PLANT[self.plant_model],
            known,
            self.section.plant.contact.mu_tors,
            tr.theta[:, 0],
            tr.omega[:, 0],
            tr.v_y[:, 0],
            tr.force[:, 0],
        )

    def metrics(self) -> dict[str, Any]:
        sec, tr = self.section, self.traj
        goal = sec.theta_d_deg
        th = np.degrees(self.theta)
        down = math.copysign(1.0, sec.theta_d_deg - sec.theta_0_deg)
        f = tr.force[:-1, 0]
        out: dict[str, Any] = {
            "overshoot_deg": max(0.0, float(np.max(down * (th - goal)))),
            "final_error_deg": float(th[-1] - goal),
            "max_track_err_deg": float(np.max(np.abs(th - np.degrees(tr.theta_ref[:, 0])))),
            "final_y_mm": float(1e3 * tr.y[-1, 0]),
            "peak_force_N": float(np.max(f)),
            "max_force_jump_N": float(np.max(np.abs(np.diff(f)))) if f.size > 1 else 0.0,
            "limit_hits": int(tr.ctrl[-1, 0, -1]),
        }
        if isinstance(self.controller, AdaptiveController):
            mu_plant = sec.plant.contact.mu_tors
            mu_hat = self.mu_hat()
            out["mu_hat_final"] = float(mu_hat[-1])
            out["mu_hat_simpl_final"] = float(self.mu_hat_simpl()[-1])
            if self.controller.params.alpha_b > 0:
                rel = np.abs(mu_hat / mu_plant - 1.0)
                out["t_mu_2pct_s"] = _settle_time(tr.t, rel, 0.02)
                out["t_mu_0.5pct_s"] = _settle_time(tr.t, rel, 0.005)
        else:
            s_hat = self.s_hat()
            p = self.controller.params
            out["s_hat_0"] = float(s_hat[0])
            if not sec.tracking:
                out["e_0"] = float(s_hat[0] * self.controller.rho(0.0))
            out["s_hat_min"] = float(np.min(s_hat))
            out["s_hat_max"] = float(np.max(s_hat))
            out["bounds"] = f"({0.0 - p.M:g}, 1]"
            out["below_bound"] = int(tr.ctrl[-1, 0, 0])
            out["above_bound"] = int(tr.ctrl[-1, 0, 1])
        return out


def _settle_time(t: np.ndarray, rel_err: np.ndarray, tol: float) -> float:
    """First time after which rel_err stays <= tol (inf if it never settles; NaN counts as out)."""
    bad = np.flatnonzero(~(rel_err <= tol))
    if bad.size == 0:
        return 0.0
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < t.size else math.inf


def run_section(section: Section, plant_model: str, rate: Rate) -> Run:
    """Simulate one section on one plant at one controller rate."""
    ctrl = section.controller(plant_model)
    start = time.perf_counter()
    tr = simulate(
        ctrl,
        section.plant,
        section.reference(),
        section.t_final,
        model=plant_model,
        control_dt=rate.control_dt,
        substeps=rate.substeps,
    )
    return Run(section, plant_model, rate, ctrl, tr, time.perf_counter() - start)


_COMMON_COLS = (
    "section",
    "plant",
    "rate",
    "overshoot_deg",
    "final_error_deg",
    "final_y_mm",
    "peak_force_N",
    "max_force_jump_N",
    "limit_hits",
)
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
    "overshoot_deg": "overshoot [deg]",
    "final_error_deg": "final err [deg]",
    "final_y_mm": "y end [mm]",
    "peak_force_N": "peak f_n [N]",
    "max_force_jump_N": "max step of f_n [N]",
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


def run_chapter5(out_dir: Path, *, fast: bool = False, plots: bool = True) -> dict[str, Any]:
    """Run every chapter-5 section at the design and env rates; write table, CSV and PNGs.

    Returns ``{"rows": [...], "summary": [...], "markdown": str}``: ``rows`` in long form
    (section, plant, rate, metric, ours, thesis), ``summary`` one dict per run.
    """
    out_dir = Path(out_dir)
    design = FAST_DESIGN if fast else RATES["design"]
    runs: list[Run] = []
    for sec in SECTIONS:
        rates = [design, RATES["env"]] + ([] if fast else [RATES[r] for r in sec.extra_rates])
        for rate in rates:
            for model in sec.plants:
                runs.append(run_section(sec, model, rate))
    rows: list[dict[str, Any]] = []
    summary: list[dict[str, Any]] = []
    for run in runs:
        m = run.metrics()
        summary.append({"section": run.section.key, "plant": run.plant_model, "rate": run.rate.label, **m})
        for key, value in m.items():
            rows.append(
                {
                    "section": run.section.key,
                    "plant": run.plant_model,
                    "rate": run.rate.label,
                    "metric": key,
                    "ours": value,
                    "thesis": run.section.thesis.get(key, ""),
                }
            )
    text = _markdown(summary, design, fast)
    write_text(out_dir / "chapter5.md", text)
    write_csv(out_dir / "chapter5_rows.csv", rows)
    write_csv(out_dir / "chapter5_summary.csv", summary)
    if plots:
        _plot(runs, out_dir)
    return {"rows": rows, "summary": summary, "markdown": text}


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
        "Rates: " + "; ".join(rates) + ". Force limit 50 N at every rate (counted in 'limit hits').",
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


# ------------------------------------------------------------------------------------ figures

_COLORS = {"combined": "tab:blue", "rotational": "tab:red"}


def _stride(n: int, target: int = 4000) -> slice:
    return slice(None, None, max(1, n // target))


def _plot(runs: list[Run], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pivot_gym.io import atomic_write

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        atomic_write(out / name, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
        plt.close(fig)

    # Fig. 5.1: reference input and output.
    ref = SECTIONS[0].reference()
    t = np.linspace(0.0, 5.0, 1001)
    fig, ax = plt.subplots(figsize=(7, 3.4))
    ax.plot(t, np.degrees(ref(t).theta), "b-", label="theta_m (reference, eq. 4.1)")
    ax.plot(t, np.degrees(ref.input_angle(t)), "b:", label="theta_in (input)")
    ax.set_ylabel("angle [deg]")
    ax2 = ax.twinx()
    dt = t[1] - t[0]
    ax2.plot(t, np.degrees(np.gradient(ref.input_angle(t), dt)), "r-", label="d theta_in/dt")
    ax2.set_ylabel("input velocity [deg/s]", color="r")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="center right", fontsize=8)
    ax.set_title(f"Fig. 5.1: reference (move_time {ref.move_time:g} s, lambda0 {ref.lambda0:g} rad/s)", fontsize=9)
    save(fig, "fig_5_1_reference.png")

    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.section.key, run.rate.name), []).append(run)
    for (key, rate_name), group in groups.items():
        sec = group[0].section
        adaptive = isinstance(group[0].controller, AdaptiveController)
        nrows = 6 if adaptive else 4
        fig, axes = plt.subplots(nrows, 1, figsize=(8, 2.0 * nrows), sharex=True)
        for run in group:
            tr, c = run.traj, _COLORS[run.plant_model]
            sl = _stride(tr.t.size)
            tt = tr.t[sl]
            axes[0].plot(tt, np.degrees(tr.theta[sl, 0]), color=c, label=run.plant_model)
            axes[1].plot(tt, tr.force[sl, 0], color=c, lw=0.8)
            axes[2].plot(tt, 1e3 * tr.y[sl, 0], color=c)
            if adaptive:
                h_true, b_true = run.true_hb()
                hb = HB_OF_PLANT[run.plant_model]
                axes[3].plot(tt, tr.ctrl[sl, 0, 0], color=c, label=f"h_hat ({run.plant_model})")
                axes[3].plot(tt, h_true[sl], color=c, ls=":", label=f"h_{hb} of the plant")
                axes[4].plot(tt, tr.ctrl[sl, 0, 1], color=c, label=f"b_hat ({run.plant_model})")
                axes[4].plot(tt, b_true[sl], color=c, ls=":", label=f"b_{hb} of the plant")
                axes[5].plot(tt, run.mu_hat()[sl] * 1e3, color=c, label=f"mu_hat ({hb} inversion of 4.7)")
                axes[5].plot(tt, run.mu_hat_simpl()[sl] * 1e3, color=c, ls=":", lw=0.8, label="-1/(2 b_hat)")
            else:
                axes[3].plot(tt, run.s_hat()[sl], color=c, label=f"normalized error ({run.plant_model})")
        first = group[0]
        tr = first.traj
        sl = _stride(tr.t.size)
        ref_label = "theta_m (reference)" if sec.tracking else "theta_d (goal)"
        axes[0].plot(tr.t[sl], np.degrees(tr.theta_ref[sl, 0]), "k--", lw=0.9, label=ref_label)
        axes[0].set_ylabel("theta [deg]")
        axes[0].legend(fontsize=7)
        axes[1].set_ylabel("f_n [N]")
        axes[2].set_ylabel("y [mm]")
        if adaptive:
            axes[3].set_ylabel("h [N^1.3 s^2]")
            axes[4].set_ylabel("b [N^0.3/m]")
            mu_plant = sec.plant.contact.mu_tors
            axes[5].axhline(mu_plant * 1e3, color="gold", lw=1.5, label="plant mu_tors")
            # the (4.7) inversion diverges where no mu_tors matches b_hat (5.3.3): clip the view
            axes[5].set_ylim(0.0, 2.0e3 * max(mu_plant, first.controller.params.mu_tors))
            axes[5].set_ylabel("mu_tors [1e-3]")
            for a in axes[3:]:
                a.legend(fontsize=6)
        else:
            p = first.controller.params
            axes[3].axhline(1.0, color="k", lw=0.8)
            axes[3].axhline(-p.M, color="k", lw=0.8, label=f"bounds (-M, 1], M = {p.M:g}")
            axes[3].set_ylabel("s_hat = s/rho" if sec.tracking else "e_hat = e/rho")
            axes[3].legend(fontsize=7)
        for a in axes:
            a.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(f"{sec.key} {sec.title} ({sec.figures}), rate: {first.rate.label}", fontsize=9)
        save(fig, f"sec_{key.replace('.', '_')}_{rate_name}.png")


# ------------------------------------------------------------------------------------ studies


def alpha_b_sweep(
    values: tuple[float, ...] = (7.5e-3, 7.5e1, 7.5e2, 7.5e3, 2.5e4, 7.5e4),
) -> list[dict[str, Any]]:
    """Section 5.3.1 (combined) for several alpha_b: which value gives 'about 5 s' (the YAML note)."""
    sec = next(s for s in SECTIONS if s.key == "5.3.1")
    rows = []
    for value in values:
        run = run_section(
            dataclasses.replace(sec, overrides={**sec.overrides, "alpha_b": value}),
            "combined",
            RATES["design"],
        )
        m = run.metrics()
        rows.append(
            {
                "alpha_b": value,
                **{k: m[k] for k in ("final_error_deg", "final_y_mm", "mu_hat_final", "t_mu_2pct_s", "t_mu_0.5pct_s")},
            }
        )
    return rows


def step_convergence(dts: tuple[float, ...] = (5e-4, 2e-4, 1e-4, 5e-5, 2.5e-5)) -> list[dict[str, Any]]:
    """Each controller on the combined plant at several update/plant steps (substeps = 1)."""
    rows = []
    for key in ("5.3.1", "5.3.3", "5.4", "5.4.1", "5.4.2"):
        sec = next(s for s in SECTIONS if s.key == key)
        for dt in dts:
            m = run_section(sec, "combined", Rate("step", dt, 1)).metrics()
            rows.append(
                {
                    "section": key,
                    "dt_s": dt,
                    **{
                        k: m[k]
                        for k in (
                            "overshoot_deg",
                            "final_error_deg",
                            "final_y_mm",
                            "peak_force_N",
                            "max_force_jump_N",
                            "limit_hits",
                        )
                    },
                }
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pivot_gym.experiments.chapter5", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("results/reproduce"), help="output folder")
    parser.add_argument("--fast", action="store_true", help="design rows at a 5e-4 s step (quick look)")
    parser.add_argument("--no-plots", action="store_true", help="table only (no matplotlib needed)")
    parser.add_argument(
        "--studies", action="store_true", help="also the alpha_b sweep and the step-size convergence study"
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    res = run_chapter5(args.out, fast=args.fast, plots=not args.no_plots)
    print(res["markdown"])
    if args.studies:
        sweep, conv = alpha_b_sweep(), step_convergence()
        text = (
            "### alpha_b sweep (5.3.1, combined, 1e-4 s)\n\n"
            + markdown_table(sweep)
            + "\n\n### Step-size convergence (combined plant, controller updated every step)\n\n"
            + markdown_table(conv)
            + "\n"
        )
        write_text(args.out / "chapter5_studies.md", text)
        write_csv(args.out / "chapter5_alpha_b_sweep.csv", sweep)
        write_csv(args.out / "chapter5_step_convergence.csv", conv)
        print(text)
    print(f"wrote {args.out}/ in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
