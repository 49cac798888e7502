"""The privileged teacher of a distilled policy: the privileged reference's law acting on the true state of the
env it trains in, through that env's own gripper.

The privileged reference (:mod:`pivot_gym.baselines.privileged`) runs a condition in an env with exact readings
and an ideal gripper, so it says how much of the condition is reachable by a controller that knows everything
and whose force is applied at once. A teacher for a policy that acts through the real gripper has to be right in
that env: :class:`PrivilegedTeacher` reads the true plant state and the gripper's force from the vector env (what
the sensors would read without noise, latency or sample-and-hold), and the episode's true object, contact and
mu_tors from the reset info, and turns the law's force into the command that gives it through the episode's
gripper (:func:`invert_gripper`, with the drawn gain, offset and lag). On PivotEnvHard-v0 the law alone, on the
true state, succeeds on 77.5 % of 200 episodes (the 20-40 ms lag comes late, and the 5-10 ms dead time); with the
gripper inverted on 100 % (docs/training.md, "Distilling the privileged teacher").

The teacher reads the env; the law it runs never does (it gets observations and reset info, as every controller).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from pivot_gym.baselines.privileged import privileged_agent
from pivot_gym.physics.plant import S_OMEGA, S_THETA, S_VY, S_Y
from pivot_gym.sim2real.actuator import ACT_INDEX
from pivot_gym.spaces import (
    OBS_ALPHA_REF,
    OBS_LAST_FORCE,
    OBS_OMEGA,
    OBS_OMEGA_REF,
    OBS_SLIP_VY,
    OBS_SLIP_Y,
    OBS_THETA,
    OBS_THETA_GOAL,
    OBS_THETA_REF,
    action_to_force,
    force_to_action,
)
from pivot_gym.task.kernels import E_THETA0

__all__ = ["PrivilegedTeacher", "invert_gripper", "shorten_move", "true_observation"]

_A_GAIN, _A_OFFSET, _A_ALPHA = ACT_INDEX["gain"], ACT_INDEX["offset"], ACT_INDEX["alpha"]


def invert_gripper(
    desired: np.ndarray, applied: np.ndarray, act: np.ndarray, substeps: int, force_limit: float
) -> np.ndarray:
    """The command [N] whose regulated force, held over ``substeps`` plant substeps of the first-order lag
    (factor ``alpha`` per substep) from the gripper's force ``applied`` (its lag state, ``TaskBatch.gripper_force``),
    ends the control period at ``desired``;
    the gain and offset undone, clipped to [0, force_limit]. ``act``: the episodes' actuator rows
    (:data:`pivot_gym.sim2real.actuator.ACT_FIELDS`). The rate limit, the dead time and the quantization are not
    inverted (a command cannot undo them), so the period ends near ``desired`` rather than on it where they act.

    f_s = r + (f_0 - r) (1 - alpha)^s  =>  r = (f_d - f_0 d) / (1 - d),  d = (1 - alpha)^s  (no lag: r = f_d).
    """
    desired, applied = np.asarray(desired, np.float64), np.asarray(applied, np.float64)
    decay = (1.0 - act[:, _A_ALPHA]) ** substeps
    lagged = decay > 0.0
    regulated = np.where(lagged, (desired - applied * decay) / np.where(lagged, 1.0 - decay, 1.0), desired)
    command = (regulated - act[:, _A_OFFSET]) / act[:, _A_GAIN]
    return np.clip(command, 0.0, force_limit)


def true_observation(env: Any, observation: np.ndarray) -> np.ndarray:
    """``observation`` with its measured channels (angle, rate, slip, slip rate, force) replaced by the true
    values of the vector env ``env`` (:class:`pivot_gym.envs.vector.PivotVectorEnv`): what exact sensors read."""
    obs = np.array(observation, dtype=np.float64)
    state = env.plant_state
    obs[:, OBS_THETA], obs[:, OBS_OMEGA] = state[:, S_THETA], state[:, S_OMEGA]
    obs[:, OBS_SLIP_Y], obs[:, OBS_SLIP_VY] = state[:, S_Y], state[:, S_VY]
    obs[:, OBS_LAST_FORCE] = env.task_batch.force
    return obs


def shorten_move(observation: np.ndarray, theta_0: np.ndarray, margin: float) -> np.ndarray:
    """``observation`` with each episode's move shortened by ``margin`` [rad]: the goal and the reference (angle,
    rate, acceleration) scaled towards the start angle ``theta_0`` by ``1 - margin / |goal - theta_0|`` (at least
    0), so that a law that follows them stops ``margin`` short of the goal; unchanged where ``margin`` is 0."""
    obs = np.array(observation, dtype=np.float64)
    if margin == 0.0:
        return obs
    theta_0 = np.asarray(theta_0, np.float64)
    move = np.abs(obs[:, OBS_THETA_GOAL] - theta_0)
    scale = np.where(move > margin, 1.0 - margin / np.where(move > 0.0, move, 1.0), 0.0)
    for column in (OBS_THETA_REF, OBS_THETA_GOAL):
        obs[:, column] = theta_0 + (obs[:, column] - theta_0) * scale
    obs[:, OBS_OMEGA_REF] *= scale
    obs[:, OBS_ALPHA_REF] *= scale
    return obs


class PrivilegedTeacher:
    """The teacher of one batch of episodes of ``env`` (a PivotVectorEnv), built from their reset info.

    ``actions(observation)`` gives the teacher's action for every env, in the env's action units, from the env's
    current true state (call it before each step); ``start`` marks the envs whose episode begins at this step (the
    law's memory restarts). ``margin`` [rad]: the law aims that far short of each goal (:func:`shorten_move`)."""

    def __init__(self, env: Any, reset_info: Mapping[str, Any], margin: float = 0.0) -> None:
        cfg = env.config
        self.env = env
        self.law = privileged_agent(reset_info)
        self.substeps = int(cfg.substeps)
        self.force_limit = float(cfg.force_limit)
        self.normalized = bool(cfg.normalized_action)
        self.inverts = not cfg.actuator_config.is_ideal
        self.margin = float(margin)
        self.state: Any = None

    def actions(self, observation: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
        """(N,) actions: the law on the true observation, through the inverted gripper where the env has one."""
        seen = true_observation(self.env, observation)
        if self.margin:
            seen = shorten_move(seen, self.env.task_batch.episode[:, E_THETA0], self.margin)
        law_action, self.state = self.law.predict(seen, self.state, start, deterministic=True)
        law_action = np.asarray(law_action, np.float64).reshape(-1)
        if not self.inverts:
            return law_action
        desired = action_to_force(law_action, self.force_limit, self.normalized)
        batch = self.env.task_batch
        command = invert_gripper(desired, batch.gripper_force, batch.act, self.substeps, self.force_limit)
        return force_to_action(command, self.force_limit, self.normalized)
