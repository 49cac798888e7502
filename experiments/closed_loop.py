"""Chapter-5 sections run through the closed-loop runner, side by side where they can share an env.

Every section is one episode of :func:`pivot_gym.runner.run` with its object and angles pinned by
reset options and the task's termination off. Sections with the same controller config and env
settings (plant, rate, reference, duration) run as one batch: one env, one batched controller
whose parameters are per-row arrays (the section overrides) and whose known plant comes from the
env's reset info, row by row. A batch costs about what one of its runs costs alone, and each row
is the same computation as the section alone.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pivot_gym.baselines.adaptive import AdaptiveController, AdaptiveParams
from pivot_gym.baselines.agents import ControllerAgent
from pivot_gym.baselines.known import KnownPlant
from pivot_gym.baselines.model_free import ModelFreeController
from pivot_gym.experiments.sections import Rate, Section
from pivot_gym.runner import Trajectory, run
from pivot_gym.spaces import DEFAULT_FORCE_LIMIT

__all__ = ["Run", "run_many", "run_section", "stack_params"]


@dataclass
class Run:
    """One section on one plant at one rate: its controller (alone, for the diagnostics) and its
    single-episode trajectory. ``wall_s`` is the wall time of the batch it ran in."""

    section: Section
    plant_model: str
    rate: Rate
    controller: AdaptiveController | ModelFreeController
    traj: Trajectory
    wall_s: float


def stack_params(params: Sequence[Any]) -> Any:
    """One parameter dataclass for a batch: a field that differs between rows becomes an (N,) array."""
    first = params[0]
    changes = {}
    for f in dataclasses.fields(first):
        values = [getattr(p, f.name) for p in params]
        if any(v != values[0] for v in values[1:]):
            changes[f.name] = np.array(values, dtype=float)
    return dataclasses.replace(first, **changes) if changes else first


def _batch_agent(params: Any, tracking: bool, control_dt: float) -> Any:
    """Agent factory for a batch: the controller with per-row parameters; the known plant (the
    adaptive law's model knowledge) from the env's reset info, one value per row."""

    def factory(info: Mapping[str, Any]) -> ControllerAgent:
        if isinstance(params, AdaptiveParams):
            controller: Any = AdaptiveController(params, KnownPlant.from_reset_info(info))
        else:
            controller = ModelFreeController(params)
        return ControllerAgent(
            controller,
            control_period=control_dt,
            force_limit=DEFAULT_FORCE_LIMIT,
            normalized_action=False,
            reference="tracking" if tracking else "goal",
        )

    return factory


def run_many(requests: Sequence[tuple[Section, str, Rate]]) -> list[Run]:
    """Run every (section, plant model, rate), batching those that can share an env; in order."""
    groups: dict[tuple, list[int]] = {}
    for j, (section, plant_model, rate) in enumerate(requests):
        settings = section.env_kwargs(plant_model, rate)
        groups.setdefault((section.config, tuple(sorted(settings.items()))), []).append(j)
    runs: list[Run | None] = [None] * len(requests)
    for (_, settings), members in groups.items():
        batch = [requests[j] for j in members]
        section, plant_model, rate = batch[0]
        params = stack_params([s.controller_params(m) for s, m, _ in batch])
        start = time.perf_counter()
        tr = run(
            _batch_agent(params, section.tracking, rate.control_dt),
            [0] * len(batch),
            [s.reset_options() for s, _, _ in batch],
            env_kwargs=dict(settings),
        )
        wall = time.perf_counter() - start
        for i, (j, (s, m, r)) in enumerate(zip(members, batch, strict=True)):
            runs[j] = Run(s, m, r, s.controller(m), tr.episode(i), wall)
    return [r for r in runs if r is not None]


def run_section(section: Section, plant_model: str, rate: Rate) -> Run:
    """One section on one plant at one controller rate."""
    return run_many([(section, plant_model, rate)])[0]
