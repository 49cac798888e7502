"""`pivot-gym benchmark --suite`: a run evaluates the conditions of the suites it names (--conditions picks
among them), every agent on every one of them, and the page groups the results by suite and tier: per suite
one row per agent with its success over each tier's episodes and that rate's Wilson interval, then the
per-condition tables under suite and tier headings. The csv files keep their columns."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from pivot_gym.baselines.agents import AGENT_NAMES, REFERENCE_AGENT_NAMES
from pivot_gym.bench import jobs, scoring
from pivot_gym.bench.benchmark import ALL_AGENTS, _default_agents, main
from pivot_gym.bench.conditions import OPT_IN, SUITE, SUITES, Condition
from pivot_gym.bench.episodes import Episode
from pivot_gym.bench.intervals import clustered_success_interval, wilson_interval
from pivot_gym.bench.roster import HARD_AGENTS, AgentSpec, agent_specs
from pivot_gym.bench.run import DEFAULT_EPISODES, BenchmarkSettings, episode_counts, suite_conditions
from pivot_gym.physics.params import THESIS_TABLE_3_1

# The robustness suite's conditions before suites existed, in table order.
OLD_DEFAULT = (
    "nominal",
    "mismatch",
    "randomized",
    "low",
    "high",
    "sensor-noise",
    "latency",
    "actuator-lag",
    "rate-limit",
    "quantization",
    "object",
    "mu-gamma",
    "disturbances",
    "realistic",
)
# A suite of two conditions on the ideal env (one batch), one of them in the hard tier.
TOY = (
    Condition("toy-nominal", THESIS_TABLE_3_1.contact.mu_tors, "Table 3.1", suite="toy"),
    Condition("toy-hard", 0.4e-3, "below the training range", "a test's hard condition", family="hard", suite="toy"),
)


@pytest.fixture
def toy(monkeypatch: pytest.MonkeyPatch) -> None:
    for c in TOY:
        monkeypatch.setitem(SUITE, c.name, c)
    monkeypatch.setitem(SUITES, "toy", tuple(c.name for c in TOY))


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(["--no-plots", "--no-progress", *argv])
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    return " ".join(err.split())


def test_the_default_run_is_the_robustness_suites_default_set():
    assert BenchmarkSettings().suites == ("robustness",)
    chosen = suite_conditions(["robustness"], ["default"])
    assert chosen == [c for c in SUITES["robustness"] if c not in OPT_IN]
    assert tuple(c for c in chosen if c in OLD_DEFAULT) == OLD_DEFAULT  # the old set, in its order
    assert suite_conditions(["robustness"], ["all"]) == list(SUITES["robustness"])
    assert suite_conditions(["robustness"], ["low", "nominal", "low"]) == ["nominal", "low"]


def test_conditions_pick_among_the_suites_and_all_means_every_suite(toy):
    assert suite_conditions(["toy"], ["default"]) == ["toy-nominal", "toy-hard"]
    assert suite_conditions(["toy", "robustness"], ["nominal", "toy-hard"]) == ["toy-hard", "nominal"]
    assert suite_conditions(["robustness", "toy"], ["nominal", "toy-hard"]) == ["nominal", "toy-hard"]
    assert suite_conditions(["all"], ["all"]) == [c for s in SUITES for c in SUITES[s]]
    with pytest.raises(ValueError, match=r"'toy-hard' is not a condition of suite robustness: it is in suite toy"):
        suite_conditions(["robustness"], ["toy-hard"])


def test_a_condition_of_another_suite_is_refused_naming_its_suite(toy, tmp_path, capsys):
    out = tmp_path / "b"
    err = _refused(["--out", str(out), "--suite", "toy", "--conditions", "nominal"], capsys)
    assert "'nominal' is not a condition of suite toy: it is in suite robustness (--suite robustness)" in err
    assert "choose from toy-nominal, toy-hard, default, all" in err
    assert not out.exists()


def test_an_unknown_suite_or_condition_is_refused_naming_the_choices(toy, tmp_path, capsys):
    out = tmp_path / "b"
    err = _refused(["--out", str(out), "--suite", "waltersen"], capsys)
    assert "'waltersen'" in err and all(name in err for name in (*SUITES, "all"))
    err = _refused(["--out", str(out), "--suite", "toy", "robustness", "--conditions", "nominl"], capsys)
    assert "'nominl' is not a condition of suite toy, robustness; choose from toy-nominal, toy-hard, nominal" in err
    assert not out.exists()


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    """Every scripted baseline on the toy suite and the robustness suite's nominal condition, 3 episodes."""
    out = tmp_path_factory.mktemp("suites") / "bench"
    argv = ["--suite", "toy", "robustness", "--conditions", "default", "nominal", "--episodes", "3", "--out", str(out)]
    with pytest.MonkeyPatch.context() as mp:
        for c in TOY:
            mp.setitem(SUITE, c.name, c)
        mp.setitem(SUITES, "toy", tuple(c.name for c in TOY))
        mp.setitem(SUITES, "robustness", ("nominal",))  # the suite's default set here: nominal alone
        assert main([*argv, "--agents", *AGENT_NAMES, "--no-plots", "--no-progress"]) == 0
    return out


