"""The evaluation protocol shared by the benchmark and the sweeps: conditions and seeded episodes.

An agent is anything with SB3's ``predict(observation, state, episode_start, deterministic)``
on batched observations: trained models and scripted baselines alike. The episodes of a condition
are fixed by ``(seed, condition)``: each episode resets its env with its own seed (which fixes the
start and goal angles) and the condition's mu_tors, so every agent faces exactly the same
episodes. They run side by side through :func:`pivot_gym.runner.run`, the one closed-loop runner,
and are scored with the metric vocabulary of :mod:`pivot_gym.metrics`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pivot_gym.metrics import episode_metrics
from pivot_gym.metrics import summarize as summarize_metrics
from pivot_gym.params import MU_TORS_THESIS_MISMATCH, THESIS_TABLE_3_1
from pivot_gym.runner import AgentFactory, run
from pivot_gym.task_config import DEFAULT_RANDOMIZATION

__all__ = [
    "CONDITIONS",
    "EPISODE_METRICS",
    "Condition",
    "Episode",
    "episode_options",
    "evaluate",
    "summarize",
]

# What the benchmark reports per episode (pivot_gym.metrics defines each), in column order.
EPISODE_METRICS = (
    "success",
    "rms_error_deg",
    "final_error_deg",
    "max_overshoot_deg",
    "slip_mm",
    "mean_force_N",
    "peak_force_N",
    "return",
    "terminated",
    "steps",
)


@dataclass(frozen=True)
class Condition:
    """mu_tors for the episodes: a fixed value, or a (low, high) range drawn per episode."""

    name: str
    mu_tors: float | tuple[float, float]
    source: str

    @property
    def description(self) -> str:
        """E.g. "mu_tors = 0.643e-3 (Table 3.1)" -- written from the value, never retyped."""
        if isinstance(self.mu_tors, tuple):
            lo, hi = self.mu_tors
            return f"mu_tors ~ U[{_milli(lo)}, {_milli(hi)}] ({self.source})"
        return f"mu_tors = {_milli(self.mu_tors)} ({self.source})"


def _milli(value: float) -> str:
    """0.643e-3 -> "0.643e-3", 1e-3 -> "1.0e-3"."""
    text = f"{value * 1e3:g}"
    return f"{text if '.' in text else text + '.0'}e-3"


_TRAINING_RANGE = DEFAULT_RANDOMIZATION["mu_tors"]
# The thesis's nominal and mismatch coefficients, the env's training randomization range, and
# values outside it on both sides (these two exist only here).
CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in (
        Condition("nominal", THESIS_TABLE_3_1.contact.mu_tors, "Table 3.1"),
        Condition("mismatch", MU_TORS_THESIS_MISMATCH, "Table 5.1, second value"),
        Condition("randomized", (float(_TRAINING_RANGE[0]), float(_TRAINING_RANGE[1])), "training range"),
        Condition("low", 0.4e-3, "below the training range"),
        Condition("high", 1.25e-3, "above the training range"),
    )
}


@dataclass
class Episode:
    """One finished episode: its metrics (pivot_gym.metrics names) and its time series."""

    condition: str
    index: int
    seed: int
    mu_tors: float
    theta_0: float
    theta_goal: float
    metrics: dict[str, float]
    series: dict[str, np.ndarray] = field(repr=False, default_factory=dict)


def episode_options(condition: Condition, n: int, seed: int) -> list[tuple[int, dict[str, float]]]:
    """(env seed, reset options) of the ``n`` episodes of ``condition``; deterministic in seed."""
    rng = np.random.default_rng([seed, sum(map(ord, condition.name))])
    seeds = rng.integers(0, 2**31 - 1, size=n)
    if isinstance(condition.mu_tors, tuple):
        lo, hi = condition.mu_tors
        mus = rng.uniform(lo, hi, size=n)
    else:
        mus = np.full(n, float(condition.mu_tors))
    return [(int(s), {"mu_tors": float(m)}) for s, m in zip(seeds, mus, strict=True)]


def evaluate(
    make_agent: AgentFactory,
    condition: Condition,
    n_episodes: int,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
) -> list[Episode]:
    """Run the ``n_episodes`` of ``condition`` side by side and score them.

    ``make_agent(reset_info)`` builds the agent once the episodes' reset info (the vector env's,
    one row per episode) is known: scripted agents read the known parameters from it, the
    privileged oracle its true mu_tors. ``env_kwargs`` are PivotEnv-v0's (``max_episode_steps``
    included; default 600).
    """
    specs = episode_options(condition, n_episodes, seed)
    tr = run(make_agent, [s for s, _ in specs], [o for _, o in specs], env_kwargs=env_kwargs)
    episodes = []
    for i, (s, o) in enumerate(specs):
        ep = tr.episode(i)
        series = {
            "t": ep.t,
            "theta": ep.theta[:, 0],
            "theta_ref": ep.observed("theta_ref")[:, 0],
            "force": ep.force[:, 0],
            "slip": ep.y[:, 0],
            "reward": ep.reward[:, 0],
        }
        episodes.append(
            Episode(
                condition.name,
                i,
                s,
                o["mu_tors"],
                float(ep.theta_0[0]),
                float(ep.theta_goal[0]),
                episode_metrics(ep, EPISODE_METRICS),
                series,
            )
        )
    return episodes


def summarize(episodes: Sequence[Episode]) -> dict[str, float]:
    """Mean and standard deviation over episodes of every metric (success as a rate)."""
    return summarize_metrics([e.metrics for e in episodes])
