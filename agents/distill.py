"""A history policy distilled from the privileged teacher by DAgger (Ross et al., AISTATS 2011).

The teacher (:class:`pivot_gym.agents.teacher.PrivilegedTeacher`) acts on what a real setup hides: the true state,
object, contact, mu_tors and gripper. The student sees only what the env's sensors give, so it gets memory: the
last ``frame_stack`` observations, each with the action applied before it, normalized (frozen statistics of a
first pass of the teacher alone), side by side, oldest first, zeros before an episode's first. It is an MLP
(stable-baselines3's PPO MlpPolicy actor, so the safe form and ``pivot-gym benchmark`` load it as any policy; its
value head is not trained) regressed on the teacher's actions.

Iteration i plays ``n_envs`` new episodes of the env in which each env's action at each step is the teacher's with
probability ``beta_decay ** i`` (the first iteration: the teacher alone) and the student's otherwise; every visited
step is labelled with the teacher's action and joins the data, and the student is trained on all the data so far
(``grad_steps`` Adam steps of minibatch MSE, the learning rate decaying linearly to 0 over them with ``lr_decay``;
one optimizer through every iteration). The teacher can aim ``teacher_margin_deg`` short of each goal
(:func:`pivot_gym.agents.teacher.shorten_move`; one margin for every env, or one per env of the mix): a student that
sees the angle late stops later than its teacher, so the label that stops short puts the student's stop on the goal.
After each iteration the student alone plays the evaluation episodes (seeded :data:`EVAL_SEED` + j, the same every
iteration); the policy kept is the iteration with the highest success (ties: the later one). Deterministic for a
given seed, settings and thread count.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pivot_gym.agents.teacher import PrivilegedTeacher

__all__ = ["EVAL_SEED", "DistillSettings", "Student", "distill", "mix_kwargs", "settings_json", "teacher_margins"]

EVAL_SEED = 2_000_000  # evaluation episode j is seeded EVAL_SEED + j: not the benchmark's, not training's
CLIP_OBS, EPSILON = 10.0, 1e-8  # VecNormalize's defaults, as the loader applies them


@dataclass(frozen=True)
class DistillSettings:
    """The keys of ``configs/distill.yml`` (what each does: the module docstring; the shipped values' reasons:
    the config's comments)."""

    env_id: str = "PivotEnvHard-v0"
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    n_envs: int = 256
    iterations: int = 10
    frame_stack: int = 30
    net_arch: tuple[int, ...] = (256, 256)
    grad_steps: int = 4000
    batch_size: int = 1024
    learning_rate: float = 1e-3
    lr_decay: bool = False  # each iteration's fit decays the learning rate linearly to 0 over its grad_steps
    beta_decay: float = 0.5
    # The teacher aims this far short of each goal (degrees): the student's stops come later than the teacher's (it
    # sees the angle late), and its label aims it early. One number for every env, or one per env of env_mix.
    teacher_margin_deg: float | tuple[float, ...] = 0.0
    eval_episodes: int = 256
    # Envs to train in side by side: each entry's keys replace those of the env's keyword arguments (one level,
    # as gym.make merges them), with an equal share of n_envs and of eval_episodes each; () for the env alone.
    env_mix: tuple[Mapping[str, Any], ...] = ()


class Student:
    """The student network on its stacked input: an SB3 PPO model whose actor is trained (``model``), with the
    frame statistics (``mean``, ``var``) it normalizes with."""

    def __init__(self, s: DistillSettings, single_obs: int, action_space: Any, seed: int) -> None:
        import gymnasium as gym
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv

        self.width = single_obs + 1  # the observation and the previous action
        self.k = s.frame_stack
        obs_space = gym.spaces.Box(-CLIP_OBS, CLIP_OBS, (self.k * self.width,), np.float32)  # normalized, clipped

        class _Spaces(gym.Env):  # only the spaces: the model is never stepped
            def __init__(self) -> None:
                self.observation_space, self.action_space = obs_space, action_space

        self.model = PPO(
            "MlpPolicy",
            DummyVecEnv([_Spaces]),
            policy_kwargs={"net_arch": list(s.net_arch)},
            seed=seed,
            device="cpu",
        )
        self.mean = np.zeros(self.width)
        self.var = np.ones(self.width)

    def normalize(self, frames: np.ndarray) -> np.ndarray:
        z = (frames - self.mean) / np.sqrt(self.var + EPSILON)
        return np.clip(z, -CLIP_OBS, CLIP_OBS).astype(np.float32)

    def actor(self, x: Any) -> Any:
        """The deterministic action (before clipping) for a batch of stacked inputs (a torch tensor)."""
        policy = self.model.policy
        features = policy.pi_features_extractor(x.float())  # Flatten: a Box observation as it is
        return policy.action_net(policy.mlp_extractor.forward_actor(features))

    def act(self, inputs: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            out = self.actor(torch.as_tensor(inputs)).numpy()
        return np.clip(out, low, high)


def mix_kwargs(spec: Any, env_kwargs: Mapping[str, Any], part: Mapping[str, Any]) -> tuple[dict[str, Any], Any]:
    """One env of the mix: (its keyword arguments, its episode length), ``part``'s keys over ``env_kwargs``' over
    the registration's (``spec``), copied; ``max_episode_steps`` (which env_kwargs may shorten) apart."""
    import copy

    kwargs = copy.deepcopy({**spec.kwargs, **env_kwargs, **part})
    return kwargs, kwargs.pop("max_episode_steps", spec.max_episode_steps)


def teacher_margins(s: DistillSettings) -> list[float]:
    """The teacher's margin [rad] in each env of the mix (one env without a mix): ``teacher_margin_deg`` itself
    where it is one number, else its entry for that env."""
    n = len(s.env_mix) or 1
    degrees = s.teacher_margin_deg
    if isinstance(degrees, tuple):
        if len(degrees) != n:
            raise ValueError(f"teacher_margin_deg has {len(degrees)} entries for the {n} envs of the mix")
        return [math.radians(d) for d in degrees]
    return [math.radians(degrees)] * n


def _envs(s: DistillSettings, n: int) -> list[Any]:
    """The vector envs of the mix (or the env alone), ``n`` envs shared equally among them."""
    import gymnasium as gym

    from pivot_gym.envs.vector import PivotVectorEnv

    spec = gym.spec(s.env_id)
    mix = s.env_mix or ({},)
    out = []
    for part in mix:
        kwargs, steps = mix_kwargs(spec, s.env_kwargs, part)
        out.append(PivotVectorEnv(num_envs=n // len(mix), max_episode_steps=steps, **kwargs))
    return out


def _play(
    envs: list[Any],
    seeds: Sequence[int],
    student: Student | None,
    beta: float,
    rng: np.random.Generator,
    margins: Sequence[float] | None = None,
) -> tuple[float, list[np.ndarray], list[np.ndarray]]:
    """:func:`_rollout` in each env of the mix on its share of ``seeds``, its teacher aiming ``margins[j]`` rad short
    (None: 0); success over all their episodes."""
    rates, inputs, labels, start = [], [], [], 0
    for j, env in enumerate(envs):
        margin = 0.0 if margins is None else margins[j]
        rate, x, y = _rollout(env, seeds[start : start + env.num_envs], student, beta, rng, margin)
        start += env.num_envs
        rates.append(rate * env.num_envs)
        inputs.extend(x)
        labels.extend(y)
    return float(sum(rates) / start), inputs, labels


def _rollout(
    env: Any,
    seeds: Sequence[int],
    student: Student | None,
    beta: float,
    rng: np.random.Generator,
    margin: float = 0.0,
) -> tuple[float, list[np.ndarray], list[np.ndarray]]:
    """Play one episode per env (env i seeded ``seeds[i]``); (success rate, inputs, teacher labels) of every step
    of a running episode: the student's stacked inputs (the raw frames where ``student`` is None, for the
    statistics). Each env acts as the teacher with probability ``beta`` at each step, else as the student; the
    teacher aims ``margin`` rad short of each goal."""
    obs, info = env.reset(seed=list(seeds))
    teacher = PrivilegedTeacher(env, info, margin)
    n = env.num_envs
    low, high = env.single_action_space.low, env.single_action_space.high
    start, ended, success = np.ones(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    previous = np.zeros(n)
    stack = np.zeros((n, student.k, student.width), np.float32) if student is not None else None
    inputs: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    while not ended.all():
        label = np.clip(teacher.actions(obs, start), low[0], high[0])
        start[:] = False
        frame = np.concatenate([obs, previous[:, None]], axis=1)
        live = ~ended
        if student is None:
            inputs.append(frame[live])
            action = label
        else:
            assert stack is not None
            stack = np.roll(stack, -1, axis=1)
            stack[:, -1] = student.normalize(frame)
            flat = stack.reshape(n, -1)
            inputs.append(flat[live].copy())
            own = student.act(flat, low, high)[:, 0] if beta < 1.0 else label
            action = np.where(rng.random(n) < beta, label, own)
        labels.append(label[live].astype(np.float32))
        obs, _, terminated, truncated, step_info = env.step(action[:, None])
        previous = action
        done = (terminated | truncated) & ~ended
        success[done] = step_info["is_success"][done]
        ended |= terminated | truncated
    return float(success.mean()), inputs, labels


def _fit(student: Student, x: np.ndarray, y: np.ndarray, s: DistillSettings, optimizer: Any, gen: Any) -> float:
    """``grad_steps`` Adam steps of MSE on random minibatches of (x, y); the last minibatch's loss."""
    import torch

    xs, ys = torch.as_tensor(x), torch.as_tensor(y).reshape(-1, 1)
    loss = torch.zeros(())
    for step in range(s.grad_steps):
        if s.lr_decay:
            for group in optimizer.param_groups:
                group["lr"] = s.learning_rate * (1.0 - step / s.grad_steps)
        idx = torch.randint(0, len(xs), (min(s.batch_size, len(xs)),), generator=gen)
        loss = torch.nn.functional.mse_loss(student.actor(xs[idx]), ys[idx])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return float(loss.item())


def distill(
    s: DistillSettings, seed: int, progress: Callable[[dict[str, Any]], None] | None = None
) -> tuple[Student, dict[str, Any]]:
    """Run DAgger for ``s``; (the kept student with its statistics loaded into it, the run's record: every
    iteration's teacher share, mixed success, data size, loss and evaluation, the kept iteration, env steps, wall
    time). ``progress`` gets each iteration's record as it ends."""
    import torch

    start_time = time.perf_counter()
    seq = np.random.SeedSequence(seed)
    rng = np.random.default_rng(seq.spawn(1)[0])
    episode_seeds = np.random.default_rng(seq.spawn(2)[1]).integers(0, 2**31 - 1, (s.iterations + 1, s.n_envs))
    envs, eval_envs = _envs(s, s.n_envs), _envs(s, s.eval_episodes)
    student = Student(s, envs[0].single_observation_space.shape[0], envs[0].single_action_space, seed)
    gen = torch.Generator().manual_seed(seed)
    margins = teacher_margins(s)
    _, frames, _ = _play(envs, episode_seeds[0], None, 1.0, rng, margins)  # the teacher alone: the statistics
    raw = np.concatenate(frames)
    student.mean, student.var = raw.mean(axis=0), raw.var(axis=0)
    policy = student.model.policy
    optimizer = torch.optim.Adam(
        [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()], lr=s.learning_rate
    )
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    record: dict[str, Any] = {"iterations": [], "env_steps": len(raw)}
    best: tuple[float, int, Any] = (-1.0, -1, None)
    eval_seeds = [EVAL_SEED + j for j in range(s.eval_episodes)]
    for it in range(s.iterations):
        beta = s.beta_decay**it
        mixed, inputs, labels = _play(envs, episode_seeds[it + 1], student, beta, rng, margins)
        xs.extend(inputs)
        ys.extend(labels)
        x, y = np.concatenate(xs), np.concatenate(ys)
        loss = _fit(student, x, y, s, optimizer, gen)
        evaluation, _, _ = _play(eval_envs, eval_seeds, student, 0.0, rng)
        row = {"iteration": it, "teacher_share": beta, "mixed_success": mixed, "samples": len(x), "loss": loss,
               "evaluation": evaluation, "wall_s": round(time.perf_counter() - start_time, 1)}  # fmt: skip
        record["iterations"].append(row)
        record["env_steps"] += sum(len(i) for i in inputs)
        if evaluation >= best[0]:
            best = (evaluation, it, {k: v.clone() for k, v in student.model.policy.state_dict().items()})
        if progress is not None:
            progress(row)
    student.model.policy.load_state_dict(best[2])
    student.model.num_timesteps = int(record["env_steps"])
    record.update(kept_iteration=best[1], evaluation=best[0], wall_time_s=round(time.perf_counter() - start_time, 2))
    for env in (*envs, *eval_envs):
        env.close()
    return student, record


def settings_json(s: DistillSettings) -> dict[str, Any]:
    """The settings as plain JSON values (train_info's ``settings``)."""
    out = dataclasses.asdict(s)
    out["env_kwargs"] = dict(s.env_kwargs)
    out["net_arch"] = list(s.net_arch)
    out["env_mix"] = [dict(part) for part in s.env_mix]
    if isinstance(s.teacher_margin_deg, tuple):
        out["teacher_margin_deg"] = list(s.teacher_margin_deg)
    return out