def test_every_agent_runs_on_every_condition_of_every_suite(toy_run):
    with open(toy_run / "benchmark.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {(r["agent"], r["condition"]) for r in rows} == {
        (a, c) for a in AGENT_NAMES for c in ("toy-nominal", "toy-hard", "nominal")
    }


def test_the_csv_files_keep_their_columns_and_the_json_has_suites_and_tiers(toy_run):
    for name in ("benchmark.csv", "episodes.csv"):
        header = (toy_run / name).read_text().splitlines()[0].split(",")
        assert "tier" not in header and "suite" not in header, name
    record = json.loads((toy_run / "benchmark.json").read_text())
    assert record["suites"] == {
        "toy": {"ideal": ["toy-nominal"], "hard": ["toy-hard"]},
        "robustness": {"ideal": ["nominal"]},
    }
    assert record["condition_tiers"] == {"toy-nominal": "ideal", "toy-hard": "hard", "nominal": "ideal"}
    assert len(record["tier_summary"]) == 3 * len(AGENT_NAMES)


def test_each_suite_has_a_table_by_tier_with_wilson_intervals(toy_run):
    md = (toy_run / "benchmark.md").read_text()
    record = json.loads((toy_run / "benchmark.json").read_text())
    assert (
        md.index("## By tier")
        < md.index("### Suite toy\n")
        < md.index("### Suite robustness\n")
        < md.index("## Summary")
    )
    toy_table = md[md.index("### Suite toy\n") : md.index("### Suite robustness\n")]
    header = next(ln for ln in toy_table.splitlines() if ln.startswith("| agent"))
    assert header.index("ideal (1 condition)") < header.index("hard (1 condition)")
    rows = {(r["agent"], r["condition"]): r for r in record["rows"]}
    for t in record["tier_summary"]:
        (cond,) = t["conditions"]
        k, n = rows[(t["agent"], cond)]["successes"], 3
        assert (t["successes"], t["plays"]) == (k, n)
        assert (t["success_low"], t["success_high"]) == pytest.approx(wilson_interval(k, n))
    adaptive = next(t for t in record["tier_summary"] if t["agent"] == "adaptive" and t["suite"] == "toy")
    cell = f"{100 * adaptive['success_mean']:.1f} [{100 * adaptive['success_low']:.1f}, "
    line = next(ln for ln in toy_table.splitlines() if ln.startswith("| adaptive |"))
    assert cell in line and f"{adaptive['passed']}/1" in line


def test_the_per_condition_tables_stand_under_suite_and_tier_headings(toy_run):
    md = (toy_run / "benchmark.md").read_text()
    per = md[md.index("## Per condition") : md.index("Provenance:")]
    heads = [ln for ln in per.splitlines() if ln.startswith("### ")]
    assert heads == ["### Suite toy, ideal tier", "### Suite toy, hard tier", "### Suite robustness, ideal tier"]
    hard = per[per.index("### Suite toy, hard tier") : per.index("### Suite robustness")]
    cells = [ln.split(" | ")[0].strip("| ") for ln in hard.splitlines() if ln.startswith("| ") and "---" not in ln]
    assert cells[1:] == ["toy-hard"] * len(AGENT_NAMES)  # the header, then one row per agent
    assert "- `toy-hard` (hard): " in md


def test_a_tier_pools_its_conditions_episodes_as_clusters_of_the_seeds():
    """An agent of 3 seeds on two conditions of one tier, 20 episodes each: on the first every seed fails
    episodes 0 and 1, on the second seed j fails episode j. The tier's rate is over all 120 plays, its
    interval the clustered one over the 40 episodes; the passed count and the worst condition are its rows'."""

    def eps(cond, failed):
        return [
            Episode(cond, i, i, 6e-4, 0.0, 0.5, {"success": float(i not in failed), "rms_error_deg": 0.1 * i})
            for i in range(20)
        ]

    spec = AgentSpec("x", {f"x/s{j}": lambda info: None for j in range(3)}, "learned")
    episodes = {(f"x/s{j}", "low"): eps("low", {0, 1}) for j in range(3)}
    episodes |= {(f"x/s{j}", "high"): eps("high", {j}) for j in range(3)}
    rows = scoring.condition_rows([spec], ["low", "high"], episodes, seed=0, intervals=False)
    (t,) = scoring.tier_rows([spec], {"s": {"ideal": ["low", "high"]}}, episodes, rows)
    plays = [[e.metrics["success"] for c in ("low", "high") for e in episodes[(f"x/s{j}", c)]] for j in range(3)]
    expected = clustered_success_interval(plays)
    assert (t["successes"], t["plays"]) == (120 - 6 - 3, 120)
    assert (t["success_mean"], t["success_low"], t["success_high"]) == (expected.point, expected.low, expected.high)
    assert t["success_design_effect"] > 1.0  # the shared failures widen it
    assert (t["passed"], t["worst_condition"]) == (0, "low")  # 90 % and 95 %: neither clears the lower bar
    assert t["rms_error_deg_mean"] == pytest.approx(np.mean([0.1 * i for i in range(20)]))
    assert scoring.suite_tiers(["robustness"], ["realistic", "nominal"]) == {
        "robustness": {"ideal": ["nominal"], "realistic": ["realistic"]}
    }


