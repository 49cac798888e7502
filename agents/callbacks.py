"""The callbacks of a training run: atomic checkpoints, periodic evaluation that saves the best policy with
the normalization statistics of the same moment, and the early stop on success (:class:`StopAtSuccess`).

Every save is a loadable run folder (model, statistics, safe form, manifest written last), and a signal that
arrives during one stops the run right after it (:func:`pivot_gym.agents.stopping.saving`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from pivot_gym.agents.policy_files import INFO_FILE
from pivot_gym.agents.run_contents import checkpoint_folder
from pivot_gym.agents.saving import save_artifacts
from pivot_gym.agents.stack import build_vec_stack, env_record
from pivot_gym.agents.stopping import STOP_CALLBACK, STOP_RECORD, SuccessRule, saving
from pivot_gym.agents.train_config import (
    DEFAULT_EVAL_FREQ,
    EVAL_SEED_OFFSET,
    MAX_EVAL_ENVS,
    TrainConfig,
    TrainSettings,
)
from pivot_gym.io import write_json

__all__ = [
    "MAX_EVAL_ENVS",
    "AtomicCheckpoint",
    "SaveNormOnBest",
    "StopAtSuccess",
    "eval_freq",
    "make_callbacks",
    "stop_runs",
]


class AtomicCheckpoint(BaseCallback):
    """Every ``freq`` env steps (summed over envs) write a loadable run folder ``<out>/checkpoints/step_<n>/``
    (model, statistics, safe form, manifest, train_info: ``info`` with the checkpoint's status and steps)."""

    def __init__(self, freq: int, out: Path, vec_norm: Any, info: dict[str, Any], env: dict[str, Any]) -> None:
        super().__init__()
        self.freq = freq
        self.last = 0
        self.out, self.vec_norm, self.info, self.env = out, vec_norm, info, env

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps  # a resumed run counts from where it was

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.freq:
            self.last = self.num_timesteps
            folder = checkpoint_folder(self.out, self.num_timesteps)
            # train_info first, the manifest last: a folder with a valid manifest is complete.
            with saving():
                status = {"status": "checkpoint", "timesteps_done": self.num_timesteps}
                write_json(folder / INFO_FILE, {**self.info, **status})
                save_artifacts(self.model, folder, self.vec_norm, env=self.env)
        return True


class SaveNormOnBest(BaseCallback):
    """On a new best evaluation, save that policy (``best_*`` files in ``out``) with the statistics of the same
    moment."""

    def __init__(self, out: Path, vec_norm: Any, env: dict[str, Any]) -> None:
        super().__init__()
        self.out, self.vec_norm, self.env = out, vec_norm, env

    def _on_step(self) -> bool:
        with saving():
            save_artifacts(self.model, self.out, self.vec_norm, prefix="best_", env=self.env)
        return True


def success_rate(model: Any, env: Any, seed: int) -> float:
    """The share of ``env``'s envs (a VecEnv, one episode each) whose first episode the deterministic policy of
    ``model`` ends with success, env i seeded ``seed + i``: the same episodes at every call."""
    env.seed(seed)
    obs = env.reset()
    n = env.num_envs
    ended, success = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    policy = model.policy
    training = policy.training
    policy.set_training_mode(False)  # once, not at every step as model.predict does
    try:
        while not ended.all():
            obs, _, dones, infos = env.step(deterministic_actions(policy, obs))
            for i in np.flatnonzero(dones & ~ended).tolist():
                success[i] = bool(infos[i].get("is_success", False))
            ended |= dones
    finally:
        policy.set_training_mode(training)
    return float(success.mean())


def deterministic_actions(policy: Any, obs: np.ndarray) -> np.ndarray:
    """``policy.predict(obs, deterministic=True)``'s actions for a batch of Box observations, the policy already in
    evaluation mode: the same forward pass and post-processing (clipped to the action space, or unscaled from a
    squashed output) without predict's per-call mode switch and checks, which cost more than the forward pass."""
    import torch
    from gymnasium import spaces

    with torch.no_grad():
        actions = policy._predict(torch.as_tensor(obs, device=policy.device), deterministic=True).cpu().numpy()
    space = policy.action_space
    if isinstance(space, spaces.Box):
        actions = policy.unscale_action(actions) if policy.squash_output else np.clip(actions, space.low, space.high)
    return actions.reshape((-1, *space.shape))


class StopAtSuccess(BaseCallback):
    """The early stop (a zoo ``callback`` with :class:`pivot_gym.agents.stopping.SuccessRule`'s keyword arguments):
    every ``every`` env steps, the deterministic policy plays the same ``episodes`` seeded episodes of the training
    env's settings, and training ends once ``evaluations`` of these in a row succeed on at least ``success`` of them.

    ``pivot-gym train`` gives it the run's evaluation stack, seed and train_info (:meth:`attach`), where it records
    the rule, every evaluation and where it stopped (``train_info["stop_at_success"]``), and, where the run has no
    periodic evaluation, a ``save_best`` that writes the ``best_*`` files at each evaluation whose success rate is
    the highest so far (ties: the later policy); elsewhere (rl-zoo3) it
    builds a native evaluation env of the training env's id and kwargs itself, seeded 0. The evaluations play
    their own env with frozen statistics and draw from no generator training uses: the run is the run without the
    stop, cut short.
    """

    def __init__(self, **rule: Any) -> None:
        super().__init__()
        self.rule = SuccessRule.from_kwargs(rule)
        self.eval_env: Any = None
        self.seed = 0
        self.next = 0
        self.save_best: Any = None
        self.best = -1.0
        self.record: dict[str, Any] = {**self.rule.to_json(), "history": [], "stopped_at": None, "reason": None}

    def attach(self, eval_env: Any, seed: int, info: dict[str, Any], save_best: Any = None) -> StopAtSuccess:
        """Evaluate on ``eval_env`` (one env per episode) seeded ``seed``; record into ``info``; ``save_best(model)``
        (or None) at each evaluation as good as the best so far."""
        self.eval_env, self.seed, self.save_best = eval_env, seed, save_best
        info[STOP_RECORD] = self.record  # a resumed run's evaluations join it (stopping.stopped_at_success)
        return self

    def _init_callback(self) -> None:
        if self.eval_env is None:  # outside pivot-gym train
            self.eval_env = _zoo_eval_env(self.training_env, self.rule.episodes)

    def _on_training_start(self) -> None:
        start = self.num_timesteps
        # evaluations recorded past the step this run continues from (a checkpoint before them) are not its own
        self.record["history"] = [h for h in self.record["history"] if h[0] <= start]
        self.best = max((h[1] for h in self.record["history"]), default=-1.0)
        self.next = (start // self.rule.every + 1) * self.rule.every

    def _on_step(self) -> bool:
        if self.num_timesteps < self.next:
            return True
        self.next = (self.num_timesteps // self.rule.every + 1) * self.rule.every
        _sync_statistics(self.training_env, self.eval_env)
        rate = success_rate(self.model, self.eval_env, self.seed)
        self.record["history"].append([int(self.num_timesteps), rate])
        self.logger.record("stop/success_rate", rate)
        if self.save_best is not None and rate >= self.best:
            self.best = rate
            self.save_best(self.model)
        rates = [h[1] for h in self.record["history"]]
        if not self.rule.stops(rates):
            return True
        self.record.update(stopped_at=int(self.num_timesteps), reason=self.rule.reason(rates))
        print(f"\nstopped at {self.num_timesteps} steps: {self.record['reason']}", file=sys.stderr)
        return False


def _sync_statistics(training_env: Any, eval_env: Any) -> None:
    """The evaluation env's VecNormalize gets a copy of the training env's observation statistics."""
    from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization, unwrap_vec_normalize

    try:
        sync_envs_normalization(training_env, eval_env)  # identical stacks (pivot-gym train's)
    except AttributeError:  # stacks of different depth (rl-zoo3's training env, a plain evaluation env)
        train_norm, eval_norm = unwrap_vec_normalize(training_env), unwrap_vec_normalize(eval_env)
        if isinstance(train_norm, VecNormalize) and isinstance(eval_norm, VecNormalize):
            eval_norm.obs_rms = train_norm.obs_rms.copy()


def _zoo_eval_env(training_env: Any, episodes: int) -> Any:
    """A native evaluation env of ``episodes`` envs for a training env that rl-zoo3 built: its env id and kwargs
    from the first env's spec, frozen VecNormalize (observations) where training normalizes them."""
    from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_normalize

    from pivot_gym.agents.vec_env import make_pivot_vec_env

    spec = training_env.get_attr("spec", [0])[0]
    kwargs = {k: v for k, v in spec.kwargs.items() if k != "render_mode"}  # SB3's make_vec_env sets one
    if spec.max_episode_steps is not None:
        kwargs["max_episode_steps"] = spec.max_episode_steps
    env: Any = make_pivot_vec_env(spec.id, n_envs=episodes, seed=0, env_kwargs=kwargs)
    norm = unwrap_vec_normalize(training_env)
    if norm is not None and norm.norm_obs:
        env = VecNormalize(env, training=False, norm_reward=False, clip_obs=norm.clip_obs, epsilon=norm.epsilon)
    return env


def make_callbacks(
    cfg: TrainConfig, settings: TrainSettings, vec_env: str, vec_norm: Any, info: dict[str, Any]
) -> list[BaseCallback]:
    """The run's own callbacks: checkpoints every ``settings.checkpoint_freq`` steps, an evaluation every
    ``settings.eval_freq`` steps (each 0: none; :func:`eval_freq` resolves None), and the config's early stop where
    it has one and the run takes the config's budget (an explicit ``settings.timesteps`` trains exactly that many
    steps: the stop is off and ``info`` says so). Without a periodic evaluation the stop's evaluations write the
    ``best_*`` files. ``vec_env`` is the training envs' resolved kind, ``vec_norm`` their VecNormalize (or None),
    ``info`` the run's train_info so far (the checkpoints' train_info, and where the stop records itself)."""
    env = env_record(cfg)
    callbacks: list[BaseCallback] = []
    if settings.checkpoint_freq > 0:
        callbacks.append(AtomicCheckpoint(settings.checkpoint_freq, settings.out, vec_norm, info, env))
    every = eval_freq(cfg, settings)
    if every > 0:
        callbacks.append(
            _evaluation(cfg, settings, every, vec_env, vec_norm, SaveNormOnBest(settings.out, vec_norm, env))
        )
    for name, kwargs in cfg.callback:
        if name != STOP_CALLBACK:
            continue
        if settings.timesteps is not None:
            info[STOP_RECORD] = {**SuccessRule.from_kwargs(kwargs).to_json(), "off": "an explicit timesteps budget"}
            continue
        rule = SuccessRule.from_kwargs(kwargs)
        eval_env = build_vec_stack(
            cfg,
            "native" if vec_env == "native" else "dummy",
            rule.episodes,
            None,
            evaluation=True,
            normalize=cfg.normalize if vec_norm is not None else None,
        ).env
        save_best = None if every > 0 else _best_saver(settings.out, vec_norm, env)
        callbacks.append(StopAtSuccess(**kwargs).attach(eval_env, settings.seed + EVAL_SEED_OFFSET, info, save_best))
    return callbacks


def stop_runs(cfg: TrainConfig, settings: TrainSettings) -> bool:
    """Whether the config's early stop runs: it has one and the run takes the config's budget."""
    return settings.timesteps is None and any(name == STOP_CALLBACK for name, _ in cfg.callback)


def eval_freq(cfg: TrainConfig, settings: TrainSettings) -> int:
    """Env steps between the run's periodic evaluations: ``settings.eval_freq``, or where it is None
    :data:`DEFAULT_EVAL_FREQ` (none where the early stop runs: the stop's evaluations are the run's)."""
    if settings.eval_freq is not None:
        return settings.eval_freq
    return 0 if stop_runs(cfg, settings) else DEFAULT_EVAL_FREQ


def _best_saver(out: Path, vec_norm: Any, env: dict[str, Any]) -> Any:
    def save(model: Any) -> None:
        with saving():
            save_artifacts(model, out, vec_norm, prefix="best_", env=env)

    return save


def _evaluation(
    cfg: TrainConfig, settings: TrainSettings, every: int, vec_env: str, vec_norm: Any, on_best: BaseCallback
) -> EvalCallback:
    """Deterministic evaluation of ``settings.eval_episodes`` episodes on the training stack built for evaluation
    (seeded ``seed + EVAL_SEED_OFFSET``; its frozen statistics synchronized from the training env at every
    evaluation)."""
    # Native: the evaluation episodes side by side (evaluate_policy spreads them over the envs); else one env.
    native = vec_env == "native"
    n_eval = min(settings.eval_episodes, MAX_EVAL_ENVS) if native else 1
    eval_env = build_vec_stack(
        cfg,
        "native" if native else "dummy",
        n_eval,
        settings.seed + EVAL_SEED_OFFSET,
        evaluation=True,
        normalize=cfg.normalize if vec_norm is not None else None,
    ).env
    return EvalCallback(
        eval_env,
        n_eval_episodes=settings.eval_episodes,
        eval_freq=max(every // cfg.n_envs, 1),
        callback_on_new_best=on_best,
        log_path=str(settings.out / "eval"),
        deterministic=True,
        verbose=0,
    )
