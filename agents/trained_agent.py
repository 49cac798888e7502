"""A trained policy behind the scripted baselines' ``predict`` protocol, with the observation normalization,
frame stacking and residual controller it was trained with."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["TrainedAgent"]


class TrainedAgent:
    """A trained SB3 policy behind the same ``predict`` protocol as the scripted baselines.

    Observations are normalized with the statistics saved at training time (frozen), so the
    policy sees what it saw in training. ``model`` is an SB3 model or policy (both ``predict``).
    ``frame_stack`` k (rl-zoo3's key): the policy sees the last k normalized observations side by side,
    oldest first, zeros before the episode's first, as SB3's VecFrameStack over VecNormalize builds them;
    with ``frame_stack_raw`` (an off-policy training run, ``TrainConfig.stack_raw``) the last
    k raw observations, normalized together, as VecNormalize over VecFrameStack builds them. The stack is
    ``predict``'s state, reset where ``episode_start`` is true (or when no state is given). ``residual`` (a
    :class:`pivot_gym.agents.residual.ResidualSpec`): the policy corrects that controller's action and sees it
    appended to each observation; the state is then the controller's memory, or (memory, stack) with a
    frame stack too. ``action_history`` (with a frame stack, without a residual): each frame is the observation
    with the previous action the agent applied appended (0 before an episode's first), normalized together; the
    state is then (stack, previous actions).
    """

    def __init__(
        self,
        model: Any,
        obs_mean: np.ndarray | None,
        obs_var: np.ndarray | None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str = "",
        info: dict | None = None,
        frame_stack: int | None = None,
        residual: Any = None,
        frame_stack_raw: bool = False,
        *,
        action_history: bool = False,
    ) -> None:
        if frame_stack_raw and frame_stack is None:
            raise ValueError("frame_stack_raw needs a frame_stack")
        if action_history and (frame_stack is None or residual is not None or frame_stack_raw):
            raise ValueError("action_history needs a frame_stack of normalized frames and no residual")
        self.model = model
        self.obs_mean = obs_mean
        self.obs_var = obs_var
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.name = name
        self.info = info or {}
        self.frame_stack = frame_stack
        self.frame_stack_raw = frame_stack_raw
        self.residual = residual
        self.action_history = action_history
        self._base = residual.base_agent() if residual is not None else None

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_mean is None or self.obs_var is None:
            return obs
        norm = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(norm, -self.clip_obs, self.clip_obs).astype(np.float32)

    def policy_input(
        self, observation: np.ndarray, state: Any, episode_start: Any
    ) -> tuple[np.ndarray, Any, np.ndarray | None]:
        """(what the network sees, the new state, the residual's controller action or None): the normalized
        observation; with ``residual`` the observation with the controller's action appended; with
        ``frame_stack`` the stack of the last k of them (see the class doc for the state)."""
        base = None
        if self.action_history:
            return self._history_input(observation, state, episode_start)
        memory, stack = self._split_state(state)
        frame = np.asarray(observation)
        if self._base is not None:
            from pivot_gym.agents.residual import augment

            base, memory = self._base.predict(frame, memory, episode_start)
            frame = augment(frame, base)
        if self.frame_stack is None:
            return self.normalize_obs(frame), memory, base
        stack = self._push(stack, frame if self.frame_stack_raw else self.normalize_obs(frame), episode_start)
        inputs = self.normalize_obs(stack) if self.frame_stack_raw else stack
        inputs = inputs if frame.ndim == 2 else inputs[0]
        return inputs, ((memory, stack) if self.residual is not None else stack), base

    def _history_input(self, observation: np.ndarray, state: Any, episode_start: Any) -> tuple[np.ndarray, Any, None]:
        """``policy_input`` with ``action_history``: each frame the observation and the previous action."""
        obs = np.asarray(observation, np.float32)
        rows = obs.reshape(-1, obs.shape[-1])
        stack, previous = state if isinstance(state, tuple) else (None, None)
        if not isinstance(previous, np.ndarray) or previous.shape[0] != rows.shape[0]:
            previous = np.zeros((rows.shape[0], 1), np.float32)
        elif episode_start is not None:
            previous = np.where(np.asarray(episode_start, bool).reshape(-1, 1), np.float32(0.0), previous)
        frame = self.normalize_obs(np.concatenate([rows, previous.reshape(rows.shape[0], -1)], axis=1))
        stack = self._push(stack, frame, episode_start)
        return (stack if obs.ndim == 2 else stack[0]), (stack, previous), None

    def remember(self, applied: np.ndarray, state: Any) -> Any:
        """The state after ``applied`` (the actions just returned): with ``action_history`` they become the next
        frame's previous action; otherwise the state as it is."""
        if not self.action_history:
            return state
        stack, previous = state
        return stack, np.asarray(applied, np.float32).reshape(previous.shape[0], -1)

    def _split_state(self, state: Any) -> tuple[Any, Any]:
        """(the controller's memory, the frame stack) from ``predict``'s state, whose form the policy fixes: the
        memory alone (a residual), the stack alone (a frame stack), or both as a pair (anything else is taken as
        the memory); None parts start anew."""
        if self.residual is None:
            return None, state
        if self.frame_stack is None:
            return state, None
        return state if isinstance(state, tuple) else (state, None)

    def _push(self, stack: Any, frame: np.ndarray, episode_start: Any) -> np.ndarray:
        """The last k frames, one row per env: ``frame`` appended, the oldest dropped, zeros before an episode's
        first (a new stack where ``stack`` is not one of this shape)."""
        assert self.frame_stack is not None
        rows = np.asarray(frame, np.float32).reshape(-1, frame.shape[-1])
        n, d = rows.shape
        if not isinstance(stack, np.ndarray) or stack.shape != (n, self.frame_stack * d):
            stack = np.zeros((n, self.frame_stack * d), dtype=np.float32)
        else:
            stack = np.roll(stack, -d, axis=1)
            if episode_start is not None:
                stack[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        stack[:, -d:] = rows
        return stack

    def finish(self, actions: np.ndarray, base: np.ndarray | None, observation: np.ndarray) -> np.ndarray:
        """The action applied: the network's, or for a residual policy the controller's plus the correction
        (gated by ``observation``, the raw one the policy acted on, if the spec has a gate)."""
        if base is None:
            return actions
        from pivot_gym.agents.residual import combine

        weight = self.residual.weight(observation)
        return combine(np.asarray(base).reshape(np.shape(actions)), actions, self.residual.scale, weight)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if self.frame_stack is None and self.residual is None:
            return self.model.predict(
                self.normalize_obs(np.asarray(observation)), state, episode_start, deterministic=deterministic
            )
        inputs, new_state, base = self.policy_input(observation, state, episode_start)
        actions, _ = self.model.predict(inputs, None, episode_start, deterministic=deterministic)
        applied = self.finish(actions, base, observation)
        return applied, self.remember(applied, new_state)