def test_a_condition_with_its_own_count_runs_it_unless_episodes_is_given(monkeypatch, tmp_path):
    own = Condition("toy-own", 0.4e-3, "below the training range", "a test's own count", suite="toy", episodes=2)
    timed = Condition("toy-timed", 0.4e-3, "below the training range", "a 3 s episode", suite="toy", episode_time=3.0)
    for c in (*TOY, own, timed):
        monkeypatch.setitem(SUITE, c.name, c)
    monkeypatch.setitem(SUITES, "toy", ("toy-nominal", "toy-own"))
    assert episode_counts(["toy-nominal", "toy-own"], None) == {"toy-nominal": DEFAULT_EPISODES, "toy-own": 2}
    assert episode_counts(["toy-nominal", "toy-own"], 3) == {"toy-nominal": 3, "toy-own": 3}
    specs = agent_specs(["constant", "adaptive@1e-4s"], {}, False)
    counts = {"toy-nominal": 4, "toy-own": 2, "toy-timed": 2}
    # One env, two counts: two batches of the 10 ms rows; the 3 s episode is 300 steps, 30,000 at 1e-4 s.
    assert jobs._jobs(specs, ["toy-nominal", "toy-own"], [], counts) == [
        ("fast", ("toy-nominal",)),
        ("fast", ("toy-own",)),
    ]
    assert jobs.largest_batch(specs[:1], ["toy-timed"], [], counts) == (2, 300)
    assert jobs.largest_batch(specs[1:], ["toy-timed"], ["toy-timed"], counts) == (2, 30_000)
    out = tmp_path / "b"
    assert main(["--suite", "toy", "--agents", "constant", "--out", str(out), "--no-plots", "--no-progress"]) == 0
    record = json.loads((out / "benchmark.json").read_text())
    assert record["episodes_per_condition"] == {"toy-nominal": DEFAULT_EPISODES, "toy-own": 2}
    assert {r["condition"]: r["episodes"] for r in record["rows"]} == {"toy-nominal": DEFAULT_EPISODES, "toy-own": 2}
    md = (out / "benchmark.md").read_text()
    assert md.startswith(
        f"Benchmark: {DEFAULT_EPISODES} episodes per condition and training seed (2 on toy-own: their own"
    )


def test_the_privileged_reference_joins_the_default_agents_where_a_hard_condition_runs(toy):
    """And the hard tier's learned agents (the distilled student), which are not in the default rows elsewhere."""
    assert _default_agents(["nominal", "realistic"]) == list(ALL_AGENTS)
    assert _default_agents(["toy-nominal", "toy-hard"]) == [*ALL_AGENTS, *HARD_AGENTS, *REFERENCE_AGENT_NAMES]
    assert not set(HARD_AGENTS) & set(ALL_AGENTS)
    (spec,) = agent_specs(list(REFERENCE_AGENT_NAMES), {}, False)
    assert spec.kind == "baseline"


def test_each_tier_names_its_best_agent_and_its_lead_the_privileged_reference_aside():
    from pivot_gym.bench.report import _leader

    def row(agent, conditions, mean, low, high):
        return {
            "tier": "hard",
            "agent": agent,
            "conditions": conditions,
            "success_mean": mean,
            "success_low": low,
            "success_high": high,
        }

    both = ["a", "b"]
    tiers = [
        row("privileged", both, 1.0, 0.98, 1.0),  # sees what the tier hides: not a rival
        row("adaptive", both, 0.40, 0.33, 0.47),
        row("student", both, 0.60, 0.55, 0.65),
        row("adaptive@1e-4s", ["a"], 0.90, 0.80, 0.95),  # ran only part of the tier
    ]
    line = _leader("hard", both, tiers)
    assert line == (
        "Best on the hard tier: `student`, 60.0 % [55.0, 65.0], 20.0 points above `adaptive` (40.0 % [33.0, 47.0]);"
        " the intervals do not overlap."
    )
    tiers[1] = row("adaptive", both, 0.58, 0.50, 0.62)
    assert _leader("hard", both, tiers).endswith(
        "2.0 points above `adaptive` (58.0 % [50.0, 62.0]); the intervals overlap."
    )
    tiers[1] = row("adaptive", both, 0.60, 0.55, 0.65)
    # a tie keeps the table's order
    assert "`adaptive`, 60.0 % [55.0, 65.0], level with `student`" in _leader("hard", both, tiers)
    assert _leader("hard", both, tiers[:2] + tiers[3:]) == ""  # one rival: nothing to compare
