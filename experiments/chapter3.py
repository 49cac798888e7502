"""Reproduce the thesis's open-loop results (section 3.2): figures, a table and the step-size
convergence study. ``pivot-gym reproduce`` runs this (and chapter 5 with the baselines)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from pivot_gym.experiments.scenarios import SCENARIOS, Trajectory, simulate

from pivot_gym.contact import normalized_load
from pivot_gym.io import markdown_table, write_csv, write_json, write_text
from pivot_gym.plant import MODELS

__all__ = ["THESIS_CH3", "convergence_table", "main", "run_chapter3"]

THESIS_DT = 1e-4  # the thesis's ode3 step (section 3.2)

# What section 3.2 states, per (scenario, plant): final angle (deg), y total (mm), rest time (s).
THESIS_CH3: dict[tuple[str, str], dict[str, float]] = {
    ("const_20N", "combined"): {"final_angle_deg": 27.0, "y_total_mm": 0.0, "time_to_rest_s": 0.0},
    ("const_20N", "rotational"): {"final_angle_deg": 27.0, "y_total_mm": 0.0, "time_to_rest_s": 0.0},
    ("const_15N", "combined"): {"final_angle_deg": -84.0, "y_total_mm": -0.2, "time_to_rest_s": 0.7},
    ("const_15N", "rotational"): {"final_angle_deg": -84.0, "y_total_mm": -0.27, "time_to_rest_s": 0.7},
    ("ext_torque", "combined"): {"y_total_mm": -0.5},
    ("ext_torque", "rotational"): {"y_total_mm": -0.85},
    ("ext_force_torque", "combined"): {"time_to_rest_s": 3.5},
    ("ext_force_torque", "rotational"): {"time_to_rest_s": 3.5},
}

_METRICS = ("final_angle_deg", "y_total_mm", "time_to_rest_s")


def convergence_table(dts: tuple[float, ...] = (5e-3, 1e-3, 1e-4, 5e-5)) -> list[dict]:
    """Constant-force scenarios at several plant steps, with deviations from the finest."""
    rows = []
    for name in ("const_20N", "const_15N"):
        for model in MODELS:
            runs = {dt: simulate(SCENARIOS[name], model, dt).summary() for dt in dts}
            ref = runs[min(dts)]
            for dt in dts:
                row = runs[dt]
                d_angle = row["final_angle_deg"] - ref["final_angle_deg"]
                d_y = 0.0 if ref["y_total_mm"] == 0 else (row["y_total_mm"] - ref["y_total_mm"]) / ref["y_total_mm"]
                rows.append({**row, "d_angle_deg": d_angle, "d_y_rel_pct": 100 * d_y})
    return rows


def run_chapter3(out_dir: Path, *, plots: bool = True, dt: float = THESIS_DT) -> dict[str, list[dict]]:
    """Run every section-3.2 scenario on both plants; write table/CSV/JSON (+ PNGs)."""
    out_dir = Path(out_dir)
    trajectories: dict[tuple[str, str], Trajectory] = {}
    rows = []
    for name, scenario in SCENARIOS.items():
        for model in MODELS:
            tr = simulate(scenario, model, dt)
            trajectories[(name, model)] = tr
            row = tr.summary()
            thesis = THESIS_CH3.get((name, model), {})
            for key in _METRICS:
                row[f"thesis_{key}"] = thesis.get(key, "")
            rows.append(row)
    conv = convergence_table()
    cols = ["scenario", "plant", *[c for m in _METRICS for c in (m, f"thesis_{m}")]]
    text = (
        "## Section 3.2 open-loop scenarios (plant step 1e-4 s)\n\n"
        + markdown_table(rows, cols)
        + "\n\n## Step-size convergence (constant grasp force)\n\n"
        + markdown_table(
            conv,
            [
                "scenario",
                "plant",
                "dt_s",
                "final_angle_deg",
                "y_total_mm",
                "time_to_rest_s",
                "d_angle_deg",
                "d_y_rel_pct",
            ],
        )
        + "\n"
    )
    write_text(out_dir / "chapter3.md", text)
    write_csv(out_dir / "chapter3.csv", rows)
    write_csv(out_dir / "chapter3_convergence.csv", conv)
    write_json(out_dir / "chapter3.json", {"scenarios": rows, "convergence": conv})
    if plots:
        _plot_chapter3(trajectories, out_dir)
    return {"scenarios": rows, "convergence": conv, "markdown": text}


# ---------------------------------------------------------------------------------- figures


def _friction_bounds(tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Total friction capacity (force N, torque N m) in the direction of the load (Fig. 3.10)."""
    c = tr.scenario.params.contact
    fn = tr.scenario.normal_force
    f_sum, tau_sum = tr.load()
    fp, tp = normalized_load(f_sum, tau_sum, fn, c.mu, c.mu_tors, c.gamma)
    r = np.hypot(fp, tp)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_phi = np.where(r > 0, np.abs(tp) / r, 1.0)
        sin_phi = np.where(r > 0, np.abs(fp) / r, 0.0)
    return 2 * c.force_capacity(fn) * sin_phi, 2 * c.torque_capacity(fn) * cos_phi


