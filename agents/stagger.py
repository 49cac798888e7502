"""Staggered episode starts for vectorized training: cut each env's first episode at a different length.

After ``reset()`` every env of a vector env starts an episode at t = 0, and PivotEnv-v0's episodes all run the
same 600 steps unless the object is lost, so the envs stay in phase: a PPO rollout of ``n_steps`` steps then
holds ``n_envs`` copies of the same ``n_steps * 10 ms`` window of the episode, and each update learns only that
phase of the task (and forgets the others). With 8 envs x 256 steps a rollout still spans 2.56 s; with 64 envs x
32 steps it spans 0.32 s and PPO does not learn (docs/training.md: 0.04 success after 1.5M steps, 0.98 at 900k
with this wrapper). :class:`StaggeredStart` truncates env ``i``'s first episode after
``ceil((i + 1) * T / n)`` steps (``T`` = ``max_episode_steps``), reported as a time-limit truncation
(``TimeLimit.truncated`` and ``terminal_observation`` in its info, so SB3 bootstraps it), and starts a fresh
episode there; from then on the phases are spread evenly over the episode and stay spread. The same idea as
randomized initial episode lengths in massively parallel locomotion training (Rudin et al. 2021, "Learning to
Walk in Minutes Using Massively Parallel Deep RL"); here the lengths are evenly spaced, so no random draw.

The cut episodes are not whole episodes: no Monitor ``episode`` statistics are reported for them (the
``ep_rew_mean`` log stays a mean over whole episodes). Env ``n - 1`` runs a whole first episode, so a single
env (an evaluation env, rl-zoo3's ``enjoy``) is not changed at all. Training only: the learned policy is
evaluated on ordinary episodes.

``active=False`` cuts nothing: the evaluation env of a training run carries the wrapper that way, because SB3
copies VecNormalize's statistics to it only through an identical wrapper stack (``sync_envs_normalization``).

It is an SB3 ``VecEnvWrapper`` over any VecEnv whose ``env_method("reset", indices=...)`` resets single envs
(``DummyVecEnv``, ``SubprocVecEnv``, :class:`pivot_gym.agents.vec_env.PivotSB3VecEnv`), so the same config runs
it in ``pivot-gym train`` and as rl-zoo3's ``vec_env_wrapper`` (applied under VecNormalize in both).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

__all__ = ["StaggeredStart", "first_episode_lengths"]


def first_episode_lengths(n_envs: int, max_episode_steps: int) -> np.ndarray:
    """Steps after which each env's first episode is cut: ``ceil((i + 1) * T / n)``, evenly spread in [1, T]."""
    if n_envs < 1 or max_episode_steps < 1:
        raise ValueError(f"need n_envs >= 1 and max_episode_steps >= 1, got {n_envs} and {max_episode_steps}")
    # Integer arithmetic: -(-a // b) is ceil(a / b) without float rounding.
    return -(-(np.arange(1, n_envs + 1, dtype=np.int64) * max_episode_steps) // n_envs)


def _max_episode_steps(venv: Any) -> int:
    """The wrapped envs' time limit: the native adapter's attribute, else the env spec's (make_vec_env's envs)."""
    try:
        steps = venv.get_attr("max_episode_steps", [0])[0]
    except AttributeError:
        spec = venv.get_attr("spec", [0])[0]
        steps = None if spec is None else spec.max_episode_steps
    if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 1:
        raise ValueError(
            f"StaggeredStart needs envs with a time limit (max_episode_steps), got {steps!r}; pass max_episode_steps"
        )
    return int(steps)


class StaggeredStart(VecEnvWrapper):
    """Cut env i's first episode after :func:`first_episode_lengths` steps (see the module docstring).
    ``max_episode_steps``: default the wrapped envs' time limit; ``active=False``: cut nothing (a pass-through)."""

    def __init__(self, venv: Any, max_episode_steps: int | None = None, active: bool = True) -> None:
        super().__init__(venv)
        self.active = bool(active)
        steps = _max_episode_steps(venv) if max_episode_steps is None else max_episode_steps
        self.first_lengths = first_episode_lengths(self.num_envs, steps)
        self._first = np.zeros(self.num_envs, dtype=bool)  # still in the first episode since reset()
        self._steps = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self) -> Any:
        obs = self.venv.reset()
        self._first[:] = self.active
        self._steps[:] = 0
        return obs

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        if not self._first.any():
            return obs, rewards, dones, infos
        dones = np.asarray(dones, dtype=bool)
        self._steps += 1
        cut = self._first & ~dones & (self._steps >= self.first_lengths)
        self._first &= ~(dones | cut)
        if cut.any():
            idx = np.flatnonzero(cut).tolist()
            obs = np.array(obs, copy=True)
            for i, (first_obs, reset_info) in zip(idx, self.venv.env_method("reset", indices=idx), strict=True):
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = True
                obs[i] = first_obs
                if hasattr(self.venv, "reset_infos"):
                    self.venv.reset_infos[i] = reset_info
            dones = dones | cut
        return obs, rewards, dones, infos
