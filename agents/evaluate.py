"""One evaluation path for every agent: trained SB3 models and scripted baselines alike.

An agent is anything with SB3's ``predict(observation, state, episode_start, deterministic)``
on batched observations. The episodes of a condition are fixed by ``(seed, condition)``: each
episode resets its env with its own seed (which fixes the start and goal angles) and the
condition's mu_tors, so every agent faces exactly the same episodes. The episodes of one
condition run side by side, one batched ``predict`` per control step, without autoreset.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["CONDITIONS", "Condition", "Episode", "episode_options", "rollout", "summarize"]

DEG = 180.0 / math.pi


@dataclass(frozen=True)
class Condition:
    """mu_tors for the episodes: a fixed value, or a (low, high) range drawn per episode."""

    name: str
    mu_tors: float | tuple[float, float]
    description: str = ""


# The thesis's nominal and mismatch coefficients, the env's training randomization range, and
# values outside it on both sides.
CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in (
        Condition("nominal", 0.643e-3, "mu_tors = 0.643e-3 (Table 3.1)"),
        Condition("mismatch", 0.85e-3, "mu_tors = 0.85e-3 (Table 5.1, second value)"),
        Condition("randomized", (0.5e-3, 1.0e-3), "mu_tors ~ U[0.5e-3, 1.0e-3] (training range)"),
        Condition("low", 0.4e-3, "mu_tors = 0.4e-3 (below the training range)"),
        Condition("high", 1.25e-3, "mu_tors = 1.25e-3 (above the training range)"),
    )
}


@dataclass
class Episode:
    """One finished episode: scalar metrics and its time series."""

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


AgentFactory = Callable[[Sequence[Mapping[str, Any]]], Any]


def rollout(
    make_agent: AgentFactory,
    condition: Condition,
    n_episodes: int,
    seed: int = 0,
    env_id: str = "PivotEnv-v0",
    env_kwargs: Mapping[str, Any] | None = None,
) -> list[Episode]:
    """Run ``n_episodes`` of ``condition`` side by side; ``make_agent(reset_infos)`` builds the
    agent once the episodes' reset infos are known (scripted agents read known parameters
    from them; the privileged oracle reads its true mu_tors)."""
    import pivot_gym  # noqa: F401  (registers the env)

    specs = episode_options(condition, n_episodes, seed)
    envs = [gym.make(env_id, **dict(env_kwargs or {})) for _ in range(n_episodes)]
    try:
        first = [env.reset(seed=s, options=o) for env, (s, o) in zip(envs, specs, strict=True)]
        obs = np.stack([o for o, _ in first])
        infos = [i for _, i in first]
        agent = make_agent(infos)
        series: list[dict[str, list[float]]] = [
            {
                "t": [0.0],
                "theta": [float(i["theta_0"])],
                "theta_ref": [float(o[2])],
                "force": [],
                "slip": [0.0],
                "reward": [],
            }
            for o, i in zip(obs, infos, strict=True)
        ]
        done = np.zeros(n_episodes, bool)
        last_info: list[dict] = [{} for _ in range(n_episodes)]
        state = None
        episode_start = np.ones(n_episodes, bool)
        track_sq = np.zeros(n_episodes)
        steps = np.zeros(n_episodes, int)
        while not done.all():
            actions, state = agent.predict(obs, state=state, episode_start=episode_start, deterministic=True)
            episode_start[:] = False
            actions = np.asarray(actions).reshape(n_episodes, -1)
            for i in np.flatnonzero(~done):
                o, r, term, trunc, info = envs[i].step(actions[i])
                obs[i] = o
                s = series[i]
                s["t"].append(float(o[9]))
                s["theta"].append(float(envs[i].unwrapped.plant_state[0]))
                s["theta_ref"].append(float(o[2]))
                s["force"].append(float(info["force"]))
                s["slip"].append(float(info["slip"]))
                s["reward"].append(float(r))
                track_sq[i] += float(info["tracking_error"]) ** 2
                steps[i] += 1
                last_info[i] = info
                if term or trunc:
                    done[i] = True
                    last_info[i] = {**info, "terminated": bool(term)}
    finally:
        for env in envs:
            env.close()
    episodes = []
    for i, ((s, o), info0) in enumerate(zip(specs, infos, strict=True)):
        ser = {k: np.asarray(v) for k, v in series[i].items()}
        fin = last_info[i]
        goal = float(info0["theta_goal"])
        metrics = {
            "success": float(bool(fin.get("is_success", False))),
            "rms_error_deg": math.sqrt(track_sq[i] / max(steps[i], 1)) * DEG,
            "final_error_deg": abs(ser["theta"][-1] - goal) * DEG,
            "max_overshoot_deg": float(fin.get("overshoot", 0.0)) * DEG,
            "slip_mm": abs(float(fin.get("slip", 0.0))) * 1e3,
            "mean_force_N": float(np.mean(ser["force"])) if ser["force"].size else 0.0,
            "peak_force_N": float(np.max(ser["force"])) if ser["force"].size else 0.0,
            "return": float(np.sum(ser["reward"])),
            "terminated": float(fin.get("terminated", False)),
            "steps": float(steps[i]),
        }
        episodes.append(Episode(condition.name, i, s, o["mu_tors"], float(info0["theta_0"]), goal, metrics, ser))
    return episodes


def summarize(episodes: Sequence[Episode]) -> dict[str, float]:
    """Mean and standard deviation over episodes of every metric (success as a rate)."""
    out: dict[str, float] = {"episodes": float(len(episodes))}
    keys = episodes[0].metrics.keys() if episodes else []
    for key in keys:
        values = np.array([e.metrics[key] for e in episodes])
        out[f"{key}_mean"] = float(values.mean())
        out[f"{key}_std"] = float(values.std())
    return out