def _save(fig, path: Path) -> None:
    from pivot_gym.io import atomic_write

    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def _plot_chapter3(trs: dict[tuple[str, str], Trajectory], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"combined": "tab:blue", "rotational": "tab:red"}

    # Figs. 3.6 / 3.7: normalized limit surface and the initial load point.
    for name, fig_no in (("const_20N", "3_6"), ("const_15N", "3_7")):
        sc = trs[(name, "combined")].scenario
        o, c = sc.params.obj, sc.params.contact
        fp, tp = normalized_load(-o.weight, o.gravity_torque(sc.theta_0), sc.normal_force, c.mu, c.mu_tors, c.gamma)
        fig, ax = plt.subplots(figsize=(4.5, 4.5))
        phi = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(phi), np.sin(phi), "k-", label="limit surface")
        ax.plot([fp], [tp], "ro", label=f"load ({fp:.3f}, {tp:.3f})")
        ax.set_xlabel("f' = f / f_t,max  [-]")
        ax.set_ylabel("tau' = tau / tau_max  [-]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        inside = "inside: no motion" if math.hypot(fp, tp) <= 1 else "outside: slides"
        ax.set_title(f"Fig. {fig_no.replace('_', '.')}: f_n = {sc.normal_force:g} N ({inside})", fontsize=9)
        ax.legend(loc="lower left", fontsize=8)
        _save(fig, out / f"fig_{fig_no}_limit_surface.png")
        plt.close(fig)

    def angle_y(name: str, fig_no: str) -> None:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
        for model in MODELS:
            tr = trs[(name, model)]
            a1.plot(tr.t, np.degrees(tr.theta), color=colors[model], label=model)
            a2.plot(tr.t, 1e3 * tr.y, color=colors[model], label=model)
        a1.set_ylabel("theta [deg]")
        a2.set_ylabel("y [mm]")
        for a in (a1, a2):
            a.set_xlabel("t [s]")
            a.grid(True, alpha=0.3)
            a.legend(fontsize=8)
        fig.suptitle(f"Fig. {fig_no.replace('_', '.')}: {trs[(name, 'combined')].scenario.title}", fontsize=9)
        fig.tight_layout()
        _save(fig, out / f"fig_{fig_no}_{name}.png")
        plt.close(fig)

    angle_y("const_15N", "3_8")
    angle_y("ext_torque", "3_12")
    angle_y("ext_force_torque", "3_15")

    def loads(name: str, model: str, fig_no: str, which: str) -> None:
        tr = trs[(name, model)]
        f_sum, tau_sum = tr.load()
        f_cap, t_cap = _friction_bounds(tr)
        o = tr.scenario.params.obj
        fig, ax = plt.subplots(figsize=(7, 3.6))
        if which == "torque":
            tau_g = tau_sum - tr.external[:, 1]
            ax.plot(tr.t, tau_g, "b", label="tau_g")
            ax.plot(tr.t, tr.external[:, 1], "r", label="tau_ext")
            ax.plot(tr.t, tau_sum, "g", label="tau_sum")
            ax.plot(tr.t, t_cap, "k", lw=0.8, label="+- friction capacity")
            ax.plot(tr.t, -t_cap, "k", lw=0.8)
            ax.set_ylabel("torque [N m]")
        else:
            ax.plot(tr.t, np.full_like(tr.t, -o.weight), "b", label="f_g")
            ax.plot(tr.t, tr.external[:, 0], "r", label="f_ext")
            ax.plot(tr.t, f_sum, "g", label="f_sum")
            ax.plot(tr.t, f_cap, "k", lw=0.8, label="+- friction capacity")
            ax.plot(tr.t, -f_cap, "k", lw=0.8)
            ax.set_ylabel("force [N]")
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=4)
        ax.set_title(
            f"Fig. {fig_no.replace('_', '.')}: {which}s, {model} model, f_n = {tr.scenario.normal_force:g} N",
            fontsize=9,
        )
        fig.tight_layout()
        _save(fig, out / f"fig_{fig_no}_{which}s_{model}.png")
        plt.close(fig)

    loads("ext_torque", "rotational", "3_10", "torque")
    loads("ext_torque", "combined", "3_11", "torque")
    loads("ext_force_torque", "combined", "3_13", "force")
    loads("ext_force_torque", "combined", "3_14", "torque")
    loads("ext_force_torque", "rotational", "A_1", "force")
    loads("ext_force_torque", "rotational", "A_2", "torque")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="pivot-gym reproduce-ch3", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("results/reproduce"))
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)
    res = run_chapter3(args.out, plots=not args.no_plots)
    print(res["markdown"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
