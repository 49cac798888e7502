"""Chapter 5 of the thesis, reproduced by the scripted controllers (numbers the text states).

The adaptive controller is run at a 5e-4 s step (converged: see the convergence test, and
docs/baselines.md), the model-free controller at the thesis's 1e-4 s (5.4, 5.4.2) or 5e-5 s
(5.4.1, where 1e-4 s is at the edge of discrete-time stability for the Table 5.3 object).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pivot_gym.experiments.chapter5 import run_chapter5
from pivot_gym.experiments.closed_loop import run_many, run_section
from pivot_gym.experiments.diagnostics import section_metrics
from pivot_gym.experiments.sections import RATES, SECTIONS, Rate

SEC = {s.key: s for s in SECTIONS}
ADAPTIVE_DT = Rate("converged", 5e-4, 1)
MF_DT = RATES["design"]
MF_FINE = Rate("fine", 5e-5, 1)
ENV = RATES["env"]

# Every run the tests read, computed together the first time one is needed: runs that can share an
# env (same controller config, plant, rate) go side by side in one batch.
NEEDED = [
    *[(k, p, ADAPTIVE_DT) for k in ("5.2.1", "5.2.2", "5.3.1", "5.3.3") for p in ("combined", "rotational")],
    ("5.3.2", "combined", ADAPTIVE_DT),
    ("5.3.1", "combined", RATES["design"]),
    ("5.4", "combined", MF_DT),
    ("5.4.2", "combined", MF_DT),
    ("5.4.2", "rotational", MF_DT),
    ("5.4.1", "combined", MF_FINE),
    ("5.3.1", "combined", ENV),
    ("5.3.3", "combined", ENV),
    ("5.4", "combined", ENV),
]
_cache: dict = {}


def metrics(key: str, plant: str, rate: Rate) -> dict:
    if not _cache:
        runs = run_many([(SEC[k], p, r) for k, p, r in NEEDED])
        _cache.update({need: section_metrics(run) for need, run in zip(NEEDED, runs, strict=True)})
    return _cache[(key, plant, rate)]


@pytest.mark.parametrize("plant", ["combined", "rotational"])
def test_5_2_1_known_mu_tracks_without_overshoot(plant):
    m = metrics("5.2.1", plant, ADAPTIVE_DT)
    assert m["max_overshoot_deg"] < 1e-3
    assert abs(m["final_offset_deg"]) < 0.01
    assert m["max_error_deg"] < 0.01  # "follow the reference trajectory very well"
    assert m["final_y_mm"] == pytest.approx(-0.043, abs=0.002)


@pytest.mark.parametrize("plant", ["combined", "rotational"])
def test_5_2_2_too_large_controller_mu_ends_3deg_beyond_the_goal(plant):
    m = metrics("5.2.2", plant, ADAPTIVE_DT)
    assert m["final_offset_deg"] == pytest.approx(-3.0, abs=0.4)
    assert m["final_y_mm"] == pytest.approx(-0.047, abs=0.002)


@pytest.mark.parametrize("plant", ["combined", "rotational"])
def test_5_3_1_adaptation_reaches_goal_and_mu_converges_within_5s(plant):
    m = metrics("5.3.1", plant, ADAPTIVE_DT)
    assert abs(m["final_offset_deg"]) < 0.01 and m["max_overshoot_deg"] < 0.01
    assert m["t_mu_2pct_s"] < 5.0 and m["t_mu_0.5pct_s"] < 5.0
    assert m["mu_hat_final"] == pytest.approx(0.643e-3, rel=2e-3)
    assert m["final_y_mm"] == pytest.approx(-0.043, abs=0.002)


def test_5_3_2_slower_trajectory_same_slip_and_adaptation_time():
    m = metrics("5.3.2", "combined", ADAPTIVE_DT)
    assert abs(m["final_offset_deg"]) < 0.01
    assert m["final_y_mm"] == pytest.approx(metrics("5.3.1", "combined", ADAPTIVE_DT)["final_y_mm"], abs=5e-4)
    assert m["t_mu_0.5pct_s"] < 5.0


def test_5_3_3_heavy_short_object_overshoots_about_1_5deg():
    comb = metrics("5.3.3", "combined", ADAPTIVE_DT)
    rot = metrics("5.3.3", "rotational", ADAPTIVE_DT)
    for m in (comb, rot):
        assert m["max_overshoot_deg"] == pytest.approx(1.5, abs=0.4)
        assert abs(m["mu_hat_simpl_final"] / 0.85e-3 - 1) > 0.1  # does not adapt to the plant's value
    assert comb["final_y_mm"] < rot["final_y_mm"] < -30 * 0.043  # "> 30 times" Fig. 5.9


def test_5_4_model_free_tracks_inside_bounds():
    m = metrics("5.4", "combined", MF_DT)
    assert m["max_overshoot_deg"] < 0.01
    assert m["below_bound"] == 0 and m["above_bound"] == 0
    assert m["s_hat_min"] > -0.5 and m["s_hat_max"] <= 1.0
    assert m["s_hat_min"] == pytest.approx(-0.3, abs=0.05)  # "jumps to -0.3"
    assert m["final_y_mm"] == pytest.approx(-0.043, abs=0.002)


def test_5_4_1_model_free_does_not_overshoot_and_slips_less_than_adaptive():
    m = metrics("5.4.1", "combined", MF_FINE)
    assert m["max_overshoot_deg"] == 0.0
    assert m["below_bound"] == 0 and m["above_bound"] == 0 and m["limit_hits"] == 0
    assert metrics("5.3.3", "combined", ADAPTIVE_DT)["final_y_mm"] < m["final_y_mm"] < 0


def test_5_4_2_no_reference_both_plants():
    comb = metrics("5.4.2", "combined", MF_DT)
    rot = metrics("5.4.2", "rotational", MF_DT)
    for m in (comb, rot):
        assert m["max_overshoot_deg"] == 0.0 and m["final_offset_deg"] > 0  # positive steady-state error
        assert m["below_bound"] == 0 and m["above_bound"] == 0
        assert m["e_0"] == pytest.approx(3 * math.radians(27.0))  # the thesis's "starts at 1.4"
    assert rot["final_y_mm"] == pytest.approx(-0.042, abs=0.001)
    assert comb["final_y_mm"] - rot["final_y_mm"] == pytest.approx(-0.002, abs=0.0015)


def test_adaptive_results_converged_in_the_step():
    coarse = metrics("5.3.1", "combined", ADAPTIVE_DT)
    design = metrics("5.3.1", "combined", RATES["design"])
    assert coarse["final_y_mm"] == pytest.approx(design["final_y_mm"], rel=1e-3)
    assert coarse["t_mu_2pct_s"] == pytest.approx(design["t_mu_2pct_s"], abs=0.01)
    assert coarse["max_error_deg"] == pytest.approx(design["max_error_deg"], rel=1e-3)


def test_adaptive_at_env_rate_matches_design_on_table_3_1_but_fails_on_table_5_3():
    assert metrics("5.3.1", "combined", ENV)["final_y_mm"] == pytest.approx(
        metrics("5.3.1", "combined", ADAPTIVE_DT)["final_y_mm"], rel=2e-3
    )
    bad = metrics("5.3.3", "combined", ENV)
    assert bad["max_overshoot_deg"] > 5 and bad["limit_hits"] > 0  # k_s T / h = 4.6 > 2: unstable when sampled


def test_model_free_at_env_rate_chatters_and_slips():
    m = metrics("5.4", "combined", ENV)
    assert m["limit_hits"] > 0 and m["below_bound"] > 0 and m["max_force_jump_N"] > 40
    assert m["final_y_mm"] < -1.0  # versus -0.043 mm at the design rate


def test_force_never_exceeds_limit_and_is_nonnegative():
    run = run_section(SEC["5.4"], "combined", ENV)
    f = run.traj.force
    assert np.all(f >= 0) and np.all(f <= run.controller.params.force_limit)


def test_run_chapter5_fast_writes_table_rows_and_figures(tmp_path):
    res = run_chapter5(tmp_path, fast=True)
    assert {"rows", "summary", "markdown"} <= set(res)
    keys = {(r["section"], r["plant"], r["rate"].split(" ")[0]) for r in res["summary"]}
    for sec in SECTIONS:
        for plant in sec.plants:
            assert {(sec.key, plant, "fast"), (sec.key, plant, "env")} <= keys
    row = res["rows"][0]
    assert set(row) == {"section", "plant", "rate", "metric", "ours", "thesis"}
    assert (tmp_path / "chapter5.md").is_file() and (tmp_path / "chapter5_rows.csv").is_file()
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert "fig_5_1_reference.png" in pngs and "sec_5_3_1_env.png" in pngs and len(pngs) == 1 + 2 * len(SECTIONS)
