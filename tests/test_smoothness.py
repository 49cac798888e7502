"""The CAPS smoothness penalty (agents/smoothness.py): its gradient reaches the actor alone and scales with its
weight, it makes a trained policy less sensitive to observation noise, it leaves nothing behind after training,
and bad settings are named."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

from pivot_gym.agents.config import ConfigError, load_train_config
from pivot_gym.agents.smoothness import SmoothnessPenalty, noise_scale
from pivot_gym.agents.vec_env import make_pivot_vec_env
from pivot_gym.spaces import N_OBS, OBS_INDEX

SHORT = {"max_episode_steps": 60}
SIGMA = {"theta": 0.0087, "omega": 0.087}  # rad, rad/s: the sensor-noise condition's upper ends


def _env(seed: int = 0) -> VecNormalize:
    return VecNormalize(make_pivot_vec_env(n_envs=4, seed=seed, env_kwargs=SHORT), norm_reward=False)


def _sac(**kwargs) -> SAC:
    kwargs = {"learning_starts": 64, "batch_size": 64, "buffer_size": 5000, **kwargs}
    return SAC("MlpPolicy", _env(), policy_kwargs={"net_arch": [32, 32]}, seed=0, device="cpu", **kwargs)


def _ppo() -> PPO:
    return PPO("MlpPolicy", _env(), n_steps=32, batch_size=64, n_epochs=2, seed=0, device="cpu")


def _sensitivity(model, obs: np.ndarray, sigma: dict) -> float:
    """Mean |mu(s + eps) - mu(s)| of the deterministic action over raw observations ``obs`` (a fixed draw)."""
    eps = np.random.default_rng(7).standard_normal(obs.shape) * noise_scale(sigma, obs.shape[1])
    norm = model.get_vec_normalize_env()
    act = [model.predict(norm.normalize_obs(o), deterministic=True)[0] for o in (obs, obs + eps)]
    return float(np.abs(act[1] - act[0]).mean())


def test_noise_scale_places_sigma_by_name() -> None:
    scale = noise_scale(SIGMA, N_OBS + 1)
    assert scale[OBS_INDEX["theta"]] == 0.0087 and scale[OBS_INDEX["omega"]] == 0.087
    assert np.count_nonzero(scale) == 2 and scale[N_OBS] == 0.0  # a residual's controller action: unperturbed


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"weight": -1.0, "sigma": SIGMA}, r"weight must be a finite number >= 0, got -1.0"),
        ({"weight": float("nan"), "sigma": SIGMA}, r"weight must be a finite number >= 0, got nan"),
        ({"weight": 1.0, "sigma": {"angle": 0.01}}, r"unknown observation 'angle'"),
        ({"weight": 1.0, "sigma": {"theta": -0.01}}, r"sigma.theta must be a finite number >= 0, got -0.01"),
        ({"weight": 1.0, "sigma": {}}, r"sigma must map names of"),
        ({"weight": 1.0, "sigma": SIGMA, "batch_size": 0}, r"batch_size must be a whole number >= 1, got 0"),
    ],
)
def test_bad_settings_are_named(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        SmoothnessPenalty(**kwargs)


def test_a_config_with_bad_settings_fails_when_read(tmp_path) -> None:
    path = tmp_path / "sac.yml"
    path.write_text(
        "PivotEnv-v0:\n  n_envs: 2\n  n_timesteps: 100\n  policy: MlpPolicy\n  callback:\n"
        "    - pivot_gym.agents.smoothness.SmoothnessPenalty: {weight: 1.0, sigma: {theta: -1.0}}\n"
    )
    with pytest.raises(ConfigError, match=r"sac.yml: PivotEnv-v0.callback: ValueError: .*sigma.theta .* got -1.0"):
        load_train_config("sac", path)


@pytest.mark.parametrize("make", [_sac, _ppo], ids=["sac", "ppo"])
def test_the_gradient_reaches_the_actor_only_and_scales_with_the_weight(make) -> None:
    model = make()
    model.learn(total_timesteps=128)  # data to draw from: a replay buffer, a rollout
    penalty = SmoothnessPenalty(weight=1.0, sigma=SIGMA)
    penalty.init_callback(model)
    penalty.on_training_start(locals(), globals())
    params = model.actor.parameters() if isinstance(model, SAC) else model.policy.parameters()
    params = list(params)
    value_params = [] if isinstance(model, SAC) else list(model.policy.value_net.parameters())

    def grads(weight: float) -> list[torch.Tensor]:
        penalty.weight = weight
        for p in model.policy.parameters():
            p.grad = None
        np.random.seed(3)  # the same draw of observations and noise for every weight
        penalty._add_gradient(None, (), {})
        return [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in params]

    one, two = grads(1.0), grads(2.0)
    assert any(g.abs().sum() > 0 for g in one)
    for a, b in zip(one, two, strict=True):
        torch.testing.assert_close(b, 2.0 * a)
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in value_params)  # PPO's value head untouched
    if isinstance(model, SAC):
        assert all(p.grad is None for p in model.critic.parameters())
    assert all(g.abs().sum() == 0 for g in grads(0.0))  # weight 0: nothing added


@pytest.mark.parametrize("make", [_sac, _ppo], ids=["sac", "ppo"])
def test_its_steps_make_the_policy_less_sensitive_to_noise(make) -> None:
    # Large perturbations, so that a fresh network's response to them is measurable; the algorithm's own loss is
    # left out (zero gradients), so every change comes from the penalty.
    wide = {"theta": 0.3, "omega": 3.0}
    model = make()
    model.learn(total_timesteps=128)
    penalty = SmoothnessPenalty(weight=1.0, sigma=wide)
    penalty.init_callback(model)
    penalty.on_training_start(locals(), globals())
    buffer = model.replay_buffer.observations if isinstance(model, SAC) else None
    if buffer is None:
        norm = model.get_vec_normalize_env()
        buffer = norm.unnormalize_obs(model.rollout_buffer.observations.reshape(-1, N_OBS))
    obs = np.asarray(buffer[:128].reshape(-1, N_OBS), dtype=np.float64)
    before = _sensitivity(model, obs, wide)
    optimizer = model.actor.optimizer if isinstance(model, SAC) else model.policy.optimizer
    for _ in range(300):
        optimizer.zero_grad()
        optimizer.step()  # the pre-hook adds the penalty's gradient
    after = _sensitivity(model, obs, wide)
    assert before > 0.005  # the fresh policy does respond to the perturbation ...
    assert after < 0.5 * before  # ... and after the penalty's steps half as much or less
    penalty.on_training_end()
    assert not optimizer._optimizer_step_pre_hooks  # removed at the end of training


def test_a_seeded_run_with_it_is_reproducible() -> None:
    weights = []
    for _ in range(2):
        model = _sac()
        model.learn(total_timesteps=200, callback=SmoothnessPenalty(weight=5.0, sigma=SIGMA))
        weights.append([p.detach().clone() for p in model.actor.parameters()])
    for a, b in zip(*weights, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_a_stacked_observation_is_refused() -> None:
    model = SAC("MlpPolicy", VecFrameStack(_env(), 2), learning_starts=16, seed=0, device="cpu")
    with pytest.raises(ValueError, match=r"perturbs the 10-entry pivot observation .* got observation shape \(20,\)"):
        model.learn(total_timesteps=32, callback=SmoothnessPenalty(weight=1.0, sigma=SIGMA))
